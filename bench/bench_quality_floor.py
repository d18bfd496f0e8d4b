"""What the robust tolerance and floor separate: measured noise, tolerance, floor and the
region epsilon reached, on parts with and without a grasp.

Run: ``python -m bench.bench_quality_floor``. With the robust defaults except the floor
itself (``min_quality=0``, so that the region epsilon is reported even below it), prints for
each group of parts the boundary noise ``quality.noise_px`` (px), the contact tolerance and
the floor derived from it (``docs/robust.md``) and the region epsilon of the grasp found,
the margin ``region epsilon / floor`` (a grasp is returned when it is at least 1) and how
many of the parts the defaults grasp:

- generated parts at 60, 128, 160 and 400 px (binary and anti-aliased, three rotations),
  an ellipse of axis ratio 1.15 at 200 px, a 24-tooth square gear and a disc with four
  40 x 12 px shoulders in 600 px pictures: all should be grasped;
- discs of radius 20 to 250 px (binary, anti-aliased, JPEG q 75), a disc on grey with
  sensor noise sigma 8, and every whole coin of ``skimage.data.coins()``: none should be.

This is the measurement behind the table in ``docs/robust.md``.
"""

from __future__ import annotations

import platform

import cv2
import numpy as np

from dualgrasp import GraspParams, GraspResult, plan_grasp_from_image
from tests import shapes
from tests.test_robust_profile import shoulder_disc, square_gear

MEASURE = GraspParams(min_quality=0.0)


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def _jpeg(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 75])
    assert ok
    return buf.tobytes()


def _render(
    shape: shapes.Shape, angle: float, size: float, antialias: bool, side: int | None = None
) -> np.ndarray:
    side = side or int(size * 1.5) + 20
    part = shape.transformed(angle, size, (side / 2 + 0.23, side / 2 - 0.31))
    return part.render((side, side), antialias=antialias)


def _plan(data: bytes) -> tuple[GraspResult, GraspResult]:
    """The defaults' answer (noise, tolerance, floor, verdict) and the region epsilon
    reached, measured with the floor at 0 (a refused grasp reports 0)."""
    return plan_grasp_from_image(data), plan_grasp_from_image(data, MEASURE)


def coins() -> list[bytes]:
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
        out.append(_png(crop))
    return out


def _row(label: str, pairs: list[tuple[GraspResult, GraspResult]]) -> None:
    results = [r for r, _ in pairs]
    noise = [r.quality.noise_px for r in results]
    tol = [float(r.params.contact_tolerance or 0.0) for r in results]
    floor = [float(r.params.min_quality or 0.0) for r in results]
    eps = [m.quality.region_epsilon for _, m in pairs]
    found = sum(r.found for r in results)
    margin = [e / f for e, f in zip(eps, floor, strict=True)]
    print(
        f"{label:>26}: noise {min(noise):.3f}-{max(noise):.3f} px, tolerance "
        f"{min(tol):.1f}-{max(tol):.1f} px, floor {min(floor):.3f}-{max(floor):.3f}, region "
        f"epsilon {min(eps):.3f}-{max(eps):.3f}, epsilon / floor {min(margin):.2f}-"
        f"{max(margin):.2f}; grasped {found} of {len(results)}"
    )


def main() -> None:
    print(f"machine: {platform.machine()}, {platform.python_version()}")
    cases = [(7.37, False), (52.37, True), (0.37, False)]
    print("-- should be grasped")
    for shape in shapes.generated_shapes():
        for size in (60, 128, 160, 400):
            if shape.name == "gear" and size == 60:
                continue  # teeth 3.6 px high: not grasped (docs/robust.md)
            res = [_plan(_png(_render(shape, a, size, aa))) for a, aa in cases]
            _row(f"{shape.name} {size} px", res)
    _row(
        "ellipse 1.15, 200 px",
        [_plan(_png(_render(shapes.ellipse(1.15), a, 200, aa))) for a, aa in cases],
    )
    for label, shape in (
        ("24-tooth square gear", square_gear()),
        ("shoulder disc", shoulder_disc()),
    ):
        _row(label, [_plan(_png(_render(shape, a, 480, aa, 600))) for a, aa in cases])
    print("-- should be refused")
    for radius in (20, 40, 90, 250):
        res = []
        for kind in ("binary", "aa", "jpeg"):
            img = _render(shapes.disc(), 0.0, 2 * radius, kind != "binary")
            res.append(_plan(_jpeg(img) if kind == "jpeg" else _png(img)))
        _row(f"disc r {radius} (bin/aa/jpeg)", res)
    rng = np.random.default_rng(1)
    grey = 80 + _render(shapes.disc(), 0.0, 240, True, 400).astype(np.float64) * 120 / 255
    grey = np.clip(np.round(grey + rng.normal(0, 8.0, grey.shape)), 0, 255).astype(np.uint8)
    _row("disc on grey, noise 8", [_plan(_png(grey))])
    _row("coins", [_plan(c) for c in coins()])


if __name__ == "__main__":
    main()
