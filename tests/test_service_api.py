"""The HTTP API in-process: httpx over ASGI against the real app, library and worker pool.

Expected answers are computed by the library in this process on the same bytes: the
service must add nothing and lose nothing.
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Awaitable, Callable
from typing import Any

import cv2
import httpx
import numpy as np
import pytest

import dualgrasp
from dualgrasp._serialize import result_to_dict
from service.app import create_app
from service.models import GraspResponse, Problem, Ready
from service.problems import PROBLEM_TYPES
from service.settings import Settings
from tests.service_support import (
    ellipse_boundary,
    encode,
    part_image,
    png_declaring,
    square_boundary,
    square_image,
    uniform_image,
)

pytest_plugins = ["tests.service_fixtures"]
pytestmark = pytest.mark.anyio


def without_timings(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k != "timings_ms"}


def library_doc(
    kind: str, data: Any, params: dict[str, Any] | None = None, **kw: Any
) -> dict[str, Any]:
    """What the library says in-process, as the wire document (JSON round trip)."""
    gp = dualgrasp.GraspParams(**(params or {}))
    dual = kw.pop("dual", False)
    if kind == "image":
        result = dualgrasp.plan_grasp_from_image(data, gp, **kw)
    else:
        result = dualgrasp.plan_grasp_from_boundary(data, gp, **kw)
    doc = result_to_dict(result, include_dual_points=dual)
    return without_timings(json.loads(json.dumps(doc)))


def query(params: dict[str, Any]) -> dict[str, str]:
    return {k: (str(v).lower() if isinstance(v, bool) else str(v)) for k, v in params.items()}


def assert_problem(r: httpx.Response, status: int, code: str) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json"
    body: dict[str, Any] = r.json()
    Problem.model_validate(body)
    assert body["status"] == status
    assert body["code"] == code
    assert PROBLEM_TYPES[code][0] == status
    assert body["type"] == f"urn:dualgrasp:problem:{code}"
    assert body["detail"]
    assert body["request_id"] == r.headers["x-request-id"]
    if status == 503:
        # docs/api.md publishes "Retry-After: 1" on every 503 (queue_full, shutting_down).
        assert r.headers["retry-after"] == "1"
    return body


PART_PNG = encode(part_image(200))
SQUARE_PNG = encode(square_image())


# ---------------------------------------------------------------- body types


@pytest.mark.parametrize(
    ("ext", "content_type"),
    [
        (".png", "image/png"),
        (".jpg", "image/jpeg"),
        (".bmp", "image/bmp"),
        (".tiff", "image/tiff"),
        (".webp", "image/webp"),
        (".png", "application/octet-stream"),
        (".bmp", "image/png"),  # the header lies: the bytes' signature decides
    ],
)
async def test_raw_image_body_matches_library(
    service_client: httpx.AsyncClient, ext: str, content_type: str
) -> None:
    data = encode(part_image(200), ext)
    r = await service_client.post("/v1/grasp", content=data, headers={"content-type": content_type})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/json"
    doc = r.json()
    GraspResponse.model_validate(doc)
    assert without_timings(doc) == library_doc("image", data)


async def test_multipart_image_matches_library(service_client: httpx.AsyncClient) -> None:
    r = await service_client.post("/v1/grasp", files={"image": ("part.png", PART_PNG, "image/png")})
    assert r.status_code == 200, r.text
    assert without_timings(r.json()) == library_doc("image", PART_PNG)


async def test_json_boundary_matches_library(service_client: httpx.AsyncClient) -> None:
    pts = ellipse_boundary()
    r = await service_client.post("/v1/grasp", json={"boundary": pts})
    assert r.status_code == 200, r.text
    doc = r.json()
    GraspResponse.model_validate(doc)
    assert without_timings(doc) == library_doc("boundary", pts)
    assert doc["found"] is True
    assert len(doc["contacts"]) == 4


async def test_boundary_orientation_is_reported(service_client: httpx.AsyncClient) -> None:
    pts = square_boundary()
    forward = (await service_client.post("/v1/grasp", json={"boundary": pts})).json()
    backward = (await service_client.post("/v1/grasp", json={"boundary": pts[::-1]})).json()
    assert forward["orientation_reversed"] != backward["orientation_reversed"]


async def test_center_of_mass_override_from_body_or_query(
    service_client: httpx.AsyncClient,
) -> None:
    pts = ellipse_boundary()
    com = [310.0, 205.0]
    expected = library_doc("boundary", pts, center_of_mass=com)
    assert expected["center_of_mass"] == com
    in_body = await service_client.post("/v1/grasp", json={"boundary": pts, "center_of_mass": com})
    in_query = await service_client.post(
        "/v1/grasp", json={"boundary": pts}, params={"center_of_mass": "310,205"}
    )
    assert without_timings(in_body.json()) == expected
    assert without_timings(in_query.json()) == expected
    both = await service_client.post(
        "/v1/grasp", json={"boundary": pts, "center_of_mass": com}, params={"center_of_mass": "1,2"}
    )
    assert_problem(both, 400, "malformed_boundary")


async def test_center_of_mass_override_for_an_image(service_client: httpx.AsyncClient) -> None:
    r = await service_client.post(
        "/v1/grasp",
        content=PART_PNG,
        headers={"content-type": "image/png"},
        params={"center_of_mass": "101.5,99"},
    )
    assert r.status_code == 200, r.text
    assert r.json()["center_of_mass"] == [101.5, 99.0]
    assert without_timings(r.json()) == library_doc("image", PART_PNG, center_of_mass=(101.5, 99.0))


# ---------------------------------------------------------------- parameters


def test_every_grasp_param_is_a_documented_query_parameter(service_app: Any) -> None:
    doc = service_app.openapi()
    names = {p["name"] for p in doc["paths"]["/v1/grasp"]["post"]["parameters"]}
    fields = {f.name for f in dataclasses.fields(dualgrasp.GraspParams)}
    # ``calibration`` is both a field (a Calibration) and the query form naming a file.
    calibration_forms = {"mm_per_px", "homography", "camera_matrix", "dist_coeffs"}
    options = {"include_dual_points", "center_of_mass", "at", "roi"}
    assert fields | options | calibration_forms == names
    overlay = {p["name"] for p in doc["paths"]["/v1/grasp/overlay"]["post"]["parameters"]}
    assert overlay == names
    # Each is described, with its entry of GraspParams' numpydoc Parameters section.
    described = {
        p["name"]: p.get("description") or ""
        for p in doc["paths"]["/v1/grasp"]["post"]["parameters"]
    }
    assert all(described[name] for name in names), [n for n in names if not described[n]]
    assert described["neighbors"].startswith("`n` of paper section 3.2")


def test_the_query_parameter_names_are_the_grasp_operations(service_app: Any) -> None:
    # query_parameter_names() is what /v1/grasp and /v1/grasp/overlay accept: the query
    # parameters of their OpenAPI operations, no more, no fewer.
    from service.params import query_parameter_names

    doc = service_app.openapi()
    for path in ("/v1/grasp", "/v1/grasp/overlay"):
        params = doc["paths"][path]["post"]["parameters"]
        assert {p["name"] for p in params if p["in"] == "query"} == query_parameter_names()


@pytest.mark.parametrize(
    "params",
    [
        {"profile": "paper"},
        {"profile": "paper", "neighbors": 6, "max_fit_error": 0.5},
        {"profile": "paper", "margin": 0.05},
        {"profile": "robust", "select": "first", "threshold": 120, "invert": True},
        {"min_contact_distance": 12.5, "com_inside": True},
    ],
)
async def test_query_parameters_reach_the_planner(
    service_client: httpx.AsyncClient, params: dict[str, Any]
) -> None:
    r = await service_client.post(
        "/v1/grasp", content=PART_PNG, headers={"content-type": "image/png"}, params=query(params)
    )
    assert r.status_code == 200, r.text
    doc = r.json()
    assert without_timings(doc) == library_doc("image", PART_PNG, params)
    for name, value in params.items():
        assert doc["params"][name] == value


async def test_effective_params_are_echoed_with_defaults_filled(
    service_client: httpx.AsyncClient,
) -> None:
    r = await service_client.post("/v1/grasp", json={"boundary": ellipse_boundary()})
    echoed = r.json()["params"]
    assert set(echoed) == {f.name for f in dataclasses.fields(dualgrasp.GraspParams)}
    assert echoed["profile"] == dualgrasp.GraspParams().profile


async def test_dual_points_only_when_asked(service_client: httpx.AsyncClient) -> None:
    pts = ellipse_boundary()
    plain = (await service_client.post("/v1/grasp", json={"boundary": pts})).json()
    assert "dual_points" not in plain
    r = await service_client.post(
        "/v1/grasp", json={"boundary": pts}, params={"include_dual_points": "true"}
    )
    doc = r.json()
    GraspResponse.model_validate(doc)
    assert len(doc["dual_points"]) == doc["search"]["candidates"]
    assert {p["sign"] for p in doc["dual_points"]} <= {-1, 1}
    assert without_timings(doc) == library_doc("boundary", pts, dual=True)
    contacts = {c["index"]: c["dual"] for c in doc["contacts"]}
    listed = {p["index"]: p["dual"] for p in doc["dual_points"]}
    assert all(listed[i] == d for i, d in contacts.items())


async def test_no_grasp_is_a_200_with_reason(service_client: httpx.AsyncClient) -> None:
    r = await service_client.post(
        "/v1/grasp", json={"boundary": ellipse_boundary()}, params={"min_quality": "0.99"}
    )
    assert r.status_code == 200, r.text
    doc = r.json()
    GraspResponse.model_validate(doc)
    assert doc["found"] is False
    assert doc["contacts"] == []
    assert doc["condition"] is None
    assert isinstance(doc["reason"], str) and doc["reason"]


async def test_contacts_are_unit_inward_normals_on_the_boundary(
    service_client: httpx.AsyncClient,
) -> None:
    r = await service_client.post("/v1/grasp", files={"image": ("square.png", SQUARE_PNG)})
    doc = r.json()
    assert doc["found"] is True
    assert doc["condition"] in ("polygon", "cross")
    for c in doc["contacts"]:
        assert abs(np.hypot(*c["normal"]) - 1.0) < 1e-9
        assert c["sign"] in (-1, 1)
        # In the square's coordinates (15..64) the normal points towards the centre.
        to_center = np.subtract(doc["center_of_mass"], c["point"])
        assert float(np.dot(to_center, c["normal"])) > 0


# ---------------------------------------------------------------- determinism


async def test_identical_requests_give_identical_bytes_but_timings(
    service_client: httpx.AsyncClient,
) -> None:
    def cut_timings(body: bytes) -> bytes:
        return re.sub(rb'"timings_ms":\{[^}]*\}', b"", body)

    bodies = []
    for _ in range(3):
        r = await service_client.post(
            "/v1/grasp",
            content=PART_PNG,
            headers={"content-type": "image/png"},
            params={"include_dual_points": "true"},
        )
        bodies.append(r.content)
    assert b'"timings_ms":{' in bodies[0]
    assert cut_timings(bodies[0]) == cut_timings(bodies[1]) == cut_timings(bodies[2])
    overlays = [
        (
            await service_client.post(
                "/v1/grasp/overlay", content=PART_PNG, headers={"content-type": "image/png"}
            )
        ).content
        for _ in range(2)
    ]
    assert overlays[0] == overlays[1]


# ---------------------------------------------------------------- overlay


@pytest.mark.parametrize("body", ["image", "boundary"])
async def test_overlay_is_a_png(service_client: httpx.AsyncClient, body: str) -> None:
    if body == "image":
        r = await service_client.post("/v1/grasp/overlay", files={"image": ("part.png", PART_PNG)})
    else:
        r = await service_client.post("/v1/grasp/overlay", json={"boundary": ellipse_boundary()})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "image/png"
    assert r.content.startswith(b"\x89PNG\r\n\x1a\n")
    img = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.shape[0] > 0 and img.shape[1] > 0


async def test_overlay_errors_are_problems(service_client: httpx.AsyncClient) -> None:
    r = await service_client.post(
        "/v1/grasp/overlay", content=b"no image", headers={"content-type": "image/png"}
    )
    assert_problem(r, 415, "unsupported_image")


# ---------------------------------------------------------------- errors


JSON = "application/json"


def raw(data: bytes, content_type: str = "image/png") -> dict[str, Any]:
    return {"content": data, "headers": {"content-type": content_type}}


def js(doc: Any) -> dict[str, Any]:
    return {"json": doc}


def _multipart(body: bytes, boundary: str = "b0undary") -> dict[str, Any]:
    return {
        "content": body,
        "headers": {"content-type": f"multipart/form-data; boundary={boundary}"},
    }


GIF = (  # a 1 x 1 GIF: an image, but not a supported format
    b"GIF89a\x01\x00\x01\x00\x80\x00\x00\x00\x00\x00\xff\xff\xff!\xf9\x04\x01\x00\x00\x00\x00"
    b",\x00\x00\x00\x00\x01\x00\x01\x00\x00\x02\x02D\x01\x00;"
)
TEXT_PART = (
    b'--b0undary\r\nContent-Disposition: form-data; name="image"\r\n\r\nhi\r\n--b0undary--\r\n'
)
BOW_TIE = [[0, 0], [10, 10], [20, 0], [30, 10], [30, 0], [20, 10], [10, 0], [0, 10]]

ERROR_CASES: list[tuple[str, str, dict[str, Any], int, str]] = [
    ("not JSON", "", raw(b"{nope", JSON), 400, "malformed_json"),
    ("NaN literal", "", raw(b'{"boundary": [[NaN, 1]]}', JSON), 400, "malformed_json"),
    ("JSON array", "", js([[0, 0], [1, 1]]), 400, "malformed_boundary"),
    ("no boundary", "", js({"points": []}), 400, "malformed_boundary"),
    ("boundary not list", "", js({"boundary": "0,0"}), 400, "malformed_boundary"),
    ("point of 3", "", js({"boundary": [[0, 0, 0]] * 8}), 400, "malformed_boundary"),
    ("string coordinate", "", js({"boundary": [["0", 1]] * 8}), 400, "malformed_boundary"),
    ("bool coordinate", "", js({"boundary": [[True, 1]] * 8}), 400, "malformed_boundary"),
    (
        "huge integer",
        "",
        raw(b'{"boundary": [[1' + b"0" * 400 + b", 1]]}", JSON),
        400,
        "malformed_boundary",
    ),
    ("bad center", "", js({"boundary": BOW_TIE, "center_of_mass": [1]}), 400, "malformed_boundary"),
    ("multipart garbage", "", _multipart(b"garbage without parts"), 400, "malformed_multipart"),
    (
        "multipart no boundary param",
        "",
        raw(b"--x\r\n", "multipart/form-data"),
        400,
        "malformed_multipart",
    ),
    ("multipart no image", "", {"files": {"file": ("a.png", b"\x89PNG")}}, 400, "unexpected_field"),
    (
        "multipart params in form",
        "",
        {"data": {"neighbors": "4"}, "files": {"image": ("a.png", PART_PNG)}},
        400,
        "unexpected_field",
    ),
    # a valid opening boundary, then garbage and no closing one: truncated, not "no image"
    ("multipart truncated", "", _multipart(b"--b0undary\r\nfoo"), 400, "malformed_multipart"),
    (
        "multipart unclosed part",
        "",
        _multipart(TEXT_PART.replace(b"\r\n--b0undary--\r\n", b"")),
        400,
        "malformed_multipart",
    ),
    ("multipart only the opening", "", _multipart(b"--b0undary\r\n"), 400, "malformed_multipart"),
    ("multipart text image", "", _multipart(TEXT_PART), 400, "missing_image"),
    ("multipart empty", "", _multipart(b"--b0undary--\r\n"), 400, "missing_image"),
    ("multipart empty file", "", {"files": {"image": ("a.png", b"")}}, 400, "empty_body"),
    ("empty raw body", "", raw(b"", "image/png"), 400, "empty_body"),
    ("empty JSON body", "", raw(b"", JSON), 400, "empty_body"),
    ("unknown parameter", "?neighbours=10", raw(PART_PNG), 400, "unknown_parameter"),
    ("repeated parameter", "?margin=0.1&margin=0.2", raw(PART_PNG), 400, "malformed_request"),
    ("declares 50000 x 50000", "", raw(png_declaring(50000, 50000)), 413, "image_too_large"),
    (
        "declares 50000 x 50000 in multipart",
        "",
        {"files": {"image": ("big.png", png_declaring(50000, 50000))}},
        413,
        "image_too_large",
    ),
    (
        "too many points",
        "",
        js({"boundary": [[float(i), 0.0] for i in range(5001)]}),
        413,
        "too_many_boundary_points",
    ),
    ("body over limit", "", raw(b"\x89PNG" + b"\0" * 2_000_000), 413, "body_too_large"),
    ("text/plain", "", raw(b"hello", "text/plain"), 415, "unsupported_media_type"),
    (
        "form-urlencoded (curl -d)",
        "",
        raw(b"x=1", "application/x-www-form-urlencoded"),
        415,
        "unsupported_media_type",
    ),
    ("no content type", "", {"content": PART_PNG}, 415, "unsupported_media_type"),
    # Issue 19: nothing at all was a 415 (no Content-Type), the table says 400 empty_body.
    ("nothing, no content type", "", {}, 400, "empty_body"),
    ("empty, no content type", "", {"content": b""}, 400, "empty_body"),
    ("random bytes", "", raw(bytes(range(256)) * 4, "image/png"), 415, "unsupported_image"),
    ("GIF", "", raw(GIF, "image/gif"), 415, "unsupported_image"),
    (
        "truncated PNG",
        "",
        raw(PART_PNG[: len(PART_PNG) // 3], "image/png"),
        415,
        "unsupported_image",
    ),
    ("neighbors not int", "?neighbors=ten", raw(PART_PNG), 422, "invalid_parameter"),
    ("neighbors odd", "?neighbors=7", raw(PART_PNG), 422, "invalid_parameter"),
    ("margin out of range", "?margin=1.5", js({"boundary": BOW_TIE}), 422, "invalid_parameter"),
    ("profile unknown", "?profile=fast", raw(PART_PNG), 422, "invalid_parameter"),
    ("invert not bool", "?invert=maybe", raw(PART_PNG), 422, "invalid_parameter"),
    ("threshold negative", "?threshold=-1", raw(PART_PNG), 422, "invalid_parameter"),
    ("center not a pair", "?center_of_mass=1", raw(PART_PNG), 422, "invalid_parameter"),
    ("center not finite", "?center_of_mass=nan,1", raw(PART_PNG), 422, "invalid_parameter"),
    ("uniform image", "", raw(encode(uniform_image()), "image/png"), 422, "no_object"),
    ("too few points", "", js({"boundary": [[0, 0], [1, 0], [0, 0]]}), 422, "invalid_boundary"),
    ("self-crossing", "", js({"boundary": BOW_TIE}), 422, "invalid_boundary"),
    (
        "infinite coordinate",
        "",
        raw(
            b'{"boundary": [[1e400, 0], [1, 0], [2, 0], [3, 1], [3, 2], [2, 3], [1, 3], [0, 2]]}',
            JSON,
        ),
        422,
        "invalid_boundary",
    ),
    (
        "zero area",
        "",
        js({"boundary": [[float(i), 0.0] for i in range(10)]}),
        422,
        "invalid_boundary",
    ),
]


@pytest.mark.parametrize(
    ("what", "qs", "kwargs", "status", "code"), ERROR_CASES, ids=[c[0] for c in ERROR_CASES]
)
async def test_errors_are_problem_documents(
    service_client: httpx.AsyncClient,
    what: str,
    qs: str,
    kwargs: dict[str, Any],
    status: int,
    code: str,
) -> None:
    r = await service_client.post("/v1/grasp" + qs, **kwargs)
    body = assert_problem(r, status, code)
    assert body["instance"] == "/v1/grasp"


QUERY_MISTAKES = [
    ("/v1/calibrate?inner_corners=9x6&square_mm=20&square_mm=30", "square_mm", "malformed_request"),
    ("/v1/calibrate?inner_corners=9x6&square_mm=20&evil=1", "evil", "unknown_parameter"),
    ("/v1/calibrate?inner_corners=9x6&inner_corners=9x6&square_mm=20", "inner_corners",
     "malformed_request"),
    ("/v1/grasp/overlay?evil=1", "evil", "unknown_parameter"),
    ("/v1/grasp/overlay?margin=0.1&margin=0.1", "margin", "malformed_request"),
]  # fmt: skip


@pytest.mark.parametrize(("url", "name", "code"), QUERY_MISTAKES)
async def test_every_endpoint_refuses_unknown_and_repeated_parameters(
    service_client: httpx.AsyncClient, url: str, name: str, code: str
) -> None:
    """Issue 19: ``/v1/calibrate?...&square_mm=20&square_mm=30&evil=1`` was a 200 with a
    homography for 30 mm. Refused before the body is read (it is not even an image)."""
    r = await service_client.post(url, content=b"x", headers={"content-type": "image/png"})
    body = assert_problem(r, 400, code)
    assert body["instance"] == url.split("?")[0]
    assert repr(name) in body["detail"], body["detail"]


@pytest.mark.parametrize("path", ["/healthz", "/readyz", "/metrics"])
async def test_probes_refuse_unknown_parameters(
    service_client: httpx.AsyncClient, path: str
) -> None:
    assert_problem(await service_client.get(path + "?verbose=1"), 400, "unknown_parameter")
    assert (await service_client.get(path)).status_code == 200


@pytest.mark.parametrize("twice", ["image", "mask"])
async def test_a_file_field_given_twice_is_named(
    service_client: httpx.AsyncClient, twice: str
) -> None:
    files = [("image", ("a.png", PART_PNG)), ("mask", ("m.png", PART_PNG))]
    files.append((twice, ("again.png", PART_PNG)))
    r = await service_client.post("/v1/grasp", files=files)
    body = assert_problem(r, 400, "malformed_multipart")
    assert body["detail"] == f"the multipart field {twice!r} is given more than once"


@pytest.mark.parametrize(
    ("n_fields", "code"), [(16, "unexpected_field"), (17, "malformed_multipart")]
)
async def test_the_multipart_parser_gives_up_after_16_text_fields(
    service_client: httpx.AsyncClient, n_fields: int, code: str
) -> None:
    # Up to 16 text fields are parsed, and refused by name (parameters go in the query);
    # one more and the parser stops reading the body: a form of thousands of small fields
    # costs no more than 16.
    data = {f"f{k}": "1" for k in range(n_fields)}
    r = await service_client.post("/v1/grasp", data=data, files={"image": ("a.png", PART_PNG)})
    body = assert_problem(r, 400, code)
    if code == "unexpected_field":
        assert all(repr(name) in body["detail"] for name in data)
    else:
        assert "16" in body["detail"]


async def test_validation_errors_name_the_parameter(service_client: httpx.AsyncClient) -> None:
    r = await service_client.post(
        "/v1/grasp?neighbors=ten&margin=x", content=PART_PNG, headers={"content-type": "image/png"}
    )
    body = assert_problem(r, 422, "invalid_parameter")
    assert {e["parameter"] for e in body["errors"]} == {"neighbors", "margin"}


async def test_unknown_route_and_method(service_client: httpx.AsyncClient) -> None:
    assert_problem(await service_client.get("/v2/grasp"), 404, "not_found")
    r = await service_client.get("/v1/grasp")
    assert_problem(r, 405, "method_not_allowed")
    assert "POST" in r.headers["allow"]
    # A trailing slash: a problem naming the endpoint, not a bare redirect.
    r = await service_client.post("/v1/grasp/", json={"boundary": ellipse_boundary()})
    body = assert_problem(r, 404, "not_found")
    assert "/v1/grasp (no trailing slash)" in body["detail"]


@pytest.mark.parametrize(
    ("status", "answer", "code"),
    [(418, 400, "malformed_request"), (499, 400, "malformed_request"),
     (500, 500, "internal_error"), (503, 500, "internal_error")],
)  # fmt: skip
async def test_a_framework_error_of_an_unmapped_status_is_a_client_or_a_service_error(
    status: int, answer: int, code: str
) -> None:
    # An HTTPException whose status has no problem code of its own (a framework's, a
    # future route's) is the client's fault when it is a 4xx, the service's when a 5xx.
    from starlette.exceptions import HTTPException

    app = create_app(Settings(workers=1))

    async def fail() -> None:
        raise HTTPException(status, detail=f"refused with {status}")

    app.add_api_route("/fail", fail)
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        assert_problem(await c.get("/fail"), answer, code)


Message = dict[str, Any]


def _asgi_scope(
    method: str,
    path: str,
    headers: list[tuple[bytes, bytes]],
    *,
    client: tuple[str, int] | None = ("127.0.0.1", 1),
    server: tuple[str, int] | None = ("dualgrasp.test", 80),
) -> dict[str, Any]:
    """An HTTP/1.1 ASGI scope for ``path`` (its query after a ``?``), for a request that
    httpx could not send as it is (no framing, both framings, a stalled body, no peer)."""
    route, _, query = path.partition("?")
    return {
        "type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method,
        "scheme": "http", "path": route, "raw_path": route.encode(), "root_path": "",
        "query_string": query.encode(), "client": client, "server": server, "headers": headers,
    }  # fmt: skip


async def _asgi_call(
    app: Any, scope: dict[str, Any], receive: Callable[[], Awaitable[Message]]
) -> list[Message]:
    """The messages ``app`` sends in answer to ``scope``, its client's side ``receive``."""
    sent: list[Message] = []

    async def send(message: Message) -> None:
        sent.append(message)

    await app(scope, receive, send)
    return sent


def _receiving(body: bytes) -> Callable[[], Awaitable[Message]]:
    """A client that sends ``body`` whole, as every message it is asked for."""

    async def receive() -> Message:
        return {"type": "http.request", "body": body, "more_body": False}

    return receive


def _png_post_headers(declared: bool) -> list[tuple[bytes, bytes]]:
    """A PNG upload's headers, framed by its Content-Length or else chunked."""
    framing = (
        (b"content-length", str(len(PART_PNG)).encode())
        if declared
        else (b"transfer-encoding", b"chunked")
    )
    return [(b"host", b"dualgrasp.test"), (b"content-type", b"image/png"), framing]


def _statuses(sent: list[Message]) -> list[int]:
    return [m["status"] for m in sent if m["type"] == "http.response.start"]


def _answer(sent: list[Message]) -> Any:
    """The JSON body of an answer."""
    return json.loads(
        b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    )


async def test_an_unhandled_error_is_a_500_problem_with_the_request_id() -> None:
    # A bug (an exception no handler maps) is answered once, as the problem document of
    # internal_error carrying the request's id, never a bare 500 or no answer at all.
    app = create_app(Settings(workers=1))

    async def bug() -> None:
        raise RuntimeError("a bug")

    app.add_api_route("/bug", bug)
    scope = _asgi_scope("GET", "/bug", [(b"host", b"t"), (b"x-request-id", b"bug-1")])
    sent = await _asgi_call(app, scope, _receiving(b""))
    starts = [m for m in sent if m["type"] == "http.response.start"]
    assert [m["status"] for m in starts] == [500]
    assert (b"x-request-id", b"bug-1") in starts[0]["headers"]
    body = _answer(sent)
    assert body["code"] == "internal_error" and body["request_id"] == "bug-1"


async def test_the_pool_survives_every_error(
    service_client: httpx.AsyncClient, service_app: Any
) -> None:
    before = service_app.state.pool.stats()
    for _, qs, kwargs, _, _ in ERROR_CASES:
        await service_client.post("/v1/grasp" + qs, **kwargs)
    after = service_app.state.pool.stats()
    assert after.restarts == before.restarts
    r = await service_client.post(
        "/v1/grasp", content=PART_PNG, headers={"content-type": "image/png"}
    )
    assert r.status_code == 200


async def test_oversized_declared_image_never_reaches_a_worker(
    service_client: httpx.AsyncClient, service_app: Any
) -> None:
    pool = service_app.state.pool
    before = sum(pool.stats().jobs.values())
    r = await service_client.post(
        "/v1/grasp", content=png_declaring(50000, 50000), headers={"content-type": "image/png"}
    )
    assert_problem(r, 413, "image_too_large")
    assert len(png_declaring(50000, 50000)) <= 1100
    assert sum(pool.stats().jobs.values()) == before


async def test_an_oversized_declared_mask_never_reaches_a_worker(
    service_client: httpx.AsyncClient, service_app: Any
) -> None:
    # The mask's header is checked as the image's is: a small upload declaring 2.5 GP.
    pool = service_app.state.pool
    before = sum(pool.stats().jobs.values())
    files = {
        "image": ("part.png", PART_PNG, "image/png"),
        "mask": ("mask.png", png_declaring(50000, 50000), "image/png"),
    }
    r = await service_client.post("/v1/grasp", files=files)
    assert_problem(r, 413, "image_too_large")
    assert sum(pool.stats().jobs.values()) == before


# ---------------------------------------------------------------- request id, ops


async def test_request_id_is_echoed_when_sane(service_client: httpx.AsyncClient) -> None:
    r = await service_client.get("/healthz", headers={"x-request-id": "cell-7:job-42"})
    assert r.headers["x-request-id"] == "cell-7:job-42"
    r = await service_client.post(
        "/v1/grasp", content=b"", headers={"x-request-id": "abc.123", "content-type": "image/png"}
    )
    assert r.json()["request_id"] == "abc.123"
    for insane in ("has space", "x" * 200, "semi;colon"):
        r = await service_client.get("/healthz", headers={"x-request-id": insane})
        assert re.fullmatch(r"[0-9a-f]{32}", r.headers["x-request-id"])
    a = (await service_client.get("/healthz")).headers["x-request-id"]
    b = (await service_client.get("/healthz")).headers["x-request-id"]
    assert a != b


async def test_health_and_readiness(service_client: httpx.AsyncClient) -> None:
    r = await service_client.get("/healthz")
    assert r.status_code == 200 and r.json() == {"status": "ok"}
    r = await service_client.get("/readyz")
    assert r.status_code == 200
    ready = Ready.model_validate(r.json())
    assert ready.workers == 2 and ready.queue_size == Settings().queue_size


async def test_metrics_count_requests_and_expose_the_pool(
    service_client: httpx.AsyncClient,
) -> None:
    await service_client.post("/v1/grasp", content=PART_PNG, headers={"content-type": "image/png"})
    await service_client.get("/no/such/path")
    r = await service_client.get("/metrics")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/plain")
    text = r.text
    assert re.search(
        r'^dualgrasp_http_requests_total\{method="POST",route="/v1/grasp",status="200"\} [1-9]',
        text,
        re.M,
    )
    assert 'route="other",status="404"' in text
    assert "/no/such/path" not in text
    for name in (
        "dualgrasp_http_request_duration_seconds_bucket",
        "dualgrasp_compute_duration_seconds_count",
        "dualgrasp_pool_queue_depth 0.0",
        "dualgrasp_pool_workers_busy 0.0",
        "dualgrasp_pool_workers 2.0",
        'dualgrasp_pool_restarts_total{reason="died"}',
        'dualgrasp_pool_jobs_total{outcome="ok"}',
        'dualgrasp_grasps_total{found="true"}',
    ):
        assert name in text, name


# ---------------------------------------------------------------- stopping, unit


class _StoppingPool:
    """What a stop asks of the pool: begin_shutdown's two calls, in order."""

    def __init__(self) -> None:
        self.calls: list[str] = []

    def begin_close(self) -> None:
        self.calls.append("begin_close")

    def cut_running(self) -> None:
        self.calls.append("cut_running")


class _Timers:
    """A stand-in for the running loop's ``call_later``: the timers asked for, unrun."""

    def __init__(self) -> None:
        self.asked: list[tuple[float, Any, tuple[Any, ...]]] = []

    def call_later(self, delay: float, callback: Any, *args: Any) -> None:
        self.asked.append((delay, callback, args))


@pytest.fixture
def timers(monkeypatch: pytest.MonkeyPatch) -> _Timers:
    import asyncio

    found = _Timers()
    monkeypatch.setattr(asyncio, "get_running_loop", lambda: found)
    return found


def test_a_stop_answers_the_queue_at_once_and_running_jobs_after_the_grace(
    timers: _Timers,
) -> None:
    # SIGTERM: the pool stops taking work and answers its queue at once (begin_close); a
    # job still running when DUALGRASP_GRACEFUL_TIMEOUT_S is over is answered too
    # (cut_running), and not before. A second stop changes nothing.
    from service.app import begin_shutdown

    app = create_app(Settings(workers=1, graceful_timeout_s=2.5))
    pool = _StoppingPool()
    app.state.pool = pool
    begin_shutdown(app)
    assert app.state.stopping and pool.calls == ["begin_close"]
    assert timers.asked == [(2.5, pool.cut_running, ())]
    begin_shutdown(app)
    assert pool.calls == ["begin_close"] and len(timers.asked) == 1
    timers.asked[0][1]()
    assert pool.calls == ["begin_close", "cut_running"]


def test_a_signal_stops_the_server_after_the_drain_and_a_second_one_at_once(
    timers: _Timers,
) -> None:
    # The first SIGTERM begins the stop at once (readiness fails, the queue is answered)
    # and hands it to uvicorn DUALGRASP_DRAIN_S later; a second signal goes to uvicorn
    # at once (a second Ctrl-C forces the exit); with no drain the first one does too.
    import signal

    from service.app import _stop

    exits: list[int] = []

    def server_exit(signum: int, frame: Any) -> None:
        exits.append(signum)

    app = create_app(Settings(workers=1, graceful_timeout_s=2.5))
    pool = _StoppingPool()
    app.state.pool = pool
    _stop(app, server_exit, signal.SIGTERM, None, 1.5)
    assert app.state.stopping and pool.calls == ["begin_close"] and exits == []
    assert timers.asked == [(2.5, pool.cut_running, ()), (1.5, server_exit, (signal.SIGTERM, None))]
    _stop(app, server_exit, signal.SIGINT, None, 1.5)
    assert exits == [signal.SIGINT] and len(timers.asked) == 2 and pool.calls == ["begin_close"]

    undrained = create_app(Settings(workers=1))
    undrained.state.pool = _StoppingPool()
    _stop(undrained, server_exit, signal.SIGTERM, None, 0.0)
    assert undrained.state.stopping and exits == [signal.SIGINT, signal.SIGTERM]


# ---------------------------------------------------------------- auth


@pytest.fixture(scope="module")
async def keyed_app(anyio_backend: str) -> Any:
    app = create_app(Settings(workers=1, api_keys=("k-one", "k-two")))
    async with app.router.lifespan_context(app):
        yield app


async def test_api_keys(keyed_app: Any) -> None:
    transport = httpx.ASGITransport(app=keyed_app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        body: dict[str, Any] = {"json": {"boundary": ellipse_boundary()}}
        r = await c.post("/v1/grasp", **body)
        assert_problem(r, 401, "unauthorized")
        assert r.headers["www-authenticate"].startswith("Bearer")
        for bad in ("Bearer k-on", "Bearer k-one-and-more", "Basic azpvbmU=", "k-one"):
            r = await c.post("/v1/grasp", headers={"authorization": bad}, **body)
            assert_problem(r, 401, "unauthorized")
        for key in ("k-one", "k-two"):
            r = await c.post("/v1/grasp", headers={"authorization": f"Bearer {key}"}, **body)
            assert r.status_code == 200, r.text
        r = await c.post("/v1/grasp/overlay", headers={"authorization": "Bearer k-two"}, **body)
        assert r.status_code == 200
        assert_problem(await c.post("/v1/grasp/overlay", **body), 401, "unauthorized")
        # Authentication comes before anything is read or validated.
        r = await c.post(
            "/v1/grasp?neighbors=odd", content=b"x", headers={"content-type": "text/plain"}
        )
        assert_problem(r, 401, "unauthorized")
        for path in ("/healthz", "/readyz", "/metrics", "/openapi.json"):
            assert (await c.get(path)).status_code == 200, path


def _v1_operations(app: Any) -> list[tuple[str, str]]:
    """Every ``(method, path)`` of the app's ``/v1/*`` routes, from the app itself."""
    ops = sorted(
        (method, route.path)
        for route in app.routes
        if getattr(route, "path", "").startswith("/v1/")
        for method in getattr(route, "methods", ()) or ()
        if method not in ("HEAD", "OPTIONS")
    )
    # The generation finds what the API has (a guard against finding nothing).
    assert {p for _, p in ops} >= {"/v1/grasp", "/v1/grasp/overlay", "/v1/calibrate"}
    return ops


async def test_every_v1_route_refuses_a_request_without_a_key_or_with_a_wrong_one(
    keyed_app: Any,
) -> None:
    # Generated from the app's routes: a route added under /v1/ is covered without being
    # listed. Refused before anything is read (the body is not even an image).
    transport = httpx.ASGITransport(app=keyed_app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        for method, path in _v1_operations(keyed_app):
            for auth in (None, "Bearer wrong-key", "Bearer k-onex", "Bearer K-ONE", "k-one"):
                headers = {"content-type": "image/png"}
                if auth is not None:
                    headers["authorization"] = auth
                r = await c.request(method, path, content=b"x", headers=headers)
                assert r.status_code == 401, (method, path, auth, r.text)
                assert r.json()["code"] == "unauthorized"
                assert r.headers["www-authenticate"].startswith("Bearer")
            # The right key passes the door (and the garbage body is refused after it).
            headers = {"content-type": "image/png", "authorization": "Bearer k-two"}
            r = await c.request(method, path, content=b"x", headers=headers)
            assert r.status_code != 401 and 400 <= r.status_code < 500, (method, path, r.text)


# ---------------------------------------------------------------- CORS

HMI = "https://hmi.example:8443"


@pytest.fixture(scope="module")
async def cors_app(anyio_backend: str) -> Any:
    app = create_app(
        Settings(workers=1, api_keys=("k",), cors_origins=(HMI,), max_body_bytes=20_000)
    )
    async with app.router.lifespan_context(app):
        yield app


async def test_cors_lets_a_configured_origin_call_the_api(cors_app: Any) -> None:
    transport = httpx.ASGITransport(app=cors_app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        # The browser's preflight: answered before authentication (it carries no key).
        preflight = {
            "origin": HMI,
            "access-control-request-method": "POST",
            "access-control-request-headers": "authorization, content-type",
        }
        r = await c.options("/v1/grasp", headers=preflight)
        assert r.status_code == 200, r.text
        assert r.headers["access-control-allow-origin"] == HMI
        assert "POST" in r.headers["access-control-allow-methods"]
        assert "authorization" in r.headers["access-control-allow-headers"].lower()
        # Another origin's preflight is refused; its answers carry no allowance.
        r = await c.options("/v1/grasp", headers={**preflight, "origin": "https://evil.example"})
        assert r.status_code == 400
        assert "access-control-allow-origin" not in r.headers
        # As a problem document (issue 19: it was plain text), naming what is refused.
        assert r.headers["content-type"] == "application/problem+json"
        assert r.json()["code"] == "malformed_request" and "origin" in r.json()["detail"]
        r = await c.options(
            "/v1/grasp", headers={**preflight, "access-control-request-method": "DELETE"}
        )
        assert r.status_code == 400 and r.json()["code"] == "malformed_request"
        assert "method" in r.json()["detail"]
        key = {"authorization": "Bearer k", "origin": HMI}
        r = await c.post("/v1/grasp", json={"boundary": ellipse_boundary()}, headers=key)
        assert r.status_code == 200, r.text
        assert r.headers["access-control-allow-origin"] == HMI
        assert "x-request-id" in r.headers["access-control-expose-headers"].lower()
        # Problems too, those of the outer limits included: the page can read the code.
        r = await c.post("/v1/grasp", json={"boundary": []}, headers={"origin": HMI})
        assert_problem(r, 401, "unauthorized")
        assert r.headers["access-control-allow-origin"] == HMI
        r = await c.post("/v1/grasp", content=b"x" * 30_000, headers={**key, "content-type": JSON})
        assert_problem(r, 413, "body_too_large")
        assert r.headers["access-control-allow-origin"] == HMI


async def test_no_cors_by_default(service_client: httpx.AsyncClient) -> None:
    r = await service_client.post(
        "/v1/grasp", json={"boundary": ellipse_boundary()}, headers={"origin": HMI}
    )
    assert r.status_code == 200
    assert not any(h.startswith("access-control-") for h in r.headers)
    r = await service_client.options(
        "/v1/grasp", headers={"origin": HMI, "access-control-request-method": "POST"}
    )
    assert r.status_code == 405


async def test_no_keys_means_no_auth(service_client: httpx.AsyncClient) -> None:
    r = await service_client.post(
        "/v1/grasp", json={"boundary": ellipse_boundary()}, headers={"authorization": "Bearer x"}
    )
    assert r.status_code == 200


# ---------------------------------------------------------------- calibrate, disconnects


@pytest.mark.parametrize(
    ("square_mm", "status", "code"),
    [
        # Any finite size > 0 passes to the body (here a JSON body: 415, not a picture).
        ("0.5", 415, "unsupported_media_type"),
        ("25", 415, "unsupported_media_type"),
        ("0", 422, "invalid_parameter"),
        ("-1", 422, "invalid_parameter"),
        ("inf", 422, "invalid_parameter"),
        ("nan", 422, "invalid_parameter"),
    ],
)
async def test_calibrate_takes_any_finite_square_size_above_zero(
    service_client: httpx.AsyncClient, square_mm: str, status: int, code: str
) -> None:
    r = await service_client.post(
        f"/v1/calibrate?inner_corners=9x6&square_mm={square_mm}", json={"boundary": []}
    )
    assert_problem(r, status, code)


async def test_calibrate_without_a_chessboard_is_a_422_from_the_worker(
    service_client: httpx.AsyncClient,
) -> None:
    r = await service_client.post(
        "/v1/calibrate?inner_corners=9x6&square_mm=25",
        content=encode(uniform_image()),
        headers={"content-type": "image/png"},
    )
    assert_problem(r, 422, "no_chessboard")


async def _statuses_then_gone(app: Any, path: str, messages: list[dict[str, Any]]) -> list[int]:
    """The statuses ``app`` answers a POST of a PNG whose client sends ``messages`` and then
    goes away (every later receive is ``http.disconnect``), driven at the ASGI level."""

    async def receive() -> dict[str, Any]:
        return messages.pop(0) if messages else {"type": "http.disconnect"}

    headers = [
        (b"host", b"dualgrasp.test"),
        (b"content-type", b"image/png"),
        (b"content-length", str(len(PART_PNG)).encode()),
    ]
    return _statuses(await _asgi_call(app, _asgi_scope("POST", path, headers), receive))


@pytest.mark.parametrize("path", ["/v1/grasp", "/v1/calibrate?inner_corners=9x6&square_mm=25"])
async def test_a_client_gone_while_uploading_is_logged_as_499(
    service_app: Any, service_client: httpx.AsyncClient, path: str
) -> None:
    # The client sends part of a picture and goes away: nothing reaches a worker, and the
    # log and the metrics count a 499 (client closed request), not an error.
    part = {"type": "http.request", "body": PART_PNG[:100], "more_body": True}
    assert await _statuses_then_gone(service_app, path, [part]) == [499]
    text = (await service_client.get("/metrics")).text
    route = path.partition("?")[0]
    assert re.search(rf'route="{route}",status="499"\}} [1-9]', text), text


def _stats(**kw: Any) -> Any:
    from service.pool import PoolStats

    base: dict[str, Any] = {
        "size": 2, "idle": 0, "busy": 0, "starting": 0, "waiting": 0, "queue_size": 4,
        "restarts": {}, "jobs": {}, "closing": False,
    }  # fmt: skip
    return PoolStats(**{**base, **kw})


@pytest.mark.parametrize(
    ("stats", "why"),
    [
        ({"starting": 2}, "no worker process is alive"),
        ({"busy": 2, "waiting": 4}, "every worker is busy and the queue is full"),
        ({"idle": 1, "closing": True}, "the service is stopping"),
    ],
)
async def test_readiness_names_why_the_pool_cannot_take_work(
    stats: dict[str, Any], why: str
) -> None:
    # An operator reads the cause in /readyz's detail: no worker alive (replacements
    # starting) is not the same trouble as a full queue.
    app = create_app(Settings(workers=1))

    class Pool:
        alive = True

        def stats(self) -> Any:
            return _stats(**stats)

    app.state.pool = Pool()
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        body = assert_problem(await c.get("/readyz"), 503, "not_ready")
    assert why in body["detail"]


async def test_a_pool_that_gives_up_fails_liveness_and_stops_the_process(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The pool's on_fatal: /healthz fails (an orchestrator replaces the replica) and the
    # process sends itself SIGTERM (python -m service then exits 3).
    import os
    import signal

    from service.app import _give_up

    kills: list[tuple[int, int]] = []
    monkeypatch.setattr(os, "kill", lambda pid, sig: kills.append((pid, sig)))
    app = create_app(Settings(workers=1))

    class Pool:
        alive = True

    app.state.pool = Pool()
    _give_up(app)
    assert kills == [(os.getpid(), signal.SIGTERM)]
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        assert_problem(await c.get("/healthz"), 503, "not_alive")


# ---------------------------------------------------------------- metrics, unit


def test_metrics_report_the_pool_and_upload_figures_exactly() -> None:
    # Every gauge and counter is the pool's figure at scrape time; a reason or outcome the
    # pool has not seen yet is 0, not absent and not 1 (an alert on a rate of restarts
    # reads these series).
    from service.metrics import Metrics

    stats = _stats(size=3, idle=1, busy=2, starting=1, waiting=5, queue_size=9,
                   restarts={"hung": 2}, jobs={"ok": 7, "unsent": 1})  # fmt: skip
    text = Metrics(lambda: stats, lambda: (1234, 5678)).render().decode()
    samples = dict(
        line.rsplit(" ", 1) for line in text.splitlines() if line and not line.startswith("#")
    )
    expected = {
        "dualgrasp_pool_workers": 3, "dualgrasp_pool_workers_idle": 1,
        "dualgrasp_pool_workers_busy": 2, "dualgrasp_pool_workers_starting": 1,
        "dualgrasp_pool_queue_depth": 5, "dualgrasp_pool_queue_size": 9,
        'dualgrasp_pool_restarts_total{reason="died"}': 0,
        'dualgrasp_pool_restarts_total{reason="timeout"}': 0,
        'dualgrasp_pool_restarts_total{reason="hung"}': 2,
        'dualgrasp_pool_restarts_total{reason="startup_failed"}': 0,
        'dualgrasp_pool_jobs_total{outcome="ok"}': 7,
        'dualgrasp_pool_jobs_total{outcome="timeout"}': 0,
        'dualgrasp_pool_jobs_total{outcome="died"}': 0,
        'dualgrasp_pool_jobs_total{outcome="unsent"}': 1,
        "dualgrasp_upload_bytes_held": 1234, "dualgrasp_upload_bytes_limit": 5678,
    }  # fmt: skip
    assert {k: float(samples[k]) for k in expected} == expected
    # Before the pool exists (lifespan not started) there are no pool series, no error.
    assert "dualgrasp_pool_workers" not in Metrics(lambda: None).render().decode()


def test_metrics_histogram_buckets_are_the_published_ladders() -> None:
    # Dashboards and alerts name bucket edges (le="0.5"): request and compute times on
    # the 1-2.5-5 ladder from 1 ms to 10 s, then 30 s; tested points on powers of two from
    # 4 to 1024, then 4096 and 16384.
    from service.metrics import Metrics

    m = Metrics(lambda: None)
    m.observe_request("/v1/grasp", "POST", 200, 0.03)
    m.observe_compute(0.03, 100, True)
    m.observe_compute(0.02, None, False)
    text = m.render().decode()

    def edges(name: str) -> list[float]:
        found = re.findall(rf'^{name}_bucket\{{[^}}]*?le="([^"]+)"', text, re.M)
        return [float(le) for le in found if le != "+Inf"]

    seconds = [k * 10.0**e for e in range(-3, 1) for k in (1, 2.5, 5)] + [10.0, 30.0]
    assert edges("dualgrasp_http_request_duration_seconds") == pytest.approx(seconds)
    assert edges("dualgrasp_compute_duration_seconds") == pytest.approx(seconds)
    points = [2.0**k for k in range(2, 11)] + [4096.0, 16384.0]
    assert edges("dualgrasp_search_tested_points") == points
    # A grasp found and one not found are counted apart; the tested count only when known.
    assert 'dualgrasp_grasps_total{found="true"} 1.0' in text
    assert 'dualgrasp_grasps_total{found="false"} 1.0' in text
    assert "dualgrasp_search_tested_points_count 1.0" in text
    assert "dualgrasp_compute_duration_seconds_count 2.0" in text


def test_metrics_carry_no_created_series() -> None:
    # prometheus_client adds a "*_created" series (a wall-clock time) to every counter and
    # histogram unless told not to: they would double the scrape and no dashboard reads them.
    from service.metrics import Metrics

    m = Metrics(lambda: None, lambda: (0, 100))
    m.observe_request("/v1/grasp", "POST", 200, 0.03)
    m.observe_compute(0.03, 100, True)
    text = m.render().decode()
    assert "dualgrasp_http_requests_total" in text and "dualgrasp_grasps_total" in text
    assert "_created" not in text


# ---------------------------------------------------------------- query parsing


def test_a_numpydoc_section_ends_at_the_next_heading() -> None:
    # The descriptions of the query parameters (and of the models' fields) are one
    # section's entries: the next section's heading, and what it lists, are not entries.
    from service.params import numpydoc_section

    doc = """Summary.

    Parameters
    ----------
    a, b : int
        The *sides*.
    c : float
        A length.

    Returns
    -------
    float
        The area.
    """
    expected = {"a": "The *sides*.", "b": "The *sides*.", "c": "A length."}
    assert numpydoc_section(doc, "Parameters") == expected
    assert numpydoc_section(doc, "Returns") == {}  # "float" has no ":": a type, no name
    assert numpydoc_section(doc, "Notes") == {}


async def test_an_overlong_roi_number_is_refused_before_a_worker(
    service_client: httpx.AsyncClient, service_app: Any
) -> None:
    # A roi is four integers of at most 9 digits (px): a 10-digit one is a 422 from the
    # query itself, not a job for a worker.
    pool = service_app.state.pool
    before = sum(pool.stats().jobs.values())
    for roi in ("0,0,1000000000,10", "-1000000000,0,10,10"):
        r = await service_client.post(
            f"/v1/grasp?roi={roi}", content=PART_PNG, headers={"content-type": "image/png"}
        )
        body = assert_problem(r, 422, "invalid_parameter")
        assert "roi must be" in body["detail"]
    assert sum(pool.stats().jobs.values()) == before
    r = await service_client.post(
        "/v1/grasp?roi=0,0,200,200", content=PART_PNG, headers={"content-type": "image/png"}
    )
    assert r.status_code == 200, r.text


async def test_a_named_calibration_alone_is_one_calibration_form(tmp_path: Any) -> None:
    # calibration=NAME by itself is accepted (here the app has no pool: 503 after the
    # query is parsed), with another form it is a 422 naming the conflict.
    (tmp_path / "cell.json").write_text(json.dumps({"mm_per_px": 0.5}))
    app = create_app(Settings(workers=1, calibration_dir=str(tmp_path)))
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        body = {"json": {"boundary": square_boundary()}}
        assert_problem(await c.post("/v1/grasp?calibration=cell", **body), 503, "not_ready")
        r = await c.post("/v1/grasp?calibration=cell&mm_per_px=0.5", **body)
        assert "one calibration form" in assert_problem(r, 422, "invalid_parameter")["detail"]


def test_a_problem_errors_status_is_its_codes() -> None:
    # ProblemError(code, ...).status is the status its code is published with (the Errors
    # table of docs/api.md), for every code.
    from service.problems import ProblemError

    for code, (status, _text) in PROBLEM_TYPES.items():
        assert ProblemError(code, "why").status == status
    assert ProblemError("queue_full", "busy").status == 503
    assert ProblemError("invalid_parameter", "bad").status == 422


def test_a_library_error_is_never_answered_as_a_500() -> None:
    # Every library error's code is the problem's code (its status as published); a code
    # the service does not know, or one that would be a 500 (the service's own bugs only),
    # is a 422 invalid_input: bad input is never a 500.
    import inspect

    from dualgrasp import _errors
    from service.problems import code_for_library_error

    library_codes = {
        cls.code
        for _, cls in inspect.getmembers(_errors, inspect.isclass)
        if issubclass(cls, Exception) and isinstance(getattr(cls, "code", None), str)
    }
    assert len(library_codes) >= 8
    for code in library_codes:
        assert code_for_library_error(code) == code
        assert 400 <= PROBLEM_TYPES[code][0] < 500
    assert code_for_library_error("internal_error") == "invalid_input"
    assert code_for_library_error("no_such_code") == "invalid_input"


async def test_an_oversized_declared_chessboard_picture_never_reaches_a_worker(
    service_client: httpx.AsyncClient, service_app: Any
) -> None:
    # POST /v1/calibrate checks the picture's header as /v1/grasp does.
    pool = service_app.state.pool
    before = sum(pool.stats().jobs.values())
    r = await service_client.post(
        "/v1/calibrate?inner_corners=9x6&square_mm=25",
        content=png_declaring(50000, 50000),
        headers={"content-type": "image/png"},
    )
    assert_problem(r, 413, "image_too_large")
    assert sum(pool.stats().jobs.values()) == before


@pytest.mark.parametrize("path", ["/v1/grasp", "/v1/calibrate?inner_corners=9x6&square_mm=25"])
async def test_a_client_gone_while_its_job_waits_is_a_499_and_the_job_is_dropped(
    path: str,
) -> None:
    # The whole body arrived, the job waits for a worker (here a pool that never answers),
    # the client goes away: the job is cancelled (it leaves the queue), the log says 499.
    import asyncio

    cancelled = asyncio.Event()

    class Pool:
        alive = True

        async def run(self, job: Any) -> Any:
            try:
                await asyncio.Event().wait()  # never answers
            except asyncio.CancelledError:
                cancelled.set()
                raise

    app = create_app(Settings(workers=1))
    app.state.pool = Pool()
    whole = {"type": "http.request", "body": PART_PNG}
    assert await asyncio.wait_for(_statuses_then_gone(app, path, [whole]), 30) == [499]
    await asyncio.wait_for(cancelled.wait(), 5)


async def test_readiness_reports_the_pool_figures() -> None:
    # 200: workers alive are the idle and the busy ones; fewer than configured is degraded.
    app = create_app(Settings(workers=3))

    class Pool:
        alive = True

        def stats(self) -> Any:
            return _stats(size=3, idle=0, busy=2, starting=1, waiting=1, queue_size=4)

    app.state.pool = Pool()
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        r = await c.get("/readyz")
    assert r.status_code == 200, r.text
    doc = r.json()
    assert (doc["workers"], doc["workers_configured"], doc["degraded"]) == (2, 3, True)
    assert (doc["busy"], doc["waiting"], doc["queue_size"]) == (2, 1, 4)


async def test_the_test_hold_header_holds_only_with_the_setting_and_a_sane_token(
    tmp_path: Any,
) -> None:
    # DUALGRASP_TEST_HOLD_DIR on (loopback only): a request with the header becomes the
    # holding job on <dir>/<token>; one without is an ordinary job; a bad token is a 400.
    from service._testhold import HOLD_HEADER

    jobs: list[Any] = []

    class Pool:
        alive = True

        async def run(self, job: Any) -> Any:
            jobs.append(job)
            from service.jobs import Reply

            return Reply(ok=True, content=b"{}")

    app = create_app(Settings(workers=1, host="127.0.0.1", test_hold_dir=str(tmp_path)))
    app.state.pool = Pool()
    transport = httpx.ASGITransport(app=app)
    png = {"content": PART_PNG, "headers": {"content-type": "image/png"}}
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        assert (await c.post("/v1/grasp", **png)).status_code == 200
        held = {"content-type": "image/png", HOLD_HEADER: "t-1"}
        assert (await c.post("/v1/grasp", content=PART_PNG, headers=held)).status_code == 200
        bad = {"content-type": "image/png", HOLD_HEADER: "../t"}
        r = await c.post("/v1/grasp", content=PART_PNG, headers=bad)
        assert_problem(r, 400, "malformed_request")
    assert [(j.kind, j.data) for j in jobs] == [
        ("image", PART_PNG),
        ("hold", str(tmp_path / "t-1").encode()),
    ]


# ---------------------------------------------------------------- limits, in-process


def _png_header(width: int, height: int, bit_depth: int = 8, colour_type: int = 0) -> bytes:
    """A PNG signature and IHDR declaring a picture (nothing decodable after it)."""
    import zlib

    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big")
    ihdr += bytes([bit_depth, colour_type, 0, 0, 0])
    crc = zlib.crc32(b"IHDR" + ihdr).to_bytes(4, "big")
    return b"\x89PNG\r\n\x1a\n" + len(ihdr).to_bytes(4, "big") + b"IHDR" + ihdr + crc


def test_the_pixel_and_decoded_limits_are_inclusive_and_count_every_byte() -> None:
    # A picture of exactly DUALGRASP_MAX_PIXELS, or decoding to exactly
    # DUALGRASP_MAX_DECODED_BYTES, passes; one more is a 413. 16-bit RGBA is 8 bytes a px.
    from service.limits import check_image_header
    from service.problems import ProblemError

    def refused(data: bytes, max_pixels: int, max_decoded: int | None) -> bool:
        try:
            check_image_header(data, max_pixels, max_decoded)
        except ProblemError as exc:
            assert exc.code == "image_too_large"
            return True
        return False

    assert not refused(_png_header(100, 100), 10_000, None)
    assert refused(_png_header(101, 100), 10_000, None)
    rgba16 = _png_header(100, 100, bit_depth=16, colour_type=6)
    assert not refused(rgba16, 10_000, 80_000)
    assert refused(rgba16, 10_000, 79_999)
    assert not refused(rgba16, 10_000, None)  # no decoded limit: pixels only
    assert refused(_png_header(100, 100, colour_type=2), 10_000, 29_999)  # 8-bit RGB: 3 B/px


def test_body_deadlines_are_two_seconds_a_mib_and_at_least_ten() -> None:
    # DUALGRASP_BODY_TIMEOUT_S=0 (automatic), as docs/api.md gives it: 40 s for 20 MiB.
    from service.middleware import body_deadline_s

    mib = 1024 * 1024
    assert body_deadline_s(20 * mib) == 40.0
    assert body_deadline_s(6 * mib) == 12.0
    assert body_deadline_s(1 * mib) == 10.0
    assert body_deadline_s(0) == 10.0
    assert body_deadline_s(20 * mib, 3.0) == 3.0  # a fixed DUALGRASP_BODY_TIMEOUT_S


def test_the_heap_is_trimmed_after_a_burst_of_32_mib_once_it_is_over(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import service.middleware as middleware

    trims: list[int] = []
    monkeypatch.setattr(middleware, "trim_heap", lambda: trims.append(1))
    mib = 1024 * 1024
    budget = middleware.UploadBudget(20 * mib, 256 * mib)
    for _ in range(3):  # small bodies: the heap is left alone
        assert budget.take(mib)
        budget.give(mib)
    assert trims == []
    assert budget.take(20 * mib) and budget.take(12 * mib - 1)  # a byte short of 32 MiB
    budget.give(20 * mib)
    budget.give(12 * mib - 1)
    assert trims == [] and budget.held == 0
    assert budget.take(20 * mib) and budget.take(12 * mib)  # a 32 MiB burst ...
    budget.give(20 * mib)
    assert trims == []  # ... not over yet
    budget.give(12 * mib)
    assert trims == [1] and budget.held == 0
    assert budget.take(mib)
    budget.give(mib)
    assert trims == [1]  # the peak was reset with the trim


def test_the_upload_budget_takes_bodies_up_to_its_limit_exactly() -> None:
    # DUALGRASP_MAX_INFLIGHT_BYTES is the most held at once: bodies that fill it to the
    # byte are taken, one byte more is refused (503 uploads_full), and what is given back
    # can be taken again.
    from service.middleware import UploadBudget

    budget = UploadBudget(100, 250)
    assert budget.take(100) and budget.take(100) and budget.take(50)
    assert budget.held == 250 and budget.free == 0
    assert not budget.take(1) and budget.held == 250
    budget.give(50)
    assert not budget.take(51) and budget.take(50) and budget.held == 250


async def _chunks(*parts: bytes) -> Any:
    for part in parts:
        yield part


async def test_a_chunked_body_is_counted_against_the_body_limit(
    service_client: httpx.AsyncClient, service_app: Any
) -> None:
    # No Content-Length (Transfer-Encoding: chunked): the chunks are counted as they
    # arrive, 413 past DUALGRASP_MAX_BODY_BYTES (2 MB here), and nothing is held after.
    big = b"x" * 800_000
    r = await service_client.post(
        "/v1/grasp", content=_chunks(big, big, big), headers={"content-type": "image/png"}
    )
    assert_problem(r, 413, "body_too_large")
    assert service_app.state.uploads.held == 0


async def test_a_body_in_many_chunks_is_planned_and_releases_its_bytes(
    service_client: httpx.AsyncClient, service_app: Any
) -> None:
    body = json.dumps({"boundary": ellipse_boundary()}).encode()
    pieces = [body[i : i + 1000] for i in range(0, len(body), 1000)]
    assert len(pieces) >= 3
    r = await service_client.post(
        "/v1/grasp", content=_chunks(*pieces), headers={"content-type": JSON}
    )
    assert r.status_code == 200, r.text
    assert service_app.state.uploads.held == 0
    ready = (await service_client.get("/readyz")).json()
    assert ready["upload_bytes_held"] == 0


@pytest.mark.parametrize("declared", [True, False])
async def test_a_stalled_body_is_a_408_at_its_deadline(declared: bool) -> None:
    # The client sends part of its body and then nothing: at DUALGRASP_BODY_TIMEOUT_S it
    # gets 408 body_timeout (declared length or chunked alike), and its bytes are released.
    import asyncio

    app = create_app(Settings(workers=1, body_timeout_s=0.2))

    class Pool:
        alive = True

    app.state.pool = Pool()
    first = [{"type": "http.request", "body": PART_PNG[:100], "more_body": True}]

    async def receive() -> dict[str, Any]:
        if first:
            return first.pop()
        await asyncio.Event().wait()  # the rest never comes
        raise AssertionError

    scope = _asgi_scope("POST", "/v1/grasp", _png_post_headers(declared))
    sent = await asyncio.wait_for(_asgi_call(app, scope, receive), 30)
    assert _statuses(sent) == [408]
    assert _answer(sent)["code"] == "body_timeout"
    assert app.state.uploads.held == 0


@pytest.mark.parametrize("declared", [True, False])
async def test_the_body_deadline_ends_with_the_body_not_with_the_computation(
    declared: bool,
) -> None:
    # Once the last chunk has arrived the deadline is over: a computation that runs past
    # DUALGRASP_BODY_TIMEOUT_S is answered, its client (connected, silent, as clients
    # are while they wait) not taken for one that went away or stalled.
    import asyncio

    from service.jobs import Reply

    class Pool:
        alive = True

        async def run(self, job: Any) -> Any:
            await asyncio.sleep(0.5)
            return Reply(ok=True, content=b"{}", compute_ms=500.0, tested=1, found=True)

    app = create_app(Settings(workers=1, body_timeout_s=0.1))
    app.state.pool = Pool()
    whole = [{"type": "http.request", "body": PART_PNG, "more_body": False}]

    async def receive() -> dict[str, Any]:
        if whole:
            return whole.pop()
        await asyncio.Event().wait()  # connected, waiting for the answer
        raise AssertionError

    scope = _asgi_scope("POST", "/v1/grasp", _png_post_headers(declared))
    sent = await asyncio.wait_for(_asgi_call(app, scope, receive), 30)
    assert _statuses(sent) == [200]
    assert app.state.uploads.held == 0


async def test_the_access_log_gives_times_in_ms_to_the_microsecond(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The access log line's compute_ms is the worker's figure rounded to 1 µs (3 decimals
    # of ms), and the grasp's tested count and outcome are carried.
    import logging

    from service.jobs import Reply
    from service.middleware import access_log

    class Pool:
        alive = True

        async def run(self, job: Any) -> Any:
            return Reply(ok=True, content=b"{}", compute_ms=1.23456789, tested=5, found=True)

    app = create_app(Settings(workers=1))
    app.state.pool = Pool()
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append  # type: ignore[method-assign]
    access_log.addHandler(handler)
    try:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
            r = await c.post("/v1/grasp", content=PART_PNG, headers={"content-type": "image/png"})
    finally:
        access_log.removeHandler(handler)
    assert r.status_code == 200
    (record,) = [x for x in records if getattr(x, "route", None) == "/v1/grasp"]
    assert record.compute_ms == 1.235  # type: ignore[attr-defined]
    assert (record.tested, record.found, record.status) == (5, True, 200)  # type: ignore[attr-defined]


async def test_the_access_log_names_the_clients_address_or_none() -> None:
    # The line's client is the peer's host (ASGI scope "client"), without its port; a
    # server that gives no peer (a Unix socket) logs None rather than failing the line.
    import logging

    from service.middleware import access_log

    app = create_app(Settings(workers=1))
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append  # type: ignore[method-assign]
    access_log.addHandler(handler)
    try:
        transport = httpx.ASGITransport(app=app, client=("10.1.2.3", 5555))
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
            assert (await c.get("/v2/grasp")).status_code == 404
        scope = _asgi_scope("GET", "/v2/grasp", [(b"host", b"t")], client=None, server=None)
        sent = await _asgi_call(app, scope, _receiving(b""))
    finally:
        access_log.removeHandler(handler)
    assert _statuses(sent) == [404]
    assert [getattr(x, "client", "absent") for x in records] == ["10.1.2.3", None]


@pytest.mark.parametrize("length", [b"abc", b"-5", b"1e3"])
async def test_a_content_length_that_is_not_a_number_is_a_400(
    service_app: Any, length: bytes
) -> None:
    headers = [(b"host", b"t"), (b"content-type", b"image/png"), (b"content-length", length)]
    sent = await _asgi_call(service_app, _asgi_scope("POST", "/v1/grasp", headers), _receiving(b""))
    assert _statuses(sent) == [400]
    body = _answer(sent)
    assert body["code"] == "malformed_request" and "Content-Length" in body["detail"]


async def test_a_body_in_one_chunk_is_held_once_in_the_upload_budget() -> None:
    # A body that arrived in one chunk is that chunk, not a copy: it holds its bytes in
    # DUALGRASP_MAX_INFLIGHT_BYTES once, so a budget of one body takes it (a second copy
    # for the moment of a join would not fit: 503 uploads_full).
    from service.jobs import Reply

    class Pool:
        alive = True

        async def run(self, job: Any) -> Any:
            return Reply(ok=True, content=b"{}", compute_ms=1.0, tested=1, found=True)

    n = len(PART_PNG) + 100
    app = create_app(Settings(workers=1, max_body_bytes=n, max_inflight_bytes=n))
    app.state.pool = Pool()
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        r = await c.post("/v1/grasp", content=PART_PNG, headers={"content-type": "image/png"})
    assert r.status_code == 200, r.text
    assert app.state.uploads.held == 0


async def test_the_multipart_parser_takes_at_most_three_files(
    service_client: httpx.AsyncClient,
) -> None:
    # One file more than the two fields, so that a field given twice is named (above);
    # past that the parser stops reading the body.
    files = [("image", ("a.png", PART_PNG)) for _ in range(3)] + [("mask", ("m.png", PART_PNG))]
    r = await service_client.post("/v1/grasp", files=files)
    body = assert_problem(r, 400, "malformed_multipart")
    assert "files" in body["detail"] and "more than once" not in body["detail"]


async def test_the_temporary_files_of_a_multipart_upload_are_closed() -> None:
    # A file part over 1 MiB is spooled to a temporary file by the parser: it is closed
    # once the bytes are read, not left open for the garbage collector (which warns of
    # every unclosed file, and keeps the descriptor until it runs).
    import gc
    import warnings

    from starlette.requests import Request

    from service.limits import _multipart_image

    data = b"\x89PNG" + bytes(2 * 1024 * 1024)
    body = (
        b'--b0undary\r\nContent-Disposition: form-data; name="image"; filename="a.png"\r\n'
        b"Content-Type: image/png\r\n\r\n" + data + b"\r\n--b0undary--\r\n"
    )
    messages = [{"type": "http.request", "body": body, "more_body": False}]

    async def receive() -> dict[str, Any]:
        return messages.pop(0) if messages else {"type": "http.disconnect"}

    headers = [(b"content-type", b"multipart/form-data; boundary=b0undary")]
    gc.collect()  # what earlier tests left unclosed is not this test's to find
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ResourceWarning)
        image, mask = await _multipart_image(Request({"type": "http", "headers": headers}, receive))
        gc.collect()
    assert image == data and mask is None
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


async def test_the_close_delimiter_is_found_wherever_the_chunks_cut_it() -> None:
    # A multipart body is whole only once its close delimiter "--b0undary--" has arrived;
    # the body comes in chunks cut anywhere, so the delimiter is found across any cut (two
    # chunks cut at every offset, or one byte a chunk), and a body that stops one byte
    # short of it is never taken for whole.
    from starlette.requests import Request

    from service.limits import _CloseDelimiter

    whole = b"--b0undary\r\nContent-Disposition: form-data; name=x\r\n\r\nab\r\n--b0undary--\r\n"

    async def seen(chunks: list[bytes]) -> bool:
        messages = iter([{"type": "http.request", "body": c, "more_body": True} for c in chunks])

        async def receive() -> dict[str, Any]:
            return next(messages)

        headers = [(b"content-type", b"multipart/form-data; boundary=b0undary")]
        watch = _CloseDelimiter(Request({"type": "http", "headers": headers}, receive))
        for _ in chunks:
            await watch.receive()
        return watch.seen

    for body, expected in ((whole, True), (whole[: whole.rindex(b"--") + 1], False)):
        cuts = [[body[:k], body[k:]] for k in range(len(body) + 1)]
        for chunks in [*cuts, [body[k : k + 1] for k in range(len(body))]]:
            assert await seen(chunks) is expected, chunks


async def test_a_body_framed_by_both_a_length_and_a_coding_is_refused(service_app: Any) -> None:
    # Content-Length with Transfer-Encoding: which one ends the body is ambiguous (request
    # smuggling, RFC 9112 6.3); refused before any byte is read, whatever the body holds.
    headers = [*_png_post_headers(True), (b"transfer-encoding", b"chunked")]
    scope = _asgi_scope("POST", "/v1/grasp", headers)
    sent = await _asgi_call(service_app, scope, _receiving(PART_PNG))
    assert _statuses(sent) == [400]
    answer = _answer(sent)
    assert answer["code"] == "malformed_request" and "ambiguous" in answer["detail"]


@pytest.mark.parametrize(
    ("framing", "body", "status", "code"),
    [
        ([], b"", 400, "empty_body"),  # neither a length nor a coding: no body (RFC 9112, 6.3)
        ([(b"transfer-encoding", b"chunked")], b"abc", 415, "unsupported_media_type"),
        ([(b"content-length", b"3")], b"abc", 415, "unsupported_media_type"),
    ],
)
async def test_without_a_content_type_only_a_request_without_a_body_is_an_empty_body(
    service_app: Any, framing: list[tuple[bytes, bytes]], body: bytes, status: int, code: str
) -> None:
    # Sent raw (httpx always sends a Content-Length): a request with neither framing header
    # has no body, the missing body is the mistake; a body sent without a type is a 415.
    scope = _asgi_scope("POST", "/v1/grasp", [(b"host", b"t"), *framing])
    sent = await _asgi_call(service_app, scope, _receiving(body))
    assert _statuses(sent) == [status]
    assert _answer(sent)["code"] == code


def test_glibc_keeps_bodies_of_128_kib_and_more_in_mappings_of_their_own(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # mallopt(M_MMAP_THRESHOLD, 128 KiB): glibc's malloc.h defines M_MMAP_THRESHOLD as -3
    # (-1 is M_TRIM_THRESHOLD, -2 M_TOP_PAD), and 128 KiB is its default threshold
    # (DEFAULT_MMAP_THRESHOLD_MIN), which glibc would otherwise raise after a large free.
    import ctypes

    from service.middleware import limit_heap_retention

    calls: list[tuple[int, int]] = []

    class Libc:
        def mallopt(self, param: int, value: int) -> int:
            calls.append((param, value))
            return 1

    monkeypatch.setattr(ctypes, "CDLL", lambda name: Libc())
    limit_heap_retention()
    assert calls == [(-3, 128 * 1024)]


async def test_a_client_is_gone_only_at_its_disconnect_message() -> None:
    """``_disconnected`` returns when the ASGI channel says ``http.disconnect``, having
    read past any other message (a late body chunk), and not before: a client that is
    still there keeps its place, one that left gives it up (its job leaves the queue)."""
    from starlette.requests import Request

    from service.app import _disconnected

    messages = [
        {"type": "http.request", "body": b"", "more_body": False},
        {"type": "http.request", "body": b"", "more_body": False},
        {"type": "http.disconnect"},
    ]
    read: list[str] = []

    async def receive() -> dict[str, Any]:
        message = messages[len(read)]
        read.append(message["type"])
        return message

    request = Request({"type": "http", "method": "POST", "headers": []}, receive)
    await _disconnected(request)
    assert read == ["http.request", "http.request", "http.disconnect"]
