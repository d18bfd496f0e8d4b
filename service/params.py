"""Query parameters of ``/v1/grasp*``, derived from :class:`dualgrasp.GraspParams`.

Every field of ``GraspParams`` becomes a query parameter with the field's type, default
and the description from its numpydoc docstring, so a field added to the library is
exposed (and documented in the OpenAPI) without touching this module. Service-only
options (``include_dual_points``, ``center_of_mass``, ``at``, ``roi``) are appended, and so
are the forms of the ``calibration`` field (a :class:`dualgrasp.Calibration`, not a query
value): ``mm_per_px``, ``homography``, ``camera_matrix``, ``dist_coeffs`` and
``calibration=NAME`` (a file of ``DUALGRASP_CALIBRATION_DIR``), all parsed into that one
value here.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
from dataclasses import dataclass
from typing import Annotated, Any, get_type_hints

from fastapi import Query, Request
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import QueryParams

from dualgrasp import Calibration, GraspParams, InvalidParameterError, calibration_from_options
from dualgrasp._keepout import parse_zones

from .problems import ProblemError

__all__ = [
    "GraspQuery",
    "grasp_params_fields",
    "grasp_query",
    "markdown_from_rst",
    "numpydoc_section",
    "query_parameter_names",
    "reject_unknown_query",
]


@dataclass(frozen=True, slots=True)
class GraspQuery:
    """The parsed query: planner parameters and service options."""

    params: GraspParams
    include_dual_points: bool = False
    center_of_mass: tuple[float, float] | None = None
    at: tuple[float, float] | None = None
    roi: tuple[int, int, int, int] | None = None


#: Service options, documented here (planner parameters are documented by the library).
_OPTIONS: dict[str, tuple[Any, Any, str]] = {
    "include_dual_points": (
        bool,
        False,
        "Add `dual_points`: every candidate's dual point (1/px) and torque sign, in the "
        "search order. Ignored by the overlay endpoint.",
    ),
    "center_of_mass": (
        str | None,
        None,
        "Override of the centre of mass as `x,y` (px), for parts of non-uniform density. "
        "For a JSON body it may be given in the body instead, not in both. Outside the "
        "picture, or for a JSON boundary more than the part's size outside its bounding "
        "box: 422 `invalid_parameter`.",
    ),
    "at": (
        str | None,
        None,
        "Plan the part at this pixel, `x,y` (px): the part holding it, else the nearest "
        "one within 20 px, else 422 `no_object` (with the distance). Outside the picture: "
        "422 `invalid_parameter`, before any segmenting. Images only.",
    ),
    "roi": (
        str | None,
        None,
        "Work area `x,y,w,h` (px, integers): only this rectangle of the picture is looked "
        "at; parts its edge cuts are cut parts; coordinates stay the whole picture's. "
        "Outside the picture, empty or negative: 422 `invalid_parameter`. Images only.",
    ),
}

#: The calibration forms (at most one per request), parsed into ``GraspParams.calibration``.
_CALIBRATION_OPTIONS: dict[str, tuple[Any, Any, str]] = {
    "mm_per_px": (
        float | None,
        None,
        "Plan in mm: millimetres per pixel (a camera looking straight down at the part's "
        "plane). Length parameters are then in mm.",
    ),
    "homography": (
        str | None,
        None,
        "Plan in the part's plane, in mm: `h11,h12,h13,h21,h22,h23,h31,h32,h33`, the "
        "row-major 3 x 3 matrix mapping a pixel (x, y, 1) to the plane (X, Y, W) in mm "
        "(finite, invertible). Length parameters are then in mm.",
    ),
    "camera_matrix": (
        str | None,
        None,
        "`fx,fy,cx,cy` (px): with `dist_coeffs`, undo the lens distortion before "
        "`mm_per_px` or `homography` (OpenCV's model, as cv2.undistortPoints with P = K).",
    ),
    "dist_coeffs": (
        str | None,
        None,
        "`k1,k2,p1,p2[,k3]`: OpenCV's distortion coefficients, with `camera_matrix`.",
    ),
    "calibration": (
        str | None,
        None,
        "Plan in mm with the named calibration: the file NAME.json in "
        "DUALGRASP_CALIBRATION_DIR (as written by `dualgrasp calibrate` or "
        "POST /v1/calibrate), read again whenever it changes. At most one of "
        "mm_per_px, homography and calibration.",
    ),
}
#: The keep-out zones: a query option of its own, the one that may repeat.
_ZONE_OPTIONS: dict[str, tuple[Any, Any, str]] = {
    "keep_out": (
        list[str] | None,
        None,
        "Keep-out zones no finger may touch (px; mm in the part's plane with a calibration, "
        "as the answer's `units` say): repeat `keep_out=x,y,w,h` (a rectangle, w and h > 0) "
        "or give JSON: a rectangle `[x, y, w, h]`, a simple polygon `[[x, y], ...]` (3 to "
        "256 vertices), or a list of zones `[[x, y, w, h], [[x, y], ...]]`. At most 64 "
        "zones. No contact, nor the fingertip's disc of diameter `finger_width` about it, "
        "overlaps a zone; the grasp is searched among the points left (`found: false`, "
        "`reason_code: keep_out` when none is). A self-intersecting polygon, a NaN, more "
        "than 64 zones or a zone wholly outside the picture: 422 `invalid_parameter` "
        "naming the zone (`keep_out[i]`). For a JSON body it may be given in the body "
        "instead (`keep_out`), not in both.",
    ),
}
#: ``GraspParams`` fields that are not query values (given through other options).
_NOT_QUERY = frozenset({"calibration", "keep_out"})
#: Query parameters that may be given more than once.
_REPEATABLE = frozenset({"keep_out"})


def grasp_params_fields() -> list[tuple[str, Any, Any, str]]:
    """``(name, type, default, description)`` of every :class:`GraspParams` field."""
    hints = get_type_hints(GraspParams)
    docs = numpydoc_section(GraspParams.__doc__ or "", "Parameters")
    out = []
    for f in dataclasses.fields(GraspParams):
        default = f.default if f.default is not dataclasses.MISSING else None
        out.append((f.name, hints[f.name], default, docs.get(f.name, "")))
    return out


def query_parameter_names() -> frozenset[str]:
    """Every query parameter ``/v1/grasp*`` accepts."""
    return frozenset(
        [name for name, *_ in grasp_params_fields() if name not in _NOT_QUERY]
        + list(_OPTIONS)
        + list(_CALIBRATION_OPTIONS)
        + list(_ZONE_OPTIONS)
    )


def _build_dependency() -> Any:
    fields = [f for f in grasp_params_fields() if f[0] not in _NOT_QUERY]
    param_names = [name for name, *_ in fields]
    parameters = [
        inspect.Parameter("request", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=Request)
    ]
    for name, typ, default, doc in fields:
        parameters.append(_query_parameter(name, typ, default, doc))
    for name, (typ, default, doc) in _OPTIONS.items():
        parameters.append(_query_parameter(name, typ, default, doc))
    for name, (typ, default, doc) in _CALIBRATION_OPTIONS.items():
        parameters.append(_query_parameter(name, typ, default, doc))
    for name, (typ, default, doc) in _ZONE_OPTIONS.items():
        parameters.append(_query_parameter(name, typ, default, doc))

    # A coroutine, so FastAPI calls it on the event loop: a plain ``def`` dependency is run
    # in the threadpool, a round trip of two thread switches on every request for
    # microseconds of parsing. Only the one blocking step, reading a named calibration's
    # file, goes to a thread (see _calibration).
    # Unknown and repeated parameters are refused before this runs, by the routes'
    # reject_unknown_query dependency (one check, for every route).
    async def grasp_query(request: Request, **values: Any) -> GraspQuery:
        calibration = await _calibration(request, values)
        try:
            zones = () if values["keep_out"] is None else parse_zones(values["keep_out"])
            params = GraspParams(
                **{name: values[name] for name in param_names},
                calibration=calibration,
                keep_out=zones,
            )
        except InvalidParameterError as exc:
            raise ProblemError("invalid_parameter", exc.detail) from None
        return GraspQuery(
            params=params,
            include_dual_points=bool(values["include_dual_points"]),
            center_of_mass=_parse_point(values["center_of_mass"]),
            at=_parse_point(values["at"], "at"),
            roi=_parse_roi(values["roi"]),
        )

    # FastAPI reads the parameters from the signature: this one is generated.
    grasp_query.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
        parameters, return_annotation=GraspQuery
    )
    return grasp_query


def _query_parameter(name: str, typ: Any, default: Any, doc: str) -> inspect.Parameter:
    return inspect.Parameter(
        name,
        inspect.Parameter.KEYWORD_ONLY,
        default=default,
        annotation=Annotated[typ, Query(description=doc or None)],
    )


async def reject_unknown_query(request: Request) -> None:
    """Dependency of every API route: 400 for a query parameter the route does not declare
    (``unknown_parameter``) or one given twice (``malformed_request``).

    A misspelt or repeated parameter is a client's mistake; silently taking the default,
    or the last value (``square_mm=20&square_mm=30``), would answer another question than
    the one asked. The known names are the route's own, from its signature and its
    dependencies', so every endpoint is covered without a list to keep up to date.
    """
    route = request.scope.get("route")
    dependant = getattr(route, "dependant", None)
    if dependant is None:
        return
    known = _ROUTE_QUERY.get(id(dependant))
    if known is None:
        known = _ROUTE_QUERY[id(dependant)] = frozenset(_query_names(dependant))
    _reject_unknown_or_repeated(request.query_params, known)


#: Query parameter names of each route, by its dependant (built once per route).
_ROUTE_QUERY: dict[int, frozenset[str]] = {}


def _query_names(dependant: Any) -> set[str]:
    names = {getattr(f, "alias", None) or f.name for f in dependant.query_params}
    for sub in dependant.dependencies:
        names |= _query_names(sub)
    return names


def _reject_unknown_or_repeated(query: QueryParams, known: frozenset[str]) -> None:
    seen: set[str] = set()
    for key, _ in query.multi_items():
        if key not in known:
            raise ProblemError(
                "unknown_parameter",
                f"unknown query parameter {key!r}; known: {', '.join(sorted(known)) or 'none'}",
            )
        if key in seen and key not in _REPEATABLE:
            raise ProblemError("malformed_request", f"query parameter {key!r} given more than once")
        seen.add(key)


async def _calibration(request: Request, values: dict[str, Any]) -> Calibration | None:
    """The one calibration form given, as a value (``calibration=NAME`` read from its file,
    in a worker thread: a stat, and a read when the file changed, are blocking I/O)."""
    try:
        inline = calibration_from_options(
            mm_per_px=values["mm_per_px"],
            homography=values["homography"],
            camera_matrix=values["camera_matrix"],
            dist_coeffs=values["dist_coeffs"],
        )
    except InvalidParameterError as exc:
        raise ProblemError("invalid_parameter", exc.detail) from None
    name = values["calibration"]
    if name is None:
        return inline
    if inline is not None or values["camera_matrix"] is not None:
        raise ProblemError(
            "invalid_parameter",
            "give one calibration form: mm_per_px, homography or calibration, not several "
            "(a calibration file holds its own camera_matrix and dist_coeffs)",
        )
    store = getattr(request.app.state, "calibrations", None)
    if store is None:
        raise ProblemError("invalid_parameter", "calibration: no named calibrations here")
    calibration: Calibration = await run_in_threadpool(store.get, name)
    return calibration


_POINT = re.compile(r"^\s*([^,\s]+)\s*,\s*([^,\s]+)\s*$")


def _parse_point(text: str | None, name: str = "center_of_mass") -> tuple[float, float] | None:
    if text is None:
        return None
    m = _POINT.match(text)
    try:
        if m is None:
            raise ValueError
        x, y = float(m.group(1)), float(m.group(2))
    except ValueError:
        raise ProblemError(
            "invalid_parameter", f"{name} must be 'x,y' (two numbers), got {text!r}"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ProblemError("invalid_parameter", f"{name} must be finite")
    return x, y


_RECT = re.compile(r"^\s*(-?\d+)\s*,\s*(-?\d+)\s*,\s*(-?\d+)\s*,\s*(-?\d+)\s*$")


def _parse_roi(text: str | None) -> tuple[int, int, int, int] | None:
    """``x,y,w,h`` as integers; whether it fits the picture is the library's check."""
    if text is None:
        return None
    m = _RECT.match(text)
    if m is None or any(len(g.lstrip("-")) > 9 for g in m.groups()):
        raise ProblemError(
            "invalid_parameter", f"roi must be 'x,y,w,h' (four integers, px), got {text!r}"
        )
    x, y, w, h = (int(g) for g in m.groups())
    return x, y, w, h


def numpydoc_section(doc: str, section: str) -> dict[str, str]:
    """Descriptions from a numpydoc section such as ``Parameters`` (``a, b : type`` entries)."""
    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, str] = {}
    try:
        start = lines.index(section) + 2
    except ValueError:
        return out
    names: list[str] = []
    text: list[str] = []

    def flush() -> None:
        for n in names:
            out[n] = markdown_from_rst(" ".join(text).strip())

    for line in lines[start:]:
        if line and not line.startswith(" "):
            if re.fullmatch(r"-{3,}", line.strip()) or ":" not in line:
                break  # the next section
            flush()
            names = [n.strip() for n in line.split(":", 1)[0].split(",")]
            text = []
        elif line.strip():
            text.append(line.strip())
    flush()
    return out


#: A Sphinx role such as :class:`Normals`, :func:`~dualgrasp.fit_normals` or :attr:`X.y`.
_ROLE = re.compile(r":(?:py:)?[a-z]+:`~?([^`<]+?)(?:\s*<[^`>]+>)?`")


def markdown_from_rst(text: str) -> str:
    """numpydoc / reST inline markup as plain Markdown, for the OpenAPI descriptions.

    ``:class:`Normals` `` becomes `` `Normals` `` and reST's double backticks single ones.
    Only inline markup occurs in the docstrings this reads.
    """
    text = _ROLE.sub(lambda m: f"`{m.group(1).strip()}`", text)
    return re.sub(r"``(.+?)``", r"`\1`", text)


grasp_query = _build_dependency()
