"""Plates of known shape in mm, photographed by a tilted camera: rendered scenes for tests.

A plate is a polygon in the plane of the table (mm). The camera is a pinhole of focal
length ``FOCAL`` px, tilted ``TILT_DEG`` about its x axis, ``DISTANCE_MM`` from the plate
along its axis; its picture is ``WIDTH`` x ``HEIGHT`` px, anti-aliased by rendering at
``SUPERSAMPLE`` times the size and averaging down, with a little sensor noise. Optional
barrel distortion uses OpenCV's model. Independent of the library (numpy and OpenCV only),
so the tests can judge a grasp on the true plate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

WIDTH, HEIGHT = 1600, 1200
FOCAL = 1500.0
TILT_DEG = 35.0
DISTANCE_MM = 260.0
SUPERSAMPLE = 4
CAMERA = (FOCAL, FOCAL, WIDTH / 2, HEIGHT / 2)


def camera_homography(tilt_deg: float = TILT_DEG, distance_mm: float = DISTANCE_MM) -> FloatArray:
    """3 x 3 homography from the plane (X, Y, 1) in mm to the (undistorted) picture, px."""
    a = math.radians(tilt_deg)
    r = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    k = np.array([[FOCAL, 0, WIDTH / 2], [0, FOCAL, HEIGHT / 2], [0, 0, 1]])
    h = k @ np.column_stack((r[:, 0], r[:, 1], [0.0, 0.0, distance_mm]))
    return np.asarray(h / h[2, 2], dtype=np.float64)


def picture_to_plane(tilt_deg: float = TILT_DEG) -> tuple[float, ...]:
    """The calibration a caller gives: pixel (x, y, 1) -> plane (X, Y, W), row-major."""
    inv = np.linalg.inv(camera_homography(tilt_deg))
    return tuple(float(v) for v in (inv / inv[2, 2]).ravel())


def apply(h: FloatArray, p: FloatArray) -> FloatArray:
    q = np.column_stack((p, np.ones(len(p)))) @ h.T
    return np.asarray(q[:, :2] / q[:, 2:], dtype=np.float64)


def distort(p: FloatArray, k1: float) -> FloatArray:
    """OpenCV's radial model (k1 only) on undistorted pixels."""
    fx, fy, cx, cy = CAMERA
    x, y = (p[:, 0] - cx) / fx, (p[:, 1] - cy) / fy
    f = 1 + k1 * (x * x + y * y)
    return np.column_stack((x * f * fx + cx, y * f * fy + cy))


# --------------------------------------------------------------------------- plates


@dataclass(frozen=True)
class Plate:
    name: str
    outline: FloatArray  # (n, 2) mm, closed, positive shoelace area (y-down convention)

    def densified(self, step_mm: float = 0.25) -> FloatArray:
        out = []
        for a, b in zip(self.outline, np.roll(self.outline, -1, axis=0), strict=True):
            n = max(1, math.ceil(float(np.hypot(*(b - a))) / step_mm))
            t = np.arange(n)[:, None] / n
            out.append(a + t * (b - a))
        return np.vstack(out)

    def centroid(self) -> FloatArray:
        x, y = self.outline[:, 0], self.outline[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        c = x * yn - xn * y
        a = 0.5 * c.sum()
        return np.array([((x + xn) * c).sum(), ((y + yn) * c).sum()]) / (6 * a)

    def nearest(self, q: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        """Distance (mm) from ``q`` to the outline, the nearest point, the inward normal there."""
        a = self.outline
        b = np.roll(a, -1, axis=0)
        d = b - a
        t = np.clip(np.einsum("ij,ij->i", q - a, d) / np.einsum("ij,ij->i", d, d), 0, 1)
        p = a + t[:, None] * d
        dist = np.hypot(*(q - p).T)
        i = int(np.argmin(dist))
        e = d[i] / np.hypot(*d[i])
        return float(dist[i]), p[i], np.array([-e[1], e[0]])  # object on the right


def _positive(poly: list[tuple[float, float]]) -> FloatArray:
    p = np.array(poly, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return p if area > 0 else p[::-1].copy()


def l_plate() -> Plate:
    """An L of 120 x 80 mm, arms 35 mm wide."""
    pts = [(0, 0), (120, 0), (120, 35), (35, 35), (35, 80), (0, 80)]
    return Plate("L", _positive([(x - 50.0, y - 35.0) for x, y in pts]))


def triangle_plate() -> Plate:
    return Plate("triangle", _positive([(-55, -35), (60, -30), (-10, 50)]))


def gear_plate(teeth: int = 12) -> Plate:
    """Trapezoid teeth: root radius 38 mm, tip radius 50 mm."""
    pts = []
    for k in range(teeth):
        a0 = 2 * math.pi * k / teeth
        w = 2 * math.pi / teeth
        for frac, r in ((0.0, 38.0), (0.2, 50.0), (0.45, 50.0), (0.65, 38.0)):
            a = a0 + frac * w
            pts.append((r * math.cos(a), r * math.sin(a)))
    return Plate("gear", _positive(pts))


PLATES = (l_plate, triangle_plate, gear_plate)


def tray_plates() -> tuple[Plate, ...]:
    """Three smaller plates side by side, all in view of the tilted camera."""
    rect = _positive([(-20, -12.5), (20, -12.5), (20, 12.5), (-20, 12.5)])
    return (
        Plate("small L", l_plate().outline * 0.5 + (-60.0, 30.0)),
        Plate("small triangle", triangle_plate().outline * 0.5 + (60.0, -40.0)),
        Plate("rectangle", rect + np.array([55.0, 45.0])),
    )


def render(
    plate: Plate,
    *,
    k1: float = 0.0,
    seed: int = 0,
    holes: tuple[FloatArray, ...] = (),
    others: tuple[Plate, ...] = (),
) -> bytes:
    """PNG of the plate (bright) on the table (dark), through the tilted camera; ``holes``
    are polygons (mm) cut out of it, ``others`` more plates beside it."""
    s = SUPERSAMPLE
    canvas = np.zeros((HEIGHT * s, WIDTH * s), np.uint8)
    shift = 3
    polys = [(p.densified(), 255) for p in (plate, *others)] + [(h, 0) for h in holes]
    for poly, value in polys:
        px = apply(camera_homography(), poly)
        if k1:
            px = distort(px, k1)
        pts = np.round((px * s + (s - 1) / 2) * (1 << shift)).astype(np.int32)
        cv2.fillPoly(canvas, [pts], value, cv2.LINE_8, shift)
    small = cv2.resize(canvas, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA).astype(np.float64)
    rng = np.random.default_rng(seed)
    img = 40 + small * (170 / 255) + rng.normal(0, 2.0, small.shape)
    ok, png = cv2.imencode(".png", np.clip(np.round(img), 0, 255).astype(np.uint8))
    assert ok
    return bytes(png.tobytes())


def render_chessboard(
    inner: tuple[int, int] = (9, 6),
    square_mm: float = 20.0,
    origin: tuple[float, float] = (-80, -50),
) -> bytes:
    """A chessboard in the plane (first inner corner at ``origin``), through the camera."""
    cols, rows = inner
    s = SUPERSAMPLE
    h = camera_homography()
    canvas = np.zeros((HEIGHT * s, WIDTH * s), np.uint8)
    shift = 3

    def poly(corners: list[tuple[float, float]], value: int) -> None:
        px = apply(h, np.array(corners, dtype=np.float64))
        pts = np.round((px * s + (s - 1) / 2) * (1 << shift)).astype(np.int32)
        cv2.fillPoly(canvas, [pts], value, cv2.LINE_8, shift)

    ox, oy = origin
    margin = square_mm
    poly(
        [
            (ox - square_mm - margin, oy - square_mm - margin),
            (ox + cols * square_mm + margin, oy - square_mm - margin),
            (ox + cols * square_mm + margin, oy + rows * square_mm + margin),
            (ox - square_mm - margin, oy + rows * square_mm + margin),
        ],
        235,
    )
    for i in range(cols + 1):
        for j in range(rows + 1):
            if (i + j) % 2 == 0:
                x0, y0 = ox + (i - 1) * square_mm, oy + (j - 1) * square_mm
                poly(
                    [
                        (x0, y0),
                        (x0 + square_mm, y0),
                        (x0 + square_mm, y0 + square_mm),
                        (x0, y0 + square_mm),
                    ],
                    20,
                )
    small = cv2.resize(canvas, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    ok, png = cv2.imencode(".png", small)
    assert ok
    return bytes(png.tobytes())
