"""Benchmark: the search against a brute-force Appendix on the same inputs.

Run: ``python -m bench.bench_search`` (from the repository root). Prints, for inputs whose
first group appears only at the k-th point of the order (so the Appendix tests k points),
the time of ``dualgrasp.search_grasp`` and of two brute-force Appendix runs on the same
input: vectorised with numpy over the triples of each step (O(k^4) work, the fastest
honest brute force we have), and, up to ``--literal-max`` points, the literal loop of
``tests/reference.py`` (one group at a time, as the paper's Visual BASIC did), with the
ratios. Then a no-grasp input with several thousand candidates (the search only).
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from dualgrasp import search_grasp
from tests.wrench_sets import as_candidates

FloatArray = NDArray[np.float64]


def late_grasp(rng: np.random.Generator, k: int) -> FloatArray:
    """k - 1 forces pushing down (no group among them), then one pushing up, last in d."""
    ang = rng.uniform(0.05, np.pi - 0.05, k - 1)
    head = np.column_stack((np.cos(ang), np.sin(ang), rng.uniform(-1, 1, k - 1)))
    small = np.min(np.abs(head[:, 2])) * 0.5
    a = rng.uniform(np.pi + 0.3, 2 * np.pi - 0.3)
    return np.vstack((head, [[np.cos(a), np.sin(a), small]]))


def no_grasp(rng: np.random.Generator, k: int) -> FloatArray:
    ang = rng.uniform(0.05, np.pi - 0.05, k)
    return np.column_stack((np.cos(ang), np.sin(ang), rng.uniform(-1, 1, k)))


def brute_force(w: FloatArray) -> tuple[tuple[int, ...] | None, int]:
    """The Appendix, every triple of each step at once (lexicographic), float signs."""
    k = w.shape[0]
    tri = np.empty((0, 3), dtype=np.intp)
    for t in range(3, k):
        # All triples of the first t points, lexicographic: those of t - 1, then (i, j, t-1).
        i, j = np.triu_indices(t - 1, 1)
        tri = np.vstack((tri, np.column_stack((i, j, np.full_like(i, t - 1)))))
        a, b, c, q = w[tri[:, 0]], w[tri[:, 1]], w[tri[:, 2]], w[t]
        lam = np.stack(
            (
                np.einsum("ij,ij->i", b, np.cross(c, q)),
                -np.einsum("ij,ij->i", a, np.cross(c, q)),
                np.einsum("ij,ij->i", a, np.cross(b, q)),
                -np.einsum("ij,ij->i", a, np.cross(b, c)),
            ),
            axis=1,
        )
        ok = np.all(lam > 0, axis=1) | np.all(lam < 0, axis=1)
        if np.any(ok):
            hits = tri[ok]
            first = np.lexsort((hits[:, 2], hits[:, 1], hits[:, 0]))[0]
            return (*map(int, hits[first]), t), t + 1
    return None, k


def best_time(fn: Callable[[], object], budget_s: float, min_runs: int = 3) -> float:
    """Smallest wall time of repeated runs, in seconds."""
    best, spent, runs = float("inf"), 0.0, 0
    while runs < min_runs or spent < budget_s:
        start = time.perf_counter()
        fn()
        elapsed = time.perf_counter() - start
        best, spent, runs = min(best, elapsed), spent + elapsed, runs + 1
        if elapsed > budget_s:
            break
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="*", default=[10, 25, 50, 100, 200, 400])
    parser.add_argument("--no-grasp", type=int, default=4000)
    parser.add_argument("--literal-max", type=int, default=100)
    args = parser.parse_args()
    from tests.reference import appendix_search  # the literal loop, kept with the tests

    rng = np.random.default_rng(20261213)
    print(
        f"machine: {platform.machine()}, {platform.python_implementation()} "
        f"{platform.python_version()}, numpy {np.__version__}"
    )

    print(
        f"{'k':>5} {'tested':>6} {'search ms':>10} {'numpy bf ms':>12} {'ratio':>8}"
        f" {'literal bf ms':>14} {'ratio':>8}  same"
    )
    for k in args.sizes:
        cands = as_candidates(late_grasp(rng, k))
        out = search_grasp(cands)
        ref_group, ref_tested = brute_force(cands.wrench)
        ours = best_time(lambda c=cands: search_grasp(c), 0.5)
        theirs = best_time(lambda c=cands: brute_force(c.wrench), 2.0, min_runs=1)
        same = out.group == ref_group and out.tested == ref_tested
        literal = f"{'-':>14} {'-':>8}"
        if k <= args.literal_max:
            start = time.perf_counter()
            lit_group, _, lit_tested = appendix_search(cands.wrench)
            lit = time.perf_counter() - start
            same = same and lit_group == out.group and lit_tested == out.tested
            literal = f"{lit * 1e3:>14.1f} {lit / ours:>8.0f}"
        print(
            f"{k:>5} {out.tested:>6} {ours * 1e3:>10.3f} {theirs * 1e3:>12.1f} "
            f"{theirs / ours:>8.0f} {literal}  {'yes' if same else 'NO'}"
        )
    cands = as_candidates(no_grasp(rng, args.no_grasp))
    out = search_grasp(cands)
    ours = best_time(lambda: search_grasp(cands), 1.0)
    print(
        f"no grasp, {len(cands)} candidates: tested {out.tested}, found {out.group is not None}, "
        f"{ours * 1e3:.3f} ms"
    )


if __name__ == "__main__":
    main()
