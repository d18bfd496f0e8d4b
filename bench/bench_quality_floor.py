"""What the robust quality floor separates: region epsilon of parts with and without a grasp.

Run: ``python -m bench.bench_quality_floor``. With the robust defaults except the floor
itself (``min_quality=0``), prints the region epsilon (``docs/robust.md``) of the grasp
found on generated parts at 60, 160 and 400 px (binary and anti-aliased, three
rotations), on discs of radius 40 to 250 px with sub-pixel offsets, and on every whole coin
of ``skimage.data.coins()``; the default floor ``min_quality`` should lie between the
round parts and the rest. This is the measurement behind the table in ``docs/robust.md``.
"""

from __future__ import annotations

import cv2
import numpy as np

from dualgrasp import PROFILE_DEFAULTS, GraspParams, plan_grasp_from_image
from tests import shapes

MEASURE = GraspParams(min_quality=0.0)


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def region_eps(
    shape: shapes.Shape,
    angle: float,
    size: float,
    antialias: bool,
    offset: tuple[float, float] = (0.0, 0.0),
) -> float:
    side = int(size * 1.5) + 20
    part = shape.transformed(angle, size, (side / 2 + offset[0], side / 2 + offset[1]))
    img = part.render((side, side), antialias=antialias)
    return plan_grasp_from_image(_png(img), MEASURE).quality.region_epsilon


def coins() -> list[float]:
    from skimage import data

    photo = data.coins()
    _, mask = cv2.threshold(photo, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
    out = []
    for i in range(1, n):
        x, y, w, h, area = stats[i]
        whole = 0.8 < w / h < 1.25 and area > 0.6 * w * h and min(w, h) > 30
        inside = x > 2 and y > 2 and x + w < photo.shape[1] - 2 and y + h < photo.shape[0] - 2
        if not (whole and inside):
            continue
        crop = photo[y - 3 : y + h + 3, x - 3 : x + w + 3].copy()
        lab = labels[y - 3 : y + h + 3, x - 3 : x + w + 3]
        crop[(lab != 0) & (lab != i)] = 0
        out.append(plan_grasp_from_image(_png(crop), MEASURE).quality.region_epsilon)
    return out


def main() -> None:
    print(f"default min_quality = {PROFILE_DEFAULTS['robust']['min_quality']}")
    cases = [(7.37, False), (52.37, True), (0.37, False)]
    parts = [(s.name, s) for s in shapes.generated_shapes()]
    parts.append(("ellipse 1.1", shapes.ellipse(1.1)))
    for label, shape in parts:
        for size in (60, 160, 400):
            vals = [region_eps(shape, a, size, aa) for a, aa in cases]
            print(f"{label:>14} {size:>3} px: {min(vals):.3f} - {max(vals):.3f}")
    discs = []
    for radius in (40, 75, 130, 250):
        rng = np.random.default_rng(radius)
        for antialias in (False, True):
            for _ in range(3):
                off = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)))
                discs.append(region_eps(shapes.disc(), 0.0, 2 * radius, antialias, off))
    print(f"{'discs':>14} r 40-250: {min(discs):.3f} - {max(discs):.3f} ({len(discs)} parts)")
    c = coins()
    print(f"{'coins':>14}         : {min(c):.3f} - {max(c):.3f} ({len(c)} coins)")


if __name__ == "__main__":
    main()
