"""Stage 4: the search for four grasping points (paper section 3.4 and its Appendix).

Force closure of four wrenches is decided exactly, from the signs of 3x3 determinants of
the stored wrench values, by :mod:`dualgrasp._closure` (paper 2.2: the Polygon and Cross
conditions, taken strictly); the Ferrari-Canny measure comes from there too.

The search returns what the Appendix returns: the first prefix of the ``d`` order that
holds a group, and in it the group with the new point whose other three positions are
lexicographically smallest. It gets there without the Appendix's O(k^4) scan:

1. A prefix whose wrenches all lie in one open half-space ``u . w > 0`` holds no group
   (a group must positively span R^3). Such a ``u`` is a line separating the positive from
   the negative points of the plane ``tau = 1``; candidates for it come from the two convex
   hulls, and each is *verified* in floating point with a rigorous error bound, so a
   verified prefix is certainly empty. A galloping, then binary, search finds the longest
   verified prefix ``S_lo``.
2. From ``lo + 1`` on, each new point ``q`` is tested exactly against every triple of the
   points before it, vectorised, using ``sign det(q, w_i, w_j)`` for all pairs to prune.
   In general position the first point tested is the answer; symmetric parts (dual points
   on common lines) may need a few more.
3. A group must also reach ``epsilon >= max(margin, ROUNDING_EPSILON)``. When that, not
   force closure, is what fails (a security margin, or a disc whose normals all pass
   within rounding of the centre), the prefixes that cannot hold such a group are ruled
   out at once: for a direction ``u`` with ``u . w > -floor`` over a prefix, the ball of
   radius ``floor`` does not fit in its hull (:func:`_prefix_without_quality`).

Step 2 never enumerates a triple whose face with ``q`` passes within the floor of the
origin (no group through it can reach the floor), nor a point with no other face left:
long exact straight edges (a mask resized with nearest-neighbour), whose wrenches are
coplanar up to rounding, would otherwise yield thousands of flat groups per point.

Bound: step 1 costs O(k log k) per certificate and O(log k) certificates; step 3 O(k)
per direction. Step 2 is the Appendix's own O(k^4) in the worst case (inputs whose groups
all fail the hand constraints, degenerate inputs on which hulls touch without a group),
so it stops after ``MAX_SCAN_ELEMENTS`` elements of enumeration (about 0.2 s) and says so
(``SearchOutcome.exhausted``, ``group`` None): the work of one search is bounded by
O(k log^2 k + MAX_SCAN_ELEMENTS), whatever the input.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from numpy.typing import NDArray

from ._arrays import roll
from ._closure import (
    DET_REL_ERROR,
    ROUNDING_EPSILON,
    TINY,
    abs_cross_terms,
    condition_of,
    cross3,
    det_sign,
    exact_det_sign,
    simplex_epsilon,
)
from ._constraints import HandConstraints
from ._errors import InvalidParameterError
from ._types import Candidates, SearchOutcome

__all__ = ["search_grasp"]

FloatArray = NDArray[np.float64]
SignArray = NDArray[np.int8]

# Work arrays of the triple enumeration are kept below this many elements.
_BLOCK_ELEMENTS = 1 << 21
# Candidate triples whose determinant and quality are checked at once.
_HIT_BATCH = 256
# What one exact pair sign and one checked triple cost, in elements of the enumeration
# (measured, about).
_PAIR_COST = 8
_HIT_COST = 64
# ... and one call of the vectorised steps (its Python overhead, some 50 us).
_CALL_COST = 1 << 14
# Rows of the triple enumeration whose pair signs are computed lazily, before all at once,
# on prefixes longer than _LAZY_FROM.
_LAZY_ROWS = 2
_LAZY_FROM = 1024
#: Step 2's work bound: elements of the triple enumeration (pairs and triples examined)
#: over the whole point-by-point scan, about 0.2 s on one core. Past it the search stops
#: and says so (``SearchOutcome.exhausted``), rather than run the Appendix's O(k^4) on.
MAX_SCAN_ELEMENTS = 1 << 25


# --------------------------------------------------------------------------- step 1


def _verified_prefix(w: FloatArray, u: FloatArray) -> int:
    """How many leading rows satisfy ``u . w > 0``, certified despite rounding."""
    dots = w @ u
    bound = 4 * np.finfo(np.float64).eps * (np.abs(w) @ np.abs(u))
    bad = ~((dots > bound) & np.isfinite(dots))
    return int(np.argmax(bad)) if np.any(bad) else int(w.shape[0])


def _hull_directions(points: FloatArray) -> FloatArray:
    """Edge normals and edge directions of the convex hull of 2-D points."""
    if points.shape[0] < 2:
        return np.empty((0, 2))
    hull = cv2.convexHull(points.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    edges = roll(hull, -1) - hull
    return np.vstack((np.column_stack((-edges[:, 1], edges[:, 0])), edges))


class _Separator:
    """Finds open half-spaces ``u . w > 0`` holding a prefix of the wrenches.

    A prefix inside one holds no group (a group positively spans R^3). ``u`` is found as
    a line separating the positive from the negative points of the plane ``tau = 1``
    (paper section 2), from the edges of their convex hulls, and then verified on the
    wrenches themselves, so the answer never depends on the hulls being exact.
    """

    def __init__(self, w: FloatArray) -> None:
        self.w = w
        z = w[:, 2]
        self.pos = z > 0
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            self.g = w[:, :2] / z[:, None]
        finite = np.isfinite(self.g).all(axis=1) & (np.abs(self.g).max(axis=1) < 1e30)
        # Beyond float32 hulls from here on: the exact scan decides instead.
        self.hull_limit = int(np.argmin(finite)) if not np.all(finite) else int(w.shape[0])

    def certified(self, t: int) -> int:
        """A prefix length >= ``t`` that is certified empty, or 0 when none was found."""
        pos = self.pos[:t]
        if np.all(pos) or not np.any(pos):
            u = np.array([0.0, 0.0, 1.0 if pos[0] else -1.0])
            n = _verified_prefix(self.w, u)
            return n if n >= t else 0
        if t > self.hull_limit:
            return 0
        gp, gn = self.g[:t][pos], self.g[:t][~pos]
        dirs = np.vstack(
            (_hull_directions(gp), _hull_directions(gn), gp.mean(axis=0) - gn.mean(axis=0))
        )
        proj_p, proj_n = gp @ dirs.T, gn @ dirs.T
        lo_p, hi_p = proj_p.min(axis=0), proj_p.max(axis=0)
        lo_n, hi_n = proj_n.min(axis=0), proj_n.max(axis=0)
        # The separating line v . g = c becomes u = (v, -c): u . w = z (v . g - c).
        gaps = np.maximum(lo_p - hi_n, lo_n - hi_p) / (np.abs(dirs).sum(axis=1) + 1e-300)
        for k in np.argsort(-gaps, kind="stable")[:4]:
            if gaps[k] <= 0:
                break
            if lo_p[k] > hi_n[k]:
                u = np.array([dirs[k, 0], dirs[k, 1], -0.5 * (lo_p[k] + hi_n[k])])
            else:
                u = np.array([-dirs[k, 0], -dirs[k, 1], 0.5 * (hi_p[k] + lo_n[k])])
            n = _verified_prefix(self.w, u)
            if n >= t:
                return n
        return 0


def _longest_empty_prefix(w: FloatArray) -> int:
    """A ``t`` such that the first ``t`` wrenches provably hold no group (3 at least)."""
    k = int(w.shape[0])
    sep = _Separator(w)
    lo, hi, step = 3, k + 1, 4
    # Galloping first (the answer is usually near the front of the order); every
    # certificate found is extended as far as it holds.
    while lo < k:
        t = min(lo + step, k)
        n = sep.certified(t)
        if n == 0:
            hi = t
            break
        lo = n
        step *= 2
    if lo >= k:
        return int(k)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        n = sep.certified(mid)
        if n:
            lo, hi = n, max(hi, n + 1)
        else:
            hi = mid
    return lo


def _fibonacci_directions(count: int) -> FloatArray:
    """``count`` unit vectors spread evenly over the sphere, plus the six axes."""
    i = np.arange(count) + 0.5
    z = 1 - 2 * i / count
    r = np.sqrt(1 - z * z)
    phi = np.pi * (1 + 5**0.5) * i
    axes = np.vstack((np.eye(3), -np.eye(3)))
    return np.vstack((np.column_stack((r * np.cos(phi), r * np.sin(phi), z)), axes))


_DIRECTIONS = _fibonacci_directions(120)


def _prefix_without_quality(w: FloatArray, floor: float) -> int:
    """Length of the longest prefix provably holding no group of ``epsilon >= floor``.

    A group's hull holds the ball of radius ``epsilon`` about the origin, so every unit
    direction ``u`` has a wrench with ``u . w <= -epsilon``; one ``u`` with
    ``u . w > -floor`` for the whole prefix rules such groups out. Evenly spread
    directions are tried (a float test with ``floor`` far above rounding). Wrenches are
    at most ``max |w|`` long, and a tetrahedron inside that ball has ``epsilon <= max |w|
    / 3`` (its barycentric identity ``sum d_i / h_i = 1`` with ``h_i <= d_i + max |w|``).
    """
    k = int(w.shape[0])
    if floor > np.sqrt(np.max(np.einsum("ij,ij->i", w, w))) / 3:
        return k
    # Rows per direction: the running minimum then walks contiguous memory.
    proj = np.ascontiguousarray(_DIRECTIONS @ w.T)
    low = np.minimum.accumulate(proj, axis=1).max(axis=0)  # non-increasing
    return int(np.count_nonzero(low > -floor))


# --------------------------------------------------------------------------- step 2


def _face_signs(q: FloatArray, a: FloatArray, b: FloatArray, floor: float) -> SignArray:
    """``sign det(q, a_i, b_j)`` for every pair, exact; 0 where no group can use the face.

    A group's epsilon is its nearest face's distance from the origin, so no group with
    the face ``(q, a_i, b_j)`` reaches ``floor`` when that face passes within ``floor`` of
    the origin: its sign is set to 0, and the triple is never enumerated. On boundaries
    with long exact straight edges (a mask resized with nearest-neighbour) the wrenches
    of an edge are coplanar up to rounding, and their flat tetrahedra are in force closure
    by rounding alone (``epsilon`` ~ 1e-15): without this each new point would check
    every one of them (the stall of issue 9). The distance is bounded from above with the
    rounding of the determinant and of the face normal, so a face is dropped only when
    its exact distance is below ``floor``.
    """
    x = cross3(b, q[None, :])  # det(q, a_i, b_j) = a_i . (b_j x q)
    value = a @ x.T
    permanent = np.abs(a) @ abs_cross_terms(b, np.broadcast_to(q, b.shape)).T
    sign = np.sign(value).astype(np.int8)
    sure = np.abs(value) > DET_REL_ERROR * permanent
    tiny_inputs = bool(
        np.any((np.abs(a) < 1e-90) & (a != 0))
        or np.any((np.abs(b) < 1e-90) & (b != 0))
        or np.any((np.abs(q) < 1e-90) & (q != 0))
    )
    if not tiny_inputs:
        zero = permanent == 0
        sign[zero] = 0
        sure |= zero
    unsure = ~sure | ((permanent < TINY) & (permanent != 0))
    for i, j in zip(*np.nonzero(unsure), strict=True):
        sign[i, j] = exact_det_sign(q, a[i], b[j])
    # Face normal (a_i - q) x (b_j - q): its squared length by the Lagrange identity
    # |u|^2 |v|^2 - (u . v)^2, less a bound on its rounding, so a lower bound.
    u, v = a - q[None, :], b - q[None, :]
    uu, vv = np.einsum("ij,ij->i", u, u), np.einsum("ij,ij->i", v, v)
    scale = uu[:, None] * vv[None, :]
    uv = u @ v.T
    low = np.sqrt(np.maximum(scale - uv * uv - 8 * np.finfo(np.float64).eps * scale, 0.0))
    sign[np.abs(value) + DET_REL_ERROR * permanent < floor * low] = 0
    return sign


class _Budget:
    """Elements the point-by-point scan may still examine (step 2's work bound)."""

    def __init__(self, elements: int) -> None:
        self.left = elements
        self.exhausted = False

    def spend(self, elements: int) -> bool:
        """Charge ``elements``; False (and exhausted from then on) once past the bound."""
        self.left -= elements
        if self.left < 0:
            self.exhausted = True
        return not self.exhausted


def _first_triple(
    s: FloatArray,
    q: FloatArray,
    margin: float,
    constraints: HandConstraints | None,
    budget: _Budget | None = None,
) -> tuple[int, int, int] | None:
    """Lexicographically smallest ``i < j < l`` with ``{s_i, s_j, s_l, q}`` a group.

    With ``sigma_ab = sign det(q, s_a, s_b)``, the null combination's signs are
    ``lambda_l = -sigma_ij``, ``lambda_j = sigma_il``, ``lambda_i = -sigma_jl``, and
    ``lambda_q = det(s_i, s_j, s_l)``: all four must share one sign. The pair signs are
    computed lazily, a row ``i`` and then blocks of ``j`` at a time, in lexicographic order:
    in general position the answer has a small ``i`` and ``j`` and costs O(m), not the
    O(m^2) of every pair. ``None`` also when ``budget`` ran out first (then
    ``budget.exhausted``).
    """
    m = s.shape[0]
    if m < 3:
        return None
    # Finger spacing and the hand's reach are pair constraints: pruned before any
    # determinant.
    pruned = constraints is not None and (constraints.min_distance2 > 0 or constraints.spanned)
    usable = np.ones(m, dtype=bool)
    pts = np.empty((0, 2))
    min_d2 = 0.0
    if pruned:
        assert constraints is not None
        # Contacts too close to q for two fingers are pruned before any determinant.
        pts = constraints.points[: m + 1]
        min_d2 = 1.0  # a flag from here on: the pairs are checked by constraints.pair_ok
        gap = pts[:m] - pts[m]
        usable = constraints.pair_ok(np.einsum("ij,ij->i", gap, gap))
        if np.count_nonzero(usable) < 3:
            return None
    # On long prefixes the first few rows lazily (the usual case ends there), then every
    # pair at once.
    lazy = 0 if m > _LAZY_FROM else _LAZY_ROWS
    i = 0
    while i < m - 2 and lazy < _LAZY_ROWS:
        if usable[i]:
            lazy += 1
            found = _first_in_row(s, q, i, usable, pts, min_d2, margin, constraints, budget)
            if found is not None or (budget is not None and budget.exhausted):
                return found
        i += 1
    if i >= m - 2:
        return None
    return _first_in_block(s, q, i, usable, pts, min_d2, margin, constraints, budget)


def _first_in_row(
    s: FloatArray,
    q: FloatArray,
    i: int,
    usable: NDArray[np.bool_],
    pts: FloatArray,
    min_d2: float,
    margin: float,
    constraints: HandConstraints | None,
    budget: _Budget | None,
) -> tuple[int, int, int] | None:
    """The smallest ``(i, j, l)`` for this ``i``, its pair signs computed block by block."""
    m = s.shape[0]
    floor = max(margin, ROUNDING_EPSILON)
    rest = np.arange(i + 1, m)
    rest = rest[usable[rest]]
    if min_d2 > 0:
        assert constraints is not None
        gap = pts[rest] - pts[i]
        rest = rest[constraints.pair_ok(np.einsum("ij,ij->i", gap, gap))]
    if rest.size < 2:
        return None
    if budget is not None and not budget.spend(_CALL_COST + _PAIR_COST * rest.size):
        return None
    row = _face_signs(q, s[i : i + 1], s[rest], floor)[0]
    live = row != 0
    rest, row = rest[live], row[live]
    # Blocks of j, growing: the smallest j usually holds a group.
    start, block = 0, 8
    while start < rest.size - 1:
        stop = min(start + block, rest.size - 1)
        j_pos = np.arange(start, stop)
        l_pos = np.arange(start + 1, rest.size)
        block = min(2 * block, max(8, _BLOCK_ELEMENTS // l_pos.size))
        start = stop
        if budget is not None and not budget.spend(
            _CALL_COST + _PAIR_COST * j_pos.size * l_pos.size
        ):
            return None
        sigma = _face_signs(q, s[rest[j_pos]], s[rest[l_pos]], floor)
        s_ij = row[j_pos][:, None]
        mask = (sigma == s_ij) & (row[l_pos][None, :] == -s_ij)
        mask &= l_pos[None, :] > j_pos[:, None]
        if min_d2 > 0:
            assert constraints is not None
            gap = pts[rest[j_pos]][:, None, :] - pts[rest[l_pos]][None, :, :]
            mask &= constraints.pair_ok(np.einsum("ijd,ijd->ij", gap, gap))
        # np.nonzero walks the block in C order, lexicographic (j, l); the hits are
        # checked a batch at a time, since the first valid one is the answer.
        bj, bl = np.nonzero(mask)
        for lo in range(0, bj.size, _HIT_BATCH):
            hj, hl = j_pos[bj[lo : lo + _HIT_BATCH]], l_pos[bl[lo : lo + _HIT_BATCH]]
            if budget is not None and not budget.spend(_CALL_COST + _HIT_COST * hj.size):
                return None
            ii = np.full(hj.size, i, dtype=np.intp)
            found = _first_valid(s, q, ii, rest[hj], rest[hl], row[hj], margin, constraints)
            if found is not None:
                return found
    return None


def _first_in_block(
    s: FloatArray,
    q: FloatArray,
    first: int,
    usable: NDArray[np.bool_],
    pts: FloatArray,
    min_d2: float,
    margin: float,
    constraints: HandConstraints | None,
    budget: _Budget | None,
) -> tuple[int, int, int] | None:
    """The smallest ``(i, j, l)`` with ``i >= first``, every pair sign computed at once."""
    m = s.shape[0]
    floor = max(margin, ROUNDING_EPSILON)
    idx = np.arange(first, m)
    idx = idx[usable[idx]]
    if idx.size < 3:
        return None
    if budget is not None and not budget.spend(_CALL_COST + _PAIR_COST * idx.size * idx.size):
        return None
    upper = np.triu(_face_signs(q, s[idx], s[idx], floor), 1)
    sig = (upper - upper.T).astype(np.int8)
    lat = np.triu(np.ones((idx.size, idx.size), dtype=bool), 1)  # lat[j, l]: l > j
    if min_d2 > 0:
        assert constraints is not None
        gap = pts[idx][:, None, :] - pts[idx][None, :, :]
        lat &= constraints.pair_ok(np.einsum("ijd,ijd->ij", gap, gap))
    # A point with no usable face through q is in no group with q: skip it entirely.
    live = np.flatnonzero(np.any(sig != 0, axis=1))
    n = live.size
    if n < 3:
        return None
    sig = sig[np.ix_(live, live)]
    lat = lat[np.ix_(live, live)]
    live = idx[live]
    # Blocks of first indices, doubling. Only the columns after the block's first row
    # can hold j and l.
    start, block = 0, 1
    while start < n - 2:
        c0 = start + 1
        cols = n - c0
        stop = min(start + block, n - 2)
        rows = np.arange(start, stop)
        start, block = stop, min(2 * block, max(1, _BLOCK_ELEMENTS // (cols * cols)))
        if budget is not None and not budget.spend(_CALL_COST + rows.size * cols * cols):
            return None
        head = sig[rows, c0:]
        sij = head[:, :, None]  # sigma[i, j]
        sil = head[:, None, :]  # sigma[i, l]
        mask = (sij != 0) & (sil == -sij) & (sig[None, c0:, c0:] == sij)
        # lat[i, j] & lat[j, l]: i < j < l; pruned pairs also need lat[i, l].
        row_later = lat[rows, c0:]
        mask &= row_later[:, :, None] & lat[None, c0:, c0:]
        if min_d2 > 0:
            mask &= row_later[:, None, :]
        # np.nonzero walks the block in C order, which is lexicographic (i, j, l) (``live``
        # is ascending).
        hits = np.nonzero(mask)
        for lo in range(0, hits[0].size, _HIT_BATCH):
            bi, bj, bl = (h[lo : lo + _HIT_BATCH] for h in hits)
            if budget is not None and not budget.spend(_CALL_COST + _HIT_COST * bi.size):
                return None
            i, j, l = live[rows[bi]], live[c0 + bj], live[c0 + bl]
            found = _first_valid(s, q, i, j, l, head[bi, bj], margin, constraints)
            if found is not None:
                return found
    return None


def _first_valid(
    s: FloatArray,
    q: FloatArray,
    i: NDArray[np.intp],
    j: NDArray[np.intp],
    l: NDArray[np.intp],
    s_ij: SignArray,
    margin: float,
    constraints: HandConstraints | None,
) -> tuple[int, int, int] | None:
    """The first of the (lexicographically ordered) triples that completes a group.

    ``s_ij`` is ``sign det(q, s_i, s_j)`` of each triple.
    """
    # lambda_q = det(s_i, s_j, s_l) must share the sign s = -sigma_ij of the others.
    ok = det_sign(s[i], s[j], s[l]) == -s_ij
    i, j, l = i[ok], j[ok], l[ok]
    if constraints is not None and constraints.active and i.size:
        keep = constraints.groups(np.column_stack((i, j, l, np.full_like(i, s.shape[0]))))
        i, j, l = i[keep], j[keep], l[keep]
    floor = max(margin, ROUNDING_EPSILON)
    # Quality is measured in order, a few at a time: with no margin the first force
    # closure nearly always passes the rounding floor.
    step = 8 if margin == 0 else i.size
    for lo in range(0, i.size, max(step, 1)):
        a, b, c = i[lo : lo + step], j[lo : lo + step], l[lo : lo + step]
        groups = np.stack((s[a], s[b], s[c], np.broadcast_to(q, s[a].shape)), axis=1)
        hit = np.flatnonzero(simplex_epsilon(groups) >= floor)
        if hit.size:
            h = hit[0]
            return int(a[h]), int(b[h]), int(c[h])
    return None


def search_grasp(
    candidates: Candidates,
    *,
    margin: float = 0.0,
    constraints: HandConstraints | None = None,
) -> SearchOutcome:
    """The Appendix search: the first prefix of the ``d`` order that holds a group.

    Parameters
    ----------
    candidates : Candidates
        In the paper's order (``d`` increasing), as :func:`dualgrasp.dual_points` gives.
    margin : float
        Security margin in ``[0, 1)``: a group must also reach Ferrari-Canny
        ``epsilon >= margin`` (``docs/conventions.md``); never less than
        ``ROUNDING_EPSILON``, below which closure is only an artefact of rounding.
    constraints : HandConstraints, optional
        Finger spacing and centre-of-mass constraints a group must also meet, with the
        contact positions given in the candidate order.

    Returns
    -------
    SearchOutcome
        The group (positions in the candidate order, the new point last), its
        condition and the counts of tested points, equal to those of the Appendix run
        literally (``tests/reference.py``).
    """
    if not (np.isfinite(margin) and 0.0 <= margin < 1.0):
        raise InvalidParameterError("margin must be in [0, 1)")
    w = np.asarray(candidates.wrench, dtype=np.float64)
    k = w.shape[0]
    signs = candidates.sign

    def outcome(tested: int, group: tuple[int, int, int, int] | None) -> SearchOutcome:
        head = signs[:tested]
        condition = None if group is None else condition_of(signs[list(group)])
        return SearchOutcome(
            group=group,
            condition=condition,
            tested=tested,
            tested_positive=int(np.count_nonzero(head > 0)),
            tested_negative=int(np.count_nonzero(head < 0)),
        )

    if k < 4:
        return outcome(k, None)
    floor = max(margin, ROUNDING_EPSILON)
    t = _longest_empty_prefix(w) + 1
    if margin > 0:
        t = max(t, _prefix_without_quality(w, floor) + 1)
    checked_quality = margin > 0
    budget = _Budget(MAX_SCAN_ELEMENTS)
    while t <= k:
        triple = _first_triple(w[: t - 1], w[t - 1], margin, constraints, budget)
        if triple is not None:
            return outcome(t, (*triple, t - 1))
        if budget.exhausted:
            return dataclasses.replace(outcome(t, None), exhausted=True)
        if not checked_quality:
            # Force closure that holds only by rounding (a disc whose normals all pass
            # through the centre) escapes step 1; rule out such prefixes at once.
            checked_quality = True
            t = max(t, _prefix_without_quality(w, floor))
        t += 1
    return outcome(k, None)
