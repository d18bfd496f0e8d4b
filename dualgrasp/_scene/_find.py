"""The scene: a picture's parts, from its segmentation (:func:`find_parts`)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from .._errors import DualGraspError, InvalidParameterError, NoObjectError
from .._types import Part
from ._belt import _belt_band, _on_a_belt, _on_the_belt
from ._colour import (
    CHROMA_SAMPLES,
    MAX_FOREIGN_SHARE,
    SURFACE_QUANTILE,
    BackgroundLight,
    _light_model,
    background_models,
    foreign_share,
    lab_of,
    light_departure,
    shadow_departure,
)
from ._departure import _colour_level
from ._fiducials import _refuse_fiducials
from ._light import (
    _background_residual,
    _curvature_sigma,
    _forget_fits,
    _segment,
    _sure_step,
)
from ._regions import (
    EDGE_FLOOR,
    EDGE_NOISE,
    MAX_FLAT_SHARE,
    MIN_SURROUND_SHARE,
    SURROUND_BAND,
    _carriers,
    _continues_into,
    _cut_edges,
    _edge_evidence,
    _fill_holes,
    _fill_specks,
    _holes,
    _inside_samples,
    _mask_rule,
    _mask_stats,
    _regions,
    _support_holes,
    _surround_ring,
    _surround_share,
)
from ._shadow import _split_shadows
from ._split import TOUCHING, _touching

#: Default ``min_area``: this share of the picture (or the work area), at least
#: ``MIN_AREA_PX`` and at most ``MIN_AREA_MAX_PX``; smaller regions are specks (noise,
#: dust), not parts. The cap keeps a small part of a camera-sized picture a part: a share
#: alone grows with the sensor (6000 px at 12 MP would throw away a 110 x 88 px part).
MIN_AREA_SHARE = 0.0005
MIN_AREA_PX = 16
MIN_AREA_MAX_PX = 1024
#: The picture's noise, for a region's evidence, is read from samples this many px
#: apart (farther than a JPEG block or a smoothing kernel reaches: independent noise).
EVIDENCE_STEP = 8


@dataclass(frozen=True, slots=True)
class Scene:
    """The parts of a picture.

    Attributes
    ----------
    parts : tuple of Part
        Every region of ``min_area`` px or more, in ``id`` order: the parts, then the
        regions that are no part (``Part.not_a_part`` says what failed), each with its
        edge evidence (``Part.edge_share``, ``Part.edge_contrast``).
    labels : (h, w) int32 array
        Over the work area: the connected regions' labels (0 for background); part
        ``id`` is the region ``label_of[id]``, specks are regions of no part.
    label_of : (n,) int32 array
        The region label of each part, by ``id``.
    roi : (x, y, w, h) tuple of int
        The work area (px); the whole picture when none was given. On a belt between
        rails (``_belt_band``), the belt: the parts were looked for there alone, and its
        edges along the rails cut them as the frame does.
    shape : (height, width)
        Of the whole picture.
    edges : (height, width) uint8 or uint16 array
        The grey image in which the parts' edges lie at grey level ``level``: the picture
        itself, its flattened version, or the given mask (0 / 255).
    level : float
        Threshold ``t`` of the segmentation (bright class ``edges > t``).
    min_area : int
        Effective smallest part (px^2).
    flattened : bool
        The background was flattened (uneven lighting).
    smoothed : bool
        Otsu's threshold split the background's noise (a tiny part in a noisy picture):
        the parts were found in the smoothed picture instead, which is then ``edges``
        (see ``_stand_out``).
    layers : tuple of (edges, level)
        The pictures the parts' edges lie in and their levels: the grey level's
        (``edges``, ``level``) first, then one for each part of the colour level (its
        departure map and level).
    layer_of : tuple of int
        Each part's layer, by ``id`` (0: the grey level's); see :meth:`edges_of`.
    """

    parts: tuple[Part, ...]
    labels: NDArray[np.int32]
    label_of: NDArray[np.int32]
    roi: tuple[int, int, int, int]
    shape: tuple[int, int]
    edges: NDArray[np.generic]
    level: float
    min_area: int
    flattened: bool
    smoothed: bool = False
    layers: tuple[tuple[NDArray[np.generic], float], ...] = ()
    layer_of: tuple[int, ...] = ()

    def edges_of(self, part: Part) -> tuple[NDArray[np.generic], float]:
        """The picture in which ``part``'s edges lie, and their level: ``edges`` at
        ``level``, or for a part of the colour level (``_departure``) its departure map
        (``_departure.CODE`` per tolerance) at its own level."""
        if part.id < len(self.layer_of) and self.layer_of[part.id]:
            return self.layers[self.layer_of[part.id]]
        return self.edges, self.level


def work_area(roi: Sequence[int] | None, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """Validate a work area ``(x, y, w, h)`` (px) against a picture of ``shape``.

    Raises
    ------
    InvalidParameterError
        Not four integers, empty or negative, or not inside the picture.
    """
    height, width = shape
    if roi is None:
        return 0, 0, width, height
    values = tuple(roi)
    if len(values) != 4 or not all(
        isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values
    ):
        raise InvalidParameterError("roi must be four integers x,y,w,h (px)")
    x, y, w, h = (int(v) for v in values)
    if x < 0 or y < 0 or w <= 0 or h <= 0:
        raise InvalidParameterError(f"roi {x},{y},{w},{h}: x and y must be >= 0, w and h > 0 (px)")
    if x + w > width or y + h > height:
        raise InvalidParameterError(
            f"roi {x},{y},{w},{h} is not inside the {width} x {height} px picture"
        )
    if w < 3 or h < 3:
        raise InvalidParameterError(f"roi {x},{y},{w},{h} is too small: at least 3 x 3 px")
    return x, y, w, h


def default_min_area(area_px: int) -> int:
    """The default ``min_area`` for a picture or work area of ``area_px`` pixels.

    ``MIN_AREA_SHARE`` of it, at least ``MIN_AREA_PX`` and at most ``MIN_AREA_MAX_PX``
    (a 32 x 32 px region): 154 px at 640 x 480, 960 px at 1600 x 1200, 1024 px from
    about 2 MP up.
    """
    return min(MIN_AREA_MAX_PX, max(MIN_AREA_PX, math.ceil(MIN_AREA_SHARE * area_px)))


def find_parts(
    image: NDArray[np.generic],
    *,
    threshold: int | None = None,
    invert: bool | None = None,
    mask: NDArray[np.generic] | None = None,
    roi: Sequence[int] | None = None,
    min_area: int | None = None,
    colour: NDArray[np.generic] | None = None,
) -> Scene:
    """Segment a picture into parts.

    Parameters
    ----------
    image : (height, width) uint8 or uint16 array
        The grey picture (:func:`dualgrasp.decode_image`).
    threshold, invert
        As in :func:`dualgrasp.segment_image`. With ``threshold`` the threshold is
        global, as given; without it the background is flattened first when it is
        unevenly lit (:func:`flatten_background`), and Otsu's threshold is checked
        against the background's noise: when it splits the noise instead of separating
        parts, the parts are the regions of the smoothed picture that stand out from the
        background (``_stand_out``), or there is none. With ``invert=None`` the polarity
        is the border's, except for a part on a belt between fixtures that hold most of
        the border (``_on_a_belt``): then the other polarity, when it has a part fully in
        view. When a part is still a belt reaching two opposite edges with every other
        part on it (``_belt_band``), the parts are looked for on the belt alone (the
        scene's ``roi``): rails, belt and part are three grey levels, of which one
        threshold of the whole picture makes two classes.
    mask : (height, width) array, optional
        A segmentation made elsewhere; then nothing is thresholded. Part pixels: ``True``
        in a bool mask; the 1s of a mask holding only 0 and 1 (any dtype); otherwise from
        half the range up: ``>= 128`` in uint8, ``>= 32768`` in uint16 (a mask saved as
        JPEG rings; its ringing stays out). Another dtype with other values is
        ``DualGraspError`` (``invalid_input``).
    roi : (x, y, w, h), optional
        The work area (px): only that rectangle is looked at, and its edge cuts parts as
        the frame does.
    min_area : int, optional
        Smallest part (px^2); ``None``: :func:`default_min_area` of the work area.
    colour : (height, width, 3) uint8 or uint16 array, optional
        The picture in colour (BGR, as displayed), when it is one: without a mask, a
        region whose surround is of a foreign colour (neither the background's nor the
        blend of its own with it, ``._colour``) along more than ``MAX_FOREIGN_SHARE`` of
        it is no part (``_refuse_foreign``), and so is a region darker than the
        background whose colour is the background's under less light: a cast shadow.
        ``image`` is its grey conversion.

    Returns
    -------
    Scene
        Its ``parts`` are every region considered: the parts, then those that are no
        part (on a flattened or smoothed picture, an outline off the edges along more
        than ``MAX_FLAT_SHARE`` of it, once, in colour, the holes that are the part's
        own face under other light are filled: ``_fill_shaded_holes``; without a mask,
        a region whose surround is not the
        background but an object: ``_refuse_enclosed``; a region that continues into one
        of those, a fragment: ``_refuse_fragments``; convex parts touching through
        narrow necks: ``_refuse_touching``), listed with what failed. A
        region that is no part and reaches the frame may be the support the parts lie on
        (a sheet, a tray): its holes of ``min_area`` px or more that lie on edges all
        round against it are parts (``_parts_on_supports``).

    Raises
    ------
    NoObjectError
        No part (the picture is uniform, holds only specks, nothing stands out from
        the background's noise, or no region of a flattened or smoothed picture lies on
        edges all round).
    InvalidParameterError, DualGraspError
        A bad ``roi`` (``invalid_parameter``), a mask of another size (``invalid_input``).
    """
    img = np.asarray(image)
    _forget_fits()  # a new picture: its background fits are its own
    shape = (int(img.shape[0]), int(img.shape[1]))
    x0, y0, w, h = work_area(roi, shape)
    crop = img[y0 : y0 + h, x0 : x0 + w]
    flattened = smoothed = False
    noise = 0.0
    uniform: NoObjectError | None = None
    limit = default_min_area(w * h) if min_area is None else int(min_area)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape[:2] != shape or m.ndim != 2:
            raise DualGraspError(
                f"the mask is {_size(m.shape)} but the image is {shape[1]} x {shape[0]} px: "
                "a mask must have the image's size and one channel (an encoded mask in "
                "colour is read as its grey conversion)"
            )
        part_pixels, rule = _mask_rule(m)
        edges: NDArray[np.generic] = np.where(part_pixels, 255, 0).astype(np.uint8)
        level = 127.0
        objects = edges[y0 : y0 + h, x0 : x0 + w] != 0
        if not objects.any():
            raise NoObjectError(f"the mask holds no part pixel ({rule}) in the work area")
        regions = _regions(objects, limit)
    else:
        try:
            objects, flat, level, flattened, smoothed, noise = _segment(crop, threshold, invert)
        except NoObjectError as exc:
            if colour is None or threshold is not None or invert is not None:
                raise
            # Uniform in grey: no region of the grey level, but the colour level may find
            # a part of another colour of the table's grey (raised unless it does).
            uniform = exc
            objects, flat, level = np.zeros(crop.shape, np.bool_), crop, float(crop.flat[0])
        regions = _regions(objects, limit)
        if invert is None and _on_a_belt(regions[1], regions[2], regions[4], limit):
            # The other class is the part: segment again, that polarity given.
            other = bool(objects.flat[0]) == (float(flat.flat[0]) > level)
            again = _segment(crop, threshold, other)
            turned = _regions(again[0], limit)
            if any(not _cut_edges(turned[2], k, w, h) for k in turned[4]):
                objects, flat, level, flattened, smoothed, noise = again
                regions = turned
        band = _belt_band(*regions, limit) if invert is None and threshold is None else None
        if band is not None:
            objects, flat, level, flattened, smoothed, noise, regions = _on_the_belt(
                crop, band, limit
            )
            x0, y0, w, h = x0 + band[0], y0 + band[1], band[2], band[3]
        edges = img
        if flattened or smoothed:
            edges = img.copy()
            edges[y0 : y0 + h, x0 : x0 + w] = flat
    n, labels, stats, centroids, kept = regions
    # The work area as given was thresholded at its own Otsu's threshold unless a mask or
    # a threshold was given, the picture flattened or smoothed, or a belt looked at: the
    # background fit of the surround rule starts from that threshold, known then.
    automatic = mask is None and threshold is None and band is None
    otsu = int(level) if automatic and not (flattened or smoothed) else None
    evidence: dict[int, tuple[float, float | None]] = {}
    refused: dict[int, str] = {}
    veto: NoObjectError | None = uniform
    tinted: NDArray[np.generic] | None = None
    models = None
    cast: dict[int, int] = {}
    enclosed: set[int] = set()
    # Refused for lying against another object (of a foreign colour) or touching one.
    against: set[int] = set()
    sigma = 0.0
    top = float(np.iinfo(img.dtype).max)
    # An edge steps by a few grey levels at least, and in the smoothed picture by more
    # than what the threshold's own choice of pixels makes of its (correlated) noise.
    floor = max(EDGE_FLOOR * top / 255.0, EDGE_NOISE * noise)
    if kept:
        # Every region's evidence, measured against its own surround: the share of its
        # outline on an edge of the picture the threshold was taken in (a given mask's
        # own), and that edge's step. The noise of that picture as given (not smoothed)
        # from the second differences of samples far enough apart to be independent
        # (blind to the parts' level and to a lamp's slope).
        measured = edges[y0 : y0 + h, x0 : x0 + w] if mask is not None else flat
        given = measured if mask is not None else img[y0 : y0 + h, x0 : x0 + w]
        sigma = _curvature_sigma(
            np.asarray(given[::EVIDENCE_STEP, ::EVIDENCE_STEP], dtype=np.float64)
        )
        sure = _sure_step(measured, objects, level, floor)
        # The work area in colour, and the background's colour models (its border band's),
        # read once for the holes of a part's face and the foreign surrounds.
        tinted = (
            None
            if colour is None or mask is not None
            else np.asarray(colour)[y0 : y0 + h, x0 : x0 + w]
        )
        models = None if tinted is None else background_models(tinted, objects)
        evidence = {k: _edge_evidence(measured, labels, stats, k, limit, floor, sure) for k in kept}
        if tinted is not None and models is not None:
            # A part and its cast shadow in one region: the shadow split off first, so
            # that every rule judges the part's own outline, and the shadow is none.
            stats, centroids, cast = _split_shadows(
                tinted,
                models[1],
                measured,
                labels,
                stats,
                centroids,
                kept,
                evidence,
                limit,
                floor,
                sure,
            )
        if flattened or smoothed:
            # A lamp's light that the background fit leaves crosses the threshold too:
            # such a region's outline runs partly (or wholly) across flat picture, not
            # along a part's edge, and its centre of mass is not a part's. Only regions
            # that stand out all round are parts; the others are listed as no part.
            for k in kept:
                share = evidence[k][0]
                if share > MAX_FLAT_SHARE:
                    refused[k] = (
                        f"its outline lies on no edge (a step of {floor:.1f} grey levels) "
                        f"along {share:.0%} of its length, more than {MAX_FLAT_SHARE:.0%}: the "
                        "threshold crosses the lamp's light or the noise there, not a part's edge"
                    )
            _fill_shaded_holes(
                measured,
                labels,
                stats,
                centroids,
                kept,
                refused,
                evidence,
                limit,
                floor,
                sure,
                None if tinted is None or models is None else (tinted, models[1]),
            )
            stats, centroids = _parts_on_supports(
                measured, labels, stats, centroids, kept, refused, evidence, limit, floor
            )
            whole = [k for k in kept if k not in refused and k not in cast]  # a shadow: none
            if not whole:
                # Raised unless the colour level finds a part (below): none vetoes it.
                k = max(kept, key=lambda j: int(stats[j, cv2.CC_STAT_AREA]))
                veto = NoObjectError(
                    f"no part stands out as a whole from the background: none of the "
                    f"{len(kept)} regions of min_area={limit} px or more lies on edges all "
                    f"round; the outline of the largest ({int(stats[k, cv2.CC_STAT_AREA])} px) "
                    f"lies on no edge (a step of {floor:.1f} grey levels) along "
                    f"{evidence[k][0]:.0%} of its length: the threshold crosses the lamp's "
                    "light or the noise there, not a part's edge"
                )
            if smoothed:
                for k in whole:
                    _fill_specks(labels, stats, centroids, k, limit)
        shadows = {j for j in cast if j in kept}
        for j in shadows:
            x, y = int(stats[cast[j], cv2.CC_STAT_LEFT]), int(stats[cast[j], cv2.CC_STAT_TOP])
            refused[j] = (
                "its colour is the background's under less light, and it lay beside a part "
                f"(its box at {x + x0}, {y + y0}) in one region: a cast shadow split off the "
                "part that casts it, not a part"
            )
        if mask is None:
            enclosed = _refuse_enclosed(
                img[y0 : y0 + h, x0 : x0 + w],
                flat,
                objects,
                level,
                labels,
                stats,
                kept,
                refused,
                floor,
                otsu=otsu,
                lit=_pixels_of(labels, stats, cast) if cast else None,
            )
            if tinted is not None:
                before = set(refused)
                shadows |= _refuse_foreign(tinted, models, labels, stats, kept, refused)
                against |= set(refused) - before - shadows
        _refuse_fragments(labels, stats, kept, refused, (x0, y0), enclosed, shadows)
        if mask is None:
            # After the fragments: a part lying beside a marker is no fragment of it.
            _refuse_fiducials(img[y0 : y0 + h, x0 : x0 + w], labels, stats, kept, refused, (x0, y0))
        before = set(refused)
        _refuse_touching(labels, stats, kept, refused, limit)
        against |= set(refused) - before
    layers: list[tuple[NDArray[np.generic], float]] = [(edges, level)]
    measured_in: dict[int, tuple[float, float | None]] = {}
    layer: dict[int, int] = {}
    if colour is not None and automatic and invert is None:
        # The parts the grey level cannot tell from a shade of the table (``_departure``).
        if tinted is None:
            tinted = np.asarray(colour)[y0 : y0 + h, x0 : x0 + w]
            models = background_models(tinted, objects)
        if models is not None:
            work = img[y0 : y0 + h, x0 : x0 + w]
            tint, colour_models = tinted, models

            def beside(new: list[int]) -> set[int]:
                """The regions refused for lying on an object that lie, most of their
                pixels, within ``SURROUND_BAND[1]`` px of a colour-level region: they lay
                on it (its shadow line, its rim), and it is no fragment of them."""
                if not enclosed:
                    return set()
                reach = 2 * SURROUND_BAND[1] + 1
                near = cv2.dilate(
                    np.isin(labels, new).view(np.uint8), np.ones((reach, reach), np.uint8)
                ).view(np.bool_)
                lying = set()
                for j in enclosed:
                    jx, jy, jw, jh, area = (int(v) for v in stats[j])
                    own = labels[jy : jy + jh, jx : jx + jw] == j
                    if 2 * int(np.count_nonzero(near[jy : jy + jh, jx : jx + jw][own])) >= area:
                        lying.add(j)
                return lying

            # The grey level's rules, on the colour level's regions (labels ``new``; the
            # grey-level regions ``taken`` into them are theirs): on the background, of
            # no foreign colour, no piece of an object the grey level refused.
            def judge(
                labels: NDArray[np.int32],
                stats: NDArray[np.int32],
                new: list[int],
                taken: set[int],
            ) -> set[int]:
                verdict: dict[int, str] = {}
                lit = _pixels_of(labels, stats, cast) if cast else None
                _refuse_enclosed(
                    work,
                    flat,
                    objects,
                    level,
                    labels,
                    stats,
                    list(new),
                    verdict,
                    floor,
                    otsu=otsu,
                    lit=lit,
                )
                _refuse_foreign(tint, colour_models, labels, stats, list(new), verdict)
                _refuse_touching(
                    labels, stats, [k for k in new if k not in verdict], verdict, limit
                )
                # A piece of an object the grey level refused, as there; what lies on an
                # object (refused so) is no object of which it could be a piece: that
                # object may be this one, of a colour the grey level took for the table's.
                others = {k: why for k, why in refused.items() if k not in taken}
                listed = [k for k in kept if k in others] + list(new)
                verdict |= others
                _refuse_fragments(
                    labels, stats, listed, verdict, (x0, y0), set(), set(cast) | beside(new)
                )
                return {k for k in new if k in verdict}

            added = _colour_level(
                tinted,
                models[1],
                labels,
                stats,
                centroids,
                kept,
                refused,
                limit,
                img.shape,
                (x0, y0),
                judge,
                against,
            )
            if added is not None:
                stats, centroids, found, picture = added
                for k, (of, at) in found.items():
                    measured_in[k] = of
                    layer[k] = len(layers)
                    layers.append((picture, at))
                veto = None
    if veto is not None:
        raise veto
    if not kept:
        largest = int(stats[1:, cv2.CC_STAT_AREA].max()) if n > 1 else 0
        raise NoObjectError(
            f"no part: the largest region has {largest} px, below min_area={limit} px; "
            "smaller regions are ignored as specks: lower min_area to keep a smaller part"
            + (f" (min_area={largest} keeps this one)" if largest else "")
        )
    # Stable ids: the parts first, then the regions that are no part (so that planning
    # up to max_objects plans parts); each top to bottom, then left to right (by bounding
    # box), then raster order of the labels (OpenCV numbers components in raster order
    # of their first pixel).
    kept.sort(
        key=lambda k: (
            k in refused,
            int(stats[k, cv2.CC_STAT_TOP]),
            int(stats[k, cv2.CC_STAT_LEFT]),
            k,
        )
    )
    parts = []
    for i, k in enumerate(kept):
        bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        cut = _cut_edges(stats, k, w, h)
        share, edge = evidence.get(k, (0.0, None))
        edge_share = None if edge is None else 1.0 - share
        contrast = None if edge is None or sigma <= 0.0 else edge / sigma
        if k in measured_in:
            # Measured in the departure map, in units of its noise.
            flat_share, contrast = measured_in[k]
            edge_share = 1.0 - flat_share
        parts.append(
            Part(
                id=i,
                bbox=(bx + x0, by + y0, bw, bh),
                area=int(stats[k, cv2.CC_STAT_AREA]),
                center_of_mass=(float(centroids[k, 0]) + x0, float(centroids[k, 1]) + y0),
                touches_border=bool(cut),
                cut_edges=tuple(cut),
                not_a_part=refused.get(k),
                edge_share=edge_share,
                edge_contrast=contrast,
            )
        )
    return Scene(
        parts=tuple(parts),
        labels=np.asarray(labels, dtype=np.int32),
        label_of=np.array(kept, dtype=np.int32),
        roi=(x0, y0, w, h),
        shape=shape,
        edges=edges,
        level=level,
        min_area=limit,
        flattened=flattened,
        smoothed=smoothed,
        layers=tuple(layers),
        layer_of=tuple(layer.get(k, 0) for k in kept),
    )


def _fill_shaded_holes(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    kept: list[int],
    refused: dict[int, str],
    evidence: dict[int, tuple[float, float | None]],
    limit: int,
    floor: float,
    sure: float,
    seen: tuple[NDArray[np.generic], BackgroundLight] | None,
) -> None:
    """Fill the holes of the regions refused for their outline that are the part's own
    face under other light (in place: ``labels``, ``stats``, ``centroids``, ``kept``,
    ``refused``, ``evidence``); called when ``refused`` holds those refusals only.

    A hole is a hole only where it shows what surrounds the part. The threshold also cuts
    a highlight or a shadow out of a part's face, a hole whose outline then runs across
    the face, off its edges, and the part is refused for it. Colour tells the two apart
    (``seen``: the work area's colour and the background's light model; ``None``, a grey
    picture: nothing is filled, a highlight as light as the table is a bore there). For a
    region fully in view whose outer outline lies on edges all round, each hole of
    ``min_area`` px or more is one of three things:

    - the surround seen through it, a real hole: its median grey within half the
      region's edge step of the surround's (the ring ``SURROUND_BAND`` px outside the
      outer outline), and of the background's colour under its light
      (:func:`._colour.light_departure` within the background's tolerance);
    - the part's own face under other light (a highlight, a shadow): of the region's
      colour under its light (within the spread of ``SURFACE_QUANTILE`` of the region's
      own pixels);
    - something else (a knife on a sheet): the region carries it and is left as it was.

    When every hole is one of the first two and one at least is the part's face, those
    are filled, with what lies in them and with the region's holes below ``min_area``
    (specks: noise, or what the threshold left of a highlight's rim), and the region is
    judged again on its outer outline and its real holes (``evidence``): a part when that
    passes.
    """
    if seen is None:
        return
    colour, light = seen
    h, w = labels.shape
    for k in [j for j in kept if j in refused]:
        if k not in kept or _cut_edges(stats, k, w, h):
            continue  # filled into a larger one's hole, or cut
        # Its outer outline alone: no hole's area reaches the whole picture's.
        outer, edge = _edge_evidence(picture, labels, stats, k, labels.size, floor, sure)
        if outer > MAX_FLAT_SHARE or edge is None:
            continue  # the outer outline itself is off the edges
        bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        window = labels[by : by + bh, bx : bx + bw]
        grey = np.asarray(picture[by : by + bh, bx : bx + bw])
        _, holes, hole_stats, inside = _holes(window, k)
        inner = np.flatnonzero(inside).tolist()  # the rest is the outside
        # The surround's grey level: the ring outside the outer outline, background only.
        (y0, x0), _, rows, cols = _surround_ring(labels, stats, k, outer=True)
        rows, cols = rows + y0, cols + x0
        on = labels[rows, cols] == 0
        if not on.any():
            continue
        surround = float(np.median(np.asarray(picture)[rows[on], cols[on]]))
        tinted = colour[by : by + bh, bx : bx + bw]
        sample = _inside_samples(
            (window == k).view(np.uint8), int(stats[k, cv2.CC_STAT_AREA]), CHROMA_SAMPLES
        )
        surface = _light_model(lab_of(tinted, *sample), SURFACE_QUANTILE)
        shaded, specks = [], []
        for j in inner:
            if int(hole_stats[j, cv2.CC_STAT_AREA]) < limit:
                specks.append(j)  # noise, or what the threshold left of a highlight's rim
                continue
            hole = holes == j
            rows, cols = np.nonzero(hole)
            pick = np.linspace(0, rows.size - 1, min(rows.size, CHROMA_SAMPLES)).astype(np.intp)
            lab = lab_of(tinted, rows[pick], cols[pick])
            if (
                abs(float(np.median(grey[hole])) - surround) <= 0.5 * abs(edge)
                and float(np.median(light_departure(lab, light))) <= light.tolerance
            ):
                continue  # a real hole
            if float(np.median(light_departure(lab, surface))) > surface.tolerance:
                break  # something else seen through it: a support, not a part
            shaded.append(j)
        else:
            if shaded:
                which = np.zeros(len(hole_stats), dtype=bool)
                which[shaded + specks] = True
                _forget(
                    _fill_holes(labels, stats, centroids, k, holes, which), kept, refused, evidence
                )
                evidence[k] = _edge_evidence(picture, labels, stats, k, limit, floor, sure)
                if evidence[k][0] <= MAX_FLAT_SHARE:
                    del refused[k]


def _forget(
    gone: set[int],
    kept: list[int],
    refused: dict[int, str],
    evidence: dict[int, tuple[float, float | None]],
) -> None:
    """Drop the regions ``gone`` (taken into another) from ``kept``, ``refused`` and
    ``evidence``, in place."""
    kept[:] = [j for j in kept if j not in gone]
    for j in gone:
        refused.pop(j, None)
        evidence.pop(j, None)


def _parts_on_supports(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    kept: list[int],
    refused: dict[int, str],
    evidence: dict[int, tuple[float, float | None]],
    limit: int,
    floor: float,
) -> tuple[NDArray[np.int32], NDArray[np.float64]]:
    """Give the parts that lie on a region that is no part their own regions (in place:
    ``labels``, ``kept``, ``refused``, ``evidence``; the grown statistics returned).

    One threshold of the picture makes two classes, and the border's class the
    background; a sheet, a tray or a light box under the parts is a third level, which
    falls into the parts' class: the "part" is then the support, whose outline runs
    partly across flat picture or along the frame (no part), and the real parts are its
    holes. A support continues beyond the view (it reaches the frame); a region that is
    no part fully in view may be a part that its own light cut, whose holes are its own.
    So every hole of ``min_area`` px or more of a region that is no part and reaches the
    frame is judged against that region as its surround (:func:`_support_holes`), with
    the same evidence and the same rule as every region of the picture: a part when its
    outline lies on edges all round. What lies inside it (print, a bore's rim) is the
    part's. The largest support first, so that a support nested in a hole of another is
    the other's part's.
    """
    h, w = labels.shape
    for k in sorted(refused, key=lambda j: (-int(stats[j, cv2.CC_STAT_AREA]), j)):
        if k not in kept:
            continue  # inside a part found on a larger support
        if not _cut_edges(stats, k, w, h):
            # Fully in view: a part that the threshold or its light cut (a key's
            # highlights), whose holes are its own (a bore, print).
            continue
        for origin, mask, share, edge in _support_holes(picture, labels, stats, k, limit, floor):
            if edge is None or share > MAX_FLAT_SHARE:
                continue
            ox, oy = int(origin[0]), int(origin[1])
            window = labels[oy : oy + mask.shape[0], ox : ox + mask.shape[1]]
            nested = {int(v) for v in np.unique(window[mask])} - {0}
            new = int(stats.shape[0])
            window[mask] = new
            row, centre = _mask_stats(mask, (ox, oy))
            stats = np.vstack((stats, row[None, :]))
            centroids = np.vstack((centroids, [centre]))
            _forget(nested, kept, refused, evidence)
            kept.append(new)
            evidence[new] = (share, edge)
    return stats, centroids


def _refuse_enclosed(
    picture: NDArray[np.generic],
    segmented: NDArray[np.generic],
    objects: NDArray[np.bool_],
    level: float,
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    kept: list[int],
    refused: dict[int, str],
    floor: float,
    *,
    otsu: int | None = None,
    lit: NDArray[np.bool_] | None = None,
) -> set[int]:
    """List as no part (in ``refused``) every region of ``kept`` that does not lie on the
    background: the ring ``SURROUND_BAND`` px outside its outline in ``picture`` (the work
    area as given) is the background's (:func:`_surround_share`) over less than
    ``MIN_SURROUND_SHARE`` of it, and what it lies on, its carrier (:func:`_carriers`),
    has an edge in ``segmented`` (the picture the threshold ``level`` was taken in): a
    step of ``floor`` grey levels at least somewhere along its outer outline, and does
    not reach the work area's edge (what does is of the border: the background).

    Blob analysis takes a connected region of the object class as an object when it
    lies on the background; a threshold also cuts out what lies *on* an object: a
    card's print, a label, letters engraved in a key, a die's pips are regions of the
    object class whose surround is the object (of the background's class at that
    threshold, not of its grey level). The background is the robust surface fitted
    from the border (:func:`._light._background_residual`); a belt between rails is the
    work area there, and its own background. A lamp's light that the surface does not
    follow is off it as a carrier is, but has no edge.

    ``otsu``: Otsu's threshold of ``picture`` when the caller has it (the fit starts
    from its classes), computed here otherwise. ``lit``: the pixels known to be the
    background under less light (the shadows split off the parts, :mod:`._shadow`),
    which are the background in a surround. Returns the regions it refused.
    """
    found: set[int] = set()
    if not kept:
        return found
    # The polarity the segmentation took: the object class is the bright one or not.
    dark_parts = bool(objects.flat[0]) != (float(segmented.flat[0]) > level)
    model = _background_residual(picture, dark_parts, otsu)
    if model is None:
        return found
    carriers: tuple[NDArray[np.int32], NDArray[np.int32]] | None = None
    edge_of: dict[int, float | None] = {}
    for k in kept:
        if k in refused:
            continue
        # (Whether the share reaches MIN_SURROUND_SHARE is asked: the exact share only
        # when it does not, for the reason.)
        share = _surround_share(picture, labels, stats, k, model, MIN_SURROUND_SHARE, lit)
        if share is None or share >= MIN_SURROUND_SHARE:
            continue
        if carriers is None:
            carriers = _carriers(picture, labels, model)
        held, held_stats = carriers
        c = _carrier_of(labels, stats, k, held)
        if c == 0 or _cut_edges(held_stats, c, held.shape[1], held.shape[0]):
            # None, or one that reaches the work area's edge: of the border, which is the
            # background (a belt between rails, a second board of the table).
            continue
        if c not in edge_of:
            # Its outer outline only (holes of the whole work area's size are none): the
            # region and its neighbours are holes of the carrier.
            edge_of[c] = _edge_evidence(segmented, held, held_stats, c, held.size + 1, floor)[1]
        step = edge_of[c]
        if step is None or step < floor:
            continue  # off the background under a smooth light: no object under it
        refused[k] = (
            f"what surrounds it ({SURROUND_BAND[0]} to {SURROUND_BAND[1]} px outside its "
            f"outline) is the background along only {share:.0%} of it, less than "
            f"{MIN_SURROUND_SHARE:.0%}, and what it lies on has an edge (a step of {step:.0f} "
            "grey levels): it lies on another object (a print, a label, letters or a mark on "
            "a part), not on the background"
        )
        found.add(k)
    return found


def _refuse_foreign(
    colour: NDArray[np.generic],
    models: tuple[tuple[NDArray[np.float64], float], BackgroundLight] | None,
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    kept: list[int],
    refused: dict[int, str],
) -> set[int]:
    """List as no part (in ``refused``) every region of ``kept`` fully in the work area
    whose surround in ``colour`` (the work area's) is of a foreign colour along more
    than ``MAX_FOREIGN_SHARE`` of it (:func:`._colour.foreign_share`): it lies against
    another object, most often the rest of a coloured object that the grey threshold
    cut apart (a key's bow, a coin's rim, a jigsaw piece's face), whose grey is the
    background's; and, first, every such region darker than the background whose colour
    is the background's under less light (:func:`._colour.shadow_departure` within the
    background's tolerance): a cast shadow, which the grey threshold takes as a region
    beside the part that casts it. A region reaching the work area's edge is left to
    the cut rule (and may be a support). ``models``: the background's
    (:func:`._colour.background_models`; ``None``, no background in the border band,
    nothing refused). Returns the shadows."""
    h, w = labels.shape
    shadows: set[int] = set()
    todo = [k for k in kept if k not in refused and not _cut_edges(stats, k, w, h)]
    if not todo or models is None:
        return shadows
    model, light = models
    for k in todo:
        off = shadow_departure(colour, labels, stats, k, light)
        if off is not None and off <= light.tolerance:
            refused[k] = (
                f"its colour is the background's under less light (it departs from that "
                f"by {off:.1f}, within the background's own spread of {light.tolerance:.1f} "
                "Delta E): a cast shadow, not a part"
            )
            shadows.add(k)
            continue
        share = foreign_share(colour, labels, stats, k, model, light)
        if share is None or share <= MAX_FOREIGN_SHARE:
            continue
        refused[k] = (
            f"what surrounds it ({SURROUND_BAND[0]} to {SURROUND_BAND[1]} px outside its "
            f"outline) is of another colour than the background's and its own along "
            f"{share:.0%} of it, more than {MAX_FOREIGN_SHARE:.0%}: it lies against another "
            "object (the rest of an object the grey threshold cut apart, or a part "
            "touching it), not on the background alone"
        )
    return shadows


def _refuse_fragments(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    kept: list[int],
    refused: dict[int, str],
    origin: tuple[int, int],
    enclosed: set[int],
    shadows: set[int],
) -> None:
    """List as no part (in ``refused``) every region of ``kept`` that continues into a
    region already refused (:func:`._regions._continues_into`): a fragment of an object
    the threshold cut apart, not a whole part on the background. ``origin`` is the work
    area's corner (px), for the text.

    A region is no fragment of what lies on it: a region refused for lying on an object
    (``enclosed``, :func:`_refuse_enclosed`) whose bounding box lies within this region's
    is print on this region (a key's engraved letters beside the bow's polished face they
    lie on), not the rest of an object this region is a piece of; it is not counted. Nor
    is a cast shadow (``shadows``, :func:`_refuse_foreign`): it lies beside the part that
    casts it."""
    before = {k for k in kept if k in refused and k not in shadows}
    for k in kept:
        if k in refused:
            continue
        own = {j for j in enclosed if _box_within(stats, j, k)}
        j = _continues_into(labels, stats, k, before - own)
        if j is None:
            continue
        x, y = (
            int(stats[j, cv2.CC_STAT_LEFT]) + origin[0],
            int(stats[j, cv2.CC_STAT_TOP]) + origin[1],
        )
        refused[k] = (
            f"it continues, within {SURROUND_BAND[1]} px of its outline, into a region that "
            f"is no part ({int(stats[j, cv2.CC_STAT_AREA])} px, its box at {x}, {y}): a "
            "fragment of a larger object that the threshold cut apart (along print, shading "
            "or texture), not a whole part on the background"
        )


def _pixels_of(
    labels: NDArray[np.int32], stats: NDArray[np.int32], regions: Iterable[int]
) -> NDArray[np.bool_]:
    """The pixels of ``regions`` (labels) as a mask over ``labels``."""
    found = np.zeros(labels.shape, dtype=bool)
    for j in regions:
        bx, by = int(stats[j, cv2.CC_STAT_LEFT]), int(stats[j, cv2.CC_STAT_TOP])
        bw, bh = int(stats[j, cv2.CC_STAT_WIDTH]), int(stats[j, cv2.CC_STAT_HEIGHT])
        found[by : by + bh, bx : bx + bw] |= labels[by : by + bh, bx : bx + bw] == j
    return found


def _box_within(stats: NDArray[np.int32], j: int, k: int) -> bool:
    """Whether region ``j``'s bounding box lies within region ``k``'s."""
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    jx, jy = int(stats[j, cv2.CC_STAT_LEFT]), int(stats[j, cv2.CC_STAT_TOP])
    return (
        bx <= jx
        and by <= jy
        and jx + int(stats[j, cv2.CC_STAT_WIDTH]) <= bx + int(stats[k, cv2.CC_STAT_WIDTH])
        and jy + int(stats[j, cv2.CC_STAT_HEIGHT]) <= by + int(stats[k, cv2.CC_STAT_HEIGHT])
    )


def _refuse_touching(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    kept: list[int],
    refused: dict[int, str],
    limit: int,
) -> None:
    """List as touching parts (in ``refused``, the text beginning with
    :data:`._split.TOUCHING`) every region of ``kept`` that is convex pieces of ``limit``
    px or more touching through narrow necks (:func:`._split._touching`): grasped as one
    part, its contacts and centre of mass would be none of theirs."""
    h, w = labels.shape
    for k in kept:
        if k in refused:
            continue
        bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        x0, y0 = max(bx - 1, 0), max(by - 1, 0)
        x1, y1 = min(bx + bw + 1, w), min(by + bh + 1, h)
        mask = np.ascontiguousarray((labels[y0:y1, x0:x1] == k).view(np.uint8))
        found = _touching(mask, limit, (x0 == 0, y0 == 0, x1 == w, y1 == h))
        if found is None:
            continue
        refused[k] = TOUCHING + (
            f"{found.pieces} convex pieces of {limit} px or more, peaks of the distance "
            f"transform apart, meet through necks narrower than half their widths (the "
            f"widest {found.neck:.0f} px, the thinner piece of that pair {found.thinner:.0f} "
            "px wide): parts that touch, to be split (a mask, or moved apart), not one part"
        )


def _carrier_of(
    labels: NDArray[np.int32], stats: NDArray[np.int32], k: int, held: NDArray[np.int32]
) -> int:
    """The carrier (a label of ``held``, 0 for none) that holds most of the ring
    ``SURROUND_BAND`` px outside region ``k``."""
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    h, w = labels.shape
    pad = SURROUND_BAND[1] + 1
    x0, y0 = max(bx - pad, 0), max(by - pad, 0)
    x1, y1 = min(bx + bw + pad, w), min(by + bh + pad, h)
    region = (labels[y0:y1, x0:x1] == k).view(np.uint8)
    far = np.ones((2 * SURROUND_BAND[1] + 1,) * 2, np.uint8)
    near = np.ones((2 * SURROUND_BAND[0] + 1,) * 2, np.uint8)
    ring = cv2.subtract(cv2.dilate(region, far), cv2.dilate(region, near)).astype(bool)
    found = held[y0:y1, x0:x1][ring]
    found = found[found > 0]
    if found.size == 0:
        return 0
    return int(np.argmax(np.bincount(found)))


def _size(shape: tuple[int, ...]) -> str:
    if len(shape) < 2:
        return f"of shape {shape}"
    extra = f" x {shape[2]} channels" if len(shape) > 2 else ""
    return f"{shape[1]} x {shape[0]} px{extra}"
