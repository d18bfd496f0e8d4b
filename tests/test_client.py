"""``dualgrasp.client`` against a live ``python -m service``, and its retry rules.

The live tests compare the client's rebuilt :class:`GraspResult` with the library run in
this process on the same input: one model on both sides of the wire.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest

import dualgrasp
from dualgrasp import Calibration, GraspParams, result_to_dict
from dualgrasp.client import AsyncClient, Client, ServiceError
from tests import plate_scenes, scenes, shapes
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
                          tuple(map(float, c.dual)), int(c.sign), region=c.region)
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


@cache
def _answer_json() -> str:
    return json.dumps(result_to_dict(dualgrasp.plan_grasp_from_boundary(ellipse_boundary())))


def _answer() -> dict[str, Any]:
    out: dict[str, Any] = json.loads(_answer_json())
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


# ---------------------------------- the retry rules, for both clients, status by status
# Each rule is played on the sync and the async client alike: a scripted transport, the
# waits recorded instead of slept, the clock fixed.
NOW = 1_900_000_000.0  # a fixed "now" (s since the epoch) for HTTP-date Retry-After
#: What may be retried: 503 (busy, a worker restarting, stopping). Everything else an
#: answer says is final (a refused request is refused again).
RETRIED = (503,)
NOT_RETRIED = (400, 401, 403, 404, 405, 408, 409, 413, 415, 422, 429, 500, 501, 502, 504)


def _play(kind: str, script: Script, monkeypatch: pytest.MonkeyPatch, **kw: Any) -> Any:
    """Run one ``plan`` on the ``kind`` ("sync" or "async") client over ``script``:
    ``(outcome, waits)``, the outcome the result or the ServiceError raised."""
    waits: list[float] = []
    monkeypatch.setattr("dualgrasp.client.time.time", lambda: NOW)
    transport = httpx.MockTransport(script)
    if kind == "sync":
        monkeypatch.setattr("dualgrasp.client.time.sleep", waits.append)
        try:
            with Client("http://svc", transport=transport, **kw) as c:
                return c.plan(image=b"x"), waits
        except ServiceError as exc:
            return exc, waits

    async def fake_sleep(seconds: float) -> None:
        waits.append(seconds)

    monkeypatch.setattr("dualgrasp.client.asyncio.sleep", fake_sleep)

    async def run() -> Any:
        async with AsyncClient("http://svc", transport=transport, **kw) as c:
            return await c.plan(image=b"x")

    import asyncio

    try:
        return asyncio.run(run()), waits
    except ServiceError as exc:
        return exc, waits


BOTH = pytest.mark.parametrize("kind", ["sync", "async"])


def _http_date(offset_s: float) -> str:
    import email.utils

    return email.utils.formatdate(NOW + offset_s, usegmt=True)


@BOTH
@pytest.mark.parametrize(
    ("retry_after", "waited"),
    [
        ("7", 7.0),  # delta-seconds
        ("0", 0.0),
        (_http_date(12.0), 12.0),  # a date in the future: until then
        (_http_date(-40.0), 0.0),  # a date in the past: at once
        (_http_date(3600.0), 30.0),  # far in the future: max_retry_wait (30 s by default)
        ("soon", 0.5),  # unreadable: the backoff
    ],
    ids=["seconds", "zero", "date-future", "date-past", "date-far", "unreadable"],
)
def test_retry_after_as_seconds_and_as_http_dates(
    kind: str, retry_after: str, waited: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    script = Script(
        _problem(503, "queue_full", **{"Retry-After": retry_after}),
        httpx.Response(200, json=_answer()),
    )
    # max_retry_wait as documented by default: 30 s
    outcome, waits = _play(kind, script, monkeypatch, backoff=0.5)
    assert isinstance(outcome, dualgrasp.GraspResult)
    assert script.calls == 2
    assert waits == [pytest.approx(waited, abs=1e-6)]


@BOTH
@pytest.mark.parametrize("status", RETRIED)
def test_a_status_that_may_be_retried_is_retried_up_to_retries(
    kind: str, status: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    script = Script(_problem(status, "queue_full"))
    outcome, waits = _play(kind, script, monkeypatch, retries=3, backoff=0.1)
    assert isinstance(outcome, ServiceError) and outcome.status == status
    assert script.calls == 4 and waits == pytest.approx([0.1, 0.2, 0.4])


@BOTH
@pytest.mark.parametrize("status", NOT_RETRIED)
def test_a_status_that_must_not_be_retried_is_sent_once(
    kind: str, status: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A Retry-After on a refusal changes nothing: the request was refused for its content.
    script = Script(
        _problem(status, f"code_{status}", **{"Retry-After": "1"}),
        httpx.Response(200, json=_answer()),
    )
    outcome, waits = _play(kind, script, monkeypatch, retries=3)
    assert isinstance(outcome, ServiceError) and outcome.status == status
    assert script.calls == 1 and waits == []


@BOTH
@pytest.mark.parametrize("retries", [0, 1, 3])
def test_connection_errors_are_retried_exactly_retries_times(
    kind: str, retries: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    refused = [httpx.ConnectError("refused")] * (retries + 3)
    script = Script(*refused, httpx.Response(200, json=_answer()))
    outcome, waits = _play(kind, script, monkeypatch, retries=retries, backoff=0.1)
    assert isinstance(outcome, ServiceError) and outcome.code == "connection_error"
    assert outcome.status is None
    assert script.calls == retries + 1
    assert waits == pytest.approx([0.1 * 2**k for k in range(retries)])
    # ... and as many failures as retries still end in the answer.
    script = Script(*refused[:retries], httpx.Response(200, json=_answer()))
    outcome, waits = _play(kind, script, monkeypatch, retries=retries, backoff=0.1)
    assert isinstance(outcome, dualgrasp.GraspResult)
    assert script.calls == retries + 1 and len(waits) == retries


@BOTH
def test_connection_errors_and_503_share_one_count(
    kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    steps = [
        httpx.ConnectError("refused"),
        _problem(503, "worker_lost", **{"Retry-After": "2"}),
        httpx.RemoteProtocolError("dropped"),
    ]
    script = Script(*steps, httpx.Response(200, json=_answer()))
    outcome, waits = _play(kind, script, monkeypatch, retries=3, backoff=0.25)
    assert isinstance(outcome, dualgrasp.GraspResult)
    assert script.calls == 4 and waits == pytest.approx([0.25, 2.0, 1.0])
    script = Script(*steps, httpx.Response(200, json=_answer()))
    outcome, _ = _play(kind, script, monkeypatch, retries=2, backoff=0.25)
    assert isinstance(outcome, ServiceError) and outcome.code == "connection_error"
    assert script.calls == 3


# ------------------------------------------- one model on both sides: every kind of result


@cache
def _tray_png() -> bytes:
    img, _, _ = scenes.tray()
    return scenes.encode_png(img)


@cache
def _tray_all() -> dualgrasp.GraspResult:
    return dualgrasp.plan_grasp_from_image(_tray_png(), GraspParams(objects="all"))


def _roi_through_big_rectangle() -> tuple[int, int, int, int]:
    """A work area whose left edge cuts the tray's big rectangle (id 4) in two."""
    x, y, w, h = _tray_all().objects[4].bbox
    return x + w // 2, y - 30, w, h + 60


def _roi_around_big_rectangle() -> tuple[int, int, int, int]:
    x, y, w, h = _tray_all().objects[4].bbox
    return x - 30, y - 30, w + 60, h + 60


H_PLATE = plate_scenes.picture_to_plane()
BARREL = -0.2


def _results_of_every_kind() -> dict[str, Callable[[], dualgrasp.GraspResult]]:
    image = dualgrasp.plan_grasp_from_image
    points = dualgrasp.plan_grasp_from_boundary
    cut_only = scenes.render([scenes.half_out(shapes.rectangle(), "left")], (400, 400))
    plate = plate_scenes.l_plate()
    return {
        "part": lambda: image(encode(part_image(300))),
        "part, paper, mm_per_px": lambda: image(
            encode(part_image(300)),
            GraspParams(profile="paper", calibration=Calibration(mm_per_px=0.2)),
        ),
        "tray, largest": lambda: image(_tray_png()),
        "tray, all": _tray_all,
        "tray, all, truncated allow": lambda: image(
            _tray_png(), GraspParams(objects="all", truncated="allow")
        ),
        "tray, all, max_objects": lambda: image(
            _tray_png(), GraspParams(objects="all", max_objects=4)
        ),
        "tray, all, mm_per_px": lambda: image(
            _tray_png(), GraspParams(objects="all", calibration=Calibration(mm_per_px=0.25))
        ),
        "tray, roi cutting the part": lambda: image(_tray_png(), roi=_roi_through_big_rectangle()),
        "tray, roi around a part": lambda: image(_tray_png(), roi=_roi_around_big_rectangle()),
        "tray, roi, all, truncated allow": lambda: image(
            _tray_png(),
            GraspParams(objects="all", truncated="allow"),
            roi=_roi_through_big_rectangle(),
        ),
        "only a cut part": lambda: image(scenes.encode_png(cut_only)),
        "boundary": lambda: points(ellipse_boundary()),
        "boundary, floor": lambda: points(
            ellipse_boundary(), GraspParams(profile="paper", min_quality=0.99)
        ),
        "boundary, mm_per_px": lambda: points(
            ellipse_boundary(), GraspParams(calibration=Calibration(mm_per_px=0.5))
        ),
        "boundary reversed, mm_per_px": lambda: points(
            ellipse_boundary()[::-1], GraspParams(calibration=Calibration(mm_per_px=0.5))
        ),
        "plate, homography": lambda: image(
            plate_scenes.render(plate), GraspParams(calibration=Calibration(homography=H_PLATE))
        ),
        "plate, camera model": lambda: image(
            plate_scenes.render(plate, k1=BARREL),
            GraspParams(
                calibration=Calibration(
                    homography=H_PLATE,
                    camera_matrix=plate_scenes.CAMERA,
                    dist_coeffs=(BARREL, 0.0, 0.0, 0.0),
                )
            ),
        ),
        "plate, named calibration, all": lambda: image(
            plate_scenes.render(plate_scenes.gear_plate()),
            GraspParams(objects="all", calibration=Calibration(homography=H_PLATE, name="cell-1")),
        ),
        "plates, homography with its picture size, all": lambda: image(
            plate_scenes.render(
                plate_scenes.tray_plates()[0], others=plate_scenes.tray_plates()[1:]
            ),
            GraspParams(
                objects="all",
                calibration=Calibration(
                    homography=H_PLATE, image_size=(plate_scenes.WIDTH, plate_scenes.HEIGHT)
                ),
            ),
        ),
    }


KINDS = _results_of_every_kind()


@cache
def _result(kind: str) -> dualgrasp.GraspResult:
    return KINDS[kind]()


def _check_kind(kind: str, r: dualgrasp.GraspResult) -> None:
    """The case is what its name says (so the round trip is tested on that kind)."""
    codes = [p.reason_code for p in r.object_results]
    calibrated = "mm_per_px" in kind or "homography" in kind or "calibration" in kind
    calibrated = calibrated or "camera" in kind
    assert (r.params.calibration is not None) == calibrated
    if calibrated and r.found:
        assert r.plane is not None
        assert all(c.world_point is not None and c.world_normal is not None for c in r.contacts)
    assert r.boundary.orientation_reversed == ("reversed" in kind)
    if kind.startswith("boundary"):
        assert r.object is None and r.objects == ()
    else:
        assert r.object is not None and r.objects
    if kind.startswith("tray"):
        assert len(r.objects) > 1 or "roi" in kind
    if ", all" in kind:
        assert len(r.object_results) == len(r.objects)
        assert all("found" in e for e in result_to_dict(r)["objects"])
        assert any(res.found for res in r.object_results) or "roi" in kind
    if kind in ("tray, all", "tray, all, mm_per_px"):
        assert "part_truncated" in codes
    if kind == "tray, all, truncated allow":
        assert "part_truncated" not in codes and any(p.touches_border for p in r.objects)
    if kind == "tray, all, max_objects":
        assert r.objects_truncated and len(r.objects) == 4
    if kind in ("tray, roi cutting the part", "only a cut part"):
        assert r.object is not None and r.object.touches_border
        assert not r.found and r.reason_code == "part_truncated"
    if kind == "tray, roi, all, truncated allow":
        # planned on its visible boundary (three sides of a rectangle: no closure but
        # the noise's)
        assert r.object is not None and r.object.cut_edges == ("left",)
        assert r.reason_code == "not_significant" and r.search.candidates > 0
    if kind == "tray, roi around a part":
        assert r.work_area is not None and r.work_area[0] > 0 and r.found
    if kind == "boundary, floor":
        assert not r.found and r.reason_code == "below_quality_floor"
    if "camera" in kind:
        assert r.params.calibration is not None and r.params.calibration.dist_coeffs
    if "named" in kind:
        assert r.params.calibration is not None and r.params.calibration.name == "cell-1"


def _json(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(json.dumps(d))
    return out


def _assert_same_grasp(rebuilt: dualgrasp.GraspResult, result: dualgrasp.GraspResult) -> None:
    assert rebuilt.found == result.found
    assert rebuilt.condition == result.condition
    assert rebuilt.contacts == result.contacts  # world_point and world_normal included
    assert rebuilt.quality == result.quality
    assert rebuilt.search == result.search
    assert rebuilt.reason == result.reason
    assert rebuilt.reason_code == result.reason_code


@pytest.mark.parametrize("dual_points", [False, True], ids=["plain", "dual_points"])
@pytest.mark.parametrize("kind", list(KINDS))
def test_round_trip_of_every_kind_of_result(kind: str, dual_points: bool) -> None:
    result = _result(kind)
    _check_kind(kind, result)
    d = _json(result_to_dict(result, include_dual_points=dual_points))
    rebuilt = dualgrasp.result_from_dict(d)
    assert result_to_dict(rebuilt, include_dual_points=dual_points) == d
    # ... and the rebuilt dataclasses are the planner's own, value for value.
    _assert_same_grasp(rebuilt, result)
    assert rebuilt.center_of_mass == result.center_of_mass
    assert rebuilt.params == result.params  # the calibration is a Calibration again
    assert rebuilt.object == result.object
    assert rebuilt.objects == result.objects
    assert rebuilt.objects_truncated == result.objects_truncated
    assert len(rebuilt.object_results) == len(result.object_results)
    for mine, theirs in zip(rebuilt.object_results, result.object_results, strict=True):
        _assert_same_grasp(mine, theirs)
        # Every part as the planned one: the centre it was planned about, and its plane.
        assert mine.center_of_mass == theirs.center_of_mass
        assert (mine.plane is None) == (theirs.plane is None)
        if theirs.plane is not None:
            assert mine.plane is not None
            assert mine.plane.center_of_mass == theirs.plane.center_of_mass
            assert mine.plane.calibration == theirs.plane.calibration
    assert (rebuilt.plane is None) == (result.plane is None)
    if result.plane is not None:
        assert rebuilt.plane is not None
        assert rebuilt.plane.calibration == result.params.calibration
        assert rebuilt.plane.center_of_mass == result.plane.center_of_mass
        assert rebuilt.plane.exact_scale == result.plane.exact_scale
        for c in rebuilt.contacts:
            assert tuple(rebuilt.plane.boundary.points[c.index]) == c.world_point
    if dual_points:
        np.testing.assert_array_equal(rebuilt.candidates.index, result.candidates.index)
        np.testing.assert_array_equal(rebuilt.candidates.sign, result.candidates.sign)
    else:
        assert len(rebuilt.candidates) == 0


@pytest.mark.parametrize("dual_points", [False, True], ids=["plain", "dual_points"])
@pytest.mark.parametrize("kind", list(KINDS))
def test_every_field_of_every_kind_comes_back_by_value(kind: str, dual_points: bool) -> None:
    # Field by field (tests.test_serialize.assert_same_by_value, which fails on a field
    # it does not know): camera models, named calibrations, work areas and cut parts too.
    from tests.test_serialize import assert_same_by_value

    result = _result(kind)
    rebuilt = dualgrasp.result_from_dict(
        _json(result_to_dict(result, include_dual_points=dual_points))
    )
    checked = assert_same_by_value(rebuilt, result, top=True)
    assert checked == {f.name for f in dataclasses.fields(dualgrasp.GraspResult)}


def test_newer_members_are_ignored_inside_parts_contacts_and_the_calibration() -> None:
    d = _json(result_to_dict(_result("tray, all, mm_per_px")))
    newer = json.loads(json.dumps(d))
    newer["object"]["shape_class"] = "round"
    for entry in newer["objects"]:
        entry["new_measure"] = 1.5
    found = next(e for e in newer["objects"] if e["found"])
    found["contacts"][0]["world"]["z"] = 3.0
    found["contacts"][0]["force_limit"] = 2.0
    newer["contacts"][0]["world"]["z"] = 3.0
    newer["params"]["calibration"]["reprojection_error_px"] = 0.3
    newer["frame_id"] = "cell-1"
    assert result_to_dict(dualgrasp.result_from_dict(newer)) == d


def test_the_calibration_comes_back_typed() -> None:
    result = _result("plate, camera model")
    rebuilt = dualgrasp.result_from_dict(_json(result_to_dict(result)))
    cal = rebuilt.params.calibration
    assert isinstance(cal, Calibration) and cal == result.params.calibration
    # The rebuilt calibration maps as the original does: a world point back to its pixel.
    c = rebuilt.contacts[0]
    assert c.world_point is not None
    np.testing.assert_allclose(cal.to_picture([c.world_point])[0], c.point, atol=1e-6)


def test_client_returns_the_parts_and_world_points(client: Client) -> None:
    params = GraspParams(objects="all", calibration=Calibration(mm_per_px=0.25))
    local = dualgrasp.plan_grasp_from_image(_tray_png(), params)
    remote = client.plan(image=_tray_png(), objects="all", mm_per_px=0.25)
    assert _without_timings(result_to_dict(remote)) == _without_timings(result_to_dict(local))
    assert remote.object == local.object and remote.object is not None
    assert remote.objects == local.objects and len(remote.objects) == 11
    assert [r.reason_code for r in remote.object_results] == [
        r.reason_code for r in local.object_results
    ]
    assert remote.params == local.params
    assert remote.found and remote.contacts == local.contacts
    for c in remote.contacts:
        assert c.world_point is not None
        assert c.world_point == pytest.approx((0.25 * c.point[0], 0.25 * c.point[1]))
    assert remote.plane is not None and local.plane is not None
    assert remote.plane.center_of_mass == local.plane.center_of_mass


def test_client_gives_every_part_of_a_tilted_tray_its_plane(client: Client) -> None:
    first, *others = plate_scenes.tray_plates()
    png = plate_scenes.render(first, others=tuple(others))
    local = dualgrasp.plan_grasp_from_image(
        png, GraspParams(objects="all", calibration=Calibration(homography=H_PLATE))
    )
    remote = client.plan(image=png, objects="all", homography=H_PLATE)
    assert _without_timings(result_to_dict(remote)) == _without_timings(result_to_dict(local))
    assert len(remote.object_results) == 3
    for mine, theirs in zip(remote.object_results, local.object_results, strict=True):
        assert mine.found and theirs.plane is not None and mine.plane is not None
        assert mine.plane.center_of_mass == theirs.plane.center_of_mass
        assert mine.center_of_mass == theirs.center_of_mass
        assert all(c.world_point is not None for c in mine.contacts)


def test_client_with_a_homography_gives_the_librarys_plate_grasp(client: Client) -> None:
    png = plate_scenes.render(plate_scenes.l_plate())
    local = dualgrasp.plan_grasp_from_image(
        png, GraspParams(calibration=Calibration(homography=H_PLATE))
    )
    remote = client.plan(image=png, homography=H_PLATE, include_dual_points=True)
    expected = result_to_dict(local, include_dual_points=True)
    got = result_to_dict(remote, include_dual_points=True)
    assert _without_timings(got) == _without_timings(expected)
    assert remote.found and remote.contacts == local.contacts
    assert all(c.world_point is not None for c in remote.contacts)
    assert remote.object == local.object


# ---------------------------------------------------------------- mask and calibrate


def _two_parts() -> tuple[bytes, np.ndarray]:
    """The part beside a brighter, bigger slab, and a mask of the part alone."""
    image = np.full((300, 460), 30, np.uint8)
    image[:, :300] = part_image(300)
    mask = image[:, :300] > 100
    image[20:280, 320:450] = 250  # the largest part, planned when nothing says otherwise
    full = np.zeros(image.shape, bool)
    full[:, :300] = mask
    return encode(image), full


def test_mask_is_sent_as_a_file_beside_the_image(client: Client, tmp_path: Path) -> None:
    data, mask = _two_parts()
    mask_png = encode(mask.astype(np.uint8) * 255)
    local = _without_timings(result_to_dict(dualgrasp.plan_grasp_from_image(data, mask=mask_png)))
    unmasked = _without_timings(result_to_dict(dualgrasp.plan_grasp_from_image(data)))
    assert local["found"] and local["object"] != unmasked["object"]  # the mask decides
    path = tmp_path / "mask.png"
    path.write_bytes(mask_png)
    for given in (path, mask_png, mask, mask.astype(np.uint8) * 255):
        remote = client.plan(image=data, mask=given)
        assert _without_timings(result_to_dict(remote)) == local, type(given)
    # A mask alone is planned as the picture.
    alone = client.plan(mask=mask_png)
    expected = dualgrasp.plan_grasp_from_image(mask_png)
    assert _without_timings(result_to_dict(alone)) == _without_timings(result_to_dict(expected))
    with pytest.raises(ValueError, match="exactly one"):
        client.plan(boundary=ellipse_boundary(), mask=mask_png)


def test_calibrate_gives_the_librarys_calibration(client: Client) -> None:
    board = plate_scenes.render_chessboard()
    local = dualgrasp.calibrate_chessboard(board, (9, 6), 20.0, note="cell 7")
    assert client.calibrate(board, inner_corners=(9, 6), square_mm=20.0, note="cell 7") == local
    assert client.calibrate(board, inner_corners="9x6", square_mm=20).keys() == local.keys()
    with pytest.raises(ServiceError) as info:
        client.calibrate(encode(part_image(300)), inner_corners=(9, 6), square_mm=20.0)
    assert info.value.code == "no_chessboard" and info.value.status == 422


@pytest.mark.anyio
async def test_async_mask_and_calibrate(server: LiveServer) -> None:
    data, mask = _two_parts()
    board = plate_scenes.render_chessboard()
    async with AsyncClient(server.url, api_key=KEY) as c:
        remote = await c.plan(image=data, mask=mask)
        png = await c.overlay(image=data, mask=mask)
        cal = await c.calibrate(board, inner_corners=(9, 6), square_mm=20.0)
    local = dualgrasp.plan_grasp_from_image(data, mask=encode(mask.astype(np.uint8) * 255))
    assert _without_timings(result_to_dict(remote)) == _without_timings(result_to_dict(local))
    assert png.startswith(b"\x89PNG")
    assert cal == dualgrasp.calibrate_chessboard(board, (9, 6), 20.0)


def test_cell_constraints_reach_the_planner(client: Client) -> None:
    """keep_out (rectangles and polygons), max_span and min_region."""
    data = encode(part_image(300))
    zones = [(20.0, 20.0, 60.0, 40.0), [(200.0, 220.0), (280.0, 220.0), (240.0, 290.0)]]
    params = GraspParams(keep_out=zones, max_span=250.0, min_region=2.0)  # type: ignore[arg-type]
    remote = client.plan(data, keep_out=zones, max_span=250.0, min_region=2.0)
    local = dualgrasp.plan_grasp_from_image(data, params)
    assert remote.params == local.params
    assert _without_timings(result_to_dict(remote)) == _without_timings(result_to_dict(local))


@BOTH
def test_the_default_backoff_is_half_a_second_doubling_for_three_retries(
    kind: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """As documented (``retries=3``, ``backoff=0.5``): without a Retry-After, the waits
    are 0.5, 1 and 2 s, then the error is raised."""
    script = Script(_problem(503, "not_ready"))
    outcome, waits = _play(kind, script, monkeypatch)
    assert isinstance(outcome, ServiceError) and outcome.status == 503
    assert waits == [0.5, 1.0, 2.0] and script.calls == 4
