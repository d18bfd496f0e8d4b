"""Typed parameters and results shared by the pipeline stages.

Conventions (coordinates, signs, units) are documented once in ``docs/conventions.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ._calibration import Calibration
from ._errors import InvalidParameterError
from ._keepout import Zone, normalize_zones, scale_zones

__all__ = [
    "LENGTH_PARAMETERS",
    "PROFILE_DEFAULTS",
    "Alternative",
    "Boundary",
    "Candidates",
    "Contact",
    "ContactRegion",
    "GraspParams",
    "GraspResult",
    "Normals",
    "Part",
    "PlaneFrame",
    "Quality",
    "ReasonCode",
    "SearchOutcome",
    "SearchStats",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
Condition = Literal["polygon", "cross"]


#: Why a result has ``found`` False, machine-readable (``GraspResult.reason_code``): stable
#: codes, listed in docs/scenes.md and the OpenAPI.
ReasonCode = Literal[
    "no_object",
    "part_truncated",
    "no_candidates",
    "no_force_closure",
    "below_quality_floor",
    "not_significant",
    "search_exhausted",
    "not_a_part",
    "parts_touching",
    # The cell's constraints: keep_out, max_span, min_region.
    "keep_out",
    "beyond_reach",
    "regions_too_small",
]

Profile = Literal["robust", "paper"]
#: Most next best grasps a result lists (``GraspParams.alternatives``).
MAX_ALTERNATIVES = 8
Select = Literal["best", "first"]
Objects = Literal["largest", "all"]
Truncated = Literal["refuse", "allow"]
#: An edge of the picture or of the work area.
Edge = Literal["left", "top", "right", "bottom"]

#: The values a profile gives to the parameters left unset (``None``).
PROFILE_DEFAULTS: dict[str, dict[str, object]] = {
    # The paper's experiments (section 4): 11-point tangent fits on the raw pixels, fit
    # error below 1, the Appendix search, no quality floor.
    "paper": {
        "neighbors": 10,
        "max_fit_error": 1.0,
        "select": "first",
        "min_quality": 0.0,
        "contact_tolerance": 0.0,
        "min_contact_distance": 0.0,
        "finger_width": 0.0,
    },
    # Sub-pixel, size-scaled normals (None: sized from the part) and the best group, for
    # a real hand (docs/robust.md, "The hand" and "The floor"): each finger lands within
    # 2 px of where it is aimed (a pixel either side of the picture that placed it), a
    # fingertip is 2 px wide, two fingers' centres are at least 10 px apart, and a grasp
    # must resist, in every direction, a tenth of the fingers' total force.
    "robust": {
        "neighbors": None,
        "max_fit_error": None,
        "select": "best",
        "min_quality": 0.1,
        "contact_tolerance": 2.0,
        "min_contact_distance": 10.0,
        "finger_width": 2.0,
    },
}


@dataclass(frozen=True, slots=True)
class GraspParams:
    """Parameters of the planner.

    A parameter left ``None`` takes its profile's value; the result carries the
    effective parameters (:attr:`GraspResult.params`), with every value filled in, so a
    logged result can be reproduced.

    Parameters
    ----------
    profile : {"robust", "paper"}
        ``"paper"``: everything as in the paper's experiments (section 4), the Appendix
        search. ``"robust"``: sub-pixel boundary, normals fitted over a window that
        scales with the part, best-quality selection and a quality floor.
    neighbors : int or None
        ``n`` of paper section 3.2: the tangent at ``P_i`` is fitted to ``P[i-a] .. P[i+b]``,
        ``a = n // 2``, ``b = n - a`` (``n + 1`` points). Even, 2 to 200. Robust profile:
        chosen from the part's size when ``None``.
    max_fit_error : float or None
        Threshold ``e_r`` on the tangent fit error ``e_i``, in its profile's unit (px^2 for
        the paper's fit, degrees of bend for the robust one; see :class:`Normals`);
        points at or above it are not candidates.
    margin : float
        Security margin in ``[0, 1)``: a group is accepted only if its Ferrari-Canny
        ``epsilon`` is at least ``margin``. 0 accepts every strict force closure.
    select : {"best", "first"} or None
        ``"first"``: the paper's Appendix (first group in the ``d`` order). ``"best"``:
        the group of highest ``epsilon``.
    min_quality : float or None
        A grasp is returned only when its ``epsilon`` over the contact regions (see
        ``contact_tolerance``) reaches this floor, in ``[0, 1)``: the share of the
        fingers' total force that the grasp resists in every direction, wherever each
        finger lands in its region. Robust profile: 0.1 (``docs/robust.md``, "The
        floor"); the paper profile uses 0.
    contact_tolerance : float or None
        The hand's placement precision: how far each finger may land from its contact,
        along the boundary (px, or mm with a ``calibration``), while the grasp must still
        reach ``min_quality`` (``docs/robust.md``, "The hand"). Robust profile: 2 px (with
        a ``calibration``, the length 2 px cover in the part's plane), at least
        ``finger_width``; the paper profile uses 0.
    min_contact_distance : float or None
        Smallest distance between any two contacts (px, or mm with a ``calibration``), at
        least ``finger_width`` (two fingertips are two bodies); applied inside the
        search. Robust profile: 10 px (pixel footprints with a ``calibration``); the
        paper profile uses 0.
    com_inside : bool
        Require the centre of mass strictly inside the quadrilateral of the contacts
        (parts that are lifted); applied inside the search.
    threshold : int or None
        Fixed grey-level threshold (in the image's own range, 0-255 or 0-65535);
        ``None`` selects Otsu's threshold.
    invert : bool or None
        ``None`` decides the polarity from the image border (the class that dominates
        the border is background); ``False`` takes the bright class as the object,
        ``True`` the dark class.
    objects : {"largest", "all"}
        Which parts of a picture are planned. ``"largest"``: the largest part fully in
        view (only when every part is cut by the frame, the largest cut one, which is
        then refused unless ``truncated="allow"``). ``"all"``: every part, in ``id``
        order (top to bottom, then left to right), up to ``max_objects``.
    truncated : {"refuse", "allow"}
        A part cut by the picture's frame or the work area's edge (``touches_border``):
        ``"refuse"`` answers ``found: false`` with ``reason_code: "part_truncated"``;
        ``"allow"`` plans it on its visible boundary (the cut itself is never a contact;
        its centre of mass is only that of the visible region).
    min_area : int or None
        Smallest part (px^2); smaller regions are specks, not parts. ``None``: 0.05 % of
        the picture (or of the work area), at least 16 px and at most 1024 px.
    max_objects : int
        Most parts listed and planned with ``objects="all"`` (1 to 1024); the first ones
        in ``id`` order, and the answer says ``objects_truncated``.
    calibration : Calibration or None
        How the camera sees the part's plane (:class:`dualgrasp.Calibration`): with one,
        the boundary is mapped into the plane before the normals and everything after is
        computed on the part's true shape; contacts gain their position and normal in the
        plane (mm) and the length parameters (``contact_tolerance``,
        ``min_contact_distance``, ``finger_width``) are in mm. ``None``: pixels.
    finger_width : float or None
        Width of a fingertip (px, or mm with a ``calibration``), >= 0: a contact closer
        than this along the boundary to a corner (a point whose tangent fit is rejected)
        or to another contact is not used, and the contact regions are at least this
        long. Robust profile: 2 px (pixel footprints with a ``calibration``); the paper
        profile uses 0.
    keep_out : tuple of zones
        Keep-out zones (``docs/conventions.md``, "Keep-out zones"): each a rectangle
        ``(x, y, w, h)`` (``w, h > 0``) or a simple polygon ``((x, y), ...)`` of 3 to 256
        vertices, in px (mm in the part's plane with a ``calibration``), at most 64. No
        contact, nor the fingertip's disc of diameter ``finger_width`` about it, overlaps a
        zone; the grasp is searched among the points left. A zone wholly outside the
        picture is refused.
    max_span : float or None
        The hand's reach: no two contacts farther apart than this (px, or mm with a
        ``calibration``), > 0; applied inside the search. ``None``: no limit.
    min_region : float
        Smallest independent contact region (``docs/robust.md``, "Independent contact
        regions") the grasp must have at every contact, as arc length along the boundary
        (px, or mm with a ``calibration``), >= 0: the best grasp whose four regions are all
        at least this long is returned. 0: any.
    contact_regions : bool
        Compute each contact's independent region (``Contact.region``; ``docs/robust.md``,
        "Independent contact regions"). Its cost grows with the regions' lengths (a few
        ms on a 600 px part, seconds on a part of tens of thousands of boundary points),
        so it is asked for; ``min_region > 0`` computes them anyway.
    alternatives : int
        How many next best grasps to return besides the grasp (0 to 8), in
        :attr:`GraspResult.alternatives`: each meets everything the grasp meets (force
        closure, the hand's constraints, significance, ``min_quality``) and differs from
        the grasp and from every alternative before it by at least one contact farther
        than ``contact_tolerance`` from all of that one's contacts, in order of region
        epsilon; fewer when the search's distinct optima hold no more. For the planned
        part only (not each part of ``objects="all"``).
    """

    profile: Profile = "robust"
    neighbors: int | None = None
    max_fit_error: float | None = None
    margin: float = 0.0
    select: Select | None = None
    min_quality: float | None = None
    contact_tolerance: float | None = None
    min_contact_distance: float | None = None
    com_inside: bool = False
    threshold: int | None = None
    invert: bool | None = None
    objects: Objects = "largest"
    truncated: Truncated = "refuse"
    min_area: int | None = None
    max_objects: int = 64
    calibration: Calibration | None = None
    finger_width: float | None = None
    # The cell's constraints.
    keep_out: tuple[Zone, ...] = ()
    max_span: float | None = None
    min_region: float = 0.0
    contact_regions: bool = False
    # The next best grasps.
    alternatives: int = 0

    def __post_init__(self) -> None:
        if self.profile not in PROFILE_DEFAULTS:
            raise InvalidParameterError('profile must be "robust" or "paper"')
        if self.neighbors is not None:
            if isinstance(self.neighbors, bool) or not isinstance(self.neighbors, int):
                raise InvalidParameterError("neighbors must be an integer")
            if not 2 <= self.neighbors <= 200 or self.neighbors % 2:
                raise InvalidParameterError("neighbors must be an even integer from 2 to 200")
        if self.max_fit_error is not None and not (
            _is_number(self.max_fit_error) and self.max_fit_error > 0
        ):
            raise InvalidParameterError("max_fit_error must be a finite number > 0")
        if not (_is_number(self.margin) and 0.0 <= self.margin < 1.0):
            raise InvalidParameterError("margin must be in [0, 1)")
        if self.select is not None and self.select not in ("best", "first"):
            raise InvalidParameterError('select must be "best" or "first"')
        if self.min_quality is not None and not (
            _is_number(self.min_quality) and 0.0 <= self.min_quality < 1.0
        ):
            raise InvalidParameterError("min_quality must be in [0, 1)")
        if self.contact_tolerance is not None and not (
            _is_number(self.contact_tolerance) and 0.0 <= self.contact_tolerance <= 1e6
        ):
            raise InvalidParameterError(
                "contact_tolerance must be a number from 0 to 1e6 (px, or mm with a calibration)"
            )
        if self.min_contact_distance is not None and not (
            _is_number(self.min_contact_distance) and self.min_contact_distance >= 0
        ):
            raise InvalidParameterError("min_contact_distance must be a finite number >= 0")
        if not isinstance(self.com_inside, bool):
            raise InvalidParameterError("com_inside must be a boolean")
        if self.threshold is not None and (
            isinstance(self.threshold, bool)
            or not isinstance(self.threshold, int)
            or not 0 <= self.threshold <= 65535
        ):
            raise InvalidParameterError("threshold must be an integer from 0 to 65535")
        if self.invert is not None and not isinstance(self.invert, bool):
            raise InvalidParameterError("invert must be a boolean")
        if self.objects not in ("largest", "all"):
            raise InvalidParameterError('objects must be "largest" or "all"')
        if self.truncated not in ("refuse", "allow"):
            raise InvalidParameterError('truncated must be "refuse" or "allow"')
        if self.min_area is not None and (
            isinstance(self.min_area, bool)
            or not isinstance(self.min_area, int)
            or not 1 <= self.min_area <= 1 << 40
        ):
            raise InvalidParameterError("min_area must be a positive integer (px)")
        if (
            isinstance(self.max_objects, bool)
            or not isinstance(self.max_objects, int)
            or not 1 <= self.max_objects <= 1024
        ):
            raise InvalidParameterError("max_objects must be an integer from 1 to 1024")
        if self.calibration is not None and not isinstance(self.calibration, Calibration):
            raise InvalidParameterError("calibration must be a Calibration")
        if self.finger_width is not None and not (
            _is_number(self.finger_width) and 0.0 <= self.finger_width <= 1e6
        ):
            raise InvalidParameterError("finger_width must be a finite number >= 0")
        if (
            isinstance(self.alternatives, bool)
            or not isinstance(self.alternatives, int)
            or not 0 <= self.alternatives <= MAX_ALTERNATIVES
        ):
            raise InvalidParameterError(
                f"alternatives must be an integer from 0 to {MAX_ALTERNATIVES}"
            )
        self._check_cell()

    def _check_cell(self) -> None:
        """The cell's constraints: zones normalised to tuples of floats."""
        object.__setattr__(self, "keep_out", normalize_zones(self.keep_out))
        if self.max_span is not None and not (
            _is_number(self.max_span) and 0.0 < self.max_span <= 1e6
        ):
            raise InvalidParameterError(
                "max_span must be a number > 0 and <= 1e6 (px, or mm with a calibration)"
            )
        if not (_is_number(self.min_region) and 0.0 <= self.min_region <= 1e6):
            raise InvalidParameterError(
                "min_region must be a number from 0 to 1e6 (px, or mm with a calibration)"
            )
        if not isinstance(self.contact_regions, bool):
            raise InvalidParameterError("contact_regions must be a boolean")

    def with_profile_defaults(self, **auto: object) -> GraspParams:
        """These parameters with every ``None`` filled from the profile (or ``auto``)."""
        values: dict[str, Any] = {}
        for name, default in PROFILE_DEFAULTS[self.profile].items():
            if getattr(self, name) is None:
                values[name] = auto.get(name, default)
        return replace(self, **values) if values else self


def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and bool(np.isfinite(float(x)))


@dataclass(frozen=True, slots=True)
class Boundary:
    """An ordered, closed outer boundary with the object on its right (positive area).

    Attributes
    ----------
    points : (m, 2) float64 array
        ``(x, y)`` in image pixel coordinates, one point per step, no duplicates.
    center_of_mass : (2,) float64 array
        Centre of mass ``c`` (px): region moments with holes excluded, the polygon's area
        centroid for a boundary given as points, or the caller's override.
    area : float
        Area of the part (px^2), holes excluded.
    orientation_reversed : bool
        True when the input boundary ran the other way and was reversed.
    image_shape : tuple of int or None
        ``(height, width)`` of the source image, ``None`` for a boundary given as points.
    on_frame : (m,) bool array or None
        Per point, True where the boundary is not a surface of the part but the picture's
        frame or the work area's edge that cuts it; such points are never candidates.
        ``None``: every point is a surface.
    """

    points: FloatArray
    center_of_mass: FloatArray
    area: float
    orientation_reversed: bool = False
    image_shape: tuple[int, int] | None = None
    on_frame: NDArray[np.bool_] | None = None


@dataclass(frozen=True, slots=True)
class Normals:
    """Per boundary point: unit inward normal and tangent fit error (paper section 3.2).

    Attributes
    ----------
    normals : (m, 2) float64 array
        Unit inward normals ``n_i``.
    fit_error : (m,) float64 array
        Fit error ``e_i``: px^2 as defined in :func:`dualgrasp.fit_normals` (paper
        profile), or the bend in degrees of :func:`dualgrasp.fit_normals_adaptive`
        (robust profile, ``docs/robust.md``).
    """

    normals: FloatArray
    fit_error: FloatArray


@dataclass(frozen=True, slots=True)
class Candidates:
    """Candidate contacts in the paper's search order (``d`` increasing, then index).

    Attributes
    ----------
    index : (k,) intp array
        Boundary index of each candidate.
    wrench : (k, 3) float64 array
        ``(n_x, n_y, tau / rho)``: the stored values on which every predicate is exact.
    torque : (k,) float64 array
        ``tau = p x n`` (px).
    dual : (k, 2) float64 array
        Dual points ``(-n_y / tau, n_x / tau)`` (1/px).
    sign : (k,) int8 array
        Torque sign, +1 or -1.
    d : (k,) float64 array
        Distance of the dual point to the origin, ``1 / |tau|`` (1/px).
    torque_scale : float
        ``rho`` (px).
    at_infinity : int
        Points that passed the fit filter but whose normal line passes through the centre
        of mass exactly (dual point at infinity); not candidates.
    """

    index: IntArray
    wrench: FloatArray
    torque: FloatArray
    dual: FloatArray
    sign: NDArray[np.int8]
    d: FloatArray
    torque_scale: float
    at_infinity: int = 0

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def subset(self, keep: IntArray) -> Candidates:
        """The candidates at positions ``keep``, in that order (the torque scale and the
        count at infinity are the whole set's)."""
        return Candidates(
            index=self.index[keep],
            wrench=self.wrench[keep],
            torque=self.torque[keep],
            dual=self.dual[keep],
            sign=self.sign[keep],
            d=self.d[keep],
            torque_scale=self.torque_scale,
            at_infinity=self.at_infinity,
        )


@dataclass(frozen=True, slots=True)
class SearchOutcome:
    """What the search found, in positions of the candidate order.

    Attributes
    ----------
    group : tuple of int or None
        Four positions into :class:`Candidates` (ascending), ``None`` when no group holds.
    condition : {"polygon", "cross"} or None
    tested : int
        Candidates examined, i.e. the length of the prefix of the order in which the group
        was found (all candidates when none was).
    tested_positive, tested_negative : int
        How many of the tested candidates have a positive / negative torque sign.
    exhausted : bool
        The search stopped at its work bound (``dualgrasp._search.MAX_SCAN_ELEMENTS``)
        before deciding: ``group`` is None, yet a group may exist beyond ``tested``.
    """

    group: tuple[int, int, int, int] | None
    condition: Condition | None
    tested: int
    tested_positive: int
    tested_negative: int
    exhausted: bool = False


@dataclass(frozen=True, slots=True)
class ContactRegion:
    """A contact's independent region: the stretch of boundary its finger may land on.

    Any four points, one in each of the grasp's four regions, are in force closure with
    Ferrari-Canny epsilon at least ``min_quality`` (``docs/robust.md``, "Independent
    contact regions"). The stretch runs along the boundary's direction of travel from
    ``start_index`` to ``end_index`` (through index 0 when ``start_index > end_index``).

    Attributes
    ----------
    start_index, end_index : int
        Boundary indices of its first and last point.
    start, end : float
        Their arc positions along the boundary from its point 0 (px; mm in the part's
        plane with a calibration).
    length : float
        Arc length from ``start`` to ``end`` along the stretch (px; mm with a calibration);
        0 for a single point.
    start_point, end_point : (x, y)
        The end points in the picture (px).
    """

    start_index: int
    end_index: int
    start: float
    end: float
    length: float
    start_point: tuple[float, float]
    end_point: tuple[float, float]


@dataclass(frozen=True, slots=True)
class Contact:
    """One finger: where it touches and how it pushes.

    ``point`` and ``normal`` are in the picture (px); with a calibration, ``world_point``
    (mm) and ``world_normal`` (unit, inward) are in the part's plane and ``dual`` is in
    1/mm (``docs/conventions.md``).
    """

    index: int
    point: tuple[float, float]
    normal: tuple[float, float]
    dual: tuple[float, float]
    sign: int
    world_point: tuple[float, float] | None = None
    world_normal: tuple[float, float] | None = None
    #: The contact's independent region, None when not computed.
    region: ContactRegion | None = None


@dataclass(frozen=True, slots=True)
class Quality:
    """Quality of the grasp returned.

    Attributes
    ----------
    epsilon : float
        Ferrari-Canny epsilon of the four contacts (dimensionless).
    torque_scale : float
        ``rho`` (px; mm with a calibration) of the wrenches.
    region_epsilon : float
        The smallest epsilon with each finger anywhere within ``contact_tolerance`` of its
        contact, and at the worst such placement no more than its normals, drawn within
        their measured uncertainty, reach with 95 % confidence (``docs/robust.md``, "The
        floor"); what ``min_quality`` is compared with.
    noise_px : float
        Measured noise of the boundary (px): how far its points stray from a smooth curve
        (:func:`dualgrasp.boundary_noise`), the measurement behind ``normal_sigma_deg``.
        0 in the paper profile (not measured).
    closure_probability : float
        The significance of the grasp: the share of draws of its four normals, each
        turned within its measured uncertainty, that stay in force closure
        (``docs/robust.md``, "Significance"); a grasp is returned only when it is at
        least 0.95. 1 in the paper profile (normals taken as exact); 0 without a grasp.
    normal_sigma_deg : float
        Measured uncertainty of the grasp's normals: the largest standard deviation
        (degrees) of the four contacts' fitted normal directions, from the boundary's
        noise and each fit window's length. 0 in the paper profile and without a grasp.
    """

    epsilon: float
    torque_scale: float
    region_epsilon: float = 0.0
    noise_px: float = 0.0
    closure_probability: float = 0.0
    normal_sigma_deg: float = 0.0


@dataclass(frozen=True, slots=True)
class Alternative:
    """A next best grasp (:attr:`GraspParams.alternatives`): the same fields as the
    result's own grasp, in the same units."""

    condition: Condition
    contacts: tuple[Contact, ...]
    quality: Quality


@dataclass(frozen=True, slots=True)
class SearchStats:
    """Counts the paper reports, plus the sizes of the problem."""

    tested: int
    tested_positive: int
    tested_negative: int
    candidates: int
    boundary_points: int


@dataclass(frozen=True, slots=True)
class Part:
    """One part of a picture: a connected region of the segmentation (8-connected).

    Attributes
    ----------
    id : int
        Position in the picture's parts, top to bottom then left to right (by ``bbox``).
    bbox : (x, y, w, h) tuple of int
        Bounding box (px) in the whole picture's coordinates: columns ``x .. x + w - 1``,
        rows ``y .. y + h - 1``.
    area : int
        Pixel count (px^2), holes excluded.
    center_of_mass : (x, y) tuple of float
        Mean of the part's pixel coordinates (px); of the visible region only for a cut
        part.
    touches_border : bool
        The picture's frame (or the work area's edge) cuts the part.
    cut_edges : tuple of {"left", "top", "right", "bottom"}
        The edges that cut it, in that order; empty when ``touches_border`` is False.
    not_a_part : str or None
        Why this region of the segmentation is no part (what failed), or ``None`` for a
        part. Such a region is listed, never planned (``reason_code`` ``not_a_part``).
    edge_share : float or None
        The evidence of its outline: the share of it (0 to 1) that lies on an edge of
        the picture the parts were segmented in (a given mask's own: 1; for a part the
        colour level found, its departure map, shrunk to 1000 px: ``docs/scenes.md``,
        "The colour level"),
        ``None`` when not measured (an outline wholly on the frame).
    edge_contrast : float or None
        The step across its outline (the 90th percentile of the outline pixels' steps,
        grey levels, or tolerances of the departure map) in units of that picture's
        noise (its standard deviation); ``None`` when not measured or the picture has no
        noise.
    """

    id: int
    bbox: tuple[int, int, int, int]
    area: int
    center_of_mass: tuple[float, float]
    touches_border: bool
    cut_edges: tuple[Edge, ...] = ()
    not_a_part: str | None = None
    edge_share: float | None = None
    edge_contrast: float | None = None


#: The parameters that are lengths: mm with a calibration, px without.
LENGTH_PARAMETERS = (
    "contact_tolerance",
    "min_contact_distance",
    "finger_width",
    # The cell's constraints; keep_out's coordinates are lengths too (params_in_plane).
    "max_span",
    "min_region",
)


@dataclass(frozen=True, slots=True)
class PlaneFrame:
    """The part's plane as the planner saw it.

    Attributes
    ----------
    calibration : Calibration
        How the camera sees the plane.
    scale : float
        Millimetres per planning unit (the mean footprint of a pixel on the part).
    boundary : Boundary
        The boundary planned on, in the plane (mm): ``points`` (mm), ``center_of_mass``
        (mm), ``area`` (mm^2); the same points, in the same order, as the result's
        ``boundary`` (px).
    exact_scale : bool
        The calibration is a scale alone: planning units are the picture's px exactly.
    """

    calibration: Calibration
    scale: float
    boundary: Boundary
    exact_scale: bool = False

    @property
    def center_of_mass(self) -> tuple[float, float]:
        """Centre of mass ``(X, Y)`` in the plane (mm)."""
        c = self.boundary.center_of_mass
        return float(c[0]), float(c[1])

    def params_in_plane(self, params: GraspParams) -> GraspParams:
        """``params`` with their lengths (mm) in planning units."""
        values = {}
        for name in LENGTH_PARAMETERS:
            value = getattr(params, name)
            if value is not None:
                values[name] = value / self.scale
        if params.keep_out:
            values["keep_out"] = scale_zones(params.keep_out, 1.0 / self.scale)
        return replace(params, **values)

    def to_picture(self, points: FloatArray) -> FloatArray:
        """Planning units to picture pixels."""
        if self.exact_scale:
            return np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return self.calibration.to_picture(np.asarray(points) * self.scale)


@dataclass(frozen=True, slots=True)
class GraspResult:
    """The planner's answer. ``found`` False is a result, not an error.

    For a picture, ``object`` is the planned part and ``objects`` every part in ``id``
    order (at most ``params.max_objects``; ``objects_truncated`` when there were more);
    with ``objects="all"``, ``object_results`` holds one result per entry of ``objects``
    and this result is the one of ``object``. ``work_area`` is the rectangle looked at
    (``(x, y, w, h)``, px) and, with ``keep_image=True``, ``outlines`` the pixel boundary
    of each entry of ``objects`` (for the overlay). A result from a boundary given as
    points has none of these.
    """

    found: bool
    condition: Condition | None
    contacts: tuple[Contact, ...]
    center_of_mass: tuple[float, float]
    quality: Quality
    search: SearchStats
    timings_ms: dict[str, float]
    params: GraspParams
    boundary: Boundary
    normals: Normals
    candidates: Candidates
    reason: str | None = None
    reason_code: ReasonCode | None = None
    image: NDArray[np.generic] | None = field(default=None, repr=False, compare=False)
    object: Part | None = None
    objects: tuple[Part, ...] = ()
    object_results: tuple[GraspResult, ...] = ()
    objects_truncated: bool = False
    work_area: tuple[int, int, int, int] | None = None
    outlines: tuple[FloatArray, ...] = field(default=(), repr=False, compare=False)
    #: The part's plane (mm) when a calibration was given (:class:`dualgrasp.PlaneFrame`).
    plane: PlaneFrame | None = field(default=None, repr=False, compare=False)
    #: For a picture: the EXIF orientation applied on decoding (1 to 8, 1: as stored;
    #: :func:`dualgrasp._image.exif_orientation`): every coordinate is the displayed
    #: picture's. ``None`` for a boundary given as points.
    exif_orientation: int | None = None
    #: The next best grasps, best first (``params.alternatives`` of them at most).
    alternatives: tuple[Alternative, ...] = ()
