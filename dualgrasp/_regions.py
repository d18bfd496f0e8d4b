"""Stage 6: independent contact regions of the chosen grasp (after quality).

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
take one more point). Two things only save work, and leave every answer as the check of
every triple gives it: long regions are checked against even subsets first
(:func:`_valid_points`), and each face's triples are bounded a run of consecutive points
at a time (:func:`_face_distance`): a run's wrenches lie close together, and a plane
through three points turns by a bounded angle as they move, so the runs whose every
triple is far above the floor are set aside without their points. The work then grows
with the triples near the floor, not with the product of the regions' lengths. A region
takes only points whose tangent fit passed (no corner), off the frame, outside the
keep-out zones and within the hand's constraints of every point of the other regions
(finger spacing, reach), and never a point of another region.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._closure import ROUNDING_EPSILON, cross3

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
# The runs of consecutive points the branch and bound of :func:`_face_distance` cuts each
# chain into, coarsest first: each holds _SPLIT of the next. Only how much work the exact
# answer takes depends on them.
_SPLIT = 8
_SIZES = (64, 8, 1)
# Triples (new points times pairs) below which a face is evaluated whole.
_DIRECT = 32768
# Added to the floor when triples are set aside by a bound rather than evaluated: the
# bound's float evaluation is good to a few units of 2^-53 of the wrenches' size (about
# 1); this covers it many times over, and a pair kept for nothing costs only time.
_BOUND_SLACK = 1e-9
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


class _Chunks(NamedTuple):
    """A chain of wrenches cut into runs of ``size`` consecutive points: each run's
    centre (its mean) and radius (its farthest point's distance from the centre)."""

    centre: FloatArray  # (k, 3)
    radius: FloatArray  # (k,)


class _Chain:
    """Wrenches of consecutive boundary points, and their runs at every size of
    :data:`_SIZES` (coarsest first; the last, single points), made when first asked."""

    def __init__(self, wrench: FloatArray) -> None:
        self.wrench = wrench
        self._runs: list[_Chunks] | None = None

    @property
    def runs(self) -> list[_Chunks]:
        if self._runs is None:
            w = self.wrench
            n = w.shape[0]
            runs = []
            for size in _SIZES[:-1]:
                starts = np.arange(0, n, size)
                centre = np.add.reduceat(w, starts, axis=0) / np.diff(np.append(starts, n))[:, None]
                gap = w - np.repeat(centre, size, axis=0)[:n]
                far = np.maximum.reduceat(np.einsum("ij,ij->i", gap, gap), starts)
                runs.append(_Chunks(centre, np.sqrt(far)))
            runs.append(_Chunks(w, np.zeros(n)))
            self._runs = runs
        return self._runs


def _norm(x: FloatArray) -> FloatArray:
    return np.asarray(np.sqrt(np.einsum("ij,ij->i", x, x)))


def _lower_bound(
    a: FloatArray,
    b: FloatArray,
    c: FloatArray,
    ea: FloatArray,
    eb: FloatArray,
    ec: FloatArray,
    sign: float,
) -> FloatArray:
    """Per row: a lower bound of the signed face distance ``sign det(a', b', c') / |N'|``
    over every ``a'``, ``b'``, ``c'`` within ``ea``, ``eb``, ``ec`` of ``a``, ``b``, ``c``
    (``-inf`` where none is known); with zero radii, the distance itself.

    The plane through a line ``L`` and a point ``z`` turns about ``L`` as ``z`` moves:
    by at most ``|dz| / r`` radians while ``z`` stays ``r`` or more from ``L``, and its
    distance from the origin changes by at most the origin's distance from ``L`` times
    that. The three points move in turn, each about the line through the other two:
    ``a`` about ``bc``, ``b`` about ``a'c``, ``c`` about ``a'b'``. A line through a fixed
    point ``p`` and a point moved by ``eps`` at distance ``s`` from ``p`` turns by at
    most ``arcsin(eps / s) <= eps / (s - eps)`` radians, which moves its distance from a
    point ``t`` from ``p`` by at most ``t`` times that: so each moving point's distance
    from its line (``|N|`` over the opposite side, less its own move) and the origin's
    (``|x x y| / |x - y|`` for the line ``xy``) are bounded from the centres' triangle,
    ``a'c`` turned about ``c``, ``a'b'`` about ``b`` and then about ``a'``.
    """
    bc, ac, ab = b - c, a - c, a - b
    n = _norm(cross3(b - a, c - a))
    det = sign * np.einsum("ij,ij->i", a, cross3(b, c))
    lbc, lac, lab = _norm(bc), _norm(ac), _norm(ab)
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.where((det > 0) & (n > 0), det / n, -np.inf)
        if not (ea.any() or eb.any() or ec.any()):
            return dist
        r1 = n / lbc - ea
        r2 = n / lac - lbc * ea / (lac - ea) - eb
        s3 = lab - ea - eb
        r3 = n / lab - lbc * ea / (lab - ea) - (lac + ea) * eb / s3 - ec
        turn_c = ea / (lac - ea)  # a'c against ac, about c
        turn_b = ea / (lab - ea)  # a'b against ab, about b
        rho2 = _norm(cross3(a, c)) / lac + _norm(c) * turn_c
        rho3 = _norm(cross3(a, b)) / lab + _norm(b) * turn_b + (_norm(a) + ea) * eb / s3
        drop = _norm(cross3(b, c)) / lbc * ea / r1
        drop += rho2 * eb / r2
        drop += rho3 * ec / r3
        ok = (r1 > 0) & (r2 > 0) & (r3 > 0) & (lac > ea) & (s3 > 0)
        return np.where(ok, dist - drop, -np.inf)


def _exact_into(
    out: FloatArray,
    new: FloatArray,
    b: FloatArray,
    c: FloatArray,
    sign: float,
    ia: NDArray[np.intp],
    ib: NDArray[np.intp],
    ic: NDArray[np.intp],
) -> None:
    """Lower ``out`` to every exact face distance of the runs ``(ia, ib, ic)`` of the
    finest size (:data:`_SPLIT` points each): per run of new points, the pairs of every
    kept run pair, then :func:`_distances`."""
    step = np.arange(_SPLIT)
    for run in np.unique(ia):
        at = ia == run
        # The kept (b run, c run) pairs of this run, as point pairs.
        pb = ((ib[at] * _SPLIT)[:, None, None] + step[None, :, None]).repeat(_SPLIT, axis=2)
        pc = ((ic[at] * _SPLIT)[:, None, None] + step[None, None, :]).repeat(_SPLIT, axis=1)
        pb, pc = pb.ravel(), pc.ravel()
        inside = (pb < b.shape[0]) & (pc < c.shape[0])
        points = new[run * _SPLIT : (run + 1) * _SPLIT]
        pairs = _pairs(b[pb[inside]], c[pc[inside]], sign)
        np.minimum(
            out[run * _SPLIT : (run + 1) * _SPLIT],
            _distances(points, pairs).min(axis=1, initial=np.inf),
            out=out[run * _SPLIT : (run + 1) * _SPLIT],
        )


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

    def subset(self, keep: NDArray[np.bool_]) -> _Pairs:
        """The pairs where ``keep`` is True."""
        return _Pairs(self.v[keep], self.ev[keep], self.e[keep], self.vv[keep], self.ee[keep])


def _pairs(b: FloatArray, c: FloatArray, sign: float | FloatArray) -> _Pairs:
    """The pairs ``(b[i], c[i])`` of a face of that ``sign`` (or of each pair's)."""
    v = cross3(b, c)
    e = b - c
    # e x v of the unsigned v: the normal's length does not depend on the face's sign.
    return _Pairs(
        np.asarray(sign)[..., None] * v,
        cross3(e, v),
        e,
        np.einsum("ij,ij->i", v, v),
        np.einsum("ij,ij->i", e, e),
    )


def _distances(new: FloatArray, pairs: _Pairs) -> FloatArray:
    """Every signed face distance ``(len(new), P)`` (``-inf`` for a wrong sign, or flat)."""
    det = new @ pairs.v.T  # (d, P), the sign folded in
    ae = new @ pairs.e.T
    n2 = 2.0 * (new @ pairs.ev.T)
    n2 += pairs.vv
    n2 += np.einsum("ij,ij->i", new, new)[:, None] * pairs.ee
    n2 -= ae * ae
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((det > 0) & (n2 > 0), det / np.sqrt(n2), -np.inf)


def _pruned_into(out: FloatArray, new: FloatArray, pairs: _Pairs, at_least: float) -> None:
    """Lower ``out`` to every face distance of ``new`` with ``pairs`` below ``at_least``
    (:func:`_face_distance`'s contract), the new points :data:`_SPLIT` at a time: a pair
    whose bound (:func:`_lower_bound` with the pair's own points fixed, from the run's
    centre by its radius) reaches ``at_least`` is set aside for the whole run."""
    root_vv, root_ee = np.sqrt(pairs.vv), np.sqrt(pairs.ee)
    for start in range(0, new.shape[0], _SPLIT):
        run = new[start : start + _SPLIT]
        centre = run.mean(axis=0)
        gap = run - centre
        eps = float(np.sqrt(np.max(np.einsum("ij,ij->i", gap, gap))))
        # As _distances for one point, and the first of _lower_bound's three turns: the
        # plane about the pair's line, |v| / |e| from the origin, the centre |N| / |e|.
        n2 = pairs.vv + 2.0 * (pairs.ev @ centre) + float(centre @ centre) * pairs.ee
        n2 -= np.square(pairs.e @ centre)
        with np.errstate(invalid="ignore", divide="ignore"):
            n = np.sqrt(n2)
            room = n - eps * root_ee
            low = (pairs.v @ centre) / n - root_vv * eps / room
        needed = ~((room > 0) & (low >= at_least + _BOUND_SLACK))
        if needed.any():
            np.minimum(
                out[start : start + _SPLIT],
                _distances(run, pairs.subset(needed)).min(axis=1),
                out=out[start : start + _SPLIT],
            )


def _is_small(d: int, b: _Chain, c: _Chain) -> bool:
    """Whether a face of ``d`` new points and the regions ``b``, ``c`` is evaluated whole."""
    return bool(d * b.wrench.shape[0] * c.wrench.shape[0] <= _DIRECT)


def _face_distance(
    new: _Chain, faces: list[tuple[_Chain, _Chain, float]], at_least: float
) -> FloatArray:
    """Per point of ``new``: its smallest signed face distance over every pair of every
    face ``(b's, c's, sign)`` (``-inf`` when a triple has the wrong sign of its
    determinant, or is flat), exact where it is below ``at_least``; where it is not, some
    value at least ``at_least``.

    Branch and bound: the three chains (the new points, the face's two regions) are cut
    into runs of consecutive points (:data:`_SIZES`), whose wrenches lie close together.
    A triple of runs whose lower bound (:func:`_lower_bound`) reaches ``at_least`` holds
    no triple below it and is set aside; the others are cut into their smaller runs, down
    to single points, whose distances are exact. Most triples are far above the floor:
    the work goes to those near it. Small products are evaluated whole (below
    :data:`_DIRECT` triples the bounds cost more than they save).
    """
    out = np.full(new.wrench.shape[0], np.inf)
    last = len(_SIZES) - 1
    small = [(b.wrench, c.wrench, sign) for b, c, sign in faces if _is_small(out.size, b, c)]
    if small:
        # Every pair of the small faces at once (few calls: their cost is the calls').
        bb = np.concatenate([np.repeat(b, c.shape[0], axis=0) for b, c, _ in small])
        cc = np.concatenate([np.tile(c, (b.shape[0], 1)) for b, c, _ in small])
        signs = np.concatenate([np.full(b.shape[0] * c.shape[0], s) for b, c, s in small])
        _pruned_into(out, new.wrench, _pairs(bb, cc, signs), at_least)
    for b_chain, c_chain, sign in faces:
        if _is_small(out.size, b_chain, c_chain):
            continue
        b, c = b_chain.wrench, c_chain.wrench
        a_runs, b_runs, c_runs = new.runs, b_chain.runs, c_chain.runs
        ia, ib, ic = (
            g.ravel()
            for g in np.meshgrid(
                np.arange(a_runs[0].radius.size),
                np.arange(b_runs[0].radius.size),
                np.arange(c_runs[0].radius.size),
                indexing="ij",
            )
        )
        for level in range(last + 1):
            (ca, ra), (cb, rb), (cc, rc) = a_runs[level], b_runs[level], c_runs[level]
            if level == last:
                # Single points: every pair of the kept runs, a chunk of new points at a
                # time (the pairs' products once, then three matrix products).
                _exact_into(out, new.wrench, b, c, sign, ia, ib, ic)
                break
            low = _lower_bound(ca[ia], cb[ib], cc[ic], ra[ia], rb[ib], rc[ic], sign)
            keep = ~(low >= at_least + _BOUND_SLACK)
            ia, ib, ic = ia[keep], ib[keep], ic[keep]
            if level == last - 1:
                continue  # the runs of the finest size, in points below
            # Each run's smaller runs (a run of `size` holds `_SPLIT` of the next size).
            step = np.arange(_SPLIT)
            sizes = (a_runs[level + 1], b_runs[level + 1], c_runs[level + 1])
            ia, ib, ic = (
                g.ravel()
                for g in np.broadcast_arrays(
                    (ia * _SPLIT)[:, None, None, None] + step[None, :, None, None],
                    (ib * _SPLIT)[:, None, None, None] + step[None, None, :, None],
                    (ic * _SPLIT)[:, None, None, None] + step[None, None, None, :],
                )
            )
            inside = (
                (ia < sizes[0].radius.size)
                & (ib < sizes[1].radius.size)
                & (ic < sizes[2].radius.size)
            )
            ia, ib, ic = ia[inside], ib[inside], ic[inside]
    return out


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
        self._levels: list[tuple[_Chain, float, bool]] | None = None

    def level(self, k: int) -> tuple[_Chain, float, bool]:
        """Level ``k``: its wrenches, how far the others lie from their hull, and whether
        that is every wrench (the last level always is)."""
        if self._levels is None:
            levels = []
            n = self.wrench.shape[0]
            whole = _Chain(self.wrench)
            for pieces in _PIECES:
                if n <= max(pieces + 1, _COARSE_FROM):
                    levels.append((whole, 0.0, True))
                    continue
                keep, worst = _subsample(self.wrench, pieces)
                levels.append((_Chain(self.wrench[keep]), worst, False))
            levels.append((whole, 0.0, True))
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
        dist = _face_distance(_Chain(new_w[todo]), sets, floor + delta)
        last = k == levels or every
        sure = dist >= floor + delta
        if not last and sure.any():
            # A certificate needs every tuple of the subsets, the new point's, to reach
            # floor + delta: the face opposite the new point too (its three regions only).
            j0, j1, j2 = _FACES[finger]
            (b0, _, _), (b1, _, _), (b2, _, _) = (regions[j].level(k) for j in (j0, j1, j2))
            opposite_face = [(b1, b2, float(signs[finger]))]
            opposite = float(_face_distance(b0, opposite_face, floor + delta).min())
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
        Boundary indices of the grasp's contacts, which must be in force closure (a
        grasp's: not checked here; about contacts that are not, the regions are grown
        all the same and may hold tuples below ``floor``).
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
            here = points[idx]
            low, high = here.min(axis=0), here.max(axis=0)
            for j in range(4):
                if j == finger:
                    continue
                # A region whose bounding box is neither nearer the new points' box than
                # the spacing nor farther than the reach (box corners) passes them all.
                there = points[members[j]]
                near = np.maximum(
                    0.0, np.maximum(there.min(axis=0) - high, low - there.max(axis=0))
                )
                far = np.maximum(np.abs(there.max(axis=0) - low), np.abs(high - there.min(axis=0)))
                if near @ near >= min2 and far @ far <= span2:
                    continue
                gap = here[:, None, :] - there[None, :, :]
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
                    ahead = (ends[finger][side] + direction * np.arange(1, want + 1)) % m
                    # Cut at the first point a region owns: it is refused anyway. So a
                    # batch stays in the free gap next to its end, and the two ends of a
                    # region, with the three other regions between their gaps, never
                    # meet (an uncut batch could run on through the other regions round
                    # a short boundary to the other end's points, and closing that end
                    # at the meeting cut a region short over free points).
                    held = np.flatnonzero(owner[ahead] != -1)
                    if held.size:
                        if held[0] == 0:
                            open_[finger][side] = False  # for good: regions only grow
                            continue
                        ahead = ahead[: int(held[0])]
                    tries.append((side, ahead))
            if not tries:
                continue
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
                    # The point after the taken ones is refused (or owned): for good,
                    # since the regions only grow.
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
