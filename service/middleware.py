"""Pure ASGI middleware: request id, access log, metrics, last-resort errors, body limit.

Pure ASGI (not ``BaseHTTPMiddleware``) so the body streams through untouched and the
limit can be enforced on each chunk as it arrives.
"""

from __future__ import annotations

import logging
import re
import time
import uuid
from typing import Any

from starlette.datastructures import Headers
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .errors import problem_response
from .log import ACCESS_LOGGER
from .metrics import Metrics
from .problems import ProblemError

__all__ = [
    "BodyLimitMiddleware",
    "BodyTooLargeError",
    "ProblemCORSMiddleware",
    "RequestContextMiddleware",
]

access_log = logging.getLogger(ACCESS_LOGGER)
error_log = logging.getLogger("dualgrasp.service")

#: Methods counted by name in the metrics; any other is ``other`` (a scanner sending made-up
#: methods must not grow the label sets).
KNOWN_METHODS = frozenset(
    {"GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS", "TRACE", "CONNECT"}
)
#: Probes (a healthcheck every few seconds, a balancer's checks) are logged at ``debug``
#: only; they are counted in the metrics like every request.
PROBE_ROUTES = frozenset({"/healthz", "/readyz"})

#: A client's X-Request-ID is echoed when it is this sane; otherwise one is made.
_REQUEST_ID = re.compile(r"[A-Za-z0-9._:/+=~-]{1,128}")


def state(scope: Scope) -> dict[str, Any]:
    """The per-request dict Starlette exposes as ``request.state``."""
    st: dict[str, Any] = scope.setdefault("state", {})
    return st


class RequestContextMiddleware:
    """Request id in and out, one JSON access line, request metrics, no bare 500s.

    Parameters
    ----------
    app : ASGI app
    metrics : Metrics
    routes : set of str
        Known paths; anything else is counted as route ``"other"`` so that scanners
        cannot blow up the metrics' label sets.
    """

    def __init__(self, app: ASGIApp, metrics: Metrics, routes: frozenset[str]) -> None:
        self.app = app
        self.metrics = metrics
        self.routes = routes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        request_id = _request_id(scope)
        st = state(scope)
        st["request_id"] = request_id
        status = 0

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message["headers"] = [
                    *message.get("headers", []),
                    (b"x-request-id", request_id.encode()),
                ]
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except Exception:
            error_log.exception("unhandled error", extra={"request_id": request_id})
            if status == 0:
                st["problem_code"] = "internal_error"
                response = problem_response(
                    "internal_error",
                    "unexpected error in the service",
                    instance=scope.get("path"),
                    request_id=request_id,
                )
                await response(scope, receive, send_with_id)
        finally:
            duration = time.perf_counter() - start
            path = scope.get("path", "")
            route = path if path in self.routes else "other"
            method = scope.get("method", "")
            self.metrics.observe_request(
                route, method if method in KNOWN_METHODS else "other", status, duration
            )
            quiet = route in PROBE_ROUTES and status == 200
            access_log.log(
                logging.DEBUG if quiet else logging.INFO,
                "request",
                extra={
                    "request_id": request_id,
                    "method": scope.get("method"),
                    "route": route,
                    "path": path,
                    "status": status,
                    "duration_ms": round(duration * 1e3, 3),
                    "compute_ms": _round(st.get("compute_ms")),
                    "tested": st.get("tested"),
                    "found": st.get("found"),
                    "code": st.get("problem_code"),
                    "client": (scope.get("client") or (None,))[0],
                },
            )


def _round(ms: float | None) -> float | None:
    return None if ms is None else round(ms, 3)


def _request_id(scope: Scope) -> str:
    for name, value in scope.get("headers", []):
        if name == b"x-request-id":
            text = bytes(value).decode("latin-1")
            if _REQUEST_ID.fullmatch(text):
                return text
            break
    return uuid.uuid4().hex


class BodyTooLargeError(ProblemError):
    """The body grew past the limit while streaming in."""

    def __init__(self, limit: int) -> None:
        super().__init__("body_too_large", f"the request body exceeds {limit} bytes")


class BodyLimitMiddleware:
    """Refuse a body over ``limit`` bytes, and bodies beyond ``max_inflight`` bytes in all.

    A declared length over the limit is answered 413 before anything is read. Without a
    declared length (chunked), the running total is checked on every chunk and the
    request fails with :class:`BodyTooLargeError` as soon as it crosses the limit, so at
    most ``limit`` bytes plus one chunk are ever buffered. (uvicorn discards the rest of an
    unread body, so the client still reads the 413.)

    Bodies are buffered whole (the worker needs all of them) and held until the answer,
    so the process's memory is bounded by the bodies it holds at once: each request with
    a body reserves its declared length (``limit`` when chunked) from ``max_inflight``
    until its answer is sent, and one that does not fit is answered 503 ``uploads_full``
    at once, before its body is read. When the last reservation is returned after a
    large burst, the C heap is trimmed so the memory goes back to the system.
    """

    def __init__(self, app: ASGIApp, limit: int, max_inflight: int | None = None) -> None:
        self.app = app
        self.limit = limit
        self.max_inflight = max_inflight if max_inflight is not None else 1 << 62
        self.inflight = 0
        self._peak = 0

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = _content_length(scope)
        if declared == -1:
            await _reply(scope, receive, send, "malformed_request", "invalid Content-Length")
            return
        if declared is not None and declared > self.limit:
            await _reply(
                scope,
                receive,
                send,
                "body_too_large",
                f"the request body ({declared} bytes) exceeds {self.limit} bytes",
            )
            return
        reserve = declared if declared is not None else (self.limit if _chunked(scope) else 0)
        if reserve and self.inflight + reserve > self.max_inflight:
            await _reply(
                scope,
                receive,
                send,
                "uploads_full",
                f"request bodies of {self.inflight} bytes are being received or computed; "
                f"this one ({reserve} bytes) would pass DUALGRASP_MAX_INFLIGHT_BYTES="
                f"{self.max_inflight}",
            )
            return
        received = 0
        limit = self.limit

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise BodyTooLargeError(limit)
            return message

        self.inflight += reserve
        self._peak = max(self._peak, self.inflight)
        try:
            await self.app(scope, limited_receive, send)
        finally:
            self.inflight -= reserve
            if self.inflight == 0 and self._peak >= _TRIM_AFTER_BYTES:
                self._peak = 0
                trim_heap()


#: A burst of bodies at least this large is followed by a heap trim once it is over.
_TRIM_AFTER_BYTES = 32 * 1024 * 1024


def trim_heap() -> None:
    """Return the C heap's free memory to the system (glibc ``malloc_trim``; else no-op).

    Bodies arrive in many ~64 KiB chunks, allocated from the heap below glibc's mmap
    threshold; once freed they stay in the process (the RSS does not fall) unless trimmed.
    """
    global _malloc_trim
    if _malloc_trim is None:
        try:
            import ctypes

            _malloc_trim = ctypes.CDLL("libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _malloc_trim = False
    if _malloc_trim:
        _malloc_trim(0)


_malloc_trim: Any = None


def _chunked(scope: Scope) -> bool:
    return any(name == b"transfer-encoding" for name, _ in scope.get("headers", []))


def _content_length(scope: Scope) -> int | None:
    """The declared length; None when absent; -1 when it is not a number."""
    for name, value in scope.get("headers", []):
        if name == b"content-length":
            text = bytes(value).decode("latin-1").strip()
            return int(text) if text.isdigit() else -1
    return None


async def _reply(scope: Scope, receive: Receive, send: Send, code: str, detail: str) -> None:
    state(scope)["problem_code"] = code
    st = state(scope)
    response = problem_response(
        code, detail, instance=scope.get("path"), request_id=st.get("request_id")
    )
    # Answered before the body was read: the client may still be sending it.
    response.headers["Connection"] = "close"
    await response(scope, receive, send)


class ProblemCORSMiddleware(CORSMiddleware):
    """Starlette's CORS middleware, with a refused preflight answered as a problem document
    (400 ``malformed_request`` naming what is not allowed) instead of plain text."""

    def preflight_response(self, request_headers: Headers) -> Response:
        response = super().preflight_response(request_headers)
        if response.status_code < 400:
            return response
        text = bytes(response.body).decode("latin-1")
        problem = problem_response(
            "malformed_request",
            f"CORS preflight refused ({text.removeprefix('Disallowed CORS ')} not allowed)",
        )
        for name, value in response.headers.items():
            if name.lower().startswith("access-control-") or name.lower() == "vary":
                problem.headers[name] = value
        return problem
