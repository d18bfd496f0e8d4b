"""Touching parts: a region that is two or more convex parts touching through narrow
necks (:func:`_touching`), refused as one part (``reason_code`` ``parts_touching``).

Parts of one shade that touch are one region of any threshold; grasped as one, the
contacts and the centre of mass are those of none of them. The standard way to find the
parts of such a clump (coins, washers, grains, tablets, sweets) is the *distance-transform
watershed* (Soille, *Morphological Image Analysis*, 2nd ed., Springer 2003, on h-maxima
and the watershed; scikit-image's "Watershed segmentation" example; OpenCV's "Image
Segmentation with Distance Transform and Watershed Algorithm" tutorial): the distance
transform ``D`` (each pixel's distance to the background) has one *peak* per part, at the
centre of its largest inscribed disc, and falls between two parts to half the width of
the neck that joins them.
Its peaks are kept as markers only where they stand out: Soille's *h-maxima*, the peaks
whose *dynamic* (how far ``D`` must fall on every path to a higher peak) is ``h`` or more.
Here ``h`` is relative, on ``log D``: a peak of height ``r`` is a piece when every path
from it to a higher peak passes where ``D`` is below ``MAX_NECK * r``, i.e. when the piece
meets the rest through necks narrower than ``MAX_NECK`` of its own width (``2 r``). A
part's own waist (a key's shoulder, a screw's shank under its head, a T's stem) is about
as wide as its thinner side; two parts touching meet through a fraction of their widths.
Each piece is then given its pixels (a partition of the region, below) and is a part's
outline only when convex (a coin, a grain, a tangram piece; not a key's blade, a jigsaw
piece's body, the stub of a bar).
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import NDArray

#: The text a region refused as touching parts begins with: the planner answers it with
#: ``reason_code`` ``parts_touching`` (``not_a_part`` for every other refusal).
TOUCHING = "touching parts: "
#: A peak of the distance transform is a piece of its own when every path from it to a
#: higher peak passes through a neck narrower than this share of the piece's width (the
#: diameter of its largest inscribed disc): a part's own waist (a screw's shank under its
#: head, a T's stem, a key's blade) is about as wide as its thinner side, two parts touching
#: meet in a neck of a fraction of it (two coins side by side: a few px). The same share
#: as the concavity point-pair rule this replaces (Farhan, Yli-Harja & Niemisto, *Pattern
#: Recognition* 46(3), 2013), there on the chord between two concavities.
MAX_NECK = 0.5
#: The distance transform is cut at levels this ratio apart (1, 1.09, 1.19, ... px): a
#: neck is found when a level lies between its half-width and ``MAX_NECK`` of the peak's
#: height, so necks narrower than ``MAX_NECK / LEVEL_STEP`` (0.46) of the piece's width are
#: always found, those between that and ``MAX_NECK`` may be. A cost choice: each level
#: looked at is one labelling of the region.
LEVEL_STEP = 2.0**0.125
#: A piece is a part's outline when it is convex: its outline's area at least this share
#: of its convex hull's (solidity; a coin, a grain or a tangram piece 0.95 to 1 in a
#: threshold's pixels; a jigsaw piece's body, a key, a bracket, a bar's end with half the
#: bar far below).
MIN_SOLIDITY = 0.9
#: A piece holds the pixels of the region nearer its core than to any other's, in units
#: of the cores' levels (:func:`_partition`), up to this many: a convex piece's own
#: outline is 1 level from its core, so what lies farther than this from every core is a
#: part of the region that is no lump (a bar's middle, a blade) and belongs to no piece,
#: while a piece with a stub of up to 2 levels beyond its outline still shows it (its
#: solidity falls).
REACH = 3.0
#: OpenCV's 5 x 5 distance (``cv2.DIST_L2`` with mask 5) between two pixels is at most
#: this many times their Euclidean distance (1.0192 at most within 400 px, near the
#: direction (1, 5)): the distance transform changes by at most this much per px.
_CHAMFER = 1.02
#: The highest peaks every peak is compared with before any labelling (a cost choice).
_FEW = 32
_SQUARE3 = np.ones((3, 3), np.uint8)


class _Pieces(NamedTuple):
    """The pieces of a region (:func:`_pieces`), highest peak first: each one's core (a
    bool mask), its level (px), its peak's height (px) and place (row, column)."""

    cores: list[NDArray[np.bool_]]
    levels: list[float]
    heights: list[float]
    peaks: list[tuple[int, int]]


class Touching(NamedTuple):
    """What :func:`_touching` found: ``pieces`` convex pieces of ``min_piece`` px or more
    (two of them, at least, next to each other), the widest ``neck`` (px) between two such
    neighbours, and the thinner of that pair's widths (px, the diameter of its largest
    inscribed disc)."""

    pieces: int
    neck: float
    thinner: float


def _touching(
    mask: NDArray[np.uint8],
    min_piece: int,
    frame: tuple[bool, bool, bool, bool] = (False, False, False, False),
) -> Touching | None:
    """Whether the region ``mask`` (1 on it, a window around its bounding box with a
    margin of a pixel at least where it is not on the frame) is convex parts of
    ``min_piece`` px or more touching through narrow necks: what was found, or ``None``.
    ``frame`` says which of the window's edges (left, top, right, bottom) are the
    picture's frame (or the work area's edge).

    The peaks of the region's distance transform ``D`` (``cv2.DIST_L2``, 5 x 5 mask) that
    are pieces of their own (every path to a higher peak, ties broken in raster order,
    passes where ``D`` is below ``MAX_NECK`` of the peak's height: :func:`_pieces`) share
    the region out (:func:`_partition`); it is touching parts when two of the pieces that
    are next to each other both have ``min_piece`` px or more and are convex (solidity
    ``MIN_SOLIDITY`` at least). Pieces smaller or not convex (a jigsaw piece's body, a
    key's blade) are no parts and refuse nothing; a jigsaw piece's knob next to its body
    is no pair of parts. Nor is a piece that the frame cuts (its outline there is the
    frame's: a belt's ends beside the part lying on it).
    """
    dist = np.asarray(cv2.distanceTransform(mask, cv2.DIST_L2, 5), np.float32)
    found = _pieces(dist)
    if found is None:
        return None
    owner = _partition(mask, found.cores, found.levels)
    left, top, right, bottom = frame
    edges = [owner[:, 0] if left else None, owner[0] if top else None]
    edges += [owner[:, -1] if right else None, owner[-1] if bottom else None]
    cut = {int(m) for edge in edges if edge is not None for m in np.unique(edge)}
    convex = set()
    for m in range(1, len(found.cores) + 1):
        piece = (owner == m).view(np.uint8)
        area = int(cv2.countNonZero(piece))
        if area < min_piece or m in cut:
            continue
        rims, _ = cv2.findContours(piece, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        hull = cv2.contourArea(cv2.convexHull(np.vstack(rims)))
        if hull > 0 and sum(cv2.contourArea(c) for c in rims) >= MIN_SOLIDITY * hull:
            convex.add(m)
    best: tuple[float, float] | None = None
    for (a, b), neck in _necks(owner, dist).items():
        if a in convex and b in convex:
            thinner = 2.0 * min(found.heights[a - 1], found.heights[b - 1])
            if best is None or neck > best[0]:
                best = (neck, thinner)
    if best is None:
        return None
    return Touching(len(convex), *best)


def _pieces(dist: NDArray[np.float32]) -> _Pieces | None:
    """The peaks of ``dist`` that are pieces of their own (see :func:`_touching`), when
    two or more: each one's *core* (its component of ``dist >= t``, ``t`` the highest
    level ``LEVEL_STEP ** k`` at most ``MAX_NECK`` of its height, which holds no higher
    peak), ``t``, its height and its place, highest first; ``None`` for fewer than two.

    Peak ``i`` of height ``r`` is a piece when its component of ``dist >= t`` holds no
    higher peak: every path to one passes below ``t <= MAX_NECK * r``. The cores are
    disjoint (two nested components at two levels would put a higher peak in the lower
    one's). A cheap exclusion first, a proof that a peak is joined to a higher one at its
    level (:func:`_exclude_by_slope`); then the levels left are labelled, highest first,
    each labelling deciding the peaks of its level and excluding the lower ones it
    already finds joined to a higher peak.
    """
    top = float(dist.max())
    if top * MAX_NECK < 1.0:  # no level between 1 px (the outline) and MAX_NECK r
        return None
    # Every peak's pixels (a plateau's each one: ties are broken below), high enough
    # that a neck of 1 px (the narrowest a region holds) is below MAX_NECK of it.
    # (OpenCV's comparisons and point list: faster than numpy's, the same pixels in
    # the same raster order.)
    peak = cv2.bitwise_and(
        cv2.compare(dist, cv2.dilate(dist, _SQUARE3), cv2.CMP_GE),
        _at_least(dist, 1.0 / MAX_NECK),
    )
    points = cv2.findNonZero(peak)
    if points is None or len(points) < 2:
        return None
    xs, ys = points.reshape(-1, 2).T.astype(np.intp)
    height = dist[ys, xs].astype(np.float64)
    order = np.lexsort((ys * dist.shape[1] + xs, -height))  # highest first, then raster
    ys, xs, height = ys[order], xs[order], height[order]
    # Each peak's level: the highest LEVEL_STEP ** k at most MAX_NECK of its height.
    level = np.floor(np.log(MAX_NECK * height) / np.log(LEVEL_STEP) + 1e-9).astype(np.int64)
    cut = LEVEL_STEP ** level.astype(np.float64)
    candidate = _exclude_by_slope(ys, xs, height, cut)
    if not candidate.any():
        return None
    found: dict[int, NDArray[np.bool_]] = {}
    levels: dict[int, float] = {}
    while candidate.any():
        # The highest level left: there the candidates of that level that are the highest
        # peak of their component are pieces; every candidate (of any level below) that
        # shares its component with a higher peak is not (joined at this level, so at its
        # own, lower one).
        k = int(level[candidate].max())
        t = float(LEVEL_STEP**k)
        _, labels = cv2.connectedComponents(_at_least(dist, t), connectivity=8)
        component = labels[ys, xs]
        _, first = np.unique(component, return_index=True)  # the highest of each
        highest = np.zeros(len(ys), bool)
        highest[first] = True
        standing = candidate & (height >= t)
        candidate &= ~(standing & ~highest)
        for i in np.nonzero(candidate & (level == k))[0].tolist():
            found[i] = labels == component[i]
            levels[i] = t
        candidate &= level < k
    if not found:
        return None
    # The highest peak's core: its component at its own level, which holds no other
    # piece's peak (each is cut from every higher peak below its own level, at most this).
    t = float(LEVEL_STEP ** level[0])
    _, labels = cv2.connectedComponents(_at_least(dist, t), connectivity=8)
    found[0] = labels == labels[ys[0], xs[0]]
    levels[0] = t
    keys = sorted(found)
    return _Pieces(
        [found[i] for i in keys],
        [levels[i] for i in keys],
        [float(height[i]) for i in keys],
        [(int(ys[i]), int(xs[i])) for i in keys],
    )


def _at_least(dist: NDArray[np.float32], level: float) -> NDArray[np.uint8]:
    """``dist >= level`` as 255 and 0 (OpenCV's comparison with a scalar, faster than
    numpy's; its stubs know no scalar operand)."""
    return np.asarray(cv2.compare(dist, level, cv2.CMP_GE), np.uint8)  # type: ignore[call-overload]


def _exclude_by_slope(
    ys: NDArray[np.intp],
    xs: NDArray[np.intp],
    height: NDArray[np.float64],
    cut: NDArray[np.float64],
) -> NDArray[np.bool_]:
    """The peaks (highest first) that may be pieces: not joined at their level to one of
    the ``_FEW`` highest peaks by the slope bound; the highest peak left out (always a
    piece).

    ``dist`` changes by ``_CHAMFER`` px at most per px, so along the segment from peak
    ``i`` to a higher peak ``j`` (``d`` px apart) it stays at or above ``(r_i + r_j -
    _CHAMFER d) / 2``; when that is ``i``'s level ``cut[i]`` or more, ``i`` is joined to
    ``j`` there: no piece. Most peaks of a region (its ridges' and its outline's small
    ones) lie so near a higher one; the labelling of levels decides the others, many at
    once.
    """
    count = len(ys)
    few = min(_FEW, count)
    fy, fx = ys.astype(np.float64), xs.astype(np.float64)
    # Compared squared: d_ij <= (r_i + r_j - 2 cut_i) / _CHAMFER.
    reach = np.maximum((height - 2.0 * cut)[:, None] + height[None, :few], 0.0) / _CHAMFER
    d2 = (fy[:, None] - fy[None, :few]) ** 2 + (fx[:, None] - fx[None, :few]) ** 2
    higher = np.arange(few)[None, :] < np.arange(count)[:, None]
    candidate = np.asarray(~np.any((d2 <= reach * reach) & higher, axis=1), bool)
    candidate[0] = False
    return candidate


def _partition(
    mask: NDArray[np.uint8], cores: list[NDArray[np.bool_]], levels: list[float]
) -> NDArray[np.int32]:
    """Each pixel of ``mask`` given to a piece (1, 2, ... in the order of ``cores``; 0 off
    the mask and for no piece): the one whose core is nearest in units of its level,
    ``distance / t``, up to ``REACH``.

    A core at level ``t`` is the piece shrunk by ``t`` (where the piece is wider than
    ``2 t``), so a piece's own outline is ``t`` from its core: 1 in these units, for a
    small piece and a large one alike, and two discs touching are parted at the point
    where they touch. This stands for the watershed of ``-D`` from the cores (OpenCV's
    ``cv2.watershed`` floods by colour differences, not by grey level); ties go to the
    earlier piece. Each core's distances are taken in its box widened by ``REACH`` of
    its level only.
    """
    rows, cols = mask.shape
    owner = np.zeros(mask.shape, np.int32)
    best = np.full(mask.shape, np.float32(REACH), np.float32)
    for m, (core, t) in enumerate(zip(cores, levels, strict=True), 1):
        x, y, w, h = cv2.boundingRect(core.view(np.uint8))
        pad = int(np.ceil(REACH * t))
        box = (
            slice(max(y - pad, 0), min(y + h + pad, rows)),
            slice(max(x - pad, 0), min(x + w + pad, cols)),
        )
        far = np.asarray(cv2.distanceTransform((~core[box]).view(np.uint8), cv2.DIST_L2, 5))
        far = far * np.float32(1.0 / t)
        near, mine = best[box], owner[box]
        nearer = far < near
        near[nearer] = far[nearer]
        mine[nearer] = m
    owner[mask == 0] = 0
    return owner


def _necks(owner: NDArray[np.int32], dist: NDArray[np.float32]) -> dict[tuple[int, int], float]:
    """For each pair of pieces of ``owner`` next to each other (8-connected), the width of
    the neck between them (px): twice the greatest ``dist`` on a pixel of one next to the
    other, at least the diameter of the largest disc that passes from one to the other
    (every path between them crosses such a pixel)."""
    rows, cols = owner.shape
    keys: list[NDArray[np.int64]] = []
    widths: list[NDArray[np.float32]] = []
    count = int(owner.max()) + 1
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = owner[: rows - dy, max(-dx, 0) : cols - max(dx, 0)]
        b = owner[dy:, max(dx, 0) : cols - max(-dx, 0)]
        meet = (a != b) & (a > 0) & (b > 0)
        pa, pb = a[meet].astype(np.int64), b[meet].astype(np.int64)
        keys.append(np.minimum(pa, pb) * count + np.maximum(pa, pb))
        widths.append(dist[: rows - dy, max(-dx, 0) : cols - max(dx, 0)][meet])
    key, width = np.concatenate(keys), np.concatenate(widths)
    if len(key) == 0:
        return {}
    found, where = np.unique(key, return_inverse=True)
    widest = np.zeros(len(found), np.float64)
    np.maximum.at(widest, where, width)
    return {
        (int(k) // count, int(k) % count): 2.0 * float(v)
        for k, v in zip(found.tolist(), widest.tolist(), strict=True)
    }
