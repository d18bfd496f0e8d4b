"""Stage 5, the quality of a grasp (``dualgrasp/_quality.py``), by the definitions.

Its own tests, fast: the Ferrari-Canny epsilon against exact force closure and the face
distances of ``tests/reference.py``; the wrenches by their formula, point by point; the
placements of a finger snapped by brute force over every boundary point (arc length
measured here, both ways round the closed boundary); the region epsilon against
``region_epsilon_reference`` (every placement, exact elimination), on an ellipse sampled
at uneven steps so that no placement falls on a point by construction.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from numpy.typing import NDArray

from dualgrasp import Boundary, Normals
from dualgrasp._quality import (
    boundary_wrenches,
    ferrari_canny_epsilon,
    region_epsilon,
    region_samples,
    worst_placement,
)

from .reference import exact_force_closure, face_epsilon, region_epsilon_reference
from .wrench_sets import random_wrenches

FloatArray = NDArray[np.float64]
CENTRE = np.array([100.0, 90.0])


def uneven_ellipse(a: float, b: float, m: int, seed: int) -> tuple[Boundary, Normals]:
    """An ellipse about ``CENTRE`` at ``m`` unevenly spaced angles (steps 0.5 to 1.5 of
    the mean), with its exact inward normals; the centre of mass a little off the middle
    (a caller's override), so that torques are not symmetric."""
    rng = np.random.default_rng(seed)
    step = rng.uniform(0.5, 1.5, m)
    t = np.concatenate(([0.0], np.cumsum(step)[:-1])) * (2 * np.pi / step.sum())
    pts = CENTRE + np.column_stack((a * np.cos(t), b * np.sin(t)))
    normal = -np.column_stack((np.cos(t) / a, np.sin(t) / b))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    boundary = Boundary(
        points=pts, center_of_mass=CENTRE + np.array([1.5, -2.0]), area=np.pi * a * b
    )
    return boundary, Normals(normals=normal, fit_error=np.zeros(m))


def wrenches_by_hand(boundary: Boundary, normals: Normals, rho: float) -> FloatArray:
    rows = []
    for p, n in zip(boundary.points, normals.normals, strict=True):
        rx, ry = p - boundary.center_of_mass
        rows.append((n[0], n[1], (rx * n[1] - ry * n[0]) / rho))
    return np.array(rows)


def nearest_placements(
    boundary: Boundary, contacts: NDArray[np.intp], tolerance: float, samples: int
) -> list[list[int]]:
    """Per contact, the boundary point nearest (along the closed boundary, brute force)
    each of ``samples`` offsets evenly spaced over ``[-tolerance, tolerance]``."""
    pts = boundary.points
    seg = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    arc = np.concatenate(([0.0], np.cumsum(seg)[:-1]))
    length = float(seg.sum())
    out = []
    for c in contacts:
        row = []
        for off in np.linspace(-tolerance, tolerance, samples):
            d = np.abs(arc - (arc[c] + off) % length)
            row.append(int(np.argmin(np.minimum(d, length - d))))
        out.append(row)
    return out


def test_ferrari_canny_epsilon_is_the_face_distance_in_force_closure_else_zero() -> None:
    rng = np.random.default_rng(1)
    w = random_wrenches(rng, 40)
    closed = 0
    for _ in range(150):
        g = w[rng.choice(40, 4, replace=False)]
        got = ferrari_canny_epsilon(g)
        if exact_force_closure(g):
            closed += 1
            assert got == pytest.approx(float(face_epsilon(g[None])[0]), rel=1e-12)
            assert got > 0
        else:
            assert got == 0.0
    assert 10 < closed < 140  # both kinds drawn
    # A list of lists is taken as well.
    tetra = [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]
    assert ferrari_canny_epsilon(tetra) == pytest.approx(1 / np.sqrt(3), rel=1e-12)  # R / 3


def test_boundary_wrenches_by_the_formula() -> None:
    """``(n_x, n_y, ((p - c) x n) / rho)`` at every point, point by point."""
    boundary, normals = uneven_ellipse(40.0, 25.0, 90, seed=2)
    got = boundary_wrenches(boundary, normals, 37.0)
    assert got.shape == (90, 3)
    assert np.allclose(got, wrenches_by_hand(boundary, normals, 37.0), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(("tolerance", "samples"), [(2.4, 5), (3.7, 3), (6.1, 7), (0.0, 5)])
def test_region_samples_are_the_nearest_points_along_the_boundary(
    tolerance: float, samples: int
) -> None:
    boundary, _ = uneven_ellipse(40.0, 25.0, 150, seed=3)
    index = np.array([0, 1, 37, 74, 148, 149])  # both ends: the placements wrap round
    got = region_samples(boundary, index, tolerance, samples)
    if tolerance == 0:
        assert got.shape == (6, 1) and got[:, 0].tolist() == index.tolist()
        return
    assert got.shape == (6, samples)
    want = nearest_placements(boundary, index, tolerance, samples)
    pts = boundary.points
    seg = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    arc = np.concatenate(([0.0], np.cumsum(seg)[:-1]))
    length = float(seg.sum())
    for row, (c, expect) in enumerate(zip(index, want, strict=True)):
        for col, off in enumerate(np.linspace(-tolerance, tolerance, samples)):
            target = (arc[c] + off) % length

            def dist(i: int, target: float = target) -> float:
                d = abs(arc[i] - target)
                return min(d, length - d)

            # The nearest point (compared by distance: a tie may go either way).
            assert dist(int(got[row, col])) == pytest.approx(dist(expect[col]), abs=1e-9)
    assert got[:, samples // 2].tolist() == index.tolist()  # the middle one is the contact
    assert got[0, 0] > 100 and got[-1, -1] < 50  # wrapped round the first point


def test_region_epsilon_by_its_definition_on_an_uneven_boundary() -> None:
    """Several groups at once, each against every placement of its four fingers; a group
    with some placement out of force closure scores 0, and tolerance 0 is the epsilon of
    the contacts themselves."""
    boundary, normals = uneven_ellipse(45.0, 28.0, 180, seed=4)
    rel = boundary.points - boundary.center_of_mass
    rho = float(np.max(np.hypot(*rel.T)))
    wrench = wrenches_by_hand(boundary, normals, rho)
    m = len(boundary.points)
    groups = np.array(
        [
            [m // 16, 7 * m // 16, 9 * m // 16, 15 * m // 16],
            [5, 50, 95, 140],
            [2, 61, 93, 151],
            [0, 3, 6, 9],  # one side only: never in force closure
            [10, 48, 100, 139],
        ]
    )
    tol = 3.3
    got = region_epsilon(boundary, normals, groups, torque_scale=rho, tolerance=tol)
    assert got.shape == (5,)
    expected = [
        region_epsilon_reference(wrench, nearest_placements(boundary, g, tol, 5)) for g in groups
    ]
    assert expected[3] == 0.0 and sum(e > 0 for e in expected) >= 3
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-15)
    nominal = region_epsilon(boundary, normals, groups, torque_scale=rho, tolerance=0.0)
    for g, e, n in zip(groups, expected, nominal, strict=True):
        at_contacts = ferrari_canny_epsilon(wrench[g])
        assert n == pytest.approx(at_contacts, rel=1e-9, abs=1e-15)
        assert e <= n + 1e-12  # a region holds no better than its contacts
    # Three placements per finger instead of five: the reference's own three.
    three = region_epsilon(boundary, normals, groups, torque_scale=rho, tolerance=tol, samples=3)
    want3 = [
        region_epsilon_reference(wrench, nearest_placements(boundary, g, tol, 3)) for g in groups
    ]
    assert three == pytest.approx(want3, rel=1e-9, abs=1e-15)


def test_region_epsilon_scales_with_the_torque_scale() -> None:
    """``rho`` divides the torques: another ``rho`` is another answer, the reference's."""
    boundary, normals = uneven_ellipse(45.0, 28.0, 180, seed=4)
    group = np.array([[11, 56, 101, 146]])
    a = region_epsilon(boundary, normals, group, torque_scale=30.0, tolerance=2.0)
    b = region_epsilon(boundary, normals, group, torque_scale=60.0, tolerance=2.0)
    for rho, got in ((30.0, a), (60.0, b)):
        w = wrenches_by_hand(boundary, normals, rho)
        want = region_epsilon_reference(w, nearest_placements(boundary, group[0], 2.0, 5))
        assert want > 0 and float(got[0]) == pytest.approx(want, rel=1e-9)
    assert a[0] != pytest.approx(b[0], rel=1e-3)


def test_worst_placement_is_the_first_placement_of_least_epsilon() -> None:
    boundary, normals = uneven_ellipse(45.0, 28.0, 180, seed=5)
    rel = boundary.points - boundary.center_of_mass
    rho = float(np.max(np.hypot(*rel.T)))
    wrench = wrenches_by_hand(boundary, normals, rho)
    tol = 4.1
    for contacts in ([5, 50, 95, 140], [11, 78, 101, 168], [20, 70, 110, 160]):
        c = np.array(contacts)
        placements = nearest_placements(boundary, c, tol, 5)
        eps, where = worst_placement(boundary, normals, c, torque_scale=rho, tolerance=tol)
        region = region_epsilon(boundary, normals, c, torque_scale=rho, tolerance=tol)
        assert eps == pytest.approx(float(region[0]), rel=1e-12) and eps > 0
        # Every placement in force closure: the least face distance, the first one of it.
        values = [
            float(face_epsilon(wrench[list(p)][None])[0]) for p in itertools.product(*placements)
        ]
        first = int(np.argmin(values))
        assert eps == pytest.approx(values[first], rel=1e-9)
        assert where.tolist() == list(list(itertools.product(*placements))[first])
    # At tolerance 0, the contacts themselves.
    c = np.array([5, 50, 95, 140])
    eps0, where0 = worst_placement(boundary, normals, c, torque_scale=rho, tolerance=0.0)
    assert where0.tolist() == c.tolist()
    assert eps0 == pytest.approx(ferrari_canny_epsilon(wrench[c]), rel=1e-12)


def test_worst_placement_out_of_force_closure_scores_zero_at_an_open_placement() -> None:
    """A group some of whose placements are open: 0, and the placement named is open."""
    boundary, normals = uneven_ellipse(45.0, 28.0, 180, seed=5)
    rel = boundary.points - boundary.center_of_mass
    rho = float(np.max(np.hypot(*rel.T)))
    wrench = wrenches_by_hand(boundary, normals, rho)
    c = np.array([0, 4, 8, 90])  # three fingers together, one across
    eps, where = worst_placement(boundary, normals, c, torque_scale=rho, tolerance=3.0)
    assert eps == 0.0
    assert len(set(where.tolist())) < 4 or not exact_force_closure(wrench[where])
    placements = nearest_placements(boundary, c, 3.0, 5)
    assert all(int(w) in p for w, p in zip(where, placements, strict=True))


def test_five_placements_per_finger_by_default() -> None:
    """The documented default (``samples=5``): the contact, and two either side, in
    region_samples, region_epsilon and worst_placement alike."""
    boundary, normals = uneven_ellipse(45.0, 28.0, 180, seed=5)
    index = np.array([10, 80])
    got = region_samples(boundary, index, 4.1)
    assert got.shape == (2, 5)
    assert got.tolist() == nearest_placements(boundary, index, 4.1, 5)
    rel = boundary.points - boundary.center_of_mass
    rho = float(np.max(np.hypot(*rel.T)))
    wrench = wrenches_by_hand(boundary, normals, rho)
    group = np.array([20, 70, 110, 160])
    placements = nearest_placements(boundary, group, 4.1, 5)
    want = region_epsilon_reference(wrench, placements)
    assert want > 0
    got_eps = region_epsilon(boundary, normals, group, torque_scale=rho, tolerance=4.1)
    assert float(got_eps[0]) == pytest.approx(want, rel=1e-9)
    eps, where = worst_placement(boundary, normals, group, torque_scale=rho, tolerance=4.1)
    assert eps == pytest.approx(want, rel=1e-9)
    assert all(int(w) in p for w, p in zip(where, placements, strict=True))
    # A group whose worst placement lies inside a region, not at its ends (which any
    # count of samples shares): there the count shows.
    group = np.array([35, 49, 101, 155])
    placements = nearest_placements(boundary, group, 4.1, 5)
    eps, where = worst_placement(boundary, normals, group, torque_scale=rho, tolerance=4.1)
    assert not all(int(w) in (p[0], p[-1]) for w, p in zip(where, placements, strict=True))
    assert eps == pytest.approx(region_epsilon_reference(wrench, placements), rel=1e-9)


def test_a_placement_halfway_between_two_points_takes_the_earlier() -> None:
    """On pixel outlines (1 px steps) a tolerance of 2.5 px puts the ends of a region
    exactly halfway between two points: the tie goes to the point earlier along the
    boundary, both sides of the contact and across the first point, so that a region
    and its epsilon do not depend on rounding."""
    side = [(x, 0) for x in range(20)] + [(20, y) for y in range(20)]
    side += [(x, 20) for x in range(20, 0, -1)] + [(0, y) for y in range(20, 0, -1)]
    pts = np.array(side, dtype=np.float64)
    boundary = Boundary(points=pts, center_of_mass=np.array([10.0, 10.0]), area=400.0)
    got = region_samples(boundary, np.array([10, 1, 78]), 2.5, 3)
    assert got.tolist() == [[7, 10, 12], [78, 1, 3], [75, 78, 0]]
