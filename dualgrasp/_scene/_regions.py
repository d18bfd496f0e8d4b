"""Regions and their evidence: connected regions, their holes, where the work area cuts
them, and how much of a region's outline lies on an edge of the picture.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from .._errors import DualGraspError
from .._types import Edge
from ._light import _surface_at, _surface_over

#: Boundary points closer than this (px) to the frame or the work area's edge are not a
#: surface: the cut runs along the outermost pixel centres, and the sub-pixel stage may
#: move them by up to a pixel either way; a real edge that close to the frame cannot be
#: told from the cut anyway.
FRAME_MARGIN = 2.0
#: On a flattened or smoothed picture a region is a part only when its outline lies on
#: edges all round (:func:`_flat_share`): at most this share of it may cross flat
#: picture (a part found whole has none, or a few hundredths at most; a lamp-lit part
#: cut by the threshold where the light changes, from a twentieth, one arm of an L or the
#: end of a slot, to nine tenths) ...
MAX_FLAT_SHARE = 0.04
#: ... an edge being a step of at least ``EDGE_FLOOR`` grey levels (8 bits) between the
#: means of ``EDGE_BAND`` (from, to; px) inside and outside the outline, within
#: ``EDGE_WINDOW`` px along it.
EDGE_FLOOR = 5.0
#: ... and in the smoothed picture of at least this many standard deviations of its noise
#: (the threshold's choice of pixels makes up to four of the noise alone; a part found
#: there stands out by six, ``STANDOUT``).
EDGE_NOISE = 5.0
EDGE_BAND = (2, 6)
EDGE_WINDOW = 10


#: Up to this many regions their statistics are measured region by region
#: (:func:`_label_regions`); beyond, in OpenCV's labelling pass.
FEW_REGIONS = 16


def _label_regions(
    objects: NDArray[np.bool_],
) -> tuple[int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64]]:
    """The 8-connected regions of ``objects``: their count (the background's included),
    labels, statistics and centroids, as ``cv2.connectedComponentsWithStatsWithAlgorithm``
    gives them with Grana's block-based labelling, for every region but the background
    (row 0, left zero).

    OpenCV's statistics cost three to four times its labelling (an update of a region's
    box and sums at every pixel; more when its threads compete for the cores), while a
    picture holds a few parts: the labelling alone, then per region a few vectorised
    passes (its mask, the mask's bounding box, the box's row and column counts). The
    same integers; the centroids are the same divisions of the same exact integer sums
    (OpenCV's ``double(sum) / area``, Python's correctly rounded ``int / int``: equal
    below 2^53). Salt noise makes thousands of regions: OpenCV's own pass then.
    """
    binary = np.ascontiguousarray(objects).view(np.uint8)
    n, found = cv2.connectedComponentsWithAlgorithm(binary, 8, cv2.CV_32S, cv2.CCL_GRANA)
    if n - 1 > FEW_REGIONS:
        n, found, measured, middles = cv2.connectedComponentsWithStatsWithAlgorithm(
            binary, 8, cv2.CV_32S, cv2.CCL_GRANA
        )
        return (
            n,
            np.asarray(found, dtype=np.int32),
            np.asarray(measured, dtype=np.int32),
            np.asarray(middles, dtype=np.float64),
        )
    labels = np.asarray(found, dtype=np.int32)
    stats = np.zeros((n, 5), dtype=np.int32)
    centroids = np.zeros((n, 2), dtype=np.float64)
    for k in range(1, n):
        mask = (labels == k).view(np.uint8)  # 1 on the region
        x, y, w, h = cv2.boundingRect(mask)
        box = mask[y : y + h, x : x + w]
        # Column and row counts (exact in int32), then exact int64 moments.
        cols = cv2.reduce(box, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
        rows = cv2.reduce(box, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
        area = int(cols.sum())
        sum_x = int(cols @ np.arange(x, x + w, dtype=np.int64))
        sum_y = int(rows @ np.arange(y, y + h, dtype=np.int64))
        stats[k] = (x, y, w, h, area)
        centroids[k] = (sum_x / area, sum_y / area)
    return n, labels, stats, centroids


def _mask_rule(given: NDArray[np.generic]) -> tuple[NDArray[np.bool_], str]:
    """A mask's part pixels, and the rule that chose them (for the reason).

    A bool mask: ``True``. A mask of only 0 and 1 (any dtype): the 1s. Otherwise an 8-bit
    mask is part from 128 up and a 16-bit one from 32768 up (half the range): a mask saved
    as JPEG rings around its edges (grey levels 1 to 127 outside a 0/255 outline), which
    "non-zero" would make part. Other dtypes are refused unless 0/1: no half of their
    range is a convention.
    """
    mask: NDArray[Any] = np.asarray(given)
    if mask.dtype == np.bool_:
        return mask, "True"
    lo, hi = mask.min(), mask.max()
    if lo >= 0 and hi <= 1 and (mask.dtype.kind in "ui" or bool(np.all((mask == 0) | (mask == 1)))):
        return mask != 0, "value 1 of a 0/1 mask"
    if mask.dtype == np.uint8:
        return mask >= 128, ">= 128, half the 8-bit range"
    if mask.dtype == np.uint16:
        return mask >= 32768, ">= 32768, half the 16-bit range"
    raise DualGraspError(
        f"a mask of {mask.dtype} with values {lo} to {hi}: a mask must be bool, uint8 or "
        "uint16 (part from half the range up), or hold only 0 and 1"
    )


def _regions(
    objects: NDArray[np.bool_], limit: int
) -> tuple[int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64], list[int]]:
    """Connected regions (8-connected) and the labels of those of ``limit`` px or more."""
    n, labels, stats, centroids = _label_regions(objects)
    # Vectorised: salt noise makes hundreds of thousands of regions, nearly all specks.
    kept = (np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= limit) + 1).tolist()
    return (
        int(n),
        np.asarray(labels, dtype=np.int32),
        np.asarray(stats, dtype=np.int32),
        np.asarray(centroids, dtype=np.float64),
        kept,
    )


def _fill_specks(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    k: int,
    limit: int,
) -> None:
    """Give region ``k`` its holes of fewer than ``limit`` px (in place: its labels,
    area and centroid).

    In a smoothed noisy picture the threshold leaves pinholes in a part where its level
    comes near the threshold (the lamp's side of it): specks of the background class, as
    the regions below ``limit`` are specks of the parts' class, and not holes, whose
    absence would move the part's centre of mass to the other side (3 to 4 px on a 400
    px plate).
    """
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    n, holes, hole, inside = _holes(labels[by : by + bh, bx : bx + bw], k)
    speck = inside & (hole[:, cv2.CC_STAT_AREA] < limit)
    if n < 2 or not bool(speck.any()):
        return
    _fill_holes(labels, stats, centroids, k, holes, speck)


def _fill_holes(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    k: int,
    holes: NDArray[np.int32],
    which: NDArray[np.bool_],
) -> set[int]:
    """Give region ``k`` the holes ``which`` (one flag per label of ``holes``,
    :func:`_holes` over ``k``'s bounding box) and what lies in them (in place: its
    labels, area and centroid). Returns the labels of the regions that lay in them."""
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    window = labels[by : by + bh, bx : bx + bw]  # a view: filled in place
    filled = which[holes]
    nested = {int(v) for v in np.unique(window[filled])} - {0, k}
    window[filled] = k
    mask = (window == k).view(np.uint8)
    cols = cv2.reduce(mask, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
    rows = cv2.reduce(mask, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
    area = int(cols.sum())
    stats[k, cv2.CC_STAT_AREA] = area
    centroids[k] = (
        int(cols @ np.arange(bx, bx + bw, dtype=np.int64)) / area,
        int(rows @ np.arange(by, by + bh, dtype=np.int64)) / area,
    )
    return nested


def _mask_stats(
    mask: NDArray[np.bool_], origin: tuple[int, int]
) -> tuple[NDArray[np.int32], tuple[float, float]]:
    """A region's statistics row (``x, y, w, h, area``, as :func:`_regions` gives) and its
    centroid (exact: integer sums over the area) from its mask over a window whose corner
    is ``origin`` ``(x, y)`` in the labels."""
    rows, cols = _nonzero(np.ascontiguousarray(mask).view(np.uint8))
    x, y, area = int(cols.min()), int(rows.min()), int(rows.size)
    row = np.array(
        [x + origin[0], y + origin[1], int(cols.max()) - x + 1, int(rows.max()) - y + 1, area],
        np.int32,
    )
    return row, (int(cols.sum()) / area + origin[0], int(rows.sum()) / area + origin[1])


def _holes(
    labels: NDArray[np.int32], k: int
) -> tuple[int, NDArray[np.int32], NDArray[np.int32], NDArray[np.bool_]]:
    """The regions of everything but region ``k`` in ``labels`` (4-connected: the dual of
    the regions' 8-connectivity): their count, labels and statistics, and which of them
    reach no edge of ``labels`` (the holes of ``k``; label 0, ``k`` itself, is none)."""
    h, w = labels.shape
    rest = np.ascontiguousarray(labels != k).view(np.uint8)
    n, hole_labels, stats, _ = cv2.connectedComponentsWithStats(rest, connectivity=4)
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    inside = (
        (x > 0)
        & (y > 0)
        & (x + stats[:, cv2.CC_STAT_WIDTH] < w)
        & (y + stats[:, cv2.CC_STAT_HEIGHT] < h)
    )
    inside[0] = False
    return int(n), np.asarray(hole_labels, np.int32), np.asarray(stats, np.int32), inside


def _flat_share(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    limit: int,
    floor: float,
) -> float:
    """The share of region ``k``'s outline that lies on no edge of ``picture``
    (:func:`_edge_evidence`)."""
    return _edge_evidence(picture, labels, stats, k, limit, floor)[0]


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
    # No hole's outline (a polygon through pixel centres in the box) encloses more than
    # the box's (bw - 1) (bh - 1) px: past that, the outer outline alone, not the
    # noise's ten thousand specks (a carrier's) ...
    outer_only = limit > (bw - 1) * (bh - 1)
    if outer_only and cv2.connectedComponents(region, connectivity=8)[0] == 2:
        # ... traced alone when the region is one piece (no piece of it lies in a hole
        # of another, where only the hierarchy below finds its outline).
        traced, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    else:
        contours, tree = cv2.findContours(region, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
        # A traced outline of n pixels is at most n * sqrt(2) px long, so it encloses at
        # most n^2 / (2 pi) px (the isoperimetric inequality): the shorter ones are
        # specks, their area not computed.
        shortest = math.inf if outer_only else math.sqrt(math.tau * max(limit, 0))
        traced = [
            c
            for c, (_, _, _, parent) in zip(contours, tree[0], strict=True)
            if parent < 0 or (len(c) >= shortest and cv2.contourArea(c) >= limit)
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


#: A region is a part only when what surrounds it is the background (blob analysis: a
#: blob is an object when it is a connected region of the object class *on the
#: background*): the ring ``SURROUND_BAND`` (from, to; px) outside its outline, beyond
#: the blur and a JPEG's ringing of its own edge (``EDGE_BAND`` reaches 6 px), within
#: reach of what it lies on (a letter's stroke on a key, a pip on a die, a card's print
#: lie a few px from the edge of their carrier) ...
SURROUND_BAND = (3, 8)
#: ... must be background (within the background fit's own tolerance of its surface)
#: over at least this share of its pixels: a part lying alone, all of it (a hole shows
#: the background too); a part in a row of others, a shadow on one side, still most of
#: it; a print, a label, letters or pips on an object, little or none of it.
MIN_SURROUND_SHARE = 0.5
#: ... a ring pixel being background when its grey level departs from the background
#: surface by no more than the fit's tolerance (its noise) or this share of the region's
#: own contrast (the median departure of its pixels), whichever is larger: what the
#: region's own edge, blurred by up to 5 px (the Gaussian's sigma: a soft phone photo),
#: leaves of its contrast at the ring's middle, 5.5 px out (Phi(-5.5 / 5) = 0.14); what
#: departs by more lies under the ring, not the region's blur. On the photographs a part
#: on the background has its surround within 0.10 of its contrast (rice under a lamp;
#: a tile, a sheet, a scanner's lid under it within 0.06), a carrier 0.17 or more (a
#: light jigsaw piece under the shadow band of its edge on a scanner 0.17 to 0.23, a
#: key's engraved letters 0.19 to 0.8, the paper's marks on an A4 sheet 0.12 to 0.14,
#: which stay parts).
SURROUND_CONTRAST = 0.15
#: Pixels of a region read for its contrast (a median: a few thousand fix it to well
#: within a grey level).
CONTRAST_SAMPLES = 1 << 14


def _surround_window(
    labels: NDArray[np.int32], stats: NDArray[np.int32], k: int
) -> tuple[int, int, int, int]:
    """``(y0, y1, x0, x1)``: region ``k``'s box grown by ``SURROUND_BAND[1] + 1`` px each
    way (the surround's reach and one more), clipped to ``labels``."""
    h, w = labels.shape
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    pad = SURROUND_BAND[1] + 1
    return max(by - pad, 0), min(by + bh + pad, h), max(bx - pad, 0), min(bx + bw + pad, w)


def _surround_ring(
    labels: NDArray[np.int32], stats: NDArray[np.int32], k: int, *, outer: bool = False
) -> tuple[tuple[int, int], NDArray[np.uint8], NDArray[np.intp], NDArray[np.intp]]:
    """Region ``k``'s ring ``SURROUND_BAND`` px outside its outline (its holes' outlines
    too, unless ``outer``: then the region's holes count as the region): the window's
    origin ``(y0, x0)`` (:func:`_surround_window`), the region's mask in the window, and
    the ring's rows and columns in the window. The ring is the difference of two square
    dilations of the region (separable, as :func:`_edge_evidence`'s bands), clipped to
    the work area."""
    y0, y1, x0, x1 = _surround_window(labels, stats, k)
    window = labels[y0:y1, x0:x1]
    region = (window == k).view(np.uint8)
    if outer:
        _, holes, _, inside = _holes(window, k)
        region = (region.astype(bool) | inside[holes]).view(np.uint8)
    near, far = (np.ones((2 * r + 1, 2 * r + 1), np.uint8) for r in SURROUND_BAND)
    ring = cv2.subtract(cv2.dilate(region, far), cv2.dilate(region, near))
    rows, cols = _nonzero(ring)
    return (y0, x0), region, rows, cols


def _inside_samples(
    region: NDArray[np.uint8], area: int, samples: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The rows and columns of ``region``'s pixels on an even grid of about ``samples``
    of them (a median over a few thousand is fixed to well within its noise; a 36 MP
    part has ten million)."""
    step = max(1, math.isqrt(area // samples))
    rows, cols = _nonzero(region[::step, ::step])
    return rows * step, cols * step


def _surround_share(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    model: tuple[NDArray[np.float64], NDArray[np.float64], float],
    enough: float | None = None,
    lit: NDArray[np.bool_] | None = None,
) -> float | None:
    """The share of the ring ``SURROUND_BAND`` px outside region ``k``'s outline (its
    holes' outlines too) whose grey level in ``picture`` is the background's: within the
    tolerance of the background surface ``model`` (:func:`._light._background_residual`).
    ``None`` when the ring is empty (the region fills the work area).

    The ring is :func:`_surround_ring`'s, clipped to the work area: what the frame cuts
    away is not counted either way.

    ``enough``: a caller that only asks whether the share reaches it. The tolerance is
    the fit's own or wider (a share of the region's contrast), so the share within the
    fit's tolerance alone is a lower bound of the share: when that bound reaches
    ``enough`` it is returned, and the region's contrast (a median over its pixels, the
    larger part of the work) is not read.

    ``lit``: pixels (a mask over ``labels``) that are the background under less light
    whatever their grey (a shadow split off a part, :mod:`._shadow`): background.
    """
    (y0, x0), region, rows, cols = _surround_ring(labels, stats, k)
    if rows.size == 0:
        return None
    coef, size, tolerance = model
    # Only the pixels read are converted (the same values as converting the window).
    h, w = region.shape
    window = picture[y0 : y0 + h, x0 : x0 + w]
    off = np.abs(
        window[rows, cols].astype(np.float64) - _surface_at(coef, size, rows + y0, cols + x0)
    )
    if lit is not None:
        off[lit[rows + y0, cols + x0]] = 0.0
    if enough is not None:
        least = float(np.count_nonzero(off <= tolerance)) / float(rows.size)
        if least >= enough:
            return least
    # The region's contrast is a median, over an even grid of its pixels.
    area = int(stats[k, cv2.CC_STAT_AREA])
    inside_rows, inside_cols = _inside_samples(region, area, CONTRAST_SAMPLES)
    own = float(
        np.median(
            window[inside_rows, inside_cols].astype(np.float64)
            - _surface_at(coef, size, inside_rows + y0, inside_cols + x0)
        )
    )
    # The surround is background within the noise, or within what the region's own
    # blurred edge leaves at the ring (SURROUND_CONTRAST of its contrast). What the
    # region lies on when it is no part, its carrier, differs from the background by
    # more: a light piece beside its edge's shadow band, a key under its letters.
    tolerance = max(tolerance, SURROUND_CONTRAST * abs(own))
    return float(np.count_nonzero(off <= tolerance)) / float(rows.size)


def _nonzero(mask: NDArray[Any]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``np.nonzero`` of a 2-D uint8 mask (the same indices, in the same raster order),
    from OpenCV's ``findNonZero``: ten times cheaper on a region's window."""
    # None for an empty mask (the stubs do not say so).
    found: Any = cv2.findNonZero(np.ascontiguousarray(mask))
    if found is None:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty
    points = found.reshape(-1, 2).astype(np.intp)
    return points[:, 1], points[:, 0]


# ... and only when what it lies on, its carrier (the connected pixels of the
# background's class off the background, most of its ring), is an object: its outer
# outline has an edge (:func:`_edge_evidence`, a step of ``EDGE_FLOOR`` grey levels at
# least), and it does not reach the work area's edge (the border is the background). A
# lamp's spot that the background surface does not follow lies as far off it, but its
# light is smooth: no edge, and the part under it is a part.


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
    surface = _surface_over(coef, size, (int(labels.shape[0]), int(labels.shape[1])))
    off = np.abs(np.asarray(picture, dtype=np.float32) - surface) > tolerance
    held = np.ascontiguousarray(off & (labels == 0)).view(np.uint8)
    _, found, stats, _ = cv2.connectedComponentsWithStats(held, connectivity=8)
    carriers = np.asarray(found, dtype=np.int32)
    # The regions are neither a carrier nor its outside: a carrier's outline along them
    # (the region it carries, a neighbour) is no evidence of its own edge.
    carriers[labels > 0] = -1
    return carriers, np.asarray(stats, dtype=np.int32)


def _cut_edges(stats: NDArray[np.int32], k: int, w: int, h: int) -> list[Edge]:
    """The edges of a ``w`` x ``h`` work area that region ``k`` reaches (as a part's
    ``cut_edges``)."""
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    cut: list[Edge] = []
    if bx == 0:
        cut.append("left")
    if by == 0:
        cut.append("top")
    if bx + bw == w:
        cut.append("right")
    if by + bh == h:
        cut.append("bottom")
    return cut


def _a_pixel(labels: NDArray[np.int32], stats: NDArray[np.int32], k: int) -> tuple[int, int]:
    """(row, column) of one pixel of region ``k``, found in its bounding box."""
    x, y = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bh, bw = int(stats[k, cv2.CC_STAT_HEIGHT]), int(stats[k, cv2.CC_STAT_WIDTH])
    box = labels[y : y + bh, x : x + bw]
    row, col = np.unravel_index(int(np.argmax(box == k)), box.shape)
    return y + int(row), x + int(col)


def _support_holes(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    limit: int,
    floor: float,
) -> list[tuple[NDArray[np.int32], NDArray[np.bool_], float, float | None]]:
    """The holes of region ``k`` of ``limit`` px or more, each judged against ``k`` as
    its surround: what a part of the other polarity lying on ``k`` (a sheet, a tray, a
    light box under the parts) would be.

    A hole is everything that region ``k`` encloses (4-connected, the dual of the
    regions' 8-connectivity), nested regions included: what lies inside a part is the
    part's. Its evidence is :func:`_edge_evidence` with ``k`` as the outside (the hole
    shows its support, not the picture's border, around it).

    Returns, per hole: its window's origin ``(x, y)`` in ``labels``, its mask in that
    window (its bounding box, grown by as far as its evidence looks), and its share of
    outline on no edge and edge step (grey levels).
    """
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    window = labels[by : by + bh, bx : bx + bw]
    _, hole_labels, hole, inside = _holes(window, k)
    found = []
    pad = EDGE_BAND[1] + EDGE_WINDOW + 1  # as far as the hole's evidence looks
    for j in np.flatnonzero(inside & (hole[:, cv2.CC_STAT_AREA] >= limit)).tolist():
        hx, hy, hw, hh = (int(v) for v in hole[j, :4])
        x0, y0 = max(hx - pad, 0), max(hy - pad, 0)
        x1, y1 = min(hx + hw + pad, bw), min(hy + hh + pad, bh)
        mask = hole_labels[y0:y1, x0:x1] == j
        # The hole as region 1 on the support (label 0); everything else (other
        # regions, the picture beyond the support) neither (label 2). The hole lies
        # strictly inside the support's box, framed by the support.
        trial = np.where(window[y0:y1, x0:x1] == k, 0, 2).astype(np.int32)
        trial[mask] = 1
        tstats = np.zeros((2, 5), np.int32)
        tstats[1] = (hx - x0, hy - y0, hw, hh, int(hole[j, cv2.CC_STAT_AREA]))
        share, edge = _edge_evidence(
            picture[by + y0 : by + y1, bx + x0 : bx + x1], trial, tstats, 1, limit, floor
        )
        found.append((np.array([bx + x0, by + y0], np.int32), mask, share, edge))
    return found


def _continues_into(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    refused: set[int],
) -> int | None:
    """The region of ``refused`` (none reaching the work area's edge) that the ring
    ``SURROUND_BAND`` px outside region ``k``'s outline meets most, or ``None``.

    A fragment of an object is a region of the parts' class that the threshold cut out of
    a larger one along interior print, shading or texture: across that stretch of its
    outline lies, a few px away, the rest of the object, a region too, which failed on
    its own evidence (an outline across flat picture, a surround that is no background).
    Blob analysis takes a blob as an object only when it is an object *on the background*
    (:func:`._find._refuse_enclosed`); read on the regions' adjacency (the region
    adjacency graph of scikit-image's ``skimage.graph.RAG``, its edges here the regions
    within ``SURROUND_BAND[1]`` px of each other), a region adjacent to a region that is
    no part is not a whole object on the background, so it is no part either. A region refused that
    reaches the work area's edge is a support the parts lie on (a sheet, a tray, the
    table's other board: :func:`._find._parts_on_supports`), whose holes are parts: not
    counted. Only the refusals already made count (no chain of refusals spreads through
    a row of parts).
    """
    if not refused:
        return None
    h, w = labels.shape
    y0, y1, x0, x1 = _surround_window(labels, stats, k)
    window = labels[y0:y1, x0:x1]
    region = (window == k).view(np.uint8)
    # The whole ring out to SURROUND_BAND[1]: a neighbour within 3 px reaches beyond.
    far = np.ones((2 * SURROUND_BAND[1] + 1,) * 2, np.uint8)
    ring = cv2.subtract(cv2.dilate(region, far), region).astype(bool)
    found = window[ring]
    found = found[(found > 0) & (found != k)]
    if found.size == 0:
        return None
    counts = np.bincount(found)
    for j in np.argsort(-counts, kind="stable").tolist():
        if counts[j] == 0:
            break
        if j in refused and not _cut_edges(stats, j, w, h):
            return int(j)
    return None
