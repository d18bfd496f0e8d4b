"""The robust profile's verdicts: what it grasps and what it refuses, and why.

Run: ``python -m bench.bench_quality_floor [--corpus DIR]``. With the robust defaults,
prints for each group of parts the boundary noise ``quality.noise_px`` (px), the
uncertainty of the grasp's normals ``quality.normal_sigma_deg``, the grasp's probability
of force closure under it ``quality.closure_probability``, the region epsilon at the
hand's tolerance reached with the floor at 0 (``min_quality=0``: reported even below
the floor), the margin ``region epsilon / floor`` and how many of the parts the defaults
grasp, with the reason codes of the others:

- generated parts at 60, 128, 160 and 400 px (binary and anti-aliased, three rotations),
  an ellipse of axis ratio 1.15 at 200 px, a 24-tooth square gear and a disc with four
  40 x 12 px shoulders in 600 px pictures: all should be grasped;
- discs of radius 20 to 250 px (binary, anti-aliased, JPEG q 75), a disc on grey with
  sensor noise sigma 8, and every whole coin of ``skimage.data.coins()``: none should be,
  each with a reason saying the part is round;
- with ``--corpus`` (the shared corpus folder, holding ``silhouettes/`` and ``photos/``):
  the graspable silhouettes (how many grasped; each grasp checked for force closure with
  the normals of its true outline, the binary picture's region, read independently from
  the gradient of the region blurred by 1.5 px) and the discs of the photographs (how
  many of those found on their own are grasped).

Last, the smallest distance between two contacts of every default grasp above, against
the default finger separation (``min_contact_distance``).

This is the measurement behind the tables in ``docs/robust.md``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from dualgrasp import (
    PROFILE_DEFAULTS,
    DualGraspError,
    GraspParams,
    GraspResult,
    plan_grasp_from_image,
)
from tests import shapes
from tests.test_robust_profile import shoulder_disc, square_gear

MEASURE = GraspParams(min_quality=0.0)
SEPARATION = float(PROFILE_DEFAULTS["robust"]["min_contact_distance"])  # type: ignore[arg-type]
_closest: list[float] = []  # smallest contact distance of every default grasp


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


def _separation(result: GraspResult) -> None:
    if result.found:
        pts = np.array([c.point for c in result.contacts])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        _closest.append(float(d[np.triu_indices(4, 1)].min()))


def _row(label: str, pairs: list[tuple[GraspResult, GraspResult]]) -> None:
    results = [r for r, _ in pairs]
    for r in results:
        _separation(r)
    noise = [r.quality.noise_px for r in results]
    sigma = [m.quality.normal_sigma_deg for _, m in pairs]
    chance = [m.quality.closure_probability for _, m in pairs]
    floor = [float(r.params.min_quality or 0.0) for r in results]
    eps = [m.quality.region_epsilon for _, m in pairs]
    found = sum(r.found for r in results)
    margin = [e / f for e, f in zip(eps, floor, strict=True)]
    codes = Counter(r.reason_code for r in results if not r.found)
    said = sum("the part is round" in (r.reason or "") for r in results)
    why = ", ".join(f"{c} {n}" for c, n in sorted(codes.items()))
    print(
        f"{label:>26}: noise {min(noise):.3f}-{max(noise):.3f} px, normals "
        f"{min(sigma):.2f}-{max(sigma):.2f} deg, P(closure) {min(chance):.2f}-"
        f"{max(chance):.2f}, region epsilon {min(eps):.3f}-{max(eps):.3f}, epsilon / floor "
        f"{min(margin):.2f}-{max(margin):.2f}; grasped {found} of {len(results)}"
        + (f"; refused: {why}, 'round' in {said}" if codes else "")
    )


def _true_normals(mask: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Inward unit normals of a binary region at ``pts`` (px): the gradient of the
    region blurred by 1.5 px, read bilinearly (independent of the planner's fits)."""
    blur = cv2.GaussianBlur(mask.astype(np.float64), (0, 0), 1.5)
    gy, gx = np.gradient(blur)
    out = []
    for x, y in pts:
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        g = np.zeros(2)
        for dx, dy, wgt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)),
                            (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):  # fmt: skip
            g += wgt * np.array([gx[y0 + dy, x0 + dx], gy[y0 + dy, x0 + dx]])
        out.append(g / np.linalg.norm(g))
    return np.array(out)


def silhouettes(folder: str) -> None:
    """The graspable silhouettes: grasped, and in force closure on their true outline."""
    from tests.reference import exact_force_closure, face_epsilon

    with open(os.path.join(folder, "truth.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    graspable = [r for r in rows if r["graspable"] == "1" and r["touches_frame"] != "1"]
    grasped = closed = 0
    worst = 1.0
    codes: Counter[str | None] = Counter()
    for row in graspable:
        data = Path(folder, row["file"]).read_bytes()
        result = plan_grasp_from_image(data)
        if not result.found:
            codes[result.reason_code] += 1
            continue
        grasped += 1
        _separation(result)
        grey = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
        region = (grey > 127) if np.mean(grey[0]) < 128 else (grey <= 127)
        pts = np.array([c.point for c in result.contacts])
        n = _true_normals(region, pts)
        rel = pts - np.array(result.center_of_mass)
        tau = rel[:, 0] * n[:, 1] - rel[:, 1] * n[:, 0]
        w = np.column_stack((n, tau / result.quality.torque_scale))
        if exact_force_closure(w):
            closed += 1
            worst = min(worst, float(face_epsilon(w[None])[0]))
    print(
        f"silhouettes: {grasped} of {len(graspable)} graspable grasped"
        + (f" (refused: {dict(codes)})" if codes else "")
        + f"; in force closure on the true outline {closed} of {grasped}, smallest "
        f"epsilon there {worst:.3f}"
    )


def photo_discs(folder: str) -> None:
    """The discs (coins, washers) of the photographs: how many found alone are grasped."""
    truth = json.loads(Path(folder, "truth.json").read_text())
    found_alone = grasped = said = 0
    for name, entry in sorted(truth.items()):
        discs = [p["bbox"] for p in entry["parts"] if p["kind"] == "disc"]
        if not discs:
            continue
        data = Path(folder, name).read_bytes()
        try:
            result = plan_grasp_from_image(data, GraspParams(objects="all"))
        except DualGraspError:
            continue
        for part, res in zip(result.objects, result.object_results, strict=True):
            if any(_iou(part.bbox, d) >= 0.7 for d in discs):
                found_alone += 1
                grasped += res.found
                said += "the part is round" in (res.reason or "")
                _separation(res)
    print(
        f"photographed discs found on their own: {found_alone}, grasped {grasped}; "
        f"'round' in {said} of the refusals"
    )


def _iou(a: tuple[int, ...] | list[int], b: list[int]) -> float:
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    w = max(0, min(ax + aw, bx + bw) - max(ax, bx))
    h = max(0, min(ay + ah, by + bh) - max(ay, by))
    inter = w * h
    return inter / float(aw * ah + bw * bh - inter)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--corpus", help="folder holding silhouettes/ and photos/")
    args = parser.parse_args()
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
    _row(
        "ellipse 1.1, 200 px",
        [_plan(_png(_render(shapes.ellipse(1.1), a, 200, aa))) for a, aa in cases],
    )
    if args.corpus:
        silhouettes(os.path.join(args.corpus, "silhouettes"))
        photo_discs(os.path.join(args.corpus, "photos"))
    print(
        f"closest two contacts of {len(_closest)} default grasps: {min(_closest):.2f} px "
        f"(default finger separation {SEPARATION:g} px)"
    )


if __name__ == "__main__":
    main()
