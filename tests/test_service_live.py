"""A real ``python -m service`` on a loopback port: pool, signals, limits on real sockets.

The slow job is a valid boundary, large enough to keep a worker busy (calibrated in
:func:`tests.service_support.slow_boundary`); no test hook exists in the service.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.service_support import (
    ROOT,
    SLOW_LIMITS,
    SLOW_QUERY,
    WAIT_S,
    LiveServer,
    ellipse_boundary,
    encode,
    part_image,
    slow_boundary,
)

pytest_plugins = ["tests.service_fixtures"]

Start = Callable[..., LiveServer]
SMALL = {"boundary": ellipse_boundary()}
JSON_HEADERS = {"content-type": "application/json"}


class Background:
    """One request in a thread, so the test can act while it is in flight."""

    def __init__(self, server: LiveServer, body: bytes) -> None:
        self.response: httpx.Response | None = None
        self.error: BaseException | None = None

        def run() -> None:
            try:
                with server.client() as c:
                    self.response = c.post(
                        "/v1/grasp", content=body, headers=JSON_HEADERS, params=SLOW_QUERY
                    )
            except BaseException as exc:  # reported by result()
                self.error = exc

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def result(self) -> httpx.Response:
        self.thread.join(WAIT_S)
        assert not self.thread.is_alive(), "request did not finish"
        assert self.error is None, self.error
        assert self.response is not None
        return self.response


def busy(server: LiveServer, n: int = 1) -> Callable[[], bool]:
    return lambda: server.metric("dualgrasp_pool_workers_busy") >= n


def assert_problem(r: httpx.Response, status: int, code: str) -> None:
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json"
    assert r.json()["code"] == code


@pytest.fixture(scope="module")
def slow() -> tuple[bytes, float]:
    return slow_boundary()


def test_worker_killed_while_busy_costs_only_its_request(
    live_server: Start, slow: tuple[bytes, float]
) -> None:
    server = live_server(**SLOW_LIMITS)
    (victim,) = server.worker_pids()
    job = Background(server, slow[0])
    server.wait_until(busy(server), "the worker to be busy")
    os.kill(victim, signal.SIGKILL)
    r = job.result()
    assert_problem(r, 503, "worker_lost")
    assert int(r.headers["retry-after"]) >= 1
    with server.client() as c:
        r = c.post("/v1/grasp", json=SMALL)
    assert r.status_code == 200, r.text
    assert r.json()["found"] is True
    assert server.metric('dualgrasp_pool_restarts_total{reason="died"}') == 1
    (replacement,) = server.worker_pids()
    assert replacement != victim


def test_idle_worker_killed_is_replaced_before_anyone_notices(live_server: Start) -> None:
    server = live_server(DUALGRASP_WORKERS="2")
    pids = server.worker_pids()
    assert len(pids) == 2
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    with server.client() as c:
        for _ in range(4):
            r = c.post("/v1/grasp", json=SMALL)
            assert r.status_code == 200, r.text
    assert server.metric('dualgrasp_pool_restarts_total{reason="died"}') == 2
    assert set(server.worker_pids()).isdisjoint(pids)


def test_computation_past_the_time_limit_is_504_and_the_worker_replaced(
    live_server: Start, slow: tuple[bytes, float]
) -> None:
    body, seconds = slow
    limit = max(0.05, seconds / 5)
    server = live_server(**{**SLOW_LIMITS, "DUALGRASP_TIMEOUT_S": f"{limit:.3f}"})
    (stuck,) = server.worker_pids()
    with server.client() as c:
        start = time.monotonic()
        r = c.post("/v1/grasp", content=body, headers=JSON_HEADERS, params=SLOW_QUERY)
        elapsed = time.monotonic() - start
        assert_problem(r, 504, "timeout")
        assert elapsed < seconds, "the request was not cut at the limit"
        r = c.post("/v1/grasp", json=SMALL)
        assert r.status_code == 200, r.text
    assert server.metric('dualgrasp_pool_restarts_total{reason="timeout"}') == 1
    assert stuck not in server.worker_pids()
    server.wait_until(lambda: not Path(f"/proc/{stuck}").exists(), "the stuck worker to be reaped")


def test_full_queue_is_refused_at_once_and_operations_stay_open(
    live_server: Start, slow: tuple[bytes, float]
) -> None:
    server = live_server(DUALGRASP_QUEUE_SIZE="1", **SLOW_LIMITS)
    first = Background(server, slow[0])
    server.wait_until(busy(server), "the worker to be busy")
    queued = Background(server, json.dumps(SMALL).encode())
    server.wait_until(
        lambda: server.metric("dualgrasp_pool_queue_depth") == 1, "a request to queue"
    )
    with server.client() as c:
        r = c.post("/v1/grasp", json=SMALL)
        assert_problem(r, 503, "queue_full")
        assert int(r.headers["retry-after"]) >= 1
        assert_problem(c.get("/readyz"), 503, "not_ready")
        assert c.get("/healthz").status_code == 200
        assert c.get("/metrics").status_code == 200
    assert first.result().status_code == 200
    assert queued.result().status_code == 200
    with server.client() as c:
        assert c.get("/readyz").status_code == 200


def test_sigterm_lets_the_request_in_flight_finish_then_exits_0(
    live_server: Start, slow: tuple[bytes, float]
) -> None:
    server = live_server(**SLOW_LIMITS)
    workers = server.worker_pids()
    job = Background(server, slow[0])
    server.wait_until(busy(server), "the worker to be busy")
    server.proc.send_signal(signal.SIGTERM)
    r = job.result()
    assert r.status_code == 200, r.text
    assert r.json()["found"] is True
    assert server.proc.wait(WAIT_S) == 0
    with pytest.raises(httpx.TransportError):
        httpx.get(server.url + "/healthz", timeout=2)
    deadline = time.monotonic() + WAIT_S
    while any(Path(f"/proc/{pid}").exists() for pid in workers):
        assert time.monotonic() < deadline, "worker processes outlived the server"
        time.sleep(0.02)
    log = server.log_lines()
    assert any(line.get("msg", "").startswith("Finished server process") for line in log)


def test_body_limit_on_the_wire(shared_live_server: LiveServer) -> None:
    server = shared_live_server
    big = encode(part_image(600), ".bmp")
    assert len(big) > 100_000
    with server.client() as c:
        # Declared length over the limit: answered from the headers.
        r = c.post("/v1/grasp", content=big, headers={"content-type": "image/bmp"})
        assert_problem(r, 413, "body_too_large")

        assert c.post("/v1/grasp", json=SMALL).status_code == 200


@pytest.mark.parametrize("kind", ["raw", "multipart"])
def test_body_limit_is_enforced_while_streaming(shared_live_server: LiveServer, kind: str) -> None:
    """A chunked body that has crossed the limit is answered 413 while the client is still
    sending it (the test never finishes the body: waiting for its end would hang)."""
    server = shared_live_server
    if kind == "raw":
        content_type = b"image/bmp"
        head = b""
    else:
        content_type = b"multipart/form-data; boundary=zzz"
        head = b'--zzz\r\nContent-Disposition: form-data; name="image"; filename="a.bmp"\r\n\r\n'
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as s:
        s.sendall(
            b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Type: " + content_type + b"\r\n"
            b"Transfer-Encoding: chunked\r\n\r\n"
        )
        payload = head + b"\0" * 150_000  # over the limit, and the body goes on
        for i in range(0, len(payload), 10_000):
            piece = payload[i : i + 10_000]
            s.sendall(b"%x\r\n%s\r\n" % (len(piece), piece))
        reply = b""
        while b"\r\n\r\n" not in reply or not reply.rstrip().endswith(b"}"):
            data = s.recv(65536)  # times out (test fails) if the server waits for the end
            if not data:
                break
            reply += data
    assert reply.startswith(b"HTTP/1.1 413"), reply[:200]
    assert b"application/problem+json" in reply
    assert b'"code":"body_too_large"' in reply


def test_malformed_content_length_is_400(shared_live_server: LiveServer) -> None:
    server = shared_live_server
    with socket.create_connection(("127.0.0.1", server.port), timeout=WAIT_S) as s:
        s.sendall(
            b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n"
            b"Content-Length: 12abc\r\n\r\n"
        )
        reply = s.recv(65536)
    # uvicorn's HTTP parser rejects it before the app; either way a 400 and no crash.
    assert reply.startswith(b"HTTP/1.1 400")
    with server.client() as c:
        assert c.get("/readyz").status_code == 200


def test_one_json_access_line_per_request(shared_live_server: LiveServer) -> None:
    server = shared_live_server
    with server.client() as c:
        ok = c.post("/v1/grasp", json=SMALL, headers={"x-request-id": "cell-3.req-9"})
        bad = c.post("/v1/grasp?neighbors=3", json=SMALL)
    assert ok.headers["x-request-id"] == "cell-3.req-9"

    def access() -> list[dict[str, Any]]:
        return [line for line in server.log_lines() if line.get("logger") == "dualgrasp.access"]

    server.wait_until(
        lambda: bad.headers["x-request-id"] in {line["request_id"] for line in access()},
        "the access lines",
    )
    lines = {line["request_id"]: line for line in access()}
    line = lines["cell-3.req-9"]
    assert line["route"] == "/v1/grasp" and line["method"] == "POST" and line["status"] == 200
    assert line["tested"] == ok.json()["search"]["tested"]
    assert line["found"] is True
    assert line["duration_ms"] > 0
    bad_line = lines[bad.headers["x-request-id"]]
    assert bad_line["status"] == 422 and bad_line["code"] == "invalid_parameter"
    assert sum(1 for line in access() if line["request_id"] == ok.headers["x-request-id"]) == 1
    # uvicorn's own access log is off: no plain-text request lines.
    assert not any("POST /v1/grasp HTTP" in json.dumps(line) for line in server.log_lines())


def test_uvicorn_cli_serves_the_same_app(tmp_path: Path) -> None:
    import subprocess
    import sys

    from tests.service_support import free_port

    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGRASP_")}
    env["DUALGRASP_WORKERS"] = "1"
    log = open(tmp_path / "uvicorn.log", "wb")  # noqa: SIM115 - closed below
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "uvicorn",
            "service.app:app",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
        ],
        cwd=ROOT,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        server = LiveServer(proc, port, tmp_path / "uvicorn.log")
        server.wait_until(
            lambda: _get(server.url + "/readyz") == 200, "uvicorn service.app:app to be ready"
        )
        with server.client() as c:
            r = c.post("/v1/grasp", json=SMALL)
        assert r.status_code == 200
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(WAIT_S)
        log.close()


def _get(url: str) -> int:
    try:
        return httpx.get(url, timeout=1).status_code
    except httpx.TransportError:
        return 0
