"""The whole pipeline, stage after stage, with a timing for each.

image -> boundary -> normals -> dual points -> search -> quality, as in paper section 3.
The ``robust`` profile inserts a sub-pixel stage after the boundary and searches for the
best group; the ``paper`` profile is the paper exactly (``docs/robust.md``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._best import best_grasp, region_ascent, region_reach, region_scores
from ._boundary import _center_override, boundary_from_points, boundary_of_object
from ._cell import Cell as _Cell
from ._cell import with_regions as _with_regions
from ._closure import ROUNDING_EPSILON, condition_of
from ._constraints import HandConstraints
from ._dual import dual_points
from ._errors import InvalidParameterError, NoObjectError, TooManyBoundaryPointsError
from ._frame import boundary_to_plane, result_in_picture
from ._image import alpha_hides, colour_varies, decode_image, decode_picture, exif_orientation
from ._keepout import check_zones_in_picture
from ._normals import _fit_adaptive_windows, _noise, _Outline, fit_normals, robust_window
from ._quality import (
    boundary_wrenches,
    ferrari_canny_epsilon,
    region_epsilon,
    region_samples,
    worst_placement,
)
from ._reasons import Counts, no_grasp_reason
from ._scene import (
    Scene,
    check_in_work_area,
    choose_part,
    find_parts,
    frame_points,
    part_at,
    part_mask,
    work_area,
)
from ._scene._split import TOUCHING
from ._search import search_grasp
from ._significance import (
    MIN_CLOSURE_PROBABILITY,
    closure_probability,
    epsilon_lower_bound,
    look_elsewhere,
    normal_uncertainty,
)
from ._subpixel import STAIRCASE_NOISE, _subpixel_boundary, picture_noise, subpixel_boundary
from ._types import (
    Alternative,
    Boundary,
    Candidates,
    Contact,
    GraspParams,
    GraspResult,
    Normals,
    Part,
    Quality,
    ReasonCode,
    SearchOutcome,
    SearchStats,
)

__all__ = ["plan_grasp_from_boundary", "plan_grasp_from_image"]

T = TypeVar("T")

STAGES = ("decode", "boundary", "normals", "duals", "search", "quality", "regions")
# Distinct local optima of the best search re-ranked by their region epsilon, and how many
# of the best of those then climb on the region epsilon itself.
_RANKED = 12
# Placements per finger in the region ranking and climb (its ends and middle: [::2]).
_REGION_SAMPLES = 5
_REGION_STARTS = 1
_REGION_ENOUGH = 0.95


class _Clock:
    """Per-stage wall time in milliseconds (``time.perf_counter``)."""

    def __init__(self) -> None:
        self.timings_ms: dict[str, float] = {}

    def run(self, stage: str, fn: Callable[[], T]) -> T:
        start = time.perf_counter()
        out = fn()
        self.timings_ms[stage] = (
            self.timings_ms.get(stage, 0.0) + (time.perf_counter() - start) * 1e3
        )
        return out


def plan_grasp_from_image(
    data: bytes,
    params: GraspParams | None = None,
    *,
    center_of_mass: Sequence[float] | None = None,
    max_pixels: int | None = None,
    keep_image: bool = False,
    mask: bytes | NDArray[np.generic] | None = None,
    roi: Sequence[int] | None = None,
    at: Sequence[float] | None = None,
    max_boundary_points: int | None = None,
) -> GraspResult:
    """Plan four frictionless grasping points from encoded image bytes.

    The picture is segmented into parts (:mod:`dualgrasp._scene`); the planned part is
    ``at``'s, else the largest one fully in view (``params.objects``); with
    ``objects="all"`` every part is planned too (``result.object_results``). A part cut
    by the frame or the work area's edge is refused unless ``truncated="allow"``; the
    cut is never a contact.

    Parameters
    ----------
    data : bytes
        PNG, JPEG, BMP, TIFF or WebP, grey or colour, 8 or 16 bit.
    params : GraspParams, optional
        Planner parameters; the robust profile's defaults when omitted.
    center_of_mass : (x, y), optional
        Override of the planned part's centre of mass (px), for non-uniform density;
        inside the picture (``InvalidParameterError`` otherwise).
    max_pixels : int, optional
        Refuse (``ImageTooLargeError``) an image (or mask) declaring more pixels.
    keep_image : bool
        Keep the decoded grey image and the parts' outlines in the result (for
        :func:`render_overlay`).
    mask : bytes or (height, width) array, optional
        A segmentation made elsewhere, of the image's size (encoded, e.g. a one-channel
        PNG, or an array). Nothing is thresholded then. Part pixels: ``True`` in a bool
        mask, the 1s of a 0/1 mask, else from half the range up (``>= 128`` in 8 bits,
        ``>= 32768`` in 16 bits: a JPEG's ringing stays out); see
        :func:`dualgrasp.find_parts`.
    roi : (x, y, w, h), optional
        Work area (px, integers): only this rectangle is looked at; its edge cuts parts
        as the frame does. Coordinates stay those of the whole picture.
    at : (x, y), optional
        Plan the part holding this pixel, else the nearest one within 20 px; inside
        the picture and the work area (``InvalidParameterError`` otherwise, before any
        segmenting).
    max_boundary_points : int, optional
        Refuse (``TooManyBoundaryPointsError``) a planned part whose traced boundary has
        more pixels than this, before any per-point stage runs.

    Returns
    -------
    GraspResult
        Coordinates as in ``docs/conventions.md``; ``object``, ``objects``,
        ``objects_truncated`` and ``work_area`` describe the scene.

    Raises
    ------
    UnsupportedImageError, ImageTooLargeError, NoObjectError, InvalidParameterError,
    TooManyBoundaryPointsError
        ``NoObjectError`` also when nothing is within 20 px of ``at``;
        ``DualGraspError`` (``invalid_input``) for a mask of another size.
    CalibrationImageSizeError
        ``params.calibration`` records an ``image_size`` other than the picture's (the
        whole picture, whatever ``roi``; a mask given alone is the picture).
    """
    params = params or GraspParams()
    asked = params
    started = time.perf_counter()
    clock = _Clock()
    image, colour = clock.run("decode", lambda: decode_picture(data, max_pixels=max_pixels))
    if params.calibration is not None:
        # Checked before any work: the calibration's pixels must be this picture's (the
        # whole picture's, whatever the work area; a mask must be its size anyway).
        params.calibration.check_picture(image.shape)
    if params.keep_out:
        # Checked before any work: a zone off the picture is a mistake (units, axes).
        cal = params.calibration
        to_px = None if cal is None else cal.to_picture
        check_zones_in_picture(params.keep_out, image.shape, to_px)
    given: NDArray[np.generic] | None = None
    if mask is not None:
        m = mask
        given = clock.run(
            "decode",
            lambda: (
                decode_image(m, max_pixels=max_pixels)
                if isinstance(m, bytes | bytearray | memoryview)
                else m
            ),
        )
    point = _at_point(at)
    override = _center_override(center_of_mass)
    # Checked before any segmenting: a point off the picture is a mistake, not a search.
    _in_picture("at", None if point is None else np.array(point), image.shape)
    _in_picture("center_of_mass", override, image.shape)
    if point is not None and roi is not None:
        check_in_work_area(*point, work_area(roi, image.shape))
    try:
        scene = clock.run(
            "boundary",
            lambda: find_parts(
                image,
                threshold=asked.threshold,
                invert=asked.invert,
                mask=given,
                roi=roi,
                min_area=asked.min_area,
                colour=colour,
            ),
        )
    except NoObjectError:
        # A colour picture is segmented on its grey conversion: say so when that is
        # what left nothing to segment (a red part on a green table of the same grey).
        if given is None:
            _colour_only(data, image, work_area(roi, image.shape))
        raise
    params = replace(params, min_area=scene.min_area)
    chosen = part_at(scene, *point) if point is not None else choose_part(scene.parts)
    listed = scene.parts[: params.max_objects]
    kept = image if keep_image else None

    def plan(part: Part, part_clock: _Clock) -> GraspResult:
        # The picture is decoded once, for the planned part: the others' clocks count
        # their own stages only.
        part_clock.timings_ms.setdefault("decode", 0.0)
        com = override if part.id == chosen.id else None
        return _plan_part(scene, part, params, part_clock, kept, com, max_boundary_points)

    results: list[GraspResult] = []
    top: GraspResult | None = None
    if params.objects == "all":
        for part in listed:
            if part.id == chosen.id:
                top = plan(part, clock)
                results.append(top)
            else:
                results.append(plan(part, _Clock()))
    if top is None:
        top = plan(chosen, clock)
    if params.objects == "all":
        # The stages above are the planned part's; this is the whole call, every part.
        top.timings_ms["all_parts"] = (time.perf_counter() - started) * 1e3
    outlines: tuple[NDArray[np.float64], ...] = ()
    if keep_image:
        outlines = tuple(_outline(scene, p) for p in listed)
    # Every part of the picture is in its displayed orientation, as the whole answer is.
    orientation = exif_orientation(data)
    return replace(
        top,
        object=chosen,
        objects=listed,
        object_results=tuple(replace(r, exif_orientation=orientation) for r in results),
        objects_truncated=len(scene.parts) > params.max_objects,
        work_area=scene.roi,
        outlines=outlines,
        exif_orientation=orientation,
    )


def _colour_only(data: bytes, image: NDArray[np.generic], roi: tuple[int, int, int, int]) -> None:
    """Raise the true reason when the work area's grey conversion is uniform: a fully
    transparent alpha channel, or a colour that varies where the grey does not;
    otherwise return (the caller's reason stands)."""
    x, y, w, h = roi
    crop = image[y : y + h, x : x + w]
    if int(crop.min()) != int(crop.max()):
        return
    where = "work area" if (w, h) != image.shape[::-1] else "picture"
    if alpha_hides(data, roi):
        raise NoObjectError(
            f"the picture's alpha channel is 0 (fully transparent) over the whole {where}: "
            "composited over a backdrop it is uniform, whatever its colour channels hold; "
            "send the picture without its alpha channel (or with an opaque one)"
        ) from None
    if not colour_varies(data, roi):
        return
    raise NoObjectError(
        f"the picture's grey conversion is uniform (every pixel of the {where} has grey level "
        f"{int(crop.flat[0])}), but its colour is not: parts that differ from the background "
        "only in colour, not in brightness, cannot be segmented (colour is converted to "
        "grey with OpenCV's BGR weights); give a mask of the part"
    ) from None


def _in_picture(name: str, point: NDArray[np.float64] | None, shape: tuple[int, ...]) -> None:
    """Refuse a point (px) outside the picture, whose frame runs half a pixel beyond the
    outermost pixel centres (``docs/conventions.md``)."""
    if point is None:
        return
    height, width = shape[:2]
    x, y = float(point[0]), float(point[1])
    if not (-0.5 <= x <= width - 0.5 and -0.5 <= y <= height - 0.5):
        raise InvalidParameterError(
            f"{name}=({x:g}, {y:g}) px lies outside the {width}x{height} picture "
            f"(x from -0.5 to {width - 0.5:g}, y from -0.5 to {height - 0.5:g})"
        )


def _near_boundary(boundary: Boundary, center_of_mass: Sequence[float] | None) -> None:
    """Refuse a centre of mass far outside a boundary given as points: a part's centre of
    mass lies inside its convex hull, so one more than the part's size beyond its bounding
    box is a mistake (a unit or an axis mixed up), not a density."""
    if center_of_mass is None:
        return
    lo, hi = boundary.points.min(axis=0), boundary.points.max(axis=0)
    size = float(np.max(hi - lo))
    c = boundary.center_of_mass
    if np.any(c < lo - size) or np.any(c > hi + size):
        raise InvalidParameterError(
            f"center_of_mass=({c[0]:g}, {c[1]:g}) px lies more than the part's size "
            f"({size:g} px) outside the boundary's bounding box "
            f"(x {lo[0]:g} to {hi[0]:g}, y {lo[1]:g} to {hi[1]:g})"
        )


def _at_point(at: Sequence[float] | None) -> tuple[float, float] | None:
    if at is None:
        return None
    try:
        x, y = (float(v) for v in at)
    except (TypeError, ValueError):
        raise InvalidParameterError("at must be two numbers x,y (px)") from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise InvalidParameterError("at must be two finite numbers x,y (px)")
    return x, y


def _part_boundary(
    scene: Scene, part: Part, com: NDArray[np.float64] | None, max_points: int | None = None
) -> Boundary:
    """The part's pixel boundary, in the whole picture's coordinates (the scene stage
    labelled it: only its border is traced here)."""
    x, y, w, h = part.bbox
    rx, ry, rw, rh = scene.roi
    if rx < x and ry < y and x + w < rx + rw and y + h < ry + rh:
        # The box grown by a pixel all round, still in the work area: the ring holds no
        # pixel of the part (its box is tight), so this is the padded mask itself.
        window = scene.labels[y - ry - 1 : y - ry + h + 1, x - rx - 1 : x - rx + w + 1]
        padded = window == scene.label_of[part.id]
    else:
        padded = np.pad(part_mask(scene, part)[0], 1)  # background all round
    return boundary_of_object(
        padded,
        (x - 1, y - 1),
        area=part.area,
        center_of_mass=com if com is not None else np.array(part.center_of_mass),
        image_shape=scene.shape,
        max_points=max_points,
    )


def _outline(scene: Scene, part: Part) -> NDArray[np.float64]:
    try:
        return _part_boundary(scene, part, None).points
    except NoObjectError:  # too thin for a boundary: its box stands in
        x, y, w, h = part.bbox
        return np.array(
            [[x, y], [x + w - 1, y], [x + w - 1, y + h - 1], [x, y + h - 1]], dtype=np.float64
        )


def _plan_part(
    scene: Scene,
    part: Part,
    params: GraspParams,
    clock: _Clock,
    image: NDArray[np.generic] | None,
    com: NDArray[np.float64] | None,
    max_points: int | None = None,
) -> GraspResult:
    """One part: its boundary with the frame marked, then the per-boundary pipeline."""
    if part.not_a_part is not None:
        # Listed so that the caller sees it, never planned.
        if part.not_a_part.startswith(TOUCHING):
            why = f"region {part.id} is {part.not_a_part}"
            return _refused(None, params, clock, image, why, "parts_touching")
        why = f"region {part.id} is no part: {part.not_a_part}"
        return _refused(None, params, clock, image, why, "not_a_part")
    refuse = part.touches_border and params.truncated == "refuse"

    seen: float | None = None

    def _boundary() -> Boundary:
        nonlocal seen
        boundary = _part_boundary(scene, part, com, max_points)
        if params.profile == "robust" and not refuse:
            pixels = boundary.points
            edges, level = scene.edges_of(part)
            boundary, grey = _subpixel_boundary(boundary, edges, level=level)
            # What the picture's noise can do to the outline (docs/robust.md).
            seen = picture_noise(pixels, boundary.points, edges, level, grey)
        return replace(boundary, on_frame=frame_points(boundary.points, scene.roi))

    try:
        boundary = clock.run("boundary", _boundary)
    except NoObjectError as exc:
        # A part too thin to have a boundary: no finger can hold it.
        why = f"part {part.id}: {exc.detail}"
        return _refused(None, params, clock, image, why, "no_candidates")
    if refuse:
        edges = " and ".join(part.cut_edges)
        return _refused(
            boundary,
            params,
            clock,
            image,
            f"part {part.id} is cut by the {edges} edge{'s' if len(part.cut_edges) > 1 else ''} "
            "of the picture (or the work area): the cut is no surface and its centre of mass "
            "is unknown; truncated=allow plans it on its visible boundary",
            "part_truncated",
        )
    return _plan(boundary, params, clock, image, center_of_mass_given=com is not None, seen=seen)


def _refused(
    boundary: Boundary | None,
    params: GraspParams,
    clock: _Clock,
    image: NDArray[np.generic] | None,
    reason: str,
    code: ReasonCode,
) -> GraspResult:
    """A ``found: false`` result for a part that is not planned at all."""
    if boundary is None:
        boundary = Boundary(
            points=np.zeros((0, 2)), center_of_mass=np.zeros(2), area=0.0, image_shape=None
        )
    m = int(boundary.points.shape[0])
    for stage in STAGES:
        clock.timings_ms.setdefault(stage, 0.0)
    clock.timings_ms["total"] = sum(clock.timings_ms[s] for s in STAGES)
    empty = np.zeros(0, dtype=np.float64)
    return GraspResult(
        found=False,
        condition=None,
        contacts=(),
        center_of_mass=(float(boundary.center_of_mass[0]), float(boundary.center_of_mass[1])),
        quality=Quality(epsilon=0.0, torque_scale=0.0, region_epsilon=0.0),
        search=SearchStats(
            tested=0, tested_positive=0, tested_negative=0, candidates=0, boundary_points=m
        ),
        timings_ms=clock.timings_ms,
        # The profile's values; those it sizes from the part's boundary stay None.
        params=params.with_profile_defaults(),
        boundary=boundary,
        normals=Normals(normals=np.zeros((m, 2)), fit_error=np.full(m, np.inf)),
        candidates=Candidates(
            index=np.zeros(0, dtype=np.intp),
            wrench=np.zeros((0, 3)),
            torque=empty,
            dual=np.zeros((0, 2)),
            sign=np.zeros(0, dtype=np.int8),
            d=empty,
            torque_scale=0.0,
        ),
        reason=reason,
        reason_code=code,
        image=image,
    )


def plan_grasp_from_boundary(
    points: ArrayLike,
    params: GraspParams | None = None,
    *,
    center_of_mass: Sequence[float] | None = None,
    max_boundary_points: int | None = None,
) -> GraspResult:
    """Plan four frictionless grasping points from a boundary given as ordered points.

    Parameters
    ----------
    points : (m, 2) array_like
        Ordered ``(x, y)`` points (px) of a closed boundary, in either orientation.
        The robust profile resamples sparse boundaries at about 1 px (``docs/robust.md``),
        so contact indices then refer to the resampled boundary (``result.boundary``).
    params : GraspParams, optional
        Planner parameters (``threshold`` and ``invert`` do not apply). The points carry
        no picture size: a calibration's ``image_size`` is not checked, the points are
        taken to be pixels of the picture it was made for.
    center_of_mass : (x, y), optional
        Override of the centre of mass; the polygon's area centroid by default. Refused
        (``InvalidParameterError``) more than the part's size (the larger side of the
        boundary's bounding box) outside that box.
    max_boundary_points : int, optional
        Refuse (``TooManyBoundaryPointsError``) more distinct points than this, and
        resample sparse boundaries to at most this many.

    Raises
    ------
    InvalidBoundaryError, InvalidParameterError, TooManyBoundaryPointsError
    """
    params = params or GraspParams()
    clock = _Clock()
    clock.timings_ms["decode"] = 0.0

    seen: float | None = None

    def _boundary() -> Boundary:
        nonlocal seen
        boundary = boundary_from_points(points, center_of_mass=center_of_mass)
        if np.all(boundary.points == np.rint(boundary.points)):
            # Integer points are a pixel chain (docs/robust.md): a staircase.
            seen = STAIRCASE_NOISE
        _near_boundary(boundary, center_of_mass)
        count = boundary.points.shape[0]
        if max_boundary_points is not None and count > max_boundary_points:
            raise TooManyBoundaryPointsError(
                f"{count} boundary points; the limit is {max_boundary_points}"
            )
        if params.profile == "robust":
            boundary = subpixel_boundary(boundary, None, max_points=max_boundary_points)
        return boundary

    boundary = clock.run("boundary", _boundary)
    return _plan(
        boundary,
        params,
        clock,
        None,
        center_of_mass_given=center_of_mass is not None,
        seen=seen,
    )


def _normals(
    boundary: Boundary, params: GraspParams, seen: float | None = None
) -> tuple[Normals, GraspParams, float, NDArray[np.float64]]:
    """The normals, the parameters with the profile's values filled in, the boundary's
    noise (px: its measured roughness, at most what the picture's own noise explains,
    ``seen``, when known) and each normal's uncertainty (radians; 0 in the paper
    profile, which takes its normals as exact)."""
    if params.profile == "paper":
        params = params.with_profile_defaults()
        assert params.neighbors is not None
        m = boundary.points.shape[0]
        return fit_normals(boundary.points, params.neighbors), params, 0.0, np.zeros(m)
    neighbors, max_fit_error = robust_window(boundary)
    # boundary_noise and fit_normals_adaptive, sharing the bends they both measure.
    outline = _Outline(boundary.points)
    noise = _noise(outline, max_fit_error)
    if seen is not None:
        # Roughness beyond what the picture's noise explains is the part's shape.
        noise = min(noise, seen)
    params = params.with_profile_defaults(neighbors=neighbors, max_fit_error=max_fit_error)
    assert params.neighbors is not None
    normals, behind, ahead = _fit_adaptive_windows(outline, params.neighbors)
    return normals, params, noise, normal_uncertainty(noise, behind + ahead, outline.spacing)


def _cell_search(
    cands: Candidates, boundary: Boundary, normals: Normals, params: GraspParams, cell: _Cell
) -> tuple[SearchOutcome, float, float]:
    """:func:`_search` with the cell's test of a group (``min_region``), when one is set."""
    accept = cell.accept(cands)
    if accept is None:
        return _search(cands, boundary, normals, params)
    return _search(cands, boundary, normals, params, accept)


def _search(
    cands: Candidates,
    boundary: Boundary,
    normals: Normals,
    params: GraspParams,
    accept: Callable[[tuple[int, int, int, int]], bool] | None = None,
) -> tuple[SearchOutcome, float, float]:
    """The group (the paper's first, or the best), its region epsilon, and the best
    epsilon at exact contacts that the search saw (for a no-grasp reason). ``accept``:
    a further test of a group (its independent regions' lengths, ``min_region``)."""
    rel = boundary.points[cands.index] - boundary.center_of_mass
    # Two fingertips cannot be closer than their width.
    assert params.min_contact_distance is not None and params.finger_width is not None
    min_distance = max(params.min_contact_distance, params.finger_width)
    constraints = HandConstraints(rel, min_distance, params.com_inside, params.max_span)
    if params.select == "best" and constraints.active:
        # The best group of the search without the hand's constraints is the best with
        # them when it meets them (no group can do better under more constraints): that
        # search, much cheaper, first; the constrained one, inside which the constraints
        # keep a feasible group from being lost behind an infeasible one, only if not.
        free = HandConstraints(rel, 0.0, False)
        found = _search_with(cands, boundary, normals, params, rel, free, 0.0, accept)
        group = found[0].group
        if group is not None and _meets(constraints, [group])[0]:
            return found
        # The same for the reach: the answer without it, when within reach, is the answer
        # with it (a reach that binds no group of it changes nothing, whatever other seeds
        # the search under a reach starts from). Without it the answer is the free group
        # when that meets the rest.
        unreached = HandConstraints(rel, min_distance, params.com_inside)
        if constraints.spanned and (group is None or not _meets(unreached, [group])[0]):
            found = _search_with(
                cands, boundary, normals, params, rel, unreached, min_distance, accept
            )
            group = found[0].group
            if group is not None and _meets(constraints, [group])[0]:
                return found
    return _search_with(cands, boundary, normals, params, rel, constraints, min_distance, accept)


def _search_with(
    cands: Candidates,
    boundary: Boundary,
    normals: Normals,
    params: GraspParams,
    rel: NDArray[np.float64],
    constraints: HandConstraints,
    min_distance: float,
    accept: Callable[[tuple[int, int, int, int]], bool] | None,
) -> tuple[SearchOutcome, float, float]:
    """:func:`_search` under these ``constraints`` (``min_distance`` apart, px)."""
    assert params.contact_tolerance is not None
    tolerance = params.contact_tolerance

    def region(groups: list[tuple[int, int, int, int]]) -> NDArray[np.float64]:
        return region_epsilon(
            boundary,
            normals,
            cands.index[np.array(groups, dtype=np.intp)],
            torque_scale=cands.torque_scale,
            tolerance=tolerance,
        )

    if params.select == "first":
        first = search_grasp(cands, margin=params.margin, constraints=constraints)
        if first.group is None:
            return first, 0.0, 0.0
        nominal = ferrari_canny_epsilon(cands.wrench[list(first.group)])
        if accept is not None and not accept(first.group):
            return replace(first, group=None, condition=None), 0.0, nominal
        return first, float(region([first.group])[0]), nominal
    # The paper's first group (force closure alone: cheap) is one more starting point.
    seed = search_grasp(cands).group if not constraints.active else None
    if constraints.spanned and not (constraints.min_distance2 > 0 or constraints.com_inside):
        # A reach alone: the paper's first group is a start when it is within reach.
        paper = search_grasp(cands).group
        if paper is not None and constraints.groups(np.array([paper], dtype=np.intp))[0]:
            seed = paper
    best = best_grasp(
        cands,
        rel,
        min_contact_distance=min_distance,
        com_inside=constraints.com_inside,
        start=seed,
        max_span=params.max_span if constraints.spanned else None,
    )
    ranked = [(g, e) for g, e in best.ranked if e >= params.margin][:_RANKED]
    group, score = None, 0.0
    if ranked and tolerance > 0:
        # The objective is the region epsilon itself: the nominal optima are starting
        # points, ranked by it, and the best few climb on it (docs/robust.md).
        wrench = boundary_wrenches(boundary, normals, cands.torque_scale)
        starts = np.array([g for g, _ in ranked], dtype=np.intp)
        # The placements of only the candidates the ranking and the climb look at: the
        # starts' contacts, then those within the climb's reach of the one that climbs.
        regions = np.full((len(cands), _REGION_SAMPLES, 3), np.nan)
        placed = np.zeros(len(cands), dtype=np.bool_)

        def place(rows: NDArray[np.intp]) -> None:
            rows = np.unique(rows)
            rows = rows[~placed[rows]]
            where = region_samples(boundary, cands.index[rows], tolerance, _REGION_SAMPLES)
            regions[rows] = wrench[where]
            placed[rows] = True

        place(starts.ravel())
        # Ranked first on each region's two ends and middle (81 placements, not 625: the
        # ends are where a region's epsilon is lowest), the best few on every placement.
        coarse = region_scores(regions[:, ::2], starts)
        top = np.argsort(-coarse, kind="stable")[:_REGION_STARTS]
        groups, scores = starts[top], region_scores(regions, starts[top])
        order = np.argsort(-scores, kind="stable")
        groups, scores = groups[order], scores[order]
        # No group's region epsilon exceeds the best nominal epsilon: within
        # _REGION_ENOUGH of it, no climb can gain more than that share.
        if scores[0] < _REGION_ENOUGH * ranked[0][1]:
            # The climb also looks at the ends and middle; the groups it ends on are
            # scored on every placement, and kept only if better.
            place(region_reach(cands.index, groups))
            climbed, _ = region_ascent(regions[:, ::2], cands.index, groups, constraints)
            groups = np.vstack((groups, climbed))
            scores = np.concatenate((scores, region_scores(regions, climbed)))
        if accept is not None:
            # A group may fail the further test: every ranked group is a fallback.
            groups = np.vstack((groups, starts))
            scores = np.concatenate((scores, region_scores(regions, starts)))
        order = np.lexsort((np.arange(len(scores)), -scores))
        for i in order:
            g = tuple(sorted(int(v) for v in groups[i]))
            # Exact force closure and the margin at the contacts themselves.
            eps = ferrari_canny_epsilon(cands.wrench[list(g)])
            if eps >= max(params.margin, ROUNDING_EPSILON) and len(set(g)) == 4:
                a, b, c, d = g
                if accept is not None and not accept((a, b, c, d)):
                    continue
                group, score = (a, b, c, d), max(float(scores[i]), 0.0)
                break
    elif ranked:
        fits = [(g, e) for g, e in ranked if accept is None or accept(g)]
        if fits:
            group, score = fits[0]
    condition = None if group is None else condition_of(cands.sign[list(group)])
    # The best group is chosen among all candidates: all of them were tested.
    outcome = SearchOutcome(
        group=group,
        condition=condition,
        tested=len(cands),
        tested_positive=int(np.count_nonzero(cands.sign > 0)),
        tested_negative=int(np.count_nonzero(cands.sign < 0)),
    )
    return outcome, score, ranked[0][1] if ranked else 0.0


def _plan(
    boundary: Boundary,
    params: GraspParams,
    clock: _Clock,
    image: NDArray[np.generic] | None,
    *,
    center_of_mass_given: bool = False,
    unit: str = "px",
    scale: float = 1.0,
    seen: float | None = None,
) -> GraspResult:
    """The per-boundary pipeline. ``unit`` and ``scale`` (units per planning unit) are
    for the lengths of a no-grasp reason only: mm in the plane of a calibration."""
    if params.calibration is not None:
        return _plan_in_plane(boundary, params, clock, image, center_of_mass_given, seen)
    normals, params, noise, tilt = clock.run("normals", lambda: _normals(boundary, params, seen))
    assert params.finger_width is not None
    finger_width = params.finger_width
    if finger_width > (params.contact_tolerance or 0.0):
        # A fingertip lands anywhere on its width: its region is at least that long,
        # whatever tolerance was asked (and the result's params say what was used).
        params = replace(params, contact_tolerance=finger_width)
    assert params.max_fit_error is not None and params.min_quality is not None
    # A fingertip does not fit closer than its width to a corner (a rejected point).
    max_fit_error = params.max_fit_error
    region = max(params.contact_tolerance or 0.0, finger_width)
    floor = params.min_quality
    cands = clock.run(
        "duals",
        lambda: dual_points(boundary, normals, max_fit_error=max_fit_error, region=region),
    )
    fitted = normals.fit_error < max_fit_error
    on_frame = 0 if boundary.on_frame is None else int(np.count_nonzero(fitted & boundary.on_frame))
    passed = int(np.count_nonzero(fitted)) - on_frame
    removed = passed - cands.at_infinity - len(cands)  # by the contact-region rule
    cell = _Cell.of(boundary, normals, params, floor)
    unzoned = cands
    cands = cell.restrict(cands)
    ruled = len(cands)
    outcome, region_eps, nominal = clock.run(
        "search", lambda: _cell_search(cands, boundary, normals, params, cell)
    )
    # (Without the rule only a fingertip's width from a corner holds: nothing to retry
    # when the regions are no longer than that.)
    retried = (
        bool(removed) and region > finger_width and (outcome.group is None or region_eps < floor)
    )
    retry_candidates, retry_group = 0, False
    if retried:
        # The rule keeps the search off corners; a feature narrower than the contact
        # regions (a fine gear's teeth) has no candidate under it, so it is searched
        # again without the rule and the region epsilon alone judges (docs/robust.md).
        def _again() -> tuple[Candidates, SearchOutcome, float, float]:
            # (A fingertip's own width from a corner still holds.)
            every = dual_points(boundary, normals, max_fit_error=max_fit_error, region=finger_width)
            every = cell.restrict(every)
            return (every, *_cell_search(every, boundary, normals, params, cell))

        every, again, again_eps, again_nominal = clock.run("search", _again)
        nominal = max(nominal, again_nominal)
        retry_candidates, retry_group = len(every), again.group is not None
        if again.group is not None and (outcome.group is None or again_eps > region_eps):
            cands, outcome, region_eps = every, again, again_eps

    def _quality() -> _Measured:
        if outcome.group is None:
            return _Measured(0.0, 0.0, 0.0, 0.0)
        # Measured again, independently of how the search ranked the group.
        return _measure(outcome.group, cands, boundary, normals, tilt, region)

    measured = clock.run("quality", _quality)
    epsilon, region_eps = measured.epsilon, measured.region_epsilon
    chance, sigma_deg = measured.closure_probability, measured.normal_sigma_deg
    significant = chance >= MIN_CLOSURE_PROBABILITY
    found = outcome.group is not None and region_eps >= floor and significant
    asked = params.contact_regions or params.min_region > 0
    spans = clock.run(
        "regions", lambda: cell.regions(cands, outcome.group) if found and asked else None
    )
    clock.timings_ms["total"] = sum(clock.timings_ms[s] for s in STAGES)
    contacts: tuple[Contact, ...] = ()
    reason: str | None = None
    code: ReasonCode | None = None
    if not found:
        had_group, why_eps, exhausted = outcome.group is not None, region_eps, outcome.exhausted
        plain_holds = False
        if outcome.group is None and cell.rejected_regions:
            # min_region turned every group down. What else the answer lacks is what the
            # best group without that test lacks (the floor, or closure itself); when that
            # group holds, the regions alone are the reason (``Cell.reason``).
            plain, _, plain_nominal = _search(cands, boundary, normals, params)
            had_group, exhausted = plain.group is not None, plain.exhausted
            nominal = max(nominal, plain_nominal)
            if plain.group is not None:
                again_measured = _measure(plain.group, cands, boundary, normals, tilt, region)
                why_eps = again_measured.region_epsilon
                chance = again_measured.closure_probability
                sigma_deg = again_measured.normal_sigma_deg
                plain_holds = why_eps >= floor and chance >= MIN_CLOSURE_PROBABILITY
        counts = Counts(
            int(boundary.points.shape[0]),
            passed,
            removed,
            ruled,
            retried,
            cands,
            noise,
            on_frame,
            retry_candidates,
            retry_group,
        )
        code, reason = no_grasp_reason(
            counts,
            params,
            had_group,
            why_eps,
            boundary,
            normals,
            unit=unit,
            scale=scale,
            exhausted=exhausted,
            nominal=max(nominal, epsilon),
            significance=chance,
            normal_sigma_deg=sigma_deg,
        )
        if plain_holds:
            reason = f"without min_region the best grasp reaches region epsilon {why_eps:.4g}"
        cell_reason = cell.reason(
            unzoned, lambda c, p: _search(c, boundary, normals, p), unit=unit, scale=scale
        )
        if cell_reason is not None:
            code, reason = cell_reason[0], f"{cell_reason[1]} ({reason})"
        epsilon = region_eps = chance = sigma_deg = 0.0
    else:
        assert outcome.group is not None
        contacts = tuple(_contact(g, boundary, normals, cands) for g in outcome.group)
        if spans is not None:
            contacts = _with_regions(contacts, spans, boundary)
    # The next best grasps.
    alternatives: tuple[Alternative, ...] = ()
    if found and params.alternatives:
        assert outcome.group is not None
        main = outcome.group
        alternatives = clock.run(
            "alternatives",
            lambda: _alternatives(main, cands, boundary, normals, tilt, params, region, noise),
        )
        clock.timings_ms["total"] += clock.timings_ms["alternatives"]
    return GraspResult(
        found=found,
        condition=outcome.condition if found else None,
        contacts=contacts,
        center_of_mass=(float(boundary.center_of_mass[0]), float(boundary.center_of_mass[1])),
        quality=Quality(
            epsilon=epsilon,
            torque_scale=cands.torque_scale,
            region_epsilon=region_eps,
            noise_px=round(noise, 4),
            closure_probability=chance,
            normal_sigma_deg=round(sigma_deg, 4),
        ),
        search=SearchStats(
            tested=outcome.tested,
            tested_positive=outcome.tested_positive,
            tested_negative=outcome.tested_negative,
            candidates=len(cands),
            boundary_points=int(boundary.points.shape[0]),
        ),
        timings_ms=clock.timings_ms,
        params=params,
        boundary=boundary,
        normals=normals,
        candidates=cands,
        reason=reason,
        reason_code=code,
        image=image,
        alternatives=alternatives,
    )


@dataclass(frozen=True, slots=True)
class _Measured:
    """A group's quality figures (``Quality``'s, the noise apart)."""

    epsilon: float
    region_epsilon: float
    closure_probability: float
    normal_sigma_deg: float


def _measure(
    group: tuple[int, int, int, int],
    cands: Candidates,
    boundary: Boundary,
    normals: Normals,
    tilt: NDArray[np.float64],
    region: float,
) -> _Measured:
    """Epsilon at the contacts, region epsilon at the hand's tolerance (what the floor
    is judged on) and the probability of force closure of one group of candidates."""
    eps = ferrari_canny_epsilon(cands.wrench[list(group)])
    at = cands.index[list(group)]
    regional, worst = worst_placement(
        boundary, normals, at, torque_scale=cands.torque_scale, tolerance=region
    )
    # The group's closure under its normals' measured uncertainty (docs/robust.md,
    # "Significance"): the part's, or the picture's noise.
    sigma = tilt[at]
    rel = boundary.points[at] - boundary.center_of_mass
    # The search chose these four among all candidates, so their measured normals are
    # the noise's extremes as much as the part's: drawn with the spread of the largest
    # of that many draws (docs/robust.md, "Significance").
    spread = sigma * look_elsewhere(len(cands))
    chance = closure_probability(rel, normals.normals[at], spread, cands.torque_scale)
    # The floor is judged on what the hand and the picture vouch for: the worst placement
    # of the fingers, with its normals within their uncertainty (95 %).
    placed = boundary.points[worst] - boundary.center_of_mass
    vouched = epsilon_lower_bound(placed, normals.normals[worst], tilt[worst], cands.torque_scale)
    return _Measured(eps, max(min(regional, vouched), 0.0), chance, float(np.degrees(sigma.max())))


# Next best grasps


def _alternatives(
    main: tuple[int, int, int, int],
    cands: Candidates,
    boundary: Boundary,
    normals: Normals,
    tilt: NDArray[np.float64],
    params: GraspParams,
    region: float,
    noise: float,
) -> tuple[Alternative, ...]:
    """Up to ``params.alternatives`` next best grasps: among the distinct optima of the
    best search under the hand's constraints, those that meet everything the grasp meets,
    in order of region epsilon, each differing from the grasp and from every one before
    it by at least one contact farther than ``region`` from all of that one's contacts."""
    assert params.min_contact_distance is not None and params.finger_width is not None
    assert params.min_quality is not None
    rel = boundary.points[cands.index] - boundary.center_of_mass
    min_distance = max(params.min_contact_distance, params.finger_width)
    constraints = HandConstraints(rel, min_distance, params.com_inside)
    # The distinct optima of the search without the hand's constraints (the cheap one),
    # those that meet them kept; with the constraints inside the search when too few do.
    pool = [g for g, e in best_grasp(cands, rel).ranked if e >= params.margin]
    if constraints.active:
        pool = [g for g, ok in zip(pool, _meets(constraints, pool), strict=True) if ok]
    if len(pool) <= params.alternatives:
        best = best_grasp(
            cands, rel, min_contact_distance=min_distance, com_inside=params.com_inside
        )
        pool += [g for g, e in best.ranked if e >= params.margin and g not in pool]
    pool = [g for g in pool if g != main]
    if not pool:
        return ()
    # Measured in full (placements and draws of the normals) only the best few by their
    # region epsilon at the contacts' placements alone: three times as many as asked.
    plain = region_epsilon(
        boundary,
        normals,
        cands.index[np.array(pool, dtype=np.intp)],
        torque_scale=cands.torque_scale,
        tolerance=region,
    )
    order = np.lexsort((np.arange(len(pool)), -plain))[: 3 * params.alternatives]
    found: list[tuple[float, tuple[int, int, int, int], _Measured]] = []
    for i in order:
        group = pool[int(i)]
        if plain[i] < params.min_quality:
            break
        if ferrari_canny_epsilon(cands.wrench[list(group)]) < max(params.margin, ROUNDING_EPSILON):
            continue
        m = _measure(group, cands, boundary, normals, tilt, region)
        if m.region_epsilon >= params.min_quality and (
            m.closure_probability >= MIN_CLOSURE_PROBABILITY
        ):
            found.append((m.region_epsilon, group, m))
    found.sort(key=lambda f: (-f[0], f[1]))
    taken = [boundary.points[cands.index[list(main)]]]
    out: list[Alternative] = []
    for _, group, m in found:
        here = boundary.points[cands.index[list(group)]]
        if all(_differs(here, there, region) for there in taken):
            taken.append(here)
            out.append(
                Alternative(
                    condition=condition_of(cands.sign[list(group)]),
                    contacts=tuple(_contact(g, boundary, normals, cands) for g in group),
                    quality=Quality(
                        epsilon=m.epsilon,
                        torque_scale=cands.torque_scale,
                        region_epsilon=m.region_epsilon,
                        noise_px=round(noise, 4),
                        closure_probability=m.closure_probability,
                        normal_sigma_deg=round(m.normal_sigma_deg, 4),
                    ),
                )
            )
            if len(out) == params.alternatives:
                break
    return tuple(out)


def _meets(constraints: HandConstraints, groups: list[tuple[int, int, int, int]]) -> list[bool]:
    """Whether each group meets ``constraints``."""
    if not groups:
        return []
    return [bool(v) for v in constraints.groups(np.array(groups, dtype=np.intp))]


def _differs(here: NDArray[np.float64], there: NDArray[np.float64], tolerance: float) -> bool:
    """Whether some contact of ``here`` lies farther than ``tolerance`` (px) from every
    contact of ``there``: a finger that the other grasp's fingers could not reach."""
    gap = np.linalg.norm(here[:, None, :] - there[None, :, :], axis=-1).min(axis=1)
    return bool(np.any(gap > tolerance))


def _plan_in_plane(
    boundary: Boundary,
    params: GraspParams,
    clock: _Clock,
    image: NDArray[np.generic] | None,
    center_of_mass_given: bool,
    seen: float | None = None,
) -> GraspResult:
    """The stages on the boundary mapped into the part's plane (``dualgrasp._frame``),
    the answer mapped back to the picture, with the plane's coordinates (mm) added."""
    assert params.calibration is not None
    start = time.perf_counter()
    planned, frame = boundary_to_plane(
        boundary, params.calibration, center_of_mass_given=center_of_mass_given
    )
    frame_ms = (time.perf_counter() - start) * 1e3
    inner = replace(frame.params_in_plane(params), calibration=None)
    result = _plan(planned, inner, clock, image, unit="mm", scale=frame.scale, seen=seen)
    start = time.perf_counter()
    out = result_in_picture(result, frame, params)
    frame_ms += (time.perf_counter() - start) * 1e3
    timings: dict[str, float] = {}
    for stage, ms in out.timings_ms.items():  # "frame" in data-flow order, after "boundary"
        timings[stage] = ms + frame_ms if stage == "total" else ms
        if stage == "boundary":
            timings["frame"] = frame_ms
    return replace(out, timings_ms=timings)


def _contact(g: int, boundary: Boundary, normals: Normals, cands: Candidates) -> Contact:
    i = int(cands.index[g])
    return Contact(
        index=i,
        point=(float(boundary.points[i, 0]), float(boundary.points[i, 1])),
        normal=(float(normals.normals[i, 0]), float(normals.normals[i, 1])),
        dual=(float(cands.dual[g, 0]), float(cands.dual[g, 1])),
        sign=int(cands.sign[g]),
    )
