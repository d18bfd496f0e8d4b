"""Verdicts on a corpus of belts between rails (the scenes of ``tests/test_scene_rails.py``,
more of them): what the planner answers, counted by kind of scene.

Run: ``python -m bench.bench_rails`` (about two minutes; ``python -m bench.bench_rails d2``
for the scenes whose name starts so). 2112 pictures of 640 x 480 and 1280 x 960 px
(:class:`tests.rails.Belt`): ``d1`` a dark plate (with or without a bore) touching, over
or 1-5 px from a dark rail; ``d2`` a dark plate on a grey belt between light rails; ``d3``
an empty belt, and a plate cut by the left edge; ``ctl`` plates clear of the rails. Each
answer is judged against the drawn truth: ``found-ok`` (the plate, its centre of mass
within 3 px, contacts within 2 px of its outline), ``found-WRONG``, ``FOUND-ON-BORE``
(the belt seen through the bore planned as a part), ``no_object``, or the reason code
and whether the part it names is the plate.

Prints the machine and the total time: other work on the machine shows in it.
"""

from __future__ import annotations

import itertools
import os
import platform
import sys
import time
from collections import Counter

import cv2
import numpy as np

import dualgrasp
from dualgrasp import plan_grasp_from_image
from tests.rails import Belt
from tests.scenes import distance_to_outline


def tone(level: float) -> str:
    return "dark" if level < 100 else "light"


def corpus() -> list[tuple[str, Belt]]:
    """The scenes, each with the name it is counted under."""
    out: list[tuple[str, Belt]] = []
    # 1: dark plate with a bore touching / overlapping / near a dark rail
    for size, rail, rl, pl, gap, bore, noise, q in itertools.product(
        [(480, 640), (960, 1280)],
        [50, 100],
        [35, 55],
        [45, 65],
        [-6, 0, 1, 2, 3, 5],
        [60.0, 0.0],
        [0.0, 3.0],
        [None, 85],
    ):
        scale = size[0] / 480
        out.append(
            (
                f"d1 touch gap={gap} bore={bore > 0}",
                Belt(
                    size=size,
                    rail=int(rail * scale),
                    rail_level=rl,
                    plate_level=pl,
                    belt=140,
                    plate=(200 * scale, 140 * scale),
                    bore=bore * scale,
                    gap=gap,
                    noise=noise,
                    quality=q,
                    seed=len(out),
                ),
            )
        )
    # 2: dark plate on a grey belt, light rails
    for size, rail, rl, belt, pl, bore, angle, noise, q in itertools.product(
        [(480, 640), (960, 1280)],
        [50, 100, 130, 160],
        [205, 225],
        [125, 155],
        [45, 70],
        [0.0, 50.0],
        [0.0, 17.0],
        [0.0, 3.0],
        [None, 80],
    ):
        scale = size[0] / 480
        r = int(rail * scale) if rail < 160 else int(150 * scale)
        out.append(
            (
                f"d2 light rail={rail} bore={bore > 0}",
                Belt(
                    size=size,
                    rail=r,
                    rail_level=rl,
                    plate_level=pl,
                    belt=belt,
                    plate=(150 * scale, 110 * scale),
                    bore=bore * scale,
                    angle=angle,
                    noise=noise,
                    quality=q,
                    seed=len(out),
                ),
            )
        )
    # 3a: empty belt between rails
    for size, rail, rl, belt, noise, q in itertools.product(
        [(480, 640), (960, 1280)],
        [50, 100, 150],
        [40, 215],
        [125, 155],
        [0.0, 3.0],
        [None, 85],
    ):
        scale = size[0] / 480
        out.append(
            (
                f"d3 empty rail={tone(rl)}",
                Belt(
                    size=size,
                    rail=int(rail * scale),
                    rail_level=rl,
                    belt=belt,
                    plate=None,
                    noise=noise,
                    quality=q,
                    seed=len(out),
                ),
            )
        )
    # 3b: a plate cut by the left edge
    for size, rail, rl, pl, noise, q in itertools.product(
        [(480, 640), (960, 1280)],
        [50, 100],
        [40, 215],
        [50, 220],
        [0.0, 3.0],
        [None, 85],
    ):
        scale = size[0] / 480
        out.append(
            (
                f"d3 cut rail={tone(rl)} plate={tone(pl)}",
                Belt(
                    size=size,
                    rail=int(rail * scale),
                    rail_level=rl,
                    belt=140,
                    plate_level=pl,
                    plate=(200 * scale, 140 * scale),
                    center_x=20.0 * scale,
                    noise=noise,
                    quality=q,
                    seed=len(out),
                ),
            )
        )
    # controls: plate well clear of the rails, dark and light rails, dark and light plates
    for size, rail, rl, pl, bore, noise, q in itertools.product(
        [(480, 640), (960, 1280)],
        [0, 50, 100],
        [40, 215],
        [50, 220],
        [0.0, 50.0],
        [0.0, 3.0],
        [None, 85],
    ):
        if rail == 0 and rl == 215:
            continue
        scale = size[0] / 480
        out.append(
            (
                f"ctl rail={tone(rl) if rail else 'none'} plate={tone(pl)}",
                Belt(
                    size=size,
                    rail=int(rail * scale),
                    rail_level=rl,
                    belt=140,
                    plate_level=pl,
                    plate=(150 * scale, 110 * scale),
                    bore=bore * scale,
                    angle=11.0,
                    noise=noise,
                    quality=q,
                    seed=len(out),
                ),
            )
        )
    return out


def judge(name: str, b: Belt) -> str:
    """The kind of answer the planner gives to ``b`` (see the module's docstring)."""
    try:
        r = plan_grasp_from_image(b.encoded())
    except dualgrasp.NoObjectError:
        return "no_object"
    placed = b.placed()
    obj = r.object
    if placed is None:
        return f"{'FOUND' if r.found else r.reason_code} (empty) obj={obj.bbox if obj else None}"
    bore = b.bore_polygon()
    com = np.array(r.center_of_mass) if r.center_of_mass is not None else None
    pts = np.array([c.point for c in r.contacts]) if r.contacts else np.zeros((0, 2))
    # The bore taken for a part: the region planned lies within the bore's box.
    on_bore = False
    if bore is not None and obj is not None:
        x, y, w, h = obj.bbox
        lo, hi = bore.min(axis=0), bore.max(axis=0)
        on_bore = x >= lo[0] - 3 and y >= lo[1] - 3 and x + w <= hi[0] + 3 and y + h <= hi[1] + 3
    truth = b.center_of_mass()
    want = placed.bbox(b.size)
    is_plate = False
    if obj is not None:
        ox, oy, ow, oh = obj.bbox
        wx, wy, ww, wh = want
        within = ox >= wx - 3 and oy >= wy - 3 and ox + ow <= wx + ww + 3 and oy + oh <= wy + wh + 3
        ix = max(0, min(ox + ow, wx + ww) - max(ox, wx))
        iy = max(0, min(oy + oh, wy + wh) - max(oy, wy))
        is_plate = within and ix * iy >= 0.85 * ww * wh
    if r.found:
        if on_bore:
            return "FOUND-ON-BORE"
        err = float(np.hypot(*(com - truth))) if com is not None else 99
        d = distance_to_outline(pts, placed.shape).max() if len(pts) else 99
        ok = is_plate and err <= 3 and d <= 2
        return f"found-{'ok' if ok else 'WRONG'}"
    return f"{r.reason_code}-{'plate' if is_plate else ('bore' if on_bore else 'other')}"


def main() -> None:
    only = sys.argv[1] if len(sys.argv) > 1 else ""
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}, numpy {np.__version__}, opencv {cv2.__version__}"
    )
    started = time.perf_counter()
    tally: dict[str, Counter[str]] = {}
    for name, b in corpus():
        if only and not name.startswith(only):
            continue
        v = judge(name, b)
        tally.setdefault(name, Counter())[v] += 1
    for name, c in tally.items():
        print(f"{name:45s} " + ", ".join(f"{k}:{n}" for k, n in sorted(c.items())))
    print(
        f"{sum(sum(c.values()) for c in tally.values())} scenes in "
        f"{time.perf_counter() - started:.0f} s"
    )


if __name__ == "__main__":
    main()
