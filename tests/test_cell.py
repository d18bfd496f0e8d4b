"""The cell's constraints: the hand's reach, keep-out zones, independent
contact regions; each checked against an independent reference (tests/reference.py)."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest

from dualgrasp import (
    GraspParams,
    HandConstraints,
    InvalidParameterError,
    plan_grasp_from_boundary,
    plan_grasp_from_image,
    result_from_dict,
    result_to_dict,
    search_grasp,
)
from dualgrasp._best import best_grasp
from dualgrasp._keepout import allowed_points, normalize_zones, zone_polygon
from dualgrasp._quality import boundary_wrenches
from dualgrasp._regions import independent_regions

from . import shapes
from .reference import appendix_search, exact_force_closure, face_epsilon
from .test_best import shape_candidates


def png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def _ellipse_png(size: int = 300) -> bytes:
    part = shapes.ellipse(1.6).transformed(17.0, size * 0.8, (size / 2, size / 2))
    return png(part.render((size, size), antialias=True))


def _rect_png(size: int = 300) -> bytes:
    part = shapes.rectangle(1.0, 0.6).transformed(8.0, size * 0.7, (size / 2, size / 2))
    return png(part.render((size, size), antialias=True))


def _pairwise(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    return np.linalg.norm(p[:, None] - p[None], axis=-1)[np.triu_indices(len(p), 1)]


# --------------------------------------------------------------------------- reach


@pytest.mark.parametrize("span", [40.0, 60.0, 90.0])
def test_max_span_inside_the_first_search(span: float) -> None:
    """The Appendix with the reach applied to every group it considers, against the
    reference run literally with an independent reach test."""
    c, pts = shape_candidates(shapes.triangle(), 8.0, 90, 30)
    cons = HandConstraints(pts, 0.0, False, span)

    def accept(g: tuple[int, ...]) -> bool:
        return bool(_pairwise(pts[list(g)]).max() <= span)

    group, _, tested = appendix_search(c.wrench, accept)
    out = search_grasp(c, constraints=cons)
    assert (out.group, out.tested) == (group, tested)


def test_max_span_is_searched_not_filtered() -> None:
    """The best search keeps every contact within reach, and finds a grasp where the
    unconstrained best one is out of reach (a filter afterwards would find none)."""
    c, pts = shape_candidates(shapes.ellipse(1.3), 0.0, 120, 80)
    free = best_grasp(c, pts)
    assert free.group is not None
    reach = 0.8 * float(_pairwise(pts[list(free.group)]).max())
    out = best_grasp(c, pts, max_span=reach)
    assert out.group is not None
    assert _pairwise(pts[list(out.group)]).max() <= reach
    assert exact_force_closure(c.wrench[list(out.group)])


def test_max_span_in_the_pipeline_and_beyond_reach() -> None:
    data = _ellipse_png()
    free = plan_grasp_from_image(data, GraspParams(contact_regions=True))
    assert free.found
    spread = float(_pairwise([c.point for c in free.contacts]).max())
    near = plan_grasp_from_image(data, GraspParams(max_span=0.9 * spread))
    assert near.found
    assert _pairwise([c.point for c in near.contacts]).max() <= 0.9 * spread + 1e-9
    far = plan_grasp_from_image(data, GraspParams(max_span=20.0))
    assert not far.found
    assert far.reason_code == "beyond_reach"
    assert "max_span=20" in (far.reason or "")


# --------------------------------------------------------------------------- zones


def test_zone_validation_names_the_zone() -> None:
    with pytest.raises(InvalidParameterError, match=r"keep_out\[1\].*intersects itself"):
        GraspParams(keep_out=((0, 0, 5, 5), ((0, 0), (10, 10), (10, 0), (0, 10))))
    with pytest.raises(InvalidParameterError, match=r"keep_out\[0\]\[2\]"):
        GraspParams(keep_out=((0, 0, float("nan"), 5),))
    with pytest.raises(InvalidParameterError, match="at most 64"):
        GraspParams(keep_out=tuple((i, 0, 1, 1) for i in range(65)))
    with pytest.raises(InvalidParameterError, match=r"keep_out\[0\].*w and h"):
        GraspParams(keep_out=((0, 0, 0, 5),))
    with pytest.raises(InvalidParameterError, match=r"keep_out\[0\].*outside the 300x300"):
        plan_grasp_from_image(_ellipse_png(), GraspParams(keep_out=((400, 0, 10, 10),)))
    with pytest.raises(InvalidParameterError, match="max_span"):
        GraspParams(max_span=0.0)
    with pytest.raises(InvalidParameterError, match="min_region"):
        GraspParams(min_region=-1.0)
    # Lists become tuples of floats: equal parameters, the same hash.
    a = GraspParams(keep_out=[[1, 2, 3, 4], [[0, 0], [4, 0], [0, 4]]])  # type: ignore[list-item]
    b = GraspParams(keep_out=((1.0, 2.0, 3.0, 4.0), ((0.0, 0.0), (4.0, 0.0), (0.0, 4.0))))
    assert a == b


def test_allowed_points_against_opencv() -> None:
    """Inside a zone or within the radius of it, by cv2.pointPolygonTest's distance."""
    rng = np.random.default_rng(21)
    zones = normalize_zones([[10, 20, 30, 15], [[50, 50], [90, 60], [70, 95], [60, 70]]])
    pts = rng.uniform(0, 100, size=(4000, 2))
    radius = 4.0
    got = allowed_points(pts, zones, radius)
    want = np.ones(len(pts), dtype=bool)
    for zone in zones:
        poly = zone_polygon(zone).astype(np.float32).reshape(-1, 1, 2)
        for i, (x, y) in enumerate(pts):
            d = cv2.pointPolygonTest(poly, (float(x), float(y)), True)  # > 0 inside
            if d >= -radius:
                want[i] = False
    # Points within float rounding of the disc's edge may go either way.
    assert np.count_nonzero(got != want) <= 2
    assert np.count_nonzero(~got) > 200


@pytest.mark.parametrize("near", [0, 1, 2])
def test_a_zone_refuses_the_points_near_it_however_few(near: int) -> None:
    """Each zone is measured against the points in its box grown by the radius, however
    few: with ``near`` points inside the zone (the rest far from it) exactly those are
    refused, one alone too."""
    zones = normalize_zones([[10, 10, 20, 20]])
    inside = [(15.0 + 5.0 * k, 20.0) for k in range(near)]
    far = [(80.0, 80.0), (90.0, 5.0)]
    ok = allowed_points(np.array(inside + far, dtype=np.float64).reshape(-1, 2), zones, 2.0)
    assert ok.tolist() == [False] * near + [True] * len(far)


def _disc_clear(point: tuple[float, float], zones: tuple, radius: float) -> bool:
    for zone in zones:
        poly = zone_polygon(zone).astype(np.float32).reshape(-1, 1, 2)
        if cv2.pointPolygonTest(poly, (float(point[0]), float(point[1])), True) >= -radius:
            return False
    return True


def test_keep_out_is_searched_among_allowed_points() -> None:
    data = _rect_png()
    free = plan_grasp_from_image(data, GraspParams(finger_width=6.0))
    assert free.found
    # A zone over each of the free grasp's contacts.
    zones = tuple((c.point[0] - 12, c.point[1] - 12, 24.0, 24.0) for c in free.contacts[:2])
    out = plan_grasp_from_image(
        data, GraspParams(finger_width=6.0, keep_out=zones, contact_regions=True)
    )
    assert out.found
    norm = normalize_zones(zones)
    for c in out.contacts:
        assert _disc_clear(c.point, norm, 3.0)
        assert c.region is not None
        for end in (c.region.start_point, c.region.end_point):
            assert _disc_clear(end, norm, 3.0)
    # The result says what was asked, and reproduces.
    again = plan_grasp_from_image(data, out.params)
    assert result_to_dict(again)["contacts"] == result_to_dict(out)["contacts"]
    doc = result_to_dict(out)
    assert result_from_dict(doc).params == out.params


def test_keep_out_covering_the_part() -> None:
    out = plan_grasp_from_image(
        _rect_png(), GraspParams(keep_out=((0, 0, 300, 150),), contact_regions=True)
    )
    assert not out.found
    assert out.reason_code == "keep_out"
    share = float((out.reason or "").split(" % of the outline")[0].split()[-1])
    assert 30.0 < share < 70.0


def test_keep_out_in_mm_with_a_scale() -> None:
    """With mm_per_px the zones are mm in the plane: the same zones in px, scaled."""
    from dualgrasp import Calibration

    data = _rect_png()
    px = GraspParams(keep_out=((100, 60, 40, 200),), contact_regions=True)
    s = 0.5
    mm = GraspParams(
        keep_out=((50, 30, 20, 100),), calibration=Calibration(mm_per_px=s), contact_regions=True
    )
    a, b = plan_grasp_from_image(data, px), plan_grasp_from_image(data, mm)
    assert a.found and b.found
    assert [c.index for c in a.contacts] == [c.index for c in b.contacts]
    assert b.params.keep_out == mm.keep_out
    for ca, cb in zip(a.contacts, b.contacts, strict=True):
        assert ca.region is not None and cb.region is not None
        assert cb.region.length == pytest.approx(ca.region.length * s, rel=1e-9)


# --------------------------------------------------------------------------- regions


def _regions_of(result):  # type: ignore[no-untyped-def]
    p = result.params
    wrench = boundary_wrenches(result.boundary, result.normals, result.quality.torque_scale)
    eligible = result.normals.fit_error < p.max_fit_error
    contacts = np.array([c.index for c in result.contacts], dtype=np.intp)
    # The same hand as the planner's: fingertips apart, within reach.
    spans = independent_regions(
        wrench,
        result.boundary.points,
        eligible,
        contacts,
        p.min_quality,
        min_distance=max(p.min_contact_distance, p.finger_width),
        max_span=p.max_span,
    )
    return wrench, eligible, spans


def _signs_ok(w: np.ndarray) -> np.ndarray:
    """Force closure of (n, 4, 3) tetrahedra by numpy's determinants (float)."""
    lam = np.stack([np.linalg.det(np.delete(w, i, axis=1)) * (-1) ** i for i in range(4)], 1)
    return np.all(lam > 0, axis=1) | np.all(lam < 0, axis=1)


def _star_png() -> bytes:
    return png(shapes.star().transformed(5, 240, (150, 150)).render((300, 300), True))


@pytest.mark.parametrize(
    "make", [_ellipse_png, _rect_png, _star_png], ids=["ellipse", "rectangle", "star"]
)
def test_regions_hold_for_sampled_tuples_and_are_maximal(make) -> None:  # type: ignore[no-untyped-def]
    result = plan_grasp_from_image(make(), GraspParams(contact_regions=True))
    assert result.found
    wrench, eligible, spans = _regions_of(result)
    assert spans is not None
    floor = max(result.params.min_quality, 1e-12)
    # The result carries the same regions.
    assert [(c.region.start_index, c.region.end_index) for c in result.contacts] == list(
        zip(spans.start, spans.end, strict=True)
    )
    regions = spans.points
    for r, c in zip(regions, result.contacts, strict=True):
        assert c.index in r
    rng = np.random.default_rng(1988)
    # 4000 random tuples, plus the regions' ends: exact force closure and the floor.
    picks = np.column_stack([rng.choice(r, 4000) for r in regions])
    ends = np.array(list(itertools.product(*[(r[0], r[-1]) for r in regions])))
    picks = np.vstack((picks, ends))
    w = wrench[picks]
    assert np.all(face_epsilon(w) >= floor)
    for row in w[:300]:  # exact elimination, slower: a share of them
        assert exact_force_closure(row)
    assert np.all(_signs_ok(w))
    # Maximality: one more point at either end of any region is either not a place a
    # finger may land (a corner, another region, closer to another region than the
    # fingertips' separation) or breaks some tuple.
    m = len(result.boundary.points)
    taken = np.concatenate(regions)
    pts = result.boundary.points
    apart = max(result.params.min_contact_distance, result.params.finger_width)
    for i, r in enumerate(regions):
        for nxt in ((r[0] - 1) % m, (r[-1] + 1) % m):
            if not eligible[nxt] or nxt in taken:
                continue
            others = [regions[j] for j in range(4) if j != i]
            gaps = np.hypot(*(pts[np.concatenate(others)] - pts[nxt]).T)
            if gaps.min() < apart:
                continue
            grid = np.array(list(itertools.product(*others)))
            tuples = np.insert(grid, i, nxt, axis=1)
            tw = wrench[tuples]
            bad = ~_signs_ok(tw) | (face_epsilon(tw) < floor)
            assert bad.any(), f"region {i} could take point {nxt}"


def test_min_region() -> None:
    data = _ellipse_png()
    free = plan_grasp_from_image(data, GraspParams(contact_regions=True))
    shortest = min(c.region.length for c in free.contacts if c.region is not None)
    longest = max(c.region.length for c in free.contacts if c.region is not None)
    # Asked for what the free grasp has: the same grasp.
    same = plan_grasp_from_image(data, GraspParams(min_region=shortest))
    assert [c.index for c in same.contacts] == [c.index for c in free.contacts]
    more = plan_grasp_from_image(data, GraspParams(min_region=shortest + 1.0))
    if more.found:
        lengths = [c.region.length for c in more.contacts if c.region is not None]
        assert len(lengths) == 4 and min(lengths) >= shortest + 1.0
    else:
        assert more.reason_code == "regions_too_small"
    none = plan_grasp_from_image(data, GraspParams(min_region=10 * longest))
    assert not none.found
    assert none.reason_code == "regions_too_small"
    # The grasp that the regions turned down is named, with its quality.
    assert f"region epsilon {free.quality.region_epsilon:.4g}" in (none.reason or "")


def test_min_region_does_not_hide_the_floor() -> None:
    """With ``min_region``, a part whose best grasp is below ``min_quality`` is refused
    for the floor, as without it, not as if no four points were in force closure."""
    data = _ellipse_png()
    floor = GraspParams(min_quality=0.95)
    alone = plan_grasp_from_image(data, floor)
    assert alone.reason_code == "below_quality_floor"
    both = plan_grasp_from_image(data, GraspParams(min_quality=0.95, min_region=5.0))
    assert not both.found
    assert both.reason_code == "below_quality_floor"
    assert both.reason == alone.reason


def test_regions_from_a_boundary_and_the_paper_profile() -> None:
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    pts = np.column_stack((150 + 100 * np.cos(t), 150 + 60 * np.sin(t)))
    for params in (
        GraspParams(contact_regions=True),
        GraspParams(profile="paper", contact_regions=True),
    ):
        out = plan_grasp_from_boundary(pts, params)
        assert out.found
        assert all(c.region is not None and c.region.length >= 0 for c in out.contacts)
        doc = result_to_dict(out)
        assert set(doc["contacts"][0]["region"]) == {
            "start",
            "end",
            "length",
            "start_index",
            "end_index",
            "start_point",
            "end_point",
        }
        assert result_to_dict(result_from_dict(doc)) == doc


def test_overlay_draws_zones_and_regions() -> None:
    """The overlay shades each zone and draws each region: the panel's pixels there
    change against the same answer without them."""
    import dataclasses

    from dualgrasp import render_overlay

    data = _rect_png()
    zone = (10.0, 10.0, 40.0, 40.0)  # off the part: the grasp is the same
    out = plan_grasp_from_image(
        data, GraspParams(keep_out=(zone,), contact_regions=True), keep_image=True
    )
    assert out.found
    plain = dataclasses.replace(
        out,
        params=dataclasses.replace(out.params, keep_out=()),
        contacts=tuple(dataclasses.replace(c, region=None) for c in out.contacts),
    )
    a = cv2.imdecode(np.frombuffer(render_overlay(out), np.uint8), cv2.IMREAD_COLOR)
    b = cv2.imdecode(np.frombuffer(render_overlay(plain), np.uint8), cv2.IMREAD_COLOR)
    # The picture's panel only (the summary below says keep_out, a line longer).
    changed = np.any(a[: 22 + 300, :300] != b[: 22 + 300, :300], axis=2)
    # The picture is drawn 1:1 under a header of 22 px (dualgrasp._overlay.HEADER).
    assert changed[22 + 20 : 22 + 40, 20:40].all()  # inside the zone
    for c in out.contacts:
        assert c.region is not None and c.region.length > 4
        x, y = (round(v) for v in c.region.start_point)
        assert changed[22 + y - 2 : 22 + y + 3, x - 2 : x + 3].any()


@pytest.mark.parametrize("make", [_ellipse_png, _rect_png], ids=["ellipse", "rectangle"])
def test_coarse_checks_change_nothing(make, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    """The coarse subsets only save work: the regions equal those checked against every
    point (regions of 50-100 points, past the coarse checks' threshold)."""
    import dualgrasp._regions as regions_module

    result = plan_grasp_from_image(make(), GraspParams(contact_regions=True))
    _, _, spans = _regions_of(result)
    assert spans is not None and max(len(p) for p in spans.points) > regions_module._COARSE_FROM
    monkeypatch.setattr(regions_module, "_PIECES", ())
    _, _, exact = _regions_of(result)
    assert exact is not None
    assert (exact.start, exact.end) == (spans.start, spans.end)


def test_regions_are_computed_when_asked_for() -> None:
    """Their cost grows with their length: a default plan has none, contact_regions or
    min_region asks for them."""
    data = _ellipse_png()
    plain = plan_grasp_from_image(data)
    asked = plan_grasp_from_image(data, GraspParams(contact_regions=True))
    assert plain.found and asked.found
    assert all(c.region is None for c in plain.contacts)
    assert all(c.region is not None for c in asked.contacts)
    assert [c.index for c in plain.contacts] == [c.index for c in asked.contacts]
    shortest = min(c.region.length for c in asked.contacts if c.region is not None)
    needed = plan_grasp_from_image(data, GraspParams(min_region=shortest))
    assert all(c.region is not None for c in needed.contacts)


def _signed_face_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray, sign: float) -> np.ndarray:
    """The plane through each row's three wrenches: its signed distance from the origin
    (positive on the face's side), by numpy's cross products, independently."""
    normal = np.cross(b - a, c - a)
    det = sign * np.einsum("ij,ij->i", a, np.cross(b, c))
    with np.errstate(invalid="ignore", divide="ignore"):
        return det / np.linalg.norm(normal, axis=1)


def test_the_runs_lower_bound_holds_for_every_moved_triple() -> None:
    """The branch and bound's bound (a plane turning about a line as a point moves): for
    triples of a real part's wrenches and points moved within the radii, never above the
    moved triple's own face distance, nor far below it; with zero radii, that distance
    itself."""
    import dualgrasp._regions as regions_module

    result = plan_grasp_from_image(_ellipse_png(), GraspParams(contact_regions=True))
    wrench, _, spans = _regions_of(result)
    assert spans is not None
    rng = np.random.default_rng(2005)
    k = 4000
    # Triples of the three regions of face 0 (fingers 1, 2, 3), as the search sees them.
    a, b, c = (wrench[rng.choice(spans.points[f], k)] for f in (1, 2, 3))
    sign = float(np.sign(np.linalg.det(wrench[[c_.index for c_ in result.contacts[1:]]])))
    zero = np.zeros(k)
    exact = _signed_face_distance(a, b, c, sign)
    assert np.all(exact > 0)
    got = regions_module._lower_bound(a, b, c, zero, zero, zero, sign)
    np.testing.assert_allclose(got, exact, rtol=1e-12)
    for radius in (0.002, 0.02, 0.1):
        ea, eb, ec = (np.full(k, radius) * rng.uniform(0, 1, k) for _ in range(3))
        low = regions_module._lower_bound(a, b, c, ea, eb, ec, sign)
        assert np.all(low <= exact)
        # And it says something: on these wrenches (about 1 from the origin, triangles
        # about 1 across) it loses at most a few radii (2.2 measured), so that the runs
        # far above the floor are set aside and the work stays near the floor.
        assert np.all(exact - low <= 4 * radius)
        for _ in range(20):  # points anywhere within the radii, the ball's surface too

            def moved(x: np.ndarray, e: np.ndarray) -> np.ndarray:
                u = rng.normal(size=x.shape)
                u /= np.linalg.norm(u, axis=1)[:, None]
                return x + u * (e * rng.uniform(0.5, 1.0, k) ** (1 / 3))[:, None]

            there = _signed_face_distance(moved(a, ea), moved(b, eb), moved(c, ec), sign)
            assert np.all(low <= there + 1e-12)


@pytest.mark.parametrize(
    "make", [_ellipse_png, _rect_png, _star_png], ids=["ellipse", "rectangle", "star"]
)
def test_branch_and_bound_changes_nothing(make, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    """The runs only save work: the regions equal those of every triple evaluated whole,
    and the exact face distances below the threshold equal a brute force's."""
    import dualgrasp._regions as regions_module

    result = plan_grasp_from_image(make(), GraspParams(contact_regions=True))
    monkeypatch.setattr(regions_module, "_DIRECT", 0)  # every face through the runs
    _, _, bounded = _regions_of(result)
    monkeypatch.setattr(regions_module, "_DIRECT", 10**12)  # every face whole
    wrench, _, whole = _regions_of(result)
    assert bounded is not None and whole is not None
    assert (bounded.start, bounded.end) == (whole.start, whole.end)
    # The face distance itself, on the regions grown by 40 points at either end of the
    # first one (some of those points below the floor): exact below the threshold.
    m = len(wrench)
    r = whole.points
    grown = (
        np.concatenate((np.arange(r[0][0] - 40, r[0][0]), np.arange(r[0][-1] + 1, r[0][-1] + 41)))
        % m
    )
    new = wrench[grown]
    sign = float(np.sign(np.linalg.det(wrench[[p[0] for p in r[:3]]])))
    b, c = wrench[r[1]], wrench[r[2]]
    monkeypatch.setattr(regions_module, "_DIRECT", 0)
    floor = result.params.min_quality
    got = regions_module._face_distance(
        regions_module._Chain(new),
        [(regions_module._Chain(b), regions_module._Chain(c), sign)],
        floor,
    )
    bb, cc = np.repeat(b, len(c), axis=0), np.tile(c, (len(b), 1))
    ref = np.array(
        [
            np.min(np.where(d > 0, d, -np.inf))
            for d in (
                _signed_face_distance(np.broadcast_to(x, bb.shape), bb, cc, sign) for x in new
            )
        ]
    )
    below = ref < floor
    assert below.any() and (~below).any()
    np.testing.assert_allclose(got[below], ref[below], rtol=1e-9)
    assert np.all(got[~below] >= floor)


def test_zones_that_are_not_a_list_of_zones_are_refused_by_name() -> None:
    """A string, a number or a mapping is not a list of zones; a polygon's vertex that is
    a number or a string is not a vertex: each a clear InvalidParameterError."""
    for bad in ("0,0,10,10", b"0,0,10,10", 5, 2.5, {"x": 0}):
        with pytest.raises(InvalidParameterError, match="keep_out must be a list of zones"):
            normalize_zones(bad)
    for vertex in (5, "ab"):
        with pytest.raises(InvalidParameterError, match=r"keep_out\[0\]\[2\] must be a vertex"):
            normalize_zones([[[0, 0], [10, 0], vertex]])


def test_a_zone_is_in_the_picture_up_to_its_frame() -> None:
    """The frame runs half a pixel beyond the outermost pixel centres: a zone 0.02 px
    beyond it on any side is refused, one 0.02 px inside it on that side is kept."""
    from dualgrasp._keepout import check_zones_in_picture

    width, height = 300, 200
    shape = (height, width)
    # Per side: a 10 px square just beyond the frame, and the same just inside it.
    beyond = {
        "left": (-10.52, 50, 10, 10),
        "top": (50, -10.52, 10, 10),
        "right": (width - 0.48, 50, 10, 10),
        "bottom": (50, height - 0.48, 10, 10),
    }
    inside = {
        "left": (-10.48, 50, 10, 10),
        "top": (50, -10.48, 10, 10),
        "right": (width - 0.52, 50, 10, 10),
        "bottom": (50, height - 0.52, 10, 10),
    }
    for side, zone in beyond.items():
        with pytest.raises(InvalidParameterError, match=r"keep_out\[0\].*outside the 300x200"):
            check_zones_in_picture((zone,), shape)
        check_zones_in_picture((inside[side],), shape)  # no error


def test_a_polygon_of_no_area_is_refused() -> None:
    """A triangle whose area is below what a float holds (legs of 1e-200 px: no
    self-intersection, no repeated vertex) covers nothing: refused by name."""
    with pytest.raises(InvalidParameterError, match=r"keep_out\[0\]: the polygon has no area"):
        normalize_zones([[[0, 0], [1e-200, 0], [0, 1e-200]]])
    # A thin one that does have an area is kept.
    assert normalize_zones([[[0, 0], [1, 1e-300], [2, 0]]]) == (
        ((0.0, 0.0), (1.0, 1e-300), (2.0, 0.0)),
    )


def test_zones_from_their_text_forms() -> None:
    """The CLI's and the query's forms: 'x,y,w,h', a JSON rectangle, a JSON polygon, a
    JSON list of polygons, of rectangles, of mixed zones; zones counted over all texts."""
    from dualgrasp._keepout import parse_zones

    tri = ((0.0, 0.0), (10.0, 0.0), (0.0, 10.0))
    assert parse_zones([" 1,2,3,4 "]) == ((1.0, 2.0, 3.0, 4.0),)
    assert parse_zones(["[1, 2, 3, 4]"]) == ((1.0, 2.0, 3.0, 4.0),)
    assert parse_zones(["[[0, 0], [10, 0], [0, 10]]"]) == (tri,)
    assert parse_zones(["[[[0, 0], [10, 0], [0, 10]], [[0, 0], [10, 0], [0, 10]]]"]) == (tri, tri)
    assert parse_zones(["[[1, 2, 3, 4], [5, 6, 7, 8]]"]) == (
        (1.0, 2.0, 3.0, 4.0),
        (5.0, 6.0, 7.0, 8.0),
    )
    assert parse_zones(["[[1, 2, 3, 4], [[0, 0], [10, 0], [0, 10]]]"]) == (
        (1.0, 2.0, 3.0, 4.0),
        tri,
    )
    assert parse_zones(["1,2,3,4", "[[0, 0], [10, 0], [0, 10]]"]) == ((1.0, 2.0, 3.0, 4.0), tri)
    with pytest.raises(InvalidParameterError, match=r"keep_out\[1\] must be 'x,y,w,h'"):
        parse_zones(["1,2,3,4", "1,2,3"])
    with pytest.raises(InvalidParameterError, match=r"keep_out\[0\]: not valid JSON"):
        parse_zones(["[1, 2, NaN, 4]"])


def test_scale_zones_multiplies_every_coordinate() -> None:
    """mm to planning units: a rectangle's x, y, w, h and every vertex of a polygon (a
    four-vertex polygon too, which is not a rectangle) times the factor."""
    from dualgrasp._keepout import scale_zones

    zones = ((1.0, 2.0, 3.0, 4.0), ((0.0, 1.0), (4.0, 1.0), (4.0, 5.0), (0.0, 5.0)))
    assert scale_zones(zones, 2.5) == (
        (2.5, 5.0, 7.5, 10.0),
        ((0.0, 2.5), (10.0, 2.5), (10.0, 12.5), (0.0, 12.5)),
    )


@pytest.mark.parametrize("apart", [0.5, 1.0])
def test_regions_keep_the_fingertips_apart_below_a_pixel(apart: float) -> None:
    """The spacing holds between every two regions however small it is: on the rectangle's
    outline shrunk tenfold (its points 0.1-0.15 apart, the regions' nearest points 0.15
    apart with no spacing), no two points of different regions nearer than asked."""
    result = plan_grasp_from_image(_rect_png(), GraspParams(contact_regions=True))
    wrench = boundary_wrenches(result.boundary, result.normals, result.quality.torque_scale)
    pts = np.asarray(result.boundary.points) * 0.1
    contacts = np.array([c.index for c in result.contacts], dtype=np.intp)
    every = np.ones(len(wrench), dtype=bool)  # corners too: the regions meet there

    def nearest(spans) -> float:  # type: ignore[no-untyped-def]
        r = [pts[p] for p in spans.points]
        return min(
            float(np.min(np.hypot(*(r[i][:, None] - r[j][None]).T)))
            for i in range(4)
            for j in range(i + 1, 4)
        )

    free = independent_regions(wrench, pts, every, contacts, 1e-9)
    kept = independent_regions(wrench, pts, every, contacts, 1e-9, min_distance=apart)
    assert free is not None and kept is not None
    assert nearest(free) < apart  # the spacing binds here
    assert nearest(kept) >= apart


# --------------------------------------------------------------------------- the cell


def _ellipse_cell(floor: float, fit_error: np.ndarray | None = None):  # type: ignore[no-untyped-def]
    """A cell (no zones, the paper profile's defaults) on a sampled 120 x 50 px ellipse
    of 200 points; ``fit_error`` replaces the fitted one when given."""
    from dualgrasp import fit_normals
    from dualgrasp._boundary import boundary_from_points
    from dualgrasp._cell import Cell
    from dualgrasp._types import Normals

    t = np.linspace(0.0, 2.0 * np.pi, 200, endpoint=False)
    boundary = boundary_from_points(np.c_[100 + 60 * np.cos(t), 100 + 25 * np.sin(t)])
    normals = fit_normals(boundary.points, 5)
    if fit_error is not None:
        normals = Normals(normals.normals, fit_error)
    params = GraspParams(profile="paper").with_profile_defaults()
    return Cell.of(boundary, normals, params, floor)


def test_regions_follow_the_torque_scale() -> None:
    """The regions a cell remembers are those of the torque scale asked for: asked at
    10 px, then at 60 px, the second answer is a fresh cell's at 60 px (and differs)."""
    index = np.array([10, 60, 110, 160])
    cell = _ellipse_cell(0.05)
    first = cell.regions_of(index, 10.0)
    second = cell.regions_of(index, 60.0)
    fresh = _ellipse_cell(0.05).regions_of(index, 60.0)
    assert first is not None and second is not None and fresh is not None
    assert (second.start, second.end) == (fresh.start, fresh.end)
    assert (first.start, first.end) != (second.start, second.end)


def test_a_point_at_the_fit_error_threshold_is_not_eligible() -> None:
    """``max_fit_error`` is exclusive ("points at or above it are not candidates"): a
    point of exactly that fit error is no contact of a region, one just below it is."""
    limit = GraspParams(profile="paper").with_profile_defaults().max_fit_error
    assert limit is not None
    error = np.zeros(200)
    error[7] = limit
    error[8] = np.nextafter(limit, 0.0)
    cell = _ellipse_cell(0.05, error)
    assert not cell.eligible[7] and cell.eligible[8]


def test_beyond_reach_without_zones_names_no_zone() -> None:
    """Without keep-out zones a grasp beyond the hand's reach is explained by the reach
    alone: no zone is named."""
    far = plan_grasp_from_image(_ellipse_png(), GraspParams(max_span=20.0))
    assert far.reason_code == "beyond_reach"
    assert "keep-out" not in (far.reason or "")


def test_a_refused_closure_is_not_blamed_on_the_regions() -> None:
    """A disc with no quality floor (``min_quality=0``): the search keeps a group, which
    is refused as not significant (the noise explains its closure); with no
    ``min_region`` asked and none rejected, the cell's constraints are not named."""
    part = shapes.disc().transformed(0.0, 80, (70.23, 69.69))
    data = png(part.render((140, 140), antialias=False))
    r = plan_grasp_from_image(data, GraspParams(min_quality=0.0))
    assert not r.found and r.reason_code == "not_significant"


def test_region_ends_are_outline_points() -> None:
    """Each contact region's ``start_point`` and ``end_point`` are the outline's points
    at its ``start_index`` and ``end_index`` (x, y)."""
    r = plan_grasp_from_image(_ellipse_png(), GraspParams(contact_regions=True))
    assert r.found and r.boundary is not None
    for c in r.contacts:
        assert c.region is not None
        pts = r.boundary.points
        assert c.region.start_point == tuple(float(v) for v in pts[c.region.start_index])
        assert c.region.end_point == tuple(float(v) for v in pts[c.region.end_index])


def test_a_grasp_below_the_floor_is_not_blamed_on_the_reach() -> None:
    """An ellipse asked for a quality no grasp of it has (``min_quality=0.9``), with a
    reach far beyond the part: groups are found, none reaches the floor, and the reason
    is the one given without the reach, never ``beyond_reach``."""
    free = plan_grasp_from_image(_ellipse_png(), GraspParams(min_quality=0.9))
    r = plan_grasp_from_image(_ellipse_png(), GraspParams(min_quality=0.9, max_span=1000.0))
    assert not r.found and r.reason_code == free.reason_code
    assert r.reason_code in ("below_quality_floor", "no_force_closure")


def _segment_distance_reference(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from ``p`` to the segment ``ab``: to the line through it (the cross
    product's area over the base) where the foot falls between the ends, else to the
    nearer end (no clipped projection, as the library computes it)."""
    d = b - a
    if np.dot(p - a, d) >= 0 and np.dot(p - b, -d) >= 0 and np.dot(d, d) > 0:
        return float(np.linalg.norm(np.cross(p - a, d)) / np.linalg.norm(d))
    return float(min(np.linalg.norm(p - a), np.linalg.norm(p - b)))


def test_a_subsample_covers_its_chain_by_the_distance_to_its_segments() -> None:
    """A region's coarse subset (about ``pieces + 1`` evenly spaced points, both ends
    kept) comes with the largest distance of any point of the chain from the segment
    between the kept points about it: that distance, to the segment and not to its line
    (a point beyond a kept end is as far as that end), nor to the segment's first end,
    on random-walk chains of short steps (segments shorter than 1, as wrenches' are) and
    of long ones, turning back on themselves."""
    from dualgrasp._regions import _subsample

    rng = np.random.default_rng(22)
    for _ in range(40):
        n = int(rng.integers(3, 40))
        pieces = int(rng.integers(1, 8))
        step = 0.05 if rng.random() < 0.5 else 0.8
        w = np.cumsum(rng.normal(0.0, step, (n, 3)), axis=0)
        keep, gap = _subsample(w, pieces)
        assert keep[0] == 0 and keep[-1] == n - 1 and np.all(np.diff(keep) > 0)
        assert keep.size <= pieces + 2
        want = 0.0
        for lo, hi in itertools.pairwise(keep):
            for i in range(lo, hi + 1):
                want = max(want, _segment_distance_reference(w[i], w[lo], w[hi]))
        assert gap == pytest.approx(want, rel=1e-6, abs=1e-9), (n, pieces)
    # A chain of one or two points is its own subset, covered at distance 0.
    for n in (1, 2):
        keep, gap = _subsample(np.arange(3.0 * n).reshape(n, 3), 4)
        assert keep.tolist() == list(range(n)) and gap == 0.0


@pytest.mark.parametrize("moving", [0, 1, 2], ids=["a", "b", "c"])
@pytest.mark.parametrize("reach", [0.5, 2.0])
def test_the_runs_lower_bound_holds_where_a_plane_turns_the_most(moving: int, reach: float) -> None:
    """The bound's worst case, one point moving: the plane through a line 1 from the
    origin (``x`` from -1 to 1 at ``z = 1``) and a point ``reach`` from that line, tilted
    0.1 off the origin, turns by ``eps / reach`` when the point moves ``eps`` across it,
    so the face distance drops by about ``eps / reach`` (the origin's distance from the
    line, 1, times the turn). The bound of :func:`_lower_bound` with that point's radius
    (each of the three in turn) is below every moved point's distance (its ball's
    surface, densely) and, being that turn to first order, below the lowest one by
    less than a tenth of the drop; with no radius, the distance itself."""
    import dualgrasp._regions as regions_module

    eps = 0.01
    line = [np.array([-1.0, 0.0, 1.0]), np.array([1.0, 0.0, 1.0])]
    point = np.array([0.0, 0.1, 1.0 - reach])
    order = [*line]
    order.insert(moving, point)
    a, b, c = (x[None, :] for x in order)
    sign = float(np.sign(np.einsum("ij,ij->i", a, np.cross(b, c))[0]))
    radii = [np.zeros(1), np.zeros(1), np.zeros(1)]
    exact = float(_signed_face_distance(a, b, c, sign)[0])
    assert exact > 0
    got = regions_module._lower_bound(a, b, c, *radii, sign)
    np.testing.assert_allclose(got, exact, rtol=1e-12)
    radii[moving] = np.full(1, eps)
    low = float(regions_module._lower_bound(a, b, c, *radii, sign)[0])
    # The moved point over its ball's surface: a Fibonacci sphere of 4,000 directions.
    k = np.arange(4000) + 0.5
    z = 1.0 - 2.0 * k / 4000
    phi = np.pi * (1.0 + 5**0.5) * k
    u = np.column_stack((np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z))
    moved = [np.repeat(x, 4000, axis=0) for x in (a, b, c)]
    moved[moving] = moved[moving] + eps * u
    lowest = float(_signed_face_distance(*moved, sign).min())
    assert exact - lowest > 0.5 * eps / reach  # the plane does turn that much
    assert low <= lowest
    assert lowest - low < 0.1 * (exact - lowest), (low, lowest)


def test_the_floor_is_raised_by_one_billionth_before_triples_are_accepted() -> None:
    """A triple's float face distance is accepted at the floor raised by 1e-9 of it (a
    margin over its few units of 2^-53, no more): four contacts whose lowest face is
    1.05e-9 of the floor above it hold (regions about them), at 0.95e-9 they do not
    (None: the contacts themselves do not reach the raised floor)."""
    # Four wrenches about the origin (a tetrahedron, every face at its own distance).
    w = np.array([[1.0, 0.0, -0.3], [-0.5, 0.8, -0.2], [-0.5, -0.8, -0.25], [0.1, 0.0, 1.0]])
    faces = [[j for j in range(4) if j != skip] for skip in range(4)]
    lowest = min(
        abs(np.linalg.det(w[f])) / np.linalg.norm(np.cross(w[f[1]] - w[f[0]], w[f[2]] - w[f[0]]))
        for f in faces
    )
    points = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    eligible = np.ones(4, dtype=bool)
    contacts = np.arange(4, dtype=np.intp)
    held = independent_regions(w, points, eligible, contacts, lowest / (1 + 1.05e-9))
    assert held is not None
    assert held.start == (0, 1, 2, 3) and held.end == (0, 1, 2, 3)
    assert independent_regions(w, points, eligible, contacts, lowest / (1 + 0.95e-9)) is None


def test_runs_set_aside_by_the_pair_bound_are_never_below_the_threshold() -> None:
    """The small faces' pruning (each run of 8 new points against every pair, by the
    plane through the pair and the run's centre, turned by the run's radius): every face
    distance below the threshold is still found, exactly as evaluated without pruning,
    on wrenches of the module's kind (unit normal, torque within 1) in tight runs."""
    import dualgrasp._regions as regions_module

    rng = np.random.default_rng(2212)

    def wrenches(k: int, spread: float) -> np.ndarray:
        angle = rng.uniform(0, 2 * np.pi) + spread * rng.normal(size=k)
        torque = rng.uniform(-1, 1) + spread * rng.normal(size=k)
        return np.column_stack((np.cos(angle), np.sin(angle), torque))

    checked = 0
    for _ in range(40):
        new = np.concatenate([wrenches(8, 0.02) for _ in range(4)])
        b, c = wrenches(300, 1.0), wrenches(300, 1.0)
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        pairs = regions_module._pairs(b, c, sign)
        # The pairs of the face's orientation for every new point (a wrong sign is -inf).
        pairs = pairs.subset(np.all(regions_module._distances(new, pairs) > 0, axis=0))
        if pairs.vv.size == 0:
            continue
        exact = regions_module._distances(new, pairs).min(axis=1)
        at_least = float(np.quantile(exact[np.isfinite(exact)], 0.7))
        out = np.full(new.shape[0], np.inf)
        regions_module._pruned_into(out, new, pairs, at_least)
        below = exact < at_least
        np.testing.assert_allclose(out[below], exact[below], rtol=1e-12)
        assert np.all(out[~below] >= at_least)
        checked += int(below.sum())
    assert checked > 100


def _points_on_a_line(m: int = 60, contacts: tuple[int, ...] = (10, 25, 40, 55)):  # type: ignore[no-untyped-def]
    """Boundary points 1 px apart on a line (exact integer distances), each point's wrench
    that of the tetrahedron's corner of its nearest contact: every triple of three regions
    is then the contacts' own face, so only the hand's constraints stop the regions."""
    corners = np.array([[1.0, 0.0, -0.3], [-0.5, 0.8, -0.2], [-0.5, -0.8, -0.25], [0.1, 0.0, 1.0]])
    at = np.asarray(contacts, dtype=np.intp)
    nearest = np.argmin(np.abs(np.arange(m)[:, None] - at[None, :]), axis=1)
    points = np.column_stack((np.arange(m, dtype=np.float64), np.zeros(m)))
    return corners[nearest], points, np.ones(m, dtype=bool), at


def _region_gaps(points: np.ndarray, spans) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """The nearest and the farthest distance between points of two different regions."""
    r = [points[p] for p in spans.points]
    gaps = [np.hypot(*(r[i][:, None] - r[j][None]).T) for i in range(4) for j in range(i + 1, 4)]
    return float(min(g.min() for g in gaps)), float(max(g.max() for g in gaps))


@pytest.mark.parametrize("spacing", [2.0, 3.0, 4.0, 5.0, 6.0])
def test_regions_take_a_point_exactly_the_finger_spacing_away(spacing: float) -> None:
    """``min_distance`` is inclusive: on points 1 px apart the maximal regions stop where
    the next point would come nearer than the spacing, so two regions end exactly
    ``min_distance`` apart (a region refusing a pair at exactly the spacing ends 1 px
    short)."""
    wrench, points, eligible, contacts = _points_on_a_line()
    spans = independent_regions(wrench, points, eligible, contacts, 0.01, min_distance=spacing)
    assert spans is not None
    nearest, _ = _region_gaps(points, spans)
    assert nearest == spacing


@pytest.mark.parametrize("reach", [50.0, 52.0, 55.0])
def test_regions_take_a_point_exactly_the_hands_reach_away(reach: float) -> None:
    """``max_span`` is inclusive: the outer regions grow outwards until the next point
    would be farther than the reach from the other outer region, so their farthest points
    end exactly ``max_span`` apart (the contacts themselves are 45 px apart)."""
    wrench, points, eligible, contacts = _points_on_a_line()
    spans = independent_regions(wrench, points, eligible, contacts, 0.01, max_span=reach)
    assert spans is not None
    _, farthest = _region_gaps(points, spans)
    assert farthest == reach


def test_zones_and_a_short_reach_together_are_named_as_the_zones_within_the_reach() -> None:
    """Zones over the whole part and a reach too short for any grasp: neither alone
    explains the answer (without the zones the reach still leaves none, without the reach
    the zones do), the part without both has a grasp, so the zones are named, within the
    reach."""
    out = plan_grasp_from_image(
        _ellipse_png(), GraspParams(keep_out=((0, 0, 300, 300),), max_span=20.0)
    )
    assert not out.found
    assert out.reason_code == "keep_out"
    assert "no grasp is left on the rest of it within max_span=20" in (out.reason or "")


def test_a_face_distance_just_below_the_threshold_is_found_by_the_branch_and_bound() -> None:
    """``_face_distance`` is exact below ``at_least``, however close below: runs of equal
    wrenches (radius 0: their bound is their exact distance) whose face lies within the
    bound's slack below ``at_least`` are still cut down to points and their distance
    returned, not set aside as if they reached it. Three chains of 40 points: a product
    above ``_DIRECT``, so the branch and bound runs."""
    import dualgrasp._regions as regions_module

    a, b, c = (
        np.array([1.0, 0.0, -0.25]),
        np.array([-0.5, 0.75, -0.25]),
        np.array([-0.5, -0.75, -0.5]),
    )
    new, bb, cc = (regions_module._Chain(np.tile(x, (40, 1))) for x in (a, b, c))
    assert not regions_module._is_small(40, bb, cc)
    sign = float(np.sign(np.linalg.det(np.array([a, b, c]))))
    exact = float(
        regions_module._distances(a[None], regions_module._pairs(b[None], c[None], sign))[0, 0]
    )
    assert exact > 0
    for below in (0.2e-9, 0.9e-9):
        out = regions_module._face_distance(new, [(bb, cc, sign)], exact + below)
        np.testing.assert_array_equal(out, np.full(40, exact))


def test_the_pair_bound_holds_where_a_runs_plane_turns_the_most() -> None:
    """The small faces' pruning, at its worst case: a run of 8 new points within
    ``eps`` = 0.05 of a centre only 2 ``eps`` from the pair's line (1 from the origin),
    the plane through them 60 degrees off the origin's foot. A point ``eps`` across the
    plane turns it by atan(1/2) about the line, and the face distance drops from 0.5 to
    0.06: the run's bound (its turn at most ``eps / (d - eps)``) must not set it aside
    at a threshold of 0.1, and every distance below it is returned exactly."""
    import dualgrasp._regions as regions_module

    alpha, eps, d = np.radians(60.0), 0.05, 0.1
    b, c = np.array([-1.0, 0.0, 1.0]), np.array([1.0, 0.0, 1.0])
    across = np.array([0.0, -np.sin(alpha), np.cos(alpha)])  # the plane's normal
    away = np.array([0.0, np.cos(alpha), np.sin(alpha)])  # in the plane, from the line
    along = np.array([1.0, 0.0, 0.0])
    centre = np.array([0.0, 0.0, 1.0]) + d * away
    tilted = (across + along) / np.sqrt(2.0)
    directions = [across, -across, along, -along, away, -away, tilted, -tilted]
    run = np.array([centre + eps * u for u in directions])
    pairs = regions_module._pairs(b[None], c[None], 1.0)
    exact = regions_module._distances(run, pairs)[:, 0]
    assert float(regions_module._distances(centre[None], pairs)[0, 0]) == pytest.approx(0.5)
    assert exact.min() < 0.1
    out = np.full(8, np.inf)
    regions_module._pruned_into(out, run, pairs, 0.1)
    below = exact < 0.1
    np.testing.assert_array_equal(out[below], exact[below])
    assert np.all(out[~below] >= 0.1)


@pytest.mark.parametrize("m", [100, 200])
@pytest.mark.parametrize("reach", [None, 1000.0], ids=["no reach", "a reach that does not bind"])
def test_a_region_is_maximal_when_its_backward_batch_wraps_round_to_its_forward_side(
    m: int, reach: float | None
) -> None:
    """A region's two ends clash only over free points: on a short boundary (a line of
    ``m`` points 1 px apart, closed) with contacts 0, 1, 2 and ``m / 2``, and points 3-5
    and ``m - 3`` to ``m - 1`` not eligible, the first three regions cannot grow and the
    fourth must take every free eligible point, 6 to ``m - 4`` (every point's wrench is
    the fourth contact's). Its backward batch of up to 64 points runs through the other
    regions and round to its forward side; the forward end must not stop there, where
    the backward one could never go. The second region, between the first and the third,
    has no free point at either end: both its ends close at once, with a reach to check
    (which holds everywhere here) as without."""
    corners = np.array([[1.0, 0.0, -0.3], [-0.5, 0.8, -0.2], [-0.5, -0.8, -0.25], [0.1, 0.0, 1.0]])
    contacts = np.array([0, 1, 2, m // 2], dtype=np.intp)
    wrench = np.tile(corners[3], (m, 1))
    wrench[:3] = corners[:3]
    points = np.column_stack((np.arange(m, dtype=np.float64), np.zeros(m)))
    eligible = np.ones(m, dtype=bool)
    eligible[3:6] = False
    eligible[m - 3 :] = False
    spans = independent_regions(wrench, points, eligible, contacts, 0.01, max_span=reach)
    assert spans is not None
    assert spans.start == (0, 1, 2, 6)
    assert spans.end == (0, 1, 2, m - 4)
    np.testing.assert_array_equal(spans.points[3], np.arange(6, m - 3))


@pytest.mark.parametrize("radius", [0.1, 0.25])
def test_the_runs_lower_bound_says_something_on_a_wide_triangle(radius: float) -> None:
    """The bound of :func:`_lower_bound` on a triangle as wide as wrenches come (an
    equilateral one of side 2.4 in the plane ``z = 0.8``, each point 2.1 from the line
    of the other two), every point moving by ``radius``: below every moved triple's
    face distance, and losing at most 4 radii, as on the ellipse's triples
    (``test_the_runs_lower_bound_holds_for_every_moved_triple``), so that runs far above
    the floor are still set aside. Each point's distance from its line, less the others'
    moves and turns, stays positive here: a known bound, not ``-inf``."""
    import dualgrasp._regions as regions_module

    corners = [np.radians(t) for t in (90.0, 210.0, 330.0)]
    a, b, c = (np.array([[1.4 * np.cos(t), 1.4 * np.sin(t), 0.8]]) for t in corners)
    sign = float(np.sign(np.einsum("ij,ij->i", a, np.cross(b, c))[0]))
    exact = float(_signed_face_distance(a, b, c, sign)[0])
    assert exact == pytest.approx(0.8)
    e = np.full(1, radius)
    low = float(regions_module._lower_bound(a, b, c, e, e, e, sign)[0])
    rng = np.random.default_rng(2026)
    k = 20000

    def moved(x: np.ndarray) -> np.ndarray:
        u = rng.normal(size=(k, 3))
        u /= np.linalg.norm(u, axis=1)[:, None]
        return x + u * (radius * rng.uniform(0.5, 1.0, k) ** (1 / 3))[:, None]

    lowest = float(_signed_face_distance(moved(a), moved(b), moved(c), sign).min())
    assert np.isfinite(low)
    assert low <= lowest
    assert exact - low <= 4 * radius
