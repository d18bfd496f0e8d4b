"""Issue 5: the robust profile on generated parts, discs and photographed coins."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import (
    Boundary,
    GraspParams,
    GraspResult,
    Normals,
    plan_grasp_from_boundary,
    plan_grasp_from_image,
    region_epsilon,
)

from . import shapes
from .reference import exact_force_closure, face_epsilon, region_epsilon_reference

ROBUST = GraspParams(profile="robust")


def png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def render(
    shape: shapes.Shape,
    angle: float,
    size: float,
    antialias: bool,
    offset: tuple[float, float] = (0.0, 0.0),
) -> tuple[shapes.Shape, bytes]:
    side = int(size * 1.5) + 20
    c = (side / 2 + offset[0], side / 2 + offset[1])
    part = shape.transformed(angle, size, c)
    return part, png(part.render((side, side), antialias=antialias))


def true_epsilon(result: GraspResult, part: shapes.Shape) -> float:
    """Epsilon of the returned contacts, with the part's true normals at those points."""
    pts = np.array([c.point for c in result.contacts])
    normals, _ = part.true_normals(pts)
    com = part.area_centroid()
    rel = pts - com
    tau = rel[:, 0] * normals[:, 1] - rel[:, 1] * normals[:, 0]
    w = np.column_stack((normals, tau / result.quality.torque_scale))
    return float(face_epsilon(w[None])[0]) if exact_force_closure(w) else 0.0


def assert_valid_grasp(result: GraspResult) -> None:
    assert result.found and len(result.contacts) == 4
    idx = [result.candidates.index.tolist().index(c.index) for c in result.contacts]
    w = result.candidates.wrench[idx]
    assert exact_force_closure(w)
    assert result.quality.epsilon >= result.params.min_quality  # type: ignore[operator]


NON_CIRCULAR = shapes.generated_shapes()


@pytest.mark.parametrize("shape", NON_CIRCULAR, ids=lambda s: s.name)
@pytest.mark.parametrize("antialias", [False, True], ids=["binary", "aa"])
def test_grasp_at_every_rotation_with_stable_quality(shape: shapes.Shape, antialias: bool) -> None:
    eps0 = None
    for angle in np.arange(24) * 15.0 + 0.37:
        part, data = render(shape, float(angle), 160, antialias)
        result = plan_grasp_from_image(data, ROBUST)
        assert_valid_grasp(result)
        eps = true_epsilon(result, part)
        if eps0 is None:
            eps0 = eps
            assert eps0 > 0
        assert abs(eps - eps0) <= 0.25 * eps0, (angle, eps, eps0)


SMALL_GEAR = pytest.param(
    shapes.gear(),
    60,
    marks=pytest.mark.xfail(
        strict=True,
        reason="at 60 px the gear's teeth are 3.6 px high, and most of its points are near "
        "tips and roots: less the fit's reach of their corners, the teeth leave no room for "
        "a 2 px fingertip landing within 2 px (docs/robust.md)",
    ),
    id="gear-60",
)


@pytest.mark.parametrize(
    ("shape", "size"),
    [
        *[
            pytest.param(s, n, id=f"{s.name}-{n}")
            for s in NON_CIRCULAR
            for n in (60, 400)
            if not (s.name == "gear" and n == 60)
        ],
        SMALL_GEAR,
    ],
)
def test_grasp_at_other_sizes(shape: shapes.Shape, size: int) -> None:
    for angle, antialias in ((7.37, False), (52.37, True)):
        _, data = render(shape, angle, size, antialias)
        assert_valid_grasp(plan_grasp_from_image(data, ROBUST))


@pytest.mark.parametrize("radius", [40, 75, 130, 250])
@pytest.mark.parametrize("antialias", [False, True], ids=["binary", "aa"])
def test_discs_have_no_grasp(radius: int, antialias: bool) -> None:
    rng = np.random.default_rng(radius)
    for _ in range(3):
        offset = tuple(rng.uniform(-0.5, 0.5, 2))
        _, data = render(shapes.disc(), 0.0, 2 * radius, antialias, offset)  # type: ignore[arg-type]
        result = plan_grasp_from_image(data, ROBUST)
        assert not result.found
        assert result.contacts == ()
        # A disc's closure is its normals' noise: it does not survive their uncertainty.
        assert result.reason_code == "not_significant"
        assert "the part is round" in (result.reason or "")
        assert "no frictionless form closure" in (result.reason or "")
        # Whatever the floor: a user who lowers it gets no grasp of noise either.
        assert not plan_grasp_from_image(data, GraspParams(min_quality=0.0)).found


def test_photographed_coins_have_no_grasp() -> None:
    skdata = pytest.importorskip("skimage.data")
    coins = skdata.coins()
    # Each coin on its own, as photographed: the coins' own threshold finds them, each
    # crop is planned as a picture (its neighbours blacked out).
    _, mask = cv2.threshold(coins, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
    tested = said_round = 0
    for i in range(1, n):
        x, y, w, h, area = stats[i]
        round_enough = 0.8 < w / h < 1.25 and area > 0.6 * w * h and min(w, h) > 30
        inside = x > 2 and y > 2 and x + w < coins.shape[1] - 2 and y + h < coins.shape[0] - 2
        if not (round_enough and inside):
            continue
        crop = coins[y - 3 : y + h + 3, x - 3 : x + w + 3].copy()
        lab = labels[y - 3 : y + h + 3, x - 3 : x + w + 3]
        crop[(lab != 0) & (lab != i)] = 0  # neighbouring coins cut into the crop
        result = plan_grasp_from_image(png(crop), ROBUST)
        assert not result.found, (i, result.quality.epsilon)
        tested += 1
        # The crop's threshold may join a bit of background to a coin at the crop's
        # edge: that part is cut (and refused as such); every other says it is round.
        if result.reason_code != "part_truncated":
            assert result.reason_code in ("not_significant", "below_quality_floor")
            assert "the part is round" in (result.reason or ""), result.reason
            said_round += 1
    assert tested >= 20 and said_round >= 15


@pytest.mark.parametrize("ratio", [1.2, 1.6])
def test_ellipses_of_ratio_1_2_and_more_get_a_grasp(ratio: float) -> None:
    for angle, antialias in ((0.0, False), (33.37, True), (71.37, False)):
        _, data = render(shapes.ellipse(ratio), angle, 200, antialias)
        assert_valid_grasp(plan_grasp_from_image(data, ROBUST))


def test_effective_parameters_are_reported_and_reproduce_the_result() -> None:
    _, data = render(shapes.l_shape(), 17.37, 160, True)
    first = plan_grasp_from_image(data, ROBUST)
    p = first.params
    assert p.profile == "robust" and p.select == "best"
    assert isinstance(p.neighbors, int) and isinstance(p.max_fit_error, float)
    again = plan_grasp_from_image(data, p)
    assert [c.index for c in again.contacts] == [c.index for c in first.contacts]
    assert again.quality == first.quality


def test_paper_profile_is_the_paper() -> None:
    _, data = render(shapes.rectangle(), 17.0, 160, False)
    result = plan_grasp_from_image(data, GraspParams(profile="paper"))
    assert result.params.neighbors == 10 and result.params.max_fit_error == 1.0
    assert result.params.select == "first" and result.params.min_quality == 0.0


def test_sparse_polygon_boundary_is_resampled() -> None:
    """The ten vertices of a star are enough for the robust profile (resampled at ~1 px)."""
    part = shapes.star().transformed(12.0, 150, (100.0, 100.0))
    result = plan_grasp_from_boundary(part.outer, ROBUST)
    assert_valid_grasp(result)
    assert result.search.boundary_points > 400


def test_best_beats_first_on_quality() -> None:
    _, data = render(shapes.star(), 9.37, 200, True)
    best = plan_grasp_from_image(data, ROBUST)
    first = plan_grasp_from_image(data, GraspParams(profile="robust", select="first"))
    assert best.quality.epsilon >= first.quality.epsilon


def test_constraints_are_met_by_the_returned_grasp() -> None:
    _, data = render(shapes.rectangle(), 21.37, 200, False)
    params = GraspParams(profile="robust", min_contact_distance=60.0, com_inside=True)
    result = plan_grasp_from_image(data, params)
    assert_valid_grasp(result)
    pts = np.array([c.point for c in result.contacts])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    assert d[np.triu_indices(4, 1)].min() >= 60.0
    com = np.array(result.center_of_mass)
    hull = cv2.convexHull(pts.astype(np.float32))
    assert cv2.pointPolygonTest(hull, (float(com[0]), float(com[1])), False) > 0


# --------------------------------------------------------------------------- issue 9


def square_gear(teeth: int = 24, outer: float = 0.5, inner: float = 0.44) -> shapes.Shape:
    """A gear with square teeth: arcs of two radii joined by radial flanks."""
    pts = []
    for k in range(2 * teeth):
        a0 = k * np.pi / teeth
        r = outer if k % 2 == 0 else inner
        t = np.linspace(a0, a0 + np.pi / teeth, 65)
        pts.append(np.column_stack((r * np.cos(t), r * np.sin(t))))
    return shapes.Shape("square_gear", np.vstack(pts))


def shoulder_disc(radius: float = 0.4, width: float = 40 / 480, height: float = 12 / 480):
    """A disc with four rectangular shoulders (``width`` x ``height``, in part sizes)."""
    pts = []
    half = np.arcsin(width / 2 / radius)
    for k in range(4):
        c = k * np.pi / 2
        t = np.linspace(c + half, c + np.pi / 2 - half, 512)
        pts.append(np.column_stack((radius * np.cos(t), radius * np.sin(t))))
        c2 = c + np.pi / 2
        d, e = np.array([np.cos(c2), np.sin(c2)]), np.array([-np.sin(c2), np.cos(c2)])
        base = radius * np.cos(half)
        w = width / 2
        pts.append(np.array([base * d - w * e, (radius + height) * d - w * e,
                             (radius + height) * d + w * e, base * d + w * e]))  # fmt: skip
    return shapes.Shape("shoulder_disc", np.vstack(pts))


def jpeg(img: np.ndarray, quality: int = 75) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize(
    ("shape", "angle", "antialias"),
    [
        (square_gear(), 0.0, True),
        (square_gear(), 3.3, False),
        (shoulder_disc(), 0.0, True),
        (shoulder_disc(), 5.0, False),
    ],
    ids=["gear24-aa", "gear24-binary", "shoulders-aa", "shoulders-binary"],
)
def test_small_features_of_a_large_part_are_grasped(
    shape: shapes.Shape, angle: float, antialias: bool
) -> None:
    side = 600
    part = shape.transformed(angle, 480, (side / 2, side / 2))
    result = plan_grasp_from_image(png(part.render((side, side), antialias)), ROBUST)
    assert_valid_grasp(result)
    assert result.params.contact_tolerance is not None and result.params.contact_tolerance < 5


@pytest.mark.parametrize(
    "shape",
    [shapes.l_shape(), shapes.triangle(), shapes.star(), shapes.rectangle(), shapes.ellipse()],
    ids=lambda s: s.name,
)
def test_small_clean_silhouettes_are_grasped(shape: shapes.Shape) -> None:
    for antialias in (False, True):
        _, data = render(shape, 17.0, 128, antialias)
        assert_valid_grasp(plan_grasp_from_image(data, ROBUST))


def test_ellipse_of_ratio_1_15_is_grasped() -> None:
    for angle, antialias in ((0.0, False), (33.37, True), (71.37, False)):
        _, data = render(shapes.ellipse(1.15), angle, 200, antialias)
        assert_valid_grasp(plan_grasp_from_image(data, ROBUST))


@pytest.mark.parametrize("radius", [20, 40, 90, 250])
@pytest.mark.parametrize("kind", ["binary", "aa", "jpeg"])
def test_discs_are_refused_below_the_floor(radius: int, kind: str) -> None:
    part = shapes.disc().transformed(0.0, 2 * radius, (radius * 1.5 + 10.23, radius * 1.5 + 9.69))
    img = part.render((int(3 * radius) + 20,) * 2, antialias=kind != "binary")  # type: ignore[arg-type]
    result = plan_grasp_from_image(jpeg(img) if kind == "jpeg" else png(img), ROBUST)
    assert not result.found and result.reason_code == "not_significant"
    assert result.quality.noise_px > 0
    assert "the part is round" in (result.reason or "")


def test_noisy_disc_on_grey_is_refused() -> None:
    rng = np.random.default_rng(1)
    part = shapes.disc().transformed(0.0, 240, (200.3, 199.8))
    img = 80 + part.render((400, 400), antialias=True).astype(np.float64) * 120 / 255
    img = np.clip(np.round(img + rng.normal(0, 8.0, img.shape)), 0, 255).astype(np.uint8)
    result = plan_grasp_from_image(png(img), ROBUST)
    assert not result.found and result.reason_code == "not_significant"
    assert "the part is round" in (result.reason or "")


def test_the_hand_and_the_floor_are_not_read_from_the_picture() -> None:
    """The noise is measured (more on a binary picture's staircase than on an
    anti-aliased edge) and sets the normals' uncertainty only; the tolerance, the
    fingers and the floor are the hand's and the user's, the same for both pictures."""
    _, clean = render(shapes.rectangle(), 17.0, 160, True)
    _, binary = render(shapes.rectangle(), 17.0, 160, False)
    a = plan_grasp_from_image(clean, ROBUST)
    b = plan_grasp_from_image(binary, ROBUST)
    assert 0 < a.quality.noise_px < b.quality.noise_px
    assert 0 < a.quality.normal_sigma_deg < b.quality.normal_sigma_deg
    for r in (a, b):
        assert r.params.contact_tolerance == 2.0 and r.params.min_quality == 0.1
        assert r.params.finger_width == 2.0 and r.params.min_contact_distance == 10.0
        assert r.quality.closure_probability >= 0.95
    fixed = plan_grasp_from_image(binary, GraspParams(contact_tolerance=7.0, min_quality=0.2))
    assert fixed.params.contact_tolerance == 7.0 and fixed.params.min_quality == 0.2


def test_reasons_count_true_numbers() -> None:
    _, data = render(shapes.rectangle(), 17.0, 160, True)
    # (Fingertips of no width: the search again without the contact-region rule then
    # takes every point that fits a tangent.)
    result = plan_grasp_from_image(data, GraspParams(min_quality=0.99, finger_width=0.0))
    assert not result.found and result.reason_code == "below_quality_floor"
    assert "round" not in (result.reason or "")
    bad = int(np.count_nonzero(result.normals.fit_error >= result.params.max_fit_error))  # type: ignore[operator]
    assert f"{bad} of the {result.search.boundary_points} boundary points" in (result.reason or "")
    reason = result.reason or ""
    passed = result.search.boundary_points - bad - result.candidates.at_infinity
    # Either no point was removed by the contact-region rule, or the count is given and
    # the search ran again without the rule (the floor is out of reach).
    if "contact-region rule" in reason:
        removed = int(reason.split(" more lie within")[0].rsplit(", ", 1)[1])
        assert f"; {passed - removed} candidates remain, {passed} when searched again" in reason
    else:
        assert f"; {result.search.candidates} candidates remain" in reason
    none = plan_grasp_from_image(data, GraspParams(max_fit_error=0.001))
    assert none.reason_code == "no_candidates"
    assert f"; {none.search.candidates} candidates remain" in (none.reason or "")
    tight = plan_grasp_from_image(data, GraspParams(margin=0.9))
    assert tight.reason_code == "no_force_closure" and "epsilon >= 0.9" in (tight.reason or "")


def _ellipse_boundary(a: float, b: float) -> tuple[Boundary, Normals]:
    """An ellipse sampled every 1 px of arc, with its exact inward normals."""
    t = np.linspace(0, 2 * np.pi, 20001)
    xy = np.column_stack((a * np.cos(t), b * np.sin(t)))
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    n = int(arc[-1])
    ts = np.interp(np.arange(n) * arc[-1] / n, arc, t)
    pts = np.column_stack((a * np.cos(ts), -b * np.sin(ts))) + 100.0  # object on the right
    normal = -np.column_stack((np.cos(ts) / a, -np.sin(ts) / b))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    boundary = Boundary(points=pts, center_of_mass=np.array([100.0, 100.0]), area=np.pi * a * b)
    return boundary, Normals(normals=normal, fit_error=np.zeros(n))


def test_region_epsilon_by_its_definition() -> None:
    """Four fingers on an ellipse, each free to land 2.4 px either way: the smallest
    epsilon over the 625 placements, each snapped to the nearest boundary point
    (offsets -2.4, -1.2, 0, 1.2, 2.4 px are points -2, -1, 0, 1, 2 away at 1 px)."""
    boundary, normals = _ellipse_boundary(60.0, 25.0)
    m = boundary.points.shape[0]
    step = float(np.mean(np.hypot(*np.diff(boundary.points, axis=0).T)))
    assert abs(step - 1.0) < 0.01
    rel = boundary.points - boundary.center_of_mass
    n = normals.normals
    rho = float(np.max(np.hypot(rel[:, 0], rel[:, 1])))
    wrench = np.column_stack((n, (rel[:, 0] * n[:, 1] - rel[:, 1] * n[:, 0]) / rho))
    contacts = np.array([m // 16, 7 * m // 16, 9 * m // 16, 15 * m // 16])
    expected = region_epsilon_reference(
        wrench, [[(c + d) % m for d in (-2, -1, 0, 1, 2)] for c in contacts]
    )
    nominal = region_epsilon_reference(wrench, [[int(c)] for c in contacts])
    got = region_epsilon(boundary, normals, contacts, torque_scale=rho, tolerance=2.4)
    assert 0 < expected < nominal
    assert float(got[0]) == pytest.approx(expected, rel=1e-9)
    at_contacts = region_epsilon(boundary, normals, contacts, torque_scale=rho, tolerance=0.0)
    assert float(at_contacts[0]) == pytest.approx(nominal, rel=1e-9)


def test_region_epsilon_of_a_square_by_hand() -> None:
    """A 20 px square about its centre, one finger at the middle of each half-edge, each
    free to land 2.4 px either way along its edge (placements snapped to the 1 px points:
    -2, -1, 0, 1, 2). The wrenches are ``(0, +-1, a)`` and ``(+-1, 0, -b)`` with the torques
    ``a, b = (5 -+ shift) / rho``; the four faces are ``a / sqrt(1 + (a + b)^2)`` and ``b /
    sqrt(...)`` away, and ``a + b = 10 / rho`` whatever the shifts, so the worst placement
    moves one pair 2 px towards the centre's lines: ``3 / rho / sqrt(1 + (10 / rho)^2)`` =
    ``sqrt(3) / 10`` with ``rho = 10 sqrt(2)``; at the contacts, ``1 / sqrt(12)``."""
    pts, nrm = [], []
    for x in range(-10, 10):
        pts.append((x, -10))
        nrm.append((0, 1))
    for y in range(-10, 10):
        pts.append((10, y))
        nrm.append((-1, 0))
    for x in range(10, -10, -1):
        pts.append((x, 10))
        nrm.append((0, -1))
    for y in range(10, -10, -1):
        pts.append((-10, y))
        nrm.append((1, 0))
    where = {p: i for i, p in enumerate(pts)}
    boundary = Boundary(
        points=np.array(pts, dtype=np.float64) + 50.0,
        center_of_mass=np.array([50.0, 50.0]),
        area=400.0,
    )
    normals = Normals(normals=np.array(nrm, dtype=np.float64), fit_error=np.zeros(len(pts)))
    contacts = np.array([where[(5, -10)], where[(-5, 10)], where[(-10, 5)], where[(10, -5)]])
    rho = 10 * np.sqrt(2)
    regional = region_epsilon(boundary, normals, contacts, torque_scale=rho, tolerance=2.4)
    nominal = region_epsilon(boundary, normals, contacts, torque_scale=rho, tolerance=0.0)
    assert float(regional[0]) == pytest.approx(np.sqrt(3) / 10, rel=1e-12)
    assert float(nominal[0]) == pytest.approx(1 / np.sqrt(12), rel=1e-12)


def test_a_polygon_gets_one_grasp_whatever_its_listing() -> None:
    """The same L as vertices clockwise or counter-clockwise, from any vertex: the same
    contacts and quality (the resampling starts at the same point of the outline; the
    area centroid's sums, in the listing's order, may differ in their last bit)."""
    corners = [[0, 0], [120, 0], [120, 40], [40, 40], [40, 160], [0, 160]]
    backwards = corners[::-1]
    listings = [corners, backwards, corners[2:] + corners[:2], backwards[3:] + backwards[:3]]
    results = [plan_grasp_from_boundary(p) for p in listings]
    assert all(r.found for r in results)
    first = results[0]
    for r in results[1:]:
        assert r.quality.epsilon == pytest.approx(first.quality.epsilon, rel=1e-12)
        assert [c.index for c in r.contacts] == [c.index for c in first.contacts]
        assert np.allclose([c.point for c in r.contacts], [c.point for c in first.contacts])
