"""Problem details (RFC 9457): every error the service sends, with a stable ``code``.

The mapping from library error codes (``dualgrasp._errors``) and service conditions to
HTTP statuses lives here and only here; a code, once published, never changes. No web
framework imports: worker processes use it too.
"""

from __future__ import annotations

from http import HTTPStatus
from typing import Any

__all__ = [
    "PROBLEM_TYPES",
    "RETRY_AFTER_S",
    "ProblemError",
    "code_for_library_error",
    "problem_body",
]

TYPE_PREFIX = "urn:dualgrasp:problem:"

#: Every code the service can answer with, its status and a one-line meaning (the
#: OpenAPI description is generated from this; tests/test_docs.py holds docs/api.md's
#: table to it).
PROBLEM_TYPES: dict[str, tuple[int, str]] = {
    # 400: the request itself is malformed
    "malformed_json": (400, "The body is not valid JSON."),
    "malformed_boundary": (400, "The JSON body does not have the documented shape."),
    "malformed_multipart": (
        400,
        "The multipart body cannot be parsed, or ends before its closing boundary (truncated).",
    ),
    "missing_image": (400, "A multipart body without a file in the field `image` (or `mask`)."),
    "unexpected_field": (
        400,
        "A multipart field other than `image` and `mask` (parameters go in the query).",
    ),
    "empty_body": (400, "The request has no body."),
    "unknown_parameter": (400, "A query parameter the endpoint does not know."),
    "malformed_request": (400, "Any other malformed request."),
    # 401
    "unauthorized": (401, "API keys are configured and the bearer key is missing or wrong."),
    # 404, 405
    "not_found": (404, "No such endpoint."),
    "method_not_allowed": (405, "The endpoint does not accept this method."),
    # 408
    "body_timeout": (
        408,
        "The body did not arrive within its deadline (DUALGRASP_BODY_TIMEOUT_S); its "
        "bytes were released.",
    ),
    "header_timeout": (
        408,
        "The request's headers did not arrive within DUALGRASP_HEADER_TIMEOUT_S.",
    ),
    # 413
    "body_too_large": (413, "The body exceeds DUALGRASP_MAX_BODY_BYTES."),
    "image_too_large": (
        413,
        "The image declares more pixels than DUALGRASP_MAX_PIXELS, or decodes to more bytes "
        "than DUALGRASP_MAX_DECODED_BYTES.",
    ),
    "too_many_boundary_points": (413, "More boundary points than DUALGRASP_MAX_BOUNDARY_POINTS."),
    # 431
    "headers_too_large": (431, "The request's header section exceeds 16 KiB."),
    # 415
    "unsupported_media_type": (415, "The Content-Type is not one the endpoint accepts."),
    "unsupported_image": (415, "The bytes are not a PNG, JPEG, BMP, TIFF or WebP image."),
    # 422: well-formed but unusable
    "invalid_parameter": (422, "A parameter value is out of its documented range."),
    "calibration_image_size": (
        422,
        "The picture is not of the size the calibration was made for (its `image_size`).",
    ),
    "no_object": (422, "The image holds no object to grasp."),
    "invalid_boundary": (
        422,
        "The boundary is unusable (too short, not finite, degenerate, self-crossing).",
    ),
    "invalid_input": (422, "Any other input the planner cannot use."),
    "no_chessboard": (422, "POST /v1/calibrate: the chessboard is not found in the picture."),
    # 500: a bug, never a client's input
    "internal_error": (500, "An unexpected error in the service (a bug; please report it)."),
    # 503: try again later
    "queue_full": (503, "Every worker is busy and the queue is full."),
    "worker_lost": (503, "The worker process died while computing this request."),
    "not_ready": (503, "The worker pool cannot take work (starting, restarting, or stopping)."),
    "shutting_down": (503, "The service is stopping and takes no new work."),
    "not_alive": (503, "The worker pool gave up starting workers; the process is exiting."),
    "uploads_full": (
        503,
        "The request-body bytes held at once (received, or waiting for their answer) would "
        "pass DUALGRASP_MAX_INFLIGHT_BYTES.",
    ),
    # 504
    "timeout": (504, "The computation ran past DUALGRASP_TIMEOUT_S; the worker was replaced."),
}

#: Seconds a client should wait before retrying a 503.
RETRY_AFTER_S = 1


class ProblemError(Exception):
    """Raise anywhere in a request to answer with a problem document.

    Parameters
    ----------
    code : str
        A key of :data:`PROBLEM_TYPES`; decides the status.
    detail : str
        Human-readable explanation of this occurrence.
    extra : dict, optional
        Extension members (e.g. ``errors`` for parameter validation).
    """

    def __init__(self, code: str, detail: str, extra: dict[str, Any] | None = None) -> None:
        if code not in PROBLEM_TYPES:
            raise KeyError(f"unregistered problem code {code!r}")
        super().__init__(detail)
        self.code = code
        self.detail = detail
        self.extra = extra

    @property
    def status(self) -> int:
        return PROBLEM_TYPES[self.code][0]


def code_for_library_error(code: str) -> str:
    """Service code for a library error's ``code``; unknown ones are 422 ``invalid_input``."""
    return code if code in PROBLEM_TYPES and PROBLEM_TYPES[code][0] != 500 else "invalid_input"


def problem_body(
    code: str,
    detail: str,
    *,
    instance: str | None = None,
    request_id: str | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The problem document, members in a fixed order."""
    status = PROBLEM_TYPES[code][0]
    body: dict[str, Any] = {
        "type": TYPE_PREFIX + code,
        "title": HTTPStatus(status).phrase,
        "status": status,
        "detail": detail,
        "code": code,
    }
    if instance is not None:
        body["instance"] = instance
    if request_id is not None:
        body["request_id"] = request_id
    if extra:
        body.update(extra)
    return body
