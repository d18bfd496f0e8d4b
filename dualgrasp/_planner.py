"""The whole pipeline, stage after stage, with a timing for each.

image -> boundary -> normals -> dual points -> search -> quality, as in paper section 3.
The ``robust`` profile inserts a sub-pixel stage after the boundary and searches for the
best group; the ``paper`` profile is the paper exactly (``docs/robust.md``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._best import best_grasp
from ._boundary import boundary_from_mask, boundary_from_points
from ._closure import condition_of
from ._constraints import HandConstraints
from ._dual import dual_points
from ._image import decode_image, otsu_threshold, segment_image
from ._normals import fit_normals, fit_normals_adaptive, robust_window
from ._quality import ferrari_canny_epsilon, region_epsilon
from ._search import search_grasp
from ._subpixel import subpixel_boundary
from ._types import (
    Boundary,
    Candidates,
    Contact,
    GraspParams,
    GraspResult,
    Normals,
    Quality,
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
) -> GraspResult:
    """Plan four frictionless grasping points from encoded image bytes.

    Parameters
    ----------
    data : bytes
        PNG, JPEG, BMP, TIFF or WebP, grey or colour, 8 or 16 bit.
    params : GraspParams, optional
        Planner parameters; the robust profile's defaults when omitted.
    center_of_mass : (x, y), optional
        Override of the centre of mass (px), for parts of non-uniform density.
    max_pixels : int, optional
        Refuse (``ImageTooLargeError``) an image declaring more pixels than this.
    keep_image : bool
        Keep the decoded grey image in the result (for :func:`render_overlay`).

    Returns
    -------
    GraspResult
        Coordinates as in ``docs/conventions.md``.

    Raises
    ------
    UnsupportedImageError, ImageTooLargeError, NoObjectError, InvalidParameterError
    """
    params = params or GraspParams()
    clock = _Clock()
    image = clock.run("decode", lambda: decode_image(data, max_pixels=max_pixels))

    def _boundary() -> Boundary:
        level = params.threshold
        if params.profile == "robust" and level is None:
            # The sub-pixel stage needs the threshold the segmentation used: once.
            level = otsu_threshold(image)
        mask = segment_image(image, threshold=level, invert=params.invert)
        boundary = boundary_from_mask(mask, center_of_mass=center_of_mass)
        if params.profile == "robust":
            boundary = subpixel_boundary(boundary, image, level=level)
        return boundary

    boundary = clock.run("boundary", _boundary)
    return _plan(boundary, params, clock, image if keep_image else None)


def plan_grasp_from_boundary(
    points: ArrayLike,
    params: GraspParams | None = None,
    *,
    center_of_mass: Sequence[float] | None = None,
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

    Raises
    ------
    InvalidBoundaryError, InvalidParameterError
    """
    params = params or GraspParams()
    clock = _Clock()
    clock.timings_ms["decode"] = 0.0

    def _boundary() -> Boundary:
        boundary = boundary_from_points(points, center_of_mass=center_of_mass)
        if params.profile == "robust":
            boundary = subpixel_boundary(boundary, None)
        return boundary

    boundary = clock.run("boundary", _boundary)
    return _plan(boundary, params, clock, None)


def _normals(boundary: Boundary, params: GraspParams) -> tuple[Normals, GraspParams]:
    if params.profile == "paper":
        params = params.with_profile_defaults()
        assert params.neighbors is not None
        return fit_normals(boundary.points, params.neighbors), params
    neighbors, max_fit_error = robust_window(boundary)
    size = float(np.sqrt(boundary.area))
    tolerance = round(max(_MIN_TOLERANCE_PX, _TOLERANCE_SHARE * size), 2)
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
    constraints = HandConstraints(rel, params.min_contact_distance, params.com_inside)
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
        min_contact_distance=params.min_contact_distance,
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
) -> GraspResult:
    normals, params = clock.run("normals", lambda: _normals(boundary, params))
    assert params.max_fit_error is not None and params.min_quality is not None
    max_fit_error, region = params.max_fit_error, params.contact_tolerance or 0.0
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
    if not found:
        reason = _no_grasp_reason(len(cands), params, outcome.group is not None, region_eps)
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
        image=image,
    )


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
