"""The whole pipeline, stage after stage, with a timing for each.

image -> boundary -> normals -> dual points -> search -> quality, as in paper section 3.
The ``robust`` profile inserts a sub-pixel stage after the boundary and searches for the
best group; the ``paper`` profile is the paper exactly (``docs/robust.md``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._best import best_grasp
from ._boundary import _center_override, boundary_from_mask, boundary_from_points
from ._constraints import HandConstraints
from ._dual import dual_points
from ._errors import InvalidParameterError, NoObjectError, TooManyBoundaryPointsError
from ._frame import boundary_to_plane, result_in_picture
from ._image import decode_image
from ._normals import fit_normals, fit_normals_adaptive, robust_window
from ._quality import ferrari_canny_epsilon, region_epsilon
from ._scene import Scene, choose_part, find_parts, frame_points, part_at, part_mask
from ._search import condition_of, search_grasp
from ._subpixel import subpixel_boundary
from ._types import (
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

STAGES = ("decode", "boundary", "normals", "duals", "search", "quality")
# Distinct local optima of the best search re-ranked by their region epsilon.
_RANKED = 40
# Robust profile: a finger lands within 4 % of the part's size (the square root of its
# area) of its contact, and never less than 5 px: see docs/robust.md.
_TOLERANCE_SHARE = 0.04
_MIN_TOLERANCE_PX = 5.0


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
        Override of the planned part's centre of mass (px), for non-uniform density.
    max_pixels : int, optional
        Refuse (``ImageTooLargeError``) an image (or mask) declaring more pixels.
    keep_image : bool
        Keep the decoded grey image and the parts' outlines in the result (for
        :func:`render_overlay`).
    mask : bytes or (height, width) array, optional
        A segmentation made elsewhere, of the image's size (encoded, e.g. a one-channel
        PNG, or an array): non-zero is part. Nothing is thresholded then.
    roi : (x, y, w, h), optional
        Work area (px, integers): only this rectangle is looked at; its edge cuts parts
        as the frame does. Coordinates stay those of the whole picture.
    at : (x, y), optional
        Plan the part holding this pixel, else the nearest one within 20 px.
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
    """
    params = params or GraspParams()
    asked = params
    started = time.perf_counter()
    clock = _Clock()
    image = clock.run("decode", lambda: decode_image(data, max_pixels=max_pixels))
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
    scene = clock.run(
        "boundary",
        lambda: find_parts(
            image,
            threshold=asked.threshold,
            invert=asked.invert,
            mask=given,
            roi=roi,
            min_area=asked.min_area,
        ),
    )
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
    return replace(
        top,
        object=chosen,
        objects=listed,
        object_results=tuple(results),
        objects_truncated=len(scene.parts) > params.max_objects,
        work_area=scene.roi,
        outlines=outlines,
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
    """The part's pixel boundary, in the whole picture's coordinates."""
    own, (ox, oy) = part_mask(scene, part)
    boundary = boundary_from_mask(own, max_points=max_points)
    offset = np.array([ox, oy], dtype=np.float64)
    return replace(
        boundary,
        points=boundary.points + offset,
        center_of_mass=com if com is not None else boundary.center_of_mass + offset,
        image_shape=scene.shape,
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
    refuse = part.touches_border and params.truncated == "refuse"

    def _boundary() -> Boundary:
        boundary = _part_boundary(scene, part, com, max_points)
        if params.profile == "robust" and not refuse:
            boundary = subpixel_boundary(boundary, scene.edges, level=scene.level)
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
    return _plan(boundary, params, clock, image, center_of_mass_given=com is not None)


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
        Planner parameters (``threshold`` and ``invert`` do not apply).
    center_of_mass : (x, y), optional
        Override of the centre of mass; the polygon's area centroid by default.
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

    def _boundary() -> Boundary:
        boundary = boundary_from_points(points, center_of_mass=center_of_mass)
        count = boundary.points.shape[0]
        if max_boundary_points is not None and count > max_boundary_points:
            raise TooManyBoundaryPointsError(
                f"{count} boundary points; the limit is {max_boundary_points}"
            )
        if params.profile == "robust":
            boundary = subpixel_boundary(boundary, None, max_points=max_boundary_points)
        return boundary

    boundary = clock.run("boundary", _boundary)
    return _plan(boundary, params, clock, None, center_of_mass_given=center_of_mass is not None)


def _normals(boundary: Boundary, params: GraspParams) -> tuple[Normals, GraspParams]:
    if params.profile == "paper":
        params = params.with_profile_defaults()
        assert params.neighbors is not None
        return fit_normals(boundary.points, params.neighbors), params
    neighbors, max_fit_error = robust_window(boundary)
    size = float(np.sqrt(boundary.area))
    tolerance = round(max(_MIN_TOLERANCE_PX, _TOLERANCE_SHARE * size, params.finger_width), 2)
    params = params.with_profile_defaults(
        neighbors=neighbors, max_fit_error=max_fit_error, contact_tolerance=tolerance
    )
    assert params.neighbors is not None
    return fit_normals_adaptive(boundary.points, params.neighbors), params


def _search(
    cands: Candidates, boundary: Boundary, normals: Normals, params: GraspParams
) -> tuple[SearchOutcome, float]:
    """The group (the paper's first, or the best) and its region epsilon."""
    rel = boundary.points[cands.index] - boundary.center_of_mass
    # Two fingertips cannot be closer than their width.
    min_distance = max(params.min_contact_distance, params.finger_width)
    constraints = HandConstraints(rel, min_distance, params.com_inside)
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
            return first, 0.0
        return first, float(region([first.group])[0])
    # The paper's first group (force closure alone: cheap) is one more starting point.
    seed = search_grasp(cands).group if not constraints.active else None
    best = best_grasp(
        cands,
        rel,
        min_contact_distance=min_distance,
        com_inside=params.com_inside,
        start=seed,
    )
    ranked = [(g, e) for g, e in best.ranked if e >= params.margin][:_RANKED]
    group, score = None, 0.0
    if ranked:
        scores = region([g for g, _ in ranked]) if tolerance > 0 else [e for _, e in ranked]
        pick = int(np.argmax(scores))  # first maximum: the higher epsilon on ties
        group, score = ranked[pick][0], float(scores[pick])
    condition = None if group is None else condition_of(cands.sign[list(group)])
    # The best group is chosen among all candidates: all of them were tested.
    outcome = SearchOutcome(
        group=group,
        condition=condition,
        tested=len(cands),
        tested_positive=int(np.count_nonzero(cands.sign > 0)),
        tested_negative=int(np.count_nonzero(cands.sign < 0)),
    )
    return outcome, score


def _plan(
    boundary: Boundary,
    params: GraspParams,
    clock: _Clock,
    image: NDArray[np.generic] | None,
    *,
    center_of_mass_given: bool = False,
) -> GraspResult:
    if params.calibration is not None:
        return _plan_in_plane(boundary, params, clock, image, center_of_mass_given)
    normals, params = clock.run("normals", lambda: _normals(boundary, params))
    assert params.max_fit_error is not None and params.min_quality is not None
    # A fingertip does not fit closer than its width to a corner (a rejected point).
    max_fit_error = params.max_fit_error
    region = max(params.contact_tolerance or 0.0, params.finger_width)
    cands = clock.run(
        "duals",
        lambda: dual_points(boundary, normals, max_fit_error=max_fit_error, region=region),
    )
    outcome, region_eps = clock.run("search", lambda: _search(cands, boundary, normals, params))

    def _quality() -> float:
        if outcome.group is None:
            return 0.0
        # Measured again, independently of how the search ranked the group.
        return ferrari_canny_epsilon(cands.wrench[list(outcome.group)])

    epsilon = clock.run("quality", _quality)
    clock.timings_ms["total"] = sum(clock.timings_ms[s] for s in STAGES)

    found = outcome.group is not None and region_eps >= params.min_quality
    contacts: tuple[Contact, ...] = ()
    reason = None
    code: ReasonCode | None = None
    if not found:
        reason = _no_grasp_reason(len(cands), params, outcome.group is not None, region_eps)
        code = _no_grasp_code(len(cands), outcome.group is not None)
        epsilon = region_eps = 0.0
    else:
        assert outcome.group is not None
        contacts = tuple(_contact(g, boundary, normals, cands) for g in outcome.group)
    return GraspResult(
        found=found,
        condition=outcome.condition if found else None,
        contacts=contacts,
        center_of_mass=(float(boundary.center_of_mass[0]), float(boundary.center_of_mass[1])),
        quality=Quality(
            epsilon=epsilon, torque_scale=cands.torque_scale, region_epsilon=region_eps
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
    )


def _no_grasp_code(n_candidates: int, had_group: bool) -> ReasonCode:
    """The stable code of :func:`_no_grasp_reason`'s three cases."""
    if n_candidates < 4:
        return "no_candidates"
    return "below_quality_floor" if had_group else "no_force_closure"


def _plan_in_plane(
    boundary: Boundary,
    params: GraspParams,
    clock: _Clock,
    image: NDArray[np.generic] | None,
    center_of_mass_given: bool,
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
    result = _plan(planned, inner, clock, image)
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


def _no_grasp_reason(
    n_candidates: int, params: GraspParams, had_group: bool, epsilon: float
) -> str:
    if n_candidates < 4:
        return (
            f"only {n_candidates} boundary points have a tangent fit error below "
            f"{params.max_fit_error:g}; four are needed"
        )
    if had_group:
        where = (
            f" with each finger anywhere within {params.contact_tolerance:g} px of its contact"
            if params.contact_tolerance
            else ""
        )
        return (
            f"the best grasp found reaches epsilon {epsilon:.4g}{where}, below the quality "
            f"floor min_quality={params.min_quality:g}: the part has no frictionless form "
            f"closure at that margin (a round part has none at all)"
        )
    constraints = []
    if params.margin > 0:
        constraints.append(f"epsilon >= {params.margin:g}")
    if params.min_contact_distance > 0:
        constraints.append(f"contacts at least {params.min_contact_distance:g} px apart")
    if params.com_inside:
        constraints.append("the centre of mass inside the contacts")
    extra = f" with {', '.join(constraints)}" if constraints else ""
    return f"no four of the {n_candidates} candidate points are in force closure{extra}"
