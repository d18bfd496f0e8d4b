"""The whole pipeline, stage after stage, with a timing for each.

image -> boundary -> normals -> dual points -> search -> quality, as in paper section 3.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._boundary import boundary_from_mask, boundary_from_points
from ._dual import dual_points
from ._image import decode_image, segment_image
from ._normals import fit_normals
from ._quality import ferrari_canny_epsilon
from ._search import search_grasp
from ._types import (
    Boundary,
    Contact,
    GraspParams,
    GraspResult,
    Quality,
    SearchStats,
)

__all__ = ["plan_grasp_from_boundary", "plan_grasp_from_image"]

T = TypeVar("T")

STAGES = ("decode", "boundary", "normals", "duals", "search", "quality")


class _Clock:
    """Per-stage wall time in milliseconds (``time.perf_counter``)."""

    def __init__(self) -> None:
        self.timings_ms: dict[str, float] = {}

    def run(self, stage: str, fn: Callable[[], T]) -> T:
        start = time.perf_counter()
        out = fn()
        self.timings_ms[stage] = (time.perf_counter() - start) * 1e3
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
        Planner parameters; the paper's defaults when omitted.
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
        mask = segment_image(image, threshold=params.threshold, invert=params.invert)
        return boundary_from_mask(mask, center_of_mass=center_of_mass)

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
    boundary = clock.run(
        "boundary", lambda: boundary_from_points(points, center_of_mass=center_of_mass)
    )
    return _plan(boundary, params, clock, None)


def _plan(
    boundary: Boundary,
    params: GraspParams,
    clock: _Clock,
    image: NDArray[np.generic] | None,
) -> GraspResult:
    normals = clock.run("normals", lambda: fit_normals(boundary.points, params.neighbors))
    cands = clock.run(
        "duals", lambda: dual_points(boundary, normals, max_fit_error=params.max_fit_error)
    )
    outcome = clock.run("search", lambda: search_grasp(cands, margin=params.margin))

    def _quality() -> float:
        if outcome.group is None:
            return 0.0
        return ferrari_canny_epsilon(cands.wrench[list(outcome.group)])

    epsilon = clock.run("quality", _quality)
    clock.timings_ms["total"] = sum(clock.timings_ms[s] for s in STAGES)

    contacts: tuple[Contact, ...] = ()
    reason = None
    if outcome.group is None:
        reason = _no_grasp_reason(len(cands), params)
    else:
        contacts = tuple(
            Contact(
                index=int(cands.index[g]),
                point=(
                    float(boundary.points[cands.index[g], 0]),
                    float(boundary.points[cands.index[g], 1]),
                ),
                normal=(
                    float(normals.normals[cands.index[g], 0]),
                    float(normals.normals[cands.index[g], 1]),
                ),
                dual=(float(cands.dual[g, 0]), float(cands.dual[g, 1])),
                sign=int(cands.sign[g]),
            )
            for g in outcome.group
        )
    return GraspResult(
        found=outcome.group is not None,
        condition=outcome.condition,
        contacts=contacts,
        center_of_mass=(float(boundary.center_of_mass[0]), float(boundary.center_of_mass[1])),
        quality=Quality(epsilon=epsilon, torque_scale=cands.torque_scale),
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


def _no_grasp_reason(n_candidates: int, params: GraspParams) -> str:
    if n_candidates < 4:
        return (
            f"only {n_candidates} boundary points have a tangent fit error below "
            f"{params.max_fit_error:g}; four are needed"
        )
    if params.margin > 0:
        return (
            f"no four of the {n_candidates} candidate points are in force closure "
            f"with epsilon >= {params.margin:g}"
        )
    return f"no four of the {n_candidates} candidate points are in force closure"
