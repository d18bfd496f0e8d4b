"""Stage 1b: the scene - the parts of a picture, its frame and its work area.

Between the image (stage 1a, :mod:`dualgrasp._image`) and the boundary (stage 1c,
:mod:`dualgrasp._boundary`). The paper (section 3.1) leaves the boundary to standard
computer vision and takes it as given: one object's, all of it a surface. A cell camera's
picture holds several parts, some cut by the frame, under uneven light. This stage turns a
picture into *parts*: the connected regions of the segmentation, each with its place in
the picture and whether the picture's frame (or the work area's edge) cuts it, and says
which boundary points lie on that cut, where there is no surface to push on
(``Boundary.on_frame``). Coordinates as in ``docs/conventions.md``: always those of the
whole picture, also with a work area.

Uneven lighting ("a lamp to one side") is handled by *background flattening*: a smooth
surface (a polynomial of degree 2 in ``x`` and ``y``) is fitted by least squares to the
grey levels of the background, found robustly (within a few standard deviations of the
noise of the fit), and subtracted before Otsu's threshold is taken (see
:func:`flatten_background`). Otsu's threshold is then checked against the background's
noise: a tiny part in a noisy picture makes it split the noise instead, and then the
parts are what stands out from the background in the smoothed picture (``_stand_out``).
Every region is measured against its own surround (``_regions._edge_evidence``: the
share of its outline on an edge, its edge step in units of the picture's noise). On a
flattened or smoothed picture a region is a part only when its outline lies on edges all
round: what the fit leaves of a lamp's light crosses the threshold too, and a piece of a
part is not a part. Nor is what lies on an object (a card's print, a key's engraved
letters, a die's pips): a region is a part only when what surrounds it is the
background (``_regions._surround_share``: the ring 3 to 8 px outside its outline against
the background surface fitted from the border), and, in a colour picture, when that
ring is not of another object's colour (``_colour.foreign_share``: a dark piece of a
coloured object of the table's grey). Such a region is listed as no part
(``Part.not_a_part``), never planned, and takes no other region with it: the picture is
refused only when no region is a part. So is a printed fiducial marker's print
(``_fiducials``: a region whose outline lies within a decoded ArUco or AprilTag marker).

In a colour picture a second look, the colour level (``_departure``), finds the parts
that are not the table under any light where one grey threshold and its one polarity
found none (a dark part beside a light one, a part of the table's grey), judged by the
same rules.

Modules, in data-flow order: ``_light`` (background surface, noise, the parts' class),
``_regions`` (regions, holes, cut edges, edge evidence), ``_colour`` (the surround's
colour), ``_shadow`` (a part and its cast shadow in one region), ``_departure`` (the
colour level), ``_split`` (touching parts), ``_fiducials`` (printed ArUco and AprilTag
markers), ``_belt`` (a belt between rails), ``_find`` (the :class:`Scene`), ``_select``
(``at``, the largest part, part masks, frame points).
"""

from ._find import (
    Scene,
    default_min_area,
    find_parts,
    work_area,
)
from ._light import flatten_background
from ._regions import FRAME_MARGIN
from ._select import (
    NEAREST_PART_PX,
    check_in_work_area,
    choose_part,
    frame_points,
    part_at,
    part_mask,
)

__all__ = [
    "FRAME_MARGIN",
    "NEAREST_PART_PX",
    "Scene",
    "check_in_work_area",
    "choose_part",
    "default_min_area",
    "find_parts",
    "flatten_background",
    "frame_points",
    "part_at",
    "part_mask",
    "work_area",
]
