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

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .errors import problem_response
from .log import ACCESS_LOGGER
from .metrics import Metrics
from .problems import ProblemError

__all__ = ["BodyLimitMiddleware", "BodyTooLargeError", "RequestContextMiddleware"]

access_log = logging.getLogger(ACCESS_LOGGER)
error_log = logging.getLogger("dualgrasp.service")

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
            self.metrics.observe_request(route, scope.get("method", ""), status, duration)
            access_log.info(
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
    """Refuse a body over ``limit`` bytes: by its Content-Length at once, else mid-stream.

    A declared length over the limit is answered 413 before anything is read. Without a
    declared length (chunked), the running total is checked on every chunk and the
    request fails with :class:`BodyTooLargeError` as soon as it crosses the limit, so at
    most ``limit`` bytes plus one chunk are ever buffered. (uvicorn discards the rest of an
    unread body, so the client still reads the 413.)
    """

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = limit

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

        await self.app(scope, limited_receive, send)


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
    await response(scope, receive, send)
