"""Coloured parts casting soft shadows on a coloured table: rendered scenes of known truth.

A lamp to one side of the camera lights the table; each part (rectangle, L, triangle,
plate with a bore) lies flat on it and casts its shadow onto the table, offset away from
the lamp. The shadow is the table under less light (``shadow_light`` of it): in linear
light its colour is the table's scaled, with a penumbra that grows soft with the lamp's
size (a Gaussian blur of ``penumbra_px``). The part hides its own shadow where they
overlap. Drawn at ``SUPERSAMPLE`` times the size and averaged down (anti-aliased
edges); then the camera's blur of 1 px, sensor noise and PNG or JPEG (4:2:0 chroma).
A part's true centre of mass is that of its drawn cover. Independent of the library
(numpy and OpenCV only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

SUPERSAMPLE = 4


@dataclass(frozen=True)
class ShadowPart:
    shape: str  # "rect", "L", "triangle", "bore", "disc"
    size_px: int  # its extent across (px)
    centre: tuple[float, float]  # (x, y) px
    angle_deg: float
    colour: tuple[float, float, float]  # BGR, sRGB 0..255, fully lit


@dataclass(frozen=True)
class ShadowScene:
    """One picture's recipe; :func:`render` draws it."""

    parts: tuple[ShadowPart, ...]
    table: tuple[float, float, float]  # BGR, sRGB 0..255, fully lit
    width: int = 800
    height: int = 600
    shadow_offset: tuple[float, float] = (12.0, 9.0)  # px, away from the lamp
    shadow_light: float = 0.45  # the share of the light left in the umbra
    penumbra_px: float = 4.0  # Gaussian sigma of the shadow's edge (px)
    noise: float = 2.0  # per channel (sRGB levels)
    jpeg: int | None = 90
    seed: int = 0

    @property
    def name(self) -> str:
        fmt = f"jpg{self.jpeg}" if self.jpeg else "png"
        table = "-".join(f"{c:.0f}" for c in self.table)
        return (
            f"t{table}-{len(self.parts)}parts-k{self.shadow_light:g}-p{self.penumbra_px:g}-"
            f"n{self.noise:g}-{fmt}-s{self.seed}"
        )


def polygons(part: ShadowPart) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
    """The outer polygon and the holes (px, picture coordinates)."""
    s = float(part.size_px)
    holes: list[NDArray[np.float64]] = []
    if part.shape == "rect":
        outer = np.array([[-0.5, -0.3], [0.5, -0.3], [0.5, 0.3], [-0.5, 0.3]]) * s
    elif part.shape == "L":
        outer = (
            np.array([[-0.5, -0.5], [0.0, -0.5], [0.0, 0.1], [0.5, 0.1], [0.5, 0.5], [-0.5, 0.5]])
            * s
        )
    elif part.shape == "triangle":
        outer = np.array([[-0.5, 0.35], [0.5, 0.35], [-0.1, -0.45]]) * s
    elif part.shape == "disc":
        t = np.linspace(0.0, 2.0 * np.pi, 128, endpoint=False)
        outer = np.column_stack((np.cos(t), np.sin(t))) * 0.5 * s
    elif part.shape == "bore":
        outer = np.array([[-0.5, -0.35], [0.5, -0.35], [0.5, 0.35], [-0.5, 0.35]]) * s
        t = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
        holes = [np.column_stack((np.cos(t), np.sin(t))) * 0.12 * s + [0.2 * s, 0.0]]
    else:
        raise ValueError(part.shape)
    a = np.deg2rad(part.angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    centre = np.array(part.centre)
    return outer @ rot.T + centre, [h @ rot.T + centre for h in holes]


def distance_to(points: NDArray[np.float64], part: ShadowPart) -> NDArray[np.float64]:
    """Each point's distance (px) to the drawn part's outline, and the outward normal
    of the nearest segment, as rows (distance, n_x, n_y)."""
    outer, holes = polygons(part)
    out = np.full((len(points), 3), np.inf)
    for poly, sign in [(outer, 1.0)] + [(h, -1.0) for h in holes]:
        area = 0.5 * float(
            np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
        )
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            ab = b - a
            t = np.clip((points - a) @ ab / float(ab @ ab), 0.0, 1.0)
            d = np.hypot(*(points - (a + t[:, None] * ab)).T)
            # The outward normal of a counter-clockwise outer outline (y down: clockwise
            # on screen) is (dy, -dx); a hole's the other way.
            n = np.array([ab[1], -ab[0]]) / math.hypot(*ab) * (1.0 if area > 0 else -1.0) * sign
            closer = d < out[:, 0]
            out[closer] = np.column_stack((d, np.tile(n, (len(points), 1))))[closer]
    return out


def cover(scene: ShadowScene, part: ShadowPart) -> NDArray[np.float64]:
    """The part's share of each pixel (0..1)."""
    k = SUPERSAMPLE
    big = np.zeros((scene.height * k, scene.width * k), dtype=np.uint8)
    outer, holes = polygons(part)

    def pts(p: NDArray[np.float64]) -> NDArray[np.int32]:
        # Pixel centres at integers: the big picture's sample (i + 0.5) k - 0.5.
        return np.rint(((p + 0.5) * k - 0.5) * 16).astype(np.int32)

    cv2.fillPoly(big, [pts(outer)], 255, cv2.LINE_AA, shift=4)
    if holes:
        cv2.fillPoly(big, [pts(h) for h in holes], 0, cv2.LINE_AA, shift=4)
    small = cv2.resize(big, (scene.width, scene.height), interpolation=cv2.INTER_AREA)
    return small.astype(np.float64) / 255.0


def true_center(scene: ShadowScene, part: ShadowPart) -> tuple[float, float]:
    c = cover(scene, part)
    ys, xs = np.mgrid[0 : c.shape[0], 0 : c.shape[1]]
    m = float(c.sum())
    return float((c * xs).sum() / m), float((c * ys).sum() / m)


def true_bbox(scene: ShadowScene, part: ShadowPart) -> tuple[int, int, int, int]:
    """The part's box (x, y, w, h) over the pixels it covers by half or more."""
    ys, xs = np.nonzero(cover(scene, part) >= 0.5)
    return int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


def box_iou(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    """Intersection over union of two boxes (x, y, w, h)."""
    ix = max(0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / float(a[2] * a[3] + b[2] * b[3] - inter)


def to_linear(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """sRGB levels (0-255) to linear light (0-1), the IEC 61966-2-1 curve."""
    v = v / 255.0
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def to_srgb(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Linear light (0-1, clipped) to sRGB levels (0-255)."""
    v = np.clip(v, 0.0, 1.0)
    return 255.0 * np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def render(scene: ShadowScene) -> NDArray[np.uint8]:
    """The picture as the camera saves it before encoding (BGR uint8)."""
    h, w = scene.height, scene.width
    covers = [cover(scene, p) for p in scene.parts]
    shade = np.zeros((h, w))
    dx, dy = scene.shadow_offset
    move = np.float32([[1, 0, dx], [0, 1, dy]])
    for c in covers:
        shade = np.maximum(shade, cv2.warpAffine(c, move, (w, h)))
    if scene.penumbra_px > 0:
        shade = cv2.GaussianBlur(shade, (0, 0), scene.penumbra_px)
    light = 1.0 - (1.0 - scene.shadow_light) * shade
    img = to_linear(np.array(scene.table, np.float64))[None, None, :] * light[:, :, None]
    for p, c in zip(scene.parts, covers, strict=True):
        colour = to_linear(np.array(p.colour, np.float64))
        img = img * (1.0 - c[:, :, None]) + colour[None, None, :] * c[:, :, None]
    out = to_srgb(img)
    out = cv2.GaussianBlur(out, (0, 0), 1.0)
    out += np.random.default_rng(scene.seed).normal(0.0, scene.noise, out.shape)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def encode(scene: ShadowScene) -> bytes:
    img = render(scene)
    if scene.jpeg:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, scene.jpeg])
    else:
        ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


#: Tables: coloured ones (wood, green felt, blue board, red lacquer, yellow card) and a
#: neutral grey, on which colour tells no shadow (``SHADOW_CONTRAST``).
TABLES = (
    (80.0, 130.0, 180.0),
    (70.0, 140.0, 60.0),
    (170.0, 110.0, 50.0),
    (50.0, 60.0, 170.0),
    (90.0, 200.0, 220.0),
    (150.0, 150.0, 150.0),
)


def corpus(n: int, seed: int) -> list[ShadowScene]:
    """``n`` scenes from ``seed``: one to three parts of random shape, size (90-260 px),
    angle and colour (any hue, saturation and lightness; a fifth neutral: grey, black,
    silver) apart on a table of ``TABLES``, lit from a random side (shadow offset 6-20
    px, umbra 0.3-0.7 of the light, penumbra 1.5-8 px), noise 1-4 levels, PNG or JPEG
    q75 / q90."""
    rng = np.random.default_rng(seed)
    scenes = []
    for i in range(n):
        w, h = [(800, 600), (1024, 768), (1280, 960)][int(rng.integers(3))]
        count = int(rng.integers(1, 4))
        cells = rng.permutation(6)[:count]  # a 3 x 2 grid: the parts lie apart
        parts = []
        for c in cells:
            cx = (int(c) % 3 + 0.5) * w / 3 + rng.uniform(-0.05, 0.05) * w
            cy = (int(c) // 3 + 0.5) * h / 2 + rng.uniform(-0.05, 0.05) * h
            size = int(rng.integers(90, min(260, int(0.28 * w)) + 1))
            if rng.random() < 0.2:
                v = float(rng.uniform(20, 230))
                colour = (v, v, v)
            else:
                hsv = np.uint8(
                    [[[rng.integers(0, 180), rng.integers(80, 256), rng.integers(60, 256)]]]
                )
                colour = tuple(float(x) for x in cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0])
            parts.append(
                ShadowPart(
                    shape=["rect", "L", "triangle", "bore"][int(rng.integers(4))],
                    size_px=size,
                    centre=(float(cx), float(cy)),
                    angle_deg=float(rng.uniform(0, 360)),
                    colour=colour,  # type: ignore[arg-type]
                )
            )
        a = float(rng.uniform(0, 2 * np.pi))
        d = float(rng.uniform(6, 20))
        scenes.append(
            ShadowScene(
                parts=tuple(parts),
                table=TABLES[int(rng.integers(len(TABLES)))],
                width=w,
                height=h,
                shadow_offset=(d * np.cos(a), d * np.sin(a)),
                shadow_light=float(rng.uniform(0.3, 0.7)),
                penumbra_px=float(rng.uniform(1.5, 8.0)),
                noise=float(rng.uniform(1.0, 4.0)),
                jpeg=[None, 75, 90][int(rng.integers(3))],
                seed=i,
            )
        )
    return scenes
