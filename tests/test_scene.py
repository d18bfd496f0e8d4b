"""Pictures as a cell camera takes them: several parts, parts cut by the frame, a work
area, masks from elsewhere, uneven light (issue 8), through the library.

Truth comes from the generated pictures (:mod:`tests.scenes`): every part's outline and
bounding box are known, so the answers are checked against geometry, not against the
planner's own output. Every grasp returned is checked for force closure independently
(:func:`tests.reference.exact_force_closure`).
"""

from __future__ import annotations

import dataclasses
import json
from functools import cache
from pathlib import Path

import cv2
import numpy as np
import pytest

import dualgrasp
from dualgrasp import GraspParams, GraspResult, plan_grasp_from_image
from dualgrasp._image import _otsu
from dualgrasp._scene import FRAME_MARGIN, find_parts, frame_points
from tests import shapes
from tests.reference import exact_force_closure
from tests.scenes import (
    TRAY_SIZE,
    Placed,
    distance_to_outline,
    encode_png,
    half_out,
    photo,
    render,
    tray,
)

EDGES = ("left", "right", "top", "bottom")
PROFILES = ("robust", "paper")


@cache
def tray_png() -> bytes:
    img, _, _ = tray()
    return encode_png(img)


@cache
def tray_all() -> GraspResult:
    return plan_grasp_from_image(tray_png(), GraspParams(objects="all"))


def holds(result: GraspResult) -> bool:
    """Independent force-closure check of the four contacts returned."""
    c = np.array(result.center_of_mass)
    rho = result.quality.torque_scale
    w = []
    for contact in result.contacts:
        p = np.array(contact.point) - c
        n = np.array(contact.normal)
        w.append((n[0], n[1], (p[0] * n[1] - p[1] * n[0]) / rho))
    return exact_force_closure(np.array(w))


def frame_distance(points: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Distance (px) of each point to the picture's frame (it ends 0.5 px past the
    outermost pixel centres)."""
    h, w = size
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return np.asarray(
        np.minimum.reduce([p[:, 0] + 0.5, w - 0.5 - p[:, 0], p[:, 1] + 0.5, h - 0.5 - p[:, 1]])
    )


def matching(parts: tuple[dualgrasp.Part, ...], placed: Placed) -> dualgrasp.Part:
    want = np.array(placed.bbox(TRAY_SIZE))
    best = min(parts, key=lambda p: float(np.abs(np.array(p.bbox) - want).max()))
    assert np.abs(np.array(best.bbox) - want).max() <= 2, (placed.name, best.bbox, want)
    return best


# --------------------------------------------------------------------------- the tray


def test_tray_lists_every_part_with_its_drawn_bbox() -> None:
    _, whole, cut = tray()
    result = tray_all()
    assert len(result.objects) == len(whole) + len(cut)
    assert len(result.object_results) == len(result.objects)
    assert [p.id for p in result.objects] == list(range(len(result.objects)))
    found = {matching(result.objects, placed).id for placed in whole + cut}
    assert len(found) == len(whole) + len(cut)  # one entry per part, none twice
    # ids run top to bottom, then left to right
    keys = [(p.bbox[1], p.bbox[0]) for p in result.objects]
    assert keys == sorted(keys)


def test_tray_all_grasps_every_whole_part_but_the_disc() -> None:
    _, whole, _ = tray()
    result = tray_all()
    for placed in whole:
        part = matching(result.objects, placed)
        r = result.object_results[part.id]
        assert not part.touches_border
        if placed.name == "disc":
            assert not r.found
            assert r.reason_code == "not_significant"
            continue
        assert r.found, (placed.name, r.reason)
        assert r.reason_code is None
        assert holds(r), placed.name
        x, y, w, h = part.bbox
        for c in r.contacts:
            assert x - 0.5 <= c.point[0] <= x + w - 0.5, (placed.name, c.point, part.bbox)
            assert y - 0.5 <= c.point[1] <= y + h - 0.5, (placed.name, c.point, part.bbox)
        # the contacts are on that part's true outline
        d = distance_to_outline(np.array([c.point for c in r.contacts]), placed.shape)
        assert d.max() < 1.0, (placed.name, d)


def test_tray_cut_parts_are_refused_and_name_their_edge() -> None:
    _, _, cut = tray()
    result = tray_all()
    for placed, edge in zip(cut, ("left", "bottom"), strict=True):
        part = matching(result.objects, placed)
        r = result.object_results[part.id]
        assert part.touches_border and part.cut_edges == (edge,)
        assert not r.found and r.reason_code == "part_truncated"
        assert r.reason is not None and edge in r.reason
        assert r.contacts == ()


def test_tray_default_plans_the_largest_part_fully_in_view() -> None:
    _, whole, cut = tray()
    result = plan_grasp_from_image(tray_png())
    biggest_cut = cut[0]  # the part cut by the left edge, bigger than all
    assert result.object is not None
    assert result.object == matching(result.objects, whole[4])  # the big rectangle
    # larger parts exist, but cut ones
    assert matching(result.objects, biggest_cut).area > result.object.area
    assert result.found and holds(result)
    assert result.object_results == ()
    assert len(result.objects) == len(whole) + len(cut)
    # the top level is what objects=all says of the same part
    same = tray_all().object_results[result.object.id]
    assert [c.point for c in result.contacts] == [c.point for c in same.contacts]


def test_only_cut_parts_plans_the_largest_cut_one_and_refuses_it() -> None:
    parts = [half_out(shapes.rectangle(), "left"), half_out(shapes.disc(), "right")]
    img = render(parts, (400, 400))
    result = plan_grasp_from_image(encode_png(img))
    assert result.object is not None and result.object.touches_border
    assert result.object.area == max(p.area for p in result.objects)
    assert not result.found and result.reason_code == "part_truncated"


def test_max_objects_truncates_the_list() -> None:
    result = plan_grasp_from_image(tray_png(), GraspParams(objects="all", max_objects=3))
    assert [p.id for p in result.objects] == [0, 1, 2]
    assert len(result.object_results) == 3 and result.objects_truncated
    assert not tray_all().objects_truncated


def test_specks_below_min_area_are_not_parts() -> None:
    img, _, _ = tray()
    specked = img.copy()
    rng = np.random.default_rng(3)
    for x, y in rng.integers(5, 1150, size=(40, 2)):
        specked[y : y + 4, x + 300 : x + 304] = 220  # 16 px specks, in the background
    result = plan_grasp_from_image(encode_png(specked), GraspParams(min_area=100))
    assert len(result.objects) == len(tray_all().objects)
    assert result.params.min_area == 100
    default = plan_grasp_from_image(encode_png(specked))
    assert default.params.min_area == round(0.0005 * 1600 * 1200)
    assert len(default.objects) == len(tray_all().objects)
    many = plan_grasp_from_image(encode_png(specked), GraspParams(min_area=16))
    assert len(many.objects) > len(tray_all().objects)


def test_coins_are_found_and_none_is_grasped() -> None:
    skdata = pytest.importorskip("skimage.data")
    img = skdata.coins()
    result = plan_grasp_from_image(encode_png(img), GraspParams(objects="all"))
    whole = [p for p in result.objects if not p.touches_border]
    # 24 coins lie in the picture; a coin is a few hundred to a few thousand px
    assert len(whole) >= 16
    assert all(500 <= p.area <= 4000 for p in whole)
    assert not any(r.found for r in result.object_results)
    assert not result.found
    # the largest part is a coin, not the dark strip along the top edge
    assert result.object is not None and not result.object.touches_border


# --------------------------------------------------------------------------- the frame


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("edge", EDGES)
@pytest.mark.parametrize(
    "shape",
    [shapes.rectangle(), shapes.ellipse(), shapes.star(), shapes.l_shape()],
    ids=lambda s: s.name,
)
def test_half_out_parts_never_get_a_finger_on_the_frame(
    shape: shapes.Shape, edge: str, profile: str
) -> None:
    size = (400, 400)
    placed = half_out(shape, edge, size)
    data = encode_png(render([placed], size))
    refused = plan_grasp_from_image(data, GraspParams(profile=profile))  # type: ignore[arg-type]
    assert refused.object is not None and refused.object.touches_border
    assert refused.object.cut_edges == (edge,)
    assert not refused.found and refused.reason_code == "part_truncated"

    allowed = plan_grasp_from_image(
        data,
        GraspParams(profile=profile, truncated="allow"),  # type: ignore[arg-type]
    )
    b = allowed.boundary
    assert b.on_frame is not None and b.on_frame.any()
    # no candidate at all near the frame, so no contact either
    cand = b.points[allowed.candidates.index]
    assert len(cand) == 0 or frame_distance(cand, size).min() > 1.0
    if allowed.found:
        pts = np.array([c.point for c in allowed.contacts])
        assert frame_distance(pts, size).min() > 1.0
        assert holds(allowed)
        assert distance_to_outline(pts, placed.shape).max() < 1.0


def test_inverted_plain_rectangle_does_not_grasp_the_frame() -> None:
    img = shapes.rectangle().transformed(0.0, 200.0, (150.0, 120.0)).render((240, 300))
    result = plan_grasp_from_image(encode_png(img), GraspParams(invert=True))
    # the dark class is the background around the rectangle: it is cut by every edge
    assert result.object is not None
    assert result.object.cut_edges == ("left", "top", "right", "bottom")
    assert not result.found and result.reason_code == "part_truncated"
    allowed = plan_grasp_from_image(encode_png(img), GraspParams(invert=True, truncated="allow"))
    for c in allowed.contacts:
        assert frame_distance(np.array(c.point), (240, 300)).min() > 1.0


def test_frame_points_rule() -> None:
    pts = np.array([[-0.5, 10.0], [1.4, 10.0], [1.6, 10.0], [50.0, 98.0], [50.0, 97.4]])
    on = frame_points(pts, (0, 0, 100, 100))
    assert on.tolist() == [True, True, False, True, False]
    assert FRAME_MARGIN == 2.0
    # the work area's edge, not the picture's
    assert frame_points(np.array([[21.0, 50.0]]), (20, 20, 50, 50)).tolist() == [True]


# --------------------------------------------------------------------------- photos


@pytest.mark.parametrize("k", range(10))
def test_photo_under_a_lamp_segments_each_part_on_its_edge(k: int) -> None:
    rng = np.random.default_rng(100 + k)
    size = (480, 640)
    center = (float(rng.uniform(120, 520)), float(rng.uniform(120, 360)))
    pick = [shapes.rectangle(), shapes.l_shape(), shapes.star(), shapes.triangle()][k % 4]
    placed = Placed(pick.name, pick.transformed(float(rng.uniform(0, 90)), 180.0, center))
    # a second part on the other side of the picture, under the other light
    other = Placed(
        "square",
        shapes.square().transformed(
            10.0, 90.0, (560.0 if center[0] < 320 else 80.0, 410.0 if center[1] < 240 else 70.0)
        ),
    )
    data = photo([placed, other], size, seed=k)
    result = plan_grasp_from_image(data, GraspParams(objects="all"), at=center)
    assert len(result.objects) == 2
    assert result.found, result.reason
    pts = np.array([c.point for c in result.contacts])
    assert distance_to_outline(pts, placed.shape).max() <= 1.5
    assert holds(result)
    # every part's whole boundary, not only the contacts
    for part_result in result.object_results:
        c = np.array(part_result.center_of_mass)
        truth = min((placed, other), key=lambda p: float(np.hypot(*(p.shape.area_centroid() - c))))
        assert distance_to_outline(part_result.boundary.points, truth.shape).max() <= 1.5
        assert part_result.found and holds(part_result)


def test_photo_global_threshold_merges_background_and_parts() -> None:
    """Why the flattening: one global threshold cannot separate this photo."""
    size = (480, 640)
    placed = Placed("rectangle", shapes.rectangle().transformed(5.0, 160.0, (140.0, 240.0)))
    other = Placed("square", shapes.square().transformed(10.0, 90.0, (540.0, 240.0)))
    data = photo([placed, other], size, seed=1)
    grey = dualgrasp.decode_image(data)
    flat = find_parts(grey)
    assert flat.flattened and len(flat.parts) == 2
    level = _otsu(grey)
    forced = find_parts(grey, threshold=level)  # threshold= forces the global one
    assert not forced.flattened
    # the bright side's background and the square there become one region, cut by the frame
    assert any(p.touches_border for p in forced.parts)
    assert not any(p.touches_border for p in flat.parts)
    square = [p for p in flat.parts if p.bbox[0] > 320]
    assert len(square) == 1 and square[0].bbox not in [p.bbox for p in forced.parts]


def test_evenly_lit_picture_is_segmented_as_before() -> None:
    img = shapes.gear().transformed(0.0, 300.0, (200.0, 200.0)).render((400, 400), True)
    grey = np.asarray(img)
    scene = find_parts(grey)
    assert not scene.flattened
    assert scene.level == _otsu(grey)
    assert np.array_equal(scene.labels != 0, dualgrasp.segment_image(grey))


# --------------------------------------------------------------------------- roi, at, mask


def test_roi_keeps_picture_coordinates_and_cuts_parts() -> None:
    full = tray_all()
    target = full.object_results[4].boundary  # the big rectangle, id 4
    part = full.objects[4]
    x, y, w, h = part.bbox
    roi = (x - 30, y - 30, w + 60, h + 60)
    inside = plan_grasp_from_image(tray_png(), roi=roi)
    assert inside.work_area == roi
    assert [p.bbox for p in inside.objects] == [part.bbox]
    assert inside.object is not None and inside.object.center_of_mass == part.center_of_mass
    assert inside.found
    assert np.allclose(inside.boundary.points, target.points)
    # a work area through the part cuts it
    cut_roi = (x + w // 2, y - 30, w, h + 60)
    cut = plan_grasp_from_image(tray_png(), roi=cut_roi)
    assert cut.object is not None and cut.object.cut_edges == ("left",)
    assert cut.reason_code == "part_truncated"
    allowed = plan_grasp_from_image(tray_png(), GraspParams(truncated="allow"), roi=cut_roi)
    for c in allowed.contacts:
        assert c.point[0] > cut_roi[0] - 0.5 + 1.0


@pytest.mark.parametrize(
    "roi", [(-1, 0, 10, 10), (0, 0, 0, 10), (1500, 0, 200, 10), (0, 0, 1600, 1201), (1, 2, 3)]
)
def test_bad_roi_is_refused(roi: tuple[int, ...]) -> None:
    with pytest.raises(dualgrasp.InvalidParameterError):
        plan_grasp_from_image(tray_png(), roi=roi)


def test_at_picks_the_part_there_or_the_nearest() -> None:
    full = tray_all()
    disc = full.objects[1]
    cx, cy = disc.center_of_mass
    on = plan_grasp_from_image(tray_png(), at=(cx, cy))
    assert on.object == disc and on.reason_code == "not_significant"
    x, _, w, _ = disc.bbox
    near = plan_grasp_from_image(tray_png(), at=(x + w + 12, cy))  # 12 px right of it
    assert near.object == disc
    with pytest.raises(dualgrasp.NoObjectError, match=r"px away"):
        plan_grasp_from_image(tray_png(), at=(x + w + 40, cy))
    with pytest.raises(dualgrasp.InvalidParameterError, match=r"outside the .* picture"):
        plan_grasp_from_image(tray_png(), at=(5000, 5000))  # off the picture: a mistake


def test_mask_replaces_the_segmentation() -> None:
    _, whole, _ = tray()
    # the mask holds one part only: the L, made elsewhere (here: drawn)
    mask = render([whole[3]], TRAY_SIZE, supersample=1)
    result = plan_grasp_from_image(tray_png(), mask=encode_png(mask))
    assert len(result.objects) == 1
    assert result.found and holds(result)
    d = distance_to_outline(np.array([c.point for c in result.contacts]), whole[3].shape)
    assert d.max() < 1.5
    # a mask alone is planned as the picture
    alone = plan_grasp_from_image(encode_png(mask), mask=encode_png(mask))
    assert alone.object == result.object and alone.found
    with pytest.raises(dualgrasp.DualGraspError) as err:
        plan_grasp_from_image(tray_png(), mask=encode_png(mask[:-1]))
    assert err.value.code == "invalid_input"
    with pytest.raises(dualgrasp.NoObjectError):
        plan_grasp_from_image(tray_png(), mask=encode_png(np.zeros_like(mask)))


def test_alpha_cut_out_still_works_and_a_clear_one_is_refused() -> None:
    img = shapes.l_shape().transformed(0.0, 200.0, (160.0, 160.0)).render((320, 320))
    rgba = np.zeros((320, 320, 4), np.uint8)
    rgba[..., :3] = 120  # the same grey everywhere: only alpha tells the part
    rgba[..., 3] = img
    result = plan_grasp_from_image(encode_png(rgba))
    assert result.found and len(result.objects) == 1 and holds(result)
    rgba[..., 3] = 0
    with pytest.raises(dualgrasp.NoObjectError):
        plan_grasp_from_image(encode_png(rgba))


def test_same_picture_same_answer() -> None:
    a = plan_grasp_from_image(tray_png(), GraspParams(objects="all"))
    b = tray_all()
    ra = dualgrasp.result_to_dict(a)
    rb = dualgrasp.result_to_dict(b)
    ra.pop("timings_ms")
    rb.pop("timings_ms")
    assert ra == rb


def test_overlay_of_all_parts_is_deterministic() -> None:
    r = plan_grasp_from_image(tray_png(), GraspParams(objects="all"), keep_image=True)
    assert len(r.outlines) == len(r.objects)
    png = dualgrasp.render_overlay(r)
    assert png == dualgrasp.render_overlay(r)
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    # the cut stretches are drawn in their own colour (purple, BGR 160, 0, 200)
    purple = np.all(np.abs(img.astype(int) - (160, 0, 200)) < 30, axis=2)
    assert int(purple.sum()) > 200
    roi = plan_grasp_from_image(tray_png(), keep_image=True, roi=(400, 50, 800, 600))
    img = cv2.imdecode(np.frombuffer(dualgrasp.render_overlay(roi), np.uint8), cv2.IMREAD_COLOR)
    green = np.all(np.abs(img.astype(int) - (40, 140, 0)) < 30, axis=2)
    assert int(green.sum()) > 200


# --------------------------------------------------------------------------- CLI


def test_cli_scene_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dualgrasp._cli import main

    picture = tmp_path / "tray.png"
    picture.write_bytes(tray_png())
    assert main([str(picture), "--objects", "all", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["objects"]) == 11 and all("found" in e for e in doc["objects"])
    assert doc["timings_ms"]["all_parts"] >= doc["timings_ms"]["total"]
    full = tray_all()
    x, y, w, h = full.objects[1].bbox
    assert main([str(picture), "--at", str(x + w / 2), str(y + h / 2)]) == 1  # the disc
    out = capsys.readouterr().out
    assert "not_significant" in out and f"part 1 of {len(full.objects)}" in out
    assert main([str(picture), "--roi", "0", "0", "2000", "10"]) == 2
    assert "invalid_parameter" in capsys.readouterr().err
    _, whole, _ = tray()
    mask = tmp_path / "mask.png"
    mask.write_bytes(encode_png(render([whole[3]], TRAY_SIZE, supersample=1)))
    assert main(["--mask", str(mask), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["objects"]) == 1


def test_dual_points_never_makes_a_frame_point_a_candidate() -> None:
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    points = np.column_stack((100 + 60 * np.cos(t), 100 + 30 * np.sin(t)))
    boundary = dualgrasp.boundary_from_points(points)
    normals = dualgrasp.fit_normals(boundary.points, 10)
    every = dualgrasp.dual_points(boundary, normals, max_fit_error=1.0)
    on = boundary.points[:, 0] < 70  # the left end, as if the frame cut it there
    marked = dataclasses.replace(boundary, on_frame=on)
    some = dualgrasp.dual_points(marked, normals, max_fit_error=1.0)
    assert set(some.index.tolist()) == set(every.index.tolist()) - set(np.flatnonzero(on))
    # with a contact region, no candidate within `region` (arc length) of the frame either
    near = dualgrasp.dual_points(marked, normals, max_fit_error=1.0, region=5.0)
    assert set(near.index.tolist()) < set(some.index.tolist())
    with pytest.raises(dualgrasp.InvalidParameterError):
        dualgrasp.dual_points(
            dataclasses.replace(boundary, on_frame=on[:-1]), normals, max_fit_error=1.0
        )


@pytest.mark.parametrize(
    "kw",
    [
        {"objects": "every"},
        {"truncated": "yes"},
        {"min_area": 0},
        {"min_area": 1.5},
        {"min_area": True},
        {"max_objects": 0},
        {"max_objects": 1025},
        {"max_objects": True},
    ],
)
def test_scene_parameters_are_validated(kw: dict[str, object]) -> None:
    with pytest.raises(dualgrasp.InvalidParameterError):
        GraspParams(**kw)  # type: ignore[arg-type]


def test_at_is_validated() -> None:
    for bad in [(1.0,), (float("nan"), 1.0), ("a", "b")]:
        with pytest.raises(dualgrasp.InvalidParameterError):
            plan_grasp_from_image(tray_png(), at=bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("depth", [8, 16])
def test_photo_of_dark_parts_on_a_lit_background(depth: int) -> None:
    size = (480, 640)
    placed = Placed("l_shape", shapes.l_shape().transformed(20.0, 180.0, (200.0, 240.0)))
    other = Placed("square", shapes.square().transformed(10.0, 90.0, (540.0, 240.0)))
    grey = dualgrasp.decode_image(photo([placed, other], size, seed=3))
    dark = 255 - np.asarray(grey, dtype=np.uint16)
    img = (dark * 257).astype(np.uint16) if depth == 16 else dark.astype(np.uint8)
    result = plan_grasp_from_image(encode_png(img), at=(200.0, 240.0))
    assert len(result.objects) == 2 and result.found
    pts = np.array([c.point for c in result.contacts])
    assert distance_to_outline(pts, placed.shape).max() <= 1.5
    assert holds(result)


@pytest.mark.parametrize("seed", range(12))
def test_random_parts_cut_at_corners_never_touch_the_frame(seed: int) -> None:
    """Random star polygons across a corner or an edge, both profiles: no candidate (so
    no contact) within 1 px of the frame, and every grasp returned holds."""
    rng = np.random.default_rng(seed)
    size = (300, 360)
    poly = shapes.random_star_polygon(rng, int(rng.integers(6, 14))) * float(rng.uniform(80, 140))
    corner = np.array([[0.0, 0.0], [359.0, 0.0], [0.0, 299.0], [359.0, 299.0]])[seed % 4]
    inward = np.where(corner == 0.0, 1.0, -1.0)
    # mostly in view: the centre 20-90 px inside the corner along one axis, on the
    # frame's line or beyond along the other
    along = rng.uniform(20, 90, size=2) * inward
    along[seed % 2] = rng.uniform(-30, 10) * inward[seed % 2]
    center = corner + along
    shape = shapes.Shape("random", poly + center)
    data = encode_png(render([Placed("random", shape)], size))
    for profile in PROFILES:
        try:
            r = plan_grasp_from_image(
                data,
                GraspParams(profile=profile, truncated="allow"),  # type: ignore[arg-type]
            )
        except dualgrasp.NoObjectError:
            continue  # the part fell out of the picture
        assert r.object is not None and r.object.touches_border
        cand = r.boundary.points[r.candidates.index]
        assert len(cand) > 0  # straight edges are in view: the check below is not vacuous
        assert frame_distance(cand, size).min() > 1.0
        if r.found:
            assert holds(r)
            pts = np.array([c.point for c in r.contacts])
            assert distance_to_outline(pts, shape).max() < 1.0


# --------------------------------------------------------------------------- camera photos
# Camera-sized JPEGs as a new user's cell takes them: sensor noise (sigma 6 grey levels),
# JPEG quality 70, a lamp to one side, one L-shaped part, sometimes tiny in the picture.


def camera_photo(
    size: tuple[int, int],
    part_px: int | None,
    *,
    lamp: float,
    seed: int,
    noise: float = 6.0,
    dark: bool = False,
    where: tuple[float, float] = (0.6, 0.6),
    falloff: bool = False,
) -> tuple[bytes, tuple[int, int, int, int], shapes.Shape | None]:
    """An L of ``part_px`` px (grey 200, or 60 with ``dark``) on a background of 70 (or
    180) lit by a lamp: ``lamp`` grey levels more from left to right and a little more at
    top and bottom; its corner at ``where`` (shares of the width and height). Returns
    the JPEG, the L's bounding box in its drawn pixels and its outline (``None`` without
    a part). ``falloff``: a real lamp's inverse-square fall-off (as
    :func:`tests.scenes.photo`), which no polynomial of degree 2 follows."""
    h, w = size
    cover = np.zeros(size, np.uint8)
    outline: shapes.Shape | None = None
    if part_px is not None:
        x0, y0, ph = int(where[0] * w), int(where[1] * h), int(0.8 * part_px)
        t = int(0.32 * part_px)
        poly = np.array(
            [[x0, y0], [x0 + t, y0], [x0 + t, y0 + ph - t], [x0 + part_px, y0 + ph - t],
             [x0 + part_px, y0 + ph], [x0, y0 + ph]],
            dtype=np.float64,
        )  # fmt: skip
        cv2.fillPoly(cover, [poly.astype(np.int32)], 255)
        outline = shapes.Shape("l_part", poly)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    base, step = (180.0, -120.0) if dark else (70.0, 130.0)
    if falloff:
        light = 1.0 / (0.35 + ((xx - 1.6 * w) ** 2 + (yy - 0.4 * h) ** 2) / (w * w))
        shade = lamp * (light - light.min()) / (light.max() - light.min())
    else:
        shade = lamp * (xx / w) + 0.5 * lamp * ((yy / h - 0.5) ** 2)
    g = base + shade + (cover / 255.0) * step
    g += np.random.default_rng(seed).normal(0.0, noise, size)
    grey = np.clip(g, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", grey, [cv2.IMWRITE_JPEG_QUALITY, 70])
    assert ok
    box = cv2.boundingRect(cover)
    return bytes(buf.tobytes()), (box[0], box[1], box[2], box[3]), outline


def assert_grasped_on(result: GraspResult, bbox: tuple[int, ...], outline: shapes.Shape) -> None:
    assert result.object is not None
    assert np.abs(np.array(result.object.bbox) - np.array(bbox)).max() <= 2, (
        result.object.bbox,
        bbox,
        result.reason,
    )
    assert not result.object.touches_border
    assert result.found, result.reason
    assert holds(result)
    pts = np.array([c.point for c in result.contacts])
    assert distance_to_outline(pts, outline).max() <= 1.5


CAMERAS = {"5MP": (1944, 2592), "12MP": (3000, 4000)}


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("lamp", [60.0, 100.0])
@pytest.mark.parametrize("camera", CAMERAS)
def test_camera_photo_under_a_lamp_finds_the_part_not_the_lit_background(
    camera: str, lamp: float, seed: int
) -> None:
    """Defect: the first Otsu class was half of the lamp-lit background, the fit on it
    failed for some noise seeds, and the bright half of the background became the part."""
    # where the new user's trial put it: 5 of 6 seeds failed at 5 MP under 100 levels
    where = (0.45, 0.4) if camera == "5MP" else (0.6, 0.6)
    data, bbox, outline = camera_photo(CAMERAS[camera], 600, lamp=lamp, seed=seed, where=where)
    assert outline is not None
    result = plan_grasp_from_image(data)
    assert len(result.objects) == 1
    assert_grasped_on(result, bbox, outline)


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("lamp", [0.0, 60.0])
@pytest.mark.parametrize("camera", CAMERAS)
def test_camera_photo_of_a_small_part_finds_it(camera: str, lamp: float, seed: int) -> None:
    """Defect: a 110 px part is 0.05 % of 12 MP; Otsu split the background's noise (a
    huge fake part), and the default min_area (a share of the picture) was above the
    part's area."""
    data, bbox, outline = camera_photo(CAMERAS[camera], 110, lamp=lamp, seed=seed)
    assert outline is not None
    result = plan_grasp_from_image(data)
    assert len(result.objects) == 1
    assert_grasped_on(result, bbox, outline)
    # At 12 MP Otsu's threshold splits the noise: the part comes from the smoothed picture
    assert find_parts(dualgrasp.decode_image(data)).smoothed == (camera == "12MP")
    # min_area given: the same part, no noise blob
    given = plan_grasp_from_image(data, GraspParams(min_area=500))
    assert given.object == result.object and given.found


def test_camera_photo_of_a_small_dark_part_on_a_bright_table() -> None:
    data, bbox, outline = camera_photo(CAMERAS["5MP"], 110, lamp=60.0, seed=4, dark=True)
    assert outline is not None
    assert_grasped_on(plan_grasp_from_image(data), bbox, outline)


def test_clean_small_part_counts_under_the_default_min_area() -> None:
    data, bbox, outline = camera_photo(CAMERAS["12MP"], 110, lamp=0.0, seed=0, noise=0.0)
    assert outline is not None
    result = plan_grasp_from_image(data)
    assert result.params.min_area == 1024  # capped: 0.05 % of 12 MP would be 6000
    assert_grasped_on(result, bbox, outline)
    scene = find_parts(dualgrasp.decode_image(data))
    assert not scene.smoothed and not scene.flattened  # no noise: Otsu as always
    with pytest.raises(dualgrasp.NoObjectError, match="below min_area=6000"):
        plan_grasp_from_image(data, GraspParams(min_area=6000))


@pytest.mark.parametrize("lamp", [0.0, 100.0])
@pytest.mark.parametrize("camera", CAMERAS)
def test_camera_photo_of_the_empty_table_has_no_part(camera: str, lamp: float) -> None:
    data, _, _ = camera_photo(CAMERAS[camera], None, lamp=lamp, seed=7)
    with pytest.raises(dualgrasp.NoObjectError, match="no part stands out"):
        plan_grasp_from_image(data)


@pytest.mark.parametrize("part_px", [None, 110])
def test_camera_photo_under_a_real_lamp_fall_off(part_px: int | None) -> None:
    """What the polynomial leaves of a real lamp (a few grey levels in the corners) is
    more than the smoothed noise: without the local background it made fake parts along
    the lit edge of an empty table."""
    data, bbox, outline = camera_photo(CAMERAS["12MP"], part_px, lamp=80.0, seed=5, falloff=True)
    if outline is None:
        with pytest.raises(dualgrasp.NoObjectError, match="no part stands out"):
            plan_grasp_from_image(data)
        return
    result = plan_grasp_from_image(data)
    assert len(result.objects) == 1
    assert_grasped_on(result, bbox, outline)


# --------------------------------------------------------------------------- a belt with rails
# A part on a conveyor belt whose side rails (fixtures) run along the top and bottom of the
# picture: the rails hold most of the border, so "the border's class is the background"
# took the belt for the part (cut by the left and right edges) and planned nothing.

BELT_SIZE = (540, 960)


def belt(
    rail: int,
    *,
    dark_part: bool,
    center: tuple[float, float] = (480.0, 270.0),
    seed: int = 0,
    shape: shapes.Shape | None = None,
) -> tuple[bytes, Placed]:
    """An L (or ``shape``) of 200 px on a belt (grey 200, or 40 with ``dark_part=False``),
    rails of ``rail`` px along the top and bottom (35, or 205) and the part (40, or 200):
    blurred by 1 px, sensor noise of 3 grey levels. Returns the PNG and the part as drawn."""
    shape = shapes.l_shape() if shape is None else shape
    placed = Placed(shape.name, shape.transformed(0.0, 200.0, center))
    cover = render([placed], BELT_SIZE).astype(np.float64) / 255.0
    belt_level, rail_level, part_level = (200.0, 35.0, 40.0) if dark_part else (40.0, 205.0, 200.0)
    g = np.full(BELT_SIZE, belt_level)
    if rail:
        g[:rail] = rail_level
        g[-rail:] = rail_level
    g = g * (1.0 - cover) + part_level * cover
    g = cv2.GaussianBlur(g, (0, 0), 1.0) + np.random.default_rng(seed).normal(0.0, 3.0, BELT_SIZE)
    return encode_png(np.clip(np.rint(g), 0, 255).astype(np.uint8)), placed


@pytest.mark.parametrize("shape", [shapes.l_shape(), shapes.holed_polygon()], ids=["L", "bore"])
@pytest.mark.parametrize("dark_part", [True, False])
@pytest.mark.parametrize("rail", [0, 30, 75, 125, 160])
def test_part_on_a_belt_between_rails_is_planned(
    rail: int, dark_part: bool, shape: shapes.Shape
) -> None:
    # The plate with a bore was found by a fresh-clone trial: the belt seen through the
    # bore was a part fully in view, which kept the border's (wrong) polarity, and the
    # bore was grasped as a solid part with its normals into the air.
    data, placed = belt(rail, dark_part=dark_part, shape=shape)
    result = plan_grasp_from_image(data)
    part = matching(result.objects, placed)
    assert result.object == part and not part.touches_border
    assert result.found and holds(result), result.reason
    pts = np.array([c.point for c in result.contacts])
    assert distance_to_outline(pts, placed.shape).max() <= 1.5
    # The rails are listed as parts cut by the frame; the belt is background.
    for other in result.objects:
        if other != part:
            assert other.touches_border and other.bbox[2] == BELT_SIZE[1]
            assert other.bbox[3] <= rail + 2


@pytest.mark.parametrize("dark_part", [True, False])
@pytest.mark.parametrize("rail", [30, 125])
def test_part_on_a_belt_cut_by_the_frame_is_still_refused(rail: int, dark_part: bool) -> None:
    data, _ = belt(rail, dark_part=dark_part, center=(30.0, 270.0))  # half off the left
    result = plan_grasp_from_image(data, GraspParams(objects="all"))
    assert not result.found and result.reason_code == "part_truncated"
    assert not any(r.found for r in result.object_results)
    assert all(p.touches_border for p in result.objects)


def test_belt_with_the_polarity_given_is_segmented_as_asked() -> None:
    data, placed = belt(75, dark_part=True)
    asked = plan_grasp_from_image(data, GraspParams(invert=False))  # the bright belt
    assert asked.object is not None and asked.object.cut_edges == ("left", "right")
    assert asked.reason_code == "part_truncated"
    dark = plan_grasp_from_image(data, GraspParams(invert=True))
    assert dark.object == matching(dark.objects, placed) and dark.found


# --------------------------------------------------------------------------- mask values
# A mask saved as JPEG rings around its edges: "non-zero is part" made the ringing part.


# A plate with a slot cut into its top edge.
SLOTTED_OUTLINE = [[350, 150], [575, 150], [575, 225], [625, 225], [625, 150], [850, 150],
                   [850, 450], [350, 450]]  # fmt: skip
SLOTTED = Placed("slotted", shapes.Shape("slotted", np.array(SLOTTED_OUTLINE, dtype=np.float64)))


def slotted_mask() -> np.ndarray:
    return render([SLOTTED], (600, 1200), supersample=1)


def slotted_picture() -> bytes:
    g = np.where(slotted_mask() > 0, 40.0, 200.0)
    g += np.random.default_rng(1).normal(0.0, 5.0, g.shape)
    return encode_png(np.clip(np.rint(g), 0, 255).astype(np.uint8))


def encode_jpeg(img: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return bytes(buf.tobytes())


@pytest.mark.parametrize("quality", [60, 80, 95])
def test_jpeg_mask_is_thresholded_at_half_its_range(quality: int) -> None:
    mask = slotted_mask()
    jpeg = encode_jpeg(mask, quality)
    ringing = dualgrasp.decode_image(jpeg)
    assert np.count_nonzero((ringing > 0) & (ringing < 128)) > 1000  # the defect's premise
    result = plan_grasp_from_image(slotted_picture(), mask=jpeg)
    assert result.object is not None
    assert abs(result.object.area - np.count_nonzero(mask)) <= 0.002 * np.count_nonzero(mask)
    assert result.found and holds(result)
    pts = np.array([c.point for c in result.contacts])
    assert distance_to_outline(pts, SLOTTED.shape).max() <= 1.5


def test_mask_values_zero_one_and_sixteen_bit_mean_the_same_part() -> None:
    mask = slotted_mask()
    image = slotted_picture()
    want = plan_grasp_from_image(image, mask=encode_png(mask))  # 0 / 255
    same = [
        encode_png((mask > 0).astype(np.uint8)),  # 0 / 1
        encode_png((mask > 0).astype(np.uint16) * 65535),  # 16 bit
        encode_png((mask > 0).astype(np.uint16)),  # 0 / 1 in 16 bit
        mask > 0,  # a bool array
        (mask > 0).astype(np.int64),  # 0 / 1 integers
        mask,  # 0 / 255 array
    ]
    for given in same:
        got = plan_grasp_from_image(image, mask=given)
        assert got.object == want.object
        assert [c.point for c in got.contacts] == [c.point for c in want.contacts]


def test_mask_below_half_its_range_holds_no_part() -> None:
    mask = slotted_mask()
    dim = np.where(mask > 0, 100, 0).astype(np.uint8)  # no pixel reaches 128
    with pytest.raises(dualgrasp.NoObjectError, match="128"):
        plan_grasp_from_image(slotted_picture(), mask=encode_png(dim))
    low16 = (mask > 0).astype(np.uint16) * 255  # a 0/255 mask stored in 16 bits
    with pytest.raises(dualgrasp.NoObjectError, match="32768"):
        plan_grasp_from_image(slotted_picture(), mask=encode_png(low16))
    with pytest.raises(dualgrasp.DualGraspError, match="bool, uint8 or uint16") as err:
        plan_grasp_from_image(slotted_picture(), mask=mask.astype(np.float64))
    assert err.value.code == "invalid_input"


# --------------------------------------------------------------------------- true reasons


def test_a_part_of_the_tables_grey_is_found_by_its_colour() -> None:
    """A red L on green of the same grey level: the grey conversion is uniform, the
    colour level (``_scene._departure``) finds the L as the one region that is not the
    table under any light, and it is planned on its own outline."""
    placed = Placed("l", shapes.l_shape().transformed(0.0, 300.0, (400.0, 300.0)))
    cover = render([placed], (600, 800), supersample=1)
    colour = np.zeros((600, 800, 3), np.uint8)
    colour[cover > 0] = (0, 0, 200)  # red (BGR) ...
    colour[cover == 0] = (0, 102, 0)  # ... on green of the same grey level
    assert len(np.unique(dualgrasp.decode_image(encode_png(colour)))) == 1
    result = plan_grasp_from_image(encode_png(colour))
    assert result.found and result.object is not None
    ys, xs = np.nonzero(cover)
    assert result.object.bbox == (
        int(xs.min()),
        int(ys.min()),
        int(xs.max() - xs.min() + 1),
        int(ys.max() - ys.min() + 1),
    )
    assert result.object.area == int(np.count_nonzero(cover))
    # A mask of it, as a picture of one grey had to be given before, finds the same part.
    given = plan_grasp_from_image(encode_png(colour), mask=encode_png(cover))
    assert given.found and given.object is not None and given.object.bbox == result.object.bbox


def test_colour_picture_with_a_uniform_grey_conversion_says_so() -> None:
    """Where the colour level finds no part either, the reason says what the grey
    conversion hid: a 20 px square in a 40 px picture lies within the border band the
    table's colour is read in (16 px), and that colour's tolerance takes it in."""
    colour = np.zeros((40, 40, 3), np.uint8)
    colour[:] = (255, 0, 0)  # grey 0.114 * 255 = 29.07 -> 29
    colour[10:30, 10:30] = (0, 0, 97)  # grey 0.299 * 97 = 29.0 -> 29
    assert len(np.unique(dualgrasp.decode_image(encode_png(colour)))) == 1
    with pytest.raises(dualgrasp.NoObjectError) as err:
        plan_grasp_from_image(encode_png(colour))
    detail = err.value.detail
    assert "grey conversion" in detail and "colour" in detail and "mask" in detail
    # a grey picture that is uniform is still said to be uniform
    with pytest.raises(dualgrasp.NoObjectError, match=r"the image is uniform"):
        plan_grasp_from_image(encode_png(np.full((60, 80), 60, np.uint8)))


def test_a_fully_transparent_picture_says_so() -> None:
    """A picture whose alpha is 0 everywhere composites to its backdrop alone: the reason
    names the alpha channel, not the colour its hidden channels hold."""
    cover = render([Placed("l", shapes.l_shape().transformed(0.0, 300.0, (400.0, 300.0)))],
                   (600, 800), supersample=1)  # fmt: skip
    bgra = np.zeros((600, 800, 4), np.uint8)
    bgra[..., :3] = np.where(cover[..., None] > 0, 230, 30)  # a clear part, hidden
    with pytest.raises(dualgrasp.NoObjectError) as err:
        plan_grasp_from_image(encode_png(bgra))
    assert "alpha channel is 0" in err.value.detail
    assert "colour is not" not in err.value.detail
    # Opaque, the same channels hold a part.
    bgra[..., 3] = 255
    assert plan_grasp_from_image(encode_png(bgra)).found


def test_a_thin_part_below_min_area_says_how_to_keep_it() -> None:
    img = np.full((1080, 1920), 200, np.uint8)
    img[540:546, 900:1051] = 40  # a 151 x 6 px pin: 906 px, below the default 1024
    with pytest.raises(dualgrasp.NoObjectError) as err:
        plan_grasp_from_image(encode_png(img))
    detail = err.value.detail
    assert "906 px" in detail and "min_area=1024" in detail
    assert "lower min_area" in detail
    # The advice is exact: min_area is inclusive, a part of exactly min_area px is kept.
    scene = find_parts(img, min_area=906)
    assert [p.area for p in scene.parts] == [906]
    with pytest.raises(dualgrasp.NoObjectError, match="min_area=907"):
        find_parts(img, min_area=907)


def test_at_outside_the_work_area_says_so() -> None:
    full = tray_all()
    part = full.objects[4]
    x, y, w, h = part.bbox
    roi = (x - 30, y - 30, w + 60, h + 60)
    with pytest.raises(dualgrasp.InvalidParameterError, match="outside the work area"):
        plan_grasp_from_image(tray_png(), roi=roi, at=(x + w + 200, y))
    # inside it, as before
    inside = plan_grasp_from_image(tray_png(), roi=roi, at=part.center_of_mass).object
    assert inside is not None and inside.bbox == part.bbox


@pytest.mark.parametrize("level", [60, 128, 200])
@pytest.mark.parametrize("noise", [1.0, 2.0])
@pytest.mark.parametrize("quality", [None, 95, 85, 70])
def test_an_empty_table_is_no_object(level: int, noise: float, quality: int | None) -> None:
    # Found by a fresh-clone trial: a camera's picture of an empty belt (one grey level,
    # a grey level of noise, as JPEG) came back found: true, four contacts on JPEG blocks
    # (the MAD of integer levels collapses, and Otsu's split of the noise passed).
    rng = np.random.default_rng(level + int(10 * noise))
    grey = np.clip(level + rng.normal(0.0, noise, (1080, 1920)), 0, 255).astype(np.uint8)
    args = [] if quality is None else [cv2.IMWRITE_JPEG_QUALITY, quality]
    ok, buf = cv2.imencode(".png" if quality is None else ".jpg", grey, args)
    assert ok
    with pytest.raises(dualgrasp.NoObjectError):
        plan_grasp_from_image(buf.tobytes(), GraspParams(objects="all", truncated="allow"))


@pytest.mark.parametrize(("noise", "quality"), [(2.0, 60), (3.0, 60), (2.0, 70)])
def test_an_empty_dark_table_at_12_mp_is_no_object(noise: float, quality: int) -> None:
    # Found by a third fresh-clone trial: at grey 20 the JPEG puts the pixels on levels 19
    # and 21 in blocks; the smoothed picture's noise, read from one side of Otsu's split
    # of it, was half the true spread, and dozens of blocks passed for parts.
    rng = np.random.default_rng(0)
    grey = np.clip(np.round(20 + rng.normal(0.0, noise, (3000, 4000))), 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", grey, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    with pytest.raises(dualgrasp.NoObjectError):
        plan_grasp_from_image(buf.tobytes(), GraspParams(objects="all"))


# ----------------------------------------------------- each parameter exposed on its own
# Pictures chosen so that a wrong offset, a wrong comparison or a wrong tie-break gives
# another answer (the whole-pipeline scenes above land on the same one either way).


def _squares(size: tuple[int, int], *boxes: tuple[int, int, int, int]) -> np.ndarray:
    """A light picture with dark filled rectangles ``(x, y, w, h)`` (px, exact areas)."""
    img = np.full(size, 200, np.uint8)
    for x, y, w, h in boxes:
        img[y : y + h, x : x + w] = 40
    return img


def test_a_part_of_exactly_min_area_is_a_part() -> None:
    img = _squares((240, 320), (40, 50, 30, 30), (200, 120, 20, 20))  # 900 and 400 px
    assert [p.area for p in find_parts(img, min_area=900).parts] == [900]
    assert [p.area for p in find_parts(img, min_area=400).parts] == [900, 400]
    assert [p.area for p in find_parts(img, min_area=401).parts] == [900]


def test_the_default_min_area_is_the_work_areas_not_the_pictures() -> None:
    # A 10 x 10 px part (100 px) in a 100 x 80 px work area far from the origin and from
    # the centre of a 640 x 480 px picture: the work area's default (16 px) keeps it, the
    # picture's (154 px) would not.
    from dualgrasp._scene import default_min_area

    roi = (480, 30, 100, 80)
    img = _squares((480, 640), (520, 60, 10, 10))
    assert default_min_area(640 * 480) > 100 > default_min_area(100 * 80)
    scene = find_parts(img, roi=roi)
    assert scene.min_area == default_min_area(100 * 80)
    assert [(p.bbox, p.area) for p in scene.parts] == [((520, 60, 10, 10), 100)]
    assert scene.parts[0].center_of_mass == (524.5, 64.5)
    with pytest.raises(dualgrasp.NoObjectError):
        find_parts(img)  # the whole picture: a speck
    result = plan_grasp_from_image(encode_png(img), roi=roi)
    assert result.object is not None and result.object.bbox == (520, 60, 10, 10)


def test_of_two_parts_of_equal_area_largest_is_the_lower_id() -> None:
    # Equal areas, neither cut: the documented tie-break is the lower id (top to bottom,
    # then left to right), in either placement of the two.
    for boxes in [((40, 40, 60, 60), (200, 120, 60, 60)), ((200, 40, 60, 60), (40, 120, 60, 60))]:
        img = _squares((240, 320), *boxes)
        result = plan_grasp_from_image(encode_png(img))
        assert [p.area for p in result.objects] == [3600, 3600]
        assert result.object is not None and result.object.id == 0
        assert result.object.bbox == boxes[0]


@pytest.mark.parametrize(
    "roi", [(0, 0, 3, 3), (0, 0, 320, 240), (317, 237, 3, 3), (5, 0, 315, 240), (0, 7, 320, 233)]
)
def test_a_work_area_reaching_the_pictures_edges_is_taken(roi: tuple[int, int, int, int]) -> None:
    from dualgrasp._scene import work_area

    assert work_area(roi, (240, 320)) == roi


@pytest.mark.parametrize(
    "roi",
    [(-1, 0, 3, 3), (0, -1, 3, 3), (0, 0, 0, 5), (0, 0, 5, 0), (318, 0, 3, 3), (0, 238, 3, 3),
     (0, 0, 2, 3), (0, 0, 3, 2), (0, 0, 3), (0, 0, 3.0, 3), (0, 0, True, 3)],
)  # fmt: skip
def test_a_work_area_not_inside_the_picture_or_under_3_px_is_refused(roi: tuple[int, ...]) -> None:
    from dualgrasp._scene import work_area

    with pytest.raises(dualgrasp.InvalidParameterError, match="roi"):
        work_area(roi, (240, 320))


def test_a_parts_mask_in_a_work_area_away_from_the_origin_is_its_pixels() -> None:
    from dualgrasp._scene import part_mask

    img = _squares((240, 320), (150, 90, 12, 9), (200, 150, 20, 20))
    scene = find_parts(img, roi=(140, 80, 100, 100))
    masks = [part_mask(scene, p) for p in scene.parts]
    assert [(offset, mask.shape, int(mask.sum())) for mask, offset in masks] == [
        ((150, 90), (9, 12), 108),
        ((200, 150), (20, 20), 400),
    ]
    assert all(mask.all() for mask, _ in masks)
