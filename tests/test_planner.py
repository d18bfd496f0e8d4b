"""The planner's own steps, each on an input that exposes it (the pipeline's scenarios are
in test_api, test_reasons, test_significance, test_alternatives): the calibration's
picture size checked first, the uniform picture's two messages, the contact region's
length, a refused part's empty search, the contacts' normals."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest

import dualgrasp as dg
from tests import shapes
from tests.service_support import encode, part_image, square_image


def test_a_picture_of_another_size_than_the_calibrations_is_refused_before_planning() -> None:
    cal = dg.Calibration(mm_per_px=0.2, image_size=(81, 80))
    with pytest.raises(dg.CalibrationImageSizeError):
        dg.plan_grasp_from_image(encode(square_image()), dg.GraspParams(calibration=cal))
    same = dg.Calibration(mm_per_px=0.2, image_size=(80, 80))
    assert dg.plan_grasp_from_image(encode(square_image()), dg.GraspParams(calibration=same)).found


def test_a_uniform_picture_and_a_picture_uniform_only_in_grey_get_their_own_message() -> None:
    """A picture of one grey level is no part; one whose colours differ only where the
    grey conversion cannot see it is told so (give a mask)."""
    with pytest.raises(dg.NoObjectError) as plain:
        dg.plan_grasp_from_image(encode(np.full((40, 40), 128, np.uint8)))
    assert "uniform" in plain.value.detail and "colour" not in plain.value.detail
    # Two BGR colours of the same grey level (OpenCV's weights): a dark red square on blue.
    same = np.zeros((40, 40, 3), np.uint8)
    same[:] = (255, 0, 0)  # grey 0.114 * 255 = 29.07 -> 29
    same[10:30, 10:30] = (0, 0, 97)  # grey 0.299 * 97 = 29.0 -> 29
    assert len(np.unique(cv2.cvtColor(same, cv2.COLOR_BGR2GRAY))) == 1
    with pytest.raises(dg.NoObjectError, match="colour"):
        dg.plan_grasp_from_image(encode(same))


def _arc_gap_to_rejected(result: dg.GraspResult) -> np.ndarray:
    """Per candidate, the arc length (px) to the nearest point the normals rejected,
    both ways round the closed boundary (a direct computation)."""
    p = result.boundary.points
    step = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
    arc = np.concatenate([[0.0], np.cumsum(step)[:-1]])
    length = float(step.sum())
    assert result.params.max_fit_error is not None
    rejected = arc[result.normals.fit_error >= result.params.max_fit_error]
    assert rejected.size > 0  # the corners
    d = np.abs(arc[result.candidates.index][:, None] - rejected[None, :])
    return np.asarray(np.minimum(d, length - d).min(axis=1))


@pytest.mark.parametrize(("tolerance", "finger"), [(9.0, 2.0), (2.0, 9.0)])
def test_no_candidate_lies_within_the_contact_region_of_a_rejected_point(
    tolerance: float, finger: float
) -> None:
    """A finger aimed at a candidate lands anywhere within max(contact_tolerance,
    finger_width) of arc: no candidate lies that close to a corner (a rejected point),
    whichever of the two is the larger."""
    result = dg.plan_grasp_from_image(
        encode(square_image()), dg.GraspParams(contact_tolerance=tolerance, finger_width=finger)
    )
    assert len(result.candidates) > 4
    assert _arc_gap_to_rejected(result).min() > max(tolerance, finger)


def test_a_part_refused_unplanned_has_an_empty_search() -> None:
    """A part cut by the picture's edge is refused before any search: nothing tested,
    no candidate, zero quality, its boundary's points counted."""
    img = np.full((120, 120), 30, np.uint8)
    img[20:100, 0:70] = 220  # runs off the left edge
    result = dg.plan_grasp_from_image(encode(img))
    assert not result.found and result.reason_code == "part_truncated"
    s = result.search
    assert (s.tested, s.tested_positive, s.tested_negative, s.candidates) == (0, 0, 0, 0)
    assert s.boundary_points == len(result.boundary.points) > 0
    assert (result.quality.epsilon, result.quality.torque_scale) == (0.0, 0.0)
    # One normal (two components) and no fit for each boundary point.
    assert result.normals.normals.shape == (s.boundary_points, 2)


def test_every_contact_normal_is_the_unit_inward_normal_of_the_boundary_there() -> None:
    """Each contact's normal, checked against the outline itself: of unit length, across
    the chord through the neighbouring boundary points, and pointing into the part (a
    step along it lands on the part in the picture)."""
    img = part_image(300)
    result = dg.plan_grasp_from_image(encode(img))
    assert result.found
    p = result.boundary.points
    m = len(p)
    for c in result.contacts:
        n = np.array(c.normal)
        assert np.hypot(*n) == pytest.approx(1.0, abs=1e-9)
        chord = p[(c.index + 3) % m] - p[(c.index - 3) % m]
        assert abs(float(n @ chord)) / float(np.hypot(*chord)) < 0.35
        x, y = np.rint(np.array(c.point) + 4.0 * n).astype(int)
        assert img[y, x] == 220, (c.index, c.point, c.normal)
        x, y = np.rint(np.array(c.point) - 4.0 * n).astype(int)
        assert img[y, x] == 30, (c.index, c.point, c.normal)


@pytest.mark.parametrize(
    ("params", "code", "says"),
    [
        ({"max_span": 40.0}, "beyond_reach", "max_span=40"),
        ({"keep_out": ((0, 0, 600, 600),)}, "keep_out", "keep-out zone"),
        ({"min_region": 10_000.0}, "regions_too_small", "min_region=10000"),
    ],
)
def test_a_cell_constraint_that_leaves_no_grasp_is_the_answers_code(
    params: dict[str, object], code: str, says: str
) -> None:
    """When the cell's constraints (not the part) leave no grasp, the code names the
    constraint and the reason says it, followed by the search's own account."""
    result = dg.plan_grasp_from_image(encode(part_image()), dg.GraspParams(**params))
    assert not result.found
    assert result.reason_code == code
    assert result.reason is not None and says in result.reason and "(" in result.reason


def test_a_part_too_thin_for_a_boundary_is_outlined_by_its_box_of_its_own_pixels() -> None:
    """A one-pixel line has no boundary to trace: its kept outline is its bounding box,
    whose corners are pixel centres of the line itself (the box's last pixel, x + w - 1
    and y + h - 1, not one beyond it)."""
    img = np.full((80, 120), 255, np.uint8)
    img[15:65, 15:65] = 0  # the planned square
    img[20:60, 90] = 0  # a line 1 px wide, 40 px long
    result = dg.plan_grasp_from_image(encode(img), dg.GraspParams(min_area=10), keep_image=True)
    assert [p.bbox for p in result.objects] == [(15, 15, 50, 50), (90, 20, 1, 40)]
    line = result.outlines[1]
    assert len(line) == 4
    xs, ys = np.rint(line).astype(int).T
    assert np.all(img[ys, xs] == 0), line
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (90, 90, 20, 59)


def test_the_first_group_under_min_region_is_kept_when_its_regions_are_long_enough() -> None:
    """``select="first"`` with ``min_region``: the paper's first group is the answer when
    each of its contacts has an independent region that long, and refused (the regions
    the reason) when none has."""
    short = dg.GraspParams(profile="paper", select="first", min_region=1.0)
    result = dg.plan_grasp_from_image(encode(square_image()), short)
    assert result.found, result.reason
    assert all(c.region is not None and c.region.length >= 1.0 for c in result.contacts)
    long = dg.GraspParams(profile="paper", select="first", min_region=10_000.0)
    refused = dg.plan_grasp_from_image(encode(square_image()), long)
    assert not refused.found and refused.reason_code == "regions_too_small"


def test_the_frame_stage_time_is_a_duration_within_the_call() -> None:
    """With a calibration the mapping to the plane and back is timed as ``frame``: a
    duration (ms) no longer than the whole call as measured around it, and counted in
    the total."""
    cal = dg.Calibration(mm_per_px=0.2)
    start = time.perf_counter()
    result = dg.plan_grasp_from_image(encode(square_image()), dg.GraspParams(calibration=cal))
    elapsed_ms = (time.perf_counter() - start) * 1e3
    t = result.timings_ms
    assert 0.0 <= t["frame"] <= elapsed_ms
    assert t["frame"] <= t["total"] <= elapsed_ms
    # The total is the sum of the stages, the frame's included.
    assert t["total"] == pytest.approx(sum(v for k, v in t.items() if k != "total"), rel=1e-9)


def test_the_centre_of_mass_is_the_parts_pixel_centroid() -> None:
    """On an asymmetric part (its two coordinates differ), the answer's centre of mass is
    the mean of the part's pixel centres, computed here from the picture itself."""
    img = part_image(300)
    result = dg.plan_grasp_from_image(encode(img))
    assert result.found
    ys, xs = np.nonzero(img == 220)
    assert abs(xs.mean() - ys.mean()) > 0.05  # the check could tell x from y
    assert result.center_of_mass == pytest.approx((xs.mean(), ys.mean()), abs=1e-6)


def test_the_alternatives_meet_the_floor_and_are_measured_like_the_grasp() -> None:
    """Asked for two next best grasps, each is in force closure above the floor at its
    placements, significant, no better than the grasp, and its figures are those of a
    measured grasp (normal uncertainty in degrees, positive in the robust profile)."""
    params = dg.GraspParams(alternatives=2)
    result = dg.plan_grasp_from_image(encode(part_image(300)), params)
    assert result.found and len(result.alternatives) == 2
    floor = result.params.min_quality
    assert floor is not None
    for alt in result.alternatives:
        q = alt.quality
        assert floor <= q.region_epsilon <= result.quality.region_epsilon
        assert q.closure_probability >= 0.95
        assert 0.0 < q.normal_sigma_deg < 10.0
        assert len(alt.contacts) == 4
        assert {c.index for c in alt.contacts} != {c.index for c in result.contacts}


def test_contact_regions_wider_than_the_sides_allow_are_searched_again_without_the_rule() -> None:
    """On the 50 px square, 16 px regions leave only the sides' middles as candidates and
    no grasp holds there: the search runs again without the contact-region rule (only a
    fingertip's width from a corner), and the reason counts that search's candidates,
    those of a plan whose regions are the fingertip's width alone."""
    wide = dg.plan_grasp_from_image(encode(square_image()), dg.GraspParams(contact_tolerance=16.0))
    narrow = dg.plan_grasp_from_image(encode(square_image()), dg.GraspParams(contact_tolerance=0.0))
    assert not wide.found and wide.reason is not None
    assert len(wide.candidates) < len(narrow.candidates)
    assert f"{len(narrow.candidates)} when searched again without the rule" in wide.reason


def test_min_region_refusing_every_group_below_the_floor_anyway_gives_the_floors_reason() -> None:
    """min_region turns down every group of the square, and the best group without it
    is below a floor of 0.34 too: the answer's code and reason are the floor's, those
    of the same plan without min_region (a group exists: not "no force closure")."""
    both = dg.GraspParams(min_region=14.0, min_quality=0.34)
    result = dg.plan_grasp_from_image(encode(square_image()), both)
    plain = dg.plan_grasp_from_image(encode(square_image()), dg.GraspParams(min_quality=0.34))
    assert not result.found and not plain.found
    assert plain.reason_code == "below_quality_floor"
    assert (result.reason_code, result.reason) == (plain.reason_code, plain.reason)


def test_each_contacts_dual_point_is_its_normal_over_its_torque_turned_a_quarter() -> None:
    """The dual point of a contact (paper, section 3) is ``(-n_y, n_x) / tau``, with
    ``tau`` the torque of its unit normal about the centre of mass (px): perpendicular
    to the normal, of length ``1 / |tau|``, computed here from the contact's point and
    normal and the answer's centre of mass; the search counts every boundary point."""
    result = dg.plan_grasp_from_image(encode(part_image(300)))
    assert result.found
    assert result.search.boundary_points == len(result.boundary.points)
    com = np.array(result.center_of_mass)
    for c in result.contacts:
        n, r, dual = np.array(c.normal), np.array(c.point) - com, np.array(c.dual)
        tau = float(r[0] * n[1] - r[1] * n[0])
        assert dual == pytest.approx(np.array([-n[1], n[0]]) / tau, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("roi", [None, (5, 9, 70, 66)])
def test_the_boundary_of_a_part_inside_the_work_area_is_its_own_outer_pixels(
    roi: tuple[int, int, int, int] | None,
) -> None:
    """The square lies inside the picture, or a work area away from the origin (the fast
    padded window, offset by the area's corner): its traced boundary runs along its own
    outermost pixels, 15 to 64 in x and in y (the whole picture's coordinates)."""
    img = square_image()
    result = dg.plan_grasp_from_image(encode(img), dg.GraspParams(profile="paper"), roi=roi)
    p = result.boundary.points
    assert (p.min(axis=0).tolist(), p.max(axis=0).tolist()) == ([15.0, 15.0], [64.0, 64.0])
    xs, ys = p.astype(int).T
    assert np.all(img[ys, xs] == 0)
    assert np.all((xs == 15) | (xs == 64) | (ys == 15) | (ys == 64))


def test_com_inside_puts_the_centre_of_mass_inside_the_contacts_quadrilateral() -> None:
    """With ``com_inside`` the four contacts, taken round the boundary, enclose the
    centre of mass (the cross products of consecutive sides all have one sign)."""
    result = dg.plan_grasp_from_image(encode(part_image(300)), dg.GraspParams(com_inside=True))
    assert result.found, result.reason
    corners = np.array(sorted((c.index, *c.point) for c in result.contacts))[:, 1:]
    rel = corners - np.array(result.center_of_mass)
    side = np.roll(rel, -1, axis=0) - rel
    turns = side[:, 0] * -rel[:, 1] - side[:, 1] * -rel[:, 0]
    assert np.all(turns > 0) or np.all(turns < 0)


def test_a_boundary_given_as_points_counts_its_rejected_points_in_the_reason() -> None:
    """A boundary given as points has no picture frame: the no-grasp reason counts as
    rejected exactly the points whose tangent fit error reaches max_fit_error."""
    side = np.arange(15, 65, dtype=np.float64)
    ring = np.concatenate(
        [
            np.column_stack((side, np.full(50, 15.0))),
            np.column_stack((np.full(50, 64.0), side)),
            np.column_stack((side[::-1], np.full(50, 64.0))),
            np.column_stack((np.full(50, 15.0), side[::-1])),
        ]
    )
    result = dg.plan_grasp_from_boundary(ring, dg.GraspParams(min_quality=0.9))
    assert not result.found and result.reason is not None
    assert result.params.max_fit_error is not None
    rejected = int(np.count_nonzero(result.normals.fit_error >= result.params.max_fit_error))
    m = len(result.boundary.points)
    assert f"{rejected} of the {m} boundary points have a tangent fit error" in result.reason


def _gear_image(size: int = 200, teeth: int = 12) -> np.ndarray:
    """A dark gear (``tests/shapes.gear``) ``size`` px across on a bright field."""
    img = np.full((size + 40, size + 40), 255, np.uint8)
    outer = np.rint(shapes.gear(teeth).outer * size + (size + 40) / 2).astype(np.int32)
    cv2.fillPoly(img, [outer], 0)
    return img


def test_a_grasp_only_the_search_again_without_the_rule_finds_is_the_answer() -> None:
    """On a 200 px gear of 12 teeth, 10 px contact regions: every boundary point lies
    within 10 px (along the boundary) of a point whose tangent fit failed, so the
    contact-region rule leaves no candidate; the search again without the rule finds a
    grasp whose region epsilon at 10 px reaches the floor, and that grasp is the answer."""
    from dualgrasp._dual import _far_from_rejected

    result = dg.plan_grasp_from_image(encode(_gear_image()), dg.GraspParams(contact_tolerance=10.0))
    assert result.params.max_fit_error is not None and result.params.min_quality is not None
    smooth = result.normals.fit_error < result.params.max_fit_error
    assert not np.any(_far_from_rejected(result.boundary.points, smooth, 10.0))
    assert result.found
    assert result.quality.region_epsilon >= result.params.min_quality
    assert all(smooth[c.index] for c in result.contacts)


def test_under_a_reach_alone_the_search_does_at_least_as_well_as_the_papers_group() -> None:
    """``_search_with`` under a reach and no other constraint of the hand (the paper
    profile's zero spacing): the paper's first group, when it is within reach, is a start
    of the search, so the group found is within reach and reaches at least its epsilon.
    On a 160 px ellipse (330 candidates), the reach the paper group's own span: the
    search's own starts under that reach end 1 % below it. (``_search`` comes here only
    when the best group without the reach is out of it.)"""
    from dataclasses import replace

    from dualgrasp._planner import _search_with

    part = shapes.ellipse().transformed(0.0, 160, (120.0, 120.0))
    res = dg.plan_grasp_from_image(encode(part.render((240, 240))), dg.GraspParams(profile="paper"))
    cands = res.candidates
    paper = dg.search_grasp(cands).group
    assert paper is not None
    rel = res.boundary.points[cands.index] - res.boundary.center_of_mass

    def span(group: tuple[int, int, int, int]) -> float:
        return max(float(np.hypot(*(rel[i] - rel[j]))) for i in group for j in group)

    reach = span(paper)
    params = replace(res.params, select="best", max_span=reach)
    constraints = dg.HandConstraints(rel, 0.0, False, reach)
    outcome, _, _ = _search_with(
        cands, res.boundary, res.normals, params, rel, constraints, 0.0, None
    )
    assert outcome.group is not None
    assert span(outcome.group) <= reach
    epsilon = dg.ferrari_canny_epsilon
    assert epsilon(cands.wrench[list(outcome.group)]) >= epsilon(cands.wrench[list(paper)])


@pytest.mark.parametrize("sigma", [0.12, 0.2])
def test_a_grasps_measured_quality_does_not_depend_on_where_the_part_lies(sigma: float) -> None:
    """``_measure``: the contacts' closure probability, region epsilon and epsilon are the
    part's, not its place in the picture: the same boundary moved by (1024, 512) px gives
    the same figures. Points and centre of mass on a 1/8 px grid, so that the move and
    every position relative to the centre of mass are exact (the draws of the normals are
    seeded from those positions' bytes); normals uncertain by ``sigma`` rad, so that the
    probability is neither 0 nor 1 (a reference point other than the centre of mass moves
    the draws and changes it)."""
    from dataclasses import replace

    from dualgrasp._planner import _measure

    res = dg.plan_grasp_from_image(encode(part_image(300)))
    assert res.found and res.params.contact_tolerance is not None
    points = np.round(res.boundary.points * 8) / 8
    com = np.round(np.asarray(res.boundary.center_of_mass) * 8) / 8
    here = replace(res.boundary, points=points, center_of_mass=com)
    move = np.array([1024.0, 512.0])
    there = replace(res.boundary, points=points + move, center_of_mass=com + move)
    position = {int(i): k for k, i in enumerate(res.candidates.index)}
    a, b, c, d = sorted(position[contact.index] for contact in res.contacts)
    tilt = np.full(len(points), sigma)
    tolerance = res.params.contact_tolerance
    at_here = _measure((a, b, c, d), res.candidates, here, res.normals, tilt, tolerance)
    at_there = _measure((a, b, c, d), res.candidates, there, res.normals, tilt, tolerance)
    assert 0.0 < at_here.closure_probability < 1.0
    assert at_there == at_here


def test_a_best_grasp_exactly_at_a_floor_of_0_leaves_min_region_alone_to_blame() -> None:
    """The floor is inclusive for the no-grasp reason as for the answer: on the square,
    16 px regions put the best group's region epsilon at exactly 0 (its worst placement
    loses closure), which a floor of 0 (the paper profile's) accepts; with min_region
    refusing every group the reason says that without min_region that grasp holds, and
    never that 0 is below a floor of 0."""
    params = dg.GraspParams(
        profile="paper", select="best", contact_tolerance=16.0, min_region=10000.0
    )
    result = dg.plan_grasp_from_image(encode(square_image()), params)
    assert not result.found and result.reason_code == "regions_too_small"
    assert result.reason is not None
    assert "without min_region the best grasp reaches region epsilon 0)" in result.reason
    assert "below the quality floor" not in result.reason


def test_a_grasp_differs_from_another_by_a_contact_none_of_the_others_reaches() -> None:
    """``_differs(here, there)`` asks whether a finger of ``here`` lies beyond the
    tolerance of every finger of ``there``, and is not symmetric: a grasp with one finger
    9 px from all of another's differs from it, while that other one, whose fourth finger
    is 1 px from one of the first's, does not differ from the first at 2 px."""
    from dualgrasp._planner import _differs

    here = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [30.0, 0.0]])
    there = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [21.0, 0.0]])
    assert _differs(here, there, 2.0)
    assert not _differs(there, here, 2.0)
    assert not _differs(here, there, 9.0)


def test_a_grasp_whose_epsilon_is_exactly_the_margin_is_accepted() -> None:
    """``margin`` is inclusive ("at least ``margin``"): asked for the epsilon of the grasp
    found without a margin, the planner still finds a grasp, of at least that epsilon."""
    data = encode(part_image(200))
    free = dg.plan_grasp_from_image(data)
    assert free.found
    at_margin = dg.plan_grasp_from_image(data, dg.GraspParams(margin=free.quality.epsilon))
    assert at_margin.found
    assert at_margin.quality.epsilon >= free.quality.epsilon


def test_a_boundary_given_as_points_is_held_to_the_point_limit() -> None:
    """``max_boundary_points`` counts the points given: eight points pass a limit of
    eight and are refused, counted, under a limit of seven."""
    rectangle = [(0, 0), (40, 0), (80, 0), (80, 30), (80, 60), (40, 60), (0, 60), (0, 30)]
    dg.plan_grasp_from_boundary(rectangle, max_boundary_points=8)
    with pytest.raises(dg.TooManyBoundaryPointsError, match=r"^8 boundary points; the limit is 7$"):
        dg.plan_grasp_from_boundary(rectangle, max_boundary_points=7)


def test_alternatives_the_free_search_runs_short_of_come_from_the_constrained_one() -> None:
    """On the square, few of the optima of the search without the hand's constraints keep
    the fingers 10 px apart: asked for four next best grasps, the search under the
    constraints supplies the rest, four grasps in all, every two contacts of each at
    least ``min_contact_distance`` apart."""
    result = dg.plan_grasp_from_image(encode(square_image()), dg.GraspParams(alternatives=4))
    assert result.found and len(result.alternatives) == 4
    spacing = result.params.min_contact_distance
    assert spacing is not None
    for alt in result.alternatives:
        points = np.array([c.point for c in alt.contacts])
        gaps = np.hypot(*(points[:, None] - points[None]).T)
        assert gaps[~np.eye(4, dtype=bool)].min() >= spacing


@pytest.mark.parametrize("picture", ["example", "part_image"])
def test_a_reach_the_grasp_without_it_meets_changes_nothing(picture: str) -> None:
    """A reach at least the grasp's own span, however long: the same grasp, contact for
    contact, as without one. The search under a reach starts from other seeds: before
    the planner tried the search without the reach first, examples/part.png got another
    group (epsilon 0.35125 against 0.35163) for any reach of 400 px or more."""
    from pathlib import Path

    if picture == "example":
        data = (Path(__file__).parent.parent / "examples" / "part.png").read_bytes()
    else:
        data = encode(part_image())
    free = dg.plan_grasp_from_image(data, dg.GraspParams())
    assert free.found
    points = np.array([c.point for c in free.contacts])
    spread = float(np.linalg.norm(points[:, None] - points[None], axis=-1).max())
    for reach in (spread + 1e-6, 1.2 * spread, 2.0 * spread, 1e5):
        out = dg.plan_grasp_from_image(data, dg.GraspParams(max_span=reach))
        assert [c.index for c in out.contacts] == [c.index for c in free.contacts], reach
        assert out.quality == free.quality
