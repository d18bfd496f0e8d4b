"""The baseline of ``bench.bench_photos``: the scene stage's two functions as they were
before their speed-up (2026-12-24), kept verbatim so that the benchmark times both in the
same process and checks that they give the same scenes. Not used by the library.

``_edge_evidence`` took every hole's area (``cv2.contourArea``) whatever its outline's
length, ten thousand specks of a carrier's outline that no hole of the carrier's area
could count; ``_carriers`` evaluated the background surface at every pixel of the work
area from a grid of coordinates.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from dualgrasp._scene._light import _surface_at
from dualgrasp._scene._regions import EDGE_BAND, EDGE_WINDOW, FRAME_MARGIN


def _edge_evidence(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    limit: int,
    floor: float,
    sure: float = math.inf,
) -> tuple[float, float | None]:
    """The share of region ``k``'s outline that lies on no edge of ``picture``, and the
    part's edge step (grey levels; ``None`` when no outline pixel has both sides in view).

    At each outline pixel the step across the outline is the mean of ``picture`` over
    the region's pixels ``EDGE_BAND`` px inside minus that over the background's
    (label 0) as far outside, both within ``EDGE_WINDOW`` px of it; the part's edge step
    is the 90th percentile of the steps (signed as the region's median step). A pixel
    lies on no edge when its step is below half the edge step and below ``sure`` (grey
    levels: the step no threshold crossing of smooth light makes, :func:`._light._sure_step`;
    infinite: none), and the whole outline
    when the edge step is below ``floor`` (grey levels): a threshold crossing a lamp's
    smooth light steps by its slope over the bands' distance (one to three grey levels)
    and, in a smoothed picture, by what its choice of pixels makes of their correlated
    noise (up to four times its standard deviation); a part's edge by its contrast.

    The outline is the outer one and those of the region's holes of ``limit`` px or
    more (a hole's outside is the hole); its pixels within ``FRAME_MARGIN`` + 1 px of
    the work area's edge are the cut, not looked at (an outline all on the cut: share 0).
    """
    h, w = labels.shape
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    pad = EDGE_BAND[1] + EDGE_WINDOW + 1
    x0, y0 = max(bx - pad, 0), max(by - pad, 0)
    x1, y1 = min(bx + bw + pad, w), min(by + bh + pad, h)
    window = labels[y0:y1, x0:x1]
    # Masks of 0 / 1 and OpenCV's saturating operations: each band is the difference of
    # two nested ones.
    region = (window == k).view(np.uint8)
    # Square bands (separable, five times cheaper than round ones in OpenCV).
    near, far = (np.ones((2 * r + 1, 2 * r + 1), np.uint8) for r in EDGE_BAND)
    rep = cv2.BORDER_REPLICATE
    inside = cv2.subtract(
        cv2.erode(region, near, borderType=rep), cv2.erode(region, far, borderType=rep)
    )
    outside = cv2.bitwise_and(
        cv2.subtract(cv2.dilate(region, far), cv2.dilate(region, near)),
        (window == 0).view(np.uint8),
    )
    # The outer outline and those of holes of ``limit`` px or more (a hole of the
    # background class moves the centre of mass as much as a missing piece does); the
    # noise's pinholes are specks, no edge.
    contours, tree = cv2.findContours(region, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    traced = [
        c
        for c, (_, _, _, parent) in zip(contours, tree[0], strict=True)
        if parent < 0 or cv2.contourArea(c) >= limit
    ]
    cols, rows = np.vstack(traced).reshape(-1, 2).T
    margin = int(FRAME_MARGIN) + 1
    on = (
        (cols + x0 >= margin)
        & (rows + y0 >= margin)
        & (cols + x0 < w - margin)
        & (rows + y0 < h - margin)
    )
    rows, cols = rows[on], cols[on]
    if rows.size == 0:
        return 0.0, None
    grey: NDArray[Any] = np.ascontiguousarray(picture[y0:y1, x0:x1])
    # Window sums at the outline pixels from integral images (a box filter would sum
    # every pixel's window).
    wh, ww = region.shape
    r0, r1 = np.maximum(rows - EDGE_WINDOW, 0), np.minimum(rows + EDGE_WINDOW + 1, wh)
    c0, c1 = np.maximum(cols - EDGE_WINDOW, 0), np.minimum(cols + EDGE_WINDOW + 1, ww)

    # The four sums (the inner and outer bands' pixel counts and grey levels) as the
    # channels of one integral image: one pass, one look-up per corner. Exact: integers
    # below 2^53, whatever the order they are added in.
    layers = [
        inside,
        outside,
        cv2.bitwise_and(grey, grey, mask=inside),
        cv2.bitwise_and(grey, grey, mask=outside),
    ]
    if grey.dtype != np.uint8:  # one depth for all channels: the masks are 0 / 1
        layers[0], layers[1] = inside.astype(grey.dtype), outside.astype(grey.dtype)
    s = cv2.integral(cv2.merge(layers), sdepth=cv2.CV_64F).reshape(-1, 4)
    r0, r1 = r0 * (ww + 1), r1 * (ww + 1)  # rows of the integral image, flattened

    def at(i: NDArray[np.intp]) -> NDArray[np.float64]:
        return np.asarray(s.take(i, axis=0), dtype=np.float64)

    sums = at(r1 + c1) - at(r0 + c1) - at(r1 + c0) + at(r0 + c0)
    n_in, n_out, sum_in, sum_out = sums.T
    both = (n_in > 0) & (n_out > 0)
    if not bool(both.any()):
        return 0.0, None
    step = sum_in[both] / n_in[both] - sum_out[both] / n_out[both]
    step = step if float(np.median(step)) >= 0.0 else -step
    edge = float(np.percentile(step, 90))
    if edge < floor:
        return 1.0, edge
    flat = (step < 0.5 * edge) & (step < sure)
    return float(np.count_nonzero(flat)) / float(step.size), edge


def _carriers(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    model: tuple[NDArray[np.float64], NDArray[np.float64], float],
) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """The connected components (8-connected) of the pixels of the background's class
    (``labels`` 0) whose grey level departs from the background surface ``model`` by
    more than its tolerance: their labels (-1 on the regions) and statistics, as
    :func:`_regions` gives."""
    coef, size, tolerance = model
    h, w = labels.shape
    rows = np.arange(h, dtype=np.intp)
    cols = np.arange(w, dtype=np.intp)
    # The surface over the work area, in blocks of rows (bounded temporaries).
    surface = np.empty((h, w), dtype=np.float32)
    for r in range(0, h, 256):
        block = rows[r : r + 256]
        rr, cc = np.meshgrid(block, cols, indexing="ij")
        surface[r : r + block.size] = _surface_at(coef, size, rr.ravel(), cc.ravel()).reshape(
            block.size, w
        )
    off = np.abs(np.asarray(picture, dtype=np.float32) - surface) > tolerance
    held = np.ascontiguousarray(off & (labels == 0)).view(np.uint8)
    _, found, stats, _ = cv2.connectedComponentsWithStats(held, connectivity=8)
    carriers = np.asarray(found, dtype=np.int32)
    # The regions are neither a carrier nor its outside: a carrier's outline along them
    # (the region it carries, a neighbour) is no evidence of its own edge.
    carriers[labels > 0] = -1
    return carriers, np.asarray(stats, dtype=np.int32)
