"""Generators of candidate sets for the search tests (wrenches in the paper's order)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dualgrasp import Candidates


def as_candidates(wrench: NDArray[np.float64]) -> Candidates:
    """Sort wrenches into the search order (|tau| decreasing, then input order)."""
    w = np.asarray(wrench, dtype=np.float64)
    w = w[w[:, 2] != 0]
    order = np.lexsort((np.arange(len(w)), -np.abs(w[:, 2])))
    w = np.ascontiguousarray(w[order])
    tau = w[:, 2]
    return Candidates(
        index=order.astype(np.intp),
        wrench=w,
        torque=tau.copy(),
        dual=np.column_stack((-w[:, 1] / tau, w[:, 0] / tau)),
        sign=np.sign(tau).astype(np.int8),
        d=1 / np.abs(tau),
        torque_scale=1.0,
    )


def random_wrenches(rng: np.random.Generator, k: int) -> NDArray[np.float64]:
    ang = rng.uniform(0, 2 * np.pi, k)
    return np.column_stack((np.cos(ang), np.sin(ang), rng.uniform(-1, 1, k)))


def half_space_wrenches(rng: np.random.Generator, k: int) -> NDArray[np.float64]:
    """Forces that all push 'down' (n_y > 0): no four of them can be in force closure."""
    ang = rng.uniform(0.05, np.pi - 0.05, k)
    return np.column_stack((np.cos(ang), np.sin(ang), rng.uniform(-1, 1, k)))


def lattice_wrenches(rng: np.random.Generator, k: int) -> NDArray[np.float64]:
    """Axis-aligned normals and torques on a coarse grid: collinear, coincident duals."""
    normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    n = normals[rng.integers(0, 4, k)]
    tau = rng.integers(-4, 5, k) / 4.0
    tau[tau == 0] = 0.25
    return np.column_stack((n, tau))


def first_grasp_at(rng: np.random.Generator, k: int) -> NDArray[np.float64]:
    """k - 1 wrenches with no group, then one that completes a group: Appendix tests k."""
    while True:
        head = half_space_wrenches(rng, k - 1)
        # The last point pushes up, with the smallest |tau| so that it comes last.
        small = np.min(np.abs(head[:, 2])) * 0.5
        ang = rng.uniform(np.pi + 0.3, 2 * np.pi - 0.3)
        last = np.array([[np.cos(ang), np.sin(ang), small * rng.choice([-1.0, 1.0])]])
        return np.vstack((head, last))
