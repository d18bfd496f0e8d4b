"""Overload holes found by a fault and fuzz run (issue 11), each on a real server.

Bodies held at once are bounded (``DUALGRASP_MAX_INFLIGHT_BYTES``) and memory returns after
a burst; made-up methods do not grow the metrics; early refusals close the connection;
health probes stay out of the access log at ``info``; JSON logs carry no ANSI colours.
"""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import pytest

from tests.service_support import WAIT_S, LiveServer, ellipse_boundary

pytest_plugins = ["tests.service_fixtures"]

Start = Callable[..., LiveServer]
SMALL = {"boundary": ellipse_boundary()}


def raw_request(port: int, head: bytes, body: bytes = b"") -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=WAIT_S)
    s.sendall(head + body)
    return s


def read_reply(s: socket.socket) -> tuple[bytes, bool]:
    """The bytes the server sent, and whether it closed the connection after them."""
    data = b""
    closed = False
    s.settimeout(5)
    try:
        while True:
            chunk = s.recv(65536)
            if not chunk:
                closed = True
                break
            data += chunk
    except TimeoutError:
        pass
    except ConnectionResetError:
        closed = True
    return data, closed


def headers_of(reply: bytes) -> dict[str, str]:
    head = reply.split(b"\r\n\r\n", 1)[0].decode("latin-1").split("\r\n")[1:]
    return {k.strip().lower(): v.strip() for k, v in (line.split(":", 1) for line in head)}


def rss_bytes(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")


def test_made_up_methods_count_as_other(shared_live_server: LiveServer) -> None:
    server = shared_live_server
    with server.client() as c:
        c.request("FIRST", "/v1/grasp")
        c.get("/metrics")
        before = len(c.get("/metrics").text.splitlines())
        for i in range(200):
            c.request(f"X{i}", "/v1/grasp")
        text = c.get("/metrics").text
    series = [line for line in text.splitlines() if line.startswith("dualgrasp_http_requests")]
    assert not any('method="X' in line for line in series)
    other = [line for line in series if 'method="other"' in line]
    assert sum(float(line.rsplit(" ", 1)[1]) for line in other) >= 200
    assert len(text.splitlines()) == before  # only counts changed: no series added


def test_early_413_closes_the_connection(shared_live_server: LiveServer) -> None:
    s = raw_request(
        shared_live_server.port,
        b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n"
        b"Content-Length: 5000000\r\n\r\n",
        b"\0" * 1000,  # the client is still sending
    )
    with s:
        reply, closed = read_reply(s)
    assert reply.startswith(b"HTTP/1.1 413"), reply[:200]
    assert headers_of(reply)["connection"] == "close"
    assert closed


def test_early_401_closes_the_connection(live_server: Start) -> None:
    server = live_server(DUALGRASP_API_KEYS="k1")
    s = raw_request(
        server.port,
        b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n"
        b"Content-Length: 50000\r\n\r\n",
        b"\0" * 1000,
    )
    with s:
        reply, closed = read_reply(s)
    assert reply.startswith(b"HTTP/1.1 401"), reply[:200]
    assert headers_of(reply)["connection"] == "close"
    assert closed


def test_bodies_beyond_the_inflight_bound_get_503_before_being_read(live_server: Start) -> None:
    server = live_server(
        DUALGRASP_MAX_BODY_BYTES="1000000",
        DUALGRASP_MAX_INFLIGHT_BYTES="2000000",
        DUALGRASP_BODY_TIMEOUT_S="600",  # the stalled uploads outlast the test, however slow
    )
    head = (
        b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 1000000\r\n\r\n"
    )
    # Two uploads that have sent most of their bodies (and then stall) hold 1.6 MB of the
    # bound (bytes received count, not bytes declared: issue 19).
    slow = [raw_request(server.port, head, b"{" + b" " * 799_999) for _ in range(2)]

    def held() -> int:
        r = httpx.get(server.url + "/readyz", timeout=WAIT_S)
        return int(r.json()["upload_bytes_held"])  # ready or not (503 not_ready)

    try:
        server.wait_until(lambda: held() == 1_600_000, "both bodies to be held")
        s = raw_request(server.port, head.replace(b"1000000", b"500000"), b"{")
        with s:
            reply, closed = read_reply(s)
        assert reply.startswith(b"HTTP/1.1 503"), reply[:300]
        assert closed
        h = headers_of(reply)
        assert h["content-type"] == "application/problem+json"
        assert h["connection"] == "close" and int(h["retry-after"]) >= 1
        assert json.loads(reply.split(b"\r\n\r\n", 1)[1])["code"] == "uploads_full"
        with server.client() as c:  # bodiless requests are not bounded
            assert c.get("/healthz").status_code == 200
    finally:
        for sock in slow:
            sock.close()

    # The clients went away: their reservations are returned.
    def small_ok() -> bool:
        with server.client() as c:
            return c.post("/v1/grasp", json=SMALL).status_code == 200

    server.wait_until(small_ok, "a small request to pass again")
    text = server.log_path.read_text()
    assert "Traceback" not in text and "unhandled error" not in text


def test_memory_returns_after_a_burst_of_large_uploads(live_server: Start) -> None:
    """Issue 11: 30 connections each sending 19 MiB took the server from 125 to 674 MB and
    it stayed there. Now at most DUALGRASP_MAX_INFLIGHT_BYTES are held, the rest are
    refused at once, and the memory goes back once the burst is over."""
    server = live_server(DUALGRASP_MAX_INFLIGHT_BYTES=str(64 * 1024 * 1024))
    with server.client() as c:
        assert c.post("/v1/grasp", json=SMALL).status_code == 200
    before = rss_bytes(server.proc.pid)
    body = b"\0" * (19 * 1024 * 1024)
    head = (
        b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Type: application/octet-stream\r\n"
        b"Content-Length: %d\r\n\r\n" % len(body)
    )
    statuses: list[bytes] = []
    peak = [before]

    def upload() -> None:
        with contextlib.suppress(OSError), raw_request(server.port, head) as s:
            with contextlib.suppress(OSError):
                s.sendall(body)
            reply, _ = read_reply(s)
            statuses.append(reply[9:12])

    threads = [threading.Thread(target=upload) for _ in range(30)]
    for t in threads:
        t.start()
    while any(t.is_alive() for t in threads):
        peak[0] = max(peak[0], rss_bytes(server.proc.pid))
        time.sleep(0.01)
    assert b"503" in statuses, statuses
    assert set(statuses) <= {b"503", b"415"}, statuses  # zeros are no image
    time.sleep(0.5)
    after = rss_bytes(server.proc.pid)
    mb = 1024 * 1024
    print(f"RSS before {before / mb:.0f} MB, peak {peak[0] / mb:.0f} MB, after {after / mb:.0f} MB")
    assert after - before < 40 * mb, (before, peak[0], after)


def test_probes_stay_out_of_the_access_log_at_info(shared_live_server: LiveServer) -> None:
    server = shared_live_server
    with server.client() as c:
        probes = healthz_count(c)
        for _ in range(5):
            assert c.get("/healthz").status_code == 200
            assert c.get("/readyz").status_code == 200
        marker = c.post("/v1/grasp", json=SMALL).headers["x-request-id"]

    def access() -> list[dict[str, object]]:
        return [line for line in server.log_lines() if line.get("logger") == "dualgrasp.access"]

    server.wait_until(lambda: any(a["request_id"] == marker for a in access()), "the access line")
    assert not [a for a in access() if a["route"] in ("/healthz", "/readyz")]
    with server.client() as c:
        assert healthz_count(c) >= probes + 5


def healthz_count(c: httpx.Client) -> float:
    lines = [
        line
        for line in c.get("/metrics").text.splitlines()
        if line.startswith("dualgrasp_http_requests_total{") and 'route="/healthz"' in line
    ]
    return sum(float(line.rsplit(" ", 1)[1]) for line in lines)


def test_json_logs_carry_no_colour_escapes(shared_live_server: LiveServer) -> None:
    lines = shared_live_server.log_lines()
    assert any(line.get("logger", "").startswith("uvicorn") for line in lines)
    assert not any("color_message" in line for line in lines)
    assert "\x1b[" not in shared_live_server.log_path.read_text()


@pytest.mark.parametrize("level", ["debug"])
def test_probes_are_logged_at_debug(live_server: Start, level: str) -> None:
    server = live_server(DUALGRASP_LOG_LEVEL=level)
    with httpx.Client(base_url=server.url, timeout=WAIT_S) as c:
        rid = c.get("/healthz").headers["x-request-id"]
    server.wait_until(
        lambda: any(line.get("request_id") == rid for line in server.log_lines()),
        "the probe's debug line",
    )
