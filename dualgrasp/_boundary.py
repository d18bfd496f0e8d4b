"""Stage 1b: object mask or given points -> ordered outer boundary and centre of mass.

See ``docs/conventions.md`` for coordinates and orientation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._arrays import roll
from ._errors import (
    InvalidBoundaryError,
    InvalidParameterError,
    NoObjectError,
    TooManyBoundaryPointsError,
)
from ._types import Boundary

__all__ = ["arc_positions", "boundary_from_mask", "boundary_from_points", "segment_lengths"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

MIN_POINTS = 8
"""Fewest distinct points a traced pixel boundary may have (a 3 x 3 pixel block has 8)."""

MIN_VERTICES = 3
"""Fewest distinct points a boundary given as points may have: a triangle's vertices."""

MAX_COORDINATE = 1e15
"""Largest coordinate magnitude accepted (px): float64 spacing there is 1/8 px."""

# Shewchuk's bound on the rounding error of the float orientation test, relative to the
# sum of the absolute products; rounded up generously.
_ORIENT_REL_ERROR = 4e-16
# Edges per grid cell above which the cell is refined rather than tested pair by pair.
_CELL_LIMIT = 32
# The sweep is used when it tests at most this many pairs per edge.
_SWEEP_PAIRS_PER_EDGE = 64
_BLOCK_PAIRS = 1 << 20
_MAX_CELLS_PER_AXIS = 1e6
# Past this depth a crowded cell is tested pair by pair (its cells have shrunk 6^6-fold).
_MAX_DEPTH = 6


# --------------------------------------------------------------------------- helpers


def segment_lengths(points: FloatArray) -> FloatArray:
    """Length (px) of each segment ``i -> i + 1`` of a closed boundary."""
    d = roll(points, -1) - points
    return np.asarray(np.hypot(d[:, 0], d[:, 1]), dtype=np.float64)


def arc_positions(points: FloatArray) -> tuple[FloatArray, float]:
    """Arc length (px) from the first point to each point, and the closed length."""
    seg = segment_lengths(points)
    return np.concatenate(([0.0], np.cumsum(seg)[:-1])), float(seg.sum())


def _center_override(center_of_mass: Sequence[float] | None) -> FloatArray | None:
    if center_of_mass is None:
        return None
    try:
        c = np.asarray(center_of_mass, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError("center_of_mass must be two numbers (x, y) in px") from exc
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise InvalidParameterError("center_of_mass must be two finite numbers (x, y) in px")
    return c


def _signed_area(points: FloatArray) -> float:
    """Shoelace area (px^2), positive with the object on the right (y down)."""
    q = points - points.mean(axis=0)
    x, y = q[:, 0], q[:, 1]
    return 0.5 * float(np.dot(x, roll(y, -1)) - np.dot(roll(x, -1), y))


# --------------------------------------------------------------------------- from a mask


def boundary_from_mask(
    mask: NDArray[np.bool_],
    *,
    center_of_mass: Sequence[float] | None = None,
    max_points: int | None = None,
) -> Boundary:
    """Outer boundary of the largest object in ``mask`` (8-connected, object on the right).

    Parameters
    ----------
    mask : (height, width) bool array
        True on the object class (non-zero integers are accepted too). The mask is padded
        with background first, so an object touching the image border still gets a
        closed boundary, along its outermost pixels.
    center_of_mass : (x, y), optional
        Override of the centre of mass (px), e.g. for a part of non-uniform density.
    max_points : int, optional
        Refuse (``TooManyBoundaryPointsError``) a part whose traced border (one step per
        boundary pixel, a one-pixel spur walked both ways) is longer than this, as soon
        as it is traced: every later stage costs in proportion to the point count.

    Returns
    -------
    Boundary
        ``points``: the outer boundary pixels of the largest 8-connected object (by pixel
        count, holes excluded; of equal ones the first in raster order), in the order
        OpenCV's border following visits them (``cv2.findContours``), one pixel per
        8-connected step, oriented as in ``docs/conventions.md``. ``center_of_mass``:
        the mean of the object's pixel coordinates (first moments, holes excluded).
        ``area``: its pixel count (px^2).

    Raises
    ------
    NoObjectError
        No object pixel, or the largest object is too thin or too small to have a
        boundary of at least 8 pixels enclosing some area.
    InvalidParameterError
        ``mask`` is not 2-D, or ``center_of_mass`` is not two finite numbers.
    TooManyBoundaryPointsError
        The traced border has more than ``max_points`` points.

    Notes
    -----
    Where the object is one pixel wide, border following walks over the same pixels
    twice: out and back along a *spur*, or through a one-pixel *neck* (or a diagonal
    joint) between two lobes. A boundary must not repeat a point, so the walk is cut
    at every pixel it revisits into simple closed loops, and the loop enclosing the
    largest area is kept. A spur's out-and-back encloses nothing: it is cut back to the
    pixel where it leaves the object, which stays as a one-pixel tip (as a pixel
    sticking out of an edge would). At a neck the larger lobe is kept, with the neck's
    first pixel as such a tip. The centre of mass and the area remain those of the
    whole object: fingers on the kept lobe still hold all of it.
    """
    override = _center_override(center_of_mass)
    m = np.asarray(mask)
    if m.ndim != 2:
        raise InvalidParameterError(f"mask must be a 2-D array, got shape {m.shape}")
    if m.dtype != np.bool_:
        if m.dtype.kind not in "iu":
            raise InvalidParameterError(f"mask must be boolean or integer, got {m.dtype}")
        m = m != 0
    if not m.any():
        raise NoObjectError("the mask holds no object pixel")
    padded = np.pad(m, 1).view(np.uint8)
    _, labels, stats, centroids = cv2.connectedComponentsWithStats(
        padded, connectivity=8, ltype=cv2.CV_32S
    )
    areas = stats[1:, cv2.CC_STAT_AREA]
    tied = np.flatnonzero(areas == areas.max()) + 1
    label = int(tied[0])
    if tied.size > 1:
        # Label numbering is OpenCV's business: break ties by raster order explicitly
        # (the first pixel of each tied object; one pass, however many tie).
        flat = labels.ravel()
        where = np.flatnonzero(np.isin(flat, tied))
        found, first = np.unique(flat[where], return_index=True)
        label = int(found[np.argmin(where[first])])
    # Only the object's bounding box (and the background pixel around it) is traced: the
    # comparison and the border following then cost the part's size, not the picture's.
    x0 = int(stats[label, cv2.CC_STAT_LEFT]) - 1
    y0 = int(stats[label, cv2.CC_STAT_TOP]) - 1
    x1 = x0 + int(stats[label, cv2.CC_STAT_WIDTH]) + 2
    y1 = y0 + int(stats[label, cv2.CC_STAT_HEIGHT]) + 2
    component = labels[y0:y1, x0:x1] == label
    com = override if override is not None else centroids[label].astype(np.float64) - 1.0
    return boundary_of_object(
        component,
        (x0 - 1, y0 - 1),
        area=int(stats[label, cv2.CC_STAT_AREA]),
        center_of_mass=com,
        image_shape=(int(m.shape[0]), int(m.shape[1])),
        max_points=max_points,
    )


def boundary_of_object(
    component: NDArray[np.bool_],
    offset: tuple[int, int],
    *,
    area: int,
    center_of_mass: NDArray[np.float64],
    image_shape: tuple[int, int] | None,
    max_points: int | None = None,
) -> Boundary:
    """The boundary of one 8-connected object already labelled (``boundary_from_mask``'s
    tracing, without its labelling pass: the scene stage has labelled the parts).

    ``component`` holds the object's pixels with at least one background pixel around
    them, ``offset`` is the image position ``(x, y)`` of its first pixel; ``area`` (px^2)
    and ``center_of_mass`` (px) are the object's, holes excluded. Same result and errors
    as :func:`boundary_from_mask`.
    """
    x0, y0 = offset
    comp = np.ascontiguousarray(component).view(np.uint8)
    contours, _ = cv2.findContours(
        comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE, offset=(x0 + 1, y0 + 1)
    )
    walk = max(contours, key=len).reshape(-1, 2).astype(np.intp) - 1
    if max_points is not None and walk.shape[0] > max_points:
        raise TooManyBoundaryPointsError(
            f"the part's boundary has {walk.shape[0]} pixels; the limit is {max_points} "
            "(send a smaller picture of it)"
        )
    # The walk's keys only need a row width beyond every x of it.
    loop = _simple_loop(walk, int(walk[:, 0].max()) + 2)
    if loop is None:
        raise NoObjectError(
            f"the largest object ({area} px) is too thin: it is nowhere wider than one "
            "pixel, so its boundary encloses no area"
        )
    if loop.shape[0] < MIN_POINTS:
        raise NoObjectError(
            f"the largest object ({area} px) is too small: its boundary has "
            f"{loop.shape[0]} pixels, at least {MIN_POINTS} are needed"
        )
    return Boundary(
        points=np.ascontiguousarray(loop.astype(np.float64)),
        center_of_mass=np.array(center_of_mass, dtype=np.float64),
        area=float(area),
        orientation_reversed=False,
        image_shape=image_shape,
    )


def _simple_loop(walk: IntArray, width: int) -> IntArray | None:
    """The largest simple closed loop of a closed pixel walk, positively oriented.

    ``None`` when no loop encloses any area (the object is a line of pixels).
    """
    area = _signed_area(walk.astype(np.float64))
    if area < 0:
        walk = roll(walk[::-1], 1)
        area = _signed_area(walk.astype(np.float64))
    keys = walk[:, 1] * (width + 2) + walk[:, 0]
    ordered = np.sort(keys)  # a sort, not np.unique's hash: 20x faster on 2M points
    if not np.any(ordered[1:] == ordered[:-1]):
        return walk if walk.shape[0] >= 3 and area > 0 else None
    # Cut the walk at each pixel it revisits: the stretch since the first visit is a
    # closed loop of its own; what remains is still a closed walk through the junction.
    loops: list[list[int]] = []
    stack: list[int] = []
    where: dict[int, int] = {}
    for i, key in enumerate(keys.tolist()):
        at = where.get(key)
        if at is None:
            where[key] = len(stack)
            stack.append(i)
            continue
        loops.append(stack[at:])
        for j in stack[at + 1 :]:
            del where[int(keys[j])]
        del stack[at + 1 :]
    loops.append(stack)
    best: IntArray | None = None
    best_area = 0.0
    for loop in loops:
        if len(loop) < 3:
            continue  # a spur's out-and-back: no area
        candidate = walk[np.asarray(loop, dtype=np.intp)]
        area = _signed_area(candidate.astype(np.float64))
        if area > best_area:
            best, best_area = candidate, area
    return best


# --------------------------------------------------------------------------- from points


def boundary_from_points(
    points: ArrayLike, *, center_of_mass: Sequence[float] | None = None
) -> Boundary:
    """Validate and normalise a boundary given as ordered ``(x, y)`` points.

    Parameters
    ----------
    points : (m, 2) array_like
        Ordered vertices (px) of a closed polygon, in either orientation; the last point
        is joined to the first. Consecutive repeated points, and a closing point equal
        to the first, are dropped before anything else.
    center_of_mass : (x, y), optional
        Override of the centre of mass (px); the polygon's area centroid by default.

    Returns
    -------
    Boundary
        Oriented as in ``docs/conventions.md``; when the input ran the other way it is
        reversed (keeping its first point first) and ``orientation_reversed`` is True.
        ``area`` is the polygon's area (px^2).

    Raises
    ------
    InvalidBoundaryError
        Not an (m, 2) array of numbers, a value not finite, fewer than 3 distinct points,
        zero area, coordinates beyond ``MAX_COORDINATE``, or a boundary that crosses or
        touches itself (found by a sweep along the most selective axis, or a uniform grid,
        with exact orientation tests: a few tens of ms for 100 000 points).
    InvalidParameterError
        ``center_of_mass`` is not two finite numbers.
    """
    override = _center_override(center_of_mass)
    try:
        raw = np.asarray(points)
    except (TypeError, ValueError) as exc:  # ragged nested sequences
        raise InvalidBoundaryError(
            "points must be an (m, 2) array of numbers (x, y) in px"
        ) from exc
    if raw.dtype == object:
        try:
            raw = raw.astype(np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidBoundaryError(
                "points must be an (m, 2) array of numbers (x, y) in px"
            ) from exc
    if raw.dtype.kind not in "iuf":
        raise InvalidBoundaryError(
            f"points must be an (m, 2) array of real numbers (x, y) in px, got {raw.dtype}"
        )
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise InvalidBoundaryError(
            f"points must be an (m, 2) array of (x, y) in px, got shape {raw.shape}"
        )
    p = np.asarray(raw, dtype=np.float64)
    finite = np.isfinite(p).all(axis=1)
    if not finite.all():
        bad = int(np.argmin(finite))
        raise InvalidBoundaryError(f"point {bad} is not finite: {p[bad].tolist()}")
    if np.abs(p).max(initial=0.0) > MAX_COORDINATE:
        raise InvalidBoundaryError(
            f"coordinates must lie within +-{MAX_COORDINATE:g} px (beyond, float64 no longer "
            "resolves a pixel finely enough)"
        )
    if p.shape[0] > 1:
        p = p[np.r_[True, np.any(p[1:] != p[:-1], axis=1)]]
        if p.shape[0] > 1 and np.all(p[-1] == p[0]):  # an explicit closing point
            p = p[:-1]
    if p.shape[0] < MIN_VERTICES:
        raise InvalidBoundaryError(
            f"a boundary needs at least {MIN_VERTICES} distinct points, got {p.shape[0]} "
            "(after dropping consecutive repeats)"
        )
    area = _signed_area(p)
    extent = float(np.max(p.max(axis=0) - p.min(axis=0)))
    if not abs(area) > 1e-12 * extent * extent:
        raise InvalidBoundaryError(
            "the boundary encloses no area (its points are collinear, or its loops cancel)"
        )
    reversed_ = area < 0
    if reversed_:
        p = roll(p[::-1], 1)
        area = -area
    crossing = _first_crossing(p)
    if crossing is not None:
        i, j = crossing
        m = p.shape[0]
        raise InvalidBoundaryError(
            f"the boundary crosses or touches itself: edge {i} ({p[i].tolist()} -> "
            f"{p[(i + 1) % m].tolist()}) meets edge {j} ({p[j].tolist()} -> "
            f"{p[(j + 1) % m].tolist()})"
        )
    com = override if override is not None else _centroid(p)
    return Boundary(
        points=np.ascontiguousarray(p),
        center_of_mass=np.array(com, dtype=np.float64),
        area=float(area),
        orientation_reversed=bool(reversed_),
        image_shape=None,
    )


def _centroid(p: FloatArray) -> FloatArray:
    """Area centroid of a simple polygon (px)."""
    origin = p.mean(axis=0)
    q = p - origin
    x, y = q[:, 0], q[:, 1]
    xn, yn = roll(x, -1), roll(y, -1)
    cross = x * yn - xn * y
    a6 = 3.0 * float(cross.sum())
    offset = np.array([np.dot(x + xn, cross), np.dot(y + yn, cross)]) / a6
    return np.asarray(origin + offset, dtype=np.float64)


# --------------------------------------------------------------------------- crossings


def _first_crossing(p: FloatArray) -> tuple[int, int] | None:
    """Two edges of the closed polygon ``p`` that meet, other than at a shared vertex.

    Edge ``k`` joins ``p[k]`` and ``p[k + 1]``. Adjacent edges meet beyond their shared
    vertex only when they fold back on each other. Other pairs meet only if their
    extents overlap along every axis: a sweep tests the pairs overlapping along the most
    selective of a few axes (x, y; then across the dominant edge direction, and the angle
    about the vertices' mean); when none is selective (long edges packed side by side in
    every direction, e.g. a tight spiral), a uniform grid, refined where it is crowded,
    separates them instead. Every candidate pair is decided with exact orientations.
    """
    m = p.shape[0]
    a, b = p, roll(p, -1)
    # Adjacent edges k, k+1: collinear and pointing back (a spike of zero width).
    fold = _orient_sign(a, b, roll(b, -1)) == 0
    fold &= np.einsum("ij,ij->i", b - a, roll(b - a, -1)) < 0
    if fold.any():
        k = int(np.argmax(fold))
        return k, (k + 1) % m
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    edges = np.arange(m, dtype=np.intp)
    budget = _SWEEP_PAIRS_PER_EDGE * m
    plans = [_Sweep(lo[:, 0], hi[:, 0], edges), _Sweep(lo[:, 1], hi[:, 1], edges)]
    if min(plan.pairs for plan in plans) > budget:
        plans += [_Sweep(*_across_intervals(a, b)), _Sweep(*_angle_intervals(a, b))]
    plan = min(plans, key=lambda x: x.pairs)
    if plan.pairs <= budget:
        return plan.run(a, b, m)
    origin = lo.min(axis=0)
    span = float(np.max(hi.max(axis=0) - origin))
    mean_length = float(np.hypot(*(b - a).T).mean())
    cell = max(mean_length, span / _MAX_CELLS_PER_AXIS)
    return _grid_crossing(a, b, edges, m, origin, span, cell, 0)


class _Sweep:
    """Sweep and prune along one axis: the pairs of edges whose intervals overlap.

    ``lo``, ``hi`` are conservative extents of the edges ``edge`` on the axis (an edge may
    appear twice, e.g. an angular interval across the branch cut).
    """

    def __init__(self, lo: FloatArray, hi: FloatArray, edge: IntArray) -> None:
        self.order = np.argsort(lo, kind="stable")
        self.edge = edge[self.order]
        ends = np.searchsorted(lo[self.order], hi[self.order], side="right")
        self.later = ends - np.arange(lo.size) - 1
        self.pairs = int(self.later.sum())

    def run(self, a: FloatArray, b: FloatArray, m: int) -> tuple[int, int] | None:
        later = self.later
        bounds = np.cumsum(later)
        n = later.size
        start = 0
        while start < n:
            # Blocks of about _BLOCK_PAIRS pairs keep the work arrays small.
            want = bounds[start] - later[start] + _BLOCK_PAIRS
            stop = min(max(int(np.searchsorted(bounds, want)), start + 1), n)
            count = later[start:stop]
            first = np.repeat(np.arange(start, stop), count)
            offset = np.arange(first.size) - np.repeat(np.cumsum(count) - count, count)
            found = _meeting_pair(a, b, self.edge[first], self.edge[first + 1 + offset], m)
            if found is not None:
                return found
            start = stop
        return None


def _across_intervals(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, IntArray]:
    """Extents across the dominant edge direction (selective for a comb at any angle)."""
    d = b - a
    # Doubled angles make opposite edge directions agree: the length-weighted mean
    # orientation of the edges.
    c2 = float(np.sum(d[:, 0] ** 2 - d[:, 1] ** 2))
    s2 = float(np.sum(2.0 * d[:, 0] * d[:, 1]))
    theta = 0.5 * math.atan2(s2, c2)
    u = np.array([-math.sin(theta), math.cos(theta)])
    pa, pb = a @ u, b @ u
    # Projections are rounded: widen by a bound on their error.
    pad = 1e-13 * (float(np.abs(a).max()) + 1e-300)
    return np.minimum(pa, pb) - pad, np.maximum(pa, pb) + pad, np.arange(a.shape[0])


def _angle_intervals(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, IntArray]:
    """Arcs of directions, seen from the vertices' mean ``c``, that the edges cover.

    Seen from a point off a segment the direction turns monotonically, by less than pi,
    along it: the arc between its end directions covers it. Selective for star-like
    boundaries with long radial edges. Edges passing close to ``c`` (where directions
    are ill-conditioned) get the whole circle; arcs across the branch cut appear twice.
    """
    m = a.shape[0]
    c = a.mean(axis=0)
    ra, rb = a - c, b - c
    ta, tb = np.arctan2(ra[:, 1], ra[:, 0]), np.arctan2(rb[:, 1], rb[:, 0])
    turn = np.remainder(tb - ta + math.pi, 2 * math.pi) - math.pi
    pad = 1e-9
    lo = ta + np.minimum(turn, 0.0) - pad
    hi = ta + np.maximum(turn, 0.0) + pad
    d = rb - ra
    length2 = np.einsum("ij,ij->i", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(-np.einsum("ij,ij->i", ra, d) / length2, 0.0, 1.0)
    near = ra + np.nan_to_num(t)[:, None] * d
    scale = float(np.abs(np.vstack((ra, rb))).max()) + 1e-300
    whole = np.hypot(near[:, 0], near[:, 1]) <= 1e-6 * scale
    whole |= np.abs(turn) >= math.pi - 1e-6
    lo[whole], hi[whole] = -4.0, 4.0
    edge = np.arange(m, dtype=np.intp)
    below, above = lo < -math.pi, hi > math.pi
    lo_all = np.concatenate((lo, lo[below] + 2 * math.pi, lo[above] - 2 * math.pi))
    hi_all = np.concatenate((hi, hi[below] + 2 * math.pi, hi[above] - 2 * math.pi))
    edge_all = np.concatenate((edge, edge[below], edge[above]))
    return lo_all, hi_all, edge_all


def _grid_crossing(
    a: FloatArray,
    b: FloatArray,
    ids: IntArray,
    m: int,
    lo: FloatArray,
    span: float,
    cell: float,
    depth: int,
) -> tuple[int, int] | None:
    """A meeting pair among edges ``ids``, searched inside the square box at ``lo``.

    Two edges that meet share a point, and that point lies in a cell both of them cover:
    each edge (clipped to the box) is cut into pieces no longer than half a cell, and
    each piece, its box padded against rounding, covers at most 2 x 2 cells.
    """
    if depth > _MAX_DEPTH or not (cell > 0 and span / cell < 1e7):
        return _brute_crossing(a, b, ids, m)
    pad = 1e-9 * cell
    ea, eb, keep = _clip(a[ids], b[ids], lo - pad, lo + span + pad)
    ids, ea, eb = ids[keep], ea[keep], eb[keep]
    if ids.size < 2:
        return None
    n_cells = max(1, math.ceil(span / cell))
    pieces = np.maximum(np.ceil(np.hypot(*(eb - ea).T) / (0.5 * cell)).astype(np.intp), 1)
    owner = np.repeat(np.arange(ids.size, dtype=np.intp), pieces)
    step = np.arange(owner.size) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    count = pieces[owner].astype(np.float64)
    d = (eb - ea)[owner]
    s0 = ea[owner] + (step / count)[:, None] * d
    s1 = ea[owner] + ((step + 1) / count)[:, None] * d
    c0 = np.clip(np.floor((np.minimum(s0, s1) - pad - lo) / cell), 0, n_cells - 1)
    c1 = np.clip(np.floor((np.maximum(s0, s1) + pad - lo) / cell), 0, n_cells - 1)
    c0, c1 = c0.astype(np.int64), c1.astype(np.int64)
    keys = [
        np.minimum(c0[:, 1] + dy, c1[:, 1]) * n_cells + np.minimum(c0[:, 0] + dx, c1[:, 0])
        for dx in (0, 1)
        for dy in (0, 1)
    ]
    coded = np.sort(np.concatenate(keys) * ids.size + np.tile(owner, 4))
    coded = coded[np.r_[True, coded[1:] != coded[:-1]]]
    key, local = coded // ids.size, coded % ids.size
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    sizes = np.diff(np.r_[starts, key.size])
    crowded = sizes > _CELL_LIMIT

    # Cells holding a few edges: all their pairs at once.
    member = ~np.repeat(crowded, sizes)
    group_size = np.repeat(sizes, sizes)[member]
    position = (np.arange(key.size) - np.repeat(starts, sizes))[member]
    rows = np.flatnonzero(member)
    later = group_size - 1 - position
    first = np.repeat(rows, later)
    second = first + 1 + (np.arange(first.size) - np.repeat(np.cumsum(later) - later, later))
    found = _meeting_pair(a, b, ids[local[first]], ids[local[second]], m)
    if found is not None:
        return found

    for g in np.flatnonzero(crowded):
        k = int(key[starts[g]])
        q = math.ceil(math.sqrt(int(sizes[g])))
        corner = lo + cell * np.array([k % n_cells, k // n_cells], dtype=np.float64)
        sub = ids[local[starts[g] : starts[g] + sizes[g]]]
        found = _grid_crossing(a, b, sub, m, corner, cell, cell / q, depth + 1)
        if found is not None:
            return found
    return None


def _clip(
    a: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Segments ``a -> b`` clipped to the box ``[lo, hi]`` (Liang-Barsky), and which meet it."""
    d = b - a
    t0 = np.zeros(a.shape[0])
    t1 = np.ones(a.shape[0])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for axis in (0, 1):
            ta = (lo[axis] - a[:, axis]) / d[:, axis]
            tb = (hi[axis] - a[:, axis]) / d[:, axis]
            flat = d[:, axis] == 0
            inside = (a[:, axis] >= lo[axis]) & (a[:, axis] <= hi[axis])
            t_enter = np.where(flat, np.where(inside, 0.0, 2.0), np.minimum(ta, tb))
            t_leave = np.where(flat, np.where(inside, 1.0, -1.0), np.maximum(ta, tb))
            t0 = np.maximum(t0, t_enter)
            t1 = np.minimum(t1, t_leave)
    keep = t0 <= t1
    return a + t0[:, None] * d, a + t1[:, None] * d, keep


def _brute_crossing(a: FloatArray, b: FloatArray, ids: IntArray, m: int) -> tuple[int, int] | None:
    """Every pair of ``ids``, in blocks: the last resort of a cell that will not thin out."""
    for start in range(0, ids.size, 256):
        block = ids[start : start + 256]
        i = np.repeat(block, ids.size)
        j = np.tile(ids, block.size)
        keep = i < j
        found = _meeting_pair(a, b, i[keep], j[keep], m)
        if found is not None:
            return found
    return None


def _meeting_pair(
    a: FloatArray, b: FloatArray, i: IntArray, j: IntArray, m: int
) -> tuple[int, int] | None:
    """The first pair ``(i, j)`` of non-adjacent edges that meet (cross or touch), if any."""
    i, j = np.minimum(i, j), np.maximum(i, j)
    keep = (j - i > 1) & ~((i == 0) & (j == m - 1))
    i, j = i[keep], j[keep]
    if i.size == 0:
        return None
    p1, p2, q1, q2 = a[i], b[i], a[j], b[j]
    # Bounding boxes first: exact, and they discard most pairs of a cell.
    overlap = np.all(
        np.maximum(np.minimum(p1, p2), np.minimum(q1, q2))
        <= np.minimum(np.maximum(p1, p2), np.maximum(q1, q2)),
        axis=1,
    )
    if not overlap.any():
        return None
    i, j = i[overlap], j[overlap]
    p1, p2, q1, q2 = p1[overlap], p2[overlap], q1[overlap], q2[overlap]
    # With the boxes overlapping this also catches touching and collinear overlap.
    meet = (_orient_sign(p1, p2, q1) * _orient_sign(p1, p2, q2) <= 0) & (
        _orient_sign(q1, q2, p1) * _orient_sign(q1, q2, p2) <= 0
    )
    if not meet.any():
        return None
    i, j = i[meet], j[meet]
    k = int(np.lexsort((j, i))[0])
    return int(i[k]), int(j[k])


def _orient_sign(p: FloatArray, q: FloatArray, r: FloatArray) -> NDArray[np.int8]:
    """Exact sign of the cross product ``(q - p) x (r - p)`` for stacks of points.

    A floating-point filter (Shewchuk's bound) decides almost every case; the rest are
    recomputed in rational arithmetic.
    """
    ux, uy = q[:, 0] - p[:, 0], q[:, 1] - p[:, 1]
    vx, vy = r[:, 0] - p[:, 0], r[:, 1] - p[:, 1]
    left, right = ux * vy, uy * vx
    det = left - right
    sign = np.sign(det).astype(np.int8)
    unsure = np.abs(det) <= _ORIENT_REL_ERROR * (np.abs(left) + np.abs(right))
    unsure &= (left != 0) | (right != 0)
    # Differences so small that their products may underflow: the bound fails there.
    for diff in (ux, uy, vx, vy):
        unsure |= (diff != 0) & (np.abs(diff) < 1e-140)
    if unsure.any():
        # Integers below 2^25 (pixel coordinates): differences and products are exact,
        # so the float value is already the exact one.
        coords = np.concatenate((p[unsure], q[unsure], r[unsure]), axis=1)
        exact_ints = np.all((coords == np.floor(coords)) & (np.abs(coords) < 2.0**25), axis=1)
        unsure[np.flatnonzero(unsure)[exact_ints]] = False
    for k in np.flatnonzero(unsure):
        px, py = Fraction(float(p[k, 0])), Fraction(float(p[k, 1]))
        exact = (Fraction(float(q[k, 0])) - px) * (Fraction(float(r[k, 1])) - py) - (
            Fraction(float(q[k, 1])) - py
        ) * (Fraction(float(r[k, 0])) - px)
        sign[k] = (exact > 0) - (exact < 0)
    return sign
