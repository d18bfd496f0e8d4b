"""The cell's constraints over HTTP: keep_out in the query (JSON or repeated
x,y,w,h) or the JSON body, max_span, min_region; the answers are the library's."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

import dualgrasp
from service.models import GraspResponse
from tests.service_support import ellipse_boundary, encode, part_image
from tests.test_service_api import assert_problem, library_doc, without_timings

pytest_plugins = ["tests.service_fixtures"]
pytestmark = pytest.mark.anyio

PART_PNG = encode(part_image(200))
ZONES = [[20.0, 20.0, 40.0, 30.0], [[120.0, 150.0], [180.0, 150.0], [150.0, 190.0]]]


async def _grasp(client: httpx.AsyncClient, params: Any, **kw: Any) -> httpx.Response:
    return await client.post("/v1/grasp", params=params, **kw)


async def test_keep_out_json_and_repeated_forms_match_the_library(
    service_client: httpx.AsyncClient,
) -> None:
    expected = library_doc(
        "image", PART_PNG, {"keep_out": ZONES, "max_span": 150.0, "contact_regions": True}
    )
    assert expected["params"]["keep_out"] == ZONES
    as_json = await _grasp(
        service_client,
        {"keep_out": json.dumps(ZONES), "max_span": "150", "contact_regions": "true"},
        content=PART_PNG,
        headers={"content-type": "image/png"},
    )
    assert as_json.status_code == 200, as_json.text
    GraspResponse.model_validate(as_json.json())
    assert without_timings(as_json.json()) == expected
    repeated = await _grasp(
        service_client,
        [
            ("keep_out", "20,20,40,30"),
            ("keep_out", json.dumps(ZONES[1])),
            ("max_span", "150"),
            ("contact_regions", "true"),
        ],
        content=PART_PNG,
        headers={"content-type": "image/png"},
    )
    assert without_timings(repeated.json()) == expected
    for c in expected["contacts"]:
        assert set(c["region"]) >= {"start", "end", "length"}


async def test_keep_out_in_the_json_body(service_client: httpx.AsyncClient) -> None:
    pts = ellipse_boundary()
    zones = [[170.0, 120.0, 60.0, 160.0]]
    expected = library_doc("boundary", pts, {"keep_out": zones, "min_region": 2.0})
    r = await _grasp(service_client, {"min_region": "2"}, json={"boundary": pts, "keep_out": zones})
    assert r.status_code == 200, r.text
    GraspResponse.model_validate(r.json())
    assert without_timings(r.json()) == expected
    both = await _grasp(
        service_client, {"keep_out": "0,0,1,1"}, json={"boundary": pts, "keep_out": zones}
    )
    assert_problem(both, 422, "invalid_parameter")


@pytest.mark.parametrize(
    ("value", "named"),
    [
        (json.dumps([[0, 0, 5, 5], [[0, 0], [10, 10], [10, 0], [0, 10]]]), "keep_out[1]"),
        ("[[0, 0, NaN, 5]]", "keep_out[0]"),
        ("1,2,3", "keep_out[0]"),
        ("500,500,10,10", "keep_out[0]"),
        (json.dumps([[i, 0, 1, 1] for i in range(65)]), "at most 64"),
        ("[" * 5000, "keep_out[0]: not valid JSON"),  # nested past Python's recursion
    ],
)
async def test_bad_zones_are_422_naming_the_zone(
    service_client: httpx.AsyncClient, value: str, named: str
) -> None:
    r = await _grasp(
        service_client, {"keep_out": value}, content=PART_PNG, headers={"content-type": "image/png"}
    )
    body = assert_problem(r, 422, "invalid_parameter")
    assert named in body["detail"]


async def test_beyond_reach_and_keep_out_reasons(service_client: httpx.AsyncClient) -> None:
    r = await _grasp(
        service_client, {"max_span": "5"}, content=PART_PNG, headers={"content-type": "image/png"}
    )
    assert r.status_code == 200
    assert (r.json()["found"], r.json()["reason_code"]) == (False, "beyond_reach")
    r = await _grasp(
        service_client,
        {"keep_out": "0,0,200,200"},
        content=PART_PNG,
        headers={"content-type": "image/png"},
    )
    assert (r.json()["found"], r.json()["reason_code"]) == (False, "keep_out")
    assert "% of the outline" in r.json()["reason"]


async def test_params_reproduce_the_answer(service_client: httpx.AsyncClient) -> None:
    r = await _grasp(
        service_client,
        {"keep_out": json.dumps(ZONES), "max_span": "150", "contact_regions": "true"},
        content=PART_PNG,
        headers={"content-type": "image/png"},
    )
    doc = r.json()
    params = dualgrasp.result_from_dict(doc).params
    again = dualgrasp.plan_grasp_from_image(PART_PNG, params)
    assert dualgrasp.result_to_dict(again)["contacts"] == doc["contacts"]
