"""Problem responses (``service/errors.py``), in-process: no app, no server.

Its own tests: every problem code's answer, its status, headers and body, against the
registry in ``service/problems.py`` and RFC 9457's members.
"""

from __future__ import annotations

import json

import pytest

from service.errors import CLOSE_CONNECTION, PROBLEM_CONTENT_TYPE, problem_response
from service.problems import PROBLEM_TYPES, RETRY_AFTER_S


@pytest.mark.parametrize("code", sorted(PROBLEM_TYPES))
def test_every_code_is_answered_with_its_status_and_document(code: str) -> None:
    status = PROBLEM_TYPES[code][0]
    r = problem_response(code, "what went wrong", instance="/v1/x", request_id="abc")
    assert r.status_code == status
    assert r.headers["content-type"] == PROBLEM_CONTENT_TYPE == "application/problem+json"
    doc = json.loads(r.body)
    assert doc["status"] == status and doc["code"] == code
    assert doc["type"] == "urn:dualgrasp:problem:" + code
    assert doc["detail"] == "what went wrong"
    assert (doc["instance"], doc["request_id"]) == ("/v1/x", "abc")
    # Retry-After exactly on 503 (a client's retry is bounded by it), the Bearer
    # challenge exactly on 401 (RFC 6750).
    assert r.headers.get("retry-after") == (str(RETRY_AFTER_S) if status == 503 else None)
    challenge = 'Bearer realm="dualgrasp"' if status == 401 else None
    assert r.headers.get("www-authenticate") == challenge


def test_the_document_is_compact_utf8_with_extra_members() -> None:
    r = problem_response("invalid_parameter", "min_quality ≥ 0", extra={"parameter": "q"})
    assert b'", "' not in r.body and b'": ' not in r.body  # no padding
    assert "≥".encode() in r.body  # not \\u2265
    doc = json.loads(r.body)
    assert doc["parameter"] == "q" and "instance" not in doc and "request_id" not in doc
    assert int(r.headers["content-length"]) == len(r.body)


def test_connection_close_codes_are_problem_codes() -> None:
    """Every code answered with ``Connection: close`` is one the registry knows, and the
    early refusals (before the body is read) are among them."""
    assert set(PROBLEM_TYPES) >= CLOSE_CONNECTION
    assert {"unauthorized", "body_too_large", "uploads_full", "header_timeout"} <= CLOSE_CONNECTION
