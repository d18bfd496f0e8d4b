"""How many truth parts a segmentation by colour departure alone finds as regions.

Run: ``python -m scripts.probe_colour_regions [--departure K] [--corpus DIR]``.

A probe for a direction, not a rule of the planner (docs/scenes.md, "A third grey
level"): each colour photograph of the corpus is shrunk to at most ``LONG_SIDE`` px on its
long side (area average), the background's colour model is read from its border band
(``_scene._colour.background_models``, every pixel of the band taken as background), and
every pixel's departure from the background under its own light
(``_scene._colour.light_departure``: Horprasert et al. 1999's brightness and
chromaticity distortion in CIELAB, so that a shade or a shadow of the table is no
departure) is divided by the model's tolerance. Pixels past ``K`` tolerances, opened by
a 3 x 3 square, make the regions; those of ``default_min_area`` or more (at the picture's
own scale) that do not touch the frame are matched to the truth boxes by box IoU >= 0.7.

Printed per photograph and in total: the regions, the whole graspable truth parts matched
(kind ``part``, not cut), how many of those the planner does not grasp right today (read
from a ``score_photos.py --json`` file when given), and the regions matching none (what
the evidence rules would have to refuse). Nothing here is timed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from dualgrasp._image import decode_picture
from dualgrasp._scene import default_min_area
from dualgrasp._scene._colour import background_models, lab_of, light_departure
from tests.shadow_scenes import box_iou

#: The pictures are shrunk to this long side (px): the regions, not their pixels.
LONG_SIDE = 1000
#: A region matches a truth part at this box IoU (as ``score_photos.py`` matches).
MATCH_IOU = 0.7


def departure_regions(data: bytes, k: float) -> list[tuple[int, int, int, int]] | None:
    """The boxes (px of the picture as given) of the regions departing from the border's
    colour by more than ``k`` tolerances; ``None`` for a grey picture."""
    grey, colour = decode_picture(data)
    if colour is None:
        return None
    h, w = grey.shape
    s = max(1, -(-max(h, w) // LONG_SIDE))
    small = cv2.resize(colour, (w // s, h // s), interpolation=cv2.INTER_AREA)
    hh, ww = small.shape[:2]
    models = background_models(small, np.zeros((hh, ww), np.bool_))
    if models is None:
        return []
    light = models[1]
    rows, cols = np.mgrid[0:hh, 0:ww]
    lab = lab_of(small, rows.ravel(), cols.ravel())
    departure = (light_departure(lab, light) / light.tolerance).reshape(hh, ww)
    mask = cv2.morphologyEx(
        (departure > k).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)
    )
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    limit = default_min_area(h * w) / float(s * s)
    boxes = []
    for j in range(1, n):
        x, y, bw, bh, area = (int(v) for v in stats[j])
        if area < limit or x == 0 or y == 0 or x + bw == ww or y + bh == hh:
            continue
        boxes.append((x * s, y * s, bw * s, bh * s))
    return boxes


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--departure", type=float, default=1.5, help="K, in tolerances")
    ap.add_argument("--corpus", type=Path, default=Path("../shared/corpus/photos"))
    ap.add_argument("--scored", type=Path, help="a score_photos.py --json file")
    args = ap.parse_args(argv)
    truth: dict[str, Any] = json.loads((args.corpus / "truth.json").read_text())
    today: dict[str, list[dict[str, Any]]] = {}
    if args.scored is not None:
        scored = json.loads(args.scored.read_text())
        today = {p["file"]: p["truth_status"] for p in scored["photos"]}
    totals = dict.fromkeys(("regions", "matched", "new", "unmatched"), 0)
    for name in sorted(truth):
        boxes = departure_regions((args.corpus / name).read_bytes(), args.departure)
        if boxes is None:
            continue
        used: set[int] = set()
        matched = new = 0
        for i, part in enumerate(truth[name]["parts"]):
            if part["kind"] != "part" or part["cut"] or not boxes:
                continue
            best, j = max((box_iou(tuple(part["bbox"]), b), j) for j, b in enumerate(boxes))
            if best >= MATCH_IOU:
                matched += 1
                used.add(j)
                status = today.get(name, [{}] * (i + 1))[i].get("status")
                new += status is not None and status != "grasped"
        row = dict(regions=len(boxes), matched=matched, new=new, unmatched=len(boxes) - len(used))
        for key, value in row.items():
            totals[key] += value
        print(f"{name:34s} " + " ".join(f"{key}={value:3d}" for key, value in row.items()))
    print(f"K={args.departure}: " + ", ".join(f"{key} {value}" for key, value in totals.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
