"""The OpenAPI document: descriptions, request bodies, and every response with examples.

``openapi/openapi.json`` is this document, exported by ``python -m service.openapi_export``;
a test fails when the two drift. Nothing here depends on settings, so the document is the
same for every deployment.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection
from typing import Any, Literal

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute

from dualgrasp import GraspParams, Quality

from .limits import IMAGE_MEDIA_TYPES
from .models import BoundaryRequest, Problem
from .params import markdown_from_rst
from .problems import PROBLEM_TYPES, RETRY_AFTER_S, problem_body

__all__ = ["build_openapi", "grasp_responses", "operation_id"]

DESCRIPTION = """\
POST a picture of a planar part (or its boundary as points) and get back four frictionless
contact points in force closure, chosen in the dual force space as in *Planning Four
Grasping Points from Images of Planar Objects*.

Coordinates are those of the input image: x = column, y = row, origin at the centre of
the top-left pixel, y down; units and sign conventions are in `docs/conventions.md`.

Errors are `application/problem+json` (RFC 9457) with a stable machine-readable `code`.
Every response carries an `X-Request-ID` header (the client's, when it sent a sane one).
When the service runs with `DUALGRASP_API_KEYS`, `/v1/*` needs `Authorization: Bearer <key>`.
"""

_BODY_TYPES = """
The body is one of:

- `multipart/form-data` with the image file in the field `image` and, optionally, a
  segmentation made elsewhere in the field `mask` (a one-channel image of the image's size;
  part pixels: the 1s of a mask of only 0 and 1, else from half the range up, `>= 128` in
  8 bits, `>= 32768` in 16 bits, so a mask saved as JPEG keeps its ringing out; then nothing
  is thresholded); a `mask` alone is planned as the picture;
- the raw image bytes (`image/png`, `image/jpeg`, `image/bmp`, `image/tiff`, `image/webp` or
  `application/octet-stream`): the format is decided from the bytes' signature, not the header;
- `application/json`: `{"boundary": [[x, y], ...], "center_of_mass": [x, y]}` (the centre of
  mass is optional).

Parameters are query parameters, the same for every body type.
"""

GRASP_DESCRIPTION = (
    "Plan four grasping points. `found: false` is a 200 answer with `contacts: []` and a "
    "`reason`. Identical requests give byte-identical answers except `timings_ms`.\n" + _BODY_TYPES
)
OVERLAY_DESCRIPTION = (
    "The same computation, rendered as a PNG: the part with its boundary, centre of mass, "
    "the four contacts with their inward normals, and beside it the dual force space "
    "(positive and negative dual points, the chosen four marked).\n" + _BODY_TYPES
)

_BINARY = {"type": "string", "format": "binary"}

BOUNDARY_EXAMPLE = {
    "boundary": [[0, 0], [4, 0], [8, 0], [8, 4], [8, 8], [4, 8], [0, 8], [0, 4]],
    "center_of_mass": None,
}

GRASP_REQUEST_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "description": "An image (multipart or raw bytes) or a boundary (JSON).",
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["image"],
                    "properties": {
                        "image": {**_BINARY, "description": "The image file."},
                        "mask": {
                            **_BINARY,
                            "description": "Optional segmentation of the image: a one-channel "
                            "image of the same size (PNG; JPEG works too). Part pixels: the 1s "
                            "of a mask holding only 0 and 1, else those from half the range "
                            "up: >= 128 in 8 bits, >= 32768 in 16 bits (a JPEG's ringing "
                            "stays out). No thresholding then. Alone, it is planned as the "
                            "picture.",
                        },
                    },
                    # Any other field is refused (400 unexpected_field).
                    "additionalProperties": False,
                }
            },
            **{media: {"schema": _BINARY} for media in IMAGE_MEDIA_TYPES},
            "application/json": {
                "schema": {"$ref": "#/components/schemas/BoundaryRequest"},
                "example": BOUNDARY_EXAMPLE,
            },
        },
    }
}


def _example_params(**effective: Any) -> dict[str, Any]:
    """Every GraspParams field: the values echoed by a real run, declared defaults for any
    field added since (so the example stays a valid instance of the schema)."""
    declared = dataclasses.asdict(GraspParams())
    return {name: effective.get(name, value) for name, value in declared.items()}


def _example_quality(**real: float) -> dict[str, Any]:
    """Every Quality field: a real run's values, defaults for fields added since."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(Quality):
        out[f.name] = real.get(f.name, f.default)
    return out


_PAPER = {
    "profile": "paper",
    "neighbors": 10,
    "max_fit_error": 1.0,
    "margin": 0.0,
    "select": "first",
    "min_quality": 0.0,
    "contact_tolerance": 0.0,
    "min_contact_distance": 0.0,
    "com_inside": False,
    "threshold": None,
    "invert": None,
    "finger_width": 0.0,
}

_SQUARE_PART: dict[str, Any] = {
    "id": 0,
    "bbox": [15, 15, 50, 50],
    "area": 2500,
    "center_of_mass": [39.5, 39.5],
    "touches_border": False,
    "cut_edges": [],
    "note": None,
    "not_a_part": None,
    "edge_share": 1.0,
    "edge_contrast": None,
}

# A real answer (frozen): the paper's 50 x 50 square at (15, 15) in an 80 x 80 image.
GRASP_EXAMPLE: dict[str, Any] = {
    "found": True,
    "condition": "cross",
    "contacts": [
        {"index": 44, "point": [59.0, 15.0], "normal": [0.0, 1.0],
         "dual": [-0.05128205128205128, 0.0], "sign": 1},
        {"index": 54, "point": [64.0, 20.0], "normal": [-1.0, 0.0],
         "dual": [0.0, 0.05128205128205128], "sign": -1},
        {"index": 142, "point": [20.0, 64.0], "normal": [0.0, -1.0],
         "dual": [0.05128205128205128, 0.0], "sign": 1},
        {"index": 152, "point": [15.0, 59.0], "normal": [1.0, 0.0],
         "dual": [0.0, -0.05128205128205128], "sign": -1},
    ],
    "center_of_mass": [39.5, 39.5],
    "quality": _example_quality(
        epsilon=0.3737923785174552,
        torque_scale=34.64823227814083,
        region_epsilon=0.3737923785174552,
        closure_probability=1.0,
    ),
    "search": {
        "tested": 7,
        "tested_positive": 3,
        "tested_negative": 4,
        "candidates": 160,
        "boundary_points": 196,
    },
    "timings_ms": {
        "decode": 0.288,
        "boundary": 8.098,
        "normals": 0.404,
        "duals": 0.13,
        "search": 1.908,
        "quality": 0.235,
        "total": 11.064,
    },
    "reason": None,
    "reason_code": None,
    "orientation_reversed": False,
    "params": _example_params(**{**_PAPER, "min_area": 16}),
    "object": _SQUARE_PART,
    "objects": [_SQUARE_PART],
    "objects_truncated": False,
    "exif_orientation": 1,
}  # fmt: skip

# A real answer (frozen): an ellipse given as 400 points, asked for min_quality=0.99.
NOT_FOUND_EXAMPLE: dict[str, Any] = {
    "found": False,
    "condition": None,
    "contacts": [],
    "center_of_mass": [300.0, 200.0],
    "quality": _example_quality(epsilon=0.0, torque_scale=120.0, region_epsilon=0.0),
    "search": {
        "tested": 4,
        "tested_positive": 2,
        "tested_negative": 2,
        "candidates": 396,
        "boundary_points": 400,
    },
    "timings_ms": {
        "decode": 0.0,
        "boundary": 0.545,
        "normals": 0.361,
        "duals": 0.093,
        "search": 0.843,
        "quality": 0.431,
        "total": 2.272,
    },
    "reason": "the best grasp found reaches epsilon 0.3148, below the quality floor "
    "min_quality=0.99: the part has no frictionless form closure at that margin (0 of the "
    "400 boundary points have a tangent fit error of 1 or more, 4 have a normal through the "
    "centre of mass; 396 candidates remain)",
    "reason_code": "below_quality_floor",
    "orientation_reversed": False,
    "params": _example_params(**{**_PAPER, "min_quality": 0.99}),
    "object": None,
    "objects": [],
    "objects_truncated": False,
    "exif_orientation": None,
}

_EXAMPLE_DETAILS = {
    "malformed_json": "the body is not valid JSON: Expecting value: line 1 column 1 (char 0)",
    "malformed_boundary": "boundary[3] is not an [x, y] pair of numbers",
    "malformed_multipart": "Missing boundary in multipart.",
    "missing_image": "no file in the multipart field 'image' (or 'mask')",
    "unexpected_field": "unexpected multipart field(s) 'neighbors': only the file fields "
    "'image' and 'mask' are read; parameters go in the query string",
    "empty_body": "the request has no body",
    "unknown_parameter": "unknown query parameter 'neighbours'",
    "malformed_request": "query parameter 'margin' given more than once",
    "unauthorized": "the bearer key is not valid",
    "body_too_large": "the request body (31457280 bytes) exceeds 20971520 bytes",
    "body_timeout": "the request body did not arrive within 40 s (1048576 bytes received); "
    "see DUALGRASP_BODY_TIMEOUT_S",
    "header_timeout": "the request's headers did not arrive within 10 s "
    "(DUALGRASP_HEADER_TIMEOUT_S)",
    "headers_too_large": "the request line and headers exceed 16384 bytes",
    "image_too_large": "the image declares 50000 x 50000 = 2500000000 pixels; "
    "the limit is 40000000",
    "too_many_boundary_points": "250000 boundary points; the limit is 100000",
    "unsupported_media_type": "'text/plain' is not accepted",
    "unsupported_image": "the bytes are not a PNG, JPEG, BMP, TIFF or WebP image",
    "invalid_parameter": "neighbors must be an even integer from 2 to 200",
    "calibration_image_size": "calibration 'cell-3' was made for 1920 x 1080 px pictures, "
    "but this picture is 960 x 540 px: its pixels are not the calibrated ones (binned, "
    "cropped or another camera mode), so the mm would be wrong. Send the camera's full "
    "picture (roi=x,y,w,h looks at part of it), or calibrate at this size",
    "no_object": "the image holds no object: it is uniform after thresholding",
    "invalid_boundary": "the boundary crosses itself",
    "invalid_input": "the input cannot be used",
    "no_chessboard": "no chessboard of 9 x 6 inner corners found in the picture",
    "internal_error": "unexpected error in the service",
    "queue_full": "all 2 workers are busy and 64 requests are already waiting",
    "worker_lost": "the worker process died while computing this request",
    "not_ready": "every worker is busy and the queue is full",
    "shutting_down": "the service is stopping",
    "not_alive": "the worker pool has given up starting workers",
    "uploads_full": "request bodies of 266338304 bytes are being received or computed; this one "
    "(4194304 bytes) would pass DUALGRASP_MAX_INFLIGHT_BYTES=268435456",
    "timeout": "the computation ran past the limit of 5 s; its worker was replaced",
    "not_found": "Not Found",
    "method_not_allowed": "Method Not Allowed",
}

_RETRY_AFTER_HEADER = {
    "Retry-After": {
        "description": f"Seconds to wait before retrying (always {RETRY_AFTER_S}).",
        "schema": {"type": "integer"},
    }
}
_REQUEST_ID_HEADER = {
    "X-Request-ID": {
        "description": "The request id: the client's X-Request-ID when sane, else generated.",
        "schema": {"type": "string"},
    }
}

_STATUS_DESCRIPTIONS = {
    400: "Malformed request.",
    401: "Missing or wrong bearer key (only when DUALGRASP_API_KEYS is set).",
    408: "The body (or the headers) did not arrive within its deadline; the connection is closed.",
    413: "Body over the byte limit, image over the pixel limit, or too many boundary points.",
    415: "Not a supported Content-Type, or not a supported image.",
    431: "The request line and headers exceed 16 KiB.",
    422: "Well-formed but unusable: a bad parameter value, no object, an invalid boundary.",
    500: "A bug in the service; never caused by what a client sends.",
    503: "Busy (queue full), a worker lost, or stopping: retry after Retry-After seconds.",
    504: "The computation ran past DUALGRASP_TIMEOUT_S; the worker was replaced.",
}

_V1_STATUSES = (400, 401, 408, 413, 415, 422, 431, 500, 503, 504)
_V1_EXCLUDED = {"not_found", "method_not_allowed", "not_alive"}


def _problem_response(status: int, codes: list[str]) -> dict[str, Any]:
    response: dict[str, Any] = {
        "description": _STATUS_DESCRIPTIONS.get(status, PROBLEM_TYPES[codes[0]][1]),
        "content": {
            "application/problem+json": {
                "schema": {"$ref": "#/components/schemas/Problem"},
                "examples": {
                    code: {
                        "summary": PROBLEM_TYPES[code][1],
                        "value": problem_body(
                            code,
                            _EXAMPLE_DETAILS[code],
                            instance="/v1/grasp",
                            request_id="7f1c0e2a9b4d4c31a5e8d6b2c0f9e1a3",
                        ),
                    }
                    for code in codes
                },
            }
        },
    }
    if status == 503:
        response["headers"] = _RETRY_AFTER_HEADER
    return response


def grasp_responses(output: Literal["json", "png"]) -> dict[int | str, dict[str, Any]]:
    """Every response of ``/v1/grasp`` (``json``) or ``/v1/grasp/overlay`` (``png``)."""
    responses: dict[int | str, dict[str, Any]] = {}
    if output == "json":
        responses[200] = {
            "description": "The planner's answer (also when no grasp exists).",
            "headers": _REQUEST_ID_HEADER,
            "content": {
                "application/json": {
                    "examples": {
                        "found": {"summary": "A grasp", "value": GRASP_EXAMPLE},
                        "not_found": {"summary": "No grasp exists", "value": NOT_FOUND_EXAMPLE},
                    }
                }
            },
        }
    else:
        responses[200] = {
            "description": "The overlay: the part and its grasp beside the dual force space.",
            "headers": _REQUEST_ID_HEADER,
            "content": {"image/png": {"schema": _BINARY}},
        }
    responses.update(_v1_problems(_V1_EXCLUDED | _CALIBRATE_ONLY))
    return responses


#: Codes only ``POST /v1/calibrate`` answers with.
_CALIBRATE_ONLY = {"no_chessboard"}
#: Codes ``POST /v1/calibrate`` never answers with (it plans nothing with a calibration).
_GRASP_ONLY = {"calibration_image_size"}

HEALTH_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "Liveness: the process serves and its worker pool is alive (also "
        "when every worker is busy, or one is being replaced).",
        "content": {"application/json": {"example": {"status": "ok"}}},
    },
    400: _problem_response(400, ["unknown_parameter", "malformed_request"]),
    503: _problem_response(503, ["not_alive"]),
}
READY_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "The pool can take work now or within the queue bound.",
        "content": {
            "application/json": {
                "example": {
                    "status": "ready",
                    "workers": 2,
                    "workers_configured": 2,
                    "degraded": False,
                    "busy": 1,
                    "waiting": 0,
                    "queue_size": 64,
                    "upload_bytes_held": 1048576,
                    "upload_bytes_free": 267386880,
                }
            }
        },
    },
    400: _problem_response(400, ["unknown_parameter", "malformed_request"]),
    503: _problem_response(503, ["not_ready"]),
}
METRICS_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {
        "description": "Prometheus text exposition format; never refused because the pool is busy.",
        "content": {
            "text/plain; version=0.0.4; charset=utf-8": {
                "schema": {"type": "string"},
                "example": "# HELP dualgrasp_pool_workers_busy Workers computing.\n"
                "# TYPE dualgrasp_pool_workers_busy gauge\n"
                "dualgrasp_pool_workers_busy 1.0\n",
            }
        },
    },
    400: _problem_response(400, ["unknown_parameter", "malformed_request"]),
}


#: Ranges of the planner parameters, as ``dualgrasp.GraspParams`` checks them (422 outside;
#: tests/test_service_openapi.py probes every bound against the library).
PARAMETER_BOUNDS: dict[str, dict[str, float]] = {
    "neighbors": {"minimum": 2, "maximum": 200, "multipleOf": 2},
    "max_fit_error": {"exclusiveMinimum": 0},
    "margin": {"minimum": 0, "exclusiveMaximum": 1},
    "min_quality": {"minimum": 0, "exclusiveMaximum": 1},
    "contact_tolerance": {"minimum": 0, "maximum": 1e6},
    "min_contact_distance": {"minimum": 0},
    "threshold": {"minimum": 0, "maximum": 65535},
    "min_area": {"minimum": 1, "maximum": 2**40},
    "max_objects": {"minimum": 1, "maximum": 1024},
    "finger_width": {"minimum": 0, "maximum": 1e6},
    "max_span": {"exclusiveMinimum": 0, "maximum": 1e6},
    "min_region": {"minimum": 0, "maximum": 1e6},
    "alternatives": {"minimum": 0, "maximum": 8},
    # Service options (dualgrasp.Calibration and POST /v1/calibrate check these).
    "mm_per_px": {"minimum": 1e-6, "maximum": 1e3},
    "square_mm": {"exclusiveMinimum": 0},
}


_NUMBER = r"[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]{1,2})?"
#: Shapes of the string parameters (a subset of what the service parses: finite numbers).
_INT = r"[0-9]{1,6}"


#: The calibration forms' numbers may have three-digit exponents: a homography of 1e103
#: (which once overflowed in the library) is schema-valid, and refused by the library's check.
_WIDE_NUMBER = _NUMBER.replace("{1,2}", "{1,3}")


def _numbers(count: str, number: str = _NUMBER) -> str:
    return f"^ *{number}( *, *{number}){{{count}}} *$"


# A keep-out rectangle x,y,w,h (w, h > 0; |x|, |y| <= 1e7 as the library bounds them), or
# a JSON zone or list of zones (its geometry, a simple polygon, is the library's check).
_COORD = r"-?[0-9]{1,7}(\.[0-9]{0,6})?"
_POSITIVE = r"([1-9][0-9]{0,6}(\.[0-9]{0,6})?|0?\.[0-9]{0,5}[1-9])"
_ZONE = (
    rf"^ *{_COORD} *, *{_COORD} *, *{_POSITIVE} *, *{_POSITIVE} *$"
    r"|^ *\[.*\] *$"
)

PARAMETER_PATTERNS: dict[str, str] = {
    "keep_out": _ZONE,
    "center_of_mass": _numbers("1"),
    "at": _numbers("1"),
    "roi": f"^ *{_INT} *, *{_INT} *, *{_INT} *, *{_INT} *$",
    "homography": _numbers("8", _WIDE_NUMBER),
    "camera_matrix": _numbers("3", _WIDE_NUMBER),
    "dist_coeffs": _numbers("3,4", _WIDE_NUMBER),
    "calibration": r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$",
    "inner_corners": r"^([3-9]|[1-9][0-9]|100)x([3-9]|[1-9][0-9]|100)$",
}


def _add_bounds(schema: dict[str, Any]) -> None:
    """Put the parameter ranges into the schema (the prose alone told clients nothing)."""
    for item in schema["paths"].values():
        for op in item.values():
            for param in op.get("parameters", []):
                pattern = PARAMETER_PATTERNS.get(param["name"])
                for branch in param["schema"].get("anyOf", [param["schema"]]):
                    if pattern and branch.get("type") == "string":
                        branch["pattern"] = pattern
                    items = branch.get("items", {})
                    if pattern and branch.get("type") == "array" and items.get("type") == "string":
                        items["pattern"] = pattern  # a repeatable parameter: each value
                bounds = PARAMETER_BOUNDS.get(param["name"])
                if bounds is None:
                    continue
                target = param["schema"]
                for branch in target.get("anyOf", [target]):
                    if branch.get("type") in ("integer", "number"):
                        branch.update(bounds)


def _optional_security(schema: dict[str, Any]) -> None:
    """``/v1/*`` needs a bearer key only when DUALGRASP_API_KEYS is set: say both (the empty
    requirement ``{}`` is "no authentication")."""
    for item in schema["paths"].values():
        for op in item.values():
            if op.get("security") == [{"bearer": []}]:
                op["security"] = [{"bearer": []}, {}]


def build_openapi(app: FastAPI) -> dict[str, Any]:
    """The document FastAPI serves at ``/openapi.json``, with the shared schemas added."""
    if app.openapi_schema:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title,
        version=app.version,
        summary=app.summary,
        description=app.description,
        routes=app.routes,
        tags=[
            {"name": "grasp", "description": "Grasp planning."},
            {"name": "operations", "description": "Health, readiness and metrics."},
        ],
    )
    _restore_examples(app, schema)
    _add_bounds(schema)
    _optional_security(schema)
    schemas = schema.setdefault("components", {}).setdefault("schemas", {})
    template = "#/components/schemas/{model}"
    schemas["BoundaryRequest"] = BoundaryRequest.model_json_schema(ref_template=template)
    schemas["Problem"] = Problem.model_json_schema(ref_template=template)
    schema["components"]["schemas"] = dict(sorted(schemas.items()))
    _plain_markdown(schema)
    app.openapi_schema = schema
    return schema


def _restore_examples(app: FastAPI, schema: dict[str, Any]) -> None:
    """Put the examples back as written: FastAPI drops ``null`` members everywhere in the
    document (``exclude_none``), which would make ``"reason": null`` vanish from them."""
    for route in app.routes:
        if not isinstance(route, APIRoute) or not route.include_in_schema:
            continue
        for method in route.methods or ():
            op = schema["paths"][route.path_format][method.lower()]
            for status, response in route.responses.items():
                for media, content in response.get("content", {}).items():
                    target = op["responses"][str(status)]["content"][media]
                    for key in ("example", "examples"):
                        if key in content:
                            target[key] = content[key]
            extra = (route.openapi_extra or {}).get("requestBody", {}).get("content", {})
            for media, content in extra.items():
                if "example" in content:
                    op["requestBody"]["content"][media]["example"] = content["example"]


# --------------------------------------------------------------------------- calibration

CALIBRATE_DESCRIPTION = (
    "Calibrate a cell: lay a printed chessboard where the parts lie, take one picture with "
    "the cell's camera and POST it (multipart, field `image`, or raw bytes). The answer is "
    "the JSON a calibration file holds: the `homography` from the picture's pixels to the "
    "board's plane in mm (origin at the first inner corner, X along its row), its "
    "`reprojection_error_px`, the `board` and the `image_size` (pictures of another "
    "size are then refused: 422 `calibration_image_size`). Save it as "
    "`NAME.json` in `DUALGRASP_CALIBRATION_DIR` and plan with `calibration=NAME`, or pass "
    "its `homography` as the query parameter. A picture without the board is a 422 "
    "`no_chessboard`."
)

CALIBRATE_EXAMPLE: dict[str, Any] = {
    "homography": [
        0.1353793421077658,
        -0.029186408687328944,
        -28.319806044909512,
        -3.4375124196507347e-06,
        0.14703556571632165,
        -49.168890011446464,
        -8.12765956565035e-08,
        -0.00036492032154527887,
        1.0,
    ],
    "reprojection_error_px": 0.1461,
    "board": {"inner_corners": [9, 6], "square_mm": 20.0},
    "image_size": [1600, 1200],
    "note": "chessboard 9x6 inner corners, 20 mm squares; origin at the first inner corner, "
    "X along its row",
}

CALIBRATE_REQUEST_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "description": "A picture of the chessboard (multipart or raw bytes).",
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["image"],
                    "properties": {"image": {**_BINARY, "description": "The picture."}},
                    # Any other field is refused (400 unexpected_field).
                    "additionalProperties": False,
                }
            },
            **{media: {"schema": _BINARY} for media in IMAGE_MEDIA_TYPES},
        },
    }
}


def calibrate_responses() -> dict[int | str, dict[str, Any]]:
    """Every response of ``POST /v1/calibrate``."""
    responses: dict[int | str, dict[str, Any]] = {
        200: {
            "description": "The calibration (the content of a calibration file).",
            "headers": _REQUEST_ID_HEADER,
            "content": {"application/json": {"example": CALIBRATE_EXAMPLE}},
        }
    }
    responses.update(_v1_problems(_V1_EXCLUDED | _GRASP_ONLY))
    return responses


def _v1_problems(excluded: Collection[str]) -> dict[int | str, dict[str, Any]]:
    """The problem responses of a ``/v1/*`` operation: every code of each status but
    ``excluded``."""
    return {
        status: _problem_response(
            status,
            [c for c, (s, _) in PROBLEM_TYPES.items() if s == status and c not in excluded],
        )
        for status in _V1_STATUSES
    }


def operation_id(route: APIRoute) -> str:
    """The operationId of a route that does not set one: its function's name in lowerCamelCase
    (``get_calibration`` -> ``getCalibration``), never FastAPI's ``name_path_method``, so
    generated clients get readable, stable names. The published ids are set explicitly
    (``planGrasp``, ``renderOverlay``, ``getHealth``, ``getReadiness``, ``getMetrics``)."""
    first, *rest = route.name.split("_")
    return first + "".join(word[:1].upper() + word[1:] for word in rest)


def _plain_markdown(node: Any) -> None:
    """Every ``description`` and ``summary`` in plain Markdown: docstrings of the library and
    of the models are numpydoc (reST roles, double backticks), which viewers show raw."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ("description", "summary") and isinstance(value, str):
                node[key] = markdown_from_rst(value)
            else:
                _plain_markdown(value)
    elif isinstance(node, list):
        for item in node:
            _plain_markdown(item)
