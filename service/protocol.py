"""uvicorn's HTTP/1.1 protocol (h11) with deadlines and problem documents of its own.

What happens before a request reaches the app is the server's, and uvicorn's own answers
are plain text, or nothing at all: this subclass makes them problem documents like every
other answer, and adds the deadline uvicorn lacks.

- A header deadline (``DUALGRASP_HEADER_TIMEOUT_S``), from the moment the connection is
  made or its previous answer was sent until the request's header section is complete: a
  slowloris client (headers a byte at a time) is cut after it, answered 408
  ``header_timeout`` if part of a request had arrived (an idle connection is just closed;
  uvicorn's keep-alive timeout closes those sooner).
- A malformed request (a NUL in a header, a bad request line) is 400
  ``malformed_request`` naming h11's reason; a header section over h11's 16 KiB buffer is
  431 ``headers_too_large``.
- After such an answer, and after any answer of the app's sent before the request's body
  was all read (413, 401, 503 ``uploads_full``... with ``Connection: close``), the
  connection is closed *lingering*: the server stops writing and reads (and drops) what
  the client is still sending for up to :data:`LINGER_S` and :data:`LINGER_BYTES`
  (nothing of it is kept), so the client reads the answer
  instead of a TCP reset (closing a socket with unread data in it resets the
  connection, and the client's kernel may then drop the answer unread).

Used by ``python -m service``; a plain ``uvicorn service.app:app`` keeps uvicorn's own.
"""

from __future__ import annotations

import json
import logging
import uuid
from http import HTTPStatus
from typing import Any

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from .problems import PROBLEM_TYPES, problem_body

__all__ = ["LINGER_BYTES", "LINGER_S", "MAX_HEADER_BYTES", "protocol_class"]

log = logging.getLogger("dualgrasp.access")

#: h11's receive buffer (the request line and headers must fit in it), uvicorn's default.
MAX_HEADER_BYTES = 16 * 1024
#: After an early answer, how long the rest of what the client sends is read and dropped
#: (s), and how much of it at most (bytes): enough for a client that sends its whole body
#: before it reads (httpx, requests) to finish on a LAN, not an unbounded sink.
LINGER_S = 5.0
LINGER_BYTES = 64 * 1024 * 1024


def protocol_class(header_timeout_s: float) -> type[H11Protocol]:
    """The protocol class for ``uvicorn.Config(http=...)``, with this header deadline (s)."""
    attrs = {"header_timeout_s": header_timeout_s}
    return type("DualgraspH11Protocol", (DualgraspH11Protocol,), attrs)


class DualgraspH11Protocol(H11Protocol):
    """See the module docstring."""

    header_timeout_s = 10.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._header_timer: Any = None
        self._lingering = False
        self._dropped = 0
        self._raw_transport: Any = None
        self._error: h11.RemoteProtocolError | None = None
        next_event = self.conn.next_event

        def recorded_next_event() -> Any:
            # uvicorn's handle_events drops the exception; its reason and status hint (431
            # for a buffer overflow) make the answer.
            try:
                return next_event()
            except h11.RemoteProtocolError as exc:
                self._error = exc
                raise

        self.conn.next_event = recorded_next_event  # type: ignore[method-assign]

    # ------------------------------------------------------------ the header deadline

    def connection_made(self, transport: Any) -> None:
        super().connection_made(transport)
        self._raw_transport = transport
        # Every close, uvicorn's own included, goes through _close (lingering if need be).
        self.transport = _LingeringTransport(transport, self)  # type: ignore[assignment]
        self._arm_header_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_header_timer()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._lingering:
            self._dropped += len(data)  # read and dropped: see _linger
            if self._dropped > LINGER_BYTES:
                self._raw_transport.close()
            return
        super().data_received(data)
        if self.conn.their_state is not h11.IDLE:
            self._cancel_header_timer()  # the headers are in (or the request failed)

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm_header_timer()
            if self.conn.their_state is not h11.IDLE:  # a pipelined request is in already
                self._cancel_header_timer()

    def _arm_header_timer(self) -> None:
        self._cancel_header_timer()
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._header_timeout)

    def _cancel_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _header_timeout(self) -> None:
        self._header_timer = None
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return
        if self.conn.trailing_data[0]:
            self._answer_and_close(
                "header_timeout",
                f"the request's headers did not arrive within {self.header_timeout_s:g} s "
                "(DUALGRASP_HEADER_TIMEOUT_S)",
            )
        else:
            self._raw_transport.close()  # idle: nothing was asked

    # ------------------------------------------------------------ uvicorn's own answers

    def send_400_response(self, msg: str) -> None:
        exc = self._error
        if exc is not None and exc.error_status_hint == 431:
            self._answer_and_close(
                "headers_too_large",
                f"the request line and headers exceed {MAX_HEADER_BYTES} bytes",
            )
            return
        reason = str(exc) if exc is not None and str(exc) else "unparsable request"
        if len(reason) > 200:  # it may quote the client's bytes: enough to find them
            reason = reason[:200] + "..."
        self._answer_and_close("malformed_request", f"invalid HTTP request: {reason}")

    def _answer_and_close(self, code: str, detail: str) -> None:
        """Write a problem document, then close lingering (see the module docstring)."""
        self._cancel_header_timer()
        if self.cycle is not None and not self.cycle.response_complete:
            # A request of this connection is with the app (a body that turned out
            # malformed): it reads a disconnect, and whatever it sends is dropped.
            self.cycle.disconnected = True
            self.cycle.message_event.set()
        request_id = uuid.uuid4().hex
        status = PROBLEM_TYPES[code][0]
        body = json.dumps(
            problem_body(code, detail, request_id=request_id),
            ensure_ascii=False,
            separators=(",", ":"),
        ).encode()
        head = (
            f"HTTP/1.1 {status} {HTTPStatus(status).phrase}\r\n"
            "content-type: application/problem+json\r\n"
            f"content-length: {len(body)}\r\n"
            "connection: close\r\n"
            f"x-request-id: {request_id}\r\n\r\n"
        ).encode()
        log.info(
            "request",
            extra={
                "request_id": request_id,
                "status": status,
                "code": code,
                "route": "other",
                "client": self.client[0] if self.client else None,
            },
        )
        self._raw_transport.write(head + body)
        self._linger()

    def _close(self) -> None:
        """Close now, or lingering when the client may still be sending (see above)."""
        if self._lingering:
            return
        if self.conn.their_state in (h11.SEND_BODY, h11.ERROR):
            self._linger()
        else:
            self._raw_transport.close()

    def _linger(self) -> None:
        if self._lingering:
            return
        self._lingering = True
        transport = self._raw_transport
        if transport.is_closing():
            return
        if transport.can_write_eof():
            transport.write_eof()  # after what is buffered: the answer is sent first
        transport.resume_reading()
        self.loop.call_later(LINGER_S, transport.close)

    def eof_received(self) -> None:
        if self._lingering:
            self._raw_transport.close()


class _LingeringTransport:
    """The connection's transport, its ``close`` made :meth:`DualgraspH11Protocol._close`."""

    def __init__(self, transport: Any, protocol: DualgraspH11Protocol) -> None:
        self._transport = transport
        self._protocol = protocol

    def close(self) -> None:
        self._protocol._close()

    def is_closing(self) -> bool:
        return bool(self._protocol._lingering or self._transport.is_closing())

    def __getattr__(self, name: str) -> Any:
        return getattr(self._transport, name)
