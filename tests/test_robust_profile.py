"""Issue 5: the robust profile on generated parts, discs and photographed coins."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, GraspResult, plan_grasp_from_boundary, plan_grasp_from_image
from dualgrasp._closure import is_force_closure, simplex_epsilon

from . import shapes
from .reference import exact_force_closure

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
    return float(simplex_epsilon(w[None])[0]) if is_force_closure(w) else 0.0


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
        reason="at 60 px the gear's teeth are 3.6 px high, under the 5 px contact "
        "tolerance: at that scale it is as round as a disc (docs/robust.md)",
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
        assert "no frictionless form closure" in (result.reason or "")


def test_photographed_coins_have_no_grasp() -> None:
    skdata = pytest.importorskip("skimage.data")
    coins = skdata.coins()
    # Each coin on its own: the coins' own threshold, one connected part per crop.
    _, mask = cv2.threshold(coins, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
    tested = 0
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
    assert tested >= 10


@pytest.mark.parametrize("ratio", [1.1, 1.2, 1.6])
def test_ellipses_down_to_ratio_1_1_get_a_grasp(ratio: float) -> None:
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
