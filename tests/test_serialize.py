"""``result_from_dict`` is the inverse of ``result_to_dict``, through real JSON text."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import cv2
import numpy as np
import pytest

import dualgrasp
from dualgrasp import GraspParams, GraspResult, result_from_dict, result_to_dict
from tests import plate_scenes
from tests.service_support import ellipse_boundary, encode, part_image, square_image


def calibrated_tray() -> GraspResult:
    """``objects="all"`` on three plates seen by the tilted camera, with its homography."""
    first, *others = plate_scenes.tray_plates()
    png = plate_scenes.render(first, others=tuple(others))
    cal = dualgrasp.Calibration(homography=plate_scenes.picture_to_plane())
    return dualgrasp.plan_grasp_from_image(png, GraspParams(objects="all", calibration=cal))


def _results() -> list[tuple[str, GraspResult]]:
    disc = np.zeros((200, 200), np.uint8)
    cv2.circle(disc, (100, 100), 70, 255, -1)
    return [
        ("part, robust", dualgrasp.plan_grasp_from_image(encode(part_image(300)))),
        (
            "part, regions and alternatives",
            dualgrasp.plan_grasp_from_image(
                encode(part_image(300)), GraspParams(contact_regions=True, alternatives=2)
            ),
        ),
        (
            "square, paper",
            dualgrasp.plan_grasp_from_image(encode(square_image()), GraspParams(profile="paper")),
        ),
        ("disc, no grasp", dualgrasp.plan_grasp_from_image(encode(disc))),
        (
            "ellipse points, floor",
            dualgrasp.plan_grasp_from_boundary(
                ellipse_boundary(), GraspParams(profile="paper", min_quality=0.99)
            ),
        ),
        # A boundary given the other way round (orientation_reversed), planned in mm with
        # a scale alone (the plane's scale is then carried by the calibration).
        ("ellipse points reversed", dualgrasp.plan_grasp_from_boundary(ellipse_boundary()[::-1])),
        (
            "ellipse points reversed, mm_per_px",
            dualgrasp.plan_grasp_from_boundary(
                ellipse_boundary()[::-1],
                GraspParams(calibration=dualgrasp.Calibration(mm_per_px=0.25)),
            ),
        ),
        ("tray, objects=all, homography", calibrated_tray()),
    ]


RESULTS = _results()


def _through_json(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(json.dumps(d))
    return out


@pytest.mark.parametrize("dual_points", [False, True])
@pytest.mark.parametrize(("name", "result"), RESULTS, ids=[n for n, _ in RESULTS])
def test_round_trip_is_exact(name: str, result: GraspResult, dual_points: bool) -> None:
    d = _through_json(result_to_dict(result, include_dual_points=dual_points))
    rebuilt = result_from_dict(d)
    assert result_to_dict(rebuilt, include_dual_points=dual_points) == d
    # The rebuilt result is the library's own type with the same values, not a look-alike.
    assert isinstance(rebuilt, GraspResult)
    assert rebuilt.found == result.found
    assert rebuilt.contacts == tuple(dataclasses_replace_floats(c) for c in result.contacts)
    assert rebuilt.quality == result.quality
    assert rebuilt.search == result.search
    assert rebuilt.params == result.params
    assert rebuilt.reason == result.reason
    assert rebuilt.condition == result.condition


def dataclasses_replace_floats(c: dualgrasp.Contact) -> dualgrasp.Contact:
    """A contact with plain Python numbers (what JSON gives back)."""
    return dualgrasp.Contact(
        index=int(c.index),
        point=(float(c.point[0]), float(c.point[1])),
        normal=(float(c.normal[0]), float(c.normal[1])),
        dual=(float(c.dual[0]), float(c.dual[1])),
        sign=int(c.sign),
        world_point=None if c.world_point is None else _floats(c.world_point),
        world_normal=None if c.world_normal is None else _floats(c.world_normal),
        region=c.region,  # plain Python numbers already
    )


def _floats(pair: tuple[float, float]) -> tuple[float, float]:
    return float(pair[0]), float(pair[1])


def test_candidates_are_rebuilt_from_dual_points() -> None:
    _, result = RESULTS[0]
    d = _through_json(result_to_dict(result, include_dual_points=True))
    cands = result_from_dict(d).candidates
    orig = result.candidates
    assert len(cands) == len(orig) > 4
    np.testing.assert_array_equal(cands.index, orig.index)
    np.testing.assert_array_equal(cands.sign, orig.sign)
    # Normals and torques follow from the dual points: the same up to rounding.
    np.testing.assert_allclose(cands.torque, orig.torque, rtol=1e-9)
    np.testing.assert_allclose(cands.wrench, orig.wrench, rtol=1e-9, atol=1e-12)
    # ... so the four contacts found still form a force closure in the rebuilt wrenches.
    pos = [int(np.flatnonzero(cands.index == c.index)[0]) for c in result.contacts]
    assert dualgrasp.is_force_closure(cands.wrench[pos])


def test_unknown_members_are_ignored_at_every_level() -> None:
    _, result = RESULTS[0]
    d = _through_json(result_to_dict(result))
    newer = json.loads(json.dumps(d))
    newer["objects"][0]["new_measure"] = 1.5
    newer["object"]["new_measure"] = 1.5
    newer["some_new_flag"] = True
    newer["contacts"][0]["world"] = [12.5, 40.25]
    newer["quality"]["new_measure"] = 0.5
    newer["search"]["new_count"] = 3
    newer["params"]["new_parameter"] = "x"
    rebuilt = result_from_dict(newer)
    assert result_to_dict(rebuilt) == d


def test_a_field_of_the_result_given_as_a_plain_value_is_kept() -> None:
    # e.g. ``reason_code``: kept when GraspResult has it, ignored when it does not.
    _, result = RESULTS[2]
    d = _through_json(result_to_dict(result))
    d["reason"] = "changed"
    assert result_from_dict(d).reason == "changed"


@pytest.mark.parametrize("missing", ["found", "contacts", "quality", "search", "params"])
def test_missing_members_are_a_value_error(missing: str) -> None:
    _, result = RESULTS[0]
    d = _through_json(result_to_dict(result))
    del d[missing]
    with pytest.raises(ValueError, match="not a grasp result"):
        result_from_dict(d)


def test_every_part_of_a_calibrated_tray_carries_its_plane() -> None:
    result = RESULTS[-1][1]
    assert len(result.object_results) == 3
    d = _through_json(result_to_dict(result))
    plates = plate_scenes.tray_plates()
    moved = 0.0
    for entry, part in zip(d["objects"], result.object_results, strict=True):
        assert part.plane is not None and entry["found"]
        assert entry["frame"] == "world" and entry["units"] == "mm"
        assert entry["center_of_mass_world"] == list(part.plane.center_of_mass)
        assert entry["planned_center_of_mass"] == list(part.center_of_mass)
        assert all("world" in c for c in entry["contacts"])
        # Independently: the true plate's area centroid, and its picture through the camera.
        world = np.array(entry["center_of_mass_world"])
        true = min((p.centroid() for p in plates), key=lambda c: float(np.hypot(*(c - world))))
        assert np.hypot(*(world - true)) < 0.2
        seen = plate_scenes.apply(plate_scenes.camera_homography(), true[None])[0]
        assert np.hypot(*(np.array(entry["planned_center_of_mass"]) - seen)) < 0.5
        moved = max(moved, float(np.hypot(*np.subtract(entry["center_of_mass"], seen))))
    # The parts' pixel means are not the centres the grasps were planned about.
    assert moved > 2.0
    chosen = d["objects"][d["object"]["id"]]
    assert chosen["planned_center_of_mass"] == d["center_of_mass"]
    assert chosen["center_of_mass_world"] == d["center_of_mass_world"]
    rebuilt = result_from_dict(d)
    for mine, theirs in zip(rebuilt.object_results, result.object_results, strict=True):
        assert mine.plane is not None and theirs.plane is not None
        assert mine.plane.center_of_mass == theirs.plane.center_of_mass
        assert mine.center_of_mass == theirs.center_of_mass
        assert mine.plane.calibration == theirs.plane.calibration


def test_parts_without_a_calibration_say_they_are_in_the_picture() -> None:
    tray = dualgrasp.plan_grasp_from_image(encode(part_image(300)), GraspParams(objects="all"))
    d = result_to_dict(tray)
    for entry, part in zip(d["objects"], tray.object_results, strict=True):
        assert entry["center_of_mass_world"] is None
        assert (entry["frame"], entry["units"]) == ("image", "px")
        assert entry["planned_center_of_mass"] == list(part.center_of_mass)
    assert all(r.plane is None for r in result_from_dict(d).object_results)


# ------------------------------------------------ every field of every result, by value
#: GraspResult fields the JSON does not carry (result_from_dict's docstring): rebuilt as
#: ``None`` / ``()``.
NOT_CARRIED = {"image": None, "work_area": None, "outlines": ()}


def assert_same_by_value(rebuilt: GraspResult, result: GraspResult, *, top: bool) -> set[str]:
    """Every field of ``rebuilt`` against ``result``, as far as the JSON carries it; the
    names of the fields checked."""
    checked = set()
    for name in ("found", "condition", "contacts", "center_of_mass", "quality", "search",
                 "reason", "reason_code", "object", "objects", "exif_orientation",
                 "alternatives"):  # fmt: skip
        assert getattr(rebuilt, name) == getattr(result, name), name
        checked.add(name)
    if top:  # every other part: the top level's params, no timings (not in the JSON)
        assert rebuilt.params == result.params
        assert rebuilt.timings_ms == result.timings_ms
        assert rebuilt.objects_truncated == result.objects_truncated
    checked |= {"params", "timings_ms", "objects_truncated"}
    # The boundary and normals: known at the contacts, NaN elsewhere; the orientation.
    assert len(rebuilt.boundary.points) == result.search.boundary_points
    assert rebuilt.boundary.orientation_reversed == (
        result.boundary.orientation_reversed if top else False
    )
    for c in result.contacts:
        assert tuple(rebuilt.boundary.points[c.index]) == c.point
        assert tuple(rebuilt.normals.normals[c.index]) == c.normal
    checked |= {"boundary", "normals", "candidates"}
    for name, value in NOT_CARRIED.items():
        assert getattr(rebuilt, name) == value, name
        checked.add(name)
    # The plane: its calibration, centre of mass, the contacts' world points, and its
    # scale when the calibration is a scale alone (else not in the JSON: NaN).
    assert (rebuilt.plane is None) == (result.plane is None)
    if result.plane is not None:
        mine, theirs = rebuilt.plane, result.plane
        assert mine is not None
        assert mine.calibration == theirs.calibration == result.params.calibration
        assert mine.center_of_mass == theirs.center_of_mass
        assert mine.exact_scale == theirs.exact_scale
        if theirs.exact_scale:
            assert mine.scale == theirs.scale
        else:
            assert math.isnan(mine.scale)
        if top:
            assert mine.boundary.orientation_reversed == theirs.boundary.orientation_reversed
        for c in result.contacts:
            assert tuple(mine.boundary.points[c.index]) == c.world_point
    checked.add("plane")
    assert len(rebuilt.object_results) == len(result.object_results)
    chosen = None if result.object is None else result.object.id
    for part, mine_r, theirs_r in zip(
        result.objects, rebuilt.object_results, result.object_results, strict=False
    ):
        assert_same_by_value(mine_r, theirs_r, top=part.id == chosen)
    checked.add("object_results")
    return checked


@pytest.mark.parametrize("dual_points", [False, True])
@pytest.mark.parametrize(("name", "result"), RESULTS, ids=[n for n, _ in RESULTS])
def test_every_field_comes_back_by_value(name: str, result: GraspResult, dual_points: bool) -> None:
    d = _through_json(result_to_dict(result, include_dual_points=dual_points))
    rebuilt = result_from_dict(d)
    checked = assert_same_by_value(rebuilt, result, top=True)
    # No field is left out: a field added to GraspResult must be added here.
    assert checked == {f.name for f in dataclasses.fields(GraspResult)}
    if dual_points:
        np.testing.assert_array_equal(rebuilt.candidates.index, result.candidates.index)
        np.testing.assert_array_equal(rebuilt.candidates.sign, result.candidates.sign)
        np.testing.assert_array_equal(rebuilt.candidates.dual, result.candidates.dual)
    else:
        assert len(rebuilt.candidates) == 0


def test_the_kinds_include_a_reversed_boundary_and_a_calibrated_scale() -> None:
    kinds = dict(RESULTS)
    assert kinds["ellipse points reversed"].boundary.orientation_reversed
    scaled = kinds["ellipse points reversed, mm_per_px"]
    assert scaled.plane is not None and scaled.plane.exact_scale and scaled.plane.scale == 0.25
    rebuilt = result_from_dict(_through_json(result_to_dict(scaled)))
    assert rebuilt.boundary.orientation_reversed
    assert rebuilt.plane is not None and rebuilt.plane.scale == 0.25


def test_points_indexed_past_the_declared_boundary_size_are_kept() -> None:
    """The rebuilt boundary holds every point the JSON indexes, whatever its
    ``search.boundary_points`` says (a hand-written or trimmed answer may say 0): the
    last contact and the last dual point keep their place and their coordinates."""
    _, result = RESULTS[0]
    d = _through_json(result_to_dict(result, include_dual_points=True))
    d["search"]["boundary_points"] = 0
    last_dual = max(d["dual_points"], key=lambda p: p["index"])
    back = result_from_dict(d)
    assert len(back.boundary.points) == last_dual["index"] + 1
    np.testing.assert_array_equal(back.boundary.points[last_dual["index"]], last_dual["point"])
    d["dual_points"] = []
    back = result_from_dict(d)
    last = max(result.contacts, key=lambda c: c.index)
    assert len(back.boundary.points) == last.index + 1
    np.testing.assert_array_equal(back.boundary.points[last.index], last.point)


def test_wrenches_are_rebuilt_with_a_torque_scale_below_one() -> None:
    """A part smaller than 1 mm across (torque scale 0.3 mm): the rebuilt wrenches divide
    the torques by that scale, as the planner's do; with a torque scale of 0 (given by a
    caller) they stay finite, divided by 1 as :func:`dualgrasp.torque_scale` falls back."""
    cal = dualgrasp.Calibration(mm_per_px=0.004)
    result = dualgrasp.plan_grasp_from_boundary(ellipse_boundary(), GraspParams(calibration=cal))
    assert 0 < result.quality.torque_scale < 1
    d = _through_json(result_to_dict(result, include_dual_points=True))
    back = result_from_dict(d).candidates
    np.testing.assert_allclose(back.wrench, result.candidates.wrench, rtol=1e-9, atol=1e-12)
    d["quality"]["torque_scale"] = 0.0
    wrench = result_from_dict(d).candidates.wrench
    assert np.isfinite(wrench).all()
    np.testing.assert_allclose(wrench[:, 2], back.torque, rtol=1e-12)
