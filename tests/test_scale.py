"""The planner at every scale: large candidate sets, stall inputs, rounding noise, vertices.

Outcomes only: how long these take is ``bench/bench_scale.py``'s business (issue 9).
Every grasp returned is checked for exact force closure with the test reference, not
the library's predicates.
"""

from __future__ import annotations

import cv2
import httpx
import numpy as np
import pytest

import dualgrasp._search as search_module
from dualgrasp import (
    GraspParams,
    GraspResult,
    TooManyBoundaryPointsError,
    dual_points,
    plan_grasp_from_boundary,
    plan_grasp_from_image,
    search_grasp,
)
from dualgrasp._best import _even, best_grasp
from dualgrasp._dual import TORQUE_FLOOR
from dualgrasp._types import Boundary, Candidates, Normals

from . import shapes
from .reference import appendix_search, exact_force_closure, face_epsilon
from .wrench_sets import as_candidates

pytest_plugins = ["tests.service_fixtures"]

README_RECTANGLE = [[0, 0], [20, 0], [40, 0], [40, 15], [40, 30], [20, 30], [0, 30], [0, 15]]


def png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    assert ok
    return buf.tobytes()


def assert_holds(result: GraspResult) -> None:
    """A grasp returned holds: four distinct contacts in exact force closure."""
    assert result.found
    assert len({c.index for c in result.contacts}) == 4
    rows = [int(np.flatnonzero(result.candidates.index == c.index)[0]) for c in result.contacts]
    w = result.candidates.wrench[rows]
    assert exact_force_closure(w)
    assert result.quality.epsilon == pytest.approx(float(face_epsilon(w[None])[0]), rel=1e-9)


def assert_answer(result: GraspResult, select: str) -> None:
    """``best``: a good grasp that holds. ``first``: the Appendix's group, decided (not cut
    short by the work bound), returned when its region epsilon reaches the floor."""
    if select == "best":
        assert_holds(result)
        assert result.quality.epsilon > 0.2  # an easy part
        return
    out = search_grasp(result.candidates)
    assert out.group is not None and not out.exhausted
    assert result.search.tested == out.tested
    if result.found:
        assert_holds(result)
        assert {c.index for c in result.contacts} == set(result.candidates.index[list(out.group)])


def rectangle_png(width: int, height: int, w: int, h: int) -> bytes:
    img = np.zeros((height, width), np.uint8)
    y0, x0 = (height - h) // 2, (width - w) // 2
    img[y0 : y0 + h, x0 : x0 + w] = 255
    return png(img)


def big_rectangle(width: float, height: float) -> list[list[float]]:
    """Four vertices: the robust profile resamples them (at most 20 000 points)."""
    return [[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]]


# ---------------------------------------------------------------- large candidate sets


@pytest.fixture(scope="module")
def rectangle_2000() -> bytes:
    """The 1333 x 1200 rectangle in a 2000 x 2000 PNG of issue 9 (a RecursionError then)."""
    return rectangle_png(2000, 2000, 1333, 1200)


@pytest.mark.parametrize("select", ["best", "first"])
def test_rectangle_with_over_2000_candidates(rectangle_2000: bytes, select: str) -> None:
    result = plan_grasp_from_image(rectangle_2000, GraspParams(select=select))  # type: ignore[arg-type]
    assert result.search.candidates > 2000
    assert_answer(result, select)


@pytest.mark.parametrize("select", ["best", "first"])
def test_rectangle_outline_with_20000_points(select: str) -> None:
    result = plan_grasp_from_boundary(big_rectangle(6000.0, 4000.0), GraspParams(select=select))  # type: ignore[arg-type]
    assert result.search.boundary_points == 20_000
    assert result.search.candidates > 18_000
    assert_answer(result, select)


@pytest.mark.parametrize("select", ["best", "first"])
def test_rectangle_picture_with_over_20000_candidates(select: str) -> None:
    # 6400 x 5000 px in a 34 MP picture: a boundary of some 22 800 pixels.
    data = rectangle_png(6600, 5200, 6400, 5000)
    result = plan_grasp_from_image(data, GraspParams(select=select))  # type: ignore[arg-type]
    assert result.search.candidates > 20_000
    assert_answer(result, select)


def test_resampling_stays_within_the_point_limit() -> None:
    result = plan_grasp_from_boundary(big_rectangle(6000.0, 4000.0), max_boundary_points=5000)
    assert result.search.boundary_points == 5000  # cut down from 20 000
    assert_holds(result)
    with pytest.raises(TooManyBoundaryPointsError, match="8 boundary points; the limit is 7"):
        plan_grasp_from_boundary(README_RECTANGLE, max_boundary_points=7)


def _ellipse_candidates(count: int) -> tuple[Candidates, np.ndarray]:
    """Candidates of an exact ellipse of ``count`` points, in the search order."""
    t = np.linspace(0, 2 * np.pi, count, endpoint=False)
    a, b = 1000.0, 600.0
    pts = np.column_stack((a * np.cos(t), b * np.sin(t)))
    inward = -np.column_stack((b * np.cos(t), a * np.sin(t)))
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    boundary = Boundary(
        points=pts[::-1].copy(),  # object on the right (y down): clockwise on paper
        center_of_mass=np.zeros(2),
        area=float(np.pi * a * b),
        orientation_reversed=False,
        image_shape=None,
    )
    normals = Normals(normals=inward[::-1].copy(), fit_error=np.zeros(count))
    cands = dual_points(boundary, normals, max_fit_error=1.0)
    rel = boundary.points[cands.index]
    return cands, rel


@pytest.mark.parametrize("count", [2010, 5010, 20_010])
@pytest.mark.parametrize("seeded", [False, True])
def test_best_grasp_on_large_sets_with_and_without_a_seed(count: int, seeded: bool) -> None:
    cands, rel = _ellipse_candidates(count)
    assert len(cands) > count - 10  # four mid-axis points have no torque
    start = None
    if seeded:
        # A seed outside the even subsample: the case that recursed for ever.
        outside = np.setdiff1d(np.arange(len(cands)), _even(cands.index, 2000))
        assert outside.size >= 1
        picks = [int(v) for v in outside[:: max(1, outside.size // 4)][:4]]
        picks += [v for v in range(1, 8) if v not in picks][: 4 - len(picks)]
        start = (picks[0], picks[1], picks[2], picks[3])
    out = best_grasp(cands, rel, start=start)
    assert out.group is not None
    w = cands.wrench[list(out.group)]
    assert exact_force_closure(w)
    assert out.epsilon == pytest.approx(float(face_epsilon(w[None])[0]), rel=1e-9)
    # The Appendix's first group, as a seed, is never worsened by the ascent.
    first = search_grasp(cands)
    assert first.group is not None
    seeded_out = best_grasp(cands, rel, start=first.group)
    first_eps = float(face_epsilon(cands.wrench[list(first.group)][None])[0])
    assert seeded_out.epsilon >= first_eps - 1e-12


# ---------------------------------------------------------------- stall inputs


@pytest.fixture(scope="module")
def nearest_resized_l() -> bytes:
    """A 600 x 600 L mask resized with nearest-neighbour to 4000 x 3000 (226 s once)."""
    mask = shapes.l_shape().transformed(0.0, 500.0, (300.0, 300.0)).render((600, 600))
    return png(cv2.resize(mask, (4000, 3000), interpolation=cv2.INTER_NEAREST))


def test_nearest_resized_l_is_grasped(nearest_resized_l: bytes) -> None:
    result = plan_grasp_from_image(nearest_resized_l)
    assert_holds(result)
    assert result.quality.epsilon > 0.2


def test_nearest_resized_l_first_selection_answers(nearest_resized_l: bytes) -> None:
    result = plan_grasp_from_image(nearest_resized_l, GraspParams(select="first"))
    # Either the Appendix's group (which holds), or an answer within the work bound.
    if result.found:
        assert_holds(result)
    else:
        assert result.reason


def test_appendix_scan_stops_at_its_work_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    # Wrenches in one plane through the origin (one straight edge's, say) hold no group
    # but only by rounding; the one group comes last.
    rng = np.random.default_rng(7)
    flat = np.column_stack((np.zeros(300), rng.choice([-1.0, 1.0], 300), rng.uniform(-1, 1, 300)))
    flat[:, 0] = rng.normal(scale=1e-11, size=300)
    cands = as_candidates(flat)
    monkeypatch.setattr(search_module, "MAX_SCAN_ELEMENTS", 10_000)
    out = search_grasp(cands)
    assert out.group is None and out.exhausted
    assert out.tested < len(cands)
    monkeypatch.setattr(search_module, "MAX_SCAN_ELEMENTS", 1 << 40)
    out = search_grasp(cands)
    assert not out.exhausted


@pytest.mark.parametrize("seed", range(6))
def test_faces_through_the_origin_change_nothing(seed: int) -> None:
    """Flat groups (coplanar wrenches up to rounding) are skipped, the answer unchanged."""
    rng = np.random.default_rng(seed)
    n = 18
    flat = np.column_stack(
        (rng.normal(scale=1e-11, size=n), rng.choice([-1.0, 1.0], n), rng.uniform(-1, 1, n))
    )
    ang = rng.uniform(0, 2 * np.pi, 6)
    general = np.column_stack((np.cos(ang), np.sin(ang), rng.uniform(-0.4, 0.4, 6)))
    cands = as_candidates(np.vstack((flat, general)))
    group, condition, tested = appendix_search(cands.wrench)
    out = search_grasp(cands)
    assert (out.group, out.condition, out.tested) == (group, condition, tested)
    assert not out.exhausted


def test_a_bar_beyond_the_point_limit_is_refused_before_the_work() -> None:
    bar = np.zeros((1_000_000, 8), np.uint8)
    bar[2:-2, 2:6] = 255
    with pytest.raises(TooManyBoundaryPointsError, match="the limit is 100000"):
        plan_grasp_from_image(png(bar), max_boundary_points=100_000)


def test_a_bar_longer_than_opencvs_remap_limit() -> None:
    """A side beyond 32767 px: the sub-pixel stage samples it without cv2.remap."""
    bar = np.zeros((40_000, 24), np.uint8)
    bar[4:-4, 4:20] = 255
    result = plan_grasp_from_image(png(bar))
    assert result.search.boundary_points > 2 * 39_000
    if result.found:
        assert_holds(result)


# ---------------------------------------------------------------- rounding noise


@pytest.mark.parametrize("shift", [0.0, 0.1, 1e6 + 0.3])
def test_torques_zero_up_to_rounding_are_dropped(shift: float) -> None:
    pts = np.asarray(README_RECTANGLE, dtype=np.float64) + shift
    for profile in ("robust", "paper"):
        result = plan_grasp_from_boundary(pts, GraspParams(profile=profile))
        c = result.candidates
        rho = c.torque_scale
        assert np.all(np.abs(c.torque) > TORQUE_FLOOR * rho)
        if len(c):
            assert float(np.abs(c.dual).max()) <= 1.0 / (TORQUE_FLOOR * rho)
    # The robust profile's rectangle: the mid-edge normals pass through the centre of
    # mass (torque 0 up to rounding): dropped, and no dual point is far from the origin.
    result = plan_grasp_from_boundary(pts)
    assert result.candidates.at_infinity >= 2
    assert float(np.abs(result.candidates.dual).max()) < 10.0
    assert_holds(result)


# ---------------------------------------------------------------- polygons by vertices


@pytest.mark.parametrize(
    "vertices",
    [
        [[0, 0], [40, 0], [40, 30], [0, 30]],
        [[0, 0], [100, 0], [30, 80]],
        [[0, 0], [60, 0], [60, 20], [20, 20], [20, 50], [0, 50]],
    ],
    ids=["rectangle", "triangle", "L"],
)
def test_polygons_given_by_their_vertices_are_grasped(vertices: list[list[int]]) -> None:
    result = plan_grasp_from_boundary(vertices)
    assert result.search.boundary_points > 100  # resampled along the edges
    assert_holds(result)


# ---------------------------------------------------------------- through the service


@pytest.mark.anyio
async def test_service_refuses_a_picture_beyond_the_point_limit(
    service_client: httpx.AsyncClient,
) -> None:
    bar = np.zeros((100_000, 8), np.uint8)  # 0.8 MP, within the pixel limit
    bar[2:-2, 2:6] = 255  # a boundary of 200 000 points: the limit is 5000
    r = await service_client.post(
        "/v1/grasp", content=png(bar), headers={"content-type": "image/png"}
    )
    assert r.status_code == 413, r.text
    assert r.json()["code"] == "too_many_boundary_points"


@pytest.mark.anyio
async def test_service_grasps_a_polygon_given_by_its_four_corners(
    service_client: httpx.AsyncClient,
) -> None:
    r = await service_client.post(
        "/v1/grasp", json={"boundary": [[0, 0], [40, 0], [40, 30], [0, 30]]}
    )
    assert r.status_code == 200, r.text
    assert r.json()["found"] is True
    r = await service_client.post(
        "/v1/grasp", json={"boundary": [[0, 0], [40, 30], [40, 0], [0, 30]]}
    )
    assert r.status_code == 422 and r.json()["code"] == "invalid_boundary"
