"""Best-quality selection against exhaustive search, and the hand constraints."""

from __future__ import annotations

import dataclasses
import itertools

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_image, region_epsilon, search_grasp
from dualgrasp._best import best_grasp
from dualgrasp._planner import _search

from . import shapes
from .reference import (
    appendix_search,
    com_strictly_inside,
    det_sign_reference,
    exact_force_closure,
    face_epsilon,
    region_scores_float,
)
from .wrench_sets import as_candidates, random_wrenches

PAPER = GraspParams(profile="paper")


def png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def exhaustive_best(
    w: np.ndarray,
    pts: np.ndarray,
    min_distance: float = 0.0,
    com_inside: bool = False,
    max_span: float | None = None,
) -> float:
    """Highest epsilon over every group of four in exact force closure (O(k^4)) that
    meets the constraints (``max_span``: no two contacts farther apart)."""
    if len(w) < 4:
        return 0.0
    combos = np.array(list(itertools.combinations(range(len(w)), 4)), dtype=np.intp)
    best = 0.0
    for chunk in np.array_split(combos, max(1, len(combos) // 100_000)):
        g = w[chunk]
        eps = face_epsilon(g)
        lam = np.stack(
            [np.linalg.det(np.delete(g, i, axis=1)) * (-1) ** i for i in range(4)], axis=1
        )
        ok = np.all(lam > 0, axis=1) | np.all(lam < 0, axis=1)
        if min_distance > 0:
            p = pts[chunk]
            d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
            iu = np.triu_indices(4, 1)
            ok &= (d[:, iu[0], iu[1]] >= min_distance).all(axis=1)
        if max_span is not None:
            p = pts[chunk]
            d = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1)
            ok &= d.reshape(len(p), -1).max(axis=1) <= max_span
        # The centre-of-mass test (exact, slow) only on the groups tried, best first.
        for i in np.argsort(-np.where(ok, eps, -1.0)):
            if not ok[i] or eps[i] <= best:
                break
            if com_inside and not com_strictly_inside(pts[chunk[i]]):
                continue
            if exact_force_closure(w[chunk[i]]):
                best = float(eps[i])
                break
    return best


def shape_candidates(shape: shapes.Shape, angle: float, size: int, k: int) -> tuple:
    part = shape.transformed(angle, size, (size * 0.75, size * 0.75))
    res = plan_grasp_from_image(png(part.render((int(size * 1.5), int(size * 1.5)))), PAPER)
    c = res.candidates
    by_index = np.argsort(c.index)
    keep = np.sort(by_index[np.linspace(0, len(c) - 1, min(k, len(c))).round().astype(int)])
    c = c.subset(np.unique(keep))
    pts = res.boundary.points[c.index] - res.boundary.center_of_mass
    return c, pts


CASES = [
    (s, angle, size, k)
    for s, angle, size, k in itertools.product(shapes.generated_shapes(), [0.0, 23.0], [80], [40])
] + [(shapes.star(), 10.0, 120, 80), (shapes.l_shape(), 31.0, 120, 80)]


@pytest.mark.parametrize(("shape", "angle", "size", "k"), CASES, ids=lambda v: str(v)[:12])
def test_best_reaches_the_exhaustive_optimum(
    shape: shapes.Shape, angle: float, size: int, k: int
) -> None:
    c, pts = shape_candidates(shape, angle, size, k)
    out = best_grasp(c, pts)
    opt = exhaustive_best(c.wrench, pts)
    if opt == 0.0:
        assert out.group is None
        return
    assert out.group is not None
    assert exact_force_closure(c.wrench[list(out.group)])
    assert out.epsilon == pytest.approx(face_epsilon(c.wrench[list(out.group)][None])[0])
    assert out.epsilon >= 0.95 * opt


def test_best_on_random_sets_reaches_the_optimum() -> None:
    rng = np.random.default_rng(7)
    for _ in range(12):
        c = as_candidates(random_wrenches(rng, int(rng.integers(6, 45))))
        pts = np.zeros((len(c), 2))
        out = best_grasp(c, pts)
        opt = exhaustive_best(c.wrench, pts)
        assert (out.group is None) == (opt == 0.0)
        assert out.epsilon >= 0.95 * opt


def test_best_on_the_horse() -> None:
    skdata = pytest.importorskip("skimage.data")
    horse = (~skdata.horse()).astype(np.uint8) * 255  # the horse is dark on white
    res = plan_grasp_from_image(png(horse), PAPER)
    c = res.candidates
    keep = np.unique(np.argsort(c.index)[np.linspace(0, len(c) - 1, 60).round().astype(int)])
    c = c.subset(keep)
    pts = res.boundary.points[c.index] - res.boundary.center_of_mass
    out = best_grasp(c, pts)
    assert out.epsilon >= 0.95 * exhaustive_best(c.wrench, pts)


@pytest.mark.parametrize(("min_distance", "com_inside"), [(25.0, False), (0.0, True), (20.0, True)])
def test_constraints_inside_the_best_search(min_distance: float, com_inside: bool) -> None:
    c, pts = shape_candidates(shapes.l_shape(), 17.0, 90, 45)
    out = best_grasp(c, pts, min_contact_distance=min_distance, com_inside=com_inside)
    opt = exhaustive_best(c.wrench, pts, min_distance, com_inside)
    assert (out.group is None) == (opt == 0.0)
    if out.group is not None:
        g = list(out.group)
        d = np.linalg.norm(pts[g][:, None] - pts[g][None], axis=-1)
        assert d[np.triu_indices(4, 1)].min() >= min_distance
        if com_inside:
            assert com_strictly_inside(pts[g])
        assert out.epsilon >= 0.95 * opt


@pytest.mark.parametrize(
    ("shape", "angle", "reach", "com_inside"),
    [
        (shapes.triangle(), 23.0, 0.7, True),  # no grasp found before the coarse seeds
        (shapes.holed_polygon(), 23.0, 0.7, True),  # 0.07 of the optimum before
        (shapes.gear(), 0.0, 0.9, True),  # no grasp found before
        (shapes.gear(), 23.0, 0.9, True),  # 0.27 of the optimum before
        (shapes.triangle(), 0.0, 0.7, False),  # 0.86 before
    ],
    ids=lambda v: getattr(v, "name", str(v)),
)
def test_the_best_search_within_reach_reaches_the_exhaustive_optimum(
    shape: shapes.Shape, angle: float, reach: float, com_inside: bool
) -> None:
    """Under a reach (a fraction of the unconstrained best grasp's span), with the centre
    of mass inside or not, the best search reaches 0.95 of the exhaustive constrained
    optimum: few groups are feasible there, and an ascent from the tetrahedron's seeds
    alone, which cannot leave an infeasible start, found none or a poor one."""
    c, pts = shape_candidates(shape, angle, 120, 40)
    free = best_grasp(c, pts)
    assert free.group is not None
    span = reach * float(
        np.linalg.norm(pts[list(free.group)][:, None] - pts[list(free.group)][None], axis=-1).max()
    )
    out = best_grasp(c, pts, com_inside=com_inside, max_span=span)
    opt = exhaustive_best(c.wrench, pts, com_inside=com_inside, max_span=span)
    assert opt > 0.0
    assert out.group is not None
    g = list(out.group)
    assert np.linalg.norm(pts[g][:, None] - pts[g][None], axis=-1).max() <= span
    assert not com_inside or com_strictly_inside(pts[g])
    assert exact_force_closure(c.wrench[g])
    assert out.epsilon >= 0.95 * opt


def test_the_best_search_within_reach_on_random_sets() -> None:
    """Random wrench sets with random contact positions (px), a reach and the centre of
    mass inside: at least 0.95 of the exhaustive optimum on all but at most one of the 48
    (before the coarse seeds the search found no grasp on some where one exists)."""
    rng = np.random.default_rng(3)
    short = []
    for _ in range(24):
        c = as_candidates(random_wrenches(rng, int(rng.integers(18, 30))))
        pts = rng.uniform(-100.0, 100.0, (len(c), 2))
        for span in (80.0, 120.0):
            out = best_grasp(c, pts, com_inside=True, max_span=span)
            opt = exhaustive_best(c.wrench, pts, com_inside=True, max_span=span)
            assert (out.group is None) == (opt == 0.0)
            if out.epsilon < 0.95 * opt:
                short.append(out.epsilon / opt)
    assert len(short) <= 1 and min(short, default=1.0) >= 0.8, short


@pytest.mark.parametrize(("min_distance", "com_inside"), [(30.0, False), (0.0, True)])
def test_constraints_inside_the_first_search(min_distance: float, com_inside: bool) -> None:
    """The Appendix with the constraints applied to every group it considers."""
    from dualgrasp import HandConstraints

    c, pts = shape_candidates(shapes.triangle(), 8.0, 90, 30)
    cons = HandConstraints(pts, min_distance, com_inside)

    def accept(g: tuple[int, ...]) -> bool:  # independent of HandConstraints
        p = pts[list(g)]
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)[np.triu_indices(4, 1)]
        return bool(d.min() >= min_distance) and (not com_inside or com_strictly_inside(p))

    group, _, tested = appendix_search(c.wrench, accept)
    out = search_grasp(c, constraints=cons)
    assert (out.group, out.tested) == (group, tested)
    unconstrained = search_grasp(c)
    if unconstrained.group is not None and not accept(unconstrained.group):
        assert out.group != unconstrained.group


# --------------------------------------------------------------------------- issue 9

ROBUST = GraspParams()


def _robust(shape: shapes.Shape, angle: float, size: int, antialias: bool = False):  # type: ignore[no-untyped-def]
    side = int(size * 1.5)
    part = shape.transformed(angle, size, (side / 2, side / 2))
    return plan_grasp_from_image(png(part.render((side, side), antialias)), ROBUST)


def _even_subset(c, k: int):  # type: ignore[no-untyped-def]
    by_index = np.argsort(c.index)
    keep = np.unique(by_index[np.linspace(0, len(c) - 1, k).round().astype(int)])
    return c.subset(keep)


def _unconstrained(params: GraspParams) -> GraspParams:
    """The planner's parameters without the hand's separation of the fingers, which the
    references below do not apply."""
    return dataclasses.replace(params, min_contact_distance=0.0, finger_width=0.0)


REGION_CASES = [(s, a) for s in shapes.generated_shapes() for a in (7.37, 52.37)]


@pytest.mark.parametrize(("shape", "angle"), REGION_CASES, ids=lambda v: str(v)[:10])
def test_region_search_beats_the_rerank_of_nominal_optima(
    shape: shapes.Shape, angle: float
) -> None:
    """At least the region epsilon of the former selection (the 40 nominal optima
    re-ranked by region epsilon), on the full candidate sets."""
    res = _robust(shape, angle, 160)
    c, b, n = res.candidates, res.boundary, res.normals
    p = _unconstrained(res.params)
    rel = b.points[c.index] - b.center_of_mass
    ranked = best_grasp(c, rel, start=search_grasp(c).group).ranked[:40]
    assert p.contact_tolerance is not None
    former = max(
        region_epsilon(b, n, c.index[list(g)], torque_scale=c.torque_scale,
                       tolerance=p.contact_tolerance)[0]
        for g, _ in ranked
    )  # fmt: skip
    _, ours, _ = _search(c, b, n, p)
    assert ours >= former - 1e-12


SUBSET_CASES = [
    (shapes.l_shape(), 17.0), (shapes.star(), 9.37), (shapes.triangle(), 40.0),
    (shapes.rectangle(), 21.37), (shapes.ellipse(), 33.0), (shapes.gear(), 4.0),
]  # fmt: skip


@pytest.mark.parametrize(("shape", "angle"), SUBSET_CASES, ids=lambda v: str(v)[:10])
def test_region_search_reaches_the_exhaustive_region_optimum(
    shape: shapes.Shape, angle: float
) -> None:
    """On an even subsample of 16 candidates, against every group's region epsilon
    (``tests/reference.py``, its own placements and force-closure test)."""
    res = _robust(shape, angle, 160, antialias=True)
    b, n, p = res.boundary, res.normals, _unconstrained(res.params)
    c = _even_subset(res.candidates, 16)
    assert p.contact_tolerance is not None
    group, ours, _ = _search(c, b, n, p)
    # The reference's own placements: 5 points of arc length, nearest boundary points.
    pts = b.points
    step = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    arc = np.concatenate(([0.0], np.cumsum(step)))
    length = arc[-1]
    placed = []
    for i in c.index:
        row = []
        for off in np.linspace(-p.contact_tolerance, p.contact_tolerance, 5):
            t = (arc[i] + off) % length
            d = np.abs(arc[:-1] - t)
            row.append(int(np.argmin(np.minimum(d, length - d))))
        placed.append(row)
    rel = pts - b.center_of_mass
    wr = np.column_stack(
        (n.normals, (rel[:, 0] * n.normals[:, 1] - rel[:, 1] * n.normals[:, 0]) / c.torque_scale)
    )
    scores, _ = region_scores_float(wr, np.array(placed))
    best = float(scores.max())
    if best <= 0:
        return
    assert group.group is not None
    assert exact_force_closure(c.wrench[list(group.group)])
    assert ours >= 0.95 * best


def test_best_on_a_large_set_through_subsample_and_polish() -> None:
    """Over 200 candidates (the subsample-and-polish path): the group returned is in
    exact force closure, its epsilon is its own, and it reaches the exhaustive optimum
    of an even subsample of the same set (a lower bound of the set's optimum)."""
    c, pts = shape_candidates(shapes.l_shape(), 23.0, 400, 600)
    assert len(c) > 200
    out = best_grasp(c, pts)
    assert out.group is not None
    g = list(out.group)
    assert exact_force_closure(c.wrench[g])
    assert out.epsilon == pytest.approx(face_epsilon(c.wrench[g][None])[0])
    sub = _even_subset(c, 80)
    assert out.epsilon >= 0.95 * exhaustive_best(sub.wrench, np.zeros((len(sub), 2)))


def test_best_beyond_2000_candidates_maps_its_group_back() -> None:
    """Beyond 2000 candidates an even subsample is searched and its positions mapped back
    to the full set: the group returned must be the full set's positions."""
    c, pts = shape_candidates(shapes.rectangle(), 17.0, 1400, 100_000)
    assert len(c) > 2000
    out = best_grasp(c, pts, start=search_grasp(c).group)
    assert out.group is not None
    g = list(out.group)
    assert exact_force_closure(c.wrench[g])
    assert out.epsilon == pytest.approx(face_epsilon(c.wrench[g][None])[0])
    for group, eps in out.ranked[:10]:
        assert eps == pytest.approx(face_epsilon(c.wrench[list(group)][None])[0])
    sub = _even_subset(c, 40)
    assert out.epsilon >= 0.95 * exhaustive_best(sub.wrench, np.zeros((len(sub), 2)))


# --------------------------------------------------------------------------- issue 9 speed


def test_exact_det_sign_matches_rational_arithmetic() -> None:
    """The integer form of the exact determinant sign against ``fractions.Fraction``, on
    nearly dependent rows over a wide range of exponents, zeros and exact dependence."""
    from dualgrasp._closure import exact_det_sign

    rng = np.random.default_rng(5)
    signs = set()
    for i in range(3000):
        a = rng.normal(size=3) * 10.0 ** rng.integers(-200, 200, size=3)
        b = rng.normal(size=3) * 10.0 ** rng.integers(-20, 20, size=3)
        c = [a + b, a * 3.0 - b * 0.5, a * (1 + 2**-52) + b, rng.normal(size=3)][i % 4]
        if i % 11 == 0:
            a = np.zeros(3)
        got = exact_det_sign(a, b, c)
        assert got == det_sign_reference(a, b, c)
        signs.add(got)
    assert signs == {-1, 0, 1}
