"""The whole request on the 600 px part, this tree's library against another's, in one
process, interleaved: the ratio of their times, on a machine shared with other work.

Run: ``python -m scripts.ab_speed BASELINE_TREE [--runs N]`` (``BASELINE_TREE``: a
checkout holding ``dualgrasp/``, e.g. ``/work/main``). The baseline's ``dualgrasp``
package is copied under another name into a temporary directory and imported beside
this one; the two plan the same bytes (``bench.bench_pipeline.part_png``) turn about,
so that drift in the machine's load weighs on both alike. Prints the p50 of each, in
wall time and in the process's CPU time (which does not count the waits for a core),
their ratios, whether both gave the same contacts, and the load average.
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import cv2  # noqa: E402

import dualgrasp  # noqa: E402
from bench.bench_pipeline import part_png  # noqa: E402


def _load() -> str:
    with open("/proc/loadavg") as f:
        return " ".join(f.read().split()[:3])


def main() -> None:
    cv2.setNumThreads(1)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", type=Path, help="a tree holding the baseline dualgrasp/")
    parser.add_argument("--runs", type=int, default=40)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        # The package imports itself relatively: under another name it is another module.
        shutil.copytree(args.baseline / "dualgrasp", Path(tmp) / "dualgrasp_baseline")
        sys.path.insert(0, tmp)
        base = importlib.import_module("dualgrasp_baseline")
        data = part_png(True)
        plans = {
            "baseline": base.plan_grasp_from_image,
            "this tree": dualgrasp.plan_grasp_from_image,
        }
        for plan in plans.values():  # warm: imports, caches
            plan(data)
        wall: dict[str, list[float]] = {name: [] for name in plans}
        cpu: dict[str, list[float]] = {name: [] for name in plans}
        print(f"load average {_load()}")
        for _ in range(args.runs):
            for name, plan in plans.items():
                w0, c0 = time.perf_counter(), time.process_time()
                plan(data)
                cpu[name].append(time.process_time() - c0)
                wall[name].append(time.perf_counter() - w0)
        same = [(c.index, c.point) for c in base.plan_grasp_from_image(data).contacts] == [
            (c.index, c.point) for c in dualgrasp.plan_grasp_from_image(data).contacts
        ]
    for label, times in (("wall", wall), ("CPU", cpu)):
        b, t = (statistics.median(times[name]) for name in plans)
        print(
            f"{label:>4} p50: baseline {b * 1e3:6.1f} ms, this tree {t * 1e3:6.1f} ms, "
            f"ratio {t / b:.3f}"
        )
    print(f"same contacts: {'yes' if same else 'NO'}; load average after {_load()}")


if __name__ == "__main__":
    main()
