"""Problem responses (``application/problem+json``) and the app's exception handlers."""

from __future__ import annotations

import json
from typing import Any

from starlette.responses import Response

from .problems import PROBLEM_TYPES, RETRY_AFTER_S, problem_body

__all__ = ["CLOSE_CONNECTION", "PROBLEM_CONTENT_TYPE", "problem_response"]

PROBLEM_CONTENT_TYPE = "application/problem+json"

#: Answers after which the connection is closed (``Connection: close``): refused before the
#: body was read (the client may still be sending it: closing stops that and frees the
#: server's buffers), or sent by a replica that is stopping (a balancer must not reuse the
#: connection).
CLOSE_CONNECTION = frozenset(
    {
        "unauthorized",
        "body_too_large",
        "body_timeout",
        "uploads_full",
        "shutting_down",
        "headers_too_large",
        "header_timeout",
    }
)


def problem_response(
    code: str,
    detail: str,
    *,
    instance: str | None = None,
    request_id: str | None = None,
    extra: dict[str, Any] | None = None,
) -> Response:
    """An ``application/problem+json`` response, with ``Retry-After`` on 503."""
    status = PROBLEM_TYPES[code][0]
    body = problem_body(code, detail, instance=instance, request_id=request_id, extra=extra)
    headers: dict[str, str] = {}
    if status == 503:
        headers["Retry-After"] = str(RETRY_AFTER_S)
    if status == 401:
        headers["WWW-Authenticate"] = 'Bearer realm="dualgrasp"'
    content = json.dumps(body, ensure_ascii=False, separators=(",", ":")).encode()
    return Response(content, status_code=status, media_type=PROBLEM_CONTENT_TYPE, headers=headers)
