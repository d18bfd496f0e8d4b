"""Touching parts: a region that is two convex parts touching through a narrow neck
(:func:`_touching`), refused as one part (``reason_code`` ``parts_touching``).

Parts of one shade that touch are one region of any threshold; grasped as one, the
contacts and the centre of mass are those of neither. Clumps of convex objects (rice
grains, tablets, sweets, washers) are split in the literature at *pairs of concavity
points*: the deepest points of the outline's convexity defects (its recesses from the
convex hull, OpenCV's ``cv2.convexityDefects``), two of them joined by a chord that cuts
the clump into convex pieces (Farhan, Yli-Harja & Niemisto, "A novel method for
splitting clumps of convex objects incorporating image intensity and using rectangular
window-based concavity point-pair search", *Pattern Recognition* 46(3), 2013; Kumar et
al., "Automated detection of cells in clumps", 2006). A single part has such pairs too
(a screw's head and shank, a T): there the chord is as wide as the thinner piece, while
two parts touch through a neck much narrower than both (two grains tip to side).
"""

from __future__ import annotations

import itertools
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

#: The text a region refused as touching parts begins with: the planner answers it with
#: ``reason_code`` ``parts_touching`` (``not_a_part`` for every other refusal).
TOUCHING = "two parts touching: "
#: Recesses of the outline shallower than this (px) are its roughness (the threshold's
#: and JPEG's pixel steps), no concavity.
MIN_DEFECT_DEPTH = 2.0
#: The deepest concavities considered (a clump of two has two; more only cost pairs).
MAX_DEFECTS = 8
#: A piece is convex when its area is at least this share of its convex hull's
#: (solidity; a rice grain or a coin 0.95 to 1 in a threshold's pixels, a jigsaw piece,
#: a key or a bracket far below).
MIN_SOLIDITY = 0.9
#: Two pieces touch when the neck between them (the chord) is narrower than this share
#: of the thinner piece's width (the diameter of its largest inscribed disc): a part's
#: own waist (a screw's shank under its head, a T's stem) is as wide as the thinner
#: piece, two parts touching meet in a neck of a fraction of it.
MAX_NECK = 0.5
#: Up to this many labels (background included) a cut's pieces are counted one label at
#: a time, beyond it in one pass (a cost choice only: the counts are the same).
_FEW_LABELS = 8


def _touching(mask: NDArray[np.uint8], min_piece: int) -> tuple[float, float] | None:
    """Whether the region ``mask`` (1 on it, a window around its bounding box with a
    margin of a pixel at least) is two convex pieces of ``min_piece`` px or more touching
    through a neck: the neck's width and the thinner piece's width (px), or ``None``.

    Every pair of the outline's ``MAX_DEFECTS`` deepest convexity defects (deeper than
    ``MIN_DEFECT_DEPTH``) whose chord is shorter than ``MAX_NECK`` of the region's own
    width is tried: the mask cut along the chord must fall into exactly two pieces of
    ``min_piece`` px or more, each of solidity ``MIN_SOLIDITY`` at least, and the chord
    be shorter than ``MAX_NECK`` of the thinner's width.
    """
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if len(contours) != 1 or len(contours[0]) < 8:
        return None
    outline = contours[0]
    points = outline.reshape(-1, 2)
    hull = cv2.convexHull(outline, returnPoints=False)
    if hull is None or len(hull) < 4:
        return None
    try:
        # Rows of start, end, farthest point, depth * 256; None (no recess) fails the
        # conversion.
        found = np.asarray(cv2.convexityDefects(outline, hull), np.int64).reshape(-1, 4)
    except (cv2.error, TypeError):  # a self-touching outline (a one-px bridge): no order
        return None
    deep = found[found[:, 3] / 256.0 >= MIN_DEFECT_DEPTH]
    if len(deep) < 2:
        return None
    deep = deep[np.argsort(-deep[:, 3], kind="stable")[:MAX_DEFECTS]]
    far = points[deep[:, 2]].astype(np.float64)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
    width = 2.0 * float(dist.max())
    diagonal: bool | None = None  # the region's blocks checked at the first labelling
    for i, j in itertools.combinations(range(len(far)), 2):
        neck = float(np.hypot(*(far[i] - far[j])))
        if neck >= MAX_NECK * width:
            continue
        cut = mask.copy()
        a = (int(far[i, 0]), int(far[i, 1]))
        b = (int(far[j, 0]), int(far[j, 1]))
        cv2.line(cut, a, b, 0, 2)
        if _cut_off(cut, dist, points, (int(deep[i, 2]), int(deep[j, 2])), neck, min_piece):
            continue
        # The labels alone, their areas counted after: OpenCV's statistics cost four
        # times the labelling, and only the areas are read (the same labels either way).
        # Where no 2 x 2 block of the cut holds two diagonal pixels alone, its 8-connected
        # pieces are its 4-connected ones (two diagonal neighbours with a third pixel of
        # their block are 4-connected through it), and 8-connected labelling costs half.
        # Only the blocks the line changed can differ from the region's, checked once
        # (the box of the changes also holds the piece _cut_off set to 2: more blocks
        # checked, unchanged ones, none of them a diagonal pair alone).
        if diagonal is None:
            diagonal = _diagonal_pair(mask)
        if diagonal:
            pieces = 4
        else:
            x, y, w, h = cv2.boundingRect(cv2.bitwise_xor(mask, cut))
            near = cut[max(y - 1, 0) : y + h + 1, max(x - 1, 0) : x + w + 1]
            pieces = 4 if _diagonal_pair(near) else 8
        n, labels = cv2.connectedComponents(cut, connectivity=pieces)
        if n < 3:  # the cut separates nothing
            continue
        # The same counts either way: one comparison per label is a tenth of bincount's
        # time for the few pieces a cut makes, bincount for many.
        if n <= _FEW_LABELS:
            area = np.array([np.count_nonzero(labels == k) for k in range(n)], np.int64)
        else:
            area = np.bincount(labels.ravel(), minlength=n)
        big = [k for k in range(1, n) if area[k] >= min_piece]
        if len(big) != 2:
            continue
        # A cheap bound first: the thinner width is at most twice the region's distance
        # transform's greatest value on the smaller piece, so a neck of MAX_NECK of that
        # or more fails the test below without the pieces' outlines, hulls and own
        # distance transforms (a corner the chord cuts off, the usual case on a single
        # part). Proof: a piece's background (0 in its mask) contains the region's, and
        # the distance transform is monotone in its background: OpenCV's chamfer passes
        # set the background to 0 and every other pixel to the minimum of its
        # neighbours' earlier values plus fixed weights (min and + only, both monotone),
        # so the piece's transform is at most the region's at every pixel, zero off the
        # piece, and its greatest value at most the region's greatest on the piece.
        small = min(big, key=lambda k: int(area[k]))
        if neck >= MAX_NECK * (2.0 * float(dist[labels == small].max())):
            continue
        thinner = np.inf
        convex = True
        for k in big:
            piece = (labels == k).view(np.uint8)
            rim, _ = cv2.findContours(piece, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            hull_area = cv2.contourArea(cv2.convexHull(np.vstack(rim)))
            if hull_area <= 0 or area[k] < MIN_SOLIDITY * hull_area:
                convex = False
                break
            thinner = min(thinner, 2.0 * float(cv2.distanceTransform(piece, cv2.DIST_L2, 5).max()))
        if convex and neck < MAX_NECK * thinner:
            return neck, float(thinner)
    return None


def _diagonal_pair(mask: NDArray[np.uint8]) -> bool:
    """Whether a 2 x 2 block of ``mask`` holds two diagonal pixels and nothing else: the
    only way two of its pixels are 8-connected and not 4-connected."""
    on = mask.astype(bool)
    a, b, c, d = on[:-1, :-1], on[:-1, 1:], on[1:, :-1], on[1:, 1:]
    return bool(np.any((a & d & ~b & ~c) | (b & c & ~a & ~d)))


def _cut_off(
    cut: NDArray[np.uint8],
    dist: NDArray[np.integer[Any] | np.floating[Any]],
    points: NDArray[np.integer[Any] | np.floating[Any]],
    ends: tuple[int, int],
    neck: float,
    min_piece: int,
) -> bool:
    """Whether one piece of ``cut`` alone proves the cut fails (without labelling the
    whole window): the 4-connected piece holding the outline's point midway along the
    shorter of its two arcs between the chord's ends (``ends``, indices of ``points``;
    the likelier small piece, so a cheap fill), when it has ``min_piece`` px or more and
    ``neck`` is at least ``MAX_NECK`` of twice ``dist`` (the region's distance
    transform) at its greatest on it.

    Proof: if the cut has two pieces of ``min_piece`` px or more, this piece is one of
    them, and the thinner width is at most twice its own transform's greatest value,
    at most the region's there (the bound in :func:`_touching`); if it has not, the cut
    fails anyway. The piece's pixels are set to 2 in ``cut`` (still foreground).
    """
    lo, hi = sorted(ends)
    count = len(points)
    if hi - lo <= count - (hi - lo):
        mid = (lo + hi) // 2
    else:
        mid = (hi + (count - (hi - lo)) // 2) % count
    x, y = int(points[mid, 0]), int(points[mid, 1])
    if cut[y, x] != 1:
        return False
    filled, _, _, (rx, ry, rw, rh) = cv2.floodFill(cut, None, (x, y), 2, 0, 0, 4)
    if filled < min_piece:
        return False
    window = (slice(ry, ry + rh), slice(rx, rx + rw))
    top = float(cv2.minMaxLoc(dist[window], (cut[window] == 2).view(np.uint8))[1])
    return neck >= MAX_NECK * (2.0 * top)
