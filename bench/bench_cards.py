"""Verdicts on drawn scenes where a shade of the table and an object under a part look
alike: labels on cards, stickers on blocks, parts in shades.

Run: ``python -m bench.bench_cards [step]``: every ``step``-th variant (default 1: all
1,680), each planned with the defaults and every part listed (``objects="all"``).

To colour, a card of the table's hue darker than the table is the table under less
light, as a shade is (``docs/scenes.md``, the colour level; "Tried and left out, fourth
session"): a rule that calls one the table calls the other so too. This corpus counts
both sides of that trade, on five coloured tables:

- ``label``: a label of another hue printed on a card of the table's hue, darker (``k``
  of the table's linear light; ``brown``: also 15 % less chroma), sharp-edged, ``m`` px
  wider than the label each way. Real parts: the card, whole; the label is none.
- ``sticker``: a block of the table's hue, darker, with a sticker of another hue in its
  middle (``in``) or as a tab across its right edge (``tab``). Real part: the block.
- ``shadow``: a coloured piece with its own cast shadow (offset (12, 9) px, a Gaussian
  penumbra), or in a shade of something out of view, over the piece (``shade``) or with
  its edge across the piece (``half``), sharp or Gaussian-edged. Real part: the piece.

Each variant is drawn with and without a black L part elsewhere (it takes the grey
level's threshold, so that the grey level lists no card), PNG and JPEG q90. Drawn in
linear light (a shade multiplies the table's linear RGB: exactly the table's
chromaticity under less light), edges antialiased by 4 x 4 supersampling, blurred by
1 px, noise 1.5 levels. A grasp is right when its box matches a real part's (IoU >=
``IOU_MATCH``) and every contact lies within ``CONTACT_PX`` of that part's drawn
outline; every other grasp is wrong, named by what it matched best. A real part with no
right grasp is missed (refused or not found). Prints the counts per family and every
wrong grasp's variant. (The scenes and the judgement are a fresh-clone review's, kept
so that a rule on what a part lies on is measured on both sides.)
"""

from __future__ import annotations

import itertools
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from functools import partial

import cv2
import numpy as np
from numpy.typing import NDArray

from dualgrasp import GraspParams, NoObjectError, plan_grasp_from_image
from tests.shadow_scenes import box_iou, to_linear, to_srgb

IOU_MATCH = 0.85
CONTACT_PX = 3.0
WIDTH, HEIGHT, SUPERSAMPLE = 800, 600, 4
TABLES = {
    "wood": (80.0, 130.0, 180.0),
    "beige": (150.0, 190.0, 225.0),
    "green": (70.0, 140.0, 60.0),
    "bluefelt": (150.0, 100.0, 45.0),
    "sage": (130.0, 170.0, 140.0),
}
HUES = {
    "blue": (220.0, 150.0, 60.0),
    "red": (50.0, 50.0, 200.0),
    "white": (240.0, 240.0, 240.0),
    "yellow": (40.0, 210.0, 230.0),
    "green": (70.0, 180.0, 60.0),
}
#: Two hues per table, not its own.
OTHER = {
    "wood": ("blue", "white"),
    "beige": ("blue", "red"),
    "green": ("red", "white"),
    "bluefelt": ("yellow", "white"),
    "sage": ("red", "blue"),
}
L_PART = np.array([[620, 420], [760, 420], [760, 560], [700, 560], [700, 480], [620, 480]], float)
LABEL = np.array([[250, 220], [430, 210], [450, 360], [260, 380]], float)
PIECE = np.array([[300, 230], [480, 220], [500, 360], [330, 380], [290, 300]], float)
BLOCK = np.array([[230, 180], [520, 170], [540, 420], [250, 440]], float)

Poly = NDArray[np.float64]
#: A drawn scene: the encoded picture and its objects (name, outline, a real part).
Drawn = tuple[bytes, list[tuple[str, Poly, bool]]]


def _lin(bgr: tuple[float, float, float]) -> NDArray[np.float64]:
    return to_linear(np.asarray(bgr, np.float64))


def _cover(poly: Poly) -> NDArray[np.float64]:
    """The share of each pixel the polygon covers (px centres at integers)."""
    big = np.zeros((HEIGHT * SUPERSAMPLE, WIDTH * SUPERSAMPLE), np.uint8)
    pts = np.rint(((poly + 0.5) * SUPERSAMPLE - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(big, [pts], 255, cv2.LINE_AA, shift=4)
    small = cv2.resize(big, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    return np.asarray(small, np.float64) / 255.0


def _paint(
    img: NDArray[np.float64], share: NDArray[np.float64], colour: NDArray[np.float64]
) -> NDArray[np.float64]:
    out: NDArray[np.float64] = img * (1.0 - share[..., None]) + colour * share[..., None]
    return out


def _encode(img: NDArray[np.float64], fmt: str) -> bytes:
    out = np.asarray(cv2.GaussianBlur(to_srgb(img), (0, 0), 1.0), np.float64)
    out += np.random.default_rng(0).normal(0.0, 1.5, out.shape)
    params = [cv2.IMWRITE_JPEG_QUALITY, 90] if fmt == ".jpg" else []
    ok, buf = cv2.imencode(fmt, np.clip(np.rint(out), 0, 255).astype(np.uint8), params)
    assert ok
    return bytes(buf.tobytes())


def _rect(x0: float, y0: float, x1: float, y1: float) -> Poly:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)


def _darker(table: tuple[float, float, float], k: float, kind: str) -> NDArray[np.float64]:
    """The table's linear colour at ``k`` of its light; ``brown``: 15 % toward its grey."""
    c = _lin(table) * k
    if kind == "brown":
        c = 0.85 * c + 0.15 * float(c @ np.array([0.0722, 0.7152, 0.2126]))
    return c


def _with_l(
    img: NDArray[np.float64], objects: list[tuple[str, Poly, bool]], dark: bool, fmt: str
) -> Drawn:
    if dark:
        img = _paint(img, _cover(L_PART), _lin((35.0, 35.0, 35.0)))
        objects.append(("L", L_PART, True))
    return _encode(img, fmt), objects


def label_scene(
    table: str, k: float, kind: str, label: str, margin: int, dark: bool, fmt: str
) -> Drawn:
    t = TABLES[table]
    img = np.empty((HEIGHT, WIDTH, 3))
    img[:] = _lin(t)
    card = _rect(250 - margin, 210 - margin, 451 + margin, 381 + margin)
    img = _paint(img, _cover(card), _darker(t, k, kind))
    img = _paint(img, _cover(LABEL), _lin(HUES[label]))
    return _with_l(img, [("card", card, True), ("label", LABEL, False)], dark, fmt)


def sticker_scene(
    table: str, k: float, kind: str, sticker: str, where: str, dark: bool, fmt: str
) -> Drawn:
    t = TABLES[table]
    img = np.empty((HEIGHT, WIDTH, 3))
    img[:] = _lin(t)
    img = _paint(img, _cover(BLOCK), _darker(t, k, kind))
    st = _rect(340, 260, 430, 330) if where == "in" else _rect(500, 260, 590, 320)
    img = _paint(img, _cover(st), _lin(HUES[sticker]))
    return _with_l(img, [("block", BLOCK, True), ("sticker", st, False)], dark, fmt)


def shadow_scene(
    table: str, piece: str, mode: str, light: float, soft: float, dark: bool, fmt: str
) -> Drawn:
    t = TABLES[table]
    own = _cover(PIECE)
    if mode == "cast":
        shade = cv2.warpAffine(own, np.array([[1, 0, 12], [0, 1, 9]], np.float32), (WIDTH, HEIGHT))
    else:
        shade = _cover(_rect(200, 150, 620 if mode == "shade" else 400, 500))
    if soft > 0:
        shade = cv2.GaussianBlur(shade, (0, 0), soft)
    img = _lin(t)[None, None, :] * (1.0 - (1.0 - light) * shade)[..., None]
    img = _paint(img, own, _lin(HUES[piece]))
    return _with_l(img, [("piece", PIECE, True)], dark, fmt)


def _off_outline(points: NDArray[np.float64], poly: Poly) -> float:
    """The largest distance (px) of ``points`` to the polygon's outline."""
    out = np.full(len(points), np.inf)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        ab = b - a
        t = np.clip((points - a) @ ab / float(ab @ ab), 0.0, 1.0)
        out = np.minimum(out, np.hypot(*(points - (a + t[:, None] * ab)).T))
    return float(out.max()) if len(points) else float("inf")


def _box(poly: Poly) -> tuple[int, int, int, int]:
    """The box (x, y, w, h) of a polygon of whole-pixel vertices, as the planner's."""
    x0, y0 = (int(v) for v in poly.min(axis=0))
    x1, y1 = (int(v) for v in poly.max(axis=0))
    return x0, y0, x1 - x0 + 1, y1 - y0 + 1


def verdicts(drawn: Drawn) -> list[str]:
    """``right <name>`` or ``wrong <name>`` per grasp, then ``missed <name>`` per real
    part with no right grasp."""
    data, objects = drawn
    try:
        result = plan_grasp_from_image(data, GraspParams(objects="all"))
    except NoObjectError:
        return [f"missed {name}" for name, _, real in objects if real]
    out, held = [], set()
    for found, answer in zip(result.objects, result.object_results, strict=True):
        if not answer.found:
            continue
        name, poly, real = max(objects, key=lambda o: box_iou(found.bbox, _box(o[1])))
        overlap = box_iou(found.bbox, _box(poly))
        points = np.array([c.point for c in answer.contacts], np.float64)
        if real and overlap >= IOU_MATCH and _off_outline(points, poly) <= CONTACT_PX:
            out.append(f"right {name}")
            held.add(name)
        else:
            out.append(f"wrong {name if overlap >= 0.5 else 'other'}")
    out += [f"missed {name}" for name, _, real in objects if real and name not in held]
    return out


def variants() -> Iterator[tuple[str, Callable[[], Drawn]]]:
    """Every variant's name and the call that draws it."""
    fmts = (".png", ".jpg")
    darker = ((0.45, 0.6, 0.75), ("exact", "brown"))
    for table, k, kind, margin, dark, fmt in itertools.product(
        TABLES, *darker, (20, 80), (True, False), fmts
    ):
        for label in OTHER[table]:
            name = f"label {table} k={k} {kind} {label} m={margin} dark={dark} {fmt}"
            yield name, partial(label_scene, table, k, kind, label, margin, dark, fmt)
    for table, k, kind, where, dark, fmt in itertools.product(
        TABLES, *darker, ("in", "tab"), (True, False), fmts
    ):
        for sticker in OTHER[table]:
            name = f"sticker {table} k={k} {kind} {sticker} {where} dark={dark} {fmt}"
            yield name, partial(sticker_scene, table, k, kind, sticker, where, dark, fmt)
    for table, mode, light, soft, dark, fmt in itertools.product(
        TABLES, ("cast", "shade", "half"), (0.5, 0.75), (0, 2, 6), (True, False), fmts
    ):
        soft_px = max(soft, 1) if mode == "cast" else soft
        for piece in OTHER[table]:
            name = f"shadow {table} {piece} {mode} light={light} soft={soft_px} dark={dark} {fmt}"
            yield name, partial(shadow_scene, table, piece, mode, light, float(soft_px), dark, fmt)


def main() -> None:
    step = int(sys.argv[1]) if len(sys.argv) > 1 else 1
    counts: Counter[tuple[str, str]] = Counter()
    start, n = time.perf_counter(), 0
    for i, (name, make) in enumerate(variants()):
        if i % step:
            continue
        n += 1
        family = name.split()[0]
        for verdict in verdicts(make()):
            counts[(family, verdict)] += 1
            if verdict.startswith("wrong"):
                print(f"{verdict}: {name}")
    per = (time.perf_counter() - start) * 1e3 / max(n, 1)
    which = "every variant" if step == 1 else f"every {step}-th variant"
    print(f"{n} pictures ({which}), {per:.0f} ms each:")
    for (family, verdict), count in sorted(counts.items()):
        print(f"  {family:<8} {verdict:<16} {count:>5}")


if __name__ == "__main__":
    main()
