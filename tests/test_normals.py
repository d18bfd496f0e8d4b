"""Tangent regression, inward normals and the fit error (paper 3.2, docs/conventions.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from dualgrasp import (
    InvalidBoundaryError,
    InvalidParameterError,
    boundary_from_mask,
    boundary_from_points,
    fit_normals,
)

# --------------------------------------------------------------------------- references


def reference_fit(
    points: NDArray[np.float64], n: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Point by point, straight from the definition (docs/conventions.md, "Fit error").

    Returns the normals, the fit errors and the speeds ``beta`` (whose sign orients ``t``;
    0 where the window has no principal axis).
    """
    m = points.shape[0]
    a = n // 2
    normals = np.empty((m, 2))
    errors = np.empty(m)
    speeds = np.empty(m)
    for i in range(m):
        w = points[[(i + j) % m for j in range(-a, n - a + 1)]]
        d = w - w.mean(axis=0)
        vals, vecs = np.linalg.eigh(d.T @ d)
        t = vecs[:, 1]
        s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))))
        s -= s.mean()
        u = d @ t
        beta = float(s @ u / (s @ s))
        if beta < 0:
            t, u, beta = -t, -u, -beta
        normals[i] = (-t[1], t[0])
        # An isotropic scatter has no principal axis: report it as no speed at all.
        speeds[i] = beta if vals[1] - vals[0] > 1e-9 * vals[1] else 0.0
        model = w.mean(axis=0) + beta * s[:, None] * t[None, :]
        errors[i] = float(np.sum((w - model) ** 2))
    return normals, errors, speeds


def angle_deg(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    cos = np.sum(u * v, axis=1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
    return np.asarray(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), dtype=np.float64)


def square_boundary(size: int = 50) -> NDArray[np.float64]:
    mask = np.zeros((size + 10, size + 10), bool)
    mask[5 : 5 + size, 5 : 5 + size] = True
    return boundary_from_mask(mask).points


def disc_boundary(
    radius: float, cx: float, cy: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    size = int(2 * radius + 12)
    yy, xx = np.mgrid[:size, :size]
    mask = (xx - cx) ** 2 + (yy - cy) ** 2 <= radius**2
    return boundary_from_mask(mask).points, np.array([cx, cy])


# --------------------------------------------------------------------------- the paper's square


def test_square_fit_error_passes_from_the_sixth_pixel_of_every_edge() -> None:
    p = square_boundary()
    out = fit_normals(p)  # the paper's defaults: n = 10, threshold 1
    m = p.shape[0]
    corners = [(5, 5), (54, 5), (54, 54), (5, 54)]
    for corner in corners:
        k = int(np.flatnonzero((p == corner).all(axis=1))[0])
        for direction in (1, -1):
            # The corner pixel counts as the first: pixels 1-5 fail, the rest passes.
            along = out.fit_error[(k + direction * np.arange(25)) % m]
            assert np.all(along[:5] >= 1.0), (corner, direction, along[:6])
            assert np.all(along[5:] < 1.0), (corner, direction, along[:6])
            assert along[4] > 1.2  # not a near miss: the 5th pixel fails clearly
    assert np.count_nonzero(out.fit_error < 1.0) == 4 * (50 - 2 * 5)


def test_plain_total_least_squares_would_let_the_fifth_pixel_pass() -> None:
    # Why the progress term exists (docs/conventions.md, "Fit error").
    w = np.array([[0, 1], [0, 0]] + [[x, 0] for x in range(1, 10)], dtype=float)
    d = w - w.mean(axis=0)
    tls_residual = float(np.linalg.eigvalsh(d.T @ d)[0])
    assert 0.7 < tls_residual < 1.0
    _, e, _ = reference_fit(square_boundary(), 10)
    assert e.max() > 1.0
    p = square_boundary()
    k = int(np.flatnonzero((p == (5, 5)).all(axis=1))[0])
    assert fit_normals(p).fit_error[(k + 4) % p.shape[0]] > 1.0


def test_square_normals_are_exact_and_inward() -> None:
    p = square_boundary()
    out = fit_normals(p)
    ok = out.fit_error < 1.0
    expect = np.zeros_like(p)
    expect[p[:, 1] == 5] = (0, 1)  # top edge: inward is down (+y)
    expect[p[:, 1] == 54] = (0, -1)
    expect[p[:, 0] == 5] = (1, 0)
    expect[p[:, 0] == 54] = (-1, 0)
    np.testing.assert_array_equal(out.normals[ok], expect[ok])
    # No negative zeros: the same answer byte for byte whichever way it was computed.
    assert not np.any(np.signbit(out.normals) & (out.normals == 0))


# --------------------------------------------------------------------------- straight edges


def polygon_samples(vertices: list[tuple[float, float]], step: float) -> NDArray[np.float64]:
    out = []
    for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1], strict=True):
        n = max(1, round(math.hypot(x1 - x0, y1 - y0) / step))
        out += [(x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n) for k in range(n)]
    return np.array(out)


@pytest.mark.parametrize("theta", [0.0, math.pi / 2, 0.3, 1.1, -0.7, math.pi / 4, 1e-6])
def test_exact_straight_edges_give_the_analytic_normal(theta: float) -> None:
    # A rectangle rotated by theta, sampled finely along its edges (clockwise on screen).
    # 1e-6 rad: nearly axis-aligned, where only the better conditioned of the two
    # eigenvectors keeps the tiny slope (the other's component is a difference of
    # nearly equal sums).
    c, s = math.cos(theta), math.sin(theta)
    local = [(0.0, 0.0), (80.0, 0.0), (80.0, 40.0), (0.0, 40.0)]
    verts = [(100 + c * x - s * y, 50 + s * x + c * y) for x, y in local]
    b = boundary_from_points(polygon_samples(verts, 1.0))
    out = fit_normals(b.points)
    # Inward normals of the four edges: the local +y, -x, -y, +x directions, rotated.
    inward = [(-s, c), (-c, -s), (s, -c), (c, s)]
    vx = np.array(verts)
    for k in range(4):
        a0, a1 = vx[k], vx[(k + 1) % 4]
        edge = a1 - a0
        rel = b.points - a0
        t = rel @ edge / (edge @ edge)
        dist = np.abs(rel[:, 0] * edge[1] - rel[:, 1] * edge[0]) / np.linalg.norm(edge)
        length = float(np.linalg.norm(edge))
        # Windows (5 samples either side) clear of the corners.
        on = (dist < 1e-9) & (t * length > 5.5) & ((1 - t) * length > 5.5)
        assert on.sum() > 20
        np.testing.assert_allclose(out.normals[on], np.tile(inward[k], (on.sum(), 1)), atol=1e-12)
        assert np.all(out.fit_error[on] < 1e-18)


def test_vertical_and_horizontal_tangents_are_exact() -> None:
    p = np.array(
        [(0.0, y) for y in range(20, 0, -1)]
        + [(x, 0.0) for x in range(0, 20)]
        + [(20.0, y) for y in range(0, 20)]
        + [(x, 20.0) for x in range(20, 0, -1)]
    )
    out = fit_normals(p)
    left = (p[:, 0] == 0) & (p[:, 1] > 6) & (p[:, 1] < 14)
    right = (p[:, 0] == 20) & (p[:, 1] > 6) & (p[:, 1] < 14)
    assert np.all(out.normals[left] == (1.0, 0.0))
    assert np.all(out.normals[right] == (-1.0, 0.0))
    assert np.all(out.fit_error[left | right] == 0.0)


@pytest.mark.parametrize("theta_deg", [10.0, 26.57, 37.0, 45.0, 63.43, 80.0])
def test_digital_slanted_edges_give_nearly_the_analytic_normal(theta_deg: float) -> None:
    theta = math.radians(theta_deg)
    size = 220
    yy, xx = np.mgrid[:size, :size]
    # A half-plane below the line through (110, 110) at angle theta (y down).
    nx, ny = -math.sin(theta), math.cos(theta)
    mask = (xx - 110) * nx + (yy - 110) * ny >= 0
    mask &= (xx - 110) ** 2 + (yy - 110) ** 2 <= 100**2
    b = boundary_from_mask(mask)
    out = fit_normals(b.points)
    rel = b.points - 110
    on_line = (np.abs(rel @ np.array([nx, ny])) < 1.0) & (np.hypot(rel[:, 0], rel[:, 1]) < 80)
    assert on_line.sum() > 100
    err = angle_deg(out.normals[on_line], np.tile((nx, ny), (on_line.sum(), 1)))
    assert np.median(err) < 3.0
    assert err.max() < 8.0


# --------------------------------------------------------------------------- circles


@settings(max_examples=40, deadline=None)
@given(st.floats(20, 120), st.floats(0, 1), st.floats(0, 1))
def test_digital_circle_normals_point_to_the_centre(radius: float, fx: float, fy: float) -> None:
    cx, cy = radius + 6 + fx, radius + 6 + fy
    p, centre = disc_boundary(radius, cx, cy)
    out = fit_normals(p)
    err = angle_deg(out.normals, centre - p)
    assert err.max() < 8.0
    assert err.mean() < 2.5


def test_exact_circle_normals_are_radial_and_fit_error_grows_with_curvature() -> None:
    errors = []
    for radius in (20.0, 80.0, 320.0):
        m = int(2 * math.pi * radius)
        t = np.linspace(0, 2 * math.pi, m, endpoint=False)
        # Clockwise on screen (y down): the object (the disc) on the right.
        p = np.column_stack((radius * np.cos(t), radius * np.sin(t)))
        out = fit_normals(boundary_from_points(p).points)
        np.testing.assert_allclose(out.normals, -p / radius, atol=1e-9)
        errors.append(float(np.median(out.fit_error)))
    assert errors[0] > errors[1] > errors[2] > 0


# --------------------------------------------------------------------------- the definition


@settings(max_examples=60, deadline=None)
@given(
    st.integers(8, 60).flatmap(
        lambda m: st.tuples(
            st.lists(st.floats(2, 30), min_size=m, max_size=m),
            st.sampled_from([2, 3, 4, 7, 10, 14]),
        )
    )
)
def test_matches_the_definition_point_by_point(args: tuple[list[float], int]) -> None:
    radii, n = args
    m = len(radii)
    t = np.linspace(0, 2 * math.pi, m, endpoint=False)
    r = np.array(radii)
    p = np.column_stack((r * np.cos(t), r * np.sin(t)))
    out = fit_normals(p, n)
    normals, errors, speeds = reference_fit(p, n)
    np.testing.assert_allclose(out.fit_error, errors, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(out.normals, axis=1), 1.0, atol=1e-12)
    # The line is always the same; its sense only where the boundary really advances
    # along it (a symmetric spike goes out and back: beta ~ 0, no direction of travel).
    sure = speeds > 1e-6
    assert np.all(np.abs(np.sum(out.normals * normals, axis=1))[sure] > 1 - 1e-6)
    np.testing.assert_allclose(out.normals[sure], normals[sure], atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_fit_error_is_at_least_the_distance_residual(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 2 * np.pi, 40))
    p = np.column_stack((np.cos(t), np.sin(t))) * rng.uniform(5, 20, (40, 1))
    out = fit_normals(p, 10)
    for i in range(0, 40, 7):
        w = p[[(i + j) % 40 for j in range(-5, 6)]]
        d = w - w.mean(axis=0)
        assert out.fit_error[i] >= np.linalg.eigvalsh(d.T @ d)[0] - 1e-9


def test_reversing_the_boundary_flips_the_normals() -> None:
    p, _ = disc_boundary(30, 36.3, 36.7)
    out = fit_normals(p)
    rev = fit_normals(p[::-1].copy())
    np.testing.assert_allclose(rev.normals[::-1], -out.normals, atol=1e-12)
    np.testing.assert_allclose(rev.fit_error[::-1], out.fit_error, atol=1e-9)


def test_translation_does_not_change_the_fit() -> None:
    p, _ = disc_boundary(25, 31.2, 31.9)
    out = fit_normals(p)
    moved = fit_normals(p + np.array([1000.5, -300.25]))
    np.testing.assert_allclose(moved.normals, out.normals, atol=1e-9)
    np.testing.assert_allclose(moved.fit_error, out.fit_error, atol=1e-7)


def test_deterministic_byte_for_byte() -> None:
    p, _ = disc_boundary(40, 46.5, 46.1)
    a, b = fit_normals(p), fit_normals(p.copy())
    assert a.normals.tobytes() == b.normals.tobytes()
    assert a.fit_error.tobytes() == b.fit_error.tobytes()


def test_convex_boundary_normals_point_inside() -> None:
    p, centre = disc_boundary(15, 20.4, 20.6)
    out = fit_normals(p, 4)
    assert np.all(np.sum(out.normals * (centre - p), axis=1) > 0)


def test_short_boundary_wraps_around() -> None:
    p = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    out = fit_normals(p, 10)  # windows longer than the boundary: indices wrap
    assert out.normals.shape == (4, 2) and np.all(np.isfinite(out.fit_error))


@pytest.mark.parametrize("neighbors", [1, 0, -2, 2.0, True, "10"])
def test_bad_neighbors(neighbors: object) -> None:
    with pytest.raises(InvalidParameterError):
        fit_normals(square_boundary(), neighbors)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "points",
    [np.zeros((2, 2)), np.zeros((10, 3)), np.zeros(10), np.array([[0, 0], [1, 0], [math.nan, 1]])],
)
def test_bad_points(points: NDArray[np.float64]) -> None:
    with pytest.raises(InvalidBoundaryError):
        fit_normals(points)


def test_regular_polygon_whole_window_is_isotropic_but_finite() -> None:
    # A window covering all of a regular octagon has no principal axis at all.
    t = np.arange(8) * (2 * math.pi / 8)
    p = np.column_stack((np.cos(t), np.sin(t))) * 5.0
    out = fit_normals(p, 7)
    assert np.all(np.isfinite(out.normals))
    np.testing.assert_allclose(np.linalg.norm(out.normals, axis=1), 1.0)
    # Whatever axis is taken, the error lies between the distance residual (radius^2 * 8 / 2
    # on each axis) and the whole scatter.
    assert np.all(out.fit_error >= 100.0 - 1e-9) and np.all(out.fit_error <= 200.0 + 1e-9)


def _teardrop(wrap: bool) -> NDArray[np.float64]:
    """A circle of radius 30 px closed by two tangents meeting at a 60-degree tip, sampled
    every px or so, mirror-symmetric about the x axis to the last bit (coordinates on a
    1/1024 px grid, so that their mean is exact too), the tip halfway between two points.
    ``wrap``: those two points are the last and the first."""
    r, tip = 30.0, 60.0
    touch = np.array([r * 0.5, r * np.sqrt(3.0) / 2.0])  # where the upper tangent meets
    line_length = float(np.hypot(tip - touch[0], touch[1]))
    along = (np.arange(int(line_length)) + 0.5) / line_length
    line = np.array([tip, 0.0]) + along[:, None] * (touch - np.array([tip, 0.0]))
    theta = np.linspace(np.pi / 3.0, np.pi, int(r * 2.0 * np.pi / 3.0))[1:]
    arc = r * np.column_stack((np.cos(theta), np.sin(theta)))
    upper = np.round(np.vstack((line, arc)) * 1024.0) / 1024.0
    upper[-1, 1] = 0.0  # the point at 180 degrees, on the axis
    lower = upper[-2::-1] * np.array([1.0, -1.0])
    loop = np.vstack((upper, lower))  # from just above the tip, counter-clockwise
    return loop if wrap else np.roll(loop, 7, axis=0)


@pytest.mark.parametrize("wrap", [False, True])
def test_a_corner_between_two_points_is_one_corner_at_the_first(wrap: bool) -> None:
    """A corner halfway between two points bends them equally (a flat top): it is one
    corner, at the first of the two along the boundary (the last point, when the pair
    wraps around), not two. A teardrop has exactly this one corner."""
    from dualgrasp._normals import corner_indices

    p = _teardrop(wrap)
    m = len(p)
    first = m - 1 if wrap else 6  # the point just below the tip (x axis), then above it
    assert np.array_equal(p[first] * [1.0, -1.0], p[(first + 1) % m])
    assert corner_indices(p).tolist() == [first]


@pytest.mark.parametrize("chamfer", [1.0, 2.0])
def test_a_window_starting_at_a_corner_holds_no_point_behind_it(chamfer: float) -> None:
    """Right after a corner (within ``CORNER_GUARD``), a point's window lies all ahead of
    it, from the point itself: with no room behind it, it takes not one point from behind
    (the corner's, off the edge's line). A square of 100 px with its corners cut by
    ``chamfer`` px at 45 degrees, as exact points: every point of the four straight edges
    has that edge's inward normal exactly, the first of each edge included."""
    from dualgrasp import boundary_from_points
    from dualgrasp._normals import fit_normals_adaptive, robust_window
    from dualgrasp._subpixel import subpixel_boundary

    o, side, c = 10.25, 100.0, chamfer
    lo, hi = o, o + side
    octagon = [(lo + c, lo), (hi - c, lo), (hi, lo + c), (hi, hi - c)]
    octagon += [(hi - c, hi), (lo + c, hi), (lo, hi - c), (lo, lo + c)]
    sub = subpixel_boundary(boundary_from_points(np.array(octagon)), None)
    normals = fit_normals_adaptive(sub.points, robust_window(sub)[0]).normals
    x, y = sub.points.T
    inside = (x >= lo + c - 1e-9) & (x <= hi - c + 1e-9)
    across = (y >= lo + c - 1e-9) & (y <= hi - c + 1e-9)
    for on, normal in (
        (inside & (np.abs(y - lo) < 1e-9), (0.0, 1.0)),
        (inside & (np.abs(y - hi) < 1e-9), (0.0, -1.0)),
        (across & (np.abs(x - lo) < 1e-9), (1.0, 0.0)),
        (across & (np.abs(x - hi) < 1e-9), (-1.0, 0.0)),
    ):
        assert on.sum() > 90
        np.testing.assert_allclose(normals[on], np.broadcast_to(normal, (on.sum(), 2)), atol=1e-12)


def _windows_by_the_rule(corners: list[int], m: int, n: int, guard: int) -> list[tuple[int, int]]:
    """Step 2 of ``fit_normals_adaptive``, point by point: ``a`` steps behind and ``b``
    ahead, ``n / 2`` each away from corners; nearer, the window stops ``guard`` steps
    short of the corner and extends on the other side (``n`` in all); a window left
    shorter than ``MIN_WINDOW`` (within the guard) takes the side away from the corner,
    as far as it goes (``MIN_WINDOW`` to ``n`` steps); at a corner itself, ahead."""
    from dualgrasp._normals import MIN_WINDOW

    half, out = n // 2, []
    for i in range(m):
        to_next = min((c - i) % m for c in corners)  # a corner at i: both, 0 steps away
        to_prev = min((i - c) % m for c in corners)
        behind, ahead = to_prev - guard, to_next - guard
        a = max(min(half, behind), 0)
        b = max(min(n - half, ahead), 0)
        if a < half:
            b = max(min(n - a, ahead), 0)
        if b < n - half:
            a = max(min(n - b, behind), 0)
        if a + b < min(MIN_WINDOW, n):
            if ahead >= behind:
                a, b = 0, min(max(ahead, MIN_WINDOW), n)
            else:
                a, b = min(max(behind, MIN_WINDOW), n), 0
        out.append((a, b))
    return out


@pytest.mark.parametrize("corners", [[10, 50], [10, 13], [10, 18], [0, 30, 33, 57], [20]])
def test_the_windows_stop_short_of_the_corners_as_documented(corners: list[int]) -> None:
    """The windows of every point of a 60-point boundary with corners at the given
    places (far apart, 3 and 8 steps apart, at the first point and 3 steps before it,
    alone):
    those of the rule written out point by point. Windows of 12 steps, a guard of 2."""
    from dualgrasp._normals import CORNER_BEND, _corner_free_windows, _corners

    m, n, reach, guard = 60, 12, 1, 2
    bend = np.zeros(m)
    bend[corners] = CORNER_BEND + 10.0
    assert _corners(bend, reach).tolist() == corners
    a, b = _corner_free_windows(bend, reach, guard, n, m)
    assert list(zip(a.tolist(), b.tolist(), strict=True)) == _windows_by_the_rule(
        corners, m, n, guard
    )
