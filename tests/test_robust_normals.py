"""Robust profile, issue 5 part 1: normals that do not depend on the pixel grid.

Generated parts with known geometry (``tests/shapes.py``) are rendered binary and
anti-aliased at 24 rotations (every 15 degrees, offset by 0.37 degrees so that no rotation
is grid-aligned by accident) and three sizes (the part's nominal dimension: 60, 160 and
400 px), then go through the library: ``segment_image`` -> ``boundary_from_mask`` ->
``subpixel_boundary`` -> ``fit_normals_adaptive`` with ``robust_window``. The normals are
compared with the true inward normal of the nearest outline segment.

Target (issue 5): direction error median < 1 degree and 95th percentile < 3 degrees, over
the points more than 3 px from a corner (every point of a smooth shape), pooled over the
rotations of each shape x rendering x size: all 24 rotations at 60 and 160 px, eight at
400 px (where the margins are widest and the anti-aliased renders cost most).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from numpy.typing import NDArray

from dualgrasp import (
    Boundary,
    InvalidBoundaryError,
    InvalidParameterError,
    boundary_from_mask,
    boundary_from_points,
    segment_image,
)
from dualgrasp._normals import fit_normals_adaptive, robust_window
from dualgrasp._subpixel import subpixel_boundary

from . import shapes
from .shapes import Shape

FloatArray = NDArray[np.float64]

ANGLES = tuple(15.0 * k + 0.37 for k in range(24))
#: Eight rotations spread over the turn, none near an axis (every third, from 15.37).
SOME_ANGLES = tuple(ANGLES[k] for k in range(1, 24, 3))
SIZES = (60, 160, 400)
CORNER_EXCLUSION = 3.0  # px


def _shapes() -> dict[str, Shape]:
    out = {s.name: s for s in shapes.generated_shapes()}
    # At 64 samples per tooth the gear's outline has facets that turn by tens of degrees
    # at a few hundred px: the true normals would be those of the facets.
    out["gear"] = shapes.gear(samples_per_tooth=512)
    return out


SHAPES = _shapes()


# --------------------------------------------------------------------------- helpers


def place(shape: Shape, angle: float, size: int) -> tuple[Shape, tuple[int, int]]:
    """The part rotated, scaled and centred off the pixel grid, and the image size."""
    side = int(size * 1.45) + 24  # room for the diagonal of every shape
    return shape.transformed(angle, size, (side / 2 + 0.31, side / 2 + 0.17)), (side, side)


def robust_boundary_and_normals(
    image: NDArray[np.uint8],
) -> tuple[Boundary, FloatArray, FloatArray]:
    """The library's robust pipeline: points, unit normals, fit errors."""
    boundary = subpixel_boundary(boundary_from_mask(segment_image(image)), image)
    neighbors, _ = robust_window(boundary)
    normals = fit_normals_adaptive(boundary.points, neighbors)
    return boundary, normals.normals, normals.fit_error


def true_normals(shape: Shape, points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Inward normal of the nearest outline segment and distance to the nearest corner.

    Polygons: :meth:`Shape.true_normals`. Dense curves (thousands of segments): the same
    nearest-segment rule, searched near the nearest of every 8th vertex.
    """
    if len(shape.corners) or len(shape.holes):
        return shape.true_normals(points)
    outline = shape.polylines()[0]
    v = outline.shape[0]
    coarse = outline[::8]
    nearest = np.empty(len(points), dtype=np.intp)
    for lo in range(0, len(points), 512):
        q = points[lo : lo + 512]
        d2 = ((q[:, None, :] - coarse[None]) ** 2).sum(axis=-1)
        nearest[lo : lo + 512] = np.argmin(d2, axis=1) * 8
    seg = (nearest[:, None] + np.arange(-16, 17)[None]) % v
    a, b = outline[seg], outline[(seg + 1) % v]
    ab = b - a
    t = np.clip(((points[:, None] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    d2 = ((points[:, None] - a - t[..., None] * ab) ** 2).sum(-1)
    k = np.argmin(d2, axis=1)
    tangent = ab[np.arange(len(points)), k]
    tangent /= np.hypot(tangent[:, 0], tangent[:, 1])[:, None]
    return np.column_stack((-tangent[:, 1], tangent[:, 0])), np.full(len(points), np.inf)


def angle_errors(normals: FloatArray, truth: FloatArray) -> FloatArray:
    """Angle (degrees) between unit vectors, row by row."""
    cos = np.clip(np.einsum("ij,ij->i", normals, truth), -1.0, 1.0)
    return np.asarray(np.degrees(np.arccos(cos)), dtype=np.float64)


@cache
def _run(name: str, antialias: bool, size: int, angle: float) -> tuple[Shape, FloatArray, ...]:
    """The placed part; per boundary point: the point, direction error (deg), distance to
    a corner (px), and whether its fit error is below the robust threshold."""
    part, image_size = place(SHAPES[name], angle, size)
    image = part.render(image_size, antialias=antialias)
    boundary, normals, fit_error = robust_boundary_and_normals(image)
    truth, to_corner = true_normals(part, boundary.points)
    kept = fit_error < robust_window(boundary)[1]
    return part, boundary.points, angle_errors(normals, truth), to_corner, kept


def measured(name: str, antialias: bool, size: int, angle: float) -> tuple[FloatArray, ...]:
    """Per boundary point: direction error (deg), distance to a corner (px), kept."""
    return _run(name, antialias, size, angle)[2:]


def pooled_errors(name: str, antialias: bool, size: int, exclude_bends: bool = False) -> FloatArray:
    angles = SOME_ANGLES if size == 400 else ANGLES
    errors = []
    for angle in angles:
        part, points, err, to_corner, _ = _run(name, antialias, size, angle)
        if exclude_bends:
            to_corner = distance_to_tight_bends(part, points)
        errors.append(err[to_corner > CORNER_EXCLUSION])
    return np.concatenate(errors)


def distance_to_tight_bends(part: Shape, points: FloatArray, radius: float = 3.0) -> FloatArray:
    """Distance (px) to the nearest outline vertex where the outline bends with a radius
    of curvature below ``radius`` px: the corners of a curve, at the pixel scale."""
    outline = part.polylines()[0]
    d = np.roll(outline, -1, axis=0) - outline
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((heading - np.roll(heading, 1) + np.pi) % (2 * np.pi) - np.pi)
    length = np.hypot(d[:, 0], d[:, 1])
    curvature_radius = 0.5 * (length + np.roll(length, 1)) / np.maximum(turn, 1e-12)
    bends = outline[curvature_radius < radius]
    if not len(bends):
        return np.full(len(points), np.inf)
    out = np.empty(len(points))
    for lo in range(0, len(points), 512):
        q = points[lo : lo + 512]
        out[lo : lo + 512] = np.sqrt(((q[:, None] - bends[None]) ** 2).sum(-1)).min(axis=1)
    return out


# --------------------------------------------------------------------------- the target

_CASES = [
    pytest.param(
        name,
        antialias,
        size,
        id=f"{name}-{'aa' if antialias else 'binary'}-{size}",
        marks=[
            pytest.mark.xfail(
                strict=True,
                reason="the gear's tooth tips bend with radii of 0.7 / 1.8 / 4.5 px at "
                "60 / 160 / 400 px: beyond a line fit on pixels (see docs/robust.md)",
            )
        ]
        if name == "gear"
        else [],
    )
    for name in SHAPES
    for antialias in (False, True)
    for size in SIZES
]


@pytest.mark.parametrize(("name", "antialias", "size"), _CASES)
def test_normal_direction_error_meets_the_target(name: str, antialias: bool, size: int) -> None:
    err = pooled_errors(name, antialias, size)
    assert err.size > 0
    median, p95 = float(np.median(err)), float(np.percentile(err, 95))
    assert median < 1.0, f"median {median:.2f} deg, p95 {p95:.2f} deg"
    assert p95 < 3.0, f"median {median:.2f} deg, p95 {p95:.2f} deg"


@pytest.mark.parametrize("antialias", [False, True], ids=["binary", "aa"])
@pytest.mark.parametrize("size", [160, 400])
def test_gear_normals_stay_within_measured_bounds(antialias: bool, size: int) -> None:
    # Below the target (xfail above) but bounded, off the bends of radius < 3 px
    # (at 160 px, 46 % of the outline is within 3 px of one; at 400 px none is). Measured:
    # median 1.3-1.6 deg; p95 3.7 (160, aa), 4.4 (160, binary), 4.8 (400, aa), 10.2 (400,
    # binary: the tips' radius of 4.5 px holds a few staircase steps only).
    err = pooled_errors("gear", antialias, size, exclude_bends=True)
    assert float(np.median(err)) < 2.0
    assert float(np.percentile(err, 95)) < (6.0 if antialias else 12.0)


@pytest.mark.parametrize("antialias", [False, True], ids=["binary", "aa"])
def test_the_paper_fit_on_the_same_boundaries_does_not_meet_the_target(antialias: bool) -> None:
    # The control: the paper's 11-point fit on the pixel boundary of the same stars.
    from dualgrasp import fit_normals

    errors = []
    for angle in SOME_ANGLES:
        part, image_size = place(SHAPES["star"], angle, 160)
        image = part.render(image_size, antialias=antialias)
        boundary = boundary_from_mask(segment_image(image))
        normals = fit_normals(boundary.points, 10).normals
        truth, to_corner = true_normals(part, boundary.points)
        errors.append(angle_errors(normals, truth)[to_corner > CORNER_EXCLUSION])
    err = np.concatenate(errors)
    assert float(np.percentile(err, 95)) > 3.0


# --------------------------------------------------------------------------- fit error


@pytest.mark.parametrize("name", ["rectangle", "triangle", "l_shape", "star", "holed_polygon"])
@pytest.mark.parametrize("antialias", [False, True], ids=["binary", "aa"])
def test_threshold_rejects_corners_and_keeps_edges(name: str, antialias: bool) -> None:
    near, far = [], []
    for angle in SOME_ANGLES:
        _, to_corner, kept = measured(name, antialias, 160, angle)
        near.append(~kept[to_corner < 1.0])
        far.append(kept[to_corner > 5.0])
    # The corners themselves are rejected; the edges kept from 5 px off the corners (the
    # 2.5 px of docs/robust.md at a right angle, more at the acute tips, which the
    # anti-aliasing blunts).
    assert np.mean(np.concatenate(near)) > 0.99
    assert np.mean(np.concatenate(far)) > 0.99


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("antialias", [False, True], ids=["binary", "aa"])
def test_threshold_keeps_gently_curved_outlines(size: int, antialias: bool) -> None:
    # Down to the ellipse's ends at 60 px (radius of curvature 11.7 px) and a disc of 30 px.
    for name in ("ellipse", "disc"):
        kept = []
        for angle in SOME_ANGLES[:4]:
            part, image_size = place(shapes.disc() if name == "disc" else SHAPES[name], angle, size)
            boundary, _, fit_error = robust_boundary_and_normals(part.render(image_size, antialias))
            kept.append(fit_error < robust_window(boundary)[1])
        assert np.mean(np.concatenate(kept)) > 0.99, name


# --------------------------------------------------------------------------- robust_window


def _octagon_rectangle(size: float) -> FloatArray:
    """A rectangle as 8 vertices (corners and edge midpoints): a valid boundary."""
    corners = shapes.rectangle().transformed(0.0, size, (0.0, 0.0)).outer
    mids = 0.5 * (corners + np.roll(corners, -1, axis=0))
    return np.asarray(np.stack((corners, mids), axis=1).reshape(-1, 2))


def test_robust_window_grows_with_the_part_and_stays_in_range() -> None:
    windows = []
    for size in (10, 60, 160, 400, 2000):
        b = boundary_from_points(_octagon_rectangle(size))
        neighbors, threshold = robust_window(subpixel_boundary(b, None))
        assert neighbors % 2 == 0
        assert 8 <= neighbors <= 200
        assert threshold > 0
        windows.append(neighbors)
    assert windows == sorted(windows)
    assert windows[0] == 8 and windows[-1] == 200
    assert windows[1] < windows[2] < windows[3]


# --------------------------------------------------------------------------- subpixel


def _distance_to_outline(part: Shape, points: FloatArray) -> FloatArray:
    """Distance (px) from each point to the nearest segment of the part's outline."""
    a = part.polylines()[0]
    b = np.roll(a, -1, axis=0)
    ab = b - a
    t = np.clip(((points[:, None] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    return np.asarray(np.sqrt(((points[:, None] - a - t[..., None] * ab) ** 2).sum(-1)).min(1))


def test_subpixel_points_lie_on_the_true_edge() -> None:
    tolerance = 0.05
    for angle in SOME_ANGLES:
        part, image_size = place(SHAPES["triangle"], angle, 160)
        image = part.render(image_size, antialias=True)
        pixel = boundary_from_mask(segment_image(image))
        sub = subpixel_boundary(pixel, image)
        _, to_corner = part.true_normals(sub.points)
        d_sub = _distance_to_outline(part, sub.points)[to_corner > CORNER_EXCLUSION]
        d_pix = _distance_to_outline(part, pixel.points)
        # Pixel centres sit about half a pixel inside the edge; the sub-pixel boundary on it.
        assert np.median(d_sub) < tolerance < np.median(d_pix)


def test_binary_edge_is_halfway_between_object_and_background_pixels() -> None:
    image = np.zeros((60, 80), np.uint8)
    image[10:50, 20:70] = 255  # object pixel centres x = 20..69, y = 10..49
    sub = subpixel_boundary(boundary_from_mask(segment_image(image)), image).points
    x, y = sub[:, 0], sub[:, 1]
    inner = (x > 25) & (x < 64) & (y > 15) & (y < 44)
    assert not inner.any()
    left = (x < 30) & (y > 15) & (y < 44)
    top = (y < 20) & (x > 25) & (x < 64)
    assert np.allclose(x[left], 19.5, atol=1e-6)
    assert np.allclose(y[top], 9.5, atol=1e-6)


def test_subpixel_keeps_everything_but_the_points() -> None:
    part, image_size = place(SHAPES["holed_polygon"], 33.0, 160)
    image = part.render(image_size, antialias=True)
    pixel = boundary_from_mask(segment_image(image), center_of_mass=(101.5, 99.25))
    sub = subpixel_boundary(pixel, image)
    assert sub.points.shape == pixel.points.shape
    assert sub.points.dtype == np.float64
    assert np.array_equal(sub.center_of_mass, pixel.center_of_mass)
    assert sub.area == pixel.area
    assert sub.orientation_reversed == pixel.orientation_reversed
    assert sub.image_shape == pixel.image_shape
    x, y = sub.points[:, 0], sub.points[:, 1]
    assert 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) > 0  # object on the right
    assert np.max(np.hypot(*(sub.points - pixel.points).T)) < 3.0


def test_subpixel_is_deterministic_and_level_none_is_otsu() -> None:
    part, image_size = place(SHAPES["ellipse"], 21.0, 160)
    image = part.render(image_size, antialias=True)
    pixel = boundary_from_mask(segment_image(image))
    first = subpixel_boundary(pixel, image)
    again = subpixel_boundary(pixel, image)
    assert first.points.tobytes() == again.points.tobytes()
    from dualgrasp._image import _otsu

    explicit = subpixel_boundary(pixel, image, level=_otsu(image))
    assert explicit.points.tobytes() == first.points.tobytes()


def test_subpixel_dark_part_and_16_bit_image_give_the_same_edge() -> None:
    part, image_size = place(SHAPES["star"], 48.0, 160)
    image = part.render(image_size, antialias=True)
    reference = subpixel_boundary(boundary_from_mask(segment_image(image)), image).points
    dark = 255 - image
    dark_points = subpixel_boundary(boundary_from_mask(segment_image(dark)), dark).points
    deep = image.astype(np.uint16) * 257
    deep_points = subpixel_boundary(boundary_from_mask(segment_image(deep)), deep).points
    for points in (dark_points, deep_points):
        assert points.shape == reference.shape
        assert np.max(np.hypot(*(points - reference).T)) < 0.1


def test_subpixel_boolean_image_is_a_binary_image() -> None:
    part, image_size = place(SHAPES["rectangle"], 27.0, 160)
    image = part.render(image_size)
    mask = image > 0
    pixel = boundary_from_mask(mask)
    from_bool = subpixel_boundary(pixel, mask).points
    from_grey = subpixel_boundary(pixel, image).points
    assert np.allclose(from_bool, from_grey, atol=1e-9)


def test_sparse_polygon_is_resampled_on_its_edges() -> None:
    corners = np.array([[0.5, 0.25], [120.5, 0.25], [120.5, 60.25], [0.5, 60.25]])
    vertices = np.stack((corners, 0.5 * (corners + np.roll(corners, -1, axis=0))), 1).reshape(-1, 2)
    b = boundary_from_points(vertices)
    sub = subpixel_boundary(b, None)
    step = np.hypot(*(np.roll(sub.points, -1, axis=0) - sub.points).T)
    assert step.max() <= 1.0 + 1e-9
    assert abs(step.sum() - 360.0) < 1e-6
    # Not integer: the points are taken as exact and stay on the polygon's edges.
    on_edge = np.minimum.reduce(
        [
            np.abs(sub.points[:, 0] - 0.5),
            np.abs(sub.points[:, 0] - 120.5),
            np.abs(sub.points[:, 1] - 0.25),
            np.abs(sub.points[:, 1] - 60.25),
        ]
    )
    assert on_edge.max() < 1e-9
    normals = fit_normals_adaptive(sub.points, robust_window(sub)[0])
    truth, to_corner = shapes.Shape("r", corners, corners=corners).true_normals(sub.points)
    assert angle_errors(normals.normals, truth)[to_corner > CORNER_EXCLUSION].max() < 1e-4


def test_pixel_chain_given_as_points_is_smoothed() -> None:
    part, image_size = place(SHAPES["ellipse"], 12.0, 160)
    chain = boundary_from_mask(segment_image(part.render(image_size))).points
    given = boundary_from_points(chain)
    sub = subpixel_boundary(given, None)
    assert sub.points.shape == chain.shape
    assert not np.all(sub.points == np.round(sub.points))
    chain_shape = Shape("chain", chain)
    assert _distance_to_outline(chain_shape, sub.points).max() < 1.0
    err_chain = angle_errors(fit_normals_adaptive(chain, 20).normals, true_normals(part, chain)[0])
    err_sub = angle_errors(
        fit_normals_adaptive(sub.points, 20).normals, true_normals(part, sub.points)[0]
    )
    assert np.percentile(err_sub, 95) < np.percentile(err_chain, 95)


def test_subpixel_rejects_bad_arguments() -> None:
    b = boundary_from_points([[0, 0], [10, 0], [10, 10], [0, 10], [0, 5], [1, 4], [2, 3], [3, 2]])
    with pytest.raises(InvalidParameterError):
        subpixel_boundary(b, np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InvalidParameterError):
        subpixel_boundary(b, np.zeros((4, 4), np.float32))
    with pytest.raises(InvalidParameterError):
        subpixel_boundary(b, np.zeros((20, 20), np.uint8), level=math.nan)
    with pytest.raises(InvalidParameterError):
        subpixel_boundary(b, np.zeros((20, 20), np.uint8), level="128")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- fit_normals_adaptive


def test_exact_polygon_normals_are_exact_off_the_corners() -> None:
    part = shapes.star().transformed(17.0, 300, (0.0, 0.0))
    sub = subpixel_boundary(boundary_from_points(part.outer), None)
    normals = fit_normals_adaptive(sub.points, robust_window(sub)[0])
    truth, to_corner = part.true_normals(sub.points)
    err = angle_errors(normals.normals, truth)
    assert err[to_corner > CORNER_EXCLUSION].max() < 1e-4
    # The bend at a corner is the turn of the outline there (144 deg at a star's tip).
    at_corner = to_corner < 0.5
    assert at_corner.any()
    assert normals.fit_error[at_corner].max() > 90.0


def test_circle_normals_point_at_the_centre() -> None:
    t = np.linspace(0.0, 2.0 * np.pi, 600, endpoint=False)
    points = np.column_stack((50.0 + 95.0 * np.cos(t), 40.0 + 95.0 * np.sin(t)))
    normals = fit_normals_adaptive(points, 60)
    to_centre = np.array([50.0, 40.0]) - points
    to_centre /= np.hypot(to_centre[:, 0], to_centre[:, 1])[:, None]
    assert angle_errors(normals.normals, to_centre).max() < 0.05
    assert np.allclose(np.hypot(*normals.normals.T), 1.0)
    # The bend of a circle: the angle between chords of BEND_REACH = 4 px (4 steps here),
    # that is 4 steps of 360 / 600 deg: BEND_REACH / R radians.
    assert np.allclose(normals.fit_error, 4 * 360 / 600, atol=1e-9)


def test_adaptive_fit_on_a_tiny_boundary_and_wide_window() -> None:
    points = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2], [0, 1]], float)
    normals = fit_normals_adaptive(points, 200)  # cut to a quarter of the boundary
    assert normals.normals.shape == (8, 2)
    assert np.all(np.isfinite(normals.normals))
    inward = np.array([1.0, 1.0]) - points
    assert np.all(np.einsum("ij,ij->i", normals.normals, inward) > 0)


def test_adaptive_fit_rejects_bad_arguments() -> None:
    good = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float)
    with pytest.raises(InvalidBoundaryError):
        fit_normals_adaptive(np.zeros((2, 2)), 10)
    with pytest.raises(InvalidBoundaryError):
        fit_normals_adaptive(np.zeros((5, 3)), 10)
    with pytest.raises(InvalidBoundaryError):
        fit_normals_adaptive(np.array([[0, 0], [1, np.nan], [2, 0]]), 10)
    with pytest.raises(InvalidParameterError):
        fit_normals_adaptive(good, 1)
    with pytest.raises(InvalidParameterError):
        fit_normals_adaptive(good, 4.0)  # type: ignore[arg-type]


def test_the_picture_noise_does_not_depend_on_the_edges_direction() -> None:
    """``picture_noise`` samples the picture along each point's unit normal: a wide bar
    (mostly horizontal edges) and the same picture transposed (mostly vertical ones),
    with the same sensor noise, give the same figure to within 10 %."""
    import cv2

    from dualgrasp import plan_grasp_from_image
    from dualgrasp._subpixel import picture_noise

    img = np.full((200, 320), 40.0)
    img[80:120, 30:290] = 200.0
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    img = img + np.random.default_rng(3).normal(0.0, 6.0, img.shape)
    figures = []
    for picture in (img, img.T):
        grey = np.ascontiguousarray(np.clip(np.rint(picture), 0, 255).astype(np.uint8))
        ok, buf = cv2.imencode(".png", grey)
        assert ok
        r = plan_grasp_from_image(buf.tobytes())
        assert r.boundary is not None
        found, _ = cv2.findContours(
            (grey > 120).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
        )
        pixels = np.asarray(max(found, key=len)[:, 0, :], dtype=np.float64)
        figures.append(picture_noise(pixels, r.boundary.points, grey, 120.0))
    assert figures[0] == pytest.approx(figures[1], rel=0.1)


def test_boundary_noise_is_the_radial_noise_of_a_circle() -> None:
    """A circle's bend is its curvature, no noise: ``boundary_noise`` of a clean circle
    of radius 120 px (800 points) is zero, of one with 0.3 px of radial noise 0.3 px to
    within 15 %."""
    from dualgrasp._normals import boundary_noise

    t = np.linspace(0.0, 2.0 * np.pi, 800, endpoint=False)
    clean = np.c_[200 + 120 * np.cos(t), 200 + 120 * np.sin(t)]
    assert boundary_noise(clean) < 1e-6
    r = 120 + np.random.default_rng(2).normal(0.0, 0.3, t.size)
    noisy = np.c_[200 + r * np.cos(t), 200 + r * np.sin(t)]
    assert boundary_noise(noisy) == pytest.approx(0.3, rel=0.15)


@pytest.mark.parametrize(("dark", "bright", "noise"), [(40, 200, 10), (40, 200, 0), (100, 110, 0)])
def test_the_picture_noise_is_the_sensor_noise_over_the_edges_slope(
    dark: int, bright: int, noise: int
) -> None:
    """``picture_noise`` of a grey edge is ``sigma_grey / g`` averaged over the
    ``2 sqrt(pi) SIGMA_GREY`` px the crossings' smoothing weighs, with the clean edge's
    own error ``GREY_EDGE_NOISE`` in quadrature; ``sigma_grey`` is 1.4826 times the median
    absolute second difference of the pixels 3, 5 and 7 px either side of the edge, over
    ``sqrt(6)``, with the quantisation ``1 / sqrt(12)`` added. A bar from ``dark`` to
    ``bright`` blurred by 0.8 px (its pixels 2.5 px and more from the edge flat once
    rounded), plus a sensor noise of +-``noise`` grey levels (random signs): a second
    difference of three such pixels is 0, +-2 or +-4 ``noise`` (a quarter, a half, a
    quarter), so its median absolute value is exactly 2 ``noise``. The expected figure is
    computed from that and the slope of the picture across its edge (its grey levels 1
    px either side, over 2 px), to within what the median slope of the noisy picture
    leaves (1 %). Noiseless, the edge's own error shows (a high contrast) and the
    quantisation (a low one: 10 grey levels, a slope of 3)."""
    import cv2

    from dualgrasp._subpixel import GREY_EDGE_NOISE, SIGMA_GREY, picture_noise

    clean = np.full((200, 320), float(dark))
    clean[80:120, 30:290] = bright  # the top edge at y = 79.5 (pixel centres are integers)
    rounded = np.rint(cv2.GaussianBlur(clean, (0, 0), 0.8))
    signs = np.random.default_rng(3).choice([-1, 1], clean.shape)
    img = np.clip(rounded + noise * signs, 0, 255).astype(np.uint8)
    level = (dark + bright) // 2
    pixel = boundary_from_mask(segment_image(img, threshold=level))
    sub = subpixel_boundary(pixel, img, level=level)
    # Bilinear samples at y = 78.5 and 80.5: the means of rows 78, 79 and of 80, 81.
    slope = float(rounded[80:82, 160].mean() - rounded[78:80, 160].mean()) / 2.0
    sigma_grey = math.hypot(1.4826 * 2.0 * noise / math.sqrt(6.0), 1.0 / math.sqrt(12.0))
    sensor = sigma_grey / slope / math.sqrt(2.0 * math.sqrt(math.pi) * SIGMA_GREY)
    figure = picture_noise(pixel.points, sub.points, img, level, grey=True)
    assert figure == pytest.approx(math.hypot(sensor, GREY_EDGE_NOISE), rel=0.01)


def test_the_iso_level_reads_the_pixels_about_a_boundary_pixel_in_the_pictures_corners() -> None:
    """The crossing level comes from the 3 x 3 pixels about each boundary pixel, clipped
    to the picture: about a pixel in a corner, the corner pixel itself and its three
    neighbours inside the picture, and nothing across the picture (no wrap-around to the
    other side). Each corner alone holds the level below ``t``."""
    from dualgrasp._subpixel import _iso_level

    h, w = 7, 9
    for x, y in ((0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)):
        img = np.full((h, w), 200, np.uint8)
        img[y, x] = 10
        iso, grey = _iso_level(img, np.array([[x, y]], dtype=np.intp), 100.0)
        assert iso == 105.0, (x, y)  # midway between 10 and 200
        assert not grey  # 10 and 200 only: no intermediate level
        # The corners across the picture, in the same row and in the same column: only 200
        # about them, so the level is t + 0.5 (the binary case's midpoint rule).
        for across in ((w - 1 - x, y), (x, h - 1 - y)):
            iso, grey = _iso_level(img, np.array([across], dtype=np.intp), 100.0)
            assert (iso, grey) == (100.5, False), (x, y, across)


@pytest.mark.parametrize("side", ["top", "bottom", "left", "right"])
def test_an_edge_in_the_pictures_last_row_or_column_is_found_there(side: str) -> None:
    """A part reaching to within a pixel of one side of the picture, its edge there in the
    picture's last row or column (20 % covered, grey level 51), the rest binary: its
    profiles there read that row or column, and the edge is found where the bilinear
    interpolant crosses the iso-level (153, midway between 51 and 255), halfway between
    the two pixels. Were the row or column not read, the crossing would be missing and
    the points moved as the others (0.4 px: to where 0 and 255 interpolate to 153)."""
    h, w = 40, 50
    image = np.zeros((h, w), np.uint8)
    rows, cols = slice(10, 30), slice(10, 40)
    if side == "top":
        image[1:30, cols], image[0, cols] = 255, 51
    elif side == "bottom":
        image[10 : h - 1, cols], image[h - 1, cols] = 255, 51
    elif side == "left":
        image[rows, 1:40], image[rows, 0] = 255, 51
    else:
        image[rows, 10 : w - 1], image[rows, w - 1] = 255, 51
    pixel = boundary_from_mask(segment_image(image, threshold=127))
    x, y = subpixel_boundary(pixel, image, level=127).points.T
    along, across, want = {
        "top": (x, y, 0.5),
        "bottom": (x, y, h - 1.5),
        "left": (y, x, 0.5),
        "right": (y, x, w - 1.5),
    }[side]
    lo, hi = (15, 25) if side in ("left", "right") else (15, 35)  # away from the corners
    on = (np.abs(across - want) < 2.0) & (along > lo) & (along < hi)
    assert on.sum() >= 9
    # The smoothing along the edge mixes in its corners' few hundredths of a px.
    np.testing.assert_allclose(across[on], want, atol=0.01)


def test_a_boundary_beyond_the_pictures_reach_is_taken_as_given_without_one() -> None:
    """A boundary is read in the pixels within ``reach`` (5 px: the profiles and the
    pixel beyond them) of its points, rounded outwards; where those hold a single row or
    column of the picture at most, its profiles cannot cross it: the boundary is not in
    the picture and gets what it would get without one. Squares 5 px beyond each side
    of a 40 x 50 picture (their crops: the picture's first or last row or column)."""
    h, w = 40, 50
    image = np.zeros((h, w), np.uint8)
    image[10:30, 10:40] = 255
    side = np.arange(0.0, 20.0)
    square = np.vstack(
        (
            np.c_[side, np.zeros(20)],
            np.c_[np.full(20, 20.0), side],
            np.c_[20.0 - side, np.full(20, 20.0)],
            np.c_[np.zeros(20), 20.0 - side],
        )
    )
    for shift in ((10.0, h + 4.0), (w + 4.0, 10.0), (10.0, -25.0), (-25.0, 10.0)):
        b = boundary_from_points(square + np.array(shift))
        alone = subpixel_boundary(b, None).points
        np.testing.assert_array_equal(subpixel_boundary(b, image).points, alone, err_msg=shift)


def test_a_large_picture_read_tile_by_tile_gives_the_same_edge(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A picture larger than ``_WHOLE_IMAGE`` px about the boundary is converted tile by
    tile (each with the pixel beyond it): every sample reads the same four pixels as from
    the whole picture, so the sub-pixel boundary is the same to the last bit. Forced on a
    314 x 314 picture (tiles of 128 px, samples across every tile border)."""
    from dualgrasp import _subpixel

    part, size = place(SHAPES["triangle"], 33.37, 200)
    image = part.render(size, antialias=True)
    pixel = boundary_from_mask(segment_image(image))
    whole = subpixel_boundary(pixel, image).points
    monkeypatch.setattr(_subpixel, "_WHOLE_IMAGE", 0)
    np.testing.assert_array_equal(subpixel_boundary(pixel, image).points, whole)


def test_tiled_and_whole_reads_agree_far_from_the_origin(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Far from the origin (here x, y up to 3000 px) a float64 coordinate and the same
    less its tile's origin round to float32 (OpenCV's map type) on different sides of a
    1/32 px weight step now and then: the samples are rounded to float32 before the tile
    origin is taken off, so both reads give the same value, bit for bit."""
    from dualgrasp import _subpixel

    rng = np.random.default_rng(7)
    image = rng.integers(0, 256, (3000, 3000), dtype=np.uint8)
    x = rng.uniform(0.0, 2999.0, 200_000)
    y = rng.uniform(0.0, 2999.0, 200_000)
    tiled = _subpixel._remap(image, x, y)  # 9 MP: above _WHOLE_IMAGE, read tile by tile
    monkeypatch.setattr(_subpixel, "_WHOLE_IMAGE", image.size)
    np.testing.assert_array_equal(tiled, _subpixel._remap(image, x, y))


def test_a_crossing_the_quantised_profile_misplaces_stays_in_its_bracket(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """OpenCV's bilinear weights are quantised (1/32 px): its profile only brackets the
    crossing, which is then refined on the exact interpolant. Where the bracket holds no
    exact crossing (the quantised samples one step off), the point stays at the bracket
    (both of its ends converge to the one nearer the crossing), never beyond it. Here
    every profile is read one step (0.25 px) too far out: the binary edge at x = 19.5
    comes out within that step of it."""
    from dualgrasp import _subpixel

    image = np.zeros((60, 80), np.uint8)
    image[10:50, 20:70] = 255  # object pixel centres x = 20..69: the left edge at 19.5
    pixel = boundary_from_mask(segment_image(image))
    remap = _subpixel._remap

    def one_step_out(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        # Each point's samples run along its row, a step apart: each is read where the
        # next one lies.
        return remap(img, x + (x[:, 1:2] - x[:, :1]), y + (y[:, 1:2] - y[:, :1]))

    monkeypatch.setattr(_subpixel, "_remap", one_step_out)
    sub = subpixel_boundary(pixel, image).points
    left = (sub[:, 0] < 30) & (sub[:, 1] > 15) & (sub[:, 1] < 44)
    assert left.sum() > 20
    assert np.all(np.abs(sub[left, 0] - 19.5) <= 0.25 + 1e-9)


def test_an_edge_has_grey_levels_from_two_percent_of_its_pixels_between() -> None:
    """``MIN_GREY_FRACTION``: the edge counts as grey when at least 2 % of the pixels
    about the boundary pixels hold a level in the middle half between the background's
    and the object's. 100 boundary pixels whose 3 x 3 blocks (900 pixels) are 0 and 200,
    with 18 of them (2.0 %) at 90: grey; with 17 (1.9 %): binary."""
    from dualgrasp._subpixel import _iso_level

    blocks = 100
    pixels = np.column_stack((3 * np.arange(blocks) + 1, np.ones(blocks))).astype(np.intp)
    for between, grey in ((18, True), (17, False)):
        img = np.zeros((3, 3 * blocks), np.uint8)
        img[:, 1::2] = 200  # about half the pixels the object's
        img[1, 0 : 3 * between : 3] = 90  # one in each of the first blocks
        assert int(np.count_nonzero(img == 90)) == between
        assert _iso_level(img, pixels, 100.0)[1] is grey, between


def test_a_polygon_resampled_sparsely_keeps_its_corners_sharp() -> None:
    """With few points (``max_points``: a service's point limit), a pixel polygon is
    resampled 7 px apart and its staircase smoothing is a fifth of a step wide (1.5 / 7
    px): still a kernel, with taps of 1e-5 on either side, and still cut at the corners.
    A 70 px square sampled on its vertices: every point stays on its outline (the
    corners move along the edge ahead of them, never inside the square)."""
    square = np.array([[10, 10], [80, 10], [80, 80], [10, 80]], dtype=np.float64)
    sub = subpixel_boundary(boundary_from_points(square), None, max_points=40).points
    assert sub.shape == (40, 2)
    x, y = sub.T
    off = np.minimum(
        np.minimum(np.abs(x - 10), np.abs(x - 80)), np.minimum(np.abs(y - 10), np.abs(y - 80))
    )
    assert off.max() < 1e-9
    assert np.all((x > 10 - 1e-9) & (x < 80 + 1e-9) & (y > 10 - 1e-9) & (y < 80 + 1e-9))


def test_samples_at_opencvs_limit_are_read_in_rows() -> None:
    """cv2.remap takes no map of 32,767 samples (SHRT_MAX) or more in a row: from that many
    on, the samples are laid out in rows of 1,024. 32,766, 32,767 and 40,000 samples of a
    float32 picture: each is the exact bilinear value to float32 precision."""
    from dualgrasp._subpixel import _bilinear, _remap_float

    rng = np.random.default_rng(5)
    img = rng.uniform(0.0, 255.0, (50, 60)).astype(np.float32)
    for n in (32766, 32767, 40000):
        x, y = rng.uniform(0.0, 59.0, n), rng.uniform(0.0, 49.0, n)
        got = _remap_float(img, x, y)
        # OpenCV's weights are quantised to 1/32 px: a value moves by at most 255 / 32.
        np.testing.assert_allclose(got, _bilinear(img, x, y), atol=255.0 / 32.0, err_msg=n)


def test_a_hairline_polygon_is_resampled_as_any_other() -> None:
    """A part 0.4 px thick along a diagonal, given as its four vertices, is resampled on
    its edges like any sparse polygon: its signed area (the shoelace formula over the
    resampled points) is its own, positive, however thin. A sum of ``y (x_i -
    x_{i+1})`` alone would be off by half the sum of the steps' ``dx dy``, more than
    the area here, and call the outline folded."""
    t = 0.4
    poly = np.array([[0.0, 40.0], [40.0, 0.0], [40.0, t], [0.0, 40.0 + t]])
    sub = subpixel_boundary(boundary_from_points(poly), None).points
    assert len(sub) == 114  # ceil(2 x 40 sqrt(2) + 2 x 0.4) points, 1 px apart
    x, y = sub.T
    # Every point on an edge: the two long ones (x + y = 40 and x + y = 40 + t) or the
    # two short ones (x = 0 and x = 40).
    on_long = np.minimum(np.abs(x + y - 40.0), np.abs(x + y - 40.0 - t)) < 1e-9
    on_short = np.minimum(np.abs(x), np.abs(x - 40.0)) < 1e-9
    assert np.all(on_long | on_short)


def test_boundary_noise_is_in_px_whatever_the_spacing() -> None:
    """The bends' spread is turned into px with the chords' length in px (``r`` steps of
    the boundary's spacing): the same 0.3 px of radial noise on a circle of radius 120 px
    sampled 2.5 px apart (300 points, chords of 2 steps) reads 0.3 px to within 15 %, as
    at 1 px (``test_boundary_noise_is_the_radial_noise_of_a_circle``)."""
    from dualgrasp._normals import boundary_noise

    t = np.linspace(0.0, 2.0 * np.pi, 300, endpoint=False)
    r = 120 + np.random.default_rng(2).normal(0.0, 0.3, t.size)
    assert boundary_noise(np.c_[200 + r * np.cos(t), 200 + r * np.sin(t)]) == pytest.approx(
        0.3, rel=0.15
    )


def test_the_robust_window_is_an_eighth_of_the_points_even() -> None:
    """``robust_window``: an eighth of the boundary's points, rounded to an even number:
    400 points -> 50, 800 -> 100, 1100 (137.5) -> 138."""
    for m, want in ((400, 50), (800, 100), (1100, 138)):
        t = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False)
        circle = boundary_from_points(np.c_[200 + 120 * np.cos(t), 200 + 120 * np.sin(t)])
        assert robust_window(circle)[0] == want, m


def test_a_picture_with_a_side_past_opencvs_limit_is_read_tile_by_tile() -> None:
    """A picture of few pixels (400,000: below ``_WHOLE_IMAGE``) but 40,000 px wide (a
    line camera's strip) cannot be handed to cv2.remap whole (no side of 32,767 px or
    more): it is read tile by tile, each sample the exact bilinear value to OpenCV's
    1/32 px."""
    from dualgrasp._subpixel import _bilinear, _remap

    rng = np.random.default_rng(6)
    img = rng.integers(0, 256, (10, 40000)).astype(np.uint8)
    x, y = rng.uniform(0.0, 39999.0, (3, 500)), rng.uniform(0.0, 9.0, (3, 500))
    np.testing.assert_allclose(_remap(img, x, y), _bilinear(img, x, y), atol=255.0 / 32.0)


@pytest.mark.parametrize("transposed", [False, True])
def test_a_picture_two_pixels_thin_is_read(transposed: bool) -> None:
    """Two rows (or columns) are the fewest the bilinear interpolant reads: in a picture
    that thin, a part's ends are found on the grey levels, past its end pixels' centres
    (x = 8 and 19; the edges at 7.5 and 19.5, which a 2 x 12 px part's smoothing leaves
    0.26 to 0.44 px short), not kept inside them (8.33 and 18.67) as without the picture."""
    image = np.zeros((2, 30), np.uint8)
    image[:, 8:20] = 255
    if transposed:
        image = np.ascontiguousarray(image.T)
    sub = subpixel_boundary(boundary_from_mask(segment_image(image, threshold=127)), image)
    along = sub.points[:, 1 if transposed else 0]
    assert 7.5 <= along.min() < 8.0 and 19.0 < along.max() <= 19.5


def test_each_crossing_is_on_the_exact_interpolants_level_to_2e4_px(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Each point is moved to where the exact bilinear interpolant crosses the iso-level:
    the quantised profile brackets it to 0.25 px, then regula falsi refines it. Along an
    oblique profile the interpolant is quadratic (its ``x y`` term), so one secant step
    on the bracket leaves about 1e-3 px; the refinement's two leave 1e-5 to 1e-4 px.
    Here a disc with a smooth (logistic, 0.8 px) edge: the crossings, read before they
    are evened out and smoothed, against the level recomputed from the four pixels about
    each one (bilinear written out here, its gradient giving the distance in px)."""
    from dualgrasp import _subpixel

    yy, xx = np.mgrid[0:64, 0:64].astype(np.float64)
    r = np.hypot(xx - 31.3, yy - 30.6)
    image = np.rint(20.0 + 230.0 / (1.0 + np.exp((r - 14.0) / 0.8))).astype(np.uint8)
    pixel = boundary_from_mask(image > 128)
    iso_level, resample = _subpixel._iso_level, _subpixel._resample
    seen: dict[str, float] = {}
    moved: list[FloatArray] = []

    def recorded_iso(*args):  # type: ignore[no-untyped-def]
        out = iso_level(*args)
        seen["iso"] = out[0]
        return out

    def recorded_resample(points: FloatArray, count: int) -> FloatArray:
        moved.append(points.copy())
        return resample(points, count)

    monkeypatch.setattr(_subpixel, "_iso_level", recorded_iso)
    monkeypatch.setattr(_subpixel, "_resample", recorded_resample)
    subpixel_boundary(pixel, image, level=128)
    p = moved[1]  # the first call evens out the pixel chain, the second the crossings
    img = image.astype(np.float64)
    x0, y0 = np.floor(p[:, 0]).astype(np.intp), np.floor(p[:, 1]).astype(np.intp)
    fx, fy = p[:, 0] - x0, p[:, 1] - y0
    v00, v01 = img[y0, x0], img[y0, x0 + 1]
    v10, v11 = img[y0 + 1, x0], img[y0 + 1, x0 + 1]
    value = (v00 * (1 - fx) + v01 * fx) * (1 - fy) + (v10 * (1 - fx) + v11 * fx) * fy
    gx = (v01 - v00) * (1 - fy) + (v11 - v10) * fy
    gy = (v10 - v00) * (1 - fx) + (v11 - v01) * fx
    off = np.abs(value - seen["iso"]) / np.hypot(gx, gy)
    assert p.shape[0] > 70
    assert off.max() < 2e-4, off.max()
