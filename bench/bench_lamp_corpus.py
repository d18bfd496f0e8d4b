"""Verdicts on a corpus of drawn lamp-lit scenes: right, refused, or grasped off the part.

Run: ``python -m bench.bench_lamp_corpus [n] [seed]``. ``n`` pictures (default 240) drawn
by ``tests.lamp_scenes`` from ``seed`` (default 1): 640 x 480 to 1600 x 1200, table grey
80-180, a lamp (a 2-D Gaussian spot, a linear gradient, or none) of 20-80 grey levels, one
part (rectangle, L, plate with two holes, disc) of 60-400 px, 10-40 grey levels off the
table either way, sensor noise sigma 0-8, PNG or JPEG q75 / q90. Each is planned with
the defaults (``plan_grasp_from_image``) and judged against the drawn cover's centre of
mass: ``right`` (found, within 3 px, not a disc), ``wrong`` (found farther off, or a
disc: no frictionless grasp holds one), or refused (by reason code; ``no_object`` for a
``NoObjectError``). Prints the counts and every wrong one, and the time per picture.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter

import numpy as np

from dualgrasp import NoObjectError, plan_grasp_from_image
from tests.lamp_scenes import LampScene, encode, true_center

SIZES = [(640, 480), (800, 600), (1024, 768), (1280, 960), (1600, 1200)]
COM_TOLERANCE_PX = 3.0


def corpus(n: int, seed: int) -> list[LampScene]:
    rng = np.random.default_rng(seed)
    scenes = []
    for i in range(n):
        w, h = SIZES[rng.integers(len(SIZES))]
        shape = ["rect", "L", "holes", "disc"][rng.integers(4)]
        size = min(int(rng.integers(60, 401)), int(0.8 * h))
        contrast = float(rng.choice([10, 12, 15, 20, 25, 30, 40])) * (
            1 if rng.random() < 0.5 else -1
        )
        lamp = ["spot", "gradient", "spot", "none"][rng.integers(4)]
        if lamp == "spot":
            at = (float(rng.uniform(0.1, 0.9)), float(rng.uniform(0.1, 0.9)))
        else:
            at = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)))
        offset = (float(rng.uniform(-0.15, 0.15) * w), float(rng.uniform(-0.1, 0.1) * h))
        scenes.append(
            LampScene(
                shape=shape,
                size_px=size,
                width=int(w),
                height=int(h),
                table=float(rng.integers(80, 181)),
                contrast=contrast,
                lamp=lamp,
                lamp_levels=float(rng.integers(20, 81)),
                lamp_at=at,
                angle_deg=float(rng.uniform(0, 90)),
                noise=float(rng.choice([0, 1, 3, 5, 8])),
                jpeg=[None, 75, 90][rng.integers(3)],
                offset=offset,
                seed=i,
            )
        )
    return scenes


def verdict(scene: LampScene) -> tuple[str, float]:
    try:
        result = plan_grasp_from_image(encode(scene))
    except NoObjectError:
        return "refused no_object", math.nan
    cx, cy = true_center(scene)
    off = math.hypot(result.center_of_mass[0] - cx, result.center_of_mass[1] - cy)
    if not result.found:
        return f"refused {result.reason_code}", off
    if scene.shape == "disc" or off > COM_TOLERANCE_PX:
        return "wrong", off
    return "right", off


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 240
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    counts: Counter[str] = Counter()
    start = time.perf_counter()
    for scene in corpus(n, seed):
        name, off = verdict(scene)
        counts[name] += 1
        if name == "wrong":
            print(f"wrong: {scene.name}: centre of mass {off:.1f} px off")
    per = (time.perf_counter() - start) * 1e3 / n
    print(f"{n} pictures (seed {seed}), {per:.0f} ms each:")
    for name, count in sorted(counts.items()):
        print(f"  {name:<28} {count:>4}")


if __name__ == "__main__":
    main()
