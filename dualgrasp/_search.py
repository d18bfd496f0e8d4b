"""Stage 4: the search for four grasping points (paper section 3.4 and its Appendix).

Force closure of four wrenches is decided from the exact signs of 3x3 determinants of the
stored wrench values (``docs/conventions.md``, "Force closure"): the null combination
``sum(lambda_i * w_i) = 0`` has ``lambda_i = (-1)^i det(w_j, w_k, w_l)``, and the group is
in force closure exactly when the four ``lambda_i`` are non-zero and of one sign. On dual
points this is the paper's Polygon condition when the torque signs split 3-1 and its
Cross condition when they split 2-2 (paper 2.2, taken strictly).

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

Worst case: inputs whose groups all fail the hand constraints, or degenerate inputs on
which hulls touch without a group, fall back to step 2 point by point (O(k^4) overall,
as the Appendix itself); the service's time limit bounds them.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._constraints import HandConstraints
from ._dual import cross3, simplex_epsilon
from ._errors import InvalidParameterError
from ._types import Candidates, Condition, SearchOutcome

__all__ = [
    "cross_condition",
    "group_condition",
    "is_force_closure",
    "polygon_condition",
    "search_grasp",
]

FloatArray = NDArray[np.float64]
SignArray = NDArray[np.int8]

# Relative bound on the rounding error of a 3x3 determinant evaluated as a . (b x c)
# (and of a 3-term dot product): a few units of 2^-53 times the sum of the absolute
# products; 1e-15 is about nine units, a safe over-estimate.
_DET_REL_ERROR = 1e-15
# Below this the products above may have underflowed, and the bound no longer holds.
_TINY = 1e-270
# A group whose epsilon is below this holds only by the rounding of its inputs (two
# normals of a symmetric part that should be exactly opposite, say): not accepted.
ROUNDING_EPSILON = 1e-12
# Work arrays of the triple enumeration are kept below this many elements.
_BLOCK_ELEMENTS = 1 << 21
# Candidate triples whose determinant and quality are checked at once.
_HIT_BATCH = 256
# What checking one such triple costs, in elements of the enumeration (measured, about).
_HIT_COST = 64
#: Step 2's work bound: elements of the triple enumeration (pairs and triples examined)
#: over the whole point-by-point scan, about 0.3 s on one core. Past it the search stops
#: and says so (``SearchOutcome.exhausted``), rather than run the Appendix's O(k^4) on.
MAX_SCAN_ELEMENTS = 1 << 26


# --------------------------------------------------------------------------- predicates


def _exact_det_sign(a: FloatArray, b: FloatArray, c: FloatArray) -> int:
    ax, ay, az = (Fraction(float(v)) for v in a)
    bx, by, bz = (Fraction(float(v)) for v in b)
    cx, cy, cz = (Fraction(float(v)) for v in c)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    return (det > 0) - (det < 0)


def _abs_cross_terms(b: FloatArray, c: FloatArray) -> FloatArray:
    """Per component, the sum of the absolute products inside ``b x c``."""
    return np.stack(
        (
            np.abs(b[..., 1] * c[..., 2]) + np.abs(b[..., 2] * c[..., 1]),
            np.abs(b[..., 2] * c[..., 0]) + np.abs(b[..., 0] * c[..., 2]),
            np.abs(b[..., 0] * c[..., 1]) + np.abs(b[..., 1] * c[..., 0]),
        ),
        axis=-1,
    )


def _resolve(
    value: FloatArray, permanent: FloatArray, exact: object, *args: FloatArray
) -> SignArray:
    """Signs of the flat ``value``, certified by ``permanent`` or recomputed exactly."""
    sign = np.sign(value).astype(np.int8)
    sure = np.abs(value) > _DET_REL_ERROR * permanent
    # An exactly zero permanent is an exactly zero value, unless products underflowed.
    zero = permanent == 0
    if np.any(zero):
        underflow_possible = any(np.any((np.abs(x) < 1e-90) & (x != 0)) for x in args)
        if not underflow_possible:
            sign[zero] = 0
            sure |= zero
    unsure = ~sure | ((permanent < _TINY) & ~zero)
    if np.any(unsure):
        fn = exact
        assert callable(fn)
        for idx in np.flatnonzero(unsure):
            sign[idx] = fn(*(x[idx] for x in args))
    return sign


def det_sign(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> SignArray:
    """Exact sign of ``det(a, b, c)`` for broadcastable stacks of 3-vectors.

    Parameters
    ----------
    a, b, c : (..., 3) array_like of float64

    Returns
    -------
    int8 array of shape (...)
        -1, 0 or +1, exact for the given floating-point values.
    """
    a_, b_, c_ = np.broadcast_arrays(
        np.asarray(a, dtype=np.float64),
        np.asarray(b, dtype=np.float64),
        np.asarray(c, dtype=np.float64),
    )
    shape = a_.shape[:-1]
    a_, b_, c_ = (x.reshape(-1, 3) for x in (a_, b_, c_))
    value = np.einsum("ni,ni->n", a_, cross3(b_, c_))
    permanent = np.einsum("ni,ni->n", np.abs(a_), _abs_cross_terms(b_, c_))
    return _resolve(value, permanent, _exact_det_sign, a_, b_, c_).reshape(shape)


def _null_signs(groups: FloatArray) -> SignArray:
    """Signs of ``lambda_i = (-1)^i det(others)`` for each group of four wrenches."""
    w = [groups[:, i] for i in range(4)]
    return np.stack(
        (
            det_sign(w[1], w[2], w[3]),
            -det_sign(w[0], w[2], w[3]),
            det_sign(w[0], w[1], w[3]),
            -det_sign(w[0], w[1], w[2]),
        ),
        axis=-1,
    ).astype(np.int8)


def _as_group(wrenches: ArrayLike) -> FloatArray:
    w = np.asarray(wrenches, dtype=np.float64)
    if w.shape != (4, 3) or not np.all(np.isfinite(w)):
        raise InvalidParameterError("expected four finite wrenches, an array of shape (4, 3)")
    return w


def is_force_closure(wrenches: ArrayLike) -> bool:
    """Whether four wrenches positively span R^3, decided exactly.

    Parameters
    ----------
    wrenches : (4, 3) array_like
        ``(f_x, f_y, tau)`` rows, in any consistent units.

    Returns
    -------
    bool
        True when the wrenches have rank 3 and a strictly positive combination of them is
        zero, for the exact values of the floating-point inputs.
    """
    s = _null_signs(_as_group(wrenches)[None])[0]
    return bool(abs(int(s.sum())) == 4)


def group_condition(wrenches: ArrayLike) -> Condition | None:
    """Which of the paper's conditions four wrenches satisfy, if any.

    Returns ``"polygon"`` (torque signs split 3-1 and the lone dual point strictly inside
    the triangle of the others), ``"cross"`` (2-2 and the equal-sign segments cross at a
    point interior to both), or ``None``. Wrenches with zero torque have no dual point
    and satisfy neither.
    """
    w = _as_group(wrenches)
    signs = np.sign(w[:, 2])
    if np.any(signs == 0) or not is_force_closure(w):
        return None
    return condition_of(signs.astype(np.int8))


def condition_of(signs: NDArray[np.int8]) -> Condition:
    """The paper's condition a group in force closure satisfies, from its torque signs.

    A 2-2 split of the four signs is the Cross condition, a 3-1 split the Polygon
    condition (4-0 cannot be in force closure).
    """
    return "cross" if int(np.sum(signs)) == 0 else "polygon"


def polygon_condition(wrenches: ArrayLike) -> bool:
    """Paper 2.2, Polygon condition, on the dual points of four wrenches (strict)."""
    return group_condition(wrenches) == "polygon"


def cross_condition(wrenches: ArrayLike) -> bool:
    """Paper 2.2, Cross condition, on the dual points of four wrenches (strict)."""
    return group_condition(wrenches) == "cross"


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
    edges = np.roll(hull, -1, axis=0) - hull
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


def _pair_signs(s: FloatArray, q: FloatArray) -> SignArray:
    """``sign det(q, s_i, s_j)`` for all pairs, exact, antisymmetric."""
    m = s.shape[0]
    x = cross3(s, q[None, :])  # det(q, s_i, s_j) = s_i . (s_j x q)
    value = s @ x.T
    permanent = np.abs(s) @ _abs_cross_terms(s, np.broadcast_to(q, s.shape)).T
    sign = np.sign(value).astype(np.int8)
    sure = np.abs(value) > _DET_REL_ERROR * permanent
    tiny_inputs = bool(
        np.any((np.abs(s) < 1e-90) & (s != 0)) or np.any((np.abs(q) < 1e-90) & (q != 0))
    )
    if not tiny_inputs:
        zero = permanent == 0
        sign[zero] = 0
        sure |= zero
    unsure = ~sure | ((permanent < _TINY) & (permanent != 0))
    iu = np.triu_indices(m, 1)
    for i, j in zip(iu[0][unsure[iu]], iu[1][unsure[iu]], strict=True):
        sign[i, j] = _exact_det_sign(q, s[i], s[j])
    upper = np.triu(sign, 1)
    return (upper - upper.T).astype(np.int8)


def _drop_faces_near_origin(sigma: SignArray, s: FloatArray, q: FloatArray, floor: float) -> None:
    """Zero ``sigma[i, j]`` where the face ``(q, s_i, s_j)`` passes within ``floor / 2`` of 0.

    A group's epsilon is its nearest face's distance from the origin, so no group with
    such a face reaches ``floor``: those triples are never enumerated. On boundaries with
    long exact straight edges (a mask resized with nearest-neighbour) the wrenches of one
    edge are coplanar up to rounding, and their flat tetrahedra are in force closure by
    rounding alone, ``epsilon`` ~ 1e-15: without this, each new point would check every
    one of them (the O(k^4) stall of issue 9). The distance is bounded rigorously from
    above (rounding of the determinant and of the face normal), so a face is dropped only
    when its exact distance is below ``floor / 2``: the result is unchanged.
    """
    e1 = s - q[None, :]
    # Face normal (s_i - q) x (s_j - q) = [e1_i]_x e1_j for all pairs, its squared length
    # by the Lagrange identity |a|^2 |b|^2 - (a . b)^2 (rounded: bounded below).
    sq = np.einsum("ij,ij->i", e1, e1)
    dot = e1 @ e1.T
    len2 = sq[:, None] * sq[None, :] - dot * dot
    x = cross3(s, q[None, :])
    value = np.abs(s @ x.T)  # |det(q, s_i, s_j)|
    permanent = np.abs(s) @ _abs_cross_terms(s, np.broadcast_to(q, s.shape)).T
    scale = sq[:, None] * sq[None, :]
    low = np.sqrt(np.maximum(len2 - 8 * np.finfo(np.float64).eps * scale, 0.0))
    near = value + _DET_REL_ERROR * permanent < floor * low
    if np.any(near):
        sigma[near] = 0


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

    ``None`` also when ``budget`` ran out first (then ``budget.exhausted``).
    """
    m = s.shape[0]
    if m < 3:
        return None
    later = np.triu(np.ones((m, m), dtype=bool), 1)  # later[j, l]: l > j
    pruned = constraints is not None and constraints.min_distance2 > 0
    if pruned:
        assert constraints is not None
        # Pairs too close for two fingers are pruned before any determinant.
        pts = constraints.points[: m + 1]
        gap = pts[:, None, :] - pts[None, :, :]
        far = np.einsum("ijd,ijd->ij", gap, gap) >= constraints.min_distance2
        partners = far[m, :m]
        if np.count_nonzero(partners) < 3:
            return None
        later &= far[:m, :m] & partners[None, :] & partners[:, None]
        if not later.any():
            return None
    if budget is not None and not budget.spend(m * m):
        return None
    sigma = _pair_signs(s, q)
    _drop_faces_near_origin(sigma, s, q, max(margin, ROUNDING_EPSILON))
    # A point with no usable face through q is in no group with q: skip it entirely.
    live = np.flatnonzero(np.any(sigma != 0, axis=1))
    n = live.size
    if n < 3:
        return None
    sig = sigma[np.ix_(live, live)]
    lat = later[np.ix_(live, live)]
    # Blocks of first indices, doubling: the smallest i usually holds a group. Only the
    # columns after the block's first row can hold j and l.
    start, block = 0, 1
    while start < n - 2:
        c0 = start + 1
        cols = n - c0
        stop = min(start + block, n - 2)
        rows = np.arange(start, stop)
        start, block = stop, min(2 * block, max(1, _BLOCK_ELEMENTS // (cols * cols)))
        if budget is not None and not budget.spend(rows.size * cols * cols):
            return None
        head = sig[rows, c0:]
        sij = head[:, :, None]  # sigma[i, j]
        sil = head[:, None, :]  # sigma[i, l]
        # lambda_l = -sigma_ij, lambda_j = sigma_il, lambda_i = -sigma_jl: one sign s.
        mask = (sij != 0) & (sil == -sij) & (sig[None, c0:, c0:] == sij)
        # later[i, j] & later[j, l]: i < j < l; pruned pairs also need later[i, l].
        row_later = lat[rows, c0:]
        mask &= row_later[:, :, None] & lat[None, c0:, c0:]
        if pruned:
            mask &= row_later[:, None, :]
        # np.nonzero walks the block in C order, which is lexicographic (i, j, l) (``live``
        # is ascending); the hits are checked a batch at a time, since the first valid one
        # is the answer.
        hits = np.nonzero(mask)
        for lo in range(0, hits[0].size, _HIT_BATCH):
            bi, bj, bl = (h[lo : lo + _HIT_BATCH] for h in hits)
            if budget is not None and not budget.spend(_HIT_COST * bi.size):
                return None
            i, j, l = live[rows[bi]], live[c0 + bj], live[c0 + bl]
            found = _first_valid(s, q, i, j, l, sigma, margin, constraints)
            if found is not None:
                return found
    return None


def _first_valid(
    s: FloatArray,
    q: FloatArray,
    i: NDArray[np.intp],
    j: NDArray[np.intp],
    l: NDArray[np.intp],
    sigma: SignArray,
    margin: float,
    constraints: HandConstraints | None,
) -> tuple[int, int, int] | None:
    """The first of the (lexicographically ordered) triples that completes a group."""
    # lambda_q = det(s_i, s_j, s_l) must share the sign s = -sigma_ij of the others.
    ok = det_sign(s[i], s[j], s[l]) == -sigma[i, j]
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
