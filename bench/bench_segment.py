"""Benchmark: what segmenting a camera photo costs (the scene stage on 5 and 12 MP).

Run: ``python -m bench.bench_segment``. Three 12 MP JPEGs (4000 x 3000, sensor noise 6
grey levels, quality 70, as ``tests/test_scene.py`` makes them) and one of 5 MP:

- ``lamp``: a 600 px L under a lamp of 60 grey levels (the background is flattened);
- ``small``: a 110 px L, evenly lit (Otsu's threshold splits the noise: the part is
  found in the smoothed picture);
- ``clean``: the same without noise (Otsu's threshold, as always).

For each: ``find_parts`` on the decoded picture, against the cheapest segmentation
there is, run interleaved in the same process on the same picture: one global Otsu
threshold (``find_parts(grey, threshold=otsu_threshold(grey))``, no flattening, no
check), and the whole library call ``plan_grasp_from_image`` on the JPEG bytes (decode,
scene, boundary, sub-pixel, search). Best of ``RUNS`` wall times (ms) and the ratio to
the baseline; whether the part found is the drawn one.

Prints the machine and the load average: other work on the machine shows in the figures.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import cv2
import numpy as np

from dualgrasp import decode_image, plan_grasp_from_image
from dualgrasp._image import otsu_threshold
from dualgrasp._scene import find_parts
from tests.test_scene import CAMERAS, camera_photo

RUNS = 5


def best_ms(fn: Callable[[], object], runs: int = RUNS) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append((time.perf_counter() - start) * 1e3)
    return min(times)


def run_case(name: str, size: tuple[int, int], part_px: int, lamp: float, noise: float) -> None:
    data, bbox, _ = camera_photo(size, part_px, lamp=lamp, seed=0, noise=noise)
    grey = decode_image(data)
    level = otsu_threshold(grey)
    base_runs, scene_runs = [], []
    for _ in range(RUNS):  # interleaved: the same load on both
        base_runs.append(best_ms(lambda: find_parts(grey, threshold=level), 1))
        scene_runs.append(best_ms(lambda: find_parts(grey), 1))
    base, scene = min(base_runs), min(scene_runs)
    whole = best_ms(lambda: plan_grasp_from_image(data))
    found = find_parts(grey)
    path = "smoothed" if found.smoothed else "flattened" if found.flattened else "otsu"
    result = plan_grasp_from_image(data)
    right = (
        result.found
        and result.object is not None
        and bool(np.abs(np.array(result.object.bbox) - np.array(bbox)).max() <= 2)
    )
    print(
        f"{name:<18} {base:>9.0f}ms {scene:>8.0f}ms {scene / base:>6.2f} "
        f"{whole:>8.0f}ms  {path:<10} {right}"
    )


def main() -> None:
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, opencv {cv2.__version__}; "
        f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}"
    )
    cases = [
        ("12MP lamp 600px", CAMERAS["12MP"], 600, 60.0, 6.0),
        ("12MP small 110px", CAMERAS["12MP"], 110, 0.0, 6.0),
        ("12MP clean 110px", CAMERAS["12MP"], 110, 0.0, 0.0),
        ("5MP lamp 600px", CAMERAS["5MP"], 600, 100.0, 6.0),
    ]
    print(
        f"{'picture':<18} {'global Otsu':>11} {'find_parts':>10} {'ratio':>6} "
        f"{'whole call':>10}  path       part right"
    )
    for name, size, part_px, lamp, noise in cases:
        run_case(name, size, part_px, lamp, noise)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
