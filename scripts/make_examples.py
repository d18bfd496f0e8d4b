"""Write the sample inputs under ``examples/`` that the README and ``docs/`` use.

    python scripts/make_examples.py            # examples/*.png, examples/boundary.json
    python scripts/make_examples.py --overlay  # also docs/overlay-readme.png (needs dualgrasp)

Every picture is drawn from exact geometry (numpy and OpenCV only, no randomness), so the
same OpenCV writes the same bytes; ``tests/test_examples.py`` checks the committed files
against a fresh run, pixel for pixel. Coordinates as in ``docs/conventions.md`` (x right,
y down, px).

- ``part.png``: one L-shaped plate, dark on a light table (640 x 480, grey).
- ``part_mask.png``: its segmentation as a one-channel 0/255 mask of the same size.
- ``tray.png``: six parts on a tray (800 x 600): an L, a triangle, a plate with a bore, a
  washer (round: no frictionless grasp holds it), a hexagon at (420, 430), and a plate cut
  by the picture's right edge.
- ``board.png``: a chessboard of 10 x 7 squares (9 x 6 inner corners, 25 mm squares) seen by
  a tilted camera, 640 x 480 like ``part.png``, so that its calibration applies to it.
- ``boundary.json``: the L's outline as a polygon's vertices, ``{"boundary": [[x, y], ...]}``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

TABLE = 205  # grey level of the table (8 bit): a light, matte surface
PART = 60  # grey level of the parts: dark metal
SUPERSAMPLE = 4  # drawn at 4x and area-averaged: edges anti-aliased like a camera's

#: The L of part.png (px): 200 x 160 px, arms 60 px wide.
L_PART: list[tuple[float, float]] = [
    (220, 160),
    (420, 160),
    (420, 220),
    (280, 220),
    (280, 320),
    (220, 320),
]

SQUARES = (10, 7)  # chessboard squares (columns, rows): 9 x 6 inner corners
SQUARE_MM = 25.0

Polygon = list[tuple[float, float]]


def _draw(size: tuple[int, int], outers: list[Polygon], holes: list[Polygon]) -> NDArray[np.uint8]:
    """Dark polygons with holes on the table, anti-aliased; ``size`` is (width, height)."""
    w, h = size
    ss = SUPERSAMPLE
    shift = 4  # fixed-point bits of cv2.fillPoly's vertices

    def pts(poly: Polygon) -> NDArray[np.int32]:
        p = (np.asarray(poly, np.float64) * ss + (ss - 1) / 2.0) * (1 << shift)
        return np.round(p).astype(np.int32).reshape(-1, 1, 2)

    mask = np.zeros((h * ss, w * ss), np.uint8)
    for poly in outers:
        cv2.fillPoly(mask, [pts(poly)], 255, lineType=cv2.LINE_8, shift=shift)
    for poly in holes:
        cv2.fillPoly(mask, [pts(poly)], 0, lineType=cv2.LINE_8, shift=shift)
    cover = cv2.resize(mask, (w, h), interpolation=cv2.INTER_AREA).astype(np.float64) / 255.0
    return np.round(TABLE + (PART - TABLE) * cover).astype(np.uint8)


def _circle(cx: float, cy: float, r: float, n: int = 720) -> Polygon:
    t = np.arange(n) * (2 * np.pi / n)
    return [(cx + r * np.cos(a), cy + r * np.sin(a)) for a in t]


def _regular(cx: float, cy: float, r: float, k: int, phase: float = 0.0) -> Polygon:
    return [
        (cx + r * np.cos(phase + 2 * np.pi * i / k), cy + r * np.sin(phase + 2 * np.pi * i / k))
        for i in range(k)
    ]


def part() -> NDArray[np.uint8]:
    return _draw((640, 480), [L_PART], [])


def part_mask() -> NDArray[np.uint8]:
    return np.where(part() < (TABLE + PART) / 2, 255, 0).astype(np.uint8)


def tray() -> NDArray[np.uint8]:
    outers: list[Polygon] = [
        [(60, 60), (250, 60), (250, 120), (120, 120), (120, 250), (60, 250)],  # L
        [(330, 70), (510, 70), (410, 240)],  # triangle
        [(590, 60), (750, 60), (750, 210), (590, 210)],  # plate with a bore
        _circle(170, 430, 85),  # washer
        _regular(420, 430, 90, 6, np.pi / 12),  # hexagon
        [(640, 330), (800, 330), (800, 470), (640, 470)],  # runs out on the right
    ]
    holes = [_circle(670, 135, 28), _circle(170, 430, 38)]
    return _draw((800, 600), outers, holes)


def board() -> NDArray[np.uint8]:
    """The chessboard drawn flat (2 px per mm), then seen through a tilted camera."""
    cols, rows = SQUARES
    ppm = 2  # px per mm of the flat drawing: about the picture's own scale, no aliasing
    sq = int(SQUARE_MM * ppm)
    margin = sq // 2
    flat = np.full((rows * sq + 2 * margin, cols * sq + 2 * margin), 235, np.uint8)
    for r in range(rows):
        for c in range(cols):
            if (r + c) % 2 == 0:
                y, x = margin + r * sq, margin + c * sq
                flat[y : y + sq, x : x + sq] = 25
    fh, fw = flat.shape
    # Where the flat drawing's corners land in a 640 x 480 picture: a camera looking
    # down at the board from its near side, tilted (the far edge shorter) and turned a little.
    src = np.array([[0, 0], [fw, 0], [fw, fh], [0, fh]], np.float32)
    dst = np.array([[118, 70], [548, 92], [610, 430], [40, 402]], np.float32)
    h = cv2.getPerspectiveTransform(src, dst)
    out = cv2.warpPerspective(
        flat, h, (640, 480), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=180
    )
    return np.asarray(out, np.uint8)


def boundary() -> dict[str, list[list[float]]]:
    return {"boundary": [[float(x), float(y)] for x, y in L_PART]}


def pictures() -> dict[str, NDArray[np.uint8]]:
    """Every sample picture by file name (what ``tests/test_examples.py`` compares)."""
    return {
        "part.png": part(),
        "part_mask.png": part_mask(),
        "tray.png": tray(),
        "board.png": board(),
    }


def _png(img: NDArray[np.uint8]) -> bytes:
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=EXAMPLES, help="directory (default examples/)")
    ap.add_argument(
        "--overlay", action="store_true", help="also write docs/overlay-readme.png from tray.png"
    )
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name, img in pictures().items():
        (args.out / name).write_bytes(_png(img))
    (args.out / "boundary.json").write_text(json.dumps(boundary()) + "\n")
    if args.overlay:
        sys.path.insert(0, str(ROOT))
        import dualgrasp

        data = (args.out / "tray.png").read_bytes()
        result = dualgrasp.plan_grasp_from_image(
            data, dualgrasp.GraspParams(objects="all"), keep_image=True
        )
        (ROOT / "docs" / "overlay-readme.png").write_bytes(dualgrasp.render_overlay(result))
    for f in sorted(args.out.iterdir()):
        print(f"{f.relative_to(ROOT) if f.is_relative_to(ROOT) else f}  {f.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
