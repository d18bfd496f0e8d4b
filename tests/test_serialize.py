"""``result_from_dict`` is the inverse of ``result_to_dict``, through real JSON text."""

from __future__ import annotations

import json
from typing import Any

import cv2
import numpy as np
import pytest

import dualgrasp
from dualgrasp import GraspParams, GraspResult, result_from_dict, result_to_dict
from tests.service_support import ellipse_boundary, encode, part_image, square_image


def _results() -> list[tuple[str, GraspResult]]:
    disc = np.zeros((200, 200), np.uint8)
    cv2.circle(disc, (100, 100), 70, 255, -1)
    return [
        ("part, robust", dualgrasp.plan_grasp_from_image(encode(part_image(300)))),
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
    assert rebuilt.contacts == tuple(
        dataclasses_replace_floats(c) for c in result.contacts
    )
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
    )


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
