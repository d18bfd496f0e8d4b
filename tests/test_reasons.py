"""Honest no-grasp reasons, and points (``at``, ``center_of_mass``) off the part refused.

A reason's code follows the search that decided it, its text says only what is true of
the part, and its lengths are in the unit of the answer (mm with a calibration).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import cv2
import httpx
import numpy as np
import pytest

import dualgrasp
from dualgrasp import (
    GraspParams,
    InvalidParameterError,
    _planner,
    calibration_from_options,
    plan_grasp_from_boundary,
)
from dualgrasp._closure import ROUNDING_EPSILON, is_force_closure

pytest_plugins = ["tests.service_fixtures"]

SQUARE_10 = [[0, 0], [10, 0], [10, 10], [0, 10]]


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def _cut_rectangle(seed: int) -> bytes:
    """A rectangle cut by the picture's right edge: three sides seen, none pushes -x."""
    rng = np.random.default_rng(seed)
    img = np.full((400, 600), 40.0)
    img[100:300, 450:] = 200
    img += rng.normal(0, 3, img.shape)
    ok, buf = cv2.imencode(".png", np.clip(img, 0, 255).astype(np.uint8))
    assert ok
    return buf.tobytes()


def test_a_square_too_small_for_its_contact_regions_has_no_candidates() -> None:
    r = dualgrasp.plan_grasp_from_boundary(SQUARE_10)
    assert not r.found and r.reason_code == "no_candidates"
    reason = r.reason or ""
    # The rule left none; what the retry saw is told, not taken for the cause.
    assert "0 candidates remain" in reason and "four are needed" in reason
    assert "too small for its contact regions" in reason
    assert "form closure" not in reason and "quality floor" not in reason


def test_a_square_large_enough_is_still_grasped() -> None:
    # The same shape, big enough: the change of code did not cost a grasp.
    r = dualgrasp.plan_grasp_from_boundary([[x * 10, y * 10] for x, y in SQUARE_10])
    assert r.found and r.reason_code is None


def test_reason_lengths_are_mm_with_a_calibration() -> None:
    px = dualgrasp.plan_grasp_from_boundary(SQUARE_10)
    cal = calibration_from_options(mm_per_px=0.5)
    mm = dualgrasp.plan_grasp_from_boundary(SQUARE_10, GraspParams(calibration=cal))
    assert px.reason_code == mm.reason_code == "no_candidates"
    assert px.params.contact_tolerance is not None
    tol_px = px.params.contact_tolerance
    assert f"within {tol_px:.3g} px" in (px.reason or "")
    reason = mm.reason or ""
    assert f"within {tol_px * 0.5:.3g} mm" in reason and " px" not in reason


def test_a_frame_cut_part_with_three_sides_is_a_closure_the_noise_fakes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    groups: list[tuple[Any, float]] = []
    search = _planner._search

    def spy(cands: Any, boundary: Any, normals: Any, params: Any) -> Any:
        out, eps, nominal = search(cands, boundary, normals, params)
        if out.group is not None:
            groups.append((cands.wrench[list(out.group)], eps))
        return out, eps, nominal

    monkeypatch.setattr(_planner, "_search", spy)
    for seed in range(2):
        groups.clear()
        r = dualgrasp.plan_grasp_from_image(_cut_rectangle(seed), GraspParams(truncated="allow"))
        assert r.object is not None and r.object.cut_edges == ("right",)
        assert not r.found and r.reason_code == "not_significant"
        # The group the search kept is in strict closure by the exact predicate, with a
        # margin far above rounding and far below what the noise explains.
        assert groups
        wrench, eps = groups[-1]
        assert is_force_closure(wrench)
        assert ROUNDING_EPSILON * 1e3 < dualgrasp.ferrari_canny_epsilon(wrench) < 1e-3
        assert r.params.min_quality is not None and eps < r.params.min_quality
        assert "does not survive the uncertainty of its normals" in (r.reason or "")
        assert "hold the part at that margin" not in (r.reason or "")
        assert "part further from the frame may" in (r.reason or "")


def test_at_outside_the_picture_is_refused_before_segmenting(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("segmented")

    monkeypatch.setattr(_planner, "find_parts", never)
    data = _cut_rectangle(0)
    for at in ((-5, -5), (600, 10), (10, 399.6)):
        with pytest.raises(InvalidParameterError, match=r"^at=.*outside the 600x400 picture"):
            dualgrasp.plan_grasp_from_image(data, at=at)
    with pytest.raises(InvalidParameterError, match=r"^center_of_mass=.*outside the 600x400"):
        dualgrasp.plan_grasp_from_image(data, center_of_mass=(99999, 5))


def test_points_inside_the_picture_are_accepted() -> None:
    data = _cut_rectangle(0)
    # The frame's corner pixel centres and the half-pixel beyond them are in the picture.
    for at in ((599.5, 399.5), (-0.5, -0.5)):
        with pytest.raises(dualgrasp.NoObjectError):  # nothing within 20 px there
            dualgrasp.plan_grasp_from_image(data, at=at)
    r = dualgrasp.plan_grasp_from_image(
        data, GraspParams(truncated="allow"), at=(500, 200), center_of_mass=(520.0, 200.0)
    )
    assert r.center_of_mass == (520.0, 200.0)


def test_a_centre_of_mass_far_outside_a_boundary_is_refused() -> None:
    square = [[x * 10, y * 10] for x, y in SQUARE_10]  # 100 px
    with pytest.raises(InvalidParameterError, match=r"center_of_mass=.*bounding box"):
        dualgrasp.plan_grasp_from_boundary(square, center_of_mass=(99999, 5))
    with pytest.raises(InvalidParameterError, match="center_of_mass"):
        dualgrasp.plan_grasp_from_boundary(square, center_of_mass=(50, -100.5))
    # Off centre, even outside the part, is a density the caller knows of: planned.
    r = dualgrasp.plan_grasp_from_boundary(square, center_of_mass=(50, -99.5))
    assert r.center_of_mass == (50.0, -99.5)


@pytest.mark.anyio
async def test_service_refuses_at_and_center_of_mass_off_the_picture(
    service_client: httpx.AsyncClient,
) -> None:
    data = _cut_rectangle(0)
    r = await service_client.post(
        "/v1/grasp", params={"at": "-5,-5"}, files={"image": ("p.png", data, "image/png")}
    )
    assert r.status_code == 422 and r.json()["code"] == "invalid_parameter"
    assert r.json()["detail"].startswith("at=")
    r = await service_client.post(
        "/v1/grasp",
        params={"center_of_mass": "99999,5"},
        files={"image": ("p.png", data, "image/png")},
    )
    assert r.status_code == 422 and r.json()["code"] == "invalid_parameter"
    assert "center_of_mass" in r.json()["detail"]
    r = await service_client.post(
        "/v1/grasp", json={"boundary": SQUARE_10, "center_of_mass": [99999, 5]}
    )
    assert r.status_code == 422 and r.json()["code"] == "invalid_parameter"
    r = await service_client.post("/v1/grasp", json={"boundary": SQUARE_10})
    assert r.status_code == 200 and r.json()["reason_code"] == "no_candidates"


def test_a_search_stopped_at_its_work_bound_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    """select=first past the Appendix scan's work bound: no claim about force closure."""
    import dualgrasp._search as search_module

    boundary = [[0, 0], [60, 0], [60, 10], [20, 10], [20, 40], [0, 40]]  # an L
    params = GraspParams(select="first", min_quality=0.0)
    assert plan_grasp_from_boundary(boundary, params).found
    monkeypatch.setattr(search_module, "MAX_SCAN_ELEMENTS", 0)
    result = plan_grasp_from_boundary(boundary, params)
    assert not result.found
    assert result.reason_code == "search_exhausted"
    assert "work bound" in (result.reason or "")
    assert "are in force closure" not in (result.reason or "")


def _fine_gear(blur: float, teeth: int = 60, depth: float = 8.0) -> bytes:
    """A 600 px gear of ``teeth`` teeth ``depth`` px deep, dark on light, through a blur."""
    a = np.linspace(0, 2 * np.pi, 6000, endpoint=False)
    r = np.where((np.floor(a / (2 * np.pi) * 2 * teeth) % 2) == 0, 300.0, 300.0 - depth)
    poly = np.stack([320 + r * np.cos(a), 320 + r * np.sin(a)], 1)
    mask = np.zeros((640, 640), np.uint8)
    pts = np.round(poly * 16).astype(np.int32)
    cv2.fillPoly(mask, [pts], 255, lineType=cv2.LINE_AA, shift=4)
    img = cv2.GaussianBlur(np.where(mask > 127, 40.0, 200.0), (0, 0), blur)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    return bytes(buf.tobytes())


@pytest.mark.parametrize("blur", [0.7, 1.0])
def test_teeth_narrower_than_the_fingers_are_not_called_noise_or_round(blur: float) -> None:
    # Found by a new user: the teeth's corners read as noise, and the reason claimed the
    # part shows no closure. Its 8 px flanks, less the fit's reach of their corners, leave
    # no room for a 2 px fingertip landing within 2 px: refused below the floor, as a
    # part, not as noise; a finer hand (1 px) gets a grasp.
    data = _fine_gear(blur)
    r = dualgrasp.plan_grasp_from_image(data)
    assert not r.found and r.reason_code == "below_quality_floor"
    reason = r.reason or ""
    assert "no frictionless form closure" not in reason and "round" not in reason
    fine = GraspParams(contact_tolerance=1.0, finger_width=1.0)
    precise = dualgrasp.plan_grasp_from_image(data, fine)
    assert precise.found
    group = [precise.candidates.index.tolist().index(c.index) for c in precise.contacts]
    assert is_force_closure(precise.candidates.wrench[group])
    assert precise.quality.region_epsilon > 0.3


def test_a_fine_gear_is_not_called_round() -> None:
    # Found by a fresh-clone trial (its picture, rebuilt): 120 teeth 4 px deep read as
    # 0.66 px of noise, which made "round" (normals within the noise's reach of the
    # centre of mass) true of normals passing 240 px from it.
    a = np.linspace(0, 2 * np.pi, 8000, endpoint=False)
    r = np.where((np.floor(a / (2 * np.pi) * 240) % 2) == 0, 300.0, 296.0)
    poly = np.stack([960 + r * np.cos(a), 540 + r * np.sin(a)], 1)
    mask = np.zeros((1080, 1920), np.uint8)
    cv2.fillPoly(mask, [np.round(poly * 16).astype(np.int32)], 255, cv2.LINE_AA, shift=4)
    img = cv2.GaussianBlur(np.where(mask > 127, 40.0, 200.0), (0, 0), 1.0)
    ok, buf = cv2.imencode(".png", np.clip(img, 0, 255).astype(np.uint8))
    assert ok
    for tolerance in (None, 2.0):
        params = GraspParams(contact_tolerance=tolerance)
        res = dualgrasp.plan_grasp_from_image(buf.tobytes(), params)
        assert res.found or "round" not in (res.reason or ""), res.reason


def test_a_part_within_the_frame_margin_is_told_why() -> None:
    """A plate one pixel from the left edge is in view (not cut), but its left side lies
    where an edge cannot be told from a cut: no surface. The reason says so, not that
    the part shows no closure."""
    img = np.zeros((240, 360), dtype=np.uint8)
    img[60:180, 1:201] = 255  # one column of table to its left
    r = dualgrasp.plan_grasp_from_image(_png(img))
    assert r.object is not None and not r.object.touches_border
    assert not r.found and r.reason_code == "below_quality_floor"
    assert r.reason is not None
    assert "the outline away from the frame (" in r.reason
    assert "lie within 2 px of the frame of the picture" in r.reason
    assert r.reason.count("part further from the frame may") == 1
    # Two pixels further in, the left side is a surface and the plate is grasped.
    moved = np.zeros_like(img)
    moved[60:180, 3:203] = 255
    assert dualgrasp.plan_grasp_from_image(_png(moved)).found


def test_the_paper_profile_on_a_polygon_of_vertices_says_what_to_give() -> None:
    rect = [[0, 0], [100, 0], [100, 60], [0, 60]]
    r = dualgrasp.plan_grasp_from_boundary(rect, GraspParams(profile="paper"))
    assert not r.found and r.reason_code == "no_candidates"
    assert "robust profile, which resamples" in (r.reason or "")
    assert dualgrasp.plan_grasp_from_boundary(rect).found  # as the reason says
    # A boundary of one point per pixel gets no such advice.
    dense = [[x, 0] for x in range(0, 100)] + [[99, y] for y in range(1, 60)]
    dense += [[x, 59] for x in range(98, -1, -1)] + [[0, y] for y in range(58, 0, -1)]
    r = dualgrasp.plan_grasp_from_boundary(dense, GraspParams(profile="paper", neighbors=2))
    assert "resamples" not in (r.reason or "")


@pytest.mark.parametrize(("offset", "round_"), [(0.0, True), (3.0, True), (20.0, False)])
def test_the_round_verdict_measures_how_far_the_normals_lines_pass_from_the_centre(
    offset: float, round_: bool
) -> None:
    """A circle of radius 50 px with its exact (radial) normals and its centre of mass
    ``offset`` px from its centre: every normal's line passes through the centre, so its
    distance to the centre of mass is ``offset |sin(theta)|``, whose median over the
    circle is ``offset sin(pi / 4)``. Round when that is small beside the radius."""
    from dualgrasp._reasons import _measured_round

    theta = np.linspace(0.0, 2 * np.pi, 2000, endpoint=False)
    normal = np.column_stack((np.cos(theta), np.sin(theta)))
    boundary = dualgrasp.Boundary(
        points=50.0 * normal,
        center_of_mass=offset * np.array([0.6, 0.8]),
        area=float(np.pi * 2500),
    )
    normals = dualgrasp.Normals(normals=-normal, fit_error=np.zeros(len(theta)))
    is_round, reach = _measured_round(boundary, normals)
    assert is_round is round_
    assert reach == pytest.approx(offset * np.sin(np.pi / 4), rel=1e-3, abs=1e-9)


def _counts(k: int, **kw: Any) -> Any:
    from dualgrasp._reasons import Counts

    from .wrench_sets import as_candidates, random_wrenches

    cands = as_candidates(random_wrenches(np.random.default_rng(k), k))
    base = dict(boundary_points=100, passed_fit=80, region_removed=0, ruled=k, retried=False)
    return Counts(**{**base, **kw}, cands=cands, noise=0.0)


def _reason(
    counts: Any,
    profile: str = "robust",
    step: float = 1.0,
    *,
    had_group: bool = False,
    epsilon: float = 0.0,
    reason_kw: dict[str, Any] | None = None,
    **params_kw: Any,
) -> tuple[str, str]:
    from dualgrasp._reasons import no_grasp_reason

    t = np.arange(0.0, 40.0, step)
    sides = [(t, 0 * t), (40 + 0 * t, t), (40 - t, 40 + 0 * t), (0 * t, 40 - t)]
    square = np.vstack([np.column_stack(side) for side in sides])
    centre = np.array([20.0, 20.0])
    boundary = dualgrasp.Boundary(points=square, center_of_mass=centre, area=1600.0)
    normals = dualgrasp.Normals(normals=np.zeros_like(square), fit_error=np.zeros(len(square)))
    params = GraspParams(profile=profile, contact_tolerance=2.0, max_fit_error=1.0, **params_kw)
    params = params.with_profile_defaults()
    return no_grasp_reason(
        counts, params, had_group, epsilon, boundary, normals, **(reason_kw or {})
    )


def test_four_candidates_are_enough_to_search_and_three_are_not() -> None:
    """The search needs four: four candidates (under the contact-region rule or not) is a
    search that found no closure, three is no candidates."""
    assert _reason(_counts(4))[0] == "no_force_closure"
    assert _reason(_counts(4, region_removed=5, ruled=4))[0] == "no_force_closure"
    assert _reason(_counts(3))[0] == "no_candidates"
    code, text = _reason(_counts(3, region_removed=5, ruled=3))
    assert code == "no_candidates" and "too small for its contact regions" in text
    # Four left by the rule: the rule is not what stopped it (the search's own three are).
    code, text = _reason(_counts(3, region_removed=5, ruled=4))
    assert code == "no_candidates" and "too small for its contact regions" not in text
    # Three under the rule, six searched again without it: the rule stopped the search
    # (the retry is a second chance, not the cause); four under it searched.
    retry = {"region_removed": 5, "retried": True, "retry_candidates": 6}
    assert _reason(_counts(6, ruled=3, **retry))[0] == "no_candidates"
    assert _reason(_counts(6, ruled=4, **retry))[0] == "no_force_closure"


def test_the_rule_free_retry_is_reported_from_four_candidates() -> None:
    """Searched again without the rule on four candidates: the text says what that found;
    on three there was nothing to search, and it says nothing of it."""
    four = _counts(2, region_removed=5, ruled=2, retried=True, retry_candidates=4)
    assert "without the rule no four are in force closure" in _reason(four)[1]
    three = _counts(2, region_removed=5, ruled=2, retried=True, retry_candidates=3)
    assert "and without the rule" not in _reason(three)[1]


@pytest.mark.parametrize(("step", "sparse"), [(1.0, False), (1.4, False), (1.6, True), (4.0, True)])
def test_the_paper_profile_calls_points_sparse_beyond_one_and_a_half_px(
    step: float, sparse: bool
) -> None:
    """A boundary given as points more than 1.5 px apart (the median step; a pixel walk's
    steps are 1 and 1.41 px) is told it gives too few points for the paper profile."""
    text = _reason(_counts(3), profile="paper", step=step)[1]
    assert ("one per boundary pixel" in text) is sparse


def test_no_force_closure_names_the_margin_the_search_required() -> None:
    """With a margin the search asked more than closure: the reason says so."""
    code, text = _reason(_counts(6), margin=0.05)
    assert code == "no_force_closure" and "with epsilon >= 0.05" in text
    assert "epsilon >=" not in _reason(_counts(6))[1]


def test_no_force_closure_names_the_finger_separation_the_search_required() -> None:
    """The robust profile's default separation is a constraint of the search: the reason
    names it (in px here, no calibration), and says nothing of it when it is 0."""
    separation = float(dualgrasp.PROFILE_DEFAULTS["robust"]["min_contact_distance"])  # type: ignore[arg-type]
    code, text = _reason(_counts(6))
    assert code == "no_force_closure"
    assert f"with contacts at least {separation:g} px apart" in text
    assert "apart" not in _reason(_counts(6), min_contact_distance=0.0)[1]


def test_the_counts_clause_says_where_the_points_went_and_no_frame_unless_counted() -> None:
    """The clause in a reason's text gives the counts as they are: the points that failed
    the fit (boundary minus passed) and the candidates left; a part with no points on the
    picture's frame (the counts' default) is told nothing of the frame, one with some is
    told how many."""
    text = _reason(_counts(3))[1]
    assert text.startswith(
        "20 of the 100 boundary points have a tangent fit error of 1 or more; 3 candidates"
    )
    assert "frame" not in text
    assert ", 7 lie on the frame of the picture" in _reason(_counts(3, on_frame=7))[1]


def test_the_rule_free_retrys_group_names_exact_contacts_only_when_they_reach_the_floor() -> None:
    """Too few candidates under the rule, a group without it below the floor: the text
    gives that group's epsilon; it adds that exact contacts reach the floor only when
    they do (nominal 0.2 against min_quality 0.1), not for a nominal below it."""
    counts = _counts(
        2, region_removed=5, ruled=2, retried=True, retry_candidates=6, retry_group=True
    )
    below = _reason(counts, had_group=True, epsilon=0.05, reason_kw={"nominal": 0.05})[1]
    assert "without the rule the best group reaches epsilon 0.05" in below
    assert "at exact contacts" not in below
    above = _reason(counts, had_group=True, epsilon=0.05, reason_kw={"nominal": 0.2})[1]
    assert "at exact contacts four points reach epsilon 0.2" in above


def test_a_closure_the_noise_fakes_names_the_noise_only_when_there_is_one() -> None:
    """not_significant says from what boundary noise its normals' spread comes, when the
    noise is measured (above 0); a noise of 0 is not named."""
    kw = {"nominal": 0.3, "significance": 0.5, "normal_sigma_deg": 2.0}
    code, quiet = _reason(_counts(6), had_group=True, epsilon=0.3, reason_kw=kw)
    assert code == "not_significant" and "boundary noise" not in quiet
    noisy = dataclasses.replace(_counts(6), noise=0.25)
    code, text = _reason(noisy, had_group=True, epsilon=0.3, reason_kw=kw)
    assert code == "not_significant"
    assert "(up to 2 degrees, from a boundary noise of 0.25 px)" in text
