"""Issue 8 through HTTP: several parts, cut parts, ``objects``, ``at``, ``roi``, ``mask``,
alpha; each option with an answer and a refusal (a problem+json 4xx, nothing else).

Expected answers are the library's, computed in this process on the same bytes.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any

import httpx
import numpy as np
import pytest

import dualgrasp
from dualgrasp._serialize import result_to_dict
from service.models import GraspResponse, Problem
from tests import shapes
from tests.rails import Belt
from tests.scenes import TRAY_SIZE, encode_png, render, tray

pytest_plugins = ["tests.service_fixtures"]
pytestmark = pytest.mark.anyio


@cache
def tray_png() -> bytes:
    img, _, _ = tray()
    return encode_png(img)


@cache
def l_mask() -> bytes:
    _, whole, _ = tray()
    return encode_png(render([whole[3]], TRAY_SIZE, supersample=1))


def library(data: bytes, params: dict[str, Any] | None = None, **kw: Any) -> dict[str, Any]:
    result = dualgrasp.plan_grasp_from_image(data, dualgrasp.GraspParams(**(params or {})), **kw)
    doc = json.loads(json.dumps(result_to_dict(result)))
    doc.pop("timings_ms")
    return doc


def answer(response: httpx.Response) -> dict[str, Any]:
    assert response.status_code == 200, response.text
    doc = response.json()
    GraspResponse.model_validate(doc)  # strict: no field the schema does not list
    doc.pop("timings_ms")
    return doc


def problem(response: httpx.Response, status: int, code: str) -> dict[str, Any]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    doc = response.json()
    Problem.model_validate(doc)
    assert doc["code"] == code, doc
    return doc


async def post_png(client: httpx.AsyncClient, data: bytes, **params: str) -> httpx.Response:
    return await client.post(
        "/v1/grasp", params=params, content=data, headers={"content-type": "image/png"}
    )


async def test_objects_all_on_the_tray(service_client: httpx.AsyncClient) -> None:
    doc = answer(await post_png(service_client, tray_png(), objects="all"))
    assert doc == library(tray_png(), {"objects": "all"})
    assert len(doc["objects"]) == 11 and not doc["objects_truncated"]
    codes = [e["reason_code"] for e in doc["objects"]]
    assert codes.count("part_truncated") == 2
    assert codes.count("not_significant") == 1  # the disc
    assert codes.count(None) == 8
    # the top level is the planned part's entry
    entry = doc["objects"][doc["object"]["id"]]
    for key in ("found", "condition", "contacts", "quality", "search", "reason", "reason_code"):
        assert entry[key] == doc[key], key
    assert {k: entry[k] for k in doc["object"]} == doc["object"]


async def test_default_answer_lists_parts_without_their_grasps(
    service_client: httpx.AsyncClient,
) -> None:
    doc = answer(await post_png(service_client, tray_png()))
    assert doc == library(tray_png())
    assert doc["found"] and doc["reason_code"] is None
    assert all("found" not in e for e in doc["objects"])
    assert doc["object"]["touches_border"] is False


async def test_objects_refused_when_unknown(service_client: httpx.AsyncClient) -> None:
    problem(await post_png(service_client, tray_png(), objects="some"), 422, "invalid_parameter")
    problem(await post_png(service_client, tray_png(), max_objects="0"), 422, "invalid_parameter")


async def test_at(service_client: httpx.AsyncClient) -> None:
    doc = answer(await post_png(service_client, tray_png(), at="1000,170"))
    assert doc == library(tray_png(), at=(1000, 170))
    assert doc["object"]["id"] == 1 and doc["reason_code"] == "not_significant"  # the disc
    far = problem(await post_png(service_client, tray_png(), at="1000,20"), 422, "no_object")
    assert "px away" in far["detail"]
    problem(await post_png(service_client, tray_png(), at="1000"), 422, "invalid_parameter")
    problem(await post_png(service_client, tray_png(), at="a,b"), 422, "invalid_parameter")


async def test_roi(service_client: httpx.AsyncClient) -> None:
    doc = answer(await post_png(service_client, tray_png(), roi="790,310,420,360"))
    assert doc == library(tray_png(), roi=(790, 310, 420, 360))
    assert len(doc["objects"]) == 1 and doc["found"]
    for bad in ("0,0,1601,10", "-1,0,10,10", "0,0,0,10", "1,2,3", "x,0,1,1", "0,0,9999999999,1"):
        problem(await post_png(service_client, tray_png(), roi=bad), 422, "invalid_parameter")
    # a work area that holds nothing
    problem(await post_png(service_client, tray_png(), roi="0,0,40,40"), 422, "no_object")


async def test_at_and_roi_do_not_apply_to_a_boundary(service_client: httpx.AsyncClient) -> None:
    body = {"boundary": [[0, 0], [20, 0], [40, 0], [40, 20], [40, 40], [20, 40], [0, 40], [0, 20]]}
    r = await service_client.post("/v1/grasp", params={"at": "1,1"}, json=body)
    problem(r, 422, "invalid_parameter")
    ok = answer(await service_client.post("/v1/grasp", json=body))
    assert ok["object"] is None and ok["objects"] == [] and not ok["objects_truncated"]


async def test_mask(service_client: httpx.AsyncClient) -> None:
    files = {"image": ("tray.png", tray_png()), "mask": ("mask.png", l_mask())}
    doc = answer(await service_client.post("/v1/grasp", files=files))
    assert doc == library(tray_png(), mask=l_mask())
    assert len(doc["objects"]) == 1 and doc["found"]
    alone = answer(await service_client.post("/v1/grasp", files={"mask": ("m.png", l_mask())}))
    assert alone == library(l_mask(), mask=l_mask())
    assert alone["object"] == doc["object"]


async def test_mask_refused(service_client: httpx.AsyncClient) -> None:
    small = encode_png(np.zeros((10, 10), np.uint8) + 255)
    files = {"image": ("tray.png", tray_png()), "mask": ("mask.png", small)}
    doc = problem(await service_client.post("/v1/grasp", files=files), 422, "invalid_input")
    assert "mask" in doc["detail"]
    files = {"image": ("tray.png", tray_png()), "mask": ("mask.txt", b"not an image")}
    problem(await service_client.post("/v1/grasp", files=files), 415, "unsupported_image")
    r = await service_client.post(
        "/v1/grasp", files={"image": ("tray.png", tray_png())}, data={"mask": "text"}
    )
    problem(r, 400, "malformed_multipart")
    r = await service_client.post(
        "/v1/grasp",
        files=[("image", ("a.png", tray_png())), ("image", ("b.png", tray_png()))],
    )
    assert r.status_code == 400


async def test_alpha(service_client: httpx.AsyncClient) -> None:
    cover = shapes.l_shape().transformed(0.0, 200.0, (160.0, 160.0)).render((320, 320))
    rgba = np.zeros((320, 320, 4), np.uint8)
    rgba[..., :3] = 120
    rgba[..., 3] = cover
    doc = answer(await post_png(service_client, encode_png(rgba)))
    assert doc["found"] and len(doc["objects"]) == 1
    rgba[..., 3] = 0
    problem(await post_png(service_client, encode_png(rgba)), 422, "no_object")


async def test_overlay_of_all_parts(service_client: httpx.AsyncClient) -> None:
    r = await service_client.post(
        "/v1/grasp/overlay",
        params={"objects": "all", "roi": "0,0,1600,1150"},
        content=tray_png(),
        headers={"content-type": "image/png"},
    )
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    result = dualgrasp.plan_grasp_from_image(
        tray_png(), dualgrasp.GraspParams(objects="all"), keep_image=True, roi=(0, 0, 1600, 1150)
    )
    assert r.content == dualgrasp.render_overlay(result)


async def test_a_belt_between_rails(service_client: httpx.AsyncClient) -> None:
    # The fresh-clone trial's belt pictures (tests/test_scene_rails.py) answer as the
    # library does: the plate touching a dark rail refused as cut (not its bore grasped),
    # the dark plate between light rails grasped, the empty belt no_object.
    touching = Belt(rail=50, rail_level=35, plate_level=45, bore=60.0, gap=0, noise=3.0)
    doc = answer(await post_png(service_client, touching.encoded(), objects="all"))
    assert doc == library(touching.encoded(), {"objects": "all"})
    assert not doc["found"] and doc["reason_code"] == "part_truncated"
    assert doc["object"]["cut_edges"] == ["top"] and len(doc["objects"]) == 1
    light = Belt(rail=130, rail_level=215, belt=155, plate=(150.0, 110.0), plate_level=45)
    doc = answer(await post_png(service_client, light.encoded()))
    assert doc == library(light.encoded())
    assert doc["found"] and not doc["object"]["touches_border"]
    empty = Belt(rail=100, rail_level=215, plate=None, noise=3.0)
    detail = problem(await post_png(service_client, empty.encoded()), 422, "no_object")
    assert "belt" in detail["detail"]


async def test_a_region_that_is_no_part_is_listed_over_http(
    service_client: httpx.AsyncClient,
) -> None:
    """The glare tray (a JPEG): the L cut by the threshold is an entry with its reason
    and ``reason_code`` ``not_a_part``, every entry with its evidence, all in the schema."""
    from tests.test_scene_lamp import _glare_tray

    data, _ = _glare_tray(0)
    response = await service_client.post(
        "/v1/grasp", params={"objects": "all"}, content=data,
        headers={"content-type": "image/jpeg"},
    )  # fmt: skip
    doc = answer(response)
    expected = library(data, {"objects": "all"})
    assert doc == expected
    refused = [e for e in doc["objects"] if e["reason_code"] == "not_a_part"]
    assert len(refused) == 1 and refused[0]["not_a_part"] and not refused[0]["found"]
    assert all(e["edge_share"] is not None for e in doc["objects"])
    assert doc["exif_orientation"] == 1
