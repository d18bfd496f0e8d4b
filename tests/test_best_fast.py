"""The best-quality search (``dualgrasp/_best.py``) on small sets, against brute force.

Its own tests, fast (seconds): tens of candidates, so that the reference runs over every
group of four (``C(24, 4)`` = 10,626), with exact force closure from ``tests/reference.py``;
and planted sets whose optimum is known without any search (a regular tetrahedron of
wrenches around the others, see :func:`planted`), which reach the subsample-and-polish
path (over 200 candidates) and the one beyond 2000. ``tests/test_best.py`` keeps the
checks on rendered silhouettes with up to 80 candidates (its exhaustive reference takes
minutes) and the region search through the planner.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.typing import NDArray

from dualgrasp._best import (
    _faces,
    _forms_basis,
    _replacement_scores,
    best_grasp,
    region_ascent,
    region_reach,
    region_scores,
)
from dualgrasp._constraints import HandConstraints

from .reference import (
    ROUNDING_EPSILON,
    com_strictly_inside,
    exact_force_closure,
    face_epsilon,
    region_scores_float,
)
from .wrench_sets import as_candidates, half_space_wrenches, random_wrenches

FloatArray = NDArray[np.float64]


def meets(p: FloatArray, min_distance: float, com_inside: bool, max_span: float | None) -> bool:
    """The hand's constraints on four contact positions, written out (no HandConstraints)."""
    d = [float(np.hypot(*(p[a] - p[b]))) for a, b in itertools.combinations(range(4), 2)]
    if min(d) < min_distance * (1 - 1e-9):
        return False
    if max_span is not None and max(d) > max_span:
        return False
    return not com_inside or com_strictly_inside(p)


def brute_force(
    w: FloatArray,
    pts: FloatArray | None = None,
    min_distance: float = 0.0,
    com_inside: bool = False,
    max_span: float | None = None,
) -> tuple[float, tuple[int, ...] | None]:
    """Highest epsilon over every group of four in exact force closure meeting the
    constraints, and that group (positions, ascending); ``(0, None)`` when none is."""
    if len(w) < 4:
        return 0.0, None
    combos = np.array(list(itertools.combinations(range(len(w)), 4)), dtype=np.intp)
    g = w[combos]
    eps = face_epsilon(g)
    lam = np.stack([np.linalg.det(np.delete(g, i, axis=1)) * (-1) ** i for i in range(4)], 1)
    # Float signs only to skip what is plainly open; the answer is decided exactly.
    plausible = (np.all(lam > 0, axis=1) | np.all(lam < 0, axis=1)) & (eps >= ROUNDING_EPSILON)
    for i in np.argsort(-np.where(plausible, eps, -1.0), kind="stable"):
        if not plausible[i]:
            break
        group = combos[i]
        if pts is not None and not meets(pts[group], min_distance, com_inside, max_span):
            continue
        if exact_force_closure(w[group]):
            return float(eps[i]), tuple(int(v) for v in group)
    return 0.0, None


def check_outcome(out, w: FloatArray) -> None:  # type: ignore[no-untyped-def]
    """What BestOutcome promises whatever the set: ``ranked`` distinct ascending groups in
    exact force closure, each with its own epsilon, best first, the first one ``group``."""
    if out.group is None:
        assert out.epsilon == 0.0 and out.ranked == ()
        return
    assert out.ranked and out.ranked[0] == (out.group, out.epsilon)
    groups = [g for g, _ in out.ranked]
    assert len(set(groups)) == len(groups)
    last = np.inf
    for g, e in out.ranked:
        assert len(g) == 4 and list(g) == sorted(set(g))
        assert exact_force_closure(w[list(g)])
        assert e == pytest.approx(face_epsilon(w[list(g)][None])[0], rel=1e-9)
        assert ROUNDING_EPSILON <= e <= last
        last = e


# --------------------------------------------------------------------------- small random sets


@pytest.mark.parametrize("seed", range(4))
def test_best_reaches_the_brute_force_optimum_on_small_random_sets(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    at_optimum = 0
    for _ in range(6):
        c = as_candidates(random_wrenches(rng, int(rng.integers(6, 25))))
        out = best_grasp(c, np.zeros((len(c), 2)))
        opt, _ = brute_force(c.wrench)
        check_outcome(out, c.wrench)
        assert (out.group is None) == (opt == 0.0)
        assert out.epsilon >= 0.95 * opt
        assert out.epsilon <= opt + 1e-12  # nothing beats every group
        at_optimum += out.epsilon >= opt - 1e-12
    # A search that only finds some grasp would be below the optimum on most sets.
    assert at_optimum >= 5


def test_no_group_when_no_four_are_in_force_closure() -> None:
    """Forces that all push one way: no grasp, and fewer than four candidates: none."""
    rng = np.random.default_rng(3)
    c = as_candidates(half_space_wrenches(rng, 20))
    assert brute_force(c.wrench) == (0.0, None)
    out = best_grasp(c, np.zeros((len(c), 2)))
    assert out.group is None and out.epsilon == 0.0 and out.ranked == ()
    three = as_candidates(random_wrenches(rng, 3))
    assert best_grasp(three, np.zeros((3, 2))).group is None


def test_ranked_holds_several_optima_best_first() -> None:
    """The other local optima come back too (the planner re-ranks them by region)."""
    rng = np.random.default_rng(21)
    c = as_candidates(random_wrenches(rng, 24))
    out = best_grasp(c, np.zeros((len(c), 2)))
    check_outcome(out, c.wrench)
    assert len(out.ranked) >= 3


def test_a_start_group_is_never_lost() -> None:
    """The ascent only climbs: started at the brute-force optimum, that is the answer."""
    rng = np.random.default_rng(8)
    for _ in range(4):
        c = as_candidates(random_wrenches(rng, 18))
        opt, group = brute_force(c.wrench)
        assert group is not None
        out = best_grasp(c, np.zeros((len(c), 2)), start=(group[2], group[0], group[3], group[1]))
        assert out.group == group
        assert out.epsilon == pytest.approx(opt, rel=1e-12)


# --------------------------------------------------------------------------- constraints

CONSTRAINTS = [
    (30.0, False, None),
    (0.0, True, None),
    (20.0, True, None),
    (0.0, False, 60.0),
    (15.0, False, 70.0),
    (0.0, True, 80.0),
]


@pytest.mark.parametrize(("min_distance", "com_inside", "max_span"), CONSTRAINTS)
def test_constrained_best_against_brute_force(
    min_distance: float, com_inside: bool, max_span: float | None
) -> None:
    """Contacts at random places (px about the centre of mass): every group returned meets
    every constraint, a grasp is found exactly when one exists, and most sets reach the
    constrained optimum.

    Not every set: the ascent moves one contact at a time and a constraint can wall a
    group off from a better one (on such random sets, before the coarse seeds under a
    reach, down to 0.13 of the optimum with the centre of mass inside and an 80 px
    reach; with them 0.84 at worst over 96 sets; a real boundary's contacts are not
    scattered like these). What is asserted is the search's record on the sets drawn
    here, less one.
    """
    rng = np.random.default_rng(int(min_distance + 3 * com_inside + (max_span or 0)))
    found = at_optimum = 0
    for _ in range(8):
        c = as_candidates(random_wrenches(rng, 22))
        pts = rng.uniform(-60.0, 60.0, size=(len(c), 2))
        out = best_grasp(
            c, pts, min_contact_distance=min_distance, com_inside=com_inside, max_span=max_span
        )
        opt, _ = brute_force(c.wrench, pts, min_distance, com_inside, max_span)
        check_outcome(out, c.wrench)
        assert (out.group is None) == (opt == 0.0)
        for g, _ in out.ranked:
            assert meets(pts[list(g)], min_distance, com_inside, max_span)
        assert out.epsilon <= opt + 1e-12
        found += out.group is not None
        at_optimum += out.group is not None and out.epsilon >= 0.95 * opt
    assert found >= 5  # the constraints leave grasps: the check is not vacuous
    # Measured: 8 of 8 on every case but the centre of mass inside an 80 px reach, 7.
    assert at_optimum >= found - 2


def test_a_reach_that_excludes_the_free_optimum() -> None:
    """The free optimum's contacts are farther apart than the hand reaches: the answer is
    another group, within reach, found whenever one exists, mostly the constrained optimum."""
    rng = np.random.default_rng(41)
    done = at_optimum = 0
    for _ in range(12):
        c = as_candidates(random_wrenches(rng, 20))
        pts = rng.uniform(-60.0, 60.0, size=(len(c), 2))
        _, free = brute_force(c.wrench)
        assert free is not None
        p = pts[list(free)]
        span = max(float(np.hypot(*(p[a] - p[b]))) for a, b in itertools.combinations(range(4), 2))
        reach = 0.9 * span
        opt, _ = brute_force(c.wrench, pts, 0.0, False, reach)
        out = best_grasp(c, pts, max_span=reach)
        assert (out.group is None) == (opt == 0.0)
        if opt == 0.0:
            continue
        assert out.group is not None and out.group != free
        assert meets(pts[list(out.group)], 0.0, False, reach)
        done += 1
        at_optimum += out.epsilon >= 0.95 * opt
    assert done >= 5
    assert at_optimum >= done - 2


def test_nothing_within_reach() -> None:
    """A reach shorter than any two contacts' distance: no group, not an error."""
    rng = np.random.default_rng(5)
    c = as_candidates(random_wrenches(rng, 12))
    pts = np.column_stack((np.arange(len(c)) * 50.0, np.zeros(len(c))))
    out = best_grasp(c, pts, max_span=10.0)
    assert out.group is None and out.ranked == ()


# --------------------------------------------------------------------------- planted optima

# A regular tetrahedron inscribed in the sphere of radius R about the origin: its faces are
# R / 3 from the origin. Every other wrench of a planted set lies strictly inside it, so
# the hull of any four wrenches lies inside it and no group's epsilon reaches R / 3 but
# its own (a hull with an inner point misses the points where the inscribed ball touches
# the faces through the vertex it replaces): the unique optimum, known without a search.
_TETRA = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64) / np.sqrt(3)


def planted(rng: np.random.Generator, k: int, radius: float = 1.0) -> tuple[FloatArray, list[int]]:
    """``k`` wrenches: a randomly turned regular tetrahedron at random rows, the others
    convex combinations of its vertices shrunk by 10 % to the origin (strictly inside)."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    vertices = radius * _TETRA @ q.T
    inner = 0.9 * rng.dirichlet(np.ones(4), size=k - 4) @ vertices
    rows = sorted(rng.choice(k, 4, replace=False).tolist())
    w = np.empty((k, 3))
    w[rows] = vertices
    w[np.setdiff1d(np.arange(k), rows)] = inner
    return w, rows


def positions(c, rows: list[int]) -> tuple[int, ...]:  # type: ignore[no-untyped-def]
    """Positions in the candidate order of the input rows ``rows``."""
    return tuple(sorted(int(np.flatnonzero(c.index == r)[0]) for r in rows))


def test_planted_optimum_on_a_small_set_matches_brute_force() -> None:
    """The construction itself, against the brute force: the planted group, at R / 3."""
    rng = np.random.default_rng(2)
    w, rows = planted(rng, 16, radius=0.8)
    c = as_candidates(w)
    opt, group = brute_force(c.wrench)
    assert group == positions(c, rows)
    assert opt == pytest.approx(0.8 / 3, rel=1e-12)
    out = best_grasp(c, np.zeros((len(c), 2)))
    assert out.group == group and out.epsilon == pytest.approx(opt, rel=1e-12)


@pytest.mark.parametrize("k", [150, 450, 1500])
def test_planted_optimum_found_through_the_subsample(k: int) -> None:
    """Up to 200 candidates searched whole; beyond, an even subsample of 200 first, then
    the best few polished on every candidate: the planted group is found either way."""
    rng = np.random.default_rng(k)
    w, rows = planted(rng, k)
    c = as_candidates(w)
    out = best_grasp(c, np.zeros((len(c), 2)))
    assert out.group == positions(c, rows)
    assert out.epsilon == pytest.approx(1 / 3, rel=1e-12)
    check_outcome(out, c.wrench)


def test_beyond_2000_candidates_the_start_is_kept_and_mapped_back() -> None:
    """Beyond 2000 candidates an even subsample is searched; the start's four are kept in
    it and every group comes back in the full set's positions (the planted group, given
    as the start, is the answer; the set's other groups are checked at their positions)."""
    rng = np.random.default_rng(2600)
    w, rows = planted(rng, 2600)
    c = as_candidates(w)
    want = positions(c, rows)
    out = best_grasp(c, np.zeros((len(c), 2)), start=(want[3], want[1], want[0], want[2]))
    assert out.group == want
    assert out.epsilon == pytest.approx(1 / 3, rel=1e-12)
    assert len(out.ranked) > 1
    check_outcome(out, c.wrench)


def test_beyond_2000_candidates_without_a_start() -> None:
    """Without a start the groups found are still the full set's positions: each one's
    epsilon is its own there (a group mapped wrongly would be some other tetrahedron)."""
    rng = np.random.default_rng(2300)
    c = as_candidates(random_wrenches(rng, 2300))
    out = best_grasp(c, np.zeros((len(c), 2)))
    assert out.group is not None
    check_outcome(out, c.wrench)
    # At least the optimum of an even subsample (a lower bound of the set's optimum).
    sub = np.sort(np.argsort(c.index)[np.linspace(0, len(c) - 1, 20).round().astype(int)])
    opt, _ = brute_force(c.wrench[sub])
    assert out.epsilon >= 0.95 * opt


# --------------------------------------------------------------------------- the inner step


def test_replacement_scores_are_the_signed_epsilon_of_each_group() -> None:
    """The one-product form of the best search's inner step against the plain formula
    (``tests/reference.py``'s face distances, signed), flat tetrahedra included."""
    rng = np.random.default_rng(11)
    w = random_wrenches(rng, 60)
    w[5] = w[4]  # a repeated wrench: flat tetrahedra through both
    w[7] = 0.5 * (w[2] + w[3])  # three collinear wrenches
    tri = w[rng.integers(0, 60, size=(9, 3))]
    tri[0] = w[[2, 3, 7]]  # a flat triangle (as reals)
    val = _replacement_scores(_forms_basis(w), tri)
    assert val.shape == (9, 60)
    checked = 0
    for s in range(9):
        for j in range(60):
            g = np.vstack((tri[s], w[j]))
            normal_dist = []
            for skip in range(4):
                a, b, c = (g[i] for i in range(4) if i != skip)
                n = np.cross(b - a, c - a)
                side = float(n @ (g[skip] - a))
                if np.linalg.norm(n) < 1e-9 or abs(side) < 1e-9:
                    normal_dist.append(-np.inf)
                else:
                    normal_dist.append(-float(n @ a) * np.sign(side) / np.linalg.norm(n))
            expected = min(normal_dist)
            # A flat tetrahedron's value is rounding (the search masks a group's own
            # contacts, and a flat group is never in force closure): not compared.
            if np.isfinite(expected):
                assert val[s, j] == pytest.approx(expected, rel=1e-9, abs=1e-12)
                checked += 1
    assert checked > 300
    # An exactly flat triangle scores -inf against every candidate.
    flat = _replacement_scores(_forms_basis(w), np.array([[w[1], w[1], w[2]]]))
    assert np.all(flat == -np.inf)


def test_face_ceiling_bounds_every_replacement() -> None:
    """The bound the ascent prunes with: no fourth wrench lifts a triangle's group above
    the origin's distance to the triangle's own plane (a face whatever the fourth), and a
    flat triangle bounds nothing."""
    rng = np.random.default_rng(12)
    w = random_wrenches(rng, 80)
    tri = w[np.array([rng.choice(80, 3, replace=False) for _ in range(40)])]
    tri[0] = w[[3, 3, 5]]
    with np.errstate(invalid="ignore", divide="ignore"):
        ceiling = _faces(tri).ceiling
    val = _replacement_scores(_forms_basis(w), tri)
    assert ceiling[0] == np.inf
    for s in range(1, 40):
        a, b, c = tri[s]
        n = np.cross(b - a, c - a)
        assert ceiling[s] == pytest.approx(abs(float(n @ a)) / np.linalg.norm(n), rel=1e-9)
        assert np.all(val[s] <= ceiling[s])
    # Some candidate reaches it: the bound is the own plane's, not a looser one.
    assert np.sum(np.isclose(val.max(axis=1)[1:], ceiling[1:], rtol=1e-12)) >= 1


# --------------------------------------------------------------------------- the region search


# docs/robust.md: region_ascent runs "two rounds: each contact in turn moves to the
# candidate within 4 candidates of it along the boundary"; up to 32 candidates, to any.
_REGION_ROUNDS, _REGION_NEAR, _REGION_POOL = 2, 4, 32


def random_regions(rng: np.random.Generator, k: int, s: int) -> FloatArray:
    """(k, s, 3): each candidate's ``s`` placements, unit normals near each other."""
    base = rng.uniform(0, 2 * np.pi, k)
    ang = base[:, None] + rng.normal(scale=0.05, size=(k, s))
    tau = rng.uniform(-1, 1, k)[:, None] + rng.normal(scale=0.05, size=(k, s))
    return np.stack((np.cos(ang), np.sin(ang), tau), axis=-1)


def test_region_scores_against_every_placement() -> None:
    """The region objective of every group of a small set against the float reference
    (each placement's null signs by ``numpy.linalg.det``, its face distances)."""
    rng = np.random.default_rng(4)
    k, s = 9, 3
    regions = random_regions(rng, k, s)
    wrench = regions.reshape(-1, 3)
    placed = np.arange(k * s).reshape(k, s)
    ref, groups = region_scores_float(wrench, placed)
    got = region_scores(regions, groups)
    assert np.any(ref > 0) and np.any(got < 0)  # both kinds of groups
    assert np.allclose(np.maximum(got, 0.0), ref, rtol=1e-9, atol=1e-12)
    # Negative exactly when some placement is out of force closure.
    assert np.array_equal(got > 1e-9, ref > 1e-9)


def brute_local_gain(
    regions: FloatArray, group: NDArray[np.intp], score: float, pool: list[int], feas
) -> float:  # type: ignore[no-untyped-def]
    """The largest gain of one replacement of one contact of ``group`` by a candidate of
    ``pool`` (distinct contacts, constraints met), by the region objective itself."""
    best = -np.inf
    for slot in range(4):
        for j in pool:
            if j in group:
                continue
            g = group.copy()
            g[slot] = j
            if feas.active and not feas.groups(g[None])[0]:
                continue
            best = max(best, float(region_scores(regions, g[None])[0]) - score)
    return best


@pytest.mark.parametrize("min_distance", [0.0, 25.0])
def test_region_ascent_ends_at_local_optima_of_the_region_objective(min_distance: float) -> None:
    """Up to 32 candidates every candidate is a move: run to convergence, each group is
    one no single replacement improves (by brute force over every candidate), scored by
    its own region objective, never below its start, within the constraints."""
    rng = np.random.default_rng(31 + int(min_distance))
    k, s = 20, 2
    regions = random_regions(rng, k, s)
    pts = rng.uniform(-60, 60, size=(k, 2))
    feas = HandConstraints(pts, min_distance, False)
    starts = np.array([rng.choice(k, 4, replace=False) for _ in range(5)])
    if feas.active:
        starts = starts[feas.groups(starts)]
    assert len(starts) >= 2
    before = region_scores(regions, starts)
    groups, score = region_ascent(regions, np.arange(k)[::-1].copy(), starts, feas, max_rounds=50)
    assert np.allclose(score, region_scores(regions, groups), rtol=1e-9, atol=1e-12)
    assert np.all(score >= before)
    assert np.any(score > before + 1e-9)  # some group climbed: the check is not vacuous
    for g, v in zip(groups, score, strict=True):
        assert len(set(g.tolist())) == 4
        assert feas.groups(g[None])[0]
        assert brute_local_gain(regions, g, float(v), list(range(k)), feas) <= 1e-12


def test_region_ascent_over_32_candidates_moves_along_the_boundary() -> None:
    """Beyond 32 candidates a contact moves only among the 4 nearest it along the
    boundary on either side: run to convergence, no such move improves a group, and
    after the default rounds every contact is within region_reach of its start."""
    rng = np.random.default_rng(17)
    k, s = 60, 2
    regions = random_regions(rng, k, s)
    index = rng.permutation(3 * k)[:k]  # boundary indices, not in candidate order
    rank = np.empty(k, dtype=np.intp)
    rank[np.argsort(index)] = np.arange(k)
    by_rank = np.argsort(index)
    feas = HandConstraints(np.zeros((k, 2)), 0.0, False)
    starts = np.array([np.sort(rng.choice(k, 4, replace=False)) for _ in range(4)])
    groups, score = region_ascent(regions, index, starts, feas, max_rounds=60)
    assert np.allclose(score, region_scores(regions, groups), rtol=1e-9, atol=1e-12)
    for g, v in zip(groups, score, strict=True):
        for slot in range(4):
            near = [
                int(by_rank[(rank[g[slot]] + d) % k])
                for d in range(-_REGION_NEAR, _REGION_NEAR + 1)
            ]
            for j in near:
                if j in g:
                    continue
                h = g.copy()
                h[slot] = j
                assert region_scores(regions, h[None])[0] <= v + 1e-12
    # One round: each contact moves to a candidate at most 4 places along the boundary
    # (wrapping) from the contact of the same slot of some group: the groups climb at
    # once on their pools joined (so not only near its own contact, as docs/robust.md
    # reads; with one group, near its own).
    one, _ = region_ascent(regions, index, starts, feas, max_rounds=1)
    for slot in range(4):
        step = (rank[one[:, slot], None] - rank[starts[None, :, slot]]) % k
        assert np.all(np.minimum(step, k - step).min(axis=1) <= _REGION_NEAR)
    assert np.any(one != starts)
    for start in starts:
        alone, _ = region_ascent(regions, index, start[None], feas, max_rounds=1)
        step = (rank[alone[0]] - rank[start]) % k
        assert np.all(np.minimum(step, k - step) <= _REGION_NEAR)
    # The default rounds stay within what region_reach names.
    short, _ = region_ascent(regions, index, starts, feas)
    reach = set(region_reach(index, starts).tolist())
    assert set(short.ravel().tolist()) <= reach
    assert np.any(short != starts)


def test_region_reach_names_the_boundary_windows_of_the_starts() -> None:
    """Every candidate within ``_REGION_NEAR * (rounds + 1)`` places along the boundary
    (both ways round, wrapping) of some start's contact; all of them up to 32."""
    rng = np.random.default_rng(9)
    k = 90
    index = rng.permutation(200)[:k]
    starts = np.array([[0, 5, 40, 77], [3, 5, 60, 89]])
    by_rank = np.argsort(index)
    rank = {int(p): r for r, p in enumerate(by_rank)}
    for rounds in (1, _REGION_ROUNDS, 3):
        span = _REGION_NEAR * (rounds + 1)
        want = {
            int(by_rank[(rank[int(p)] + d) % k])
            for p in starts.ravel()
            for d in range(-span, span + 1)
        }
        got = region_reach(index, starts, rounds)
        assert got.tolist() == sorted(want)
    small = rng.permutation(50)[:_REGION_POOL]
    assert region_reach(small, np.array([[0, 1, 2, 3]])).tolist() == list(range(_REGION_POOL))


@pytest.mark.parametrize("seed", range(6))
def test_region_ascent_reads_only_the_candidates_region_reach_names(seed: int) -> None:
    # The planner places only the candidates region_reach names: the climb must give
    # the same groups when every other candidate's placements are NaN.
    rng = np.random.default_rng(seed)
    k, s = 300, 3
    regions = rng.normal(size=(k, s, 3))
    regions[..., :2] /= np.linalg.norm(regions[..., :2], axis=-1, keepdims=True)
    index = rng.permutation(4 * k)[:k]
    starts = np.sort(rng.choice(k, size=(2, 4), replace=False), axis=1)
    feas = HandConstraints(np.zeros((k, 2)), 0.0, False)
    full = region_ascent(regions, index, starts, feas)
    sparse = np.full_like(regions, np.nan)
    reach = region_reach(index, starts)
    sparse[reach] = regions[reach]
    assert len(reach) < k
    lazy = region_ascent(sparse, index, starts, feas)
    assert np.array_equal(full[0], lazy[0]) and np.array_equal(full[1], lazy[1])
    assert np.any(full[0] != starts)  # the climb moved: the check is not vacuous


# --------------------------------------------------------------------------- the seeds


def test_the_seeds_are_32_orientations_of_a_regular_tetrahedron() -> None:
    """docs/robust.md: "seeds from 32 fixed orientations of a regular tetrahedron in
    wrench space": unit vertices 109.47 degrees apart (dot products -1/3) about the
    origin, each orientation a rotation of the others (same handedness), all distinct."""
    from dualgrasp._best import _DIRECTIONS, _tetrahedron_directions

    d = _DIRECTIONS
    assert d.shape == (32, 4, 3)
    assert np.allclose(np.linalg.norm(d, axis=2), 1.0, atol=1e-12)
    gram = np.einsum("sai,sbi->sab", d, d)
    assert np.allclose(gram, np.where(np.eye(4, dtype=bool), 1.0, -1 / 3), atol=1e-12)
    assert np.allclose(d.sum(axis=1), 0.0, atol=1e-12)
    hand = np.linalg.det(d[:, :3])
    assert np.allclose(hand, hand[0], atol=1e-12)
    assert len({tuple(np.round(x.ravel(), 6)) for x in d}) == 32
    # Spread, not 32 copies of nearly one: some vertex of every pair of orientations
    # is more than 10 degrees from the other's nearest.
    nearest = np.einsum("sai,tbi->stab", d, d).max(axis=3).min(axis=2)
    off = ~np.eye(32, dtype=bool)
    assert np.all(nearest[off] < np.cos(np.radians(10)))
    again = _tetrahedron_directions(32)
    assert np.array_equal(again, d)  # fixed: the search is deterministic


def test_the_seeds_are_the_candidates_nearest_each_vertex() -> None:
    """Each seed holds, for one orientation, the candidate whose unit wrench is nearest
    each of its four vertices; the rows distinct and in lexicographic order, the extra
    start among them."""
    from dualgrasp._best import _DIRECTIONS, _seeds

    rng = np.random.default_rng(14)
    w = random_wrenches(rng, 50) * rng.uniform(0.5, 2.0, size=(50, 1))  # not unit
    extra = (3, 9, 27, 44)
    seeds = _seeds(w, [extra])
    unit = w / np.linalg.norm(w, axis=1, keepdims=True)
    want = {tuple(int(np.argmax(unit @ v)) for v in orient) for orient in _DIRECTIONS}
    want.add(extra)
    assert {tuple(int(x) for x in r) for r in seeds} == want
    rows = [tuple(r) for r in seeds.tolist()]
    assert rows == sorted(set(rows))


def test_span_seeds_start_within_reach() -> None:
    """With a reach, every seed's contacts are within it of each other (they are drawn
    from discs of half the reach about candidates spread along the boundary, at most 32,
    and the coarse search's best feasible groups, at most 8); with nothing within reach,
    one seed (which then scores -inf)."""
    from dualgrasp._best import _seeds

    rng = np.random.default_rng(15)
    k = 120
    w = random_wrenches(rng, k)
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    pts = np.column_stack((100 * np.cos(ang), 60 * np.sin(ang)))  # along an outline
    for reach in (40.0, 90.0):
        feas = HandConstraints(pts, 0.0, False, reach)
        seeds = _seeds(w, [], feas)
        assert 8 <= len(seeds) <= 40
        for g in seeds:
            p = pts[g]
            d = np.linalg.norm(p[:, None] - p[None], axis=-1)
            assert d.max() <= reach + 1e-9
        # Drawn about candidates spread over the whole outline, not one place.
        centres = np.angle(np.exp(1j * ang[seeds]).mean(axis=1))
        assert np.ptp(np.unwrap(np.sort(centres))) > np.pi
    far = HandConstraints(pts * 100, 0.0, False, 1.0)
    assert len(_seeds(w, [], far)) == 1


def _signed_epsilon_reference(g: FloatArray) -> float:
    """Signed distance from the origin to the nearest face plane of one tetrahedron
    (4, 3): positive when the origin is inside it (every face's plane leaves the origin
    on the side of the opposite vertex), negative when outside."""
    signs, dists = [], []
    for skip in range(4):
        a, b, c = (g[i] for i in range(4) if i != skip)
        n = np.cross(b - a, c - a)
        side_origin, side_vertex = -float(n @ a), float(n @ (g[skip] - a))
        dists.append(abs(side_origin) / float(np.linalg.norm(n)))
        signs.append(side_origin * side_vertex > 0)
    d = min(dists)
    return d if all(signs) else -d


@pytest.mark.parametrize(
    ("k", "com_inside", "max_span"),
    [(20, False, 70.0), (20, True, 90.0), (20, True, 120.0), (12, True, 120.0), (12, False, 90.0)],
)
def test_coarse_seeds_are_the_best_feasible_groups(
    k: int, com_inside: bool, max_span: float
) -> None:
    """On a set of 20 candidates or fewer the coarse search looks at every group of four:
    its seeds are the feasible ones (the constraints written out) of highest signed
    epsilon, best first, as many as there are up to 8."""
    from dualgrasp._best import _coarse_seeds

    rng = np.random.default_rng(int(max_span) + com_inside + k)
    w = random_wrenches(rng, k)
    pts = rng.uniform(-60.0, 60.0, size=(k, 2))
    seeds = _coarse_seeds(w, HandConstraints(pts, 5.0, com_inside, max_span))
    scored = sorted(
        (
            (-_signed_epsilon_reference(w[list(g)]), g)
            for g in itertools.combinations(range(k), 4)
            if meets(pts[list(g)], 5.0, com_inside, max_span)
        ),
    )
    assert len(scored) >= 8  # the constraints leave more than the seeds: not vacuous
    assert len(seeds) == 8
    got = [-_signed_epsilon_reference(w[g]) for g in seeds]
    for g in seeds:
        assert meets(pts[g], 5.0, com_inside, max_span)
    np.testing.assert_allclose(got, [v for v, _ in scored[:8]], rtol=1e-9, atol=1e-12)


def test_coarse_seeds_spread_in_angle_and_none_when_nothing_is_feasible() -> None:
    """Over 20 candidates the coarse search takes 20 spread evenly in angle about the
    centre of mass: every seed's contacts come from those, whatever their order in the
    set; with a reach shorter than any two contacts' distance there is no seed."""
    from dualgrasp._best import _coarse_seeds

    rng = np.random.default_rng(8)
    k = 80
    ang = rng.permutation(np.linspace(0.0, 2 * np.pi, k, endpoint=False))
    pts = np.column_stack((50 * np.cos(ang), 50 * np.sin(ang)))
    w = random_wrenches(rng, k)
    seeds = _coarse_seeds(w, HandConstraints(pts, 0.0, True, 100.0))
    assert len(seeds) == 8
    by_angle = np.argsort(np.arctan2(pts[:, 1], pts[:, 0]), kind="stable")
    # 20 of the 80 by angle: the first, the last and 18 evenly between.
    picks = set(by_angle[np.linspace(0, k - 1, 20).round().astype(int)].tolist())
    assert len(picks) == 20
    assert set(seeds.ravel().tolist()) <= picks
    assert len(_coarse_seeds(w, HandConstraints(pts, 0.0, False, 1.0))) == 0


# --------------------------------------------------------------------------- the large paths


def even_positions(c, count: int) -> set[int]:  # type: ignore[no-untyped-def]
    """Positions of ``count`` candidates evenly spread along the boundary (by index)."""
    by_index = np.argsort(c.index, kind="stable")
    return {int(by_index[i]) for i in np.linspace(0, len(c) - 1, count).round().astype(int)}


def test_over_200_candidates_the_subsample_is_200_and_three_are_polished() -> None:
    """docs/robust.md: "for large boundaries three rounds on a 200-point subsample first
    and the best three polished on all candidates": every group ranked lies on the even
    200-point subsample, but for the polished ones (at most three), which leave it."""
    rng = np.random.default_rng(600)
    c = as_candidates(random_wrenches(rng, 600))
    c = c.subset(np.arange(len(c)))
    sub = even_positions(c, 200)
    out = best_grasp(c, np.zeros((len(c), 2)))
    check_outcome(out, c.wrench)
    off = [g for g, _ in out.ranked if not set(g) <= sub]
    assert 1 <= len(off) <= 3
    assert out.group in off  # the best is a polished one
    assert len(out.ranked) - len(off) >= 5  # the subsample's optima stay ranked


def test_beyond_2000_candidates_only_an_even_2000_are_searched() -> None:
    """docs/robust.md: "at most 2000" candidates: every group found lies on the even
    subsample of 2000 less the start's four, or is the start's."""
    rng = np.random.default_rng(3000)
    w, rows = planted(rng, 3000)
    c = as_candidates(w)
    want = positions(c, rows)
    out = best_grasp(c, np.zeros((len(c), 2)), start=want)
    allowed = even_positions(c, 2000 - 4) | set(want)
    for g, _ in out.ranked:
        assert set(g) <= allowed
    assert out.group == want
    plain = best_grasp(c, np.zeros((len(c), 2)))
    allowed = even_positions(c, 2000)
    assert plain.ranked and all(set(g) <= allowed for g, _ in plain.ranked)


def test_after_three_rounds_only_the_best_eight_groups_climb_on() -> None:
    """docs/robust.md: "after three rounds only the best eight groups climb on". Each
    group's climb depends on no other's, so: after 30 rounds the best eight of round 3
    are where each alone climbs from there, and every other is where round 3 left it,
    though some of those could still climb (the limit bites: the check is not vacuous)."""
    from dualgrasp._best import _ascend, _seeds

    rng = np.random.default_rng(77)
    w = random_wrenches(rng, 160)
    feas = HandConstraints(np.zeros((160, 2)), 0.0, False)
    seeds = _seeds(w, [], feas)
    assert len(seeds) > 8
    after3, score3 = _ascend(w, seeds, feas, 3)
    final, _ = _ascend(w, seeds, feas, 30)
    top = np.argsort(-score3, kind="stable")[:8]
    rest = np.setdiff1d(np.arange(len(seeds)), top)
    alone = {int(i): _ascend(w, after3[i][None], feas, 27)[0][0] for i in range(len(seeds))}
    for i in top:
        assert np.array_equal(final[i], alone[int(i)])
    assert np.array_equal(final[rest], after3[rest])
    assert sum(not np.array_equal(alone[int(i)], after3[i]) for i in rest) >= 2


def test_the_subsample_climbs_three_rounds() -> None:
    """docs/robust.md: "three rounds on a 200-point subsample first": the subsample's
    groups in the ranking are those three rounds of ascent end on (mapped to the full
    set), though some would climb further."""
    from dualgrasp._best import _ascend, _seeds

    rng = np.random.default_rng(601)
    c = as_candidates(random_wrenches(rng, 600))
    sub = np.array(sorted(even_positions(c, 200)))
    feas = HandConstraints(np.zeros((200, 2)), 0.0, False)
    seeds = _seeds(c.wrench[sub], [], feas)
    three, _ = _ascend(c.wrench[sub], seeds, feas, 3)
    four, _ = _ascend(c.wrench[sub], seeds, feas, 4)
    mapped = {tuple(sorted(int(v) for v in sub[g])) for g in three}
    out = best_grasp(c, np.zeros((len(c), 2)))
    on_sub = [g for g, _ in out.ranked if set(g) <= set(sub.tolist())]
    assert len(on_sub) >= 5
    assert set(on_sub) <= mapped
    assert any(not np.array_equal(a, b) for a, b in zip(three, four, strict=True))


def test_four_candidates_are_enough() -> None:
    """Exactly four candidates in force closure: that group (three: never a group)."""
    rng = np.random.default_rng(4)
    w, _ = planted(rng, 4, radius=0.5)
    c = as_candidates(w)
    out = best_grasp(c, np.zeros((4, 2)))
    assert out.group == (0, 1, 2, 3) and out.epsilon == pytest.approx(0.5 / 3, rel=1e-12)
    assert best_grasp(c.subset(np.arange(3)), np.zeros((3, 2))).group is None
