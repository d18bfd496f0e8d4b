"""Benchmark: the whole pipeline on a 600 x 600 PNG, per stage, for both profiles.

Run: ``python -m bench.bench_pipeline``. The part is a generated gear-like outline with a
hole (about 3000 boundary pixels), rendered binary and anti-aliased. Prints the best
of repeated runs per stage (ms) and the share of the search, and, as the baseline run in
the same process, the time to decode the PNG alone (the floor any planner pays).
"""

from __future__ import annotations

import os
import platform
import time

# As the service's workers run (service.pool.worker_env): one BLAS / OpenMP thread, set
# before numpy loads; OpenCV's own threads are set to one in main().
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from dualgrasp import GraspParams, plan_grasp_from_image  # noqa: E402


def part_png(antialias: bool) -> bytes:
    h = w = 600
    ss = 8 if antialias else 1
    t = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    r = 215 + 35 * np.tanh(3 * np.sin(15 * t)) + 20 * np.cos(2 * t)
    outer = np.column_stack((300 + r * np.cos(t), 300 + 0.8 * r * np.sin(t)))
    hole = np.column_stack((330 + 40 * np.cos(t), 290 + 30 * np.sin(t)))
    img = np.zeros((h * ss, w * ss), np.uint8)
    shift = 4

    def pts(p: np.ndarray) -> np.ndarray:
        return np.round((p * ss + (ss - 1) / 2) * (1 << shift)).astype(np.int32)[:, None]

    cv2.fillPoly(img, [pts(outer)], 255, shift=shift)
    cv2.fillPoly(img, [pts(hole)], 0, shift=shift)
    if ss > 1:
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def main() -> None:
    cv2.setNumThreads(1)
    print(
        f"machine: {platform.machine()}, {platform.python_version()}, numpy {np.__version__},"
        f" opencv {cv2.__version__}"
    )
    for antialias in (False, True):
        data = part_png(antialias)
        decode = min(
            _timed(lambda d=data: cv2.imdecode(np.frombuffer(d, np.uint8), cv2.IMREAD_UNCHANGED))
            for _ in range(50)
        )
        for profile in ("paper", "robust"):
            params = GraspParams(profile=profile)  # type: ignore[arg-type]
            runs = [plan_grasp_from_image(data, params) for _ in range(30)]
            res = runs[-1]
            best = {k: min(r.timings_ms[k] for r in runs) for k in res.timings_ms}
            stages = " ".join(f"{k}={v:.2f}" for k, v in best.items() if k != "total")
            print(
                f"{'anti-aliased' if antialias else 'binary':>12} {profile:>6}: "
                f"total {best['total']:.2f} ms ({stages}); boundary {res.search.boundary_points}"
                f" px, {res.search.candidates} candidates, tested {res.search.tested}, "
                f"found {res.found}, epsilon {res.quality.epsilon:.3f}; "
                f"total / PNG decode alone = {best['total'] / (decode * 1e3):.1f}"
            )


def _timed(fn: object) -> float:
    start = time.perf_counter()
    fn()  # type: ignore[operator]
    return time.perf_counter() - start


if __name__ == "__main__":
    main()
