"""Stage 3: wrenches, torque signs and dual points of the candidate contacts (paper 2, 3.3)."""

from __future__ import annotations

from ._types import Boundary, Candidates, Normals

__all__ = ["dual_points", "torque_scale"]


def torque_scale(boundary: Boundary) -> float:
    """``rho``: the largest distance from the centre of mass to the boundary (px)."""
    raise NotImplementedError


def dual_points(boundary: Boundary, normals: Normals, *, max_fit_error: float = 1.0) -> Candidates:
    """Candidates (fit error below ``max_fit_error``) in the paper's search order."""
    raise NotImplementedError
