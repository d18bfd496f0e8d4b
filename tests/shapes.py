"""Parts with known geometry for the tests: polygons and curves, rendered or as points.

A shape is its outer outline plus holes, each a closed polyline of (x, y) vertices in
image coordinates (``docs/conventions.md``). Curves are sampled densely enough that the
polyline's own normals are exact to well under 0.1 degree.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _signed_area(poly: FloatArray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@dataclass(frozen=True)
class Shape:
    name: str
    outer: FloatArray
    holes: tuple[FloatArray, ...] = ()
    corners: FloatArray = field(default_factory=lambda: np.empty((0, 2)))
    circular: bool = False

    def transformed(self, angle_deg: float, scale: float, center: tuple[float, float]) -> Shape:
        a = np.deg2rad(angle_deg)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])

        def tf(p: FloatArray) -> FloatArray:
            return np.asarray(p @ rot.T * scale + np.asarray(center))

        return Shape(
            self.name,
            tf(self.outer),
            tuple(tf(h) for h in self.holes),
            tf(self.corners) if len(self.corners) else self.corners,
            self.circular,
        )

    # -------------------------------------------------------------- geometry

    def polylines(self) -> list[FloatArray]:
        """Outer positive area, holes negative (object on the right of every edge)."""
        out = [self.outer if _signed_area(self.outer) > 0 else self.outer[::-1]]
        for h in self.holes:
            out.append(h if _signed_area(h) < 0 else h[::-1])
        return out

    def area_centroid(self) -> FloatArray:
        total, acc = 0.0, np.zeros(2)
        for p in self.polylines():
            x, y = p[:, 0], p[:, 1]
            xn, yn = np.roll(x, -1), np.roll(y, -1)
            cr = x * yn - xn * y
            a = 0.5 * cr.sum()
            acc += np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / 6.0
            total += a
        return acc / total

    def true_normals(self, pts: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Inward unit normal of the nearest outline segment, and distance to a corner."""
        segs_a, segs_b = [], []
        for p in self.polylines():
            segs_a.append(p)
            segs_b.append(np.roll(p, -1, axis=0))
        a, b = np.vstack(segs_a), np.vstack(segs_b)
        ab = b - a
        ll = np.einsum("ij,ij->i", ab, ab)
        normals = np.empty((len(pts), 2))
        for i0 in range(0, len(pts), 256):
            q = pts[i0 : i0 + 256]
            t = np.clip(np.einsum("qij,ij->qi", q[:, None] - a[None], ab) / ll, 0, 1)
            proj = a[None] + t[..., None] * ab[None]
            d2 = np.einsum("qij,qij->qi", q[:, None] - proj, q[:, None] - proj)
            k = np.argmin(d2, axis=1)
            tang = ab[k] / np.sqrt(ll[k])[:, None]
            normals[i0 : i0 + 256] = np.column_stack((-tang[:, 1], tang[:, 0]))
        if len(self.corners):
            dc = np.sqrt(((pts[:, None] - self.corners[None]) ** 2).sum(-1)).min(axis=1)
        else:
            dc = np.full(len(pts), np.inf)
        return normals, dc

    # -------------------------------------------------------------- rendering

    def render(self, size: tuple[int, int], antialias: bool = False) -> NDArray[np.uint8]:
        """Bright part on a dark background; anti-aliased by 16x supersampling."""
        h, w = size
        ss = 16 if antialias else 1
        shift = 4
        img = np.zeros((h * ss, w * ss), np.uint8)
        # Pixel centres at integer coordinates: the supersampled grid is offset by half a
        # coarse pixel so that averaging keeps the same origin.
        off = (ss - 1) / 2.0

        def pts(p: FloatArray) -> NDArray[np.int32]:
            q = (p * ss + off) * (1 << shift)
            return np.round(q).astype(np.int32).reshape(-1, 1, 2)

        cv2.fillPoly(img, [pts(self.outer)], 255, lineType=cv2.LINE_8, shift=shift)
        for hole in self.holes:
            cv2.fillPoly(img, [pts(hole)], 0, lineType=cv2.LINE_8, shift=shift)
        if ss > 1:
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        return img


def _circle_pts(n: int, rx: float, ry: float) -> FloatArray:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack((rx * np.cos(t), ry * np.sin(t)))


def rectangle(w: float = 1.0, h: float = 0.6) -> Shape:
    p = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    return Shape("rectangle", p, corners=p)


def square() -> Shape:
    s = rectangle(1.0, 1.0)
    return Shape("square", s.outer, corners=s.corners)


def triangle() -> Shape:
    p = np.array([[-0.5, 0.35], [0.5, 0.35], [0.1, -0.5]])
    return Shape("triangle", p, corners=p)


def l_shape() -> Shape:
    p = np.array([[-0.5, -0.5], [0.0, -0.5], [0.0, 0.1], [0.5, 0.1], [0.5, 0.5], [-0.5, 0.5]])
    return Shape("l_shape", p, corners=p)


def ellipse(ratio: float = 1.6) -> Shape:
    return Shape("ellipse", _circle_pts(2048, 0.5, 0.5 / ratio))


def disc() -> Shape:
    return Shape("disc", _circle_pts(2048, 0.5, 0.5), circular=True)


def star(points: int = 5, inner: float = 0.45) -> Shape:
    t = np.arange(2 * points) * np.pi / points - np.pi / 2
    r = np.where(np.arange(2 * points) % 2 == 0, 0.5, 0.5 * inner)
    p = np.column_stack((r * np.cos(t), r * np.sin(t)))
    return Shape("star", p, corners=p)


def gear(teeth: int = 12, samples_per_tooth: int = 64) -> Shape:
    # 64 samples per tooth leave visible facets (turns of tens of degrees) where the
    # flanks meet the tips once the gear is a few hundred px wide; pass more for a gear
    # whose outline is smooth at the pixel scale.
    t = np.linspace(0, 2 * np.pi, teeth * samples_per_tooth, endpoint=False)
    r = 0.42 + 0.06 * np.tanh(4 * np.sin(teeth * t))
    return Shape("gear", np.column_stack((r * np.cos(t), r * np.sin(t))))


def holed_polygon() -> Shape:
    outer = np.array([[-0.5, -0.4], [0.5, -0.4], [0.5, 0.4], [-0.5, 0.4]])
    hole = np.array([[0.05, -0.2], [0.35, -0.2], [0.35, 0.2], [0.05, 0.2]])
    return Shape("holed_polygon", outer, (hole,), corners=np.vstack((outer, hole)))


def generated_shapes() -> list[Shape]:
    return [rectangle(), triangle(), l_shape(), ellipse(), star(), gear(), holed_polygon()]


def random_star_polygon(rng: np.random.Generator, n: int) -> FloatArray:
    """A star-shaped polygon (every vertex visible from the origin): never self-crossing."""
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    ang = ang[np.diff(np.concatenate((ang, [ang[0] + 2 * np.pi]))) > 1e-3]
    r = rng.uniform(0.35, 1.0, len(ang))
    return np.column_stack((r * np.cos(ang), r * np.sin(ang)))
