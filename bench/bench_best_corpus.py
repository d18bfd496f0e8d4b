"""Benchmark: the default profile's grasp quality and time over a corpus of parts.

Run: ``python -m bench.bench_best_corpus [--save FILE] [--against FILE] [--quick]``.

The corpus is generated here, deterministically: the test shapes (``tests/shapes.py``:
rectangle, square, triangle, L, ellipses of ratio 1.6, 1.15 and 1.1, star, gear, holed
polygon, and the square gear and shoulder disc of ``tests/test_robust_profile.py``) at
128, 300 and 600 px across, four rotations, binary and anti-aliased; random star
polygons; JPEG and lamp-lit photographs; the pipeline benchmark's part; and a few runs
with hand constraints. For each part it prints whether a grasp was found, its region
epsilon (the quality the planner reports and optimises, ``docs/robust.md``), its
nominal epsilon and the search stage's time.

``--save`` writes the figures to a JSON file; ``--against`` reads such a file (made by
another version of the code) and prints, part by part, the ratio of region epsilon and
of search time against it: the regression check for any change of the best search that
may alter the group returned. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
from collections.abc import Iterator
from pathlib import Path

# As the service's workers run (service.pool.worker_env): one BLAS / OpenMP thread, set
# before numpy loads; OpenCV's own threads are set to one in main().
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.bench_pipeline import part_png  # noqa: E402
from dualgrasp import GraspParams, plan_grasp_from_image  # noqa: E402
from tests import scenes, shapes  # noqa: E402
from tests.test_robust_profile import shoulder_disc, square_gear  # noqa: E402

Case = tuple[str, bytes, GraspParams]


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def _jpeg(img: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


def _render(shape: shapes.Shape, angle: float, size: float, antialias: bool) -> np.ndarray:
    side = int(size * 1.5) + 20
    return shape.transformed(angle, size, (side / 2 + 0.3, side / 2 - 0.2)).render(
        (side, side), antialias=antialias
    )


def corpus(quick: bool = False) -> Iterator[Case]:
    default = GraspParams()
    named = [
        (s.name, s)
        for s in (
            shapes.rectangle(),
            shapes.square(),
            shapes.triangle(),
            shapes.l_shape(),
            shapes.star(),
            shapes.gear(),
            shapes.holed_polygon(),
            square_gear(),
            shoulder_disc(),
        )
    ]
    named += [(f"ellipse{r:g}", shapes.ellipse(r)) for r in (1.6, 1.15, 1.1)]
    sizes = (128, 300) if quick else (128, 300, 600)
    angles = (0.0, 17.0) if quick else (0.0, 17.0, 33.0, 71.0)
    for label, shape in named:
        for size in sizes:
            for angle in angles:
                for aa in (False, True):
                    img = _render(shape, angle, size, aa)
                    tag = "aa" if aa else "bin"
                    yield f"{label}-{size}-{angle:g}-{tag}", _png(img), default
    rng = np.random.default_rng(20261216)
    for i in range(8 if quick else 24):
        poly = shapes.random_star_polygon(rng, int(rng.integers(5, 14)))
        part = shapes.Shape(f"random{i}", poly, corners=poly)
        size = float(rng.choice([150.0, 300.0, 500.0]))
        img = _render(part, float(rng.uniform(0, 90)), size, bool(i % 2))
        yield f"random{i}-{size:g}", _png(img), default
    for shape in (shapes.l_shape(), shapes.gear(), shapes.ellipse(1.6), shapes.triangle()):
        yield f"{shape.name}-jpeg60", _jpeg(_render(shape, 11.0, 400, True), 60), default
        placed = [scenes.Placed(shape.name, shape.transformed(11.0, 420.0, (320.0, 300.0)))]
        yield f"{shape.name}-photo", scenes.photo(placed, (600, 640), seed=3), default
    yield "pipeline-bin", part_png(False), default
    yield "pipeline-aa", part_png(True), default
    hand = [
        GraspParams(min_contact_distance=60.0),
        GraspParams(com_inside=True),
        GraspParams(finger_width=12.0),
    ]
    for shape in (shapes.l_shape(), shapes.star(), shapes.gear()):
        for j, params in enumerate(hand):
            yield f"{shape.name}-hand{j}", _png(_render(shape, 17.0, 400, True)), params


def measure(case: Case, repeats: int) -> dict[str, object]:
    name, data, params = case
    runs = [plan_grasp_from_image(data, params) for _ in range(repeats)]
    res = runs[-1]
    return {
        "name": name,
        "found": res.found,
        "region_epsilon": res.quality.region_epsilon if res.found else 0.0,
        "epsilon": res.quality.epsilon if res.found else 0.0,
        "contacts": [int(c.index) for c in res.contacts],
        "search_ms": statistics.median(r.timings_ms["search"] for r in runs),
        "total_ms": statistics.median(r.timings_ms["total"] for r in runs),
    }


def main() -> None:
    cv2.setNumThreads(1)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save", type=Path)
    ap.add_argument("--against", type=Path)
    ap.add_argument("--quick", action="store_true", help="a smaller corpus")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {platform.python_version()}, numpy {np.__version__},"
        f" opencv {cv2.__version__}"
    )
    before = {}
    if args.against:
        before = {r["name"]: r for r in json.loads(args.against.read_text())}
    rows = []
    for case in corpus(args.quick):
        row = measure(case, args.repeats)
        rows.append(row)
        line = (
            f"{row['name']:>28}: found {row['found']!s:>5} region {row['region_epsilon']:.4f}"
            f" epsilon {row['epsilon']:.4f} search {row['search_ms']:7.2f} ms"
        )
        old = before.get(str(row["name"]))
        if old is not None:
            ratio = _ratio(float(row["region_epsilon"]), float(old["region_epsilon"]))
            t = float(row["search_ms"]) / max(float(old["search_ms"]), 1e-9)
            same = "same" if row["contacts"] == old["contacts"] else "moved"
            line += f" | region x{ratio:.3f} search time x{t:.2f} {same}"
        print(line, flush=True)
    if before:
        _summary(rows, before)
    if args.save:
        args.save.write_text(json.dumps(rows, indent=1))


def _ratio(new: float, old: float) -> float:
    if old == 0.0:
        return 1.0 if new == 0.0 else float("inf")
    return new / old


def _summary(rows: list[dict[str, object]], before: dict[str, dict[str, object]]) -> None:
    common = [r for r in rows if r["name"] in before]
    ratios = [
        _ratio(float(r["region_epsilon"]), float(before[str(r["name"])]["region_epsilon"]))
        for r in common
    ]
    lost = [r["name"] for r in common if before[str(r["name"])]["found"] and not r["found"]]
    gained = [r["name"] for r in common if r["found"] and not before[str(r["name"])]["found"]]
    times = [
        float(r["search_ms"]) / max(float(before[str(r["name"])]["search_ms"]), 1e-9)
        for r in common
    ]
    moved = sum(r["contacts"] != before[str(r["name"])]["contacts"] for r in common)
    print(
        f"\n{len(common)} parts against the baseline: region epsilon ratio min"
        f" {min(ratios):.3f}, median {statistics.median(ratios):.3f}; below 0.98:"
        f" {sum(x < 0.98 for x in ratios)}, below 0.95: {sum(x < 0.95 for x in ratios)};"
        f" above 1.0: {sum(x > 1.0 for x in ratios)}, below 1.0: {sum(x < 1.0 for x in ratios)};"
        f" contacts moved: {moved}"
    )
    print(f"grasps lost: {lost or 'none'}; gained: {gained or 'none'}")
    print(
        f"search time ratio median {statistics.median(times):.2f}"
        f" (min {min(times):.2f}, max {max(times):.2f})"
    )


if __name__ == "__main__":
    main()
