"""Selection: the part ``at`` a point, the largest one, a part's pixels and the boundary
points on the frame or the work area's edge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .._errors import InvalidParameterError, NoObjectError
from .._types import Part
from ._find import Scene
from ._regions import FRAME_MARGIN

#: ``objects``/``at``: a pixel outside every part picks the nearest one within this (px).
NEAREST_PART_PX = 20.0


def part_mask(scene: Scene, part: Part) -> tuple[NDArray[np.bool_], tuple[int, int]]:
    """The part's own pixels within its bounding box, and the box's offset ``(x, y)``."""
    x, y, w, h = part.bbox
    rx, ry = scene.roi[0], scene.roi[1]
    window = scene.labels[y - ry : y - ry + h, x - rx : x - rx + w]
    return window == scene.label_of[part.id], (x, y)


def frame_points(points: NDArray[np.float64], roi: tuple[int, int, int, int]) -> NDArray[np.bool_]:
    """Which boundary points lie on the frame or the work area ``roi``'s edge (no surface).

    A point is on it when it is within ``FRAME_MARGIN`` px of an edge that cuts the
    picture (``x = x0 - 0.5`` on the left, ``x0 + w - 0.5`` on the right, likewise in
    ``y``: pixel centres are integers, the picture ends half a pixel beyond them).
    """
    x0, y0, w, h = roi
    p = np.asarray(points, dtype=np.float64)
    left = p[:, 0] - (x0 - 0.5)
    right = (x0 + w - 0.5) - p[:, 0]
    top = p[:, 1] - (y0 - 0.5)
    bottom = (y0 + h - 0.5) - p[:, 1]
    nearest = np.minimum(np.minimum(left, right), np.minimum(top, bottom))
    return np.asarray(nearest < FRAME_MARGIN)


def choose_part(parts: Sequence[Part]) -> Part:
    """``objects="largest"``: the largest part fully in view, else the largest cut one;
    a region that is no part (``Part.not_a_part``) only when there is nothing else.

    Of equal areas the lowest ``id``.
    """
    real = [p for p in parts if p.not_a_part is None] or list(parts)
    whole = [p for p in real if not p.touches_border]
    pool = whole or real
    return max(pool, key=lambda p: (p.area, -p.id))


def part_at(scene: Scene, x: float, y: float) -> Part:
    """``at=x,y``: the part holding that pixel, else the nearest within ``NEAREST_PART_PX``.

    A point outside the scene's ``roi`` is looked for too: a point outside the work area
    the caller gave is refused before segmenting (:func:`check_in_work_area`), and one
    on a belt's rail (the scene's ``roi`` is then the belt) may be next to a part.

    Raises
    ------
    InvalidParameterError
        ``(x, y)`` is not two finite numbers.
    NoObjectError
        No part within ``NEAREST_PART_PX`` px (the detail gives the distance).
    """
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InvalidParameterError("at must be two finite numbers x,y (px)")
    col, row = round(x), round(y)
    rx, ry, rw, rh = scene.roi
    part_of = {int(label): part for label, part in zip(scene.label_of, scene.parts, strict=True)}
    if rx <= col < rx + rw and ry <= row < ry + rh:
        held = part_of.get(int(scene.labels[row - ry, col - rx]))
        if held is not None:
            return held
    # Distance from (x, y) to the nearest pixel centre of each part, looked for only in
    # the window NEAREST_PART_PX around it.
    reach = math.ceil(NEAREST_PART_PX) + 1
    c0, c1 = max(col - reach - rx, 0), min(col + reach - rx + 1, rw)
    r0, r1 = max(row - reach - ry, 0), min(row + reach - ry + 1, rh)
    best: tuple[float, int] | None = None
    if c0 < c1 and r0 < r1:
        window = scene.labels[r0:r1, c0:c1]
        rows, cols = np.nonzero(np.isin(window, scene.label_of))
        if rows.size:
            d = np.hypot(cols + c0 + rx - x, rows + r0 + ry - y)
            k = int(np.argmin(d))  # the first of equal distances, in raster order
            best = (float(d[k]), int(window[rows[k], cols[k]]))
    if best is not None and best[0] <= NEAREST_PART_PX:
        return part_of[best[1]]
    # The window's nearest is the nearest of all only within reach + 0.5 px (a pixel
    # beyond the window is that far in x or y at least); else, or with nothing in the
    # window, the distance to the nearest part's pixels, exactly.
    if best is not None and best[0] <= reach + 0.5:
        dist = best[0]
    else:
        dist = min(_distance_to_part(scene, p, x, y) for p in scene.parts)
    off = ""
    if not (rx - 0.5 <= x <= rx + rw - 0.5 and ry - 0.5 <= y <= ry + rh - 0.5):
        # Not the caller's work area (checked before segmenting): a belt's, the rails off.
        off = f" (parts were looked for only in {rx},{ry},{rw},{rh}: the belt between the rails)"
    raise NoObjectError(
        f"no part at ({x:g}, {y:g}): the nearest one is {dist:.1f} px away, more than "
        f"{NEAREST_PART_PX:g} px{off}"
    )


def check_in_work_area(x: float, y: float, roi: tuple[int, int, int, int]) -> None:
    """``at=x,y`` must lie in the work area ``roi``: parts are looked for only there.

    Its pixels' edges are half a pixel beyond their centres, as the picture's.

    Raises
    ------
    InvalidParameterError
        ``(x, y)`` is outside the work area.
    """
    rx, ry, rw, rh = roi
    if not (rx - 0.5 <= x <= rx + rw - 0.5 and ry - 0.5 <= y <= ry + rh - 0.5):
        raise InvalidParameterError(
            f"at ({x:g}, {y:g}) is outside the work area roi {rx},{ry},{rw},{rh}: parts are "
            "looked for only in the work area"
        )


def _distance_to_part(scene: Scene, part: Part, x: float, y: float) -> float:
    own, (ox, oy) = part_mask(scene, part)
    rows, cols = np.nonzero(own)
    return float(np.min(np.hypot(cols + ox - x, rows + oy - y)))
