"""The search against the literal Appendix, and every group against exact force closure."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualgrasp import (
    InvalidParameterError,
    cross_condition,
    ferrari_canny_epsilon,
    is_force_closure,
    polygon_condition,
    search_grasp,
)
from dualgrasp._closure import det_sign, null_signs

from .reference import _Duals, appendix_search, det_sign_reference, exact_force_closure
from .wrench_sets import (
    as_candidates,
    first_grasp_at,
    half_space_wrenches,
    lattice_wrenches,
    random_wrenches,
)


def check_against_appendix(wrench: np.ndarray, margin: float = 0.0) -> None:
    cands = as_candidates(wrench)
    group, condition, tested = appendix_search(cands.wrench, margin=margin)
    out = search_grasp(cands, margin=margin)
    assert out.tested == tested
    assert out.group == group
    assert out.condition == condition
    assert out.tested_positive + out.tested_negative == tested
    assert out.tested_positive == int(np.count_nonzero(cands.sign[:tested] > 0))
    if out.group is not None:
        w = cands.wrench[list(out.group)]
        assert exact_force_closure(w)
        assert ferrari_canny_epsilon(w) >= margin
        assert out.group[-1] == tested - 1


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(4, 40))
def test_random_sets_match_appendix(seed: int, k: int) -> None:
    check_against_appendix(random_wrenches(np.random.default_rng(seed), k))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(4, 30))
def test_no_grasp_sets_match_appendix(seed: int, k: int) -> None:
    w = half_space_wrenches(np.random.default_rng(seed), k)
    cands = as_candidates(w)
    out = search_grasp(cands)
    assert out.group is None and out.tested == len(cands)
    check_against_appendix(w)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(4, 28))
def test_degenerate_lattice_sets_match_appendix(seed: int, k: int) -> None:
    """Axis-aligned normals give collinear and coincident dual points, as a square does."""
    check_against_appendix(lattice_wrenches(np.random.default_rng(seed), k))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(5, 40))
def test_late_grasp_matches_appendix(seed: int, k: int) -> None:
    w = first_grasp_at(np.random.default_rng(seed), k)
    cands = as_candidates(w)
    group, _, tested = appendix_search(cands.wrench)
    out = search_grasp(cands)
    assert (out.group, out.tested) == (group, tested)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    k=st.integers(4, 30),
    margin=st.sampled_from([0.01, 0.05, 0.1, 0.2]),
)
def test_margin_matches_appendix_with_margin(seed: int, k: int, margin: float) -> None:
    check_against_appendix(random_wrenches(np.random.default_rng(seed), k), margin)


def test_duplicates_and_opposites() -> None:
    base = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -0.5], [-1.0, 0.0, 0.5], [0.0, -1.0, -0.5]])
    w = np.vstack((base, base, -base[:2]))
    check_against_appendix(w)


def test_fewer_than_four_candidates() -> None:
    cands = as_candidates(random_wrenches(np.random.default_rng(1), 3))
    out = search_grasp(cands)
    assert out.group is None and out.tested == 3


def test_margin_out_of_range() -> None:
    cands = as_candidates(random_wrenches(np.random.default_rng(1), 6))
    with pytest.raises(InvalidParameterError):
        search_grasp(cands, margin=1.0)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), lattice=st.booleans())
def test_conditions_agree_with_geometry_and_exact_closure(seed: int, lattice: bool) -> None:
    rng = np.random.default_rng(seed)
    w = (lattice_wrenches if lattice else random_wrenches)(rng, 4)
    duals = _Duals(w)
    g = (0, 1, 2, 3)
    fc = exact_force_closure(w)
    assert is_force_closure(w) == fc
    assert polygon_condition(w) == duals.polygon(g)
    assert cross_condition(w) == duals.cross(g)
    assert (duals.polygon(g) or duals.cross(g)) == fc


@settings(max_examples=300, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    lattice=st.booleans(),
    scale=st.sampled_from([1e-160, 1e-8, 1.0, 1e100]),
    tie=st.sampled_from(["none", "repeat", "sum"]),
)
def test_single_group_predicate_is_the_vectorised_one(
    seed: int, lattice: bool, scale: float, tie: str
) -> None:
    # is_force_closure tests one group in Python floats; the searches use the
    # vectorised null_signs: the same certificate and exact fallback, the same answer,
    # down to repeated rows, exact zero combinations and products that underflow.
    rng = np.random.default_rng(seed)
    w = (lattice_wrenches if lattice else random_wrenches)(rng, 4) * scale
    if tie == "repeat":
        w[2] = w[1]
    elif tie == "sum":
        w[3] = -(w[0] + w[1] + w[2])
    vectorised = abs(int(null_signs(w[None])[0].sum())) == 4
    assert is_force_closure(w) == vectorised == exact_force_closure(w)


def test_det_sign_is_exact_where_floats_round_to_the_wrong_sign() -> None:
    # Rows nearly dependent: the float determinant is dominated by rounding.
    a = np.array([1.0, 1e-8, 1.0])
    b = np.array([1.0 + 2**-52, 1e-8, 1.0])
    c = np.array([1.0, 1e-8 * (1 + 2**-52), 1.0 + 2**-52])
    for p in itertools.permutations((a, b, c)):
        assert int(det_sign(*p)) == det_sign_reference(*p)
    assert int(det_sign(a, a, c)) == 0


def test_epsilon_zero_without_force_closure() -> None:
    w = half_space_wrenches(np.random.default_rng(3), 4)
    assert ferrari_canny_epsilon(w) == 0.0


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(4, 24), lattice=st.booleans())
def test_vectorized_reference_equals_literal_reference(seed: int, k: int, lattice: bool) -> None:
    """The fast reference used on big shapes is itself checked against the literal one."""
    from .reference import appendix_search_vectorized

    rng = np.random.default_rng(seed)
    w = as_candidates((lattice_wrenches if lattice else random_wrenches)(rng, k)).wrench
    assert appendix_search_vectorized(w) == appendix_search(w)


# ------------------------------------------------------ the dual points' own quantities
def test_the_torque_scale_is_the_farthest_boundary_point_from_the_centre_of_mass() -> None:
    # A 4 x 6 px rectangle far from the origin: rho = |(2, 3)| whatever its place.
    from dualgrasp import boundary_from_points, torque_scale

    corners = np.array([[300.0, 200.0], [304.0, 200.0], [304.0, 206.0], [300.0, 206.0]])
    assert torque_scale(boundary_from_points(corners)) == pytest.approx(np.hypot(2.0, 3.0))
    off = boundary_from_points(corners, center_of_mass=(301.0, 201.0))
    assert torque_scale(off) == pytest.approx(np.hypot(3.0, 5.0))


def test_each_candidates_d_is_its_dual_points_distance_to_the_origin() -> None:
    # Paper section 3.3: the dual point of a unit force of torque tau is (-n_y, n_x) / tau,
    # at distance d = 1 / |tau| from the origin; the search orders by it.
    from dualgrasp import plan_grasp_from_boundary
    from tests.service_support import ellipse_boundary

    c = plan_grasp_from_boundary(ellipse_boundary()).candidates
    assert len(c) > 10
    np.testing.assert_allclose(c.d, np.hypot(c.dual[:, 0], c.dual[:, 1]), rtol=1e-12)
    np.testing.assert_allclose(c.d, 1.0 / np.abs(c.torque), rtol=1e-12)
    assert np.all(np.diff(c.d) >= 0)
    np.testing.assert_allclose(c.wrench[:, 2], c.torque / c.torque_scale, rtol=1e-12)


def test_a_group_with_a_degenerate_face_has_epsilon_zero() -> None:
    from dualgrasp._closure import simplex_epsilon

    good = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, -1.0, -1.0]])
    flat = good.copy()
    flat[2] = flat[0]  # two equal wrenches: the faces through both have no normal
    eps = simplex_epsilon(np.stack([good, flat]))
    assert eps[0] > 0 and eps[1] == 0.0


def _near_singular_triples(seed: int, count: int) -> np.ndarray:
    """(count, 3, 3) triples ``a, b, c`` with ``c`` nearly in the plane of ``a`` and
    ``b``, each vector's components of very different sizes (1e-8 to 1e8), so that the
    determinant is of the order of its own rounding error, one term dominating it."""
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-8, 8, (count, 2, 3))
    a, b = rng.uniform(-1, 1, (2, count, 3)) * scale.transpose(1, 0, 2)
    mix = rng.uniform(-1, 1, (count, 2, 1))
    c = (mix[:, 0] * a + mix[:, 1] * b) * (1.0 + rng.uniform(-1, 1, (count, 3)) * 1e-15)
    return np.stack((a, b, c), axis=1)


def test_single_group_closure_signs_are_exact_near_singular_triples() -> None:
    """``is_force_closure``'s per-group determinant (Python floats, the float filter with
    its error bound, the exact fallback) has the exact sign of the floats' determinant,
    on triples whose float value is within its rounding of zero: a bound that
    underestimates any term of the error lets a wrong sign through."""
    from dualgrasp._closure import _det_sign_of

    triples = _near_singular_triples(22, 1500)
    got = [_det_sign_of(*(tuple(float(v) for v in row) for row in t)) for t in triples]
    want = [det_sign_reference(*t) for t in triples]
    assert got == want
    assert np.array_equal(det_sign(triples[:, 0], triples[:, 1], triples[:, 2]), want)


def test_closure_signs_are_exact_when_one_product_overflows() -> None:
    """A product of the determinant that overflows (``1e200 * 1e200``, scaled back by a
    ``1e-300`` factor) makes the float value infinite, of the wrong sign here (exactly
    ``1e100 - 1e101 < 0``): only the error bound's own matching term, infinite too, sends
    it to the exact path. Each of the bound's six products in turn is the overflowing
    one (cyclic shifts of the coordinates keep the determinant, swapping ``b`` and ``c``
    negates it): a bound that misses or misplaces any one of them trusts the infinity."""
    from dualgrasp._closure import _det_sign_of

    base = np.array([[1.0, 0.0, 1e-300], [1e200, 0.0, 1e-99], [0.0, 1e200, 0.0]])
    triples = []
    for shift in range(3):
        a, b, c = np.roll(base, shift, axis=1)
        triples += [(a, b, c), (a, c, b)]
    want = [det_sign_reference(*t) for t in triples]
    assert want == [-1, 1] * 3
    got = [_det_sign_of(*(tuple(float(v) for v in row) for row in t)) for t in triples]
    assert got == want
    stacked = np.array(triples)
    assert det_sign(stacked[:, 0], stacked[:, 1], stacked[:, 2]).tolist() == want


def test_a_face_whose_normal_underflows_is_degenerate() -> None:
    """Three wrenches 1e-160 apart span a face whose normal's length squares to below the
    smallest double (0 computed): it is a degenerate face, distance 0, not its normal's
    subnormal dot product over a placeholder length."""
    from dualgrasp._closure import simplex_epsilon

    w = np.array([[1.0, 0.0, 0.0], [1.0, 1e-160, 0.0], [1.0, 0.0, 1e-160], [-1.0, -1.0, -1.0]])
    assert simplex_epsilon(w[None])[0] == 0.0


@pytest.mark.parametrize("k", [1100, 1500])
def test_a_late_grasp_on_a_long_prefix_is_found_lazily_as_at_once(
    k: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Past 1,024 candidates the first rows' pair signs are computed lazily: the group
    and the count tested are those of the search computing every pair at once, and the
    group is the first one, completed by the last candidate."""
    from dualgrasp import _search

    cands = as_candidates(first_grasp_at(np.random.default_rng(1), k))
    lazy = search_grasp(cands)
    monkeypatch.setattr(_search, "_LAZY_FROM", 10**9)
    eager = search_grasp(cands)
    assert (lazy.group, lazy.tested) == (eager.group, eager.tested)
    assert lazy.group is not None and lazy.group[-1] == k - 1 and lazy.tested == k


# ------------------------------------------------ the hand constraints and the work bound
@pytest.mark.parametrize("seed", range(12))
def test_finger_spacing_and_reach_prune_as_the_appendix_filters_groups(seed: int) -> None:
    """With a finger spacing and a reach, the pairs are pruned before any determinant
    (against the new point ``q`` first: its position is the last of the prefix's
    ``points[: m + 1]``); the group is the Appendix's first group whose six pairs all
    meet both distances, checked here pair by pair on the positions themselves."""
    from dualgrasp import HandConstraints

    rng = np.random.default_rng(seed)
    k = int(rng.integers(8, 19))
    cands = as_candidates(random_wrenches(rng, k))
    points = rng.uniform(-50.0, 50.0, (k, 2))[cands.index]  # contacts in candidate order
    min_distance, max_span = 30.0, 110.0

    def meets(g: tuple[int, int, int, int]) -> bool:
        return all(
            min_distance <= np.hypot(*(points[a] - points[b])) <= max_span
            for a, b in itertools.combinations(g, 2)
        )

    group, _, tested = appendix_search(cands.wrench, accept=meets)
    out = search_grasp(cands, constraints=HandConstraints(points, min_distance, False, max_span))
    assert (out.group, out.tested) == (group, tested)


def _antipodal_first(k: int, seed: int) -> np.ndarray:
    """``k`` wrenches: first one opposite the last (``-c q``, ``c`` a power of two, so
    exactly), then ``k - 2`` pushing down (no group among them), then ``q`` pushing up.
    Every face through the first and ``q`` is flat, so the first row holds no group and
    the group found starts at the second."""
    w = first_grasp_at(np.random.default_rng(seed), k - 1)
    q = w[-1]
    c = 2.0 ** np.ceil(np.log2(2.0 / abs(q[2])))  # |tau| twice the largest: it comes first
    return np.vstack((-c * q, w))


@pytest.mark.parametrize(("k", "lazy"), [(1025, False), (1026, True)])
def test_the_scan_costs_its_documented_price_and_stops_exactly_at_the_bound(
    k: int, lazy: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Step 2's work bound, charged as documented in ``_search``: each vectorised call
    2^14 elements, each exact pair sign 8, each checked triple 64. A prefix longer than
    1,024 candidates is scanned row by row (the first rows lazily), a shorter one with
    every pair at once. On the lazy scan every charge is one of those calls, counted
    here as they are made: with exactly that budget the group is found (the second
    row's: the first holds none, and its emptiness must not end the scan), with one
    element less the search says it ran out, with no group."""
    from dualgrasp import _search

    cands = as_candidates(_antipodal_first(k, 5))
    made: list[tuple[str, int]] = []
    face_signs, first_valid = _search._face_signs, _search._first_valid

    def counted_face_signs(q, a, b, floor):  # type: ignore[no-untyped-def]
        made.append(("pairs", a.shape[0] * b.shape[0]))
        return face_signs(q, a, b, floor)

    def counted_first_valid(s, q, i, *rest):  # type: ignore[no-untyped-def]
        made.append(("triples", i.size))
        return first_valid(s, q, i, *rest)

    monkeypatch.setattr(_search, "_face_signs", counted_face_signs)
    monkeypatch.setattr(_search, "_first_valid", counted_first_valid)
    free = search_grasp(cands)
    assert free.group is not None and free.group[0] == 1 and free.group[-1] == k - 1
    assert free.tested == k and not free.exhausted
    # The first pair signs: one row (lazily) or the whole prefix's (k - 1)^2 at once.
    assert made[0] == ("pairs", k - 2 if lazy else (k - 1) ** 2)
    if not lazy:
        return
    price = {"pairs": 8, "triples": 64}
    cost = sum((1 << 14) + price[what] * n for what, n in made)
    monkeypatch.setattr(_search, "_face_signs", face_signs)
    monkeypatch.setattr(_search, "_first_valid", first_valid)
    monkeypatch.setattr(_search, "MAX_SCAN_ELEMENTS", cost)
    assert search_grasp(cands) == free
    monkeypatch.setattr(_search, "MAX_SCAN_ELEMENTS", cost - 1)
    short = search_grasp(cands)
    assert short.exhausted and short.group is None and short.tested == k


def test_closures_by_rounding_alone_are_ruled_out_at_once() -> None:
    """A disc: every normal passes through the centre, the torques are rounding
    (1e-17 of the force). Its force closures are artefacts (epsilon far below the
    rounding floor): after the first scan finds no group the floor's bound rules every
    longer prefix out at once. Scanned one prefix after another instead, the 400
    candidates' pair signs alone would cost 8 x 400^3 / 3 elements, past the bound."""
    rng = np.random.default_rng(9)
    k = 400
    ang = rng.uniform(0.0, 2.0 * np.pi, k)
    tau = rng.choice([-1.0, 1.0], k) * rng.uniform(0.5, 1.0, k) * 1e-17
    out = search_grasp(as_candidates(np.column_stack((np.cos(ang), np.sin(ang), tau))))
    assert out.group is None and out.tested == k
    assert not out.exhausted


def test_with_no_margin_the_floors_bound_waits_for_a_first_scan_without_a_group(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The usual search (no margin, a group at the first prefix scanned) never computes
    the rounding floor's bound (step 3); with a margin it is computed before any scan,
    since the margin, not force closure, is then what usually fails."""
    from dualgrasp import _search

    calls: list[float] = []
    bound = _search._prefix_without_quality

    def counted(w: np.ndarray, floor: float) -> int:
        calls.append(floor)
        return bound(w, floor)

    monkeypatch.setattr(_search, "_prefix_without_quality", counted)
    cands = as_candidates(first_grasp_at(np.random.default_rng(3), 40))
    assert search_grasp(cands).group is not None
    assert calls == []
    search_grasp(cands, margin=0.01)
    assert calls[:1] == [0.01]


def test_on_a_long_prefix_the_rows_prune_every_pair_before_its_triple_is_checked(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Finger spacing and reach on a prefix past ``_LAZY_FROM`` (scanned row by row): the
    pairs with the row's point are pruned before any pair sign is computed, and the pairs
    of each triple handed to the quality check already meet both distances (so that the
    triples checked, hence the budget charged, are only the admissible ones). Checked on
    every call, against the positions themselves."""
    from dualgrasp import HandConstraints, _search

    k = 1026
    w = _antipodal_first(k, 5)
    cands = as_candidates(w)
    points = np.random.default_rng(7).uniform(-50.0, 50.0, (k, 2))
    min_distance, max_span = 30.0, 110.0
    hand = HandConstraints(points, min_distance, False, max_span)
    where = {row.tobytes(): n for n, row in enumerate(np.asarray(cands.wrench))}

    def meets(a: int, b: int) -> bool:
        return bool(min_distance <= np.hypot(*(points[a] - points[b])) <= max_span)

    face_signs, first_valid = _search._face_signs, _search._first_valid
    rows: list[int] = []
    triples: list[tuple[int, int, int]] = []

    def checked_face_signs(q, a, b, floor):  # type: ignore[no-untyped-def]
        first_a = [where[r.tobytes()] for r in a]
        first_b = [where[r.tobytes()] for r in b]
        if first_a != first_b:  # a row's signs or a block of j: each pair once, j < l
            assert min(first_b) > min(first_a)
        if a.shape[0] == 1 and b.shape[0] > 1:  # a row's signs: (i, j) for every j
            i = first_a[0]
            rows.append(i)
            assert all(meets(i, j) for j in first_b)
        return face_signs(q, a, b, floor)

    def checked_first_valid(s, q, i, j, l, *rest):  # type: ignore[no-untyped-def]
        triples.extend(zip(i.tolist(), j.tolist(), l.tolist(), strict=True))
        return first_valid(s, q, i, j, l, *rest)

    monkeypatch.setattr(_search, "_face_signs", checked_face_signs)
    monkeypatch.setattr(_search, "_first_valid", checked_first_valid)
    out = search_grasp(cands, constraints=hand)
    assert rows and triples and out.group is not None
    assert all(meets(a, b) and meets(a, c) and meets(b, c) for a, b, c in triples)
    assert all(meets(a, b) for a, b in itertools.combinations(out.group, 2))


def test_a_pair_sign_whose_products_underflow_is_exact() -> None:
    """Components of 1e-90 and 1e-200, none zero: every product of the determinant
    underflows (about 1e-380), so its permanent computes to 0, yet the determinant is
    not 0. The pair sign is the exact one (``Fraction`` arithmetic), not the 0 that a
    zero permanent means for inputs that cannot underflow."""
    from dualgrasp._closure import ROUNDING_EPSILON
    from dualgrasp._search import _face_signs

    q = np.full(3, 1.5e-90)
    a = np.array([[1e-90, 2e-90, 3e-90], [3e-90, 2e-90, 1e-90]])
    b = np.array([[1e-200, 2e-200, 4e-200], [4e-200, 2e-200, 1e-200]])
    got = _face_signs(q, a, b, ROUNDING_EPSILON)
    want = np.array([[det_sign_reference(q, x, y) for y in b] for x in a])
    assert np.count_nonzero(want) == 4
    assert np.array_equal(got, want)


def test_a_group_whose_epsilon_equals_the_margin_is_accepted() -> None:
    """``epsilon >= margin`` (docs/conventions.md): with the margin set to the first
    group's own epsilon, to the last bit, that group is still the answer; a margin one
    ulp above it rules the group out."""
    from dualgrasp._closure import simplex_epsilon

    cands = as_candidates(first_grasp_at(np.random.default_rng(3), 12))
    free = search_grasp(cands)
    assert free.group is not None
    eps = float(simplex_epsilon(np.asarray(cands.wrench)[list(free.group)][None])[0])
    assert 0.0 < eps < 1.0
    assert search_grasp(cands, margin=eps).group == free.group
    assert search_grasp(cands, margin=float(np.nextafter(eps, 1.0))).group != free.group


def test_a_row_with_no_admissible_pair_is_scanned_to_its_end_and_the_next_row_taken(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On a prefix past ``_LAZY_FROM`` the first row's point sees only a tight cluster of
    contacts (within the finger spacing of one another, so no two of them make a group
    with it): its blocks of j run to the row's end, and the search goes on to the next
    rows, whose points reach a wider group. The group and the count tested are those of
    the search computing every pair at once."""
    from dualgrasp import HandConstraints, _search

    k = 1026
    rng = np.random.default_rng(11)
    cands = as_candidates(first_grasp_at(rng, k))
    # In candidate order: the first row's point at the origin, the second at (110, 20),
    # the last (q) at (75, 60); the others in a cluster 5 px wide at (40, 0) or
    # in a disc of 30 px about (150, 60), past the reach of the first point.
    points = np.empty((k, 2))
    points[0], points[1], points[-1] = (0.0, 0.0), (110.0, 20.0), (75.0, 60.0)
    # 122 in the cluster: blocks of 8, 16, 32 and 64 j end at the 120th, one before the
    # row's last j, so the row ends with a block of one j.
    cluster = np.zeros(k - 3, dtype=bool)
    cluster[rng.choice(k - 3, 122, replace=False)] = True
    r, t = np.sqrt(rng.random(k - 3)), rng.uniform(0.0, 2.0 * np.pi, k - 3)
    disc = np.column_stack((np.cos(t), np.sin(t))) * r[:, None]
    points[1:-1][1:] = np.where(
        cluster[:, None], (40.0, 0.0) + 2.5 * disc, (150.0, 60.0) + 30.0 * disc
    )
    hand = HandConstraints(points, 30.0, False, 110.0)
    where = {row.tobytes(): n for n, row in enumerate(np.asarray(cands.wrench))}
    calls: list[tuple[int, int]] = []  # (the first j of the call, how many j)
    pairs: list[set[tuple[int, int]]] = []  # each call's pairs j < l
    face_signs = _search._face_signs

    def counted(q, a, b, floor):  # type: ignore[no-untyped-def]
        ja, lb = [where[r.tobytes()] for r in a], [where[r.tobytes()] for r in b]
        calls.append((ja[0], a.shape[0]))
        pairs.append({(j, l) for j in ja for l in lb if j < l})
        return face_signs(q, a, b, floor)

    monkeypatch.setattr(_search, "_face_signs", counted)
    lazy = search_grasp(cands, constraints=hand)
    # The first row's signs, its blocks of j (each twice the last, the row's end
    # clipping the last one: O(log n) calls a row), then the second row's signs.
    assert calls[0] == (0, 1)
    second = next(n for n, (j, _) in enumerate(calls) if j == 1)
    blocks = [size for _, size in calls[1:second]]
    assert blocks == [8, 16, 32, 64, 1]
    # Together the blocks sign every pair j < l of the row's points, none twice.
    row_pairs = [p for n in range(1, second) for p in pairs[n]]
    live = sorted({j for j, _ in row_pairs} | {l for _, l in row_pairs})
    assert sorted(row_pairs) == list(itertools.combinations(live, 2))
    # A block's j x l elements are capped (``_BLOCK_ELEMENTS``), never below 8 j a call,
    # so that each call's fixed cost is spread over 8 j at least: with no cap at all,
    # blocks of 8 to the row's end, the same answer.
    calls.clear()
    monkeypatch.setattr(_search, "_BLOCK_ELEMENTS", 0)
    assert search_grasp(cands, constraints=hand) == lazy
    second = next(n for n, (j, _) in enumerate(calls) if j == 1)
    assert [size for _, size in calls[1:second]] == [8] * 15 + [1]
    monkeypatch.setattr(_search, "_BLOCK_ELEMENTS", 1 << 21)
    monkeypatch.setattr(_search, "_LAZY_FROM", 10**9)
    eager = search_grasp(cands, constraints=hand)
    assert lazy.group is not None and lazy.group[0] >= 1
    assert (lazy.group, lazy.tested) == (eager.group, eager.tested)


def test_a_group_of_the_last_three_points_of_a_prefix_is_found() -> None:
    """Prefixes whose only group (with the new point) is made of their last three
    points, so that the scan of every pair at once must reach its last block of first
    indices: the group and the count tested are the literal Appendix's. Random sets of
    5 to 9 wrenches, kept where the Appendix's first group is of that kind."""
    rng = np.random.default_rng(427)
    kept = 0
    for _ in range(4000):
        cands = as_candidates(random_wrenches(rng, int(rng.integers(5, 10))))
        group, _, tested = appendix_search(cands.wrench)
        if group is None or group[0] != group[3] - 3:
            continue
        kept += 1
        out = search_grasp(cands)
        assert (out.group, out.tested) == (group, tested)
        if kept == 40:
            break
    assert kept == 40
