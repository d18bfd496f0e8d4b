"""Generated pictures of several parts: a tray, cut parts, a photo with uneven light.

Every part is a :class:`tests.shapes.Shape` placed in the picture, so its true outline,
bounding box and edges are known exactly. Coordinates as in ``docs/conventions.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tests import shapes
from tests.shapes import Shape

FloatArray = NDArray[np.float64]

TRAY_SIZE = (1200, 1600)  # (height, width)


@dataclass(frozen=True)
class Placed:
    """A part as drawn: its shape in picture coordinates."""

    name: str
    shape: Shape

    def bbox(self, size: tuple[int, int]) -> tuple[int, int, int, int]:
        """``[x, y, w, h]`` of the pixels whose centre lies inside, clipped to the picture."""
        h, w = size
        p = self.shape.outer
        x0 = max(int(np.ceil(p[:, 0].min() - 0.5)), 0)
        y0 = max(int(np.ceil(p[:, 1].min() - 0.5)), 0)
        x1 = min(int(np.floor(p[:, 0].max() + 0.5)), w - 1)
        y1 = min(int(np.floor(p[:, 1].max() + 0.5)), h - 1)
        return x0, y0, x1 - x0 + 1, y1 - y0 + 1


def render(
    parts: list[Placed], size: tuple[int, int], *, supersample: int = 4
) -> NDArray[np.uint8]:
    """Bright parts (255) on a black background, anti-aliased by supersampling."""
    h, w = size
    ss = supersample
    shift = 4
    img = np.zeros((h * ss, w * ss), np.uint8)
    off = (ss - 1) / 2.0

    def pts(p: FloatArray) -> NDArray[np.int32]:
        q = (p * ss + off) * (1 << shift)
        return np.round(q).astype(np.int32).reshape(-1, 1, 2)

    for part in parts:
        cv2.fillPoly(img, [pts(part.shape.outer)], 255, lineType=cv2.LINE_8, shift=shift)
        for hole in part.shape.holes:
            cv2.fillPoly(img, [pts(hole)], 0, lineType=cv2.LINE_8, shift=shift)
    if ss > 1:
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    return img


def tray() -> tuple[NDArray[np.uint8], list[Placed], list[Placed]]:
    """The 1600 x 1200 tray: nine parts in a 3 x 3 grid (one a disc, one the largest
    fully in view), a part bigger than all cut by the left edge, one cut by the bottom.

    Returns the picture (dark background 30, parts 220), the whole parts and the cut
    ones.
    """
    grid = [
        ("rectangle", shapes.rectangle(1.0, 0.6), 0.0, 230.0),
        ("disc", shapes.disc(), 0.0, 190.0),
        ("triangle", shapes.triangle(), 10.0, 220.0),
        ("l_shape", shapes.l_shape(), 0.0, 200.0),
        ("big_rectangle", shapes.rectangle(1.0, 0.75), 15.0, 300.0),
        ("ellipse", shapes.ellipse(1.6), 30.0, 230.0),
        ("star", shapes.star(), 0.0, 230.0),
        ("holed", shapes.holed_polygon(), -10.0, 220.0),
        ("square", shapes.square(), 20.0, 170.0),
    ]
    whole = []
    for k, (name, shape, angle, scale) in enumerate(grid):
        row, col = divmod(k, 3)
        center = (620.0 + 380.0 * col, 170.0 + 320.0 * row)
        whole.append(Placed(name, shape.transformed(angle, scale, center)))
    cut = [
        Placed("cut_left", shapes.ellipse(1.3).transformed(90.0, 620.0, (60.0, 560.0))),
        Placed("cut_bottom", shapes.rectangle(1.0, 0.5).transformed(0.0, 300.0, (1000.0, 1160.0))),
    ]
    img = render(whole + cut, TRAY_SIZE)
    return (img.astype(np.float64) * (190.0 / 255.0) + 30.0).round().astype(np.uint8), whole, cut


def half_out(shape: Shape, edge: str, size: tuple[int, int] = (400, 400)) -> Placed:
    """``shape`` (scaled to 240 px) with its centre on ``edge`` of the picture, so that
    about half of it is outside."""
    h, w = size
    centers = {
        "left": (0.0, h / 2 + 7.0),
        "right": (w - 1.0, h / 2 - 5.0),
        "top": (w / 2 + 3.0, 0.0),
        "bottom": (w / 2 - 6.0, h - 1.0),
    }
    # A small offset and turn keep the cut off the shape's symmetry axes.
    return Placed(f"{shape.name}@{edge}", shape.transformed(7.0, 240.0, centers[edge]))


def photo(
    parts: list[Placed],
    size: tuple[int, int],
    *,
    seed: int = 0,
    span: float = 60.0,
    noise: float = 6.0,
    quality: int = 70,
) -> bytes:
    """A photo of bright parts under a lamp to one side, as a JPEG.

    Illumination rises smoothly from left to right (not a polynomial: a lamp's fall-off),
    so that the background goes from 90 to ``90 + span`` grey levels; parts reflect 1.6
    times more than the background (so a part on the dim side is darker than the
    background on the bright side), Gaussian sensor noise of ``noise`` grey levels,
    JPEG at ``quality``.
    """
    h, w = size
    cover = render(parts, size, supersample=8).astype(np.float64) / 255.0
    x = np.arange(w, dtype=np.float64)[None, :]
    y = np.arange(h, dtype=np.float64)[:, None]
    # Lamp beyond the right edge, a bit above the middle: inverse-square-like fall-off.
    d2 = ((x - 1.6 * w) ** 2 + (y - 0.4 * h) ** 2) / (w * w)
    light = 1.0 / (0.35 + d2)
    light = (light - light.min()) / (light.max() - light.min())
    background = 90.0 + span * light
    img = background * (1.0 + 0.6 * cover)
    img += np.random.default_rng(seed).normal(0.0, noise, size)
    grey = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", grey, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return bytes(buf.tobytes())


def encode_png(img: NDArray[np.generic]) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bytes(buf.tobytes())


def camera_png(img: NDArray[np.float64], seed: int, noise: float = 3.0) -> bytes:
    """A drawn grey picture (float grey levels) as a camera would give it: blurred by
    1 px (Gaussian sigma), sensor noise of ``noise`` grey levels (seeded), rounded and
    clipped to 8 bits, as PNG."""
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    img += np.random.default_rng(seed).normal(0.0, noise, img.shape)
    return encode_png(np.clip(np.rint(img), 0, 255).astype(np.uint8))


def distance_to_outline(points: FloatArray, shape: Shape) -> FloatArray:
    """Distance (px) from each point to the nearest segment of the shape's outlines."""
    out = np.full(len(points), np.inf)
    for poly in shape.polylines():
        a, b = poly, np.roll(poly, -1, axis=0)
        ab = b - a
        ll = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        for i0 in range(0, len(points), 256):
            q = points[i0 : i0 + 256]
            t = np.clip(np.einsum("qij,ij->qi", q[:, None] - a[None], ab) / ll, 0.0, 1.0)
            proj = a[None] + t[..., None] * ab[None]
            d = np.sqrt(np.einsum("qij,qij->qi", q[:, None] - proj, q[:, None] - proj))
            out[i0 : i0 + 256] = np.minimum(out[i0 : i0 + 256], d.min(axis=1))
    return out
