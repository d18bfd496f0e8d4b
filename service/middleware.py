"""Pure ASGI middleware: request id, access log, metrics, last-resort errors, body limit.

Pure ASGI (not ``BaseHTTPMiddleware``) so the body streams through untouched and the
limit can be enforced on each chunk as it arrives.
"""

from __future__ import annotations

import asyncio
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
    "UploadBudget",
    "body_deadline_s",
    "limit_heap_retention",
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


#: The body deadline when ``DUALGRASP_BODY_TIMEOUT_S`` is 0 (automatic): this many seconds
#: per MiB of the body (its declared length, else the body limit), i.e. a client slower
#: than 0.5 MiB/s (4 Mbit/s) is cut, ...
BODY_S_PER_MIB = 2.0
#: ... but never less than this (s): a small body on a slow link, or a client that opens
#: the connection before it has the picture ready.
BODY_FLOOR_S = 10.0


def body_deadline_s(length: int, fixed_s: float = 0.0) -> float:
    """Seconds a client has to send a body of ``length`` bytes (``fixed_s`` if > 0)."""
    if fixed_s > 0:
        return fixed_s
    return max(BODY_FLOOR_S, BODY_S_PER_MIB * length / (1024 * 1024))


class UploadBudget:
    """The request-body bytes the process holds, against ``DUALGRASP_MAX_INFLIGHT_BYTES``.

    Each request holds exactly the bytes it has received so far (and keeps them until its
    answer is sent): a client that declares 20 MiB and sends 4 bytes holds 4 bytes, so
    idle declared-but-unsent bodies cannot lock everybody else out. The bytes are held
    once: the body is kept as the chunks joined into one buffer, which is streamed to the
    worker without another copy (:mod:`service.pool`).
    """

    def __init__(self, limit: int, max_inflight: int) -> None:
        self.limit = limit
        self.max_inflight = max_inflight
        self.held = 0
        self.peak = 0

    def take(self, n: int) -> bool:
        if self.held + n > self.max_inflight:
            return False
        self.held += n
        self.peak = max(self.peak, self.held)
        return True

    def give(self, n: int) -> None:
        self.held -= n
        if self.held == 0 and self.peak >= _TRIM_AFTER_BYTES:
            self.peak = 0
            trim_heap()

    @property
    def free(self) -> int:
        return self.max_inflight - self.held

    @property
    def exhausted(self) -> bool:
        """A body of the largest size could not be taken now."""
        return self.free < self.limit


class BodyLimitMiddleware:
    """Framing checks, the body limit, the body deadline and the upload budget.

    - ``Content-Length`` together with ``Transfer-Encoding`` is refused (400), before
      anything is read: RFC 9112, 6.3 (a request smuggling vector), and which of the two
      frames the body is for the server to guess.
    - A declared length over ``limit`` is answered 413 before anything is read. Without
      one (chunked), the running total is checked on every chunk, and the request fails
      with :class:`BodyTooLargeError` as soon as it crosses the limit.
    - Every chunk received is counted in the :class:`UploadBudget` (released when the
      answer is sent); a chunk that would pass it fails the request with 503
      ``uploads_full``; a declared length that cannot fit in what is free now is refused
      so before its body is read.
    - The body must arrive within :func:`body_deadline_s`, else 408 ``body_timeout``
      (and the bytes it held are released): a stalled upload holds nothing for long.

    Problems raised while the body is read reach the app's exception handlers through
    the route that reads it; each closes the connection (``Connection: close``), as the
    client may still be sending. ``stopping()`` true: every ``/v1`` request is answered
    503 ``shutting_down`` at once.
    """

    def __init__(
        self,
        app: ASGIApp,
        budget: UploadBudget,
        body_timeout_s: float = 0.0,
        stopping: Any = None,
    ) -> None:
        self.app = app
        self.budget = budget
        self.limit = budget.limit
        self.body_timeout_s = body_timeout_s
        self.stopping = stopping

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if self.stopping is not None and self.stopping() and scope["path"].startswith("/v1/"):
            await _reply(
                scope,
                receive,
                send,
                "shutting_down",
                "the service is stopping and takes no new work (safe to retry elsewhere)",
            )
            return
        declared = _content_length(scope)
        if declared == -1:
            await _reply(scope, receive, send, "malformed_request", "invalid Content-Length")
            return
        chunked = _chunked(scope)
        if declared is not None and chunked:
            await _reply(
                scope,
                receive,
                send,
                "malformed_request",
                "Content-Length and Transfer-Encoding together: the body's framing is "
                "ambiguous (RFC 9112, section 6.3); send one of them",
            )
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
        budget = self.budget
        if declared and declared > budget.free:
            await _reply(scope, receive, send, "uploads_full", _full(budget, declared))
            return
        limit = self.limit
        held = 0
        complete = not chunked and not declared
        loop = asyncio.get_running_loop()
        deadline_s = body_deadline_s(declared or limit, self.body_timeout_s)
        deadline = loop.time() + deadline_s

        async def limited_receive() -> Message:
            nonlocal held, complete
            if complete:
                return await receive()
            try:
                async with asyncio.timeout_at(deadline):
                    message = await receive()
            except TimeoutError:
                complete = True
                raise ProblemError(
                    "body_timeout",
                    f"the request body did not arrive within {deadline_s:g} s ({held} bytes "
                    "received); see DUALGRASP_BODY_TIMEOUT_S",
                ) from None
            if message["type"] == "http.request":
                n = len(message.get("body", b""))
                if held + n > limit:
                    complete = True
                    raise BodyTooLargeError(limit)
                if n and not budget.take(n):
                    complete = True
                    raise ProblemError("uploads_full", _full(budget, held + n))
                held += n
                if not message.get("more_body", False):
                    complete = True
            else:
                complete = True
            return message

        try:
            await self.app(scope, limited_receive, send)
        finally:
            budget.give(held)


def _full(budget: UploadBudget, size: int) -> str:
    return (
        f"request bodies of {budget.held} bytes are being received or computed; this one "
        f"({size} bytes) would pass DUALGRASP_MAX_INFLIGHT_BYTES={budget.max_inflight}"
    )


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

#: glibc's ``mallopt`` parameter, and the size from which an allocation is its own mapping.
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 128 * 1024


def limit_heap_retention() -> None:
    """Fix glibc's mmap threshold at 128 KiB (its default start; no-op elsewhere).

    glibc raises the threshold to the size of any mapped block that is freed (up to
    32 MiB): after the first 20 MiB body, every later one is carved from the heap, whose
    freed space the process keeps, and a burst of uploads left the main process at about
    twice DUALGRASP_MAX_INFLIGHT_BYTES (bench/bench_uploads.py: 580 MiB peak for a 256 MiB
    bound, 197 MiB with the threshold fixed). Fixed, a body's buffer is a mapping of its
    own, returned to the system the moment it is freed.
    """
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        pass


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
