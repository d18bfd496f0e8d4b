"""``openapi/openapi.json`` is what the app serves, and it documents every response."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest

import dualgrasp
from service.app import create_app
from service.openapi_export import OPENAPI_PATH, render
from service.problems import PROBLEM_TYPES
from service.settings import Settings

pytest_plugins = ["tests.service_fixtures"]

REGENERATE = "regenerate it with: python -m service.openapi_export"


@pytest.fixture(scope="module")
def document() -> dict[str, Any]:
    return create_app(Settings(workers=1)).openapi()


def test_committed_file_is_the_generated_document(document: dict[str, Any]) -> None:
    assert OPENAPI_PATH.exists(), REGENERATE
    assert OPENAPI_PATH.read_text() == render(document), (
        f"openapi/openapi.json drifted; {REGENERATE}"
    )


def test_render_builds_the_apps_document(document: dict[str, Any]) -> None:
    assert render() == render(document)


def test_the_export_writes_and_checks_the_file(
    document: dict[str, Any],
    tmp_path: Any,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``python -m service.openapi_export [--check] [--output F]``: writes the rendered
    document (making its folder), says so, and ``--check`` exits 1 with the command to
    run when the file is missing or differs, 0 when it is the document."""
    from service import openapi_export

    text = render(document)
    monkeypatch.setattr(openapi_export, "render", lambda: text)  # the app built once
    out = tmp_path / "new" / "openapi.json"
    assert openapi_export.main(["--check", "--output", str(out)]) == 1
    assert "is out of date: run python -m service.openapi_export" in capsys.readouterr().err
    assert not out.exists()
    assert openapi_export.main(["--output", str(out)]) == 0
    assert out.read_text() == text
    assert f"wrote {out}" in capsys.readouterr().out
    assert openapi_export.main(["--check", "--output", str(out)]) == 0
    out.write_text(text.replace("dualgrasp", "dualgrasp ", 1))
    assert openapi_export.main(["--check", "--output", str(out)]) == 1
    assert "out of date" in capsys.readouterr().err


@pytest.mark.anyio
async def test_served_document_is_the_committed_file(service_app: Any) -> None:
    transport = httpx.ASGITransport(app=service_app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
        served = (await c.get("/openapi.json")).json()
    assert served == json.loads(OPENAPI_PATH.read_text()), REGENERATE


def test_document_does_not_depend_on_settings(document: dict[str, Any]) -> None:
    other = create_app(
        Settings(workers=3, api_keys=("k",), max_pixels=10, timeout_s=1.0, queue_size=1)
    ).openapi()
    assert other == document


def test_every_v1_response_is_described_with_examples(document: dict[str, Any]) -> None:
    seen_codes: set[str] = set()
    for path in ("/v1/grasp", "/v1/grasp/overlay"):
        op = document["paths"][path]["post"]
        body = op["requestBody"]["content"]
        assert {
            "multipart/form-data",
            "application/json",
            "image/png",
            "application/octet-stream",
        } <= set(body)
        responses = op["responses"]
        assert {"200", "400", "401", "413", "415", "422", "503", "504"} <= set(responses)
        for status, response in responses.items():
            assert response["description"], (path, status)
            if status == "200":
                continue
            content = response["content"]["application/problem+json"]
            assert content["schema"] == {"$ref": "#/components/schemas/Problem"}
            for code, example in content["examples"].items():
                assert example["value"]["status"] == int(status)
                assert example["value"]["code"] == code
                seen_codes.add(code)
        assert "Retry-After" in responses["503"]["headers"]
    json_ok = document["paths"]["/v1/grasp"]["post"]["responses"]["200"]["content"][
        "application/json"
    ]
    assert json_ok["schema"] == {"$ref": "#/components/schemas/GraspResponse"}
    assert {"found", "not_found"} <= set(json_ok["examples"])
    png_ok = document["paths"]["/v1/grasp/overlay"]["post"]["responses"]["200"]["content"]
    assert list(png_ok) == ["image/png"]
    # no_chessboard is /v1/calibrate's only; not_alive is /healthz's only (liveness).
    missing = {"not_found", "method_not_allowed", "no_chessboard", "not_alive"}
    assert set(PROBLEM_TYPES) - missing == seen_codes
    calibrate = document["paths"]["/v1/calibrate"]["post"]["responses"]
    examples = calibrate["422"]["content"]["application/problem+json"]["examples"]
    assert {"no_chessboard", "invalid_parameter"} <= set(examples)


def test_examples_validate_against_their_schemas(document: dict[str, Any]) -> None:
    from service.models import GraspResponse, Problem

    examples = document["paths"]["/v1/grasp"]["post"]["responses"]["200"]["content"][
        "application/json"
    ]["examples"]
    for example in examples.values():
        GraspResponse.model_validate(example["value"])
    for response in document["paths"]["/v1/grasp"]["post"]["responses"].values():
        for example in (
            response.get("content", {})
            .get("application/problem+json", {})
            .get("examples", {})
            .values()
        ):
            Problem.model_validate(example["value"])


def test_operations_endpoints_are_documented(document: dict[str, Any]) -> None:
    paths = document["paths"]
    assert "200" in paths["/healthz"]["get"]["responses"]
    assert {"200", "503"} <= set(paths["/readyz"]["get"]["responses"])
    assert "200" in paths["/metrics"]["get"]["responses"]
    assert "bearer" in document["components"]["securitySchemes"]
    assert "security" not in paths["/healthz"]["get"]
    assert paths["/v1/grasp"]["post"]["security"] == [{"bearer": []}, {}]  # keys optional


def _accepted(name: str, value: float) -> bool:
    from dualgrasp import Calibration, GraspParams, InvalidParameterError, calibrate_chessboard

    integers = ("neighbors", "threshold", "min_area", "max_objects", "alternatives")
    typed = int(value) if name in integers else float(value)
    try:
        if name == "mm_per_px":
            Calibration(mm_per_px=typed)
        elif name == "square_mm":
            # Checked before the picture is read: a valid value gets as far as the decoder.
            calibrate_chessboard(b"not an image", (9, 6), typed)
        else:
            GraspParams(**{name: typed})
    except InvalidParameterError:
        return False
    except dualgrasp.UnsupportedImageError:
        return name == "square_mm"
    return True


def test_parameter_bounds_in_the_schema_are_the_library_checks() -> None:
    """Every bound the OpenAPI states is the one GraspParams enforces: the bound itself
    accepted or refused as inclusive or exclusive says, one step beyond refused."""
    from service.openapi import PARAMETER_BOUNDS

    doc = json.loads(OPENAPI_PATH.read_text())
    params = {
        p["name"]: p
        for path in ("/v1/grasp", "/v1/calibrate")
        for p in doc["paths"][path]["post"]["parameters"]
    }
    for name, bounds in PARAMETER_BOUNDS.items():
        schema = params[name]["schema"]
        branch = next(b for b in schema.get("anyOf", [schema]) if b.get("type") != "null")
        assert {k: branch[k] for k in bounds} == bounds, name
        step = 2 if "multipleOf" in bounds else (1 if branch["type"] == "integer" else 1e-6)
        if "minimum" in bounds:
            assert _accepted(name, bounds["minimum"]) and not _accepted(
                name, bounds["minimum"] - step
            ), name
        if "maximum" in bounds:
            assert _accepted(name, bounds["maximum"]) and not _accepted(
                name, bounds["maximum"] + step
            ), name
        if "exclusiveMinimum" in bounds:
            lo = bounds["exclusiveMinimum"]
            assert not _accepted(name, lo) and _accepted(name, lo + step), name
        if "exclusiveMaximum" in bounds:
            hi = bounds["exclusiveMaximum"]
            assert not _accepted(name, hi) and _accepted(name, hi - step), name
    assert not _accepted("neighbors", 11)  # multipleOf 2


def test_multipart_allows_only_the_image_and_security_is_optional() -> None:
    doc = json.loads(OPENAPI_PATH.read_text())
    for path in ("/v1/grasp", "/v1/grasp/overlay"):
        op = doc["paths"][path]["post"]
        form = op["requestBody"]["content"]["multipart/form-data"]["schema"]
        assert form["additionalProperties"] is False and form["required"] == ["image"]
        assert op["security"] == [{"bearer": []}, {}]


def test_only_descriptions_and_summaries_are_rewritten_as_markdown() -> None:
    # Docstrings' reST becomes Markdown in descriptions and summaries; an example, an enum
    # value or a pattern is what a client sends or receives, and is kept as given, even
    # when it looks like reST. A property named "description" is a schema, not text.
    from service.openapi import _plain_markdown

    doc: dict[str, Any] = {
        "description": "the ``profile`` of :class:`GraspParams`",
        "properties": {
            "description": {"type": "string", "summary": "``x``", "example": "``kept``"},
        },
        "example": "``kept``",
        "enum": [":class:`kept`"],
    }
    _plain_markdown(doc)
    assert doc == {
        "description": "the `profile` of `GraspParams`",
        "properties": {"description": {"type": "string", "summary": "`x`", "example": "``kept``"}},
        "example": "``kept``",
        "enum": [":class:`kept`"],
    }
