"""Boundaries from masks and from points: order, orientation, centre of mass, validation."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from dualgrasp import (
    InvalidBoundaryError,
    InvalidParameterError,
    NoObjectError,
    _boundary,
    boundary_from_mask,
    boundary_from_points,
)

# --------------------------------------------------------------------------- references


def shoelace(p: NDArray[np.float64]) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def outer_border_pixels(mask: NDArray[np.bool_]) -> set[tuple[int, int]]:
    """Object pixels 4-adjacent to the background that reaches the image's outside."""
    pad = np.pad(mask, 1)
    _, labels = cv2.connectedComponents((~pad).astype(np.uint8), connectivity=4)
    outside = labels == labels[0, 0]
    near = np.zeros_like(pad)
    near[1:] |= outside[:-1]
    near[:-1] |= outside[1:]
    near[:, 1:] |= outside[:, :-1]
    near[:, :-1] |= outside[:, 1:]
    ys, xs = np.nonzero(pad & near)
    return {(int(x) - 1, int(y) - 1) for x, y in zip(xs, ys, strict=True)}


def open_2x2(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Pixels lying in some full 2 x 2 block: the mask without its one-pixel-wide parts."""
    pad = np.pad(mask, 1)
    full = pad[:-1, :-1] & pad[1:, :-1] & pad[:-1, 1:] & pad[1:, 1:]
    out = full[:-1, :-1] | full[1:, :-1] | full[:-1, 1:] | full[1:, 1:]
    return np.array(out & mask, dtype=np.bool_)


def assert_well_formed(points: NDArray[np.float64]) -> None:
    """8-connected, one pixel per step, no repeated pixel, object on the right."""
    p = points.astype(np.int64)
    np.testing.assert_array_equal(p, points)  # integer pixel coordinates
    steps = np.abs(np.diff(np.vstack((p, p[:1])), axis=0)).max(axis=1)
    assert np.all(steps == 1)
    assert len({(int(x), int(y)) for x, y in p}) == len(p)
    assert shoelace(points) > 0


def ellipse(
    h: int, w: int, cx: float, cy: float, a: float, b: float, theta: float
) -> NDArray[np.bool_]:
    yy, xx = np.mgrid[:h, :w]
    u = (xx - cx) * math.cos(theta) + (yy - cy) * math.sin(theta)
    v = -(xx - cx) * math.sin(theta) + (yy - cy) * math.cos(theta)
    return np.array((u / a) ** 2 + (v / b) ** 2 <= 1.0, dtype=np.bool_)


def square_mask(size: int = 50, margin: int = 5) -> NDArray[np.bool_]:
    m = np.zeros((size + 2 * margin, size + 2 * margin), bool)
    m[margin : margin + size, margin : margin + size] = True
    return m


# --------------------------------------------------------------------------- from a mask


def test_square_boundary() -> None:
    b = boundary_from_mask(square_mask())
    assert b.points.shape == (4 * 49, 2)
    assert_well_formed(b.points)
    assert {(int(x), int(y)) for x, y in b.points} == outer_border_pixels(square_mask())
    np.testing.assert_array_equal(b.center_of_mass, [29.5, 29.5])
    assert b.area == 2500
    assert b.image_shape == (60, 60)
    assert not b.orientation_reversed


def test_object_on_the_right_on_screen() -> None:
    # Along the top edge of a square the object lies below (larger y): travel is +x.
    b = boundary_from_mask(square_mask())
    top = np.flatnonzero(b.points[:, 1] == 5)
    xs = b.points[top, 0]
    order = np.argsort(top)
    assert np.all(np.diff(xs[order][1:-1]) == 1)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(15, 45),
    st.floats(12, 28),
    st.floats(2.5, 14),
    st.floats(2.5, 14),
    st.floats(0, math.pi),
)
def test_ellipse_boundaries_are_the_outer_border(
    cx: float, cy: float, a: float, b: float, theta: float
) -> None:
    mask = ellipse(40, 60, cx, cy, a, b, theta)
    out = boundary_from_mask(mask)
    assert_well_formed(out.points)
    got = {(int(x), int(y)) for x, y in out.points}
    if np.array_equal(open_2x2(mask), mask):
        assert got == outer_border_pixels(mask)
    else:  # spurs at the tips are cut back (see test_one_pixel_spur_is_cut_back)
        assert got <= outer_border_pixels(mask)
    ys, xs = np.nonzero(mask)
    np.testing.assert_allclose(out.center_of_mass, [xs.mean(), ys.mean()], atol=1e-9)
    assert out.area == mask.sum()


def test_object_touching_the_border_gets_a_closed_boundary() -> None:
    mask = np.zeros((20, 30), bool)
    mask[:8, 5:25] = True  # touches the top edge
    mask[5:20, 20:30] = True  # and the right and bottom edges
    out = boundary_from_mask(mask)
    assert_well_formed(out.points)
    assert out.points[:, 1].min() == 0 and out.points[:, 0].max() == 29
    assert out.points[:, 1].max() == 19
    assert {(int(x), int(y)) for x, y in out.points} == outer_border_pixels(mask)
    assert out.area == mask.sum()


def test_whole_image_object() -> None:
    out = boundary_from_mask(np.ones((6, 9), bool))
    assert_well_formed(out.points)
    assert out.points.shape[0] == 2 * (6 + 9) - 4
    np.testing.assert_array_equal(out.center_of_mass, [4.0, 2.5])


def test_largest_object_by_area_holes_excluded() -> None:
    mask = np.zeros((80, 160), bool)
    ring = ellipse(80, 160, 40, 40, 30, 30, 0) & ~ellipse(80, 160, 40, 40, 27, 27, 0)
    disc = ellipse(80, 160, 120, 40, 15, 15, 0)
    mask |= ring | disc
    assert ring.sum() < disc.sum()  # the ring spans more, the disc has more pixels
    out = boundary_from_mask(mask)
    assert out.points[:, 0].min() >= 100  # the disc's
    assert out.area == disc.sum()
    ys, xs = np.nonzero(disc)
    np.testing.assert_allclose(out.center_of_mass, [xs.mean(), ys.mean()])


def test_equal_objects_take_the_first_in_raster_order() -> None:
    mask = np.zeros((30, 30), bool)
    mask[18:24, 2:8] = True
    mask[3:9, 20:26] = True  # same size, higher up: first in raster order
    out = boundary_from_mask(mask)
    assert out.points[:, 1].max() == 8


def test_part_with_a_hole_moves_the_centre_of_mass() -> None:
    mask = np.zeros((60, 60), bool)
    mask[10:50, 10:50] = True  # 40 x 40, pixel-centre mean (29.5, 29.5)
    mask[15:25, 30:40] = False  # 10 x 10 hole, mean (34.5, 19.5)
    a_outer, a_hole = 1600.0, 100.0
    expected = (a_outer * np.array([29.5, 29.5]) - a_hole * np.array([34.5, 19.5])) / (
        a_outer - a_hole
    )
    out = boundary_from_mask(mask)
    np.testing.assert_allclose(out.center_of_mass, expected, rtol=0, atol=1e-12)
    assert out.area == a_outer - a_hole
    # The hole is not part of the outer boundary.
    assert out.points.shape[0] == 4 * 39


def test_center_of_mass_override() -> None:
    out = boundary_from_mask(square_mask(), center_of_mass=(3.25, -1.5))
    np.testing.assert_array_equal(out.center_of_mass, [3.25, -1.5])
    assert out.area == 2500


@pytest.mark.parametrize(
    "bad", [(1.0,), (1.0, 2.0, 3.0), (math.nan, 0.0), (0.0, math.inf), "ab", ((1, 2), (3, 4))]
)
def test_center_of_mass_override_is_validated(bad: object) -> None:
    with pytest.raises(InvalidParameterError):
        boundary_from_mask(square_mask(), center_of_mass=bad)  # type: ignore[arg-type]
    points = boundary_from_mask(square_mask()).points
    with pytest.raises(InvalidParameterError):
        boundary_from_points(points, center_of_mass=bad)  # type: ignore[arg-type]


def test_one_pixel_spur_is_cut_back() -> None:
    base = square_mask(20, 10)
    mask = base.copy()
    mask[3:10, 19] = True  # a 1-px spur sticking up from the top edge (y = 10)
    mask[5, 12:19] = True  # with a branch
    out = boundary_from_mask(mask)
    assert_well_formed(out.points)
    # What remains of the spur is its root pixel, a one-pixel tip on the edge.
    tipped = base.copy()
    tipped[9, 19] = True
    assert {(int(x), int(y)) for x, y in out.points} == outer_border_pixels(tipped)
    assert out.area == mask.sum()  # the part is all of it
    ys, xs = np.nonzero(mask)
    np.testing.assert_allclose(out.center_of_mass, [xs.mean(), ys.mean()])


def test_one_pixel_neck_keeps_the_larger_lobe() -> None:
    mask = np.zeros((40, 70), bool)
    big = np.zeros_like(mask)
    big[5:35, 5:35] = True
    small = np.zeros_like(mask)
    small[12:28, 45:61] = True
    mask |= big | small
    mask[20, 35:45] = True  # a 1-px neck joining the lobes: one object
    _, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    assert labels.max() == 1
    out = boundary_from_mask(mask)
    assert_well_formed(out.points)
    tipped = big.copy()
    tipped[20, 35] = True  # the neck's first pixel stays as a tip
    assert {(int(x), int(y)) for x, y in out.points} == outer_border_pixels(tipped)
    assert out.area == mask.sum()


def test_diagonal_joint_keeps_the_larger_lobe() -> None:
    mask = np.zeros((30, 30), bool)
    mask[2:12, 2:12] = True
    mask[12:18, 12:18] = True  # touches the first square at one corner only
    out = boundary_from_mask(mask)
    assert_well_formed(out.points)
    assert out.points.max() <= 11
    assert out.area == 136


def test_boundary_walk_splitting_on_a_random_blob_is_simple() -> None:
    rng = np.random.default_rng(4)
    for _ in range(30):
        mask = rng.random((30, 30)) < 0.55
        try:
            out = boundary_from_mask(mask)
        except NoObjectError:
            continue
        assert_well_formed(out.points)
        # A simple pixel loop: the polygon through the pixel centres does not cross itself.
        boundary_from_points(out.points)


@pytest.mark.parametrize(
    ("mask", "reason"),
    [
        (np.zeros((10, 10), bool), "no object pixel"),
        (np.pad(np.ones((2, 2), bool), 3), "too small"),  # 4 boundary pixels
        # 3 pixels in an L: a simple walk of exactly 3 pixels enclosing area (a triangle),
        # so too small, not too thin.
        (np.pad(np.array([[1, 1], [1, 0]], bool), 3), "too small"),
        (np.pad(np.ones((1, 8), bool), 3), "too thin"),  # a line: no area
        (np.eye(12, dtype=bool), "too thin"),  # a diagonal line
    ],
)
def test_no_usable_object(mask: NDArray[np.bool_], reason: str) -> None:
    with pytest.raises(NoObjectError, match=reason):
        boundary_from_mask(mask)


def test_two_pixel_wide_diagonal_band_has_a_boundary() -> None:
    # No 2 x 2 block anywhere, yet every pixel is visited once: a thin parallelogram.
    mask = np.eye(12, dtype=bool) | np.eye(12, k=1, dtype=bool)
    out = boundary_from_mask(mask)
    assert_well_formed(out.points)
    assert out.points.shape[0] == mask.sum()


def test_smallest_usable_object_is_3_by_3() -> None:
    out = boundary_from_mask(np.pad(np.ones((3, 3), bool), 2))
    assert out.points.shape == (8, 2)
    np.testing.assert_array_equal(out.center_of_mass, [3.0, 3.0])


def test_integer_mask_is_accepted_and_wrong_shapes_are_not() -> None:
    out = boundary_from_mask(square_mask().astype(np.uint8) * 7)  # type: ignore[arg-type]
    assert out.area == 2500
    with pytest.raises(InvalidParameterError):
        boundary_from_mask(np.ones((4, 4, 4), bool))
    with pytest.raises(InvalidParameterError):
        boundary_from_mask(np.ones((10, 10)) * 0.5)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- from points


def rectangle_points(
    x0: float, y0: float, w: float, h: float, step: float = 1.0
) -> NDArray[np.float64]:
    """Clockwise on screen (object on the right), sampled every ``step``."""
    top = [(x0 + k * step, y0) for k in range(int(w / step))]
    right = [(x0 + w, y0 + k * step) for k in range(int(h / step))]
    bottom = [(x0 + w - k * step, y0 + h) for k in range(int(w / step))]
    left = [(x0, y0 + h - k * step) for k in range(int(h / step))]
    return np.array(top + right + bottom + left, dtype=np.float64)


def test_points_in_the_conventional_orientation_are_kept() -> None:
    p = rectangle_points(10, 20, 30, 12)
    out = boundary_from_points(p)
    assert not out.orientation_reversed
    np.testing.assert_array_equal(out.points, p)
    assert out.area == pytest.approx(360.0)
    np.testing.assert_allclose(out.center_of_mass, [25.0, 26.0])
    assert out.image_shape is None


def test_reversed_points_are_normalised() -> None:
    p = rectangle_points(10, 20, 30, 12)
    rev = p[::-1].copy()
    out = boundary_from_points(rev)
    assert out.orientation_reversed
    assert shoelace(out.points) > 0
    np.testing.assert_array_equal(out.points[0], rev[0])  # first point kept first
    # Same cyclic sequence as the conventional one.
    start = int(np.flatnonzero((p == rev[0]).all(axis=1))[0])
    np.testing.assert_array_equal(out.points, np.roll(p, -start, axis=0))
    np.testing.assert_allclose(out.center_of_mass, [25.0, 26.0])


def test_l_shape_centroid_is_the_area_centroid() -> None:
    # An L: 20 x 4 bar on top of a 4 x 16 leg; centroid from the two rectangles.
    verts = [(0, 0), (20, 0), (20, 4), (4, 4), (4, 20), (0, 20)]
    dense = []
    for (x0, y0), (x1, y1) in zip(verts, verts[1:] + verts[:1], strict=True):
        n = int(max(abs(x1 - x0), abs(y1 - y0)))
        dense += [(x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n) for k in range(n)]
    out = boundary_from_points(dense)
    a1, c1 = 80.0, np.array([10.0, 2.0])
    a2, c2 = 64.0, np.array([2.0, 12.0])
    np.testing.assert_allclose(out.center_of_mass, (a1 * c1 + a2 * c2) / (a1 + a2), atol=1e-12)
    assert out.area == pytest.approx(144.0)


def test_consecutive_repeats_and_closing_point_are_dropped() -> None:
    p = rectangle_points(0, 0, 4, 4)  # 16 points
    padded = np.vstack((p[:3], p[2:3], p[2:3], p[3:], p[:1]))
    out = boundary_from_points(padded)
    np.testing.assert_array_equal(out.points, p)


def test_three_points_are_enough_and_two_are_not() -> None:
    triangle = [(0.0, 0.0), (10.0, 0.0), (0.0, 10.0)]
    assert boundary_from_points(triangle).points.shape == (3, 2)
    with pytest.raises(InvalidBoundaryError, match="at least 3"):
        boundary_from_points(triangle[:2])
    with pytest.raises(InvalidBoundaryError, match="at least 3"):
        boundary_from_points([*triangle[:2], triangle[1]])  # a repeat does not count
    with pytest.raises(InvalidBoundaryError, match="at least 3"):
        boundary_from_points([*triangle[:2], triangle[0]])  # nor does a closing point
    with pytest.raises(InvalidBoundaryError, match="at least 3"):
        boundary_from_points([(1.0, 1.0)] * 20)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((10, 3)),
        np.zeros(20),
        np.zeros((5, 2, 2)),
        [[1, 2], [3]],
        [["a", "b"]] * 10,
        np.array([[1 + 1j, 2]] * 10),
        np.ones((10, 2), bool),
    ],
)
def test_wrong_shape_or_type(bad: object) -> None:
    with pytest.raises(InvalidBoundaryError, match=r"\(m, 2\)"):
        boundary_from_points(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_not_finite(value: float) -> None:
    p = rectangle_points(0, 0, 10, 10)
    p[5, 1] = value
    with pytest.raises(InvalidBoundaryError, match="point 5 is not finite"):
        boundary_from_points(p)


def test_huge_coordinates_are_refused() -> None:
    p = rectangle_points(0, 0, 10, 10) * 1e15
    with pytest.raises(InvalidBoundaryError, match="within"):
        boundary_from_points(p)


def test_zero_area() -> None:
    line = [(k, 2 * k) for k in range(10)] + [(9 - k, 18 - 2 * k) for k in range(1, 9)]
    with pytest.raises(InvalidBoundaryError, match="no area"):
        boundary_from_points(line)


def test_figure_eight_crosses_itself() -> None:
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    p = np.column_stack((10 * np.sin(t), 5 * np.sin(2 * t) + 0.3 * np.cos(t)))
    with pytest.raises(InvalidBoundaryError, match="crosses or touches"):
        boundary_from_points(p)


def test_bow_tie_crosses_itself() -> None:
    # Unequal lobes, so that the area does not vanish: the crossing must be found.
    p = [(0, 0), (2, 1), (4, 2), (6, 3), (8, 4), (8, 0), (6, 0.5), (4, 1), (2, 3), (0, 6)]
    with pytest.raises(InvalidBoundaryError, match="crosses or touches") as info:
        boundary_from_points(p)
    assert info.value.code == "invalid_boundary"


def test_touching_a_vertex_is_refused() -> None:
    p = rectangle_points(0, 0, 10, 10).tolist()
    # A notch from the bottom edge up to a vertex exactly on the top edge.
    notch = [(6.0, 10.0), (5.0, 0.0), (4.0, 10.0)]
    i = p.index([6.0, 10.0])
    p = p[:i] + notch + p[i + 5 :]
    with pytest.raises(InvalidBoundaryError, match="crosses or touches"):
        boundary_from_points(p)


def test_repeated_vertex_is_refused() -> None:
    p = rectangle_points(0, 0, 10, 10).tolist()
    p.insert(20, p[5])  # not consecutive: a pinch
    with pytest.raises(InvalidBoundaryError, match="crosses or touches"):
        boundary_from_points(p)


def test_fold_back_spike_is_refused() -> None:
    p = rectangle_points(0, 0, 10, 10).tolist()
    i = p.index([5.0, 0.0])
    p = [*p[: i + 1], [5.0, -4.0], *p[i:]]  # out and straight back
    with pytest.raises(InvalidBoundaryError, match="crosses or touches"):
        boundary_from_points(p)


def test_near_touching_is_accepted() -> None:
    p = rectangle_points(0, 0, 10, 10).tolist()
    i = p.index([6.0, 10.0])
    p = [*p[:i], (6.0, 10.0), (5.0, 1e-9), (4.0, 10.0), *p[i + 5 :]]
    out = boundary_from_points(p)
    assert out.points.shape[0] == len(p)


# --------------------------------------------------------------------------- crossings


def exact_meet(
    p1: tuple[Fraction, Fraction],
    p2: tuple[Fraction, Fraction],
    q1: tuple[Fraction, Fraction],
    q2: tuple[Fraction, Fraction],
) -> bool:
    """Whether two closed segments share a point, in exact arithmetic."""

    def orient(
        a: tuple[Fraction, Fraction], b: tuple[Fraction, Fraction], c: tuple[Fraction, Fraction]
    ) -> int:
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return (v > 0) - (v < 0)

    def on(
        a: tuple[Fraction, Fraction], b: tuple[Fraction, Fraction], c: tuple[Fraction, Fraction]
    ) -> bool:
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(
            a[1], b[1]
        )

    o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return (
        (o1 == 0 and on(p1, p2, q1))
        or (o2 == 0 and on(p1, p2, q2))
        or (o3 == 0 and on(q1, q2, p1))
        or (o4 == 0 and on(q1, q2, p2))
    )


def brute_force_is_simple(points: NDArray[np.float64]) -> bool:
    """O(m^2) reference: no two non-adjacent edges meet, no adjacent edges fold back."""
    v = [(Fraction(float(x)), Fraction(float(y))) for x, y in points]
    m = len(v)
    edges = [(v[k], v[(k + 1) % m]) for k in range(m)]
    for k in range(m):
        a, b = edges[k]
        c = edges[(k + 1) % m][1]
        cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1])
        if cross == 0 and dot < 0:
            return False
    for i in range(m):
        for j in range(i + 2, m):
            if i == 0 and j == m - 1:
                continue
            if exact_meet(*edges[i], *edges[j]):
                return False
    return True


def polygons() -> st.SearchStrategy[NDArray[np.float64]]:
    """Star-shaped (mostly simple) and random (mostly crossing) polygons, some on a grid."""
    star = st.builds(
        lambda ang, rad, snap: _star(ang, rad, snap),
        st.lists(st.floats(0, 2 * math.pi), min_size=8, max_size=40, unique=True),
        st.lists(st.floats(0.5, 10), min_size=40, max_size=40),
        st.booleans(),
    )
    random = st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), min_size=8, max_size=30).map(
        lambda v: np.array(v, dtype=np.float64)
    )
    return st.one_of(star, random)


def _star(ang: list[float], rad: list[float], snap: bool) -> NDArray[np.float64]:
    a = np.sort(np.array(ang))
    r = np.array(rad[: a.size])
    p = np.column_stack((r * np.cos(a), r * np.sin(a)))
    return np.round(p * 2) / 2 if snap else p


def dedupe(p: NDArray[np.float64]) -> NDArray[np.float64]:
    return p[np.any(p != np.roll(p, 1, axis=0), axis=1)]


@settings(max_examples=300, deadline=None)
@given(polygons())
def test_crossing_check_agrees_with_brute_force(p: NDArray[np.float64]) -> None:
    p = dedupe(p)
    if p.shape[0] < 8 or abs(shoelace(p)) <= 1e-9:
        return
    simple = brute_force_is_simple(p)
    if simple:
        out = boundary_from_points(p)
        assert out.area == pytest.approx(abs(shoelace(p)))
    else:
        with pytest.raises(InvalidBoundaryError, match="crosses or touches"):
            boundary_from_points(p)


@pytest.mark.parametrize("strategy", ["grid", "refined grid", "across", "angle"])
@settings(max_examples=120, deadline=None)
@given(p=polygons())
def test_every_crossing_strategy_agrees_with_brute_force(
    strategy: str, p: NDArray[np.float64]
) -> None:
    p = dedupe(p)
    if p.shape[0] < 4:
        return
    a, b = p, np.roll(p, -1, axis=0)
    m = p.shape[0]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    if strategy in ("grid", "refined grid"):
        limit = 2 if strategy == "refined grid" else _boundary._CELL_LIMIT
        old = _boundary._CELL_LIMIT
        _boundary._CELL_LIMIT = limit
        try:
            origin = lo.min(axis=0)
            span = float(np.max(hi.max(axis=0) - origin))
            cell = float(np.hypot(*(b - a).T).mean())
            found = _boundary._grid_crossing(a, b, np.arange(m), m, origin, span, cell, 0)
        finally:
            _boundary._CELL_LIMIT = old
    else:
        make = _boundary._across_intervals if strategy == "across" else _boundary._angle_intervals
        found = _boundary._Sweep(*make(a, b)).run(a, b, m)
    i, j = np.triu_indices(m, 2)
    reference = _boundary._meeting_pair(a, b, i.astype(np.intp), j.astype(np.intp), m)
    assert (found is None) == (reference is None)


def test_large_simple_boundary_and_one_crossing_in_it() -> None:
    m = 30000
    t = np.linspace(0, 2 * np.pi, m, endpoint=False)
    r = 1000 + 80 * np.sin(9 * t)
    p = np.column_stack((r * np.cos(t), r * np.sin(t)))
    out = boundary_from_points(p)
    assert out.points.shape == (m, 2)
    bad = p.copy()
    k = m // 3
    bad[[k, k + 1]] = bad[[k + 1, k]]  # two vertices swapped: a tiny crossing
    assert _boundary._first_crossing(p) is None
    assert _boundary._first_crossing(bad) is not None
    with pytest.raises(InvalidBoundaryError, match="crosses"):
        boundary_from_points(bad)


def test_comb_and_spiral_are_simple() -> None:
    teeth = []
    for k in range(2000):
        teeth += [(k * 1.0, 0.0), (k * 1.0, 300.0), (k + 0.5, 300.0), (k + 0.5, 1.0)]
    teeth += [(2000.0, 1.0), (2000.0, -5.0), (-1.0, -5.0), (-1.0, 0.0)]
    comb = np.array(teeth)
    rot = np.array([[math.cos(0.4), -math.sin(0.4)], [math.sin(0.4), math.cos(0.4)]])
    th = np.linspace(0, 60 * np.pi, 5000)
    r = 1 + th
    spiral = np.vstack(
        (
            np.column_stack((r * np.cos(th), r * np.sin(th))),
            np.column_stack(((r - 0.5) * np.cos(th), (r - 0.5) * np.sin(th)))[::-1],
        )
    )
    for p in (comb, comb @ rot.T, spiral):
        assert _boundary._first_crossing(p) is None
        q = p.copy()
        q[len(q) // 2 + 1] = q[len(q) // 2 - 5]  # a pinch onto an earlier vertex
        assert _boundary._first_crossing(q) is not None


def test_orientation_sign_is_exact_near_degeneracy() -> None:
    p = np.array([[0.1, 0.1]])
    q = np.array([[0.3, 0.3]])
    r = np.array([[0.7, 0.7]])  # collinear as decimals, not as doubles
    exact = (Fraction(0.3) - Fraction(0.1)) * (Fraction(0.7) - Fraction(0.1)) - (
        Fraction(0.3) - Fraction(0.1)
    ) * (Fraction(0.7) - Fraction(0.1))
    assert _boundary._orient_sign(p, q, r)[0] == (exact > 0) - (exact < 0)
    r2 = np.array([[0.7, 0.7 + 2**-52]])
    exact2 = (Fraction(0.3) - Fraction(0.1)) * (Fraction(0.7 + 2**-52) - Fraction(0.1)) - (
        Fraction(0.3) - Fraction(0.1)
    ) * (Fraction(0.7) - Fraction(0.1))
    assert _boundary._orient_sign(p, q, r2)[0] == (exact2 > 0) - (exact2 < 0)


def _stars(seed: int) -> list[NDArray[np.float64]]:
    """Closed polygons of 60-120 short edges spread over many grid cells: star polygons
    (simple), the same with two neighbouring vertices swapped (one small crossing) and
    with one vertex pinched onto another (touching), on a 0.5 px lattice so that
    vertices fall on cell lines."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(2):
        m = int(rng.integers(60, 120))
        t = np.sort(rng.uniform(0, 2 * np.pi, m))
        r = rng.uniform(20, 40, m)
        star = np.column_stack((r * np.cos(t), r * np.sin(t)))
        swapped, pinched = star.copy(), star.copy()
        k = int(rng.integers(0, m - 1))
        swapped[[k, k + 1]] = swapped[[k + 1, k]]
        pinched[m // 2] = pinched[m // 2 - 7]
        out += [np.round(p * 2) / 2 for p in (star, swapped, pinched)]
    return [dedupe(p) for p in out]


@pytest.mark.parametrize("shift", [(-7000.0, -3000.0), (4000.0, 2500.0)])
def test_grid_search_finds_every_crossing_wherever_the_boundary_lies(
    shift: tuple[float, float], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The grid (taken when no sweep is selective: forced here with a sweep budget of
    nothing) finds a meeting pair exactly when brute force does, in negative coordinates
    as in positive ones (its box starts at the lowest extent, spans the largest), with
    crowded cells refined or not."""
    monkeypatch.setattr(_boundary, "_SWEEP_PAIRS_PER_EDGE", 0)
    answers = set()
    for limit in (_boundary._CELL_LIMIT, 2):
        monkeypatch.setattr(_boundary, "_CELL_LIMIT", limit)
        for p in _stars(22):
            p = p + np.array(shift)
            m = p.shape[0]
            a, b = p, np.roll(p, -1, axis=0)
            i, j = np.triu_indices(m, 2)
            meet = _boundary._meeting_pair(a, b, i.astype(np.intp), j.astype(np.intp), m)
            # Adjacent edges folding back (exact: the coordinates are halves).
            u, v = b - a, np.roll(b - a, -1, axis=0)
            fold = (u[:, 0] * v[:, 1] == u[:, 1] * v[:, 0]) & (np.einsum("ij,ij->i", u, v) < 0)
            found = _boundary._first_crossing(p)
            assert (found is None) == (meet is None and not fold.any())
            answers.add(found is None)
    assert answers == {True, False}


def test_grid_search_keeps_the_edges_on_its_box_far_from_the_origin(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """At 300 000 px with 0.01 px edges the box's rounding pad (1e-9 of a cell) is below
    the coordinates' spacing, so the leftmost, vertical edges lie exactly on the box's
    side, as the rightmost on its far side: they are still clipped to it (not divided
    0 / 0, not left out), and a vertex pinched onto one of them is found."""
    monkeypatch.setattr(_boundary, "_SWEEP_PAIRS_PER_EDGE", 0)
    k = np.arange(100) / 100.0
    one, zero = np.ones(100), np.zeros(100)
    square = np.vstack(
        (
            np.column_stack((k, zero)),
            np.column_stack((one, k)),
            np.column_stack((1.0 - k, one)),
            np.column_stack((zero, 1.0 - k)),
        )
    )
    p = square + 300_000.0
    assert _boundary._first_crossing(p) is None
    left = p.copy()
    left[250] = left[350]  # a vertex of the top side moved onto one of the left side
    assert _boundary._first_crossing(left) is not None
    right = p.copy()
    right[250] = right[150]  # and one onto the right side, on the box's far side
    assert _boundary._first_crossing(right) is not None


def test_orientation_of_pixel_coordinates_beyond_2_to_the_25_is_exact() -> None:
    """Integers below 2^26 of both signs: the products of their differences need 54
    bits, so the float determinant (0 here) is not the exact one (1)."""
    p = np.array([[-67108223.0, -67108269.0]])
    q = np.array([[67108796.0, 66473846.0]])
    r = np.array([[26937593.0, 26492670.0]])
    exact = (Fraction(q[0, 0]) - Fraction(p[0, 0])) * (Fraction(r[0, 1]) - Fraction(p[0, 1])) - (
        Fraction(q[0, 1]) - Fraction(p[0, 1])
    ) * (Fraction(r[0, 0]) - Fraction(p[0, 0]))
    assert exact == 1
    assert _boundary._orient_sign(p, q, r)[0] == 1
    assert _boundary._orient_sign(p, r, q)[0] == -1


def test_grid_lists_an_edge_in_every_cell_it_crosses() -> None:
    """An edge across a cell line (from column 0 into column 1) crossed, in column 0, by
    an edge lying in that column alone: the pair is found in the cell they share."""
    a = np.array([[0.6, 0.5], [5.0, 5.0], [0.7, 0.2], [9.0, 9.0]])
    b = np.array([[1.05, 0.5], [5.5, 5.0], [0.7, 0.8], [9.5, 9.0]])
    ids = np.array([0, 2], dtype=np.intp)
    found = _boundary._grid_crossing(a, b, ids, 4, np.zeros(2), 2.0, 1.0, 0)
    assert found == (0, 2)
    # The same across a row line.
    a2, b2 = a[:, ::-1].copy(), b[:, ::-1].copy()
    assert _boundary._grid_crossing(a2, b2, ids, 4, np.zeros(2), 2.0, 1.0, 0) == (0, 2)


def test_the_grid_starts_from_cells_of_the_mean_edge_length(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The grid's first cells are as long as the mean edge (not the whole box, which
    would need level after level of refinement to separate anything, down to the pair
    by pair test past _MAX_DEPTH): a 10,000-edge spiral (the grid forced by a sweep
    budget of nothing) is separated with one refinement at most, where its centre
    crowds, no cell left to the pair by pair test, and found simple."""
    monkeypatch.setattr(_boundary, "_SWEEP_PAIRS_PER_EDGE", 0)
    th = np.linspace(0, 60 * np.pi, 5000)
    r = 1 + th
    spiral = np.vstack(
        (
            np.column_stack((r * np.cos(th), r * np.sin(th))),
            np.column_stack(((r - 0.5) * np.cos(th), (r - 0.5) * np.sin(th)))[::-1],
        )
    )
    depths: list[int] = []
    grid = _boundary._grid_crossing

    def record(*args: Any) -> tuple[int, int] | None:
        depths.append(args[-1])
        return grid(*args)

    def no_brute(*args: Any) -> tuple[int, int] | None:
        raise AssertionError("a cell of the spiral was tested pair by pair")

    monkeypatch.setattr(_boundary, "_grid_crossing", record)
    monkeypatch.setattr(_boundary, "_brute_crossing", no_brute)
    assert _boundary._first_crossing(spiral) is None
    assert depths and max(depths) <= 1, depths


@pytest.mark.parametrize(
    ("points", "distinct"),
    [([(2.0, 3.0), (2.0, 3.0)], 1), ([(2.0, 3.0), (5.0, 3.0)], 2), ([(2.0, 3.0)], 1)],
)
def test_too_few_points_are_counted_after_their_repeats(
    points: list[tuple[float, float]], distinct: int
) -> None:
    """The refusal of a boundary of fewer than 3 points counts its distinct points, as
    its message says ("after dropping consecutive repeats"): two equal points are one,
    however few were given."""
    with pytest.raises(InvalidBoundaryError, match=f"distinct points, got {distinct} "):
        boundary_from_points(points)


def test_the_angle_sweeps_arcs_cover_every_direction_of_their_edges() -> None:
    """Each edge's arc of directions, seen from the vertices' mean (``_angle_intervals``,
    arcs across the branch cut listed twice), holds the direction of every point along
    the edge: checked at 33 points of each edge of random polygons about and away from
    their mean, short and long edges, turning either way."""
    rng = np.random.default_rng(22)
    wholes = 0
    # The first polygon's first edge runs through its vertices' mean (the origin).
    polygons = [np.array([(-2.0, 0.0), (2.0, 0.0), (1.0, 3.0), (-1.0, -3.0)])]
    for _ in range(20):
        m = int(rng.integers(5, 40))
        scale = rng.uniform(0.5, 50.0)
        polygons.append(rng.normal(0.0, 1.0, (m, 2)) * scale + rng.normal(0, 20, 2))
    for p in polygons:
        m = p.shape[0]
        a, b = p, np.roll(p, -1, axis=0)
        lo, hi, edge = _boundary._angle_intervals(a, b)
        c = a.mean(axis=0)
        t = np.linspace(0.0, 1.0, 33)[:, None]
        for k in range(m):
            along = a[k] + t * (b[k] - a[k]) - c
            ang = np.arctan2(along[:, 1], along[:, 0])
            arcs = edge == k
            inside = (ang[:, None] >= lo[arcs] - 1e-12) & (ang[:, None] <= hi[arcs] + 1e-12)
            # A point on the mean itself has no direction.
            assert (inside.any(axis=1) | (np.hypot(*along.T) == 0)).all(), (m, k)
            # ... and no wider than the edge's own turn (its directions turn monotonically),
            # widened by the 1e-9 rad pad, unless the whole circle is taken: for an edge
            # passing within 1e-6 of the picture's scale of the mean, or turning by pi.
            first = int(np.flatnonzero(arcs)[0])
            turn = abs(float(np.unwrap(ang)[-1] - ang[0]))
            d = b[k] - a[k]
            foot = np.clip(-np.dot(a[k] - c, d) / np.dot(d, d), 0.0, 1.0)
            gap = float(np.hypot(*(a[k] - c + foot * d)))
            if (lo[first], hi[first]) == (-4.0, 4.0):
                scale = float(np.abs(np.vstack((a, b)) - c).max())
                assert gap <= 1e-6 * scale or turn >= math.pi - 1e-6, (m, k)
            else:
                assert hi[first] - lo[first] <= turn + 2e-9 + 1e-12, (m, k)
            wholes += (lo[first], hi[first]) == (-4.0, 4.0)
    assert wholes >= 1


def _crowded_crossing_case() -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    """35 short vertical edges across the row line y = 2 in column 0 of a 3 x 3 grid of
    unit cells, and beside them an edge ``A`` across that line crossed at y = 1.91 (in
    row 1) by an edge ``B`` lying in row 1 alone. Every edge is one piece (shorter than
    half a cell). Edges at even indices only, so that no two of them are adjacent."""
    segments = [((0.1 + 0.02 * k, 1.8), (0.1 + 0.02 * k, 2.2)) for k in range(35)]
    segments += [((0.85, 1.8), (0.95, 2.2)), ((0.95, 1.8), (0.85, 1.95))]
    n = len(segments)
    a = np.full((2 * n + 1, 2), 50.0)
    b = np.full((2 * n + 1, 2), 51.0)
    ids = np.arange(0, 2 * n, 2, dtype=np.intp)
    for k, (start, end) in zip(ids, segments, strict=True):
        a[k], b[k] = start, end
    return a, b, ids


def test_the_grid_lists_a_piece_in_the_cells_of_its_own_rows_and_columns() -> None:
    """A crossing inside a crowded cell is searched in that cell's own box: each piece must
    be listed in the cells of its own rows and columns (a piece listed in the rows above
    and below its own sends the crowded cell's search to a box without the crossing),
    here in row 1 of column 0, along y and, transposed, along x."""
    a, b, ids = _crowded_crossing_case()
    m = a.shape[0]
    want = (int(ids[-2]), int(ids[-1]))
    assert _boundary._meeting_pair(a, b, ids[-2:-1], ids[-1:], m) == want
    assert _boundary._grid_crossing(a, b, ids, m, np.zeros(2), 3.0, 1.0, 0) == want
    at, bt = a[:, ::-1].copy(), b[:, ::-1].copy()
    assert _boundary._grid_crossing(at, bt, ids, m, np.zeros(2), 3.0, 1.0, 0) == want


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("touching", ["q1", "q2", "p1", "p2"])
def test_a_vertex_on_another_edge_is_a_meeting_whichever_end_and_side(
    touching: str, side: float
) -> None:
    """Edges 0 and 2 (of 5: not adjacent) where one end of one edge lies inside the other
    edge and its other end is off the line on either side: one orientation of the pair is
    zero, so their product, not their ratio, decides (a ratio is infinite or NaN)."""
    flat = ((0.0, 0.0), (4.0, 0.0))
    foot = ((2.0, side), (2.0, 0.0))  # ends on the flat edge
    ends = {
        "q2": (flat, foot),
        "q1": (flat, foot[::-1]),
        "p2": (foot, flat),
        "p1": (foot[::-1], flat),
    }[touching]
    a = np.full((5, 2), 50.0)
    b = np.full((5, 2), 51.0)
    (a[0], b[0]), (a[2], b[2]) = ends
    i, j = np.array([0], dtype=np.intp), np.array([2], dtype=np.intp)
    with np.errstate(divide="ignore", invalid="ignore"):
        assert _boundary._meeting_pair(a, b, i, j, 5) == (0, 2)


@pytest.mark.parametrize("angle", [0.4, 1.2, 2.5])
def test_the_sweep_across_a_combs_teeth_is_selective_at_any_angle(angle: float) -> None:
    """A comb of 500 long teeth turned by ``angle``: along x and along y every tooth
    overlaps hundreds of others, but across the teeth' (length-weighted mean) direction
    only its neighbours. That sweep is within the pair budget, so no grid is needed."""
    teeth = []
    for k in range(500):
        teeth += [(k * 1.0, 0.0), (k * 1.0, 300.0), (k + 0.5, 300.0), (k + 0.5, 1.0)]
    teeth += [(500.0, 1.0), (500.0, -5.0), (-1.0, -5.0), (-1.0, 0.0)]
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    a = np.array(teeth) @ rot.T
    b = np.roll(a, -1, axis=0)
    m = a.shape[0]
    budget = _boundary._SWEEP_PAIRS_PER_EDGE * m
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    edges = np.arange(m, dtype=np.intp)
    for axis in (0, 1):
        assert _boundary._Sweep(lo[:, axis], hi[:, axis], edges).pairs > budget
    across = _boundary._Sweep(*_boundary._across_intervals(a, b))
    assert across.pairs <= 4 * m
    assert across.run(a, b, m) is None


def test_an_area_of_exactly_1e_12_of_the_extent_squared_is_no_area() -> None:
    """The zero-area threshold, 1e-12 of the squared extent, is exclusive: a sliver triangle
    whose area is that threshold exactly (all in powers of two, so both the shoelace sum
    and the threshold are exact) is refused, and the same triangle one unit in the last
    place taller is accepted."""
    side = 2.0**20
    threshold = 1e-12 * side * side
    height = threshold / 2.0**19  # area = side * height / 2 = threshold, exactly
    with pytest.raises(InvalidBoundaryError, match="encloses no area"):
        boundary_from_points([(0.0, 0.0), (side, 0.0), (side / 2, height)])
    taller = float(np.nextafter(height, 1.0))
    out = boundary_from_points([(0.0, 0.0), (side, 0.0), (side / 2, taller)])
    assert out.area > threshold


@pytest.mark.parametrize("leftmost", [0, 2])
def test_the_sweep_tests_the_pairs_of_its_first_edge(leftmost: int) -> None:
    """Edges 0 and 2 (of 5) cross; the other edges lie far to the right. Along x the
    crossing edge ``leftmost`` comes first in the sweep's order: its pairs are the ones
    holding the crossing."""
    a = np.array([[1.0, 0.0], [20.0, 0.0], [1.0, 1.0], [30.0, 0.0], [40.0, 0.0]])
    b = np.array([[2.0, 1.0], [21.0, 0.0], [2.0, 0.0], [31.0, 0.0], [41.0, 0.0]])
    a[leftmost, 0] = 0.5  # the same crossing, this edge now starting further left
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    sweep = _boundary._Sweep(lo[:, 0], hi[:, 0], np.arange(5, dtype=np.intp))
    assert int(sweep.edge[0]) == leftmost
    assert sweep.run(a, b, 5) == (0, 2)


def test_an_arc_across_the_branch_cut_is_copied_a_whole_turn_away() -> None:
    """``_angle_intervals`` lists an arc reaching below -pi or above pi a second time, a
    whole turn (2 pi) up or down: the copy is the same arc, as wide as its original, and
    the arcs within [-pi, pi] have no copy. Random polygons about their vertices' mean,
    with copies on both sides of the cut."""
    rng = np.random.default_rng(23)
    copies = {1.0: 0, -1.0: 0}
    for _ in range(20):
        p = rng.normal(0.0, 1.0, (int(rng.integers(5, 40)), 2)) * 10.0
        a, b = p, np.roll(p, -1, axis=0)
        m = p.shape[0]
        lo, hi, edge = _boundary._angle_intervals(a, b)
        base_lo, base_hi = lo[:m], hi[:m]
        np.testing.assert_array_equal(edge[:m], np.arange(m))
        crossing = int(np.sum(base_lo < -math.pi) + np.sum(base_hi > math.pi))
        assert lo.size == m + crossing
        below = int(np.sum(base_lo < -math.pi))
        for k in range(m, lo.size):
            e = int(edge[k])
            # First the arcs below -pi moved up, then those above pi moved down.
            shift = 2 * math.pi if k < m + below else -2 * math.pi
            assert lo[k] == pytest.approx(base_lo[e] + shift, abs=1e-12)
            assert hi[k] == pytest.approx(base_hi[e] + shift, abs=1e-12)
            copies[math.copysign(1.0, shift)] += 1
    assert min(copies.values()) >= 3, copies


def test_an_edge_passing_within_1e_6_of_the_scale_of_the_mean_takes_the_whole_circle() -> None:
    """Seen from the vertices' mean ``c`` (here the origin), directions are ill-conditioned
    near it: an edge whose closest point to ``c`` is within 1e-6 of the scale gets the whole
    circle, even when its ends' directions turn by much less than pi. Edge 0 runs along
    y = 5e-6 from x = -1e-5 to 10 (closest point 5e-6 from ``c``, its foot inside the
    edge; turn 2.68 rad; scale 10, so within 1e-5); edge 1, far from ``c``, keeps its arc."""
    a = np.array([[-1e-5, 5e-6], [0.0, 8.0], [1e-5, -8.0 - 5e-6]])
    b = np.array([[10.0, 5e-6], [1.0, 8.0], [-1.0, -8.0]])
    c = a.mean(axis=0)
    assert np.abs(c).max() < 1e-12
    lo, hi, _ = _boundary._angle_intervals(a, b)
    ta, tb = (math.atan2(*(p - c)[::-1]) for p in (a[0], b[0]))
    assert abs(tb - ta) < math.pi - 0.4
    assert (lo[0], hi[0]) == (-4.0, 4.0)
    assert hi[1] - lo[1] < 0.2
