"""The baseline of ``bench.bench_cell``: :mod:`dualgrasp._regions` as it was before its
branch and bound (every triple of a face evaluated against each new point), kept
verbatim so that the benchmark times both in the same process and checks that they
return the same regions. Not used by the library.

Stage 6: independent contact regions of the chosen grasp (after quality).

A hand places fingers only so precisely. Following Nguyen (1988), Cornellà and Suárez
(2005) and Roa and Suárez (2009), each contact of the chosen grasp gets a maximal
stretch of boundary about it such that *any* four points, one in each stretch, are in
force closure with Ferrari-Canny epsilon at least the floor (``min_quality``).

Exact test of a set of regions. For four wrenches ``w_0..w_3`` the null combination has
``lambda_l = (-1)^l det(the three others)`` (``dualgrasp._closure``): each ``lambda_l``
depends on the three regions other than ``l`` only, and a tuple is in force closure when
the four share one sign. Changing one finger's point keeps the face opposite it, so over
a product of regions that common sign cannot change: every tuple is in force closure
exactly when, for each face ``l``, every triple of its three regions has the seed's sign
of ``lambda_l``. A tuple's epsilon is then its nearest face's distance from the origin,
``|det(a, b, c)| / |(b - a) x (c - a)|``, a function of that face's triple alone, so the
smallest epsilon over every tuple is the smallest face distance over every triple of
every face: ``sum`` of three-region products, not the four-region product of the tuples.

Growth. The regions start at the four contacts; in rounds, both ends of each region in
turn look at the next points along the boundary (4, then twice as many each round, at
most 64) and take those before the first one refused, checking only the triples that
hold a new point (each new point is judged alone: points of one region are never in a
triple together). An end stops for good at a refused point: regions only grow, so a
point refused once is refused for ever, and the final regions are maximal (no end can
take one more point). Long regions are checked against even subsets first
(:func:`_valid_points`), which only saves work. A region
takes only points whose tangent fit passed (no corner), off the frame, outside the
keep-out zones and within the hand's constraints of every point of the other regions
(finger spacing, reach), and never a point of another region.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dualgrasp._closure import ROUNDING_EPSILON, cross3

__all__ = ["RegionSpans", "independent_regions"]

FloatArray = NDArray[np.float64]

# A triple's face distance is accepted at the floor raised by this share: its float
# evaluation (a few units of 2^-53 of the wrenches' size) never passes a triple an exact
# evaluation would put below the floor.
_FLOOR_SAFETY = 1e-9
# Points one end tries to take in its first round, and at most in one round (doubling in
# between): small first steps keep the four regions' growth balanced (a region that took
# all it could first would leave the others little), larger ones cost fewer rounds.
_FIRST_STEP = 4
_MAX_STEP = 64
# The coarse checks' subsets: this many pieces of each region, for regions longer than
# _COARSE_FROM points (on shorter ones the checks against every point cost less than the
# coarse ones' extra passes, the face opposite the new point among them). Only how much
# work the exact answer takes depends on them. Measured under a load of 7-10 on 2 cores:
# the 600 px part of bench_cell (regions of about 40 points) 15-22 ms; the L plate of the
# tests (regions of 200-400 points on straight edges) 9 s with no coarse check, 48 ms
# with these (140-430 ms with _COARSE_FROM 24 or 64).
_PIECES: tuple[int, ...] = (12,)
_COARSE_FROM = 40
# The four faces, face l opposite finger l: its three fingers in order.
_FACES = tuple(tuple(j for j in range(4) if j != skip) for skip in range(4))


@dataclass(frozen=True, slots=True)
class RegionSpans:
    """The regions found: per contact, its first and last boundary index.

    Attributes
    ----------
    start, end : tuple of 4 int
        Boundary indices, along the direction of travel (``start > end`` through 0).
    points : tuple of 4 (n_i,) intp arrays
        Every boundary index of each region, from ``start`` to ``end``.
    """

    start: tuple[int, int, int, int]
    end: tuple[int, int, int, int]
    points: tuple[NDArray[np.intp], ...]


class _Pairs(NamedTuple):
    """What the face distance of a new point ``a`` needs of each pair ``(b, c)`` of a
    face's two other regions (in the face's order after the new point's slot, cyclically:
    ``det(x, y, z) = det(y, z, x)``): with ``v = b x c`` and ``e = b - c``,
    ``det(a, b, c) = a . v`` and the face normal ``N = (b - a) x (c - a) = v + a x e``, so
    ``|N|^2 = |v|^2 + 2 a . (e x v) + |a|^2 |e|^2 - (a . e)^2``: linear in ``a`` but for
    its square, three matrix products for every new point and pair at once.
    """

    v: FloatArray  # (P, 3), times the face's sign: a . v > 0 for the right orientation
    ev: FloatArray  # (P, 3) e x v
    e: FloatArray  # (P, 3)
    vv: FloatArray  # (P,)
    ee: FloatArray  # (P,)


def _pairs(faces: list[tuple[FloatArray, FloatArray, float]]) -> _Pairs:
    """The pairs of every face ``(b's, c's, sign)``, one after the other."""
    vs, evs, es = [], [], []
    for b, c, sign in faces:
        bb = np.broadcast_to(b[:, None, :], (b.shape[0], c.shape[0], 3)).reshape(-1, 3)
        cc = np.broadcast_to(c[None, :, :], (b.shape[0], c.shape[0], 3)).reshape(-1, 3)
        v = cross3(bb, cc)
        e = bb - cc
        vs.append(sign * v)
        evs.append(cross3(e, v))
        es.append(e)
    v, ev, e = np.concatenate(vs), np.concatenate(evs), np.concatenate(es)
    return _Pairs(v, ev, e, np.einsum("ij,ij->i", v, v), np.einsum("ij,ij->i", e, e))


def _face_distance(new: FloatArray, pairs: _Pairs) -> FloatArray:
    """Per point of ``new``: its smallest signed face distance over every pair (``-inf``
    when a triple has the wrong sign of its determinant, or is flat)."""
    det = new @ pairs.v.T  # (d, P), the sign folded in
    ae = new @ pairs.e.T
    n2 = 2.0 * (new @ pairs.ev.T)
    n2 += pairs.vv
    n2 += np.einsum("ij,ij->i", new, new)[:, None] * pairs.ee
    n2 -= ae * ae
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.where((det > 0) & (n2 > 0), det / np.sqrt(n2), -np.inf)
    return np.asarray(dist.min(axis=1))


def _subsample(w: FloatArray, pieces: int) -> tuple[NDArray[np.intp], float]:
    """Positions of about ``pieces + 1`` evenly spaced points of the chain ``w`` (its ends
    kept), and the largest distance of any point from the segment between the kept
    points about it: each point lies within that distance of the subset's convex hull."""
    n = w.shape[0]
    stride = -(-(n - 1) // pieces) if n > 1 else 1
    keep = np.unique(np.append(np.arange(0, n, stride), n - 1))
    if keep.size == n:
        return keep, 0.0
    seg = np.minimum(np.arange(n) // stride, keep.size - 2)
    a, b = w[keep[seg]], w[keep[seg + 1]]
    d, rel = b - a, w - a
    length2 = np.einsum("ij,ij->i", d, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(np.einsum("ij,ij->i", rel, d) / length2, 0.0, 1.0)
    t = np.where(length2 > 0, t, 0.0)
    gap = rel - t[:, None] * d
    return keep, float(np.sqrt(np.max(np.einsum("ij,ij->i", gap, gap))))


class _Reduced:
    """A region's wrenches, and coarser subsets of them for the first checks."""

    def __init__(self, wrench: FloatArray) -> None:
        self.wrench = wrench
        self._levels: list[tuple[FloatArray, float, bool]] | None = None

    def level(self, k: int) -> tuple[FloatArray, float, bool]:
        """Level ``k``: its wrenches, how far the others lie from their hull, and whether
        that is every wrench (the last level always is)."""
        if self._levels is None:
            levels = []
            n = self.wrench.shape[0]
            for pieces in _PIECES:
                if n <= max(pieces + 1, _COARSE_FROM):
                    levels.append((self.wrench, 0.0, True))
                    continue
                keep, worst = _subsample(self.wrench, pieces)
                levels.append((self.wrench[keep], worst, False))
            levels.append((self.wrench, 0.0, True))
            self._levels = levels
        return self._levels[k]


def _valid_points(
    new_w: FloatArray,
    regions: list[_Reduced],
    finger: int,
    signs: FloatArray,
    floor: float,
    levels: int = 0,
    side_of: NDArray[np.int_] | None = None,
) -> NDArray[np.bool_]:
    """Per new point of ``finger``'s region: whether every triple it forms with the other
    regions keeps its face's sign and the floor (points of one region are never in a
    triple together, so each point is judged alone).

    Coarse first, against subsets of the other regions whose dropped wrenches lie within
    ``delta`` of their hulls. A tuple's epsilon is ``min_u max_i u . w_i`` over unit
    ``u``, so over a product of regions the smallest epsilon is ``min_u max_i min_{w in
    W_i} u . w``: it depends on the regions' hulls only, and drops by at most ``delta``
    from the subsets to the regions. A point whose every tuple with the subsets (the faces
    through it, and the face opposite it) reaches ``floor + delta`` therefore holds against
    every point; one with a face below ``floor`` fails against the subset itself (a face
    depends on its three points only); only the rest is checked at the
    next, finer level, and the last level is every point. With ``side_of`` (the end each
    point would extend, the points in growth order), a point after its end's first
    failing one is not checked further: it cannot be taken.
    """
    faces = []
    for l, face in enumerate(_FACES):
        if finger in face:
            p = face.index(finger)
            # Rotate the face so that the new point comes first (cyclic: same det).
            faces.append((l, face[(p + 1) % 3], face[(p + 2) % 3]))
    ok = np.zeros(new_w.shape[0], dtype=bool)
    todo = np.arange(new_w.shape[0])
    for k in range(levels + 1):
        if todo.size == 0:
            break
        delta = 0.0
        every = True
        sets = []
        for l, j, jj in faces:
            (bj, dj, fj), (bk, dk, fk) = regions[j].level(k), regions[jj].level(k)
            delta = max(delta, dj, dk)
            every &= fj and fk
            sets.append((bj, bk, float(signs[l])))
        dist = _face_distance(new_w[todo], _pairs(sets))
        last = k == levels or every
        sure = dist >= floor + delta
        if not last and sure.any():
            # A certificate needs every tuple of the subsets, the new point's, to reach
            # floor + delta: the face opposite the new point too (its three regions only).
            j0, j1, j2 = _FACES[finger]
            (b0, _, _), (b1, _, _), (b2, _, _) = (regions[j].level(k) for j in (j0, j1, j2))
            opposite = float(_face_distance(b0, _pairs([(b1, b2, float(signs[finger]))])).min())
            if opposite < floor + delta:
                sure[:] = False
        ok[todo[sure]] = True
        if last:
            break
        keep = ~sure & (dist >= floor)
        if side_of is not None:
            # Failed here: every later point of its end is moot.
            alive = np.ones(new_w.shape[0], dtype=bool)
            alive[todo[dist < floor]] = False
            keep &= _before_first_fail(alive, side_of)[todo]
        todo = todo[keep]
    return ok


def _before_first_fail(ok: NDArray[np.bool_], side_of: NDArray[np.int_]) -> NDArray[np.bool_]:
    """Per point: whether no point before it of the same end (``side_of``, each end's
    points contiguous and in growth order) is False in ``ok``."""
    out = np.ones(ok.size, dtype=bool)
    for side in np.unique(side_of):
        at = np.flatnonzero(side_of == side)
        bad = np.flatnonzero(~ok[at])
        if bad.size:
            out[at[bad[0] + 1 :]] = False
    return out


def independent_regions(
    wrench: FloatArray,
    points: FloatArray,
    eligible: NDArray[np.bool_],
    contacts: NDArray[np.intp],
    floor: float,
    *,
    min_distance: float = 0.0,
    max_span: float | None = None,
) -> RegionSpans | None:
    """The maximal independent contact regions about four contacts.

    Parameters
    ----------
    wrench : (m, 3) float64 array
        ``(n_x, n_y, tau / rho)`` at every boundary point (``boundary_wrenches``).
    points : (m, 2) float64 array
        The boundary points (px or planning units), for the hand's constraints.
    eligible : (m,) bool array
        Points a finger may land on (tangent fit passed, off the frame, outside the
        keep-out zones).
    contacts : (4,) intp array
        Boundary indices of the grasp's contacts.
    floor : float
        Epsilon every tuple must reach (``min_quality``; never below
        ``ROUNDING_EPSILON``).
    min_distance : float
        Smallest distance between points of two regions (finger spacing).
    max_span : float, optional
        Largest distance between points of two regions (the hand's reach).

    Returns
    -------
    RegionSpans or None
        None when the four contacts themselves do not reach the floor.
    """
    w = np.asarray(wrench, dtype=np.float64)
    m = w.shape[0]
    c = [int(v) for v in np.asarray(contacts).reshape(4)]
    q = max(float(floor), ROUNDING_EPSILON) * (1.0 + _FLOOR_SAFETY)
    # The seed's sign of each det(face): every triple of that face must share it.
    signs = np.array(
        [np.sign(np.linalg.det(w[[c[j] for j in face]])) for face in _FACES], dtype=np.float64
    )
    if np.any(signs == 0) or len(set(c)) < 4:
        return None
    members = [np.array([v], dtype=np.intp) for v in c]
    regions = [_Reduced(w[mem]) for mem in members]
    levels = len(_PIECES)
    # The seed itself: fingers 0 and 1 between them are in all four faces.
    if not all(_valid_points(w[[c[f]]], regions, f, signs, q, levels)[0] for f in (0, 1)):
        return None
    owner = np.full(m, -1, dtype=np.intp)
    for finger, v in enumerate(c):
        owner[v] = finger
    min2 = min_distance * min_distance
    span2 = np.inf if max_span is None else max_span * max_span
    ends = [[v, v] for v in c]  # per region: its first index (backwards), its last
    step = [[_FIRST_STEP, _FIRST_STEP] for _ in range(4)]
    open_ = [[True, True] for _ in range(4)]

    def hard_ok(finger: int, idx: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Per point: free, eligible, and within the hand's constraints of the others."""
        ok = eligible[idx] & (owner[idx] == -1)
        if min2 > 0 or np.isfinite(span2):
            rest = np.concatenate([members[j] for j in range(4) if j != finger])
            gap = points[idx][:, None, :] - points[rest][None, :, :]
            d2 = np.einsum("kjd,kjd->kj", gap, gap)
            ok &= np.all((d2 >= min2) & (d2 <= span2), axis=1)
        return np.asarray(ok)

    while any(o for row in open_ for o in row):
        for finger in range(4):
            # Both ends of a region at once: its own points are never in a triple together.
            tries = []
            for side in (0, 1):
                if open_[finger][side]:
                    direction = -1 if side == 0 else 1
                    want = step[finger][side]
                    ahead = ends[finger][side] + direction * np.arange(1, want + 1)
                    tries.append((side, ahead % m))
            if not tries:
                continue
            if len(tries) == 2:
                # Two ends about to meet round the boundary: the forward one stops short.
                clash = np.isin(tries[1][1], tries[0][1])
                if clash.any():
                    tries[1] = (1, tries[1][1][: int(np.argmax(clash))])
            idx = np.concatenate([t[1] for t in tries])
            ok = hard_ok(finger, idx)
            # Only the points before each end's first refused one can be taken.
            side_of = np.concatenate([np.full(t[1].size, k) for k, t in enumerate(tries)])
            ok &= _before_first_fail(ok, side_of)
            live = np.flatnonzero(ok)
            if live.size:
                ok[live] = _valid_points(
                    w[idx[live]], regions, finger, signs, q, levels, side_of[live]
                )
            at = 0
            for side, want_idx in tries:
                part = ok[at : at + want_idx.size]
                at += want_idx.size
                bad = np.flatnonzero(~part)
                take = int(bad[0]) if bad.size else int(part.size)
                if take < step[finger][side]:
                    # The point after the taken ones is refused: for good, since the
                    # regions only grow (or the two ends met).
                    open_[finger][side] = False
                if take == 0:
                    continue
                got = want_idx[:take]
                members[finger] = (
                    np.concatenate((got[::-1], members[finger]))
                    if side == 0
                    else np.concatenate((members[finger], got))
                )
                owner[got] = finger
                regions[finger] = _Reduced(w[members[finger]])
                ends[finger][side] = int(got[-1])
                step[finger][side] = min(2 * step[finger][side], _MAX_STEP)
    return _spans(ends, members)


def _spans(ends: list[list[int]], members: list[NDArray[np.intp]]) -> RegionSpans:
    (a, b), (c, d), (e, f), (g, h) = ends
    return RegionSpans(start=(a, c, e, g), end=(b, d, f, h), points=tuple(members))
