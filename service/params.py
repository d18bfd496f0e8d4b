"""Query parameters of ``/v1/grasp*``, derived from :class:`dualgrasp.GraspParams`.

Every field of ``GraspParams`` becomes a query parameter with the field's type, default
and the description from its numpydoc docstring, so a field added to the library is
exposed (and documented in the OpenAPI) without touching this module. Service-only
options (``include_dual_points``, ``center_of_mass``) are appended.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
from dataclasses import dataclass
from typing import Annotated, Any, get_type_hints

from fastapi import Query, Request
from starlette.datastructures import QueryParams

from dualgrasp import GraspParams, InvalidParameterError

from .problems import ProblemError

__all__ = [
    "GraspQuery",
    "grasp_params_fields",
    "grasp_query",
    "markdown_from_rst",
    "numpydoc_section",
    "query_parameter_names",
]


@dataclass(frozen=True, slots=True)
class GraspQuery:
    """The parsed query: planner parameters and service options."""

    params: GraspParams
    include_dual_points: bool = False
    center_of_mass: tuple[float, float] | None = None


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
        "For a JSON body it may be given in the body instead, not in both.",
    ),
}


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
    return frozenset([name for name, *_ in grasp_params_fields()] + list(_OPTIONS))


def _build_dependency() -> Any:
    fields = grasp_params_fields()
    param_names = [name for name, *_ in fields]
    known = query_parameter_names()
    parameters = [
        inspect.Parameter("request", inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=Request)
    ]
    for name, typ, default, doc in fields:
        parameters.append(_query_parameter(name, typ, default, doc))
    for name, (typ, default, doc) in _OPTIONS.items():
        parameters.append(_query_parameter(name, typ, default, doc))

    def grasp_query(request: Request, **values: Any) -> GraspQuery:
        _reject_unknown_or_repeated(request.query_params, known)
        try:
            params = GraspParams(**{name: values[name] for name in param_names})
        except InvalidParameterError as exc:
            raise ProblemError("invalid_parameter", exc.detail) from None
        return GraspQuery(
            params=params,
            include_dual_points=bool(values["include_dual_points"]),
            center_of_mass=_parse_point(values["center_of_mass"]),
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


def _reject_unknown_or_repeated(query: QueryParams, known: frozenset[str]) -> None:
    seen: set[str] = set()
    for key, _ in query.multi_items():
        if key not in known:
            raise ProblemError(
                "unknown_parameter",
                f"unknown query parameter {key!r}; known: {', '.join(sorted(known))}",
            )
        if key in seen:
            raise ProblemError("malformed_request", f"query parameter {key!r} given more than once")
        seen.add(key)


_POINT = re.compile(r"^\s*([^,\s]+)\s*,\s*([^,\s]+)\s*$")


def _parse_point(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    m = _POINT.match(text)
    try:
        if m is None:
            raise ValueError
        x, y = float(m.group(1)), float(m.group(2))
    except ValueError:
        raise ProblemError(
            "invalid_parameter", f"center_of_mass must be 'x,y' (two numbers), got {text!r}"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ProblemError("invalid_parameter", "center_of_mass must be finite")
    return x, y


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
