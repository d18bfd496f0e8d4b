"""Hostile and slow clients on a real server (issue 19), over raw sockets on 127.0.0.1.

Every case gets a problem document (or the documented 503), never a 500, a reset or a
hang. The deadlines are set short for each test (``DUALGRASP_*_TIMEOUT_S=0.5``) and the
slow clients simply stop sending: what is measured is which answer comes, not how fast.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np

from tests.service_support import ROOT, WAIT_S, LiveServer, ellipse_boundary, free_port
from tests.test_service_overload import headers_of, raw_request, read_reply

pytest_plugins = ["tests.service_fixtures"]

Start = Callable[..., LiveServer]
SMALL = json.dumps({"boundary": ellipse_boundary()}).encode()
JSON_HEAD = b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"


def problem_of(reply: bytes, status: int, code: str) -> dict[str, Any]:
    assert reply.startswith(b"HTTP/1.1 %d " % status), reply[:300]
    h = headers_of(reply)
    assert h["content-type"] == "application/problem+json", h
    body: dict[str, Any] = json.loads(reply.split(b"\r\n\r\n", 1)[1])
    assert body["status"] == status and body["code"] == code, body
    assert body["request_id"] == h["x-request-id"]
    return body


def ready(server: LiveServer) -> httpx.Response:
    return httpx.get(server.url + "/readyz", timeout=WAIT_S)


def held(server: LiveServer) -> int:
    """Request-body bytes the server holds now (from /readyz, ready or not; -2 when it
    does not listen)."""
    try:
        r = ready(server)
    except httpx.TransportError:
        return -2  # not listening (yet)
    return int(r.json()["upload_bytes_held"])  # in the 503 not_ready too


# ---------------------------------------------------------------- the protocol's answers


def test_malformed_and_oversized_requests_are_problems_not_plain_text_or_resets(
    shared_live_server: LiveServer,
) -> None:
    port = shared_live_server.port
    # A NUL in a header: uvicorn's plain "Invalid HTTP request received." before.
    with raw_request(port, b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-A: a\x00b\r\n\r\n") as s:
        reply, closed = read_reply(s)
    assert "illegal header" in problem_of(reply, 400, "malformed_request")["detail"]
    assert closed
    with raw_request(port, b"GET /healthz HTTP/9\r\n\r\n") as s:
        problem_of(read_reply(s)[0], 400, "malformed_request")
    # A 1 MB header, sent whole: 431, read by the client (the rest it sends is drained,
    # so its kernel does not reset the connection before the answer is read).
    s = socket.create_connection(("127.0.0.1", port), timeout=WAIT_S)
    with s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 1_000_000 + b"\r\n\r\n")
        reply, closed = read_reply(s)
    problem_of(reply, 431, "headers_too_large")
    assert closed
    assert httpx.get(shared_live_server.url + "/healthz").status_code == 200


def test_content_length_with_chunked_is_refused(shared_live_server: LiveServer) -> None:
    """RFC 9112, 6.3: both framings in one request; the chunked body bypassed the upload
    bound before (issue 19: 40 of 40 18.6 MiB uploads accepted with Content-Length: 1)."""
    body = b"5\r\nhello\r\n0\r\n\r\n"
    for cl in (b"1", b"5", b"0"):
        head = JSON_HEAD + b"Content-Length: " + cl + b"\r\nTransfer-Encoding: chunked\r\n\r\n"
        with raw_request(shared_live_server.port, head, body) as s:
            reply, closed = read_reply(s)
        assert "RFC 9112" in problem_of(reply, 400, "malformed_request")["detail"]
        assert closed


def test_an_early_answer_is_read_by_a_client_still_sending(shared_live_server: LiveServer) -> None:
    """A 413 (declared over the limit) or a 400 (both framings) is answered before the body
    is read; a client that sends its whole 8 MB body before reading must still read it,
    not a reset (the server drains what it sends: a lingering close)."""
    body = b"\0" * (8 * 1024 * 1024)
    heads = [
        JSON_HEAD + b"Content-Length: %d\r\n\r\n" % len(body),
        JSON_HEAD + b"Content-Length: 1\r\nTransfer-Encoding: chunked\r\n\r\n%x\r\n" % len(body),
    ]
    for head, (status, code) in zip(
        heads, [(413, "body_too_large"), (400, "malformed_request")], strict=True
    ):
        with socket.create_connection(("127.0.0.1", shared_live_server.port), timeout=WAIT_S) as s:
            s.sendall(head + body)
            reply, closed = read_reply(s)
        problem_of(reply, status, code)
        assert closed


def test_an_idle_keep_alive_connection_is_closed(live_server: Start) -> None:
    server = live_server(DUALGRASP_KEEPALIVE_TIMEOUT_S="0.5", DUALGRASP_HEADER_TIMEOUT_S="600")
    with raw_request(server.port, b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n") as s:
        s.settimeout(WAIT_S)
        reply = b""
        while chunk := s.recv(65536):  # the answer, then the server's close (EOF)
            reply += chunk
    assert reply.startswith(b"HTTP/1.1 200") and reply.count(b"HTTP/1.1") == 1


def test_an_unauthenticated_50_mb_upload_reads_its_401_and_is_never_held(
    live_server: Start,
) -> None:
    """Authentication before the body: nothing of it is counted or kept (the budget stays
    at 0), and a client that sends it whole still reads the 401 (it is drained, up to
    LINGER_BYTES, then the connection closes)."""
    from service.protocol import LINGER_BYTES

    server = live_server(DUALGRASP_API_KEYS="k", DUALGRASP_MAX_BODY_BYTES=str(64 << 20))
    body = b"\0" * (50 * 1024 * 1024)
    assert len(body) < LINGER_BYTES
    head = JSON_HEAD + b"Content-Length: %d\r\n\r\n" % len(body)
    with socket.create_connection(("127.0.0.1", server.port), timeout=WAIT_S) as s:
        s.sendall(head + body)
        reply, closed = read_reply(s)
    problem_of(reply, 401, "unauthorized")
    assert closed
    assert held(server) == 0


def test_slowloris_headers_are_cut_at_the_header_deadline(live_server: Start) -> None:
    server = live_server(DUALGRASP_HEADER_TIMEOUT_S="0.5", DUALGRASP_KEEPALIVE_TIMEOUT_S="30")
    # Part of a request, then nothing more: 408 and closed.
    with raw_request(server.port, b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ") as s:
        reply, closed = read_reply(s)
    problem_of(reply, 408, "header_timeout")
    assert closed
    # A byte now and then does not extend it: the deadline is for the whole header.
    s = raw_request(server.port, b"G")
    with s:
        s.settimeout(WAIT_S)
        got = b""
        for byte in b"ET /healthz HTTP/1.1\r\nHost: x\r\n":
            try:
                s.sendall(bytes([byte]))
            except OSError:
                break
            time.sleep(0.1)
            s.setblocking(False)
            with contextlib.suppress(BlockingIOError):
                got += s.recv(65536)
            s.setblocking(True)
            if got:
                break
        reply, _ = read_reply(s)
    problem_of(got + reply, 408, "header_timeout")
    # A connection that sends nothing is closed without an answer.
    with socket.create_connection(("127.0.0.1", server.port), timeout=WAIT_S) as s:
        reply, closed = read_reply(s)
    assert reply == b"" and closed
    # After an answer, the next request's headers have the same deadline.
    with raw_request(server.port, b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\nGET /he") as s:
        reply, closed = read_reply(s)
    assert reply.startswith(b"HTTP/1.1 200"), reply[:200]
    assert b"header_timeout" in reply and closed
    assert ready(server).status_code == 200


# ---------------------------------------------------------------- bodies


def test_a_stalled_body_is_a_408_and_its_bytes_are_released(live_server: Start) -> None:
    server = live_server(DUALGRASP_BODY_TIMEOUT_S="0.5")
    part = b"{" + b" " * 49_999
    for head in (
        JSON_HEAD + b"Content-Length: 100000\r\n\r\n",
        JSON_HEAD + b"Transfer-Encoding: chunked\r\n\r\n",
    ):
        body = part if b"Content-Length" in head else b"%x\r\n%s\r\n" % (len(part), part)
        with raw_request(server.port, head, body) as s:
            reply, closed = read_reply(s)
        detail = problem_of(reply, 408, "body_timeout")["detail"]
        assert "50000 bytes received" in detail, detail
        assert closed
    server.wait_until(lambda: held(server) == 0, "the bytes to be released")
    r = httpx.post(
        server.url + "/v1/grasp", content=SMALL, headers={"content-type": "application/json"}
    )
    assert r.status_code == 200


def test_declared_but_unsent_bodies_lock_nobody_out(live_server: Start) -> None:
    """Issue 19: 13 connections declaring 20 MiB and sending 4 bytes held the whole bound,
    and every upload got 503 for as long as they liked. They hold 4 bytes each."""
    server = live_server(
        DUALGRASP_MAX_BODY_BYTES="1000000",
        DUALGRASP_MAX_INFLIGHT_BYTES="2000000",
        DUALGRASP_BODY_TIMEOUT_S="600",  # the stalled uploads outlast the test, however slow
    )
    idle = [
        raw_request(server.port, JSON_HEAD + b"Content-Length: 1000000\r\n\r\n", b"{   ")
        for _ in range(13)
    ]
    try:
        server.wait_until(lambda: held(server) == 13 * 4, "the 13 idle uploads to be held")
        for _ in range(3):
            r = httpx.post(
                server.url + "/v1/grasp",
                content=SMALL,
                headers={"content-type": "application/json"},
                timeout=WAIT_S,
            )
            assert r.status_code == 200, r.text
        assert ready(server).status_code == 200
    finally:
        for s in idle:
            s.close()
    server.wait_until(lambda: held(server) == 0, "the reservations to be returned")


def test_bytes_received_past_the_budget_are_refused_and_readyz_says_so(
    live_server: Start,
) -> None:
    server = live_server(
        DUALGRASP_MAX_BODY_BYTES="1000000",
        DUALGRASP_MAX_INFLIGHT_BYTES="2000000",
        DUALGRASP_BODY_TIMEOUT_S="600",  # the stalled uploads outlast the test, however slow
    )
    head = JSON_HEAD + b"Content-Length: 1000000\r\n\r\n"
    # Two bodies of 0.9 MB that stop short of their end: 1.8 MB held.
    slow = [raw_request(server.port, head, b"{" + b" " * 899_999) for _ in range(2)]
    try:
        server.wait_until(lambda: held(server) == 1_800_000, "1.8 MB to be held")
        r = ready(server)
        assert r.status_code == 503, r.text
        assert r.json()["code"] == "not_ready" and "upload budget" in r.json()["detail"]
        assert server.metric("dualgrasp_upload_bytes_held") == 1_800_000
        assert server.metric("dualgrasp_upload_bytes_limit") == 2_000_000
        # A declared body that does not fit in what is free: refused before it is read.
        with raw_request(server.port, head.replace(b"1000000", b"500000"), b"{") as s:
            reply, closed = read_reply(s)
        problem_of(reply, 503, "uploads_full")
        assert closed and int(headers_of(reply)["retry-after"]) >= 1
        # A chunked one is refused as soon as what it sent would pass the bound.
        chunk = b" " * 300_000
        with raw_request(
            server.port,
            JSON_HEAD + b"Transfer-Encoding: chunked\r\n\r\n",
            b"%x\r\n%s\r\n" % (len(chunk), chunk),
        ) as s:
            reply, closed = read_reply(s)
        problem_of(reply, 503, "uploads_full")
        # A small body still fits in the 200 kB left.
        r = httpx.post(
            server.url + "/v1/grasp", content=SMALL, headers={"content-type": "application/json"}
        )
        assert r.status_code == 200, r.text
    finally:
        for s in slow:
            s.close()
    server.wait_until(lambda: held(server) == 0, "the bytes to be released")
    assert ready(server).status_code == 200
    text = server.log_path.read_text()
    assert "Traceback" not in text and "unhandled error" not in text


# ---------------------------------------------------------------- shutdown


def _answer(port: int, request: bytes) -> bytes:
    """The server's whole answer to one request on a new connection (a reset raises)."""
    with socket.create_connection(("127.0.0.1", port), timeout=WAIT_S) as s:
        s.sendall(request)
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    return data


def _first_moments_after_sigterm(proc: subprocess.Popen[bytes], port: int) -> None:
    """SIGTERM, then new connections at once: each is answered (503), none reset."""
    proc.send_signal(signal.SIGTERM)
    grasp = JSON_HEAD + b"Content-Length: %d\r\nConnection: close\r\n\r\n%s" % (len(SMALL), SMALL)
    probe = b"GET /readyz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    for _ in range(10):
        problem_of(_answer(port, grasp), 503, "shutting_down")
    # Readiness fails as soon as the stop has begun (the drain is set long: no race).
    problem_of(_answer(port, probe), 503, "not_ready")
    health = _answer(port, b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
    assert health.startswith(b"HTTP/1.1 200")  # alive: stopping is not dying


def test_python_m_service_answers_connections_right_after_sigterm(live_server: Start) -> None:
    server = live_server(DUALGRASP_DRAIN_S="30")
    _first_moments_after_sigterm(server.proc, server.port)
    # A second signal ends the drain: the stop goes on, exit 0.
    server.proc.send_signal(signal.SIGTERM)
    assert server.proc.wait(WAIT_S) == 0


def test_plain_uvicorn_fails_readiness_at_sigterm_and_exits_promptly(tmp_path: Path) -> None:
    """Issue 19: under ``uvicorn service.app:app`` readiness stayed 200 after SIGTERM and
    the exit took 48 s."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("DUALGRASP_")}
    env.update(DUALGRASP_WORKERS="1", DUALGRASP_DRAIN_S="30")
    log_path = tmp_path / "uvicorn.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "service.app:app", "--host", "127.0.0.1",
             "--port", str(port)],
            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip
    server = LiveServer(proc, port, log_path)
    try:
        server.wait_until(lambda: held(server) == 0, "uvicorn service.app:app to be ready")
        _first_moments_after_sigterm(proc, port)
        start = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(WAIT_S)
        # uvicorn re-raises SIGTERM at the end (default action): killed by it, promptly.
        assert proc.returncode in (0, -signal.SIGTERM)
        assert time.monotonic() - start < 10
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(WAIT_S)
    assert "Traceback" not in log_path.read_text()


# ---------------------------------------------------------------- pictures


def _png_header(width: int, height: int, bits: int, colour: int) -> bytes:
    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = zlib.crc32(kind + body) & 0xFFFFFFFF
        return len(body).to_bytes(4, "big") + kind + body + crc.to_bytes(4, "big")

    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big") + bytes([bits, colour, 0, 0, 0])
    idat = zlib.compress(b"\0" * 65536, 9)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_pictures_that_decode_huge_are_413_before_decoding_and_calibrate_is_bounded(
    live_server: Start,
) -> None:
    """Issue 19: a 301 KB PNG of 6300 x 6300 16-bit RGBA passed the 40 MP limit and drove
    a worker to 897 MB (then a 504); /v1/calibrate on a large picture of noise was a 504."""
    server = live_server(DUALGRASP_TIMEOUT_S="20")
    deep = _png_header(6300, 6300, 16, 6)  # 39.7 MP, 317.5 MB decoded
    with server.client() as c:
        for url in (
            "/v1/grasp",
            "/v1/grasp/overlay",
            "/v1/calibrate?inner_corners=9x6&square_mm=20",
        ):
            r = c.post(url, content=deep, headers={"content-type": "image/png"})
            assert r.status_code == 413, r.text
            assert r.json()["code"] == "image_too_large"
            assert "317520000 bytes decoded" in r.json()["detail"]
            assert "DUALGRASP_MAX_DECODED_BYTES=160000000" in r.json()["detail"]
        # The same picture in 8-bit grey is under both limits: it reaches a worker (and
        # its data does not decode: 415), as before.
        r = c.post(
            "/v1/grasp",
            content=_png_header(6300, 6300, 8, 0),
            headers={"content-type": "image/png"},
        )
        assert r.status_code in (415, 422), r.text
        # 6000 x 6000 of noise in 6 px blocks (it stays noise at the search's scale).
        rng = np.random.default_rng(1)
        noise = cv2.resize(rng.integers(0, 256, (1000, 1000), dtype=np.uint8), (6000, 6000),
                           interpolation=cv2.INTER_NEAREST)  # fmt: skip
        png = cv2.imencode(".png", noise)[1].tobytes()
        r = c.post(
            "/v1/calibrate",
            params={"inner_corners": "9x6", "square_mm": "20"},
            content=png,
            headers={"content-type": "image/png"},
        )
        assert r.status_code == 422, r.text
        assert r.json()["code"] == "no_chessboard"
    assert server.metric('dualgrasp_pool_restarts_total{reason="timeout"}') == 0


# ---------------------------------------------------------------- logs


def test_library_warnings_are_json_log_lines_with_the_request_id(live_server: Start) -> None:
    """Issue 19: libpng's, OpenCV's, numpy's and python-multipart's warnings went to
    stderr as bare text between the JSON lines."""
    from tests.service_support import encode, part_image

    server = live_server()
    png = encode(part_image(200))
    body = b"Comment\x00hello"
    bad_crc = len(body).to_bytes(4, "big") + b"tEXt" + body + b"\0\0\0\0"
    png = png[:33] + bad_crc + png[33:]  # after IHDR: an ancillary chunk, its CRC wrong
    multipart = b"--b0X\r\n\r\n"  # python-multipart warns, then fails: no CR after it
    with server.client() as c:
        r = c.post("/v1/grasp", content=png, headers={"content-type": "image/png"})
        assert r.status_code == 200, r.text  # a warning, not an error: still planned
        rid = r.headers["x-request-id"]
        m = c.post(
            "/v1/grasp",
            content=multipart,
            headers={"content-type": "multipart/form-data; boundary=b0"},
        )
        assert m.status_code == 400 and m.json()["code"] == "malformed_multipart", m.text
    text = server.log_path.read_text()

    def warned() -> bool:
        return any("CRC error" in line.get("msg", "") for line in server.log_lines())

    server.wait_until(warned, "libpng's warning in the log")
    lines = server.log_path.read_text().splitlines()
    for line in lines:
        json.loads(line)  # every line is JSON
    warnings = [d for d in map(json.loads, lines) if "CRC error" in d.get("msg", "")]
    assert any(d["request_id"] == rid for d in warnings), warnings
    assert all(d["logger"] == "dualgrasp.worker" and d["request_id"] for d in warnings)
    parser = [d for d in map(json.loads, lines) if "Did not find CR" in d.get("msg", "")]
    assert parser and parser[0]["logger"].startswith("python_multipart")
    assert "Traceback" not in text
