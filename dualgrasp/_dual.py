"""Stage 3: wrenches, torque signs and dual points of the candidate contacts.

Paper sections 2 and 3.3. Every convention used here (the sign of ``tau``, the dual point
formula, the torque scale ``rho``, the search order) is defined in ``docs/conventions.md``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._boundary import arc_positions
from ._errors import InvalidParameterError
from ._types import Boundary, Candidates, Normals

__all__ = ["TORQUE_FLOOR", "dual_points", "torque_scale"]

#: A torque ``|tau| <= TORQUE_FLOOR * rho`` is zero: its normal line passes within
#: ``1e-9 rho`` of the centre of mass, which is what the rounding of ``p x n`` amounts to
#: (a few units of 2^-53 of coordinates up to 10^6 times the part's size; the centre of
#: mass and the normals are themselves rounded). Such a point is dropped as ``tau == 0``
#: is (``docs/conventions.md``), so no dual point lies beyond ``1 / (TORQUE_FLOOR * rho)``,
#: and no sign is chosen by rounding.
TORQUE_FLOOR = 1e-9


def torque_scale(boundary: Boundary) -> float:
    """Torque scale ``rho``: the largest distance from the centre of mass to the boundary.

    Parameters
    ----------
    boundary : Boundary

    Returns
    -------
    float
        ``rho`` in px; dividing torques by it makes forces and torques comparable.
    """
    rel = boundary.points - boundary.center_of_mass
    rho = float(np.sqrt(np.max(np.einsum("ij,ij->i", rel, rel))))
    # A boundary has positive area, so some point lies off the centre of mass; a
    # centre-of-mass override placed on every point at once is impossible.
    return rho if rho > 0 else 1.0


def dual_points(
    boundary: Boundary,
    normals: Normals,
    *,
    max_fit_error: float = 1.0,
    region: float = 0.0,
) -> Candidates:
    """Candidate contacts with their wrenches and dual points, in the search order.

    A boundary point is a candidate when its tangent fit error is below
    ``max_fit_error`` (paper 3.4 a) and its normal line misses the centre of mass
    (``|tau| > TORQUE_FLOOR * rho``; otherwise its dual point lies at infinity, or would
    only by the rounding of ``tau``).

    Parameters
    ----------
    boundary : Boundary
    normals : Normals
        Unit inward normals and fit errors, one per boundary point.
    max_fit_error : float
        Threshold ``e_r`` (same units as ``normals.fit_error``).
    region : float
        With ``region > 0`` (px), a point is a candidate only when every boundary point
        within ``region`` of it, along the boundary, passes the threshold too: the whole
        contact region a finger may land in is then a smooth stretch (robust profile).

    Returns
    -------
    Candidates
        Ordered by ``d = 1 / |tau|`` increasing, ties by boundary index; ``at_infinity``
        counts the smooth points dropped for their torque. Every ``|dual|`` is below
        ``1 / (TORQUE_FLOOR * rho)``.
    """
    m = boundary.points.shape[0]
    if normals.normals.shape != (m, 2) or normals.fit_error.shape != (m,):
        raise InvalidParameterError("normals must have one row per boundary point")
    rho = torque_scale(boundary)
    smooth = normals.fit_error < max_fit_error
    if boundary.on_frame is not None:
        # The frame is no surface; with ``region`` no finger may land on it either.
        if boundary.on_frame.shape != (m,):
            raise InvalidParameterError("on_frame must have one entry per boundary point")
        smooth &= ~boundary.on_frame
    if region > 0 and not np.all(smooth):
        smooth &= _far_from_rejected(boundary.points, smooth, region)
    keep = np.flatnonzero(smooth)
    p = boundary.points[keep] - boundary.center_of_mass
    n = normals.normals[keep]
    tau = p[:, 0] * n[:, 1] - p[:, 1] * n[:, 0]
    # Zero up to rounding is zero; the scaled torque is what the predicates see, so it must
    # be non-zero itself too.
    finite = (np.abs(tau) > TORQUE_FLOOR * rho) & ((tau / rho) != 0.0)
    at_infinity = int(np.count_nonzero(~finite))
    keep, n, tau = keep[finite], n[finite], tau[finite]

    # |tau| decreasing is d increasing without dividing; ties in boundary order (a stable
    # sort of points already in that order).
    order = np.argsort(-np.abs(tau), kind="stable")
    keep, n, tau = keep[order], n[order], tau[order]
    wrench = np.column_stack((n[:, 0], n[:, 1], tau / rho))
    dual = np.column_stack((-n[:, 1] / tau, n[:, 0] / tau))
    # Fresh float64 arrays each: no copies needed.
    return Candidates(
        index=np.asarray(keep, dtype=np.intp),
        wrench=np.ascontiguousarray(wrench, dtype=np.float64),
        torque=np.asarray(tau, dtype=np.float64),
        dual=np.asarray(dual, dtype=np.float64),
        sign=np.sign(tau).astype(np.int8),
        d=np.asarray(1.0 / np.abs(tau), dtype=np.float64),
        torque_scale=rho,
        at_infinity=at_infinity,
    )


def _far_from_rejected(
    points: NDArray[np.float64], smooth: NDArray[np.bool_], region: float
) -> NDArray[np.bool_]:
    """Points farther than ``region`` (arc length, px) from every rejected point."""
    arc, length = arc_positions(points)
    bad = arc[~smooth]
    # Distance along the closed boundary to the nearest rejected point, both ways round.
    pos = np.searchsorted(bad, arc)
    after = bad[pos % bad.size] + np.where(pos == bad.size, length, 0.0)
    before = bad[(pos - 1) % bad.size] - np.where(pos == 0, length, 0.0)
    return np.asarray(np.minimum(after - arc, arc - before) > region)
