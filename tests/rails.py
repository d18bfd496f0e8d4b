"""Pictures of a conveyor belt between side rails, with the truth drawn.

The rails run along the top and bottom edges (``rail`` px each), the belt between them;
a plate (a rectangle, maybe with a square bore, maybe turned) lies on the belt, touching
a rail, overlapping it, a few px from it, or cut by the frame. Everything is rendered by
supersampling, so the plate's outline and its centre of mass are known exactly.
Coordinates as in ``docs/conventions.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tests.scenes import Placed, render
from tests.shapes import Shape

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Belt:
    """One picture of a railed belt.

    ``gap`` is the distance (px) from the top rail's edge to the plate's top edge
    (negative: the plate lies over the rail; ``None``: the plate is centred on the belt).
    ``plate`` is ``(width, height)`` px, ``bore`` the side (px) of its centred square bore
    (0: none), ``center_x`` the plate's centre (a plate centred near ``x = 0`` is cut by
    the left edge), ``angle`` its turn (degrees).
    """

    size: tuple[int, int] = (480, 640)
    belt: float = 140.0
    rail: int = 80
    rail_level: float = 40.0
    plate: tuple[float, float] | None = (200.0, 140.0)
    plate_level: float = 55.0
    bore: float = 0.0
    gap: float | None = None
    center_x: float | None = None
    angle: float = 0.0
    noise: float = 2.0
    quality: int | None = None  # JPEG quality; None: PNG
    seed: int = 0
    #: A lamp along the belt: light rises linearly from ``1 - lamp`` at the left edge to
    #: ``1 + lamp`` at the right (0: evenly lit).
    lamp: float = 0.0

    def placed(self) -> Placed | None:
        """The plate as drawn, or ``None`` for an empty belt."""
        if self.plate is None:
            return None
        h, w = self.size
        pw, ph = self.plate
        cx = w / 2.0 + 7.3 if self.center_x is None else self.center_x
        # The rail's pixels are rows 0 .. rail - 1: its edge lies at rail - 0.5.
        cy = h / 2.0 + 3.2 if self.gap is None else self.rail - 0.5 + self.gap + ph / 2.0
        outer = np.array([[-pw, -ph], [pw, -ph], [pw, ph], [-pw, ph]]) / 2.0
        holes: tuple[FloatArray, ...] = ()
        if self.bore:
            b = self.bore / 2.0
            holes = (np.array([[-b, -b], [b, -b], [b, b], [-b, b]]),)
        a = np.deg2rad(self.angle)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])

        def tf(p: FloatArray) -> FloatArray:
            return np.asarray(p @ rot.T + np.array([cx, cy]))

        corners = np.vstack([outer, *holes])
        shape = Shape("plate", tf(outer), tuple(tf(q) for q in holes), tf(corners))
        return Placed("plate", shape)

    def grey(self) -> NDArray[np.uint8]:
        h, w = self.size
        g = np.full((h, w), float(self.belt))
        if self.rail:
            g[: self.rail] = self.rail_level
            g[h - self.rail :] = self.rail_level
        placed = self.placed()
        if placed is not None:
            cover = render([placed], self.size).astype(np.float64) / 255.0
            g = g * (1.0 - cover) + self.plate_level * cover
        g = cv2.GaussianBlur(g, (0, 0), 0.8)
        if self.lamp:
            g = g * (1.0 + self.lamp * np.linspace(-1.0, 1.0, w))[None, :]
        if self.noise:
            g = g + np.random.default_rng(self.seed).normal(0.0, self.noise, g.shape)
        return np.clip(np.rint(g), 0, 255).astype(np.uint8)

    def encoded(self) -> bytes:
        if self.quality is None:
            ok, buf = cv2.imencode(".png", self.grey())
        else:
            ok, buf = cv2.imencode(".jpg", self.grey(), [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        assert ok
        return bytes(buf.tobytes())

    def center_of_mass(self) -> FloatArray:
        """The plate's true centre of mass (its area's, bore taken out; of all of it, also
        of a plate cut by the frame)."""
        placed = self.placed()
        assert placed is not None
        return np.asarray(placed.shape.area_centroid(), dtype=np.float64)

    def bore_polygon(self) -> FloatArray | None:
        placed = self.placed()
        if placed is None or not placed.shape.holes:
            return None
        return placed.shape.holes[0]
