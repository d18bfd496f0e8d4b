"""A belt between rails: the belt is the background, the parts are looked for on it alone."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from .._errors import NoObjectError
from .._image import _otsu
from ._light import _fit_background, _segment
from ._regions import _a_pixel, _cut_edges, _holes, _regions


def _on_a_belt(
    labels: NDArray[np.int32], stats: NDArray[np.int32], kept: list[int], limit: int
) -> bool:
    """Whether the border's class was the wrong background: a part on a belt or tray
    whose fixtures (side rails) hold most of the picture's border.

    Then the "part" is the belt itself: one part spans the work area (it reaches two
    opposite edges) and has a hole of at least ``limit`` px fully in view (the real part,
    of the other class), and every part fully in view lies in one of its holes (the belt
    seen through a real part's own hole: a plate with a bore). A part that spans the frame
    is planned by nobody (it is cut), so taking its hole costs nothing when the picture
    really is of such a part; a part fully in view outside its holes keeps the border's
    choice.
    """
    h, w = labels.shape
    in_view = [k for k in kept if not _cut_edges(stats, k, w, h)]
    for k in kept:
        cut = _cut_edges(stats, k, w, h)
        if not ({"left", "right"} <= set(cut) or {"top", "bottom"} <= set(cut)):
            continue
        _, hole_labels, hole, inside = _holes(labels, k)
        if not bool(np.any(inside & (hole[:, cv2.CC_STAT_AREA] >= limit))):
            continue
        if all(inside[hole_labels[_a_pixel(labels, stats, j)]] for j in in_view):
            return True
    return False


#: A belt meets each of the two edges it reaches along at least this share (inverse) of
#: its width: a part cut by the frame at one end (a third of a belt's width, say) still
#: leaves it most of that edge.
BELT_REACH = 3
#: The belt's edges along the rails are taken this many px inside them: the blurred
#: transition from rail to belt holds grey levels of neither (what lies deeper in it,
#: JPEG ringing, is ``RAIL_EDGE``'s). A plate 3 px from a rail keeps its edge there (2
#: would put it within ``FRAME_MARGIN`` of the belt's edge: below the quality floor).
BELT_MARGIN = 1


def _belt_band(
    n: int,
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    kept: list[int],
    limit: int,
) -> tuple[int, int, int, int] | None:
    """The belt of a picture of a belt between rails, as ``(x, y, w, h)`` in the work
    area, or ``None``; from the regions as :func:`_regions` gives them.

    The belt is a part that reaches two opposite edges (``left`` and ``right``, or
    ``top`` and ``bottom``) along at least a third of its extent on each, within a band
    narrower than the work area (the rails lie beyond, in the other class): a belt meets
    the frame along its whole width, where a large part cut by two edges meets it along
    a chord. Every other part must lie within the band, so that nothing found is lost
    by looking there alone. The rails and the belt are two classes of the picture's
    threshold, and a part on the belt, of a third grey level, shares a class with one
    of them (merged with the belt, or with a rail it touches, its bore seen as a part):
    only on the belt alone are the belt and the part the two classes.
    """
    h, w = labels.shape
    for k in kept:
        bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        cut = set(_cut_edges(stats, k, w, h))
        across = {"left", "right"} <= cut and bh < h - 2 * BELT_MARGIN
        along = {"top", "bottom"} <= cut and bw < w - 2 * BELT_MARGIN
        if across == along:  # neither, or a part reaching all four edges
            continue
        if across:
            ends = labels[by : by + bh, [0, w - 1]] == k
            band = (0, by + BELT_MARGIN, w, bh - 2 * BELT_MARGIN)
        else:
            ends = (labels[[0, h - 1], bx : bx + bw] == k).T
            band = (bx + BELT_MARGIN, 0, bw - 2 * BELT_MARGIN, h)
        reach = np.count_nonzero(ends, axis=0)  # the part's pixels on each of the two edges
        if int(reach.min()) * BELT_REACH < ends.shape[0]:
            continue
        if band[2] < 3 or band[3] < 3:
            continue
        inside = all(
            int(stats[j, cv2.CC_STAT_LEFT]) >= bx
            and int(stats[j, cv2.CC_STAT_TOP]) >= by
            and int(stats[j, cv2.CC_STAT_LEFT] + stats[j, cv2.CC_STAT_WIDTH]) <= bx + bw
            and int(stats[j, cv2.CC_STAT_TOP] + stats[j, cv2.CC_STAT_HEIGHT]) <= by + bh
            for j in kept
            if j != k
        )
        if inside:
            return band
    return None


#: A region of the belt lying wholly within this many px of a rail is the rail's edge
#: (the blur's transition, a JPEG's ringing, which stays within the 8 px block holding
#: the edge), not a part.
RAIL_EDGE = 8


def _on_the_belt(
    area: NDArray[np.generic], band: tuple[int, int, int, int], limit: int
) -> tuple[
    NDArray[np.bool_],
    NDArray[np.generic],
    float,
    bool,
    bool,
    float,
    tuple[int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64], list[int]],
]:
    """:func:`_segment` and :func:`_regions` of the belt ``band`` (``x, y, w, h`` in the
    work area ``area``) alone: the belt is the background, its class the one whose
    background fit is the belt (:func:`_belt_is_bright`); regions along a rail's edge
    are dropped.

    Raises
    ------
    NoObjectError
        Nothing but the belt (an empty belt).
    """
    bx, by, bw, bh = band
    crop = area[by : by + bh, bx : bx + bw]
    # Rails above and below (the band is as wide as the work area): the belt meets the
    # frame at its left and right ends.
    across = bw == area.shape[1]
    where = f"rows {by} to {by + bh - 1}" if across else f"columns {bx} to {bx + bw - 1}"
    try:
        bright_belt = _belt_is_bright(np.ascontiguousarray(crop))
        segmented = _segment(crop, None, bright_belt)  # invert=True: dark parts
    except NoObjectError as exc:
        raise NoObjectError(
            f"no part on the belt (what spans the work area, {where}): {exc.detail}"
        ) from exc
    n, labels, stats, centroids, kept = _regions(segmented[0], limit)
    side_lo = stats[:, cv2.CC_STAT_TOP] if across else stats[:, cv2.CC_STAT_LEFT]
    extent = stats[:, cv2.CC_STAT_HEIGHT] if across else stats[:, cv2.CC_STAT_WIDTH]
    depth = bh if across else bw
    kept = [
        k
        for k in kept
        if not (side_lo[k] + extent[k] <= RAIL_EDGE or side_lo[k] >= depth - RAIL_EDGE)
    ]
    if not kept:
        raise NoObjectError(
            f"no part on the belt (what spans the work area, {where}): only the rails' "
            "edges stand out from it"
        )
    return (*segmented, (n, labels, stats, centroids, kept))


def _belt_is_bright(crop: NDArray[np.generic]) -> bool:
    """Whether the belt is the bright class of its band: of the two polarities' robust
    background fits, those that take in most of the band (the belt is most of it), the
    one that fits closer (the smaller noise: the belt is one smooth surface).

    Not the class of the band's border (its sides run along the rails, a transition
    or JPEG ringing of neither level), nor of its two ends: under a lamp along the belt
    the ends differ by more than a part differs from the belt, and Otsu's threshold of
    the raw band splits the belt into its dim and its bright end. Nor the larger share
    alone: a fit started on a part can swallow the whole band with a noise of many grey
    levels.
    """
    level = _otsu(crop)
    scores = []
    for dark_parts in (True, False):
        fit = _fit_background(crop, dark_parts, level)
        if fit is None:
            scores.append((False, -math.inf))
            continue
        share = float(np.count_nonzero(fit[2])) / fit[2].size
        scores.append((2 * share >= 1.0, -fit[3]))
    return scores[0] >= scores[1]
