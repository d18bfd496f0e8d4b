"""The server's HTTP/1.1 protocol (``service/protocol.py``) on scripted connections.

Its own tests, without a server or a socket: the protocol class is given a recording
transport and bytes written by the test, and its timers are recorded instead of waited
for (each test fires the one it means, so a deadline is checked by what happens when it
passes, never by how long anything took). A small ASGI app of the test's own stands for
the service's. ``tests/test_service_hostile.py`` runs the same behaviours over real
sockets against the whole service.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Awaitable, Callable, Iterator
from typing import Any

import h11
import pytest
from uvicorn.config import Config
from uvicorn.server import ServerState

from service.protocol import LINGER_BYTES, LINGER_S, MAX_HEADER_BYTES, protocol_class

Scope = dict[str, Any]
Receive = Callable[[], Awaitable[dict[str, Any]]]
Send = Callable[[dict[str, Any]], Awaitable[None]]

HEADER_TIMEOUT_S = 7.5  # any value: the tests read it back, none waits for it


class Timer:
    """A ``loop.call_later`` that is recorded, not scheduled."""

    def __init__(self, delay: float, callback: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self.delay, self.callback, self.args = delay, callback, args
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True

    def fire(self) -> None:
        assert not self.cancelled
        self.callback(*self.args)

    @property
    def name(self) -> str:
        return getattr(self.callback, "__name__", repr(self.callback))


class Clock:
    """The event loop, its ``call_later`` recorded (everything else the real loop's)."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self.timers: list[Timer] = []

    def call_later(self, delay: float, callback: Callable[..., Any], *args: Any) -> Timer:
        timer = Timer(delay, callback, args)
        self.timers.append(timer)
        return timer

    def live(self, name: str) -> list[Timer]:
        return [t for t in self.timers if t.name == name and not t.cancelled]

    def __getattr__(self, name: str) -> Any:
        return getattr(self._loop, name)


class Transport:
    """What the protocol writes and does to its connection."""

    def __init__(self) -> None:
        self.written = bytearray()
        self.closed = False
        self.eof_written = False
        self.reading = True
        self.resumed = 0

    def write(self, data: bytes) -> None:
        assert not self.closed and not self.eof_written, "written after close or EOF"
        self.written += data

    def close(self) -> None:
        self.closed = True

    def is_closing(self) -> bool:
        return self.closed

    def can_write_eof(self) -> bool:
        return True

    def write_eof(self) -> None:
        self.eof_written = True

    def pause_reading(self) -> None:
        self.reading = False

    def resume_reading(self) -> None:
        self.reading = True
        self.resumed += 1

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return {"peername": ("192.0.2.7", 40000), "sockname": ("127.0.0.1", 8000)}.get(
            name, default
        )


async def read_all_then_answer(scope: Scope, receive: Receive, send: Send) -> None:
    """Reads the whole body, answers 200 with its length (keep-alive)."""
    size = 0
    while True:
        message = await receive()
        size += len(message.get("body", b""))
        if not message.get("more_body"):
            break
    body = str(size).encode()
    await send({"type": "http.response.start", "status": 200,
                "headers": [(b"content-length", str(len(body)).encode())]})  # fmt: skip
    await send({"type": "http.response.body", "body": body})


async def refuse_before_reading(scope: Scope, receive: Receive, send: Send) -> None:
    """Answers 413 with ``Connection: close`` without reading the body (as the service's
    early answers do)."""
    await send({"type": "http.response.start", "status": 413,
                "headers": [(b"content-length", b"0"), (b"connection", b"close")]})  # fmt: skip
    await send({"type": "http.response.body", "body": b""})


class Connection:
    """One protocol instance on a recording transport, its loop run by hand."""

    def __init__(self, app: Callable[..., Awaitable[None]]) -> None:
        self.loop = asyncio.new_event_loop()
        self.clock = Clock(self.loop)
        config = Config(app=app, http=protocol_class(HEADER_TIMEOUT_S), lifespan="off")
        config.load()
        cls = config.http_protocol_class
        self.protocol = cls(config=config, server_state=ServerState(), app_state={},
                            _loop=self.clock)  # type: ignore[call-arg]  # fmt: skip
        self.transport = Transport()
        self.protocol.connection_made(self.transport)  # type: ignore[arg-type]

    def send(self, data: bytes) -> None:
        self.protocol.data_received(data)
        self.settle()

    def settle(self) -> None:
        """Run the app's tasks as far as they go."""
        for _ in range(20):
            self.loop.run_until_complete(asyncio.sleep(0))

    def answers(self) -> list[tuple[int, dict[str, str], bytes]]:
        """Every response written, parsed by a client-side h11."""
        client = h11.Connection(h11.CLIENT)
        client.send(h11.Request(method="GET", target="/", headers=[("host", "x")]))
        client.send(h11.EndOfMessage())
        client.receive_data(bytes(self.transport.written))
        out: list[tuple[int, dict[str, str], bytes]] = []
        while True:
            event = client.next_event()
            if isinstance(event, h11.Response):
                head = {k.decode(): v.decode() for k, v in event.headers}
                out.append((event.status_code, head, b""))
            elif isinstance(event, h11.Data):
                status, head, body = out[-1]
                out[-1] = (status, head, body + event.data)
            elif isinstance(event, h11.EndOfMessage):
                if client.their_state is h11.MUST_CLOSE or client.our_state is h11.MUST_CLOSE:
                    break
                client.start_next_cycle()
                client.send(h11.Request(method="GET", target="/", headers=[("host", "x")]))
                client.send(h11.EndOfMessage())
            else:
                break
        return out

    def close(self) -> None:
        for task in list(self.protocol.tasks):
            task.cancel()
        self.settle()
        self.loop.close()


@pytest.fixture
def connect() -> Iterator[Callable[..., Connection]]:
    made: list[Connection] = []

    def make(app: Callable[..., Awaitable[None]] = read_all_then_answer) -> Connection:
        made.append(Connection(app))
        return made[-1]

    yield make
    for c in made:
        c.close()


@pytest.fixture
def access_log() -> Iterator[list[logging.LogRecord]]:
    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    logger = logging.getLogger("dualgrasp.access")
    handler, level = Keep(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    yield records
    logger.removeHandler(handler)
    logger.setLevel(level)


def only_problem(c: Connection, status: int, code: str) -> dict[str, Any]:
    """The one answer written: a problem document of ``status`` and ``code``, framed
    (its length), closing the connection, its request id in the header and the body."""
    (got_status, head, body), *rest = c.answers()
    assert not rest
    assert got_status == status
    assert head["content-type"] == "application/problem+json"
    assert head["connection"] == "close"
    assert int(head["content-length"]) == len(body)
    doc = json.loads(body)
    assert doc["code"] == code and doc["status"] == status
    assert doc["type"] == "urn:dualgrasp:problem:" + code
    assert len(head["x-request-id"]) == 32 and doc["request_id"] == head["x-request-id"]
    return doc


def lingered(c: Connection) -> None:
    """Closed lingering: EOF written after the answer, reading on, the close scheduled
    5 s later (docs/api.md: "up to 5 s and 64 MiB"; not yet done), and done then."""
    t = c.transport
    assert t.eof_written and not t.closed and t.reading
    close = [x for x in c.clock.timers if x.callback == t.close]
    assert [x.delay for x in close] == [5.0] == [LINGER_S]
    close[0].fire()
    assert t.closed


# --------------------------------------------------------------------------- the header deadline


def test_the_header_deadline_is_armed_when_the_connection_is_made(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    (timer,) = c.clock.live("_header_timeout")
    assert timer.delay == HEADER_TIMEOUT_S
    assert type(c.protocol).header_timeout_s == HEADER_TIMEOUT_S
    assert protocol_class(0.25).header_timeout_s == 0.25  # each class its own deadline


def test_an_idle_connection_past_the_deadline_is_just_closed(connect, access_log) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    c.clock.live("_header_timeout")[0].fire()
    assert c.transport.closed and c.transport.written == b""
    assert not c.transport.eof_written  # no lingering: nothing was asked
    assert access_log == []


def test_half_a_request_past_the_deadline_is_a_408(connect, access_log) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    c.send(b"POST /v1/grasp HTTP/1.1\r\nHost: x\r\nContent-Le")
    (timer,) = c.clock.live("_header_timeout")  # still armed: the headers are not in
    timer.fire()
    doc = only_problem(c, 408, "header_timeout")
    assert doc["detail"] == (
        "the request's headers did not arrive within 7.5 s (DUALGRASP_HEADER_TIMEOUT_S)"
    )
    (record,) = access_log
    assert record.getMessage() == "request"
    assert (record.status, record.code, record.route) == (408, "header_timeout", "other")  # type: ignore[attr-defined]
    assert record.request_id == doc["request_id"]  # type: ignore[attr-defined]
    assert record.client == "192.0.2.7"  # type: ignore[attr-defined]
    lingered(c)


def test_complete_headers_cancel_the_deadline(connect) -> None:  # type: ignore[no-untyped-def]
    """Once the header section is in, the body is the body deadline's (the app's)."""
    c = connect()
    c.send(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\n\r\nab")
    assert c.clock.live("_header_timeout") == []
    # A deadline that fires anyway (cancelled too late) changes nothing mid-body.
    c.protocol._header_timeout()
    assert c.transport.written == b"" and not c.transport.closed


def test_the_deadline_is_armed_again_after_each_answer(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    c.send(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n\r\nabc")
    assert [(s, b) for s, _, b in c.answers()] == [(200, b"3")]
    (timer,) = c.clock.live("_header_timeout")  # a new one, for the next request
    assert timer.delay == HEADER_TIMEOUT_S
    first = next(t for t in c.clock.timers if t.name == "_header_timeout")
    assert first.cancelled and first is not timer
    c.send(b"GET / HTTP/1.1\r\nHo")
    timer.fire()
    status = [s for s, _, _ in c.answers()]
    assert status == [200, 408]


def test_a_pipelined_request_already_in_is_not_cut_by_the_deadline(connect) -> None:  # type: ignore[no-untyped-def]
    """Two requests in one write: after the first answer the second's headers are in,
    so the deadline armed for it is cancelled at once."""
    c = connect()
    c.send(
        b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\n\r\na"
        b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\n\r\nbc"
    )
    assert [(s, b) for s, _, b in c.answers()] == [(200, b"1"), (200, b"2")]
    assert len(c.clock.live("_header_timeout")) == 1  # armed after the second answer only
    armed = [t for t in c.clock.timers if t.name == "_header_timeout"]
    assert len(armed) == 3 and armed[1].cancelled and not armed[2].cancelled


def test_a_closed_connection_cancels_its_deadline(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    (timer,) = c.clock.live("_header_timeout")
    c.protocol.connection_lost(None)
    assert timer.cancelled


# --------------------------------------------------------------------------- uvicorn's own answers


def test_a_nul_in_a_header_is_a_400_naming_h11s_reason(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    c.send(b"GET / HTTP/1.1\r\nHost: x\r\nX-A: a\x00b\r\n\r\n")
    doc = only_problem(c, 400, "malformed_request")
    assert doc["detail"].startswith("invalid HTTP request: ")
    reason = doc["detail"].removeprefix("invalid HTTP request: ")
    assert reason and reason != "unparsable request" and len(reason) <= 203
    assert c.clock.live("_header_timeout") == []
    lingered(c)


def test_a_long_reason_is_cut_at_200_characters(connect) -> None:  # type: ignore[no-untyped-def]
    """h11 quotes the client's bytes in its reason: 200 of them and an ellipsis."""
    c = connect()
    c.send(b"GET / HTTP/1.1\r\nHost: x\r\nX-A: " + b"v" * 300 + b"\x00\r\n\r\n")
    detail = only_problem(c, 400, "malformed_request")["detail"]
    reason = detail.removeprefix("invalid HTTP request: ")
    assert len(reason) == 203 and reason.endswith("...")
    # Exactly 200 is kept whole: the cut is only past it.
    from service.protocol import DualgraspH11Protocol

    p = c.protocol
    assert isinstance(p, DualgraspH11Protocol)
    for n, want in ((200, 200), (201, 203)):
        p._lingering = False
        c.transport = Transport()
        p._raw_transport = c.transport
        p._error = h11.RemoteProtocolError("r" * n, 400)
        p.send_400_response("ignored")
        got = only_problem(c, 400, "malformed_request")["detail"].removeprefix(
            "invalid HTTP request: "
        )
        assert len(got) == want


def test_a_400_without_a_reason_says_unparsable(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    c.protocol._error = None
    c.protocol.send_400_response("Invalid HTTP request received.")
    assert only_problem(c, 400, "malformed_request")["detail"] == (
        "invalid HTTP request: unparsable request"
    )
    c2 = connect()
    c2.protocol._error = h11.RemoteProtocolError("", 400)
    c2.protocol.send_400_response("x")
    assert only_problem(c2, 400, "malformed_request")["detail"].endswith(": unparsable request")


def test_a_header_section_over_16_kib_is_a_431(connect) -> None:  # type: ignore[no-untyped-def]
    assert MAX_HEADER_BYTES == 16 * 1024  # h11's buffer, uvicorn's default
    c = connect()
    c.send(b"GET / HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * (MAX_HEADER_BYTES + 10))
    doc = only_problem(c, 431, "headers_too_large")
    assert doc["detail"] == "the request line and headers exceed 16384 bytes"
    lingered(c)


def test_just_under_16_kib_of_headers_is_a_request(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    c.send(b"GET / HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * (MAX_HEADER_BYTES - 200) + b"\r\n\r\n")
    assert [s for s, _, _ in c.answers()] == [200]


def test_a_malformed_body_disconnects_the_app_reading_it(connect) -> None:  # type: ignore[no-untyped-def]
    """A chunked body that turns malformed while the app reads it: 400 to the client,
    and the app's next read is a disconnect (it is not left waiting for ever)."""
    seen: list[dict[str, Any]] = []

    async def reader(scope: Scope, receive: Receive, send: Send) -> None:
        while True:
            message = await receive()
            seen.append(message)
            if message["type"] == "http.disconnect" or not message.get("more_body"):
                return

    c = connect(reader)
    c.send(b"POST / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n3\r\nabc\r\n")
    c.send(b"zz\r\n")
    only_problem(c, 400, "malformed_request")
    assert seen and seen[-1]["type"] == "http.disconnect"
    assert c.protocol.cycle.disconnected


# --------------------------------------------------------------------------- lingering


def test_an_early_answer_closes_lingering_and_drops_what_follows(connect) -> None:  # type: ignore[no-untyped-def]
    """The app answers before the body is read: the connection is not reset under the
    client still sending; what it sends is read and dropped, never parsed."""
    c = connect(refuse_before_reading)
    c.send(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 1000000\r\n\r\n" + b"x" * 1000)
    (status, _, _), *rest = c.answers()
    assert status == 413 and not rest
    t = c.transport
    assert t.eof_written and not t.closed and t.reading
    assert c.protocol.transport.is_closing()  # to uvicorn, closing from now on
    c.send(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")  # dropped: not a request
    assert [s for s, _, _ in c.answers()] == [413]
    assert c.protocol._dropped == len(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n")
    # Closing again (uvicorn does) changes nothing; the scheduled close ends it.
    c.protocol.transport.close()
    assert not t.closed
    lingered(c)


def test_lingering_reads_again_a_connection_uvicorn_paused(connect) -> None:  # type: ignore[no-untyped-def]
    """Over 64 KiB of body unread, uvicorn stops reading the socket (flow control); an
    early answer must read again, or the client still sending blocks and never reads
    the answer (and the linger's byte budget never counts)."""
    c = connect(refuse_before_reading)
    head = b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 1000000\r\n\r\n"
    c.protocol.data_received(head + b"x" * (100 << 10))
    assert not c.transport.reading  # paused by uvicorn, before the app answers
    c.settle()
    assert [s for s, _, _ in c.answers()] == [413]
    assert c.transport.reading and c.transport.resumed >= 1
    lingered(c)


def test_a_deadline_left_armed_for_a_pipelined_request_does_nothing(connect) -> None:  # type: ignore[no-untyped-def]
    """The second of two pipelined requests, its body still coming, with the app: any
    header deadline that fires then finds a request in progress and leaves it be."""
    c = connect()
    c.send(
        b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\n\r\na"
        b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 4\r\n\r\nbc"
    )
    assert [(s, b) for s, _, b in c.answers()] == [(200, b"1")]
    for timer in [t for t in c.clock.timers if t.name == "_header_timeout"]:
        timer.callback()
    assert not c.transport.closed and [s for s, _, _ in c.answers()] == [200]
    c.send(b"de")
    assert [(s, b) for s, _, b in c.answers()] == [(200, b"1"), (200, b"4")]


def test_lingering_stops_past_its_byte_budget(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect(refuse_before_reading)
    c.send(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 999999999\r\n\r\n")
    assert not c.transport.closed
    assert LINGER_BYTES == 64 << 20  # docs/api.md: "up to 5 s and 64 MiB"
    chunk = b"x" * (1 << 20)
    for _ in range(64):
        c.protocol.data_received(chunk)
    assert not c.transport.closed  # exactly 64 MiB dropped: still reading
    c.protocol.data_received(b"x")
    assert c.transport.closed


def test_lingering_ends_when_the_client_stops_sending(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect(refuse_before_reading)
    c.send(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 10\r\n\r\nab")
    assert not c.transport.closed
    c.protocol.eof_received()
    assert c.transport.closed


def test_an_eof_before_any_answer_leaves_the_closing_to_uvicorn(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    c.send(b"GET / HTTP/1.1\r\nHo")
    c.protocol.eof_received()
    assert not c.transport.closed and c.transport.written == b""


def test_a_close_after_the_whole_request_is_immediate(connect) -> None:  # type: ignore[no-untyped-def]
    """Nothing more can come from a client whose request was read whole: no lingering."""

    async def answer_and_close(scope: Scope, receive: Receive, send: Send) -> None:
        await receive()
        await send({"type": "http.response.start", "status": 200,
                    "headers": [(b"content-length", b"2"), (b"connection", b"close")]})  # fmt: skip
        await send({"type": "http.response.body", "body": b"ok"})

    c = connect(answer_and_close)
    c.send(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\n\r\nab")
    assert [s for s, _, _ in c.answers()] == [200]
    assert c.transport.closed and not c.transport.eof_written
    assert [t for t in c.clock.timers if t.callback == c.transport.close] == []


def test_the_lingering_transport_passes_everything_else_through(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    wrapped = c.protocol.transport
    assert wrapped is not c.transport
    assert wrapped.get_extra_info("peername") == ("192.0.2.7", 40000)
    assert not wrapped.is_closing()
    c.transport.closed = True
    assert wrapped.is_closing()


def test_a_transport_already_closing_is_not_lingered_on(connect) -> None:  # type: ignore[no-untyped-def]
    c = connect()
    c.send(b"GET / HTTP/1.1\r\nHo")
    c.transport.closed = True  # the peer went away meanwhile
    c.protocol._linger()
    assert not c.transport.eof_written and c.transport.resumed == 0
    assert [t for t in c.clock.timers if t.callback == c.transport.close] == []
