"""schemathesis hooks for tests/test_service_fuzz.py (``SCHEMATHESIS_HOOKS``): one check.

A schema can say "a PNG" but not "a PNG of a part", so schemathesis.toml lets
``positive_data_acceptance`` take 400/413/415/422 for schema-valid requests; this check
keeps that allowance to refusals for what the picture or boundary *shows*, and to the
rules OpenAPI cannot state: ``center_of_mass`` in the query and the body at once; the
calibration forms, checked together (at most one of them, ``camera_matrix`` with
``dist_coeffs``, an invertible homography, a named file that exists on this server); a
work area (``roi``) inside *this* picture; ``at`` and ``roi`` with an image body only; a
keep-out zone's geometry and its place in this picture.
A schema-valid request refused for anything else (a parameter out of range, an unknown
field, a malformed pair) still fails.
"""

from __future__ import annotations

import re
from typing import Any

import schemathesis

#: Refusals for content, which no schema can express.
CONTENT_VERDICTS = frozenset(
    {"image_too_large", "unsupported_image", "no_object", "invalid_boundary", "invalid_input",
     "too_many_boundary_points", "empty_body", "no_chessboard"}
)  # fmt: skip


#: Parameters whose refusals depend on each other, on the picture or on the server's files.
_CROSS_FIELD = (
    "give one calibration form",
    "calibration",
    "homography",
    "camera_matrix",
    "dist_coeffs",
    "roi ",
    "at and roi apply to images only",
    "at=(",  # outside the picture
    "center_of_mass=(",  # outside the picture, or far outside the boundary
)


#: Refusals of a keep-out zone that no schema can state: a polygon that
#: intersects itself, repeats a vertex or has no area, JSON in a query string, a zone
#: outside this picture, a zone given both in the query and in the body.
_ZONE_GEOMETRY = re.compile(
    r"keep_out(\[\d+\](\[\d+\])*(: (the polygon|not valid JSON|a rectangle|a polygon)| lies "
    r"outside| must be)|: \d+ zones| given both)"
)


@schemathesis.check
def refused_only_for_content(ctx: Any, response: Any, case: Any) -> bool | None:
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive:
        return None
    if response.status_code in (400, 413, 415, 422):
        problem = response.json()
        code = problem.get("code")
        if code in CONTENT_VERDICTS:
            return None
        # The one rule of form that OpenAPI cannot state: a centre of mass in the query
        # and in the JSON body at once (each alone is schema-valid).
        detail = problem.get("detail", "")
        if code == "malformed_boundary" and "given both" in detail:
            return None
        if code == "invalid_parameter" and detail.startswith(_CROSS_FIELD):
            return None
        # A keep-out zone's geometry (a simple polygon, a zone given as JSON in a string)
        # and its place in *this* picture: what a schema cannot state.
        if code == "invalid_parameter" and _ZONE_GEOMETRY.match(detail):
            return None
        raise AssertionError(f"schema-valid request refused for its form: {code!r}")
    return None
