"""Benchmark: the cell's constraints on the pipeline benchmark's 600 px part.

Run: ``python -m bench.bench_cell``. The anti-aliased 600 x 600 part of
:mod:`bench.bench_pipeline` (robust profile) planned with no constraint, then with two
keep-out zones (a clamp's rectangle on its left flank, a triangular label on its top
right) and a reach ``max_span`` of 450 px (the part is about 540 px across), the runs
interleaved so that both see the same load. Prints per case the best and median total
(ms) and their ratio, the search stage alone, and the independent contact regions of the
chosen grasp: the pipeline's ``regions`` stage and :func:`independent_regions` timed on
its own, interleaved with the implementation before its branch and bound
(:mod:`bench.regions_before`, the baseline: same regions, checked), and the ratio. Then
the same two on the 12 MP part of :mod:`bench.bench_scale` (the 600 px outline at 5x,
about 12 000 boundary points), planned once. The load average is printed first: on a
shared machine the figures move with it.
"""

from __future__ import annotations

import os
import platform
import time

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from dualgrasp import GraspParams, GraspResult, plan_grasp_from_image  # noqa: E402
from dualgrasp._quality import boundary_wrenches  # noqa: E402
from dualgrasp._regions import independent_regions  # noqa: E402

from . import regions_before  # noqa: E402
from .bench_pipeline import part_png  # noqa: E402
from .bench_scale import part_12mp  # noqa: E402

#: A clamp on the part's left flank and a label on its top right (px).
ZONES = ((40.0, 250.0, 90.0, 100.0), ((430.0, 90.0), (560.0, 140.0), (520.0, 240.0)))
MAX_SPAN = 450.0
RUNS = 21
RUNS_12MP = 3  # the baseline takes seconds there


def _regions_against_baseline(r: GraspResult, runs: int) -> tuple[list[float], list[float]]:
    """:func:`independent_regions` on ``r``'s grasp (the planner's hand), now and before,
    interleaved: per run, ms of each; both answers checked equal."""
    assert r.params.max_fit_error is not None and r.params.min_quality is not None
    assert r.params.min_contact_distance is not None and r.params.finger_width is not None
    apart = max(r.params.min_contact_distance, r.params.finger_width)
    wrench = boundary_wrenches(r.boundary, r.normals, r.quality.torque_scale)
    eligible = r.normals.fit_error < r.params.max_fit_error
    contacts = np.array([c.index for c in r.contacts], dtype=np.intp)
    args = (wrench, r.boundary.points, eligible, contacts, r.params.min_quality)
    now, before = [], []
    for _ in range(runs):
        start = time.perf_counter()
        a = independent_regions(*args, min_distance=apart, max_span=r.params.max_span)
        now.append((time.perf_counter() - start) * 1e3)
        start = time.perf_counter()
        b = regions_before.independent_regions(
            *args, min_distance=apart, max_span=r.params.max_span
        )
        before.append((time.perf_counter() - start) * 1e3)
        assert a is not None and b is not None and (a.start, a.end) == (b.start, b.end)
    return now, before


def _line(name: str, now: list[float], before: list[float], target: str) -> str:
    return (
        f"{name}: best {min(now):.2f} ms, median {float(np.median(now)):.2f} ms{target}; "
        f"before (bench.regions_before) best {min(before):.2f} ms, median "
        f"{float(np.median(before)):.2f} ms; x{min(before) / min(now):.1f} faster (best), "
        f"x{float(np.median(before)) / float(np.median(now)):.1f} (median)"
    )


def main() -> None:
    cv2.setNumThreads(1)
    print(
        f"machine: {platform.machine()}, {platform.python_version()}, numpy {np.__version__},"
        f" opencv {cv2.__version__}; load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}"
    )
    data = part_png(True)
    cases = {
        "no constraint": GraspParams(),
        "2 zones + max_span": GraspParams(keep_out=ZONES, max_span=MAX_SPAN),
        "contact regions": GraspParams(contact_regions=True),
    }
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in cases}
    results = {}
    for params in cases.values():  # warm-up
        plan_grasp_from_image(data, params)
    for _ in range(RUNS):
        for name, params in cases.items():
            r = plan_grasp_from_image(data, params)
            runs[name].append(r.timings_ms)
            results[name] = r
    base = None
    for name, timings in runs.items():
        total = [t["total"] for t in timings]
        search = [t["search"] for t in timings]
        regions = [t["regions"] for t in timings]
        best, median = min(total), float(np.median(total))
        if base is None:
            base = (best, median)
        r = results[name]
        lengths = ", ".join(f"{c.region.length:.0f}" for c in r.contacts if c.region is not None)
        print(
            f"{name:>20}: total best {best:.2f} ms, median {median:.2f} ms "
            f"(x{best / base[0]:.2f} best, x{median / base[1]:.2f} median); search best "
            f"{min(search):.2f} ms; regions stage best {min(regions):.2f} ms, median "
            f"{float(np.median(regions)):.2f} ms; found {r.found} {r.reason_code or ''}, "
            f"region epsilon {r.quality.region_epsilon:.3f}, region lengths [{lengths}] px"
        )
    # The regions alone, on the grasp found with them (the planner's hand).
    now, before = _regions_against_baseline(results["contact regions"], RUNS)
    print(
        _line("independent_regions alone", now, before, " (target 5 ms)")
        + f"; the pipeline's total best {base[0] if base else 0:.2f} ms"
    )
    big = plan_grasp_from_image(part_12mp(), GraspParams(contact_regions=True))
    lengths = ", ".join(f"{c.region.length:.0f}" for c in big.contacts if c.region is not None)
    now, before = _regions_against_baseline(big, RUNS_12MP)
    print(
        _line(
            f"12 MP part ({len(big.boundary.points)} boundary points), independent_regions",
            now,
            before,
            "",
        )
        + f"; region lengths [{lengths}] px; regions stage in its plan "
        f"{big.timings_ms['regions']:.0f} ms"
    )
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
