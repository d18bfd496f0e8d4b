"""A real ``python -m service`` on a loopback port: pool, signals, limits on real sockets.

Fault tests control their own timing with test-held jobs (``DUALGRASP_TEST_HOLD_DIR``,
:class:`tests.service_support.Hold`): a held request keeps its worker until the test lets
it go, so a kill, a stop or a full queue always meets a job that is still running, however
loaded the machine is.
"""

from __future__ import annotations

import contextlib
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
    WAIT_S,
    Hold,
    LiveServer,
    ellipse_boundary,
    encode,
    part_image,
)

pytest_plugins = ["tests.service_fixtures"]

Start = Callable[..., LiveServer]
SMALL = {"boundary": ellipse_boundary()}
SMALL_BODY = json.dumps(SMALL).encode()
JSON_HEADERS = {"content-type": "application/json"}


class Background:
    """One request in a thread, so the test can act while it is in flight."""

    def __init__(self, server: LiveServer, hold: Hold | None = None) -> None:
        self.response: httpx.Response | None = None
        self.error: BaseException | None = None
        self.answered_at = 0.0
        headers = {**JSON_HEADERS, **(hold.headers if hold else {})}

        def run() -> None:
            try:
                with server.client() as c:
                    self.response = c.post("/v1/grasp", content=SMALL_BODY, headers=headers)
                self.answered_at = time.monotonic()
            except BaseException as exc:  # reported by result()
                self.error = exc

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def done(self) -> bool:
        return not self.thread.is_alive()

    def result(self) -> httpx.Response:
        self.thread.join(WAIT_S)
        assert not self.thread.is_alive(), "request did not finish"
        assert self.error is None, self.error
        assert self.response is not None
        return self.response


def held(server: LiveServer) -> tuple[Hold, Background]:
    """A request that holds a worker, once a worker has it."""
    hold = server.hold()
    job = Background(server, hold)
    server.wait_until(hold.held, "the held job to reach a worker")
    return hold, job


def assert_problem(r: httpx.Response, status: int, code: str) -> None:
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json"
    assert r.json()["code"] == code


def assert_clean_log(server: LiveServer) -> None:
    """No traceback, unretrieved task or 500 in the server's log."""
    text = server.log_path.read_text(errors="replace")
    for bad in ("Traceback", "never retrieved", "Exception in ASGI", '"status": 500'):
        assert bad not in text, f"{bad!r} in the server log:\n{text[-3000:]}"


def test_worker_killed_while_busy_costs_only_its_request(live_server: Start) -> None:
    server = live_server()
    (victim,) = server.worker_pids()
    hold, job = held(server)
    assert hold.worker_pid() == victim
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


def test_a_hung_idle_worker_is_found_by_a_ping_not_by_a_request_timeout(
    live_server: Start,
) -> None:
    """Issue 19: after SIGSTOP of an idle worker the next request waited the whole
    computation limit for a 504, though it was never computed. The worker is pinged (it
    has been idle longer than PING_AFTER_S) and replaced before the request is sent."""
    from service.pool import PING_AFTER_S

    server = live_server(DUALGRASP_TIMEOUT_S="60")
    with server.client() as c:
        assert c.post("/v1/grasp", json=SMALL).status_code == 200
    (victim,) = server.worker_pids()
    os.kill(victim, signal.SIGSTOP)
    try:
        time.sleep(PING_AFTER_S + 0.1)  # idle for longer than that: it will be pinged
        with server.client() as c:
            r = c.post("/v1/grasp", json=SMALL)
            assert r.status_code == 200, r.text  # by the replacement, not a 504 after 60 s
            ready = c.get("/readyz").json()
        assert server.metric('dualgrasp_pool_restarts_total{reason="hung"}') == 1
        assert victim not in server.worker_pids()
        assert ready["workers"] == ready["workers_configured"] == 1 and not ready["degraded"]
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(victim, signal.SIGKILL)
    assert_clean_log(server)


def test_computation_past_the_time_limit_is_504_and_the_worker_replaced(
    live_server: Start,
) -> None:
    limit = 0.5
    server = live_server(DUALGRASP_TIMEOUT_S=str(limit))
    (stuck,) = server.worker_pids()
    hold = server.hold()  # never released: only the time limit ends it
    with server.client() as c:
        start = time.monotonic()
        r = c.post("/v1/grasp", content=SMALL_BODY, headers={**JSON_HEADERS, **hold.headers})
        elapsed = time.monotonic() - start
        assert_problem(r, 504, "timeout")
        assert hold.held()
        assert limit <= elapsed < limit + 10, elapsed
        r = c.post("/v1/grasp", json=SMALL)
        assert r.status_code == 200, r.text
    assert server.metric('dualgrasp_pool_restarts_total{reason="timeout"}') == 1
    assert stuck not in server.worker_pids()
    server.wait_until(lambda: not Path(f"/proc/{stuck}").exists(), "the stuck worker to be reaped")


def test_full_queue_is_refused_at_once_and_operations_stay_open(live_server: Start) -> None:
    server = live_server(DUALGRASP_QUEUE_SIZE="1")
    hold, first = held(server)
    queued = Background(server)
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
    assert not first.done() and not queued.done()
    hold.release()
    assert first.result().status_code == 200
    assert queued.result().status_code == 200
    with server.client() as c:
        assert c.get("/readyz").status_code == 200


def test_sigterm_lets_the_request_in_flight_finish_then_exits_0(live_server: Start) -> None:
    server = live_server()
    workers = server.worker_pids()
    hold, job = held(server)
    server.proc.send_signal(signal.SIGTERM)
    server.wait_until(
        lambda: any(line.get("msg") == "Shutting down" for line in server.log_lines()),
        "the server to start its shutdown",
    )
    assert not job.done()
    hold.release()
    r = job.result()
    assert r.status_code == 200, r.text
    assert r.json()["held"] == hold.token
    assert server.proc.wait(WAIT_S) == 0
    with pytest.raises(httpx.TransportError):
        httpx.get(server.url + "/healthz", timeout=2)
    deadline = time.monotonic() + WAIT_S
    while any(Path(f"/proc/{pid}").exists() for pid in workers):
        assert time.monotonic() < deadline, "worker processes outlived the server"
        time.sleep(0.02)
    log = server.log_lines()
    assert any(line.get("msg", "").startswith("Finished server process") for line in log)
    assert_clean_log(server)


def test_sigterm_answers_every_queued_request_at_once_and_finishes_the_running_one(
    live_server: Start,
) -> None:
    """Issue 11: 12 requests on one worker, SIGTERM: the 11 queued get 503 shutting_down
    (problem+json, Retry-After) without waiting for the grace; the running one finishes."""
    server = live_server(DUALGRASP_GRACEFUL_TIMEOUT_S="20")
    hold, running = held(server)
    queued = [Background(server) for _ in range(11)]
    server.wait_until(
        lambda: server.metric("dualgrasp_pool_queue_depth") == 11, "11 requests to queue"
    )
    signalled = time.monotonic()
    server.proc.send_signal(signal.SIGTERM)
    for job in queued:
        r = job.result()
        assert_problem(r, 503, "shutting_down")
        assert int(r.headers["retry-after"]) >= 1
        assert r.headers.get("connection") == "close"
        # Not at the end of the 20 s grace: well before it (the job is still held).
        assert job.answered_at - signalled < 10
    assert not running.done()
    hold.release()
    assert running.result().status_code == 200
    assert server.proc.wait(WAIT_S) == 0
    assert_clean_log(server)


def test_a_job_still_running_when_the_grace_ends_gets_503_not_500(live_server: Start) -> None:
    server = live_server(DUALGRASP_GRACEFUL_TIMEOUT_S="1")
    _hold, running = held(server)  # never released
    server.proc.send_signal(signal.SIGTERM)
    r = running.result()
    assert_problem(r, 503, "shutting_down")
    assert int(r.headers["retry-after"]) >= 1
    assert server.proc.wait(WAIT_S) == 0
    assert_clean_log(server)


def test_test_hold_setting_is_refused_off_loopback() -> None:
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGRASP_")}
    env.update(DUALGRASP_HOST="0.0.0.0", DUALGRASP_TEST_HOLD_DIR="/tmp")
    proc = subprocess.run(
        [sys.executable, "-m", "service"], cwd=ROOT, env=env, capture_output=True, timeout=60
    )
    assert proc.returncode == 2
    assert b"DUALGRASP_TEST_HOLD_DIR" in proc.stderr


def test_hold_header_is_an_ordinary_request_without_the_setting(
    shared_live_server: LiveServer,
) -> None:
    with shared_live_server.client() as c:
        r = c.post("/v1/grasp", json=SMALL, headers={"x-dualgrasp-test-hold": "x"})
    assert r.status_code == 200, r.text
    assert r.json()["found"] is True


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
