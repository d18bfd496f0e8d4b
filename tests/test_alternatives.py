"""Issue 18: ``alternatives=K``, the next best grasps, through the library, the JSON, the
CLI and the service; each one checked as the grasp is (an independent force-closure
test, the hand's constraints, the floor and the significance)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

import dualgrasp
from dualgrasp import GraspParams, InvalidParameterError, plan_grasp_from_image
from dualgrasp._cli import main
from dualgrasp._serialize import result_from_dict, result_to_dict
from service.models import GraspResponse

from . import shapes
from .reference import exact_force_closure
from .test_robust_profile import render

pytest_plugins = ["tests.service_fixtures"]


def _l_png() -> bytes:
    return render(shapes.l_shape(), 17.37, 240, True)[1]


def _wrenches(result: dualgrasp.GraspResult, contacts: tuple[dualgrasp.Contact, ...]) -> Any:
    idx = [result.candidates.index.tolist().index(c.index) for c in contacts]
    return result.candidates.wrench[idx]


@pytest.mark.parametrize("shape", [shapes.l_shape(), shapes.star(), shapes.rectangle()])
def test_alternatives_are_grasps_that_differ_in_order_of_quality(shape: shapes.Shape) -> None:
    _, data = render(shape, 17.37, 240, True)
    plain = plan_grasp_from_image(data)
    r = plan_grasp_from_image(data, GraspParams(alternatives=4))
    # The grasp itself is the same as without alternatives.
    assert [c.index for c in r.contacts] == [c.index for c in plain.contacts]
    assert r.quality == plain.quality and plain.alternatives == ()
    assert 1 <= len(r.alternatives) <= 4
    p = r.params
    assert p.contact_tolerance is not None and p.min_quality is not None
    assert p.min_contact_distance is not None
    earlier = [np.array([c.point for c in r.contacts])]
    last = r.quality.region_epsilon
    for alt in r.alternatives:
        assert len(alt.contacts) == 4 and alt.condition in ("polygon", "cross")
        assert exact_force_closure(_wrenches(r, alt.contacts))
        assert alt.quality.region_epsilon >= p.min_quality
        assert alt.quality.closure_probability >= 0.95
        assert alt.quality.region_epsilon <= last + 1e-12  # best first
        last = alt.quality.region_epsilon
        pts = np.array([c.point for c in alt.contacts])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)[np.triu_indices(4, 1)]
        assert d.min() >= p.min_contact_distance * (1 - 1e-9)
        for there in earlier:
            gap = np.linalg.norm(pts[:, None] - there[None], axis=-1).min(axis=1)
            assert gap.max() > p.contact_tolerance
        earlier.append(pts)


def test_no_alternatives_by_default_and_bad_counts_refused() -> None:
    r = plan_grasp_from_image(_l_png())
    assert r.alternatives == () and "alternatives" not in result_to_dict(r)
    for bad in (-1, 9, 1.5, True):
        with pytest.raises(InvalidParameterError, match="alternatives"):
            GraspParams(alternatives=bad)  # type: ignore[arg-type]


def test_alternatives_round_trip_the_json_and_map_to_the_plane() -> None:
    r = plan_grasp_from_image(_l_png(), GraspParams(alternatives=2))
    doc = result_to_dict(r)
    assert len(doc["alternatives"]) == len(r.alternatives) > 0
    assert list(doc["alternatives"][0]) == ["condition", "contacts", "quality"]
    assert result_to_dict(result_from_dict(json.loads(json.dumps(doc)))) == doc
    cal = dualgrasp.calibration_from_options(mm_per_px=0.5)
    mm = plan_grasp_from_image(_l_png(), GraspParams(alternatives=2, calibration=cal))
    for alt in mm.alternatives:
        for c in alt.contacts:
            assert c.world_point is not None
            assert c.world_point == pytest.approx((c.point[0] * 0.5, c.point[1] * 0.5))


def test_the_cli_takes_alternatives(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    picture = tmp_path / "l.png"
    picture.write_bytes(_l_png())
    assert main([str(picture), "--alternatives", "2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert 1 <= len(doc["alternatives"]) <= 2 and doc["params"]["alternatives"] == 2


@pytest.mark.anyio
async def test_the_service_takes_alternatives(service_client: httpx.AsyncClient) -> None:
    data = _l_png()
    response = await service_client.post(
        "/v1/grasp", params={"alternatives": "3"}, content=data,
        headers={"content-type": "image/png"},
    )  # fmt: skip
    assert response.status_code == 200, response.text
    doc = response.json()
    GraspResponse.model_validate(doc)
    expected = result_to_dict(plan_grasp_from_image(data, GraspParams(alternatives=3)))
    assert doc["alternatives"] == json.loads(json.dumps(expected["alternatives"]))
    bad = await service_client.post(
        "/v1/grasp", params={"alternatives": "9"}, content=data,
        headers={"content-type": "image/png"},
    )  # fmt: skip
    assert bad.status_code == 422 and bad.json()["code"] == "invalid_parameter"
