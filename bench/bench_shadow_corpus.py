"""Verdicts on a corpus of drawn scenes of coloured parts casting soft shadows.

Run: ``python -m bench.bench_shadow_corpus [n] [seed]``. ``n`` pictures (default 120)
drawn by ``tests.shadow_scenes`` from ``seed`` (default 1): one to three parts
(rectangle, L, triangle, plate with a bore) of random colour on a coloured or grey
table, each casting a soft shadow to one side (see that module). Each picture is
planned with the defaults and every part listed (``objects="all"``). Each drawn part is
matched to a returned one by bounding-box IoU >= 0.7 (the part's box, not the part and
its shadow's) and judged: ``right`` (grasped, centre of mass within 3 px of the drawn
cover's), ``wrong`` (grasped farther off), refused (by reason code), or ``missed`` (no
returned part matches it: a region of the part and its shadow together is one). Every
grasp that matches no drawn part is ``wrong`` too (a shadow, or a part with its shadow,
grasped). Prints the counts, every wrong one, and the time per picture.
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter

from dualgrasp import GraspParams, NoObjectError, plan_grasp_from_image
from tests.shadow_scenes import ShadowScene, box_iou, corpus, encode, true_bbox, true_center

COM_TOLERANCE_PX = 3.0
IOU_MATCH = 0.7


def verdicts(scene: ShadowScene) -> list[str]:
    """One verdict per drawn part, then ``wrong`` for each unmatched grasp."""
    try:
        result = plan_grasp_from_image(encode(scene), GraspParams(objects="all"))
    except NoObjectError:
        return ["refused no_object"] * len(scene.parts)
    returned = list(zip(result.objects, result.object_results, strict=True))
    used: set[int] = set()
    out = []
    for part in scene.parts:
        box = true_bbox(scene, part)
        best = max(
            range(len(returned)), key=lambda i: box_iou(box, returned[i][0].bbox), default=-1
        )
        if best < 0 or best in used or box_iou(box, returned[best][0].bbox) < IOU_MATCH:
            out.append("missed")
            continue
        used.add(best)
        obj, res = returned[best]
        if not res.found:
            out.append(f"refused {res.reason_code}")
            continue
        cx, cy = true_center(scene, part)
        off = math.hypot(obj.center_of_mass[0] - cx, obj.center_of_mass[1] - cy)
        out.append("right" if off <= COM_TOLERANCE_PX else f"wrong ({off:.1f} px off)")
    for i, (_, res) in enumerate(returned):
        if i not in used and res.found:
            out.append("wrong (no drawn part)")
    return out


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 120
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    counts: Counter[str] = Counter()
    parts = 0
    start = time.perf_counter()
    for scene in corpus(n, seed):
        parts += len(scene.parts)
        for name in verdicts(scene):
            key = "wrong" if name.startswith("wrong") else name
            counts[key] += 1
            if key == "wrong":
                print(f"{name}: {scene.name}")
    per = (time.perf_counter() - start) * 1e3 / n
    print(f"{n} pictures (seed {seed}), {parts} drawn parts, {per:.0f} ms each:")
    for name, count in sorted(counts.items()):
        print(f"  {name:<28} {count:>4}")


if __name__ == "__main__":
    main()
