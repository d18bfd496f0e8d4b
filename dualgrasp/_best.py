"""Stage 4, best-quality variant: the group of highest Ferrari-Canny epsilon.

The paper's Appendix (:func:`dualgrasp.search_grasp`) returns the first group of the
``d`` order, which on real silhouettes is often barely in force closure. This search
returns, among all groups of four candidates in force closure (and meeting the hand's
constraints), one of highest ``epsilon`` (``docs/conventions.md``). An exhaustive search
is O(m^4); instead:

1. Seeds: for a fixed set of orientations of a regular tetrahedron in wrench space, the
   candidates whose unit wrenches point closest to its four vertices (an ideal grasp's
   wrenches point in four such directions), plus the paper's first group when given.
2. Coordinate ascent on a *signed* epsilon (negative outside force closure, so infeasible
   seeds climb towards feasibility): each of the four contacts in turn is replaced by the
   candidate that raises the signed epsilon most, all seeds at once, until no
   replacement helps; after a few rounds only the best few groups climb on (the others
   have settled where the best ones will not go). Large candidate sets are first searched
   on an even subsample of the boundary for a few rounds (the subsample's optima are
   only starting points), then the best few groups are refined on all candidates.
3. The distinct groups the ascent ends on are checked for force closure exactly and
   returned best first (``BestOutcome.ranked``), so that the planner can re-rank them by
   their contact-region epsilon (``docs/robust.md``). Beyond 2000 candidates an even
   subsample of 2000 is searched: the boundary is then denser than a finger can use.
4. :func:`region_ascent` then climbs on that region objective itself (the smallest
   epsilon over every placement of the fingers in their contact regions,
   :func:`region_scores`), from the best re-ranked groups, moving each contact among the
   candidates nearest it along the boundary.

Bound: whatever the number ``k`` of candidates, at most 2000 of them (the seed's four
included) are searched, in a fixed number of rounds of coordinate ascent over a fixed
number of groups, each round O(groups x candidates): O(k log k) for the subsample, then
work independent of ``k`` (no recursion beyond one level).

Against exhaustive search on candidate sets of up to 80 points it reaches the optimum or
very near it (``tests/test_best.py``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._closure import ROUNDING_EPSILON, null_signs, signed_epsilon, simplex_epsilon
from ._constraints import HandConstraints
from ._types import Candidates

__all__ = ["BestOutcome", "best_grasp", "region_ascent", "region_reach", "region_scores"]

FloatArray = NDArray[np.float64]

_SEED_ORIENTATIONS = 32
_SUBSAMPLE = 200
_REFINE = 3
_FINEST = 2000
_MAX_ROUNDS = 30
_POLISH_ROUNDS = 6
_SUB_ROUNDS = 3
# After this many rounds only the best _CLIMBERS groups climb on. With _SUB_ROUNDS,
# _REFINE and the planner's _RANKED, against 30 rounds of all 32 groups, 6 refined and 40
# ranked, on the 331 parts of bench/bench_best_corpus.py: region epsilon at least 0.986
# of before on every part, no grasp lost; the search stage 16-18 ms instead of 25 on the
# pipeline benchmark's part.
_SETTLE_ROUNDS = 3
_CLIMBERS = 8
# Region ascent: rounds, and beyond this many candidates each move considers only the
# candidates nearest (along the boundary) each current contact: it polishes the optima
# of the nominal ascent, which are near the region optima, rather than searching anew.
_REGION_ROUNDS = 2
_REGION_POOL = 32
_REGION_NEAR = 4
# The positions of the three contacts that stay when each slot is replaced.
_OTHERS = np.array([[j for j in range(4) if j != slot] for slot in range(4)])


@dataclass(frozen=True, slots=True)
class BestOutcome:
    """The best group found, and the other distinct local optima, best first.

    Attributes
    ----------
    group : tuple of 4 int or None
        Positions into the candidate order (ascending); None when no group in force
        closure meeting the constraints was found.
    epsilon : float
        Its Ferrari-Canny epsilon.
    ranked : tuple of (group, epsilon)
        Every distinct group in force closure the ascent ended on, by epsilon decreasing
        (``group`` first), for a caller that ranks them by a further criterion.
    """

    group: tuple[int, int, int, int] | None
    epsilon: float
    ranked: tuple[tuple[tuple[int, int, int, int], float], ...] = ()


def _tetrahedron_directions(count: int) -> FloatArray:
    """``count`` deterministic orientations of a regular tetrahedron: (count, 4, 3)."""
    base = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64)
    base /= np.sqrt(3.0)
    rng = np.random.default_rng(0x6475616C)  # fixed: the search is deterministic
    q = rng.normal(size=(count, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    rot = np.stack(
        (
            np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)), -1),
            np.stack((2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)), -1),
            np.stack((2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)), -1),
        ),
        axis=1,
    )
    return np.asarray(np.einsum("sij,vj->svi", rot, base))


def _forms_basis(w: FloatArray) -> FloatArray:
    """(5, m): rows ``x``, ``1``, ``|x|^2`` of the candidates ``x = w[j]``.

    Every quantity :func:`_replacement_scores` needs of a face through ``x`` is a linear
    combination of these five: computed once per candidate set, they turn each round's
    work into one matrix product.
    """
    out = np.empty((5, w.shape[0]))
    out[:3] = w.T
    out[3] = 1.0
    out[4] = np.einsum("mi,mi->m", w, w)
    return out


# The tetrahedron's faces through the new vertex x are (p, q, x) opposite r, for
# (p, q, r) = (b, c, a), (a, c, b), (a, b, c) of the triangle (a, b, c). With
# D = (b - a, c - a, c - b) the differences they need are all rows of D: e = q - p is
# (D2, D1, D0); r - p is (-D0, D0, D1), so that u = (r - p) x e is (D2 x D0, n0, -n0)
# with n0 = D0 x D1 the triangle's own normal (exact identities of the floats: a
# negated difference or a swapped cross product rounds to the negated value).
_D_HI, _D_LO = np.array([1, 2, 2]), np.array([0, 0, 1])
# Rows of V = (D0, D1, D2, a, b, c), then of W = (V, the crosses below):
_CROSS_L, _CROSS_R = np.array([0, 2, 2, 1, 0]), np.array([1, 0, 4, 3, 3])  # n0, u0, e x p
# W's rows: 6 n0, 7 u0, 8-10 e x p per face. Dot products: n0.n0, n0.a, e.e per face,
# p.u of face 0 (b.u0; faces 1 and 2 have a.n0 = n0.a and its negation), b.b, a.a, e.p.
_DOT_L = np.array([6, 6, 2, 1, 0, 4, 4, 3, 2, 1, 0])
_DOT_R = np.array([6, 3, 2, 1, 0, 7, 4, 3, 4, 3, 3])
_P_ROWS = np.array([4, 3, 3])  # p per face in W: b, a, a
_PP = np.array([6, 7, 7])  # p . p per face in the dot products
# Columns of V (raveled) gathered for the five cross products l x r, componentwise
# l1 r2 - l2 r1, l2 r0 - l0 r2, l0 r1 - l1 r0.
_L1, _L2, _R1, _R2 = (
    (3 * rows[:, None] + np.array(comp)).ravel()
    for rows in (_CROSS_L, _CROSS_R)
    for comp in ([1, 2, 0], [2, 0, 1])
)
# coef[:, :, :3] from rows of (W, -n0, -2 ee p per face): n0; e x p; u; -2 ee p; e.
_COEF_XYZ = np.array([6, 8, 9, 10, 7, 6, 11, 12, 13, 14, 2, 1, 0])
# coef[:, :, 3:] from (-dots, n0.a, ee pp per face, 0, ee per face): -off0; 0; -p.u;
# ee pp; -e.p; then the |x|^2 column, ee for the squared lengths.
_Z = 15
_COEF_REST = np.array(
    [
        [1, _Z],  # own plane: -off0
        *([_Z, _Z],) * 3,  # numerators
        *([5, _Z], [1, _Z], [11, _Z]),  # sides: -p.u
        *([12, 16], [13, 17], [14, 18]),  # squared lengths: ee pp, ee
        *([8, _Z], [9, _Z], [10, _Z]),  # e . (x - p): -e.p
    ]
)


class _Faces(NamedTuple):
    """What :func:`_scores` needs of each triangle ``tri[s]``, whatever ``x``.

    ``coef`` (s, 13, 5): rows of forms in :func:`_forms_basis`: the side of the
    triangle's own plane, then per face ``(p, q, x)`` its numerator ``-n . p``, the side
    ``n . (r - p)``, ``ee |x - p|^2`` and ``e . (x - p)`` (``n = e x (x - p)``,
    ``|n|^2 = ee |x - p|^2 - (e . (x - p))^2``); ``d0`` (s,): the origin's signed distance
    to the own plane, NaN for a flat triangle; ``ceiling`` (s,): that distance unsigned
    (``inf`` for a flat triangle), an upper bound of the signed epsilon of ``tri[s] + x``
    over every ``x`` (the own plane is one of the tetrahedron's faces whatever ``x``),
    bit for bit as :func:`_scores` computes that face.
    """

    coef: FloatArray
    d0: FloatArray
    ceiling: FloatArray

    def take(self, keep: NDArray[np.bool_]) -> _Faces:
        return _Faces(self.coef[keep], self.d0[keep], self.ceiling[keep])


def _faces(tri: FloatArray) -> _Faces:
    """:class:`_Faces` of the triangles ``tri`` (s, 3, 3), in a few array operations (the
    inner step runs on a few dozen triangles at a time: the operations' count is its cost).

    The caller holds ``np.errstate(invalid="ignore", divide="ignore")``: a flat triangle
    divides by zero.
    """
    s = tri.shape[0]
    d = tri.take(_D_HI, axis=1) - tri.take(_D_LO, axis=1)
    v = np.concatenate((d, tri), axis=1).reshape(s, 18)
    cross = v.take(_L1, axis=1) * v.take(_R2, axis=1)
    cross -= v.take(_L2, axis=1) * v.take(_R1, axis=1)
    w = np.concatenate((v, cross), axis=1).reshape(s, 11, 3)
    dots = np.einsum("sfi,sfi->sf", w.take(_DOT_L, axis=1), w.take(_DOT_R, axis=1))
    len0, off0 = np.sqrt(dots[:, 0]), dots[:, 1]
    ee = dots[:, 2:5]
    p = w.take(_P_ROWS, axis=1)  # p per face: b, a, a
    rows = np.concatenate((w, -w[:, 6:7], -2.0 * ee[..., None] * p), axis=1)
    rest = np.concatenate(
        (-dots, dots[:, 1:2], ee * dots.take(_PP, axis=1), np.zeros((s, 1)), ee),
        axis=1,
    )
    coef = np.empty((s, 13, 5))
    coef[:, :, :3] = rows.take(_COEF_XYZ, axis=1)
    coef[:, :, 3:] = rest.take(_COEF_REST, axis=1)
    dist0 = -off0 / len0
    ceiling = np.abs(dist0)
    np.copyto(ceiling, np.inf, where=np.isnan(ceiling))
    return _Faces(coef, np.where(len0 > 0, dist0, np.nan), ceiling)


def _replacement_scores(
    basis: FloatArray, tri: FloatArray, faces: _Faces | None = None
) -> FloatArray:
    """Signed epsilon of ``tri[s] + x_j`` for every group s and candidate j: (s, m).

    The same quantity as :func:`signed_epsilon`, organised so that every face through
    the new vertex ``x`` is linear in ``x`` (numerator, side) or quadratic (its normal's
    squared length, linear in ``basis``), so that one matrix product gives all of them;
    ``basis`` is :func:`_forms_basis` of the candidates, ``faces`` :func:`_faces` of
    ``tri`` when already known. A flat face or tetrahedron scores ``-inf``.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        return _scores(basis, _faces(tri) if faces is None else faces)


def _scores(basis: FloatArray, faces: _Faces) -> FloatArray:
    """:func:`_replacement_scores` from the triangles' :class:`_Faces`, under the caller's
    ``np.errstate(invalid="ignore", divide="ignore")``."""
    s, m = faces.coef.shape[0], basis.shape[1]
    forms = (faces.coef.reshape(-1, 5) @ basis).reshape(s, 13, m)
    num, side, sq, ex = forms[:, 1:4], forms[:, 4:7], forms[:, 7:10], forms[:, 10:13]
    # NaN marks a flat face (zero side or normal) until the end, where it becomes -inf:
    # it survives every minimum below, as -inf would.
    out = forms[:, 0] / np.abs(forms[:, 0])  # sign of x's side, NaN on the plane
    out *= faces.d0[:, None]
    len2 = ex * ex  # |e x (x - p)|^2 = ee |x - p|^2 - (e . (x - p))^2
    np.subtract(sq, len2, out=len2)
    np.copyto(len2, np.nan, where=len2 <= 0)
    np.sqrt(len2, out=len2)
    dist = np.abs(side)
    np.divide(side, dist, out=dist)
    dist *= num
    dist /= len2
    for face in range(3):
        np.minimum(out, dist[:, face], out=out)
    np.copyto(out, -np.inf, where=np.isnan(out))
    return np.asarray(out)


def _ascend(
    w: FloatArray,
    groups: NDArray[np.intp],
    feas: HandConstraints,
    max_rounds: int = _MAX_ROUNDS,
) -> tuple[NDArray[np.intp], FloatArray]:
    """Coordinate ascent of the signed epsilon, all groups at once.

    A slot is evaluated again only when the group changed since its last evaluation
    there: on an unchanged group the same replacement scores would give no gain. After
    ``_SETTLE_ROUNDS`` rounds only the best ``_CLIMBERS`` groups go on.
    """
    groups = groups.copy()
    s = groups.shape[0]
    basis = _forms_basis(w)
    score = signed_epsilon(w[groups])
    if feas.active:
        score = np.where(feas.groups(groups), score, -np.inf)
    version = np.zeros(s, dtype=np.intp)  # moves made by each group
    seen = np.full((s, 4), -1, dtype=np.intp)  # its version at each slot's last evaluation
    # A flat triangle divides by zero in _faces and _scores (NaN, then -inf).
    with np.errstate(invalid="ignore", divide="ignore"):
        for round_ in range(max_rounds):
            if round_ == _SETTLE_ROUNDS and s > _CLIMBERS:
                # After a few rounds the groups are sorted: only the best few climb on, the
                # others stay where they are (still local ascents, still in the ranking).
                rest = np.argsort(-score, kind="stable")[_CLIMBERS:]
                seen[rest] = version[rest, None]
            moved = False
            for slot in range(4):
                active = (seen[:, slot] != version).nonzero()[0]
                if not active.size:
                    continue
                members = groups[active][:, _OTHERS[slot]]
                tri = w[members]
                seen[active, slot] = version[active]
                # No replacement lifts a group above its three others' plane: a group
                # whose epsilon is that plane's distance already is not evaluated.
                faces = _faces(tri)
                keep = faces.ceiling > score[active] + 1e-12
                if not keep.all():
                    if not keep.any():
                        continue
                    active, members, faces = active[keep], members[keep], faces.take(keep)
                g = groups[active]
                rows = np.arange(len(active))
                val = _scores(basis, faces)
                val[rows[:, None], members] = -np.inf  # four distinct contacts
                if feas.active:
                    val = np.where(feas.replacements(g, slot), val, -np.inf)
                best = np.argmax(val, axis=1)  # first maximum: deterministic
                top = val[rows, best]
                gain = top > score[active] + 1e-12
                if gain.any():
                    idx = active[gain]
                    groups[idx, slot] = best[gain]
                    score[idx] = top[gain]
                    version[idx] += 1
                    moved = True
                    seen[idx, slot] = version[idx]
            if not moved:
                break
    return groups, score


_DIRECTIONS = _tetrahedron_directions(_SEED_ORIENTATIONS)  # fixed: computed once


def _seeds(
    w: FloatArray, extra: list[tuple[int, int, int, int]], feas: HandConstraints | None = None
) -> NDArray[np.intp]:
    unit = w / np.linalg.norm(w, axis=1, keepdims=True)
    dirs = _DIRECTIONS  # (s, 4, 3)
    seeds = np.argmax((dirs.reshape(-1, 3) @ unit.T).reshape(len(dirs), 4, -1), axis=2)
    if feas is not None and feas.spanned:
        # A reach (with the centre of mass inside, more so) leaves few groups feasible,
        # often none near the tetrahedron's seeds, and an ascent cannot leave an
        # infeasible start: seeds within reach, and the best feasible groups of a coarse
        # exhaustive search.
        seeds = np.vstack((_span_seeds(unit, feas, seeds), _coarse_seeds(w, feas)))
    if extra:
        seeds = np.vstack((seeds, np.array(extra, dtype=np.intp)))
    # A seed with a repeated contact is still a valid start: ascent separates them.
    # Distinct rows in lexicographic order (np.unique(axis=0)'s answer, at a tenth of
    # its cost on a few dozen rows).
    seeds = seeds[np.lexsort(seeds.T[::-1])]
    return np.asarray(seeds[np.concatenate(([True], np.any(seeds[1:] != seeds[:-1], axis=1)))])


# Under a reach: the best feasible groups among every group of this many candidates,
# evenly spread in angle about the centre of mass (C(20, 4) = 4845 groups, one to two
# milliseconds), seed the ascent too. With 16 (1820 groups), 4 of 96 random constrained
# sets stayed below 0.95 of the exhaustive optimum, one of them with no grasp; with 20, 1.
_COARSE = 20
_COARSE_SEEDS = 8
# Every group of four of range(_COARSE), ascending (lexicographic): those of range(n) are
# its rows whose last, largest entry is below n.
_GROUPS_OF_FOUR = np.array(list(itertools.combinations(range(_COARSE), 4)), dtype=np.intp)


def _coarse_seeds(w: FloatArray, feas: HandConstraints) -> NDArray[np.intp]:
    """The ``_COARSE_SEEDS`` groups of highest signed epsilon that meet ``feas`` among
    every group of four of ``_COARSE`` candidates spread evenly in angle about the centre
    of mass, best first (none when no such group is feasible)."""
    k = w.shape[0]
    direction = np.arctan2(feas.points[:, 1], feas.points[:, 0])  # about the centre of mass
    by_angle = np.argsort(direction, kind="stable")
    pick = by_angle[np.unique(np.linspace(0, k - 1, min(_COARSE, k)).round().astype(np.intp))]
    local = _GROUPS_OF_FOUR[_GROUPS_OF_FOUR[:, 3] < len(pick)]
    # The pair constraints from the picks' own distances (a table of n x n), then the
    # centre of mass on the groups that pass them only.
    gap = feas.points[pick][:, None, :] - feas.points[pick][None, :, :]
    pair = feas.pair_ok(np.einsum("abd,abd->ab", gap, gap))
    ok = np.ones(len(local), dtype=bool)
    for a, b in itertools.combinations(range(4), 2):
        ok &= pair[local[:, a], local[:, b]]
    if feas.com_inside:
        # The centre of mass is strictly inside the hull of four points when no gap
        # between their directions from it reaches a half turn (the exact test's answer
        # but for a rounding at the hull's edge, where a seed the ascent finds infeasible
        # scores -inf and is dropped).
        angle = np.sort(direction[pick][local[ok]], axis=1)
        gaps = np.diff(angle, axis=1, append=angle[:, :1] + 2.0 * np.pi)
        ok[ok] = gaps.max(axis=1) < np.pi
    groups = pick[local[ok]]
    with np.errstate(invalid="ignore", divide="ignore"):
        score = signed_epsilon(w[groups])
    return np.asarray(groups[np.argsort(-score, kind="stable")[:_COARSE_SEEDS]])


# The hand's reach: seeds drawn from discs of diameter max_span about this many
# candidates evenly spread over the boundary, each with this many of the tetrahedron's
# orientations (their four contacts are then within reach of each other from the start).
_SPAN_CENTRES = 8
_SPAN_ORIENTATIONS = _SEED_ORIENTATIONS // _SPAN_CENTRES


def _span_seeds(
    unit: FloatArray, feas: HandConstraints, seeds: NDArray[np.intp]
) -> NDArray[np.intp]:
    """Seeds within the hand's reach: the feasible ones of ``seeds``, then, about evenly
    spread candidates, the tetrahedron's seeds among the candidates within half the reach
    (any two of them within the reach). A seed with every contact out of reach of the
    others can never climb into it: replacements keep the group feasible."""
    k = unit.shape[0]
    keep = seeds[feas.groups(seeds)] if len(seeds) else seeds
    radius2 = feas.max_span2 / 4.0
    dirs = _DIRECTIONS[:_SPAN_ORIENTATIONS].reshape(-1, 3)
    out = [keep]
    for c in np.linspace(0, k - 1, _SPAN_CENTRES).round().astype(np.intp):
        gap = feas.points - feas.points[c]
        near = np.einsum("ij,ij->i", gap, gap) <= radius2
        if np.count_nonzero(near) < 4:
            continue
        score = dirs @ unit.T
        score[:, ~near] = -np.inf
        out.append(np.argmax(score.reshape(_SPAN_ORIENTATIONS, 4, -1), axis=2))
    # No more seeds than without a reach: the feasible ones of the usual seeds first.
    found = np.vstack(out)[:_SEED_ORIENTATIONS]
    # Nothing within reach anywhere: one infeasible seed, which scores -inf.
    return found if len(found) else seeds[:1]


def best_grasp(
    candidates: Candidates,
    points: FloatArray,
    *,
    min_contact_distance: float = 0.0,
    com_inside: bool = False,
    start: tuple[int, int, int, int] | None = None,
    max_span: float | None = None,
) -> BestOutcome:
    """The group of highest Ferrari-Canny epsilon among the candidates.

    Parameters
    ----------
    candidates : Candidates
    points : (k, 2) float64 array
        Contact positions of the candidates relative to the centre of mass (px), in the
        candidate order; used by the constraints.
    min_contact_distance : float
        Smallest allowed distance between any two contacts (px), e.g. the finger width.
    com_inside : bool
        Require the centre of mass strictly inside the quadrilateral of the contacts.
    start : tuple of 4 int, optional
        An extra starting group (e.g. the paper's first group).
    max_span : float, optional
        The hand's reach: largest distance between any two contacts (px).

    Returns
    -------
    BestOutcome
        ``group`` None when no group in force closure meeting the constraints was found.
    """
    w = np.asarray(candidates.wrench, dtype=np.float64)
    k = w.shape[0]
    if k < 4:
        return BestOutcome(None, 0.0)
    points = np.asarray(points, dtype=np.float64)
    extra = [start] if start is not None else []
    if k > _FINEST:
        # Beyond a few thousand candidates the boundary is denser than any finger can
        # use: an even subsample is searched instead, and its positions mapped back. The
        # seed's four are kept too, within _FINEST in all: the subsample is never cut again.
        picks = _even(candidates.index, _FINEST - 4 * len(extra))
        keep = _sorted_unique(np.concatenate((picks, *map(list, extra))))
        out = best_grasp(
            candidates.subset(keep),
            points[keep],
            min_contact_distance=min_contact_distance,
            com_inside=com_inside,
            start=None if start is None else _positions(keep, start),
            max_span=max_span,
        )
        return _remap(out, keep)
    feas = HandConstraints(points, min_contact_distance, com_inside, max_span)

    if k > _SUBSAMPLE:
        # Even subsample along the boundary (candidates sorted by boundary index).
        sub = _even(candidates.index, _SUBSAMPLE)
        sub_feas = HandConstraints(feas.points[sub], min_contact_distance, com_inside, max_span)
        sub_groups, sub_score = _ascend(w[sub], _seeds(w[sub], [], sub_feas), sub_feas, _SUB_ROUNDS)
        top = sub[sub_groups[np.argsort(-sub_score, kind="stable")[:_REFINE]]]
        seeds = np.vstack((top, np.array(extra, dtype=np.intp).reshape(-1, 4)))
        # The subsample's optima are a few candidates from the full set's: polishing them
        # takes a few rounds, and the creeping gains after that are below the rounding
        # of any real part's normals.
        groups, score = _ascend(w, seeds, feas, _POLISH_ROUNDS)
        # The subsample's other local optima stay in the ranking: a caller that ranks
        # by another criterion (the contact regions) gets more than the few refined.
        groups = np.vstack((groups, sub[sub_groups]))
        score = np.concatenate((score, sub_score))
    else:
        groups, score = _ascend(w, _seeds(w, extra, feas), feas)

    order = np.lexsort((np.arange(len(score)), -score))
    order = order[np.isfinite(score[order]) & (score[order] >= ROUNDING_EPSILON)]
    distinct: list[tuple[int, int, int, int]] = []
    seen: set[tuple[int, int, int, int]] = set()
    for i in order:
        a, b, c, d = sorted(int(v) for v in groups[i])
        g = (a, b, c, d)
        if len({a, b, c, d}) == 4 and g not in seen:
            seen.add(g)
            distinct.append(g)
    if not distinct:
        return BestOutcome(None, 0.0)
    tetra = w[np.array(distinct, dtype=np.intp)]
    closed = np.abs(null_signs(tetra).sum(axis=1)) == 4  # exact force closure
    eps = simplex_epsilon(tetra)
    ranked = tuple(
        (g, float(e))
        for g, e, ok in zip(distinct, eps, closed, strict=True)
        if ok and e >= ROUNDING_EPSILON
    )
    if not ranked:
        return BestOutcome(None, 0.0)
    return BestOutcome(ranked[0][0], ranked[0][1], ranked)


def _even(index: NDArray[np.intp], count: int) -> NDArray[np.intp]:
    """Positions of ``count`` candidates evenly spread along the boundary, ascending."""
    by_index = np.argsort(index, kind="stable")
    picks = np.linspace(0, len(index) - 1, count).round().astype(np.intp)
    return _sorted_unique(by_index[picks])


def _sorted_unique(values: NDArray[np.intp]) -> NDArray[np.intp]:
    """``np.unique`` of a small integer array (sorting: cheaper than its hashing here)."""
    out = np.sort(values)
    return out[np.concatenate(([True], out[1:] != out[:-1]))]


def _positions(
    keep: NDArray[np.intp], group: tuple[int, int, int, int]
) -> tuple[int, int, int, int]:
    a, b, c, d = (int(np.searchsorted(keep, g)) for g in group)
    return (a, b, c, d)


def _remap(out: BestOutcome, keep: NDArray[np.intp]) -> BestOutcome:
    def back(g: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        a, b, c, d = (int(keep[i]) for i in g)
        return (a, b, c, d)

    return BestOutcome(
        None if out.group is None else back(out.group),
        out.epsilon,
        tuple((back(g), e) for g, e in out.ranked),
    )


def region_scores(regions: FloatArray, groups: NDArray[np.intp]) -> FloatArray:
    """Region objective of each group: the smallest signed epsilon over every placement.

    Parameters
    ----------
    regions : (k, s, 3) float64 array
        For each candidate, the wrenches of the ``s`` places its finger may land
        (``dualgrasp._quality.region_samples``).
    groups : (g, 4) intp array
        Positions into the candidates.

    Returns
    -------
    (g,) float64 array
        ``min`` over the ``s ** 4`` placements of :func:`dualgrasp._closure.signed_epsilon`:
        positive exactly when every placement is in force closure (as floats), then the
        region epsilon of ``dualgrasp.region_epsilon``.
    """
    grid = _placements(regions.shape[1], 4)
    w = regions[groups[:, None, :], grid[None, :, :]]  # (g, s^4, 4, 3)
    return np.asarray(signed_epsilon(w).min(axis=1))


@lru_cache(maxsize=8)
def _placements(samples: int, fingers: int) -> NDArray[np.intp]:
    """Every placement of ``fingers`` fingers on ``samples`` places each:
    (samples ** fingers, fingers), the last finger fastest (read-only: made once)."""
    grid = np.stack(np.meshgrid(*[np.arange(samples)] * fingers, indexing="ij"), axis=-1).reshape(
        -1, fingers
    )
    grid.flags.writeable = False
    return grid


def region_reach(
    index: NDArray[np.intp], starts: NDArray[np.intp], max_rounds: int = _REGION_ROUNDS
) -> NDArray[np.intp]:
    """Positions of every candidate :func:`region_ascent` may look at from ``starts``.

    Each round moves a contact at most ``_REGION_NEAR`` places along the boundary and
    looks that far about it: within ``_REGION_NEAR`` times one more than the rounds of
    its start (all candidates when the ascent uses them all).
    """
    k = len(index)
    if k <= _REGION_POOL:
        return np.arange(k)
    by_index = np.argsort(index, kind="stable")
    rank = np.empty(k, dtype=np.intp)
    rank[by_index] = np.arange(k)
    span = _REGION_NEAR * (max_rounds + 1)
    near = rank[np.asarray(starts, dtype=np.intp).ravel(), None] + np.arange(-span, span + 1)
    return _sorted_unique(by_index[near.ravel() % k])


def region_ascent(
    regions: FloatArray,
    index: NDArray[np.intp],
    starts: NDArray[np.intp],
    feas: HandConstraints,
    max_rounds: int = _REGION_ROUNDS,
) -> tuple[NDArray[np.intp], FloatArray]:
    """Coordinate ascent of the region objective (:func:`region_scores`), all starts at once.

    Each of the four contacts in turn is replaced by the candidate that raises the
    group's smallest epsilon over all placements of its fingers most; a replacement is
    taken only when it raises it, so every group ends at least where it started.

    Parameters
    ----------
    regions : (k, s, 3) float64 array
        Wrenches of the places each candidate's finger may land.
    index : (k,) intp array
        Boundary index of each candidate (the pool of moves follows the boundary).
    starts : (g, 4) intp array
        Starting groups (positions into the candidates).
    feas : HandConstraints
        Constraints every group must keep meeting.

    Returns
    -------
    groups : (g, 4) intp array
    scores : (g,) float64 array
        Their region objective.
    """
    k, s, _ = regions.shape
    groups = np.array(starts, dtype=np.intp).reshape(-1, 4)
    score = region_scores(regions, groups)
    if feas.active:
        score = np.where(feas.groups(groups), score, -np.inf)
    by_index = np.argsort(index, kind="stable")
    rank = np.empty(k, dtype=np.intp)
    rank[by_index] = np.arange(k)
    coarse = np.arange(k)
    grid3 = _placements(s, 3)
    # A slot is evaluated again only when some group changed since its last evaluation
    # (a group's pool follows its own contacts, so a slot that moved is looked at again).
    moves, seen = 0, [-1] * 4
    for _ in range(max_rounds):
        moved = False
        for slot in range(4):
            if seen[slot] == moves:
                continue
            seen[slot] = moves
            # All groups at once: their pools joined, each group's own placements. A
            # contact moves along the boundary near where it is, or near where the same
            # contact of another climbing group is (the joined pool: a larger one, never
            # a worse answer), not anywhere.
            if k > _REGION_POOL:
                near = rank[groups[:, slot], None] + np.arange(-_REGION_NEAR, _REGION_NEAR + 1)
                pool = _sorted_unique(by_index[near.ravel() % k])
            else:
                pool = coarse
            others = groups[:, _OTHERS[slot]]  # (g, 3)
            tri = regions[others[:, None, :], grid3[None]]  # (g, s^3, 3, 3)
            g_count, t_count = tri.shape[0], tri.shape[1]
            basis = _forms_basis(regions[pool].reshape(-1, 3))
            val = _replacement_scores(basis, tri.reshape(-1, 3, 3))
            val = val.reshape(g_count, t_count, len(pool), s).min(axis=(1, 3))  # (g, pool)
            val[(pool[None, :, None] == others[:, None, :]).any(axis=2)] = -np.inf
            if feas.active:
                val = np.where(feas.replacements(groups, slot)[:, pool], val, -np.inf)
            best = np.argmax(val, axis=1)  # first maximum: deterministic
            top = val[np.arange(g_count), best]
            gain = top > score + 1e-12
            if gain.any():
                groups[gain, slot] = pool[best[gain]]
                score[gain] = top[gain]
                moved = True
                moves += 1
        if not moved:
            break
    return groups, score
