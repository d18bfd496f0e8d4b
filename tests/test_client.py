"""``dualgrasp.client`` against a live ``python -m service``, and its retry rules.

The live tests compare the client's rebuilt :class:`GraspResult` with the library run in
this process on the same input: one model on both sides of the wire.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest

import dualgrasp
from dualgrasp import GraspParams, result_to_dict
from dualgrasp.client import AsyncClient, Client, ServiceError
from tests.service_support import (
    LiveServer,
    ellipse_boundary,
    encode,
    free_port,
    part_image,
)

pytest_plugins = ["tests.service_fixtures"]

KEY = "s3cret-key"


def _without_timings(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if k != "timings_ms"}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    from tests.service_support import start_server

    srv = start_server({"DUALGRASP_API_KEYS": KEY}, tmp_path_factory.mktemp("client"))
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture
def client(server: LiveServer) -> Iterator[Client]:
    with Client(server.url, api_key=KEY, timeout=30) as c:
        yield c


def test_image_as_path_bytes_and_array_give_the_librarys_result(
    client: Client, tmp_path: Path
) -> None:
    image = part_image(300)
    data = encode(image)
    path = tmp_path / "part.png"
    path.write_bytes(data)
    local = _without_timings(result_to_dict(dualgrasp.plan_grasp_from_image(data)))
    assert local["found"] and len(local["contacts"]) == 4
    for given in (path, str(path), data, image):
        remote = client.plan(image=given)
        assert isinstance(remote, dualgrasp.GraspResult)
        assert _without_timings(result_to_dict(remote)) == local, type(given)
        assert remote.timings_ms["total"] > 0


def test_parameters_reach_the_planner(client: Client) -> None:
    data = encode(part_image(300))
    params = GraspParams(profile="paper", min_contact_distance=20.0)
    remote = client.plan(data, profile="paper", min_contact_distance=20.0, include_dual_points=True)
    local = dualgrasp.plan_grasp_from_image(data, params)
    assert remote.params == local.params
    assert remote.contacts == tuple(
        dualgrasp.Contact(int(c.index), tuple(map(float, c.point)), tuple(map(float, c.normal)),
                          tuple(map(float, c.dual)), int(c.sign))
        for c in local.contacts
    )  # fmt: skip
    # include_dual_points=True: the candidates come back too, in the search order.
    np.testing.assert_array_equal(remote.candidates.index, local.candidates.index)


def test_boundary_and_no_grasp(client: Client) -> None:
    remote = client.plan(boundary=ellipse_boundary(), profile="paper", min_quality=0.99)
    assert not remote.found
    assert remote.contacts == ()
    assert remote.reason and "min_quality" in remote.reason
    arr = client.plan(boundary=np.array(ellipse_boundary()), center_of_mass=(300.0, 200.0))
    assert arr.center_of_mass == (300.0, 200.0)


def test_overlay_is_a_png_of_the_picture(client: Client) -> None:
    image = part_image(300)
    png = client.overlay(image=image, profile="robust")
    decoded = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert png.startswith(b"\x89PNG") and decoded is not None
    assert decoded.shape[0] >= image.shape[0]


@pytest.mark.parametrize(
    ("kwargs", "status", "code"),
    [
        ({"image": b"hello, this is text"}, 415, "unsupported_image"),
        ({"image": encode(part_image(100)), "neighbors": 3}, 422, "invalid_parameter"),
        ({"image": encode(part_image(100)), "neighbours": 10}, 400, "unknown_parameter"),
        ({"image": encode(np.full((40, 40), 9, np.uint8))}, 422, "no_object"),
    ],
)
def test_problems_raise_one_exception_type(
    client: Client, kwargs: dict[str, Any], status: int, code: str
) -> None:
    with pytest.raises(ServiceError) as info:
        client.plan(**kwargs)
    err = info.value
    assert (err.status, err.code) == (status, code)
    assert err.detail and err.request_id and len(err.request_id) >= 16
    assert err.problem["status"] == status


def test_api_key_is_sent(server: LiveServer) -> None:
    with Client(server.url) as anonymous, pytest.raises(ServiceError) as info:
        anonymous.plan(image=encode(part_image(100)))
    assert (info.value.status, info.value.code) == (401, "unauthorized")
    with Client(server.url, api_key="wrong") as wrong, pytest.raises(ServiceError) as info:
        wrong.plan(image=encode(part_image(100)))
    assert info.value.code == "unauthorized"


@pytest.mark.anyio
async def test_async_client(server: LiveServer) -> None:
    data = encode(part_image(300))
    async with AsyncClient(server.url, api_key=KEY) as c:
        remote = await c.plan(image=data)
        png = await c.overlay(boundary=ellipse_boundary())
        with pytest.raises(ServiceError) as info:
            await c.plan(image=b"not an image")
    local = dualgrasp.plan_grasp_from_image(data)
    assert _without_timings(result_to_dict(remote)) == _without_timings(result_to_dict(local))
    assert png.startswith(b"\x89PNG")
    assert info.value.code == "unsupported_image"


def test_nobody_listening_is_a_connection_error() -> None:
    port = free_port()
    with (
        Client(f"http://127.0.0.1:{port}", retries=2, backoff=0.0) as c,
        pytest.raises(ServiceError) as info,
    ):
        c.plan(image=b"x")
    assert info.value.code == "connection_error" and info.value.status is None


def test_exactly_one_input() -> None:
    with Client("http://127.0.0.1:9") as c:
        with pytest.raises(ValueError, match="exactly one"):
            c.plan()
        with pytest.raises(ValueError, match="exactly one"):
            c.plan(image=b"x", boundary=[[0, 0]])
        with pytest.raises(ValueError, match=r"\(m, 2\)"):
            c.plan(boundary=[1, 2, 3])


# ---------------------------------------------------------------- retry rules


def _answer() -> dict[str, Any]:
    d = result_to_dict(dualgrasp.plan_grasp_from_boundary(ellipse_boundary()))
    out: dict[str, Any] = json.loads(json.dumps(d))
    return out


def _problem(status: int, code: str, **headers: str) -> httpx.Response:
    body = {"type": f"urn:dualgrasp:problem:{code}", "title": "x", "status": status,
            "detail": f"detail of {code}", "code": code, "request_id": "rid-1"}  # fmt: skip
    return httpx.Response(
        status, json=body, headers={"content-type": "application/problem+json", **headers}
    )


class Script:
    """A transport that plays responses (or raises) in turn and counts the calls."""

    def __init__(self, *steps: httpx.Response | Exception) -> None:
        self.steps = list(steps)
        self.calls = 0

    def __call__(self, request: httpx.Request) -> httpx.Response:
        step = self.steps[min(self.calls, len(self.steps) - 1)]
        self.calls += 1
        if isinstance(step, Exception):
            raise step
        return step


@pytest.fixture
def sleeps(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    waited: list[float] = []
    monkeypatch.setattr("dualgrasp.client.time.sleep", waited.append)
    return waited


def _client(script: Script, **kw: Any) -> Client:
    return Client("http://svc", transport=httpx.MockTransport(script), **kw)


def test_503_is_retried_after_retry_after(sleeps: list[float]) -> None:
    script = Script(
        _problem(503, "queue_full", **{"Retry-After": "2"}),
        _problem(503, "worker_lost", **{"Retry-After": "1"}),
        httpx.Response(200, json=_answer()),
    )
    result = _client(script).plan(boundary=ellipse_boundary())
    assert result.found is _answer()["found"]
    assert script.calls == 3
    assert sleeps == [2.0, 1.0]


def test_retries_are_bounded(sleeps: list[float]) -> None:
    script = Script(_problem(503, "queue_full", **{"Retry-After": "600"}))
    with pytest.raises(ServiceError) as info:
        _client(script, retries=2, max_retry_wait=5.0).plan(image=b"x")
    assert script.calls == 3
    assert sleeps == [5.0, 5.0]  # Retry-After honoured up to max_retry_wait
    err = info.value
    assert (err.status, err.code, err.request_id) == (503, "queue_full", "rid-1")


def test_backoff_without_retry_after(sleeps: list[float]) -> None:
    script = Script(_problem(503, "not_ready"))
    with pytest.raises(ServiceError):
        _client(script, retries=2, backoff=0.25).plan(image=b"x")
    assert sleeps == [0.25, 0.5]


@pytest.mark.parametrize(
    "response",
    [
        _problem(504, "timeout"),
        _problem(500, "internal_error"),
        _problem(422, "invalid_parameter"),
        _problem(400, "malformed_request", **{"Retry-After": "1"}),
    ],
)
def test_other_failures_are_not_retried(sleeps: list[float], response: httpx.Response) -> None:
    script = Script(response, httpx.Response(200, json=_answer()))
    with pytest.raises(ServiceError) as info:
        _client(script).plan(image=b"x")
    assert script.calls == 1 and sleeps == []
    assert info.value.status == response.status_code


def test_connection_errors_are_retried(sleeps: list[float]) -> None:
    script = Script(httpx.ConnectError("refused"), httpx.Response(200, json=_answer()))
    result = _client(script, backoff=0.1).plan(image=b"x")
    assert result.search.boundary_points == _answer()["search"]["boundary_points"]
    assert script.calls == 2 and sleeps == [0.1]


def test_a_read_timeout_is_not_retried(sleeps: list[float]) -> None:
    # The service may still be computing: the caller decides, not the client.
    script = Script(httpx.ReadTimeout("slow"), httpx.Response(200, json=_answer()))
    with pytest.raises(httpx.ReadTimeout):
        _client(script).plan(image=b"x")
    assert script.calls == 1


def test_a_non_problem_error_page(sleeps: list[float]) -> None:
    script = Script(httpx.Response(502, text="<html>Bad Gateway</html>"))
    with pytest.raises(ServiceError) as info:
        _client(script).plan(image=b"x")
    assert (info.value.code, info.value.status) == ("http_502", 502)
    assert "Bad Gateway" in info.value.detail


def test_async_retries(monkeypatch: pytest.MonkeyPatch) -> None:
    import asyncio

    waited: list[float] = []

    async def fake_sleep(s: float) -> None:
        waited.append(s)

    monkeypatch.setattr("dualgrasp.client.asyncio.sleep", fake_sleep)
    script = Script(
        _problem(503, "queue_full", **{"Retry-After": "3"}), httpx.Response(200, json=_answer())
    )

    async def run() -> dualgrasp.GraspResult:
        async with AsyncClient("http://svc", transport=httpx.MockTransport(script)) as c:
            return await c.plan(image=b"x")

    result = asyncio.run(run())
    assert result.search.boundary_points == _answer()["search"]["boundary_points"]
    assert waited == [3.0] and script.calls == 2


