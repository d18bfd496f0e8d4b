"""Stage 5: quality of a grasp, the Ferrari-Canny epsilon (paper 3.4 b).

The measures themselves (:func:`dualgrasp._closure.simplex_epsilon`, its signed variant)
live below the searches, in :mod:`dualgrasp._closure`, which both searches and this stage
use; this stage measures a chosen group again, at its contacts and over its contact
regions, and depends on no search.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._boundary import arc_positions
from ._closure import is_force_closure, signed_epsilon, simplex_epsilon
from ._types import Boundary, Normals

__all__ = [
    "boundary_wrenches",
    "ferrari_canny_epsilon",
    "region_epsilon",
    "region_samples",
    "worst_placement",
]


def ferrari_canny_epsilon(wrenches: ArrayLike) -> float:
    """Ferrari-Canny ``epsilon`` of four unit-force contacts.

    Parameters
    ----------
    wrenches : (4, 3) array_like
        ``(n_x, n_y, tau / rho)`` rows (``docs/conventions.md``), unit normal forces.

    Returns
    -------
    float
        Radius of the largest ball centred at the origin inside the convex hull of the
        four wrenches: dimensionless, 0 when they are not in force closure.
    """
    w = np.asarray(wrenches, dtype=np.float64)
    if not is_force_closure(w):
        return 0.0
    return float(simplex_epsilon(w[None])[0])


def region_epsilon(
    boundary: Boundary,
    normals: Normals,
    contacts: NDArray[np.intp],
    *,
    torque_scale: float,
    tolerance: float,
    samples: int = 5,
) -> NDArray[np.float64]:
    """Epsilon that holds wherever each finger lands within ``tolerance`` of its contact.

    A finger is never placed exactly: with each of the four contacts free to move along
    the boundary by up to ``tolerance`` (independent contact regions, as in the works
    the paper cites, [3] and [5]), this is the smallest Ferrari-Canny epsilon over
    ``samples`` evenly spaced placements per finger (all ``samples ** 4`` combinations),
    and 0 when some placement is not in force closure. A grasp that holds only because of
    one pixel's normal (a disc's staircase, a kink of a photographed outline) scores 0.

    Parameters
    ----------
    boundary : Boundary
    normals : Normals
        Normals at every boundary point.
    contacts : (n, 4) intp array
        Boundary indices of the contacts of ``n`` groups.
    torque_scale : float
        ``rho`` (px), as in the wrenches of :class:`Candidates`.
    tolerance : float
        Half-length of each contact region, along the boundary (px). 0 gives the
        epsilon of the contacts themselves.
    samples : int
        Placements per finger (odd, so that the contact itself is one).

    Returns
    -------
    (n,) float64 array
        Dimensionless, in ``[0, epsilon]``.
    """
    contacts = np.asarray(contacts, dtype=np.intp).reshape(-1, 4)
    placed = region_samples(boundary, contacts.reshape(-1), tolerance, samples)
    placed = placed.reshape(-1, 4, placed.shape[-1])  # (g, 4, s)
    s = placed.shape[-1]
    # The wrenches of the placements only (boundary_wrenches' rows, the same operations).
    wrench = _wrenches_at(boundary, normals, torque_scale, placed)  # (g, 4, s, 3)
    grid = _placements(s)  # (s^4, 4)
    choice = wrench[:, np.arange(4)[None, :], grid]  # (g, s^4, 4, 3)
    eps = signed_epsilon(choice).min(axis=1)
    return np.maximum(np.where(np.isfinite(eps), eps, 0.0), 0.0)


def worst_placement(
    boundary: Boundary,
    normals: Normals,
    contacts: NDArray[np.intp],
    *,
    torque_scale: float,
    tolerance: float,
    samples: int = 5,
) -> tuple[float, NDArray[np.intp]]:
    """One group's :func:`region_epsilon`, and where the four fingers land for it: the
    boundary indices (4,) of the placement of smallest epsilon (the first such, in the
    order of the placements; the contacts themselves when ``tolerance`` is 0)."""
    contacts = np.asarray(contacts, dtype=np.intp).reshape(4)
    placed = region_samples(boundary, contacts, tolerance, samples)  # (4, s)
    wrench = _wrenches_at(boundary, normals, torque_scale, placed[None])  # (1, 4, s, 3)
    grid = _placements(placed.shape[-1])
    eps = signed_epsilon(wrench[:, np.arange(4)[None, :], grid])[0]  # (s^4,)
    eps = np.where(np.isfinite(eps), eps, -np.inf)
    pick = int(np.argmin(eps))
    least = float(eps[pick])
    return max(least, 0.0), np.asarray(placed[np.arange(4), grid[pick]], dtype=np.intp)


@cache
def _placements(s: int) -> NDArray[np.intp]:
    """Every choice of one of ``s`` placements for each of four fingers: (s^4, 4)."""
    grid = np.stack(np.meshgrid(*[np.arange(s)] * 4, indexing="ij"), axis=-1).reshape(-1, 4)
    grid.flags.writeable = False
    return grid


def _wrenches_at(
    boundary: Boundary, normals: Normals, torque_scale: float, index: NDArray[np.intp]
) -> NDArray[np.float64]:
    """:func:`boundary_wrenches` at the boundary points ``index`` (any shape): (..., 3)."""
    rel = boundary.points[index] - boundary.center_of_mass
    n = normals.normals[index]
    tau = rel[..., 0] * n[..., 1] - rel[..., 1] * n[..., 0]
    return np.concatenate((n, (tau / torque_scale)[..., None]), axis=-1)


def boundary_wrenches(
    boundary: Boundary, normals: Normals, torque_scale: float
) -> NDArray[np.float64]:
    """``(n_x, n_y, tau / rho)`` at every boundary point: (m, 3), as :class:`Candidates`."""
    rel = boundary.points - boundary.center_of_mass
    n = normals.normals
    tau = rel[:, 0] * n[:, 1] - rel[:, 1] * n[:, 0]
    return np.column_stack((n, tau / torque_scale))


def region_samples(
    boundary: Boundary, index: NDArray[np.intp], tolerance: float, samples: int = 5
) -> NDArray[np.intp]:
    """Where a finger aimed at each boundary point may land: (k, s) boundary indices.

    ``samples`` placements evenly spaced from ``-tolerance`` to ``+tolerance`` px of arc
    length about each point, each snapped to the nearest boundary point (one placement,
    the point itself, when ``tolerance`` is 0).
    """
    pts = boundary.points
    arc, length = arc_positions(pts)
    offsets = np.linspace(-tolerance, tolerance, samples) if tolerance > 0 else np.zeros(1)
    target = (arc[np.asarray(index, dtype=np.intp)][:, None] + offsets) % length  # (k, s)
    idx = np.searchsorted(arc, target, side="right") - 1
    nxt = (idx + 1) % len(pts)
    after = np.where(nxt == 0, length, arc[nxt])
    return np.asarray(np.where(after - target < target - arc[idx], nxt, idx), dtype=np.intp)
