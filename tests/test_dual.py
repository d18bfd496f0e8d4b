"""Stage 3, the candidates' wrenches and dual points (``dualgrasp/_dual.py``), by hand.

Its own tests, fast: every field of :func:`dualgrasp.dual_points` against the formulas of
``docs/conventions.md`` evaluated point by point here, the candidate rule (fit error
strictly below the threshold, off the frame, a torque above the floor, and with
``region`` every point within that arc length smooth too) against a brute force over
every pair of boundary points, both ways round the closed boundary.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from dualgrasp import Boundary, InvalidParameterError, Normals, dual_points, torque_scale
from dualgrasp._dual import TORQUE_FLOOR

FloatArray = NDArray[np.float64]


def ellipse(m: int, seed: int, com: tuple[float, float] = (1.5, -2.0)) -> tuple[Boundary, Normals]:
    """An ellipse (40 x 25 px) at ``m`` unevenly spaced angles, exact inward normals,
    random fit errors; the centre of mass ``com`` off its middle."""
    rng = np.random.default_rng(seed)
    step = rng.uniform(0.3, 1.7, m)
    t = np.concatenate(([0.0], np.cumsum(step)[:-1])) * (2 * np.pi / step.sum())
    pts = np.column_stack((40 * np.cos(t), 25 * np.sin(t))) + 100.0
    n = -np.column_stack((np.cos(t) / 40, np.sin(t) / 25))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    b = Boundary(points=pts, center_of_mass=np.array([100.0, 100.0]) + com, area=np.pi * 1000)
    return b, Normals(normals=n, fit_error=rng.uniform(0.0, 2.0, m))


def arc_distance(points: FloatArray) -> FloatArray:
    """(m, m) distance along the closed boundary between every two points."""
    seg = np.hypot(*(np.roll(points, -1, axis=0) - points).T)
    arc = np.concatenate(([0.0], np.cumsum(seg)[:-1]))
    d = np.abs(arc[:, None] - arc[None, :])
    return np.minimum(d, seg.sum() - d)


def expected_candidates(
    b: Boundary, n: Normals, max_fit_error: float, region: float = 0.0
) -> list[int]:
    """The candidate rule point by point, in the search order (|tau| decreasing, then
    boundary index)."""
    smooth = n.fit_error < max_fit_error
    if b.on_frame is not None:
        smooth &= ~b.on_frame
    if region > 0:
        near = arc_distance(b.points) <= region
        smooth = np.array([smooth[i] and smooth[near[i]].all() for i in range(len(smooth))])
    rel = b.points - b.center_of_mass
    rho = max(float(np.hypot(*r)) for r in rel)
    out = []
    for i in np.flatnonzero(smooth):
        tau = rel[i, 0] * n.normals[i, 1] - rel[i, 1] * n.normals[i, 0]
        if abs(tau) > TORQUE_FLOOR * rho:
            out.append((-abs(tau), int(i)))
    return [i for _, i in sorted(out)]


def test_torque_scale_is_the_farthest_boundary_point() -> None:
    b, _ = ellipse(90, 1)
    rel = b.points - b.center_of_mass
    assert torque_scale(b) == pytest.approx(max(np.hypot(*r) for r in rel), rel=1e-15)
    # A degenerate boundary (every point on the centre of mass): 1, not 0 (no division
    # by zero downstream).
    flat = Boundary(points=np.full((4, 2), 3.0), center_of_mass=np.array([3.0, 3.0]), area=0.0)
    assert torque_scale(flat) == 1.0


def test_every_field_by_the_formulas() -> None:
    b, n = ellipse(150, 2)
    c = dual_points(b, n, max_fit_error=1.3)
    want = expected_candidates(b, n, 1.3)
    assert c.index.tolist() == want
    rho = torque_scale(b)
    assert c.torque_scale == rho
    for k, i in enumerate(c.index):
        (rx, ry), (nx, ny) = b.points[i] - b.center_of_mass, n.normals[i]
        tau = rx * ny - ry * nx
        assert c.torque[k] == pytest.approx(tau, rel=1e-12)
        assert c.wrench[k] == pytest.approx([nx, ny, tau / rho], rel=1e-12)
        assert c.dual[k] == pytest.approx([-ny / tau, nx / tau], rel=1e-12)
        assert c.sign[k] == np.sign(tau) and c.d[k] == pytest.approx(1 / abs(tau), rel=1e-12)
    assert np.all(np.diff(c.d) >= 0)
    assert c.at_infinity == 0


def test_a_fit_error_at_the_threshold_is_not_smooth() -> None:
    """``fit_error < max_fit_error``: strictly below (paper 3.4 a)."""
    b, n = ellipse(60, 3)
    fit = n.fit_error.copy()
    fit[[5, 17, 40]] = 0.75
    c = dual_points(b, Normals(n.normals, fit), max_fit_error=0.75)
    assert not {5, 17, 40} & set(c.index.tolist())
    assert c.index.tolist() == expected_candidates(b, Normals(n.normals, fit), 0.75)
    assert {5, 17, 40} <= set(dual_points(b, Normals(n.normals, fit), max_fit_error=0.76).index)


def test_a_normal_through_the_centre_of_mass_is_at_infinity() -> None:
    """With the centre of mass at the ellipse's middle, the normals at the ends of both
    axes pass through it: torque 0, no dual point, counted in ``at_infinity``."""
    m = 80
    t = np.arange(m) * (2 * np.pi / m)  # 0, pi/2, pi, 3pi/2 among them
    pts = np.column_stack((40 * np.cos(t), 25 * np.sin(t)))
    nrm = -np.column_stack((np.cos(t) / 40, np.sin(t) / 25))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    b = Boundary(points=pts, center_of_mass=np.zeros(2), area=np.pi * 1000)
    c = dual_points(b, Normals(nrm, np.zeros(m)), max_fit_error=1.0)
    assert not {0, 20, 40, 60} & set(c.index.tolist())
    assert c.at_infinity >= 4 and len(c) + c.at_infinity == m
    assert np.all(np.abs(c.torque) > TORQUE_FLOOR * c.torque_scale)


def test_frame_points_are_never_candidates() -> None:
    b, n = ellipse(100, 4)
    on_frame = np.zeros(100, dtype=bool)
    on_frame[10:30] = True
    framed = Boundary(b.points, b.center_of_mass, b.area, on_frame=on_frame)
    c = dual_points(framed, n, max_fit_error=2.5)
    assert c.index.tolist() == expected_candidates(framed, n, 2.5)
    assert not set(range(10, 30)) & set(c.index.tolist())
    assert len(dual_points(b, n, max_fit_error=2.5)) > len(c)


@pytest.mark.parametrize("region", [0.5, 1.0, 3.2, 7.5])
def test_with_a_region_every_point_within_it_must_be_smooth(region: float) -> None:
    """Against the brute force over every pair of points (arc length both ways round):
    rejected points near both ends of the listing, so the distance wraps round."""
    b, n = ellipse(160, 5)
    fit = np.where(np.random.default_rng(6).uniform(size=160) < 0.08, 5.0, 0.0)
    fit[[0, 158]] = 5.0  # near the first point, both ways
    normals = Normals(n.normals, fit)
    c = dual_points(b, normals, max_fit_error=1.0, region=region)
    want = expected_candidates(b, normals, 1.0, region)
    assert c.index.tolist() == want
    plain = dual_points(b, normals, max_fit_error=1.0)
    assert len(c) < len(plain)  # the region excluded some: the check is not vacuous
    if region < 3:
        return
    # Some point is excluded by a rejected point only across the first point (wrapping).
    d = arc_distance(b.points)
    seg = np.hypot(*(np.roll(b.points, -1, axis=0) - b.points).T)
    arc = np.concatenate(([0.0], np.cumsum(seg)[:-1]))
    straight = np.abs(arc[:, None] - arc[None, :])
    wraps = (d <= region) & (straight > region) & (fit[None, :] > 1.0)
    assert any(wraps[i].any() and fit[i] < 1.0 for i in range(160))


def test_a_region_with_nothing_rejected_keeps_everything() -> None:
    b, n = ellipse(50, 7)
    normals = Normals(n.normals, np.zeros(50))
    assert dual_points(b, normals, region=5.0).index.tolist() == expected_candidates(
        b, normals, 1.0
    )


def test_mismatched_shapes_are_refused() -> None:
    b, n = ellipse(40, 8)
    with pytest.raises(InvalidParameterError, match="one row per boundary point"):
        dual_points(b, Normals(n.normals[:-1], n.fit_error))
    with pytest.raises(InvalidParameterError, match="one row per boundary point"):
        dual_points(b, Normals(n.normals, n.fit_error[:-1]))
    with pytest.raises(InvalidParameterError, match="one entry per boundary point"):
        dual_points(Boundary(b.points, b.center_of_mass, b.area, on_frame=np.zeros(39, bool)), n)
