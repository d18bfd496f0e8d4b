"""Low-contrast parts under a lamp, with sensor noise: rendered scenes of known truth.

A part (rectangle, L, plate with holes, disc) is drawn at ``SUPERSAMPLE`` times the size
and averaged down (anti-aliased edges); its true centre of mass is that of the drawn
cover. The table is a grey level plus a lamp (a broad 2-D Gaussian spot or a linear
gradient), the part a fixed contrast above or below the table under the same light,
plus Gaussian sensor noise, saved as PNG or JPEG. Independent of the library (numpy and
OpenCV only).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

SUPERSAMPLE = 4


@dataclass(frozen=True)
class LampScene:
    """One picture's recipe; ``render`` draws it."""

    shape: str  # "rect", "L", "holes", "disc"
    size_px: int  # the part's extent across (px)
    width: int = 640
    height: int = 480
    table: float = 120.0
    contrast: float = 10.0  # part minus table (grey levels; negative: a darker part)
    lamp: str = "spot"  # "spot", "gradient", "none"
    lamp_levels: float = 60.0
    lamp_at: tuple[float, float] = (0.35, 0.4)  # spot centre / gradient direction (share)
    lamp_width: float = 0.22  # the spot's standard deviation (share of the width)
    angle_deg: float = 17.0
    noise: float = 5.0
    jpeg: int | None = None  # quality, or PNG
    offset: tuple[float, float] = (0.0, 0.0)  # part centre from the picture's centre (px)
    seed: int = 0
    reflect: bool = False  # the lamp lights the part too: contrast scales with the light

    @property
    def name(self) -> str:
        lamp = f"{self.lamp}{self.lamp_levels:g}" if self.lamp != "none" else "flat"
        if self.lamp == "spot":
            lamp += f"w{self.lamp_width:g}"
        fmt = f"jpg{self.jpeg}" if self.jpeg else "png"
        return ("r" if self.reflect else "") + (
            f"{self.shape}{self.size_px}-{self.width}x{self.height}-t{self.table:g}"
            f"c{self.contrast:+g}-{lamp}-n{self.noise:g}-{fmt}-s{self.seed}"
        )


def _polygons(scene: LampScene) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Outer polygons and holes (px, picture coordinates)."""
    s = float(scene.size_px)
    if scene.shape == "rect":
        outer = [np.array([[-0.5, -0.3], [0.5, -0.3], [0.5, 0.3], [-0.5, 0.3]]) * s]
        holes: list[NDArray[np.float64]] = []
    elif scene.shape == "L":
        outer = [
            np.array([[-0.5, -0.5], [0.0, -0.5], [0.0, 0.1], [0.5, 0.1], [0.5, 0.5], [-0.5, 0.5]])
            * s
        ]
        holes = []
    elif scene.shape == "holes":
        outer = [np.array([[-0.5, -0.35], [0.5, -0.35], [0.5, 0.35], [-0.5, 0.35]]) * s]
        t = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
        ring = np.column_stack((np.cos(t), np.sin(t)))
        holes = [ring * 0.1 * s + np.array([-0.25 * s, 0.0]), ring * 0.07 * s + [0.28 * s, 0.1 * s]]
    elif scene.shape == "disc":
        t = np.linspace(0.0, 2.0 * np.pi, 256, endpoint=False)
        outer = [np.column_stack((np.cos(t), np.sin(t))) * 0.5 * s]
        holes = []
    else:
        raise ValueError(scene.shape)
    a = np.deg2rad(scene.angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    centre = np.array([scene.width / 2 + scene.offset[0], scene.height / 2 + scene.offset[1]])
    return [p @ rot.T + centre for p in outer], [p @ rot.T + centre for p in holes]


def cover(scene: LampScene) -> NDArray[np.float64]:
    """The part's share of each pixel (0..1)."""
    k = SUPERSAMPLE
    big = np.zeros((scene.height * k, scene.width * k), dtype=np.uint8)
    outer, holes = _polygons(scene)

    def pts(p: NDArray[np.float64]) -> NDArray[np.int32]:
        # Pixel centres at integers: the big picture's sample (i + 0.5) k - 0.5.
        return np.rint(((p + 0.5) * k - 0.5) * 16).astype(np.int32)

    cv2.fillPoly(big, [pts(p) for p in outer], 255, cv2.LINE_AA, shift=4)
    if holes:
        cv2.fillPoly(big, [pts(p) for p in holes], 0, cv2.LINE_AA, shift=4)
    small = cv2.resize(big, (scene.width, scene.height), interpolation=cv2.INTER_AREA)
    return small.astype(np.float64) / 255.0


def true_center(scene: LampScene) -> tuple[float, float]:
    c = cover(scene)
    ys, xs = np.mgrid[0 : c.shape[0], 0 : c.shape[1]]
    m = float(c.sum())
    return float((c * xs).sum() / m), float((c * ys).sum() / m)


def light(scene: LampScene) -> NDArray[np.float64]:
    """The lamp's extra grey levels at each pixel (0 .. ``lamp_levels``)."""
    h, w = scene.height, scene.width
    x = np.arange(w, dtype=np.float64)[None, :] / w
    y = np.arange(h, dtype=np.float64)[:, None] / h
    if scene.lamp == "none":
        return np.zeros((h, w))
    if scene.lamp == "spot":
        cx, cy = scene.lamp_at
        g = np.exp(-((x - cx) ** 2 + ((y - cy) * h / w) ** 2) / (2 * scene.lamp_width**2))
        return scene.lamp_levels * g
    if scene.lamp == "gradient":
        dx, dy = scene.lamp_at
        ramp = dx * x + dy * y
        ramp = (ramp - ramp.min()) / max(float(ramp.max() - ramp.min()), 1e-9)
        return scene.lamp_levels * ramp
    raise ValueError(scene.lamp)


def render(scene: LampScene) -> NDArray[np.uint8]:
    lit = scene.table + light(scene)
    if scene.reflect:
        # A part reflecting (table + contrast) / table times more, under the same light.
        img = lit * (1.0 + scene.contrast / scene.table * cover(scene))
    else:
        img = lit + scene.contrast * cover(scene)
    img = img + np.random.default_rng(scene.seed).normal(0.0, scene.noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def encode(scene: LampScene) -> bytes:
    grey = render(scene)
    if scene.jpeg:
        ok, buf = cv2.imencode(".jpg", grey, [cv2.IMWRITE_JPEG_QUALITY, scene.jpeg])
    else:
        ok, buf = cv2.imencode(".png", grey)
    assert ok
    return bytes(buf.tobytes())
