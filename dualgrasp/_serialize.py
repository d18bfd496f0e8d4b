"""A :class:`GraspResult` as plain JSON-ready data (the CLI's ``--json`` and the service),
and back (``dualgrasp.client`` rebuilds the library's result from the service's answer).

Field names and units as in ``docs/conventions.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ._types import (
    Boundary,
    Candidates,
    Contact,
    GraspParams,
    GraspResult,
    Normals,
    Part,
    Quality,
    SearchStats,
)

__all__ = ["result_from_dict", "result_to_dict"]


def result_to_dict(result: GraspResult, *, include_dual_points: bool = False) -> dict[str, Any]:
    """Convert a result to a dict of JSON types only (str, int, float, bool, None, list, dict).

    Parameters
    ----------
    result : GraspResult
        The planner's answer.
    include_dual_points : bool
        Also list every candidate, in the search order (``d`` increasing): its boundary
        ``index``, ``point`` [x, y] (px), ``dual`` [u, v] (1/px) and ``sign``.

    Returns
    -------
    dict
        ``found``, ``condition``, ``contacts`` (``index``, ``point``, ``normal``, ``dual``,
        ``sign``, and with a calibration ``world``: ``point`` (mm) and ``normal`` in the
        part's plane; empty when no grasp was found), ``center_of_mass`` (px),
        ``center_of_mass_world`` (mm, or ``None`` without a calibration), ``frame``
        (``"world"`` with a calibration, else ``"image"``), ``units`` (``"mm"`` or
        ``"px"``: of the lengths among the parameters and of ``torque_scale``), ``quality``
        (``epsilon``, ``torque_scale``), ``search`` (the tested counts and problem
        sizes), ``timings_ms`` (per stage and ``total``), ``reason`` (``None`` when a
        grasp was found), ``reason_code`` (its stable code), ``orientation_reversed``
        (the boundary given as points ran the other way and was reversed), ``params``
        (every effective parameter), ``object`` (the planned part: ``id``, ``bbox``,
        ``area``, ``center_of_mass``, ``touches_border``, ``cut_edges``, ``note``; ``None``
        for a boundary given as points), ``objects`` (every part; with
        ``objects="all"`` each also with its own ``found``, ``condition``, ``contacts``,
        ``quality``, ``search``, ``reason``, ``reason_code``), ``objects_truncated``, then
        ``dual_points`` when asked. Keys always come in this order; the nested
        ``quality``, ``search`` and ``params`` follow their dataclasses' fields.
    """
    out: dict[str, Any] = {
        "found": bool(result.found),
        "condition": result.condition,
        "contacts": [_contact(c) for c in result.contacts],
        "center_of_mass": [float(result.center_of_mass[0]), float(result.center_of_mass[1])],
        **_world(result),
        "quality": _plain(dataclasses.asdict(result.quality)),
        "search": _plain(dataclasses.asdict(result.search)),
        "timings_ms": {str(k): float(v) for k, v in result.timings_ms.items()},
        "reason": result.reason,
        "reason_code": result.reason_code,
        "orientation_reversed": bool(result.boundary.orientation_reversed),
        "params": _plain(dataclasses.asdict(result.params)),
        "object": None if result.object is None else part_to_dict(result.object),
        "objects": [part_to_dict(p) for p in result.objects],
        "objects_truncated": bool(result.objects_truncated),
    }
    for entry, part_result in zip(out["objects"], result.object_results, strict=False):
        entry.update(
            found=bool(part_result.found),
            condition=part_result.condition,
            contacts=[_contact(c) for c in part_result.contacts],
            quality=_plain(dataclasses.asdict(part_result.quality)),
            search=_plain(dataclasses.asdict(part_result.search)),
            reason=part_result.reason,
            reason_code=part_result.reason_code,
        )
    if include_dual_points:
        cands = result.candidates
        points = result.boundary.points
        out["dual_points"] = [
            {
                "index": int(cands.index[i]),
                "point": [float(points[cands.index[i], 0]), float(points[cands.index[i], 1])],
                "dual": [float(cands.dual[i, 0]), float(cands.dual[i, 1])],
                "sign": int(cands.sign[i]),
            }
            for i in range(len(cands))
        ]
    return out


def part_to_dict(part: Part) -> dict[str, Any]:
    """A part's place in the picture (``bbox`` ``[x, y, w, h]`` px, ``area`` px^2, ...)."""
    edges = list(part.cut_edges)
    note = None
    if part.touches_border:
        note = (
            f"cut by the {' and '.join(edges)} edge{'s' if len(edges) > 1 else ''}: the "
            "centre of mass is that of the visible region only, and the cut is no surface"
        )
    return {
        "id": int(part.id),
        "bbox": [int(v) for v in part.bbox],
        "area": int(part.area),
        "center_of_mass": [float(part.center_of_mass[0]), float(part.center_of_mass[1])],
        "touches_border": bool(part.touches_border),
        "cut_edges": edges,
        "note": note,
    }


def _contact(contact: Contact) -> dict[str, Any]:
    out: dict[str, Any] = {
        "index": int(contact.index),
        "point": [float(contact.point[0]), float(contact.point[1])],
        "normal": [float(contact.normal[0]), float(contact.normal[1])],
        "dual": [float(contact.dual[0]), float(contact.dual[1])],
        "sign": int(contact.sign),
    }
    if contact.world_point is not None and contact.world_normal is not None:
        out["world"] = {
            "point": [float(contact.world_point[0]), float(contact.world_point[1])],
            "normal": [float(contact.world_normal[0]), float(contact.world_normal[1])],
        }
    return out


def _world(result: GraspResult) -> dict[str, Any]:
    """The plane's fields: the centre of mass there, the frame and the length unit."""
    if result.plane is None:
        return {"center_of_mass_world": None, "frame": "image", "units": "px"}
    com = result.plane.center_of_mass
    return {"center_of_mass_world": [com[0], com[1]], "frame": "world", "units": "mm"}


def _plain(value: Any) -> Any:
    """Numpy scalars and tuples to their JSON counterparts, recursively."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value)
    return value


def result_from_dict(data: Mapping[str, Any]) -> GraspResult:
    """Rebuild a result from :func:`result_to_dict`'s output, e.g. the service's JSON answer.

    The inverse of :func:`result_to_dict`: ``result_to_dict(result_from_dict(d),
    include_dual_points="dual_points" in d) == d`` for every ``d`` it produced.

    Parameters
    ----------
    data : mapping
        The decoded JSON. Keys this version does not know (members added by a newer
        service) are ignored, at every level; a known field missing from ``data`` takes
        its default. An unknown top-level member that is a plain value (str, number,
        bool, null) is kept when :class:`GraspResult` has a field of that name.

    Returns
    -------
    GraspResult
        What the JSON carries. The JSON has no boundary, normals or fit errors, so
        ``boundary.points`` and ``normals.normals`` have ``search.boundary_points`` rows
        of NaN except at the contacts (and, with ``dual_points``, at every candidate's
        point); ``boundary.area`` and every ``normals.fit_error`` are NaN. ``candidates``
        are rebuilt from ``dual_points`` when present (the normal and torque follow from
        the dual point and its sign: ``tau = sign / |dual|``, ``n = tau (v, -u)``),
        otherwise they are empty. ``image`` is ``None``.

    Raises
    ------
    ValueError
        ``data`` lacks a member the result needs (``found``, ``contacts``,
        ``center_of_mass``, ``quality``, ``search``, ``params``) or holds a value of the
        wrong kind.
    """
    try:
        return _result_from_dict(data)
    except (KeyError, TypeError, IndexError) as exc:
        raise ValueError(f"not a grasp result: {exc!r}") from None


def _result_from_dict(data: Mapping[str, Any]) -> GraspResult:
    contacts = tuple(Contact(**_fields(Contact, c)) for c in data["contacts"])
    quality = Quality(**_fields(Quality, data["quality"]))
    search = SearchStats(**_fields(SearchStats, data["search"]))
    params = GraspParams(**_fields(GraspParams, data["params"]))
    com = (float(data["center_of_mass"][0]), float(data["center_of_mass"][1]))
    size = max(
        [int(search.boundary_points)]
        + [c.index + 1 for c in contacts]
        + [int(d["index"]) + 1 for d in data.get("dual_points") or ()]
    )
    points = np.full((size, 2), np.nan)
    normals = np.full((size, 2), np.nan)
    for c in contacts:
        points[c.index] = c.point
        normals[c.index] = c.normal
    candidates = _candidates(data.get("dual_points"), points, quality.torque_scale)
    boundary = Boundary(
        points=points,
        center_of_mass=np.array(com, dtype=np.float64),
        area=math.nan,
        orientation_reversed=bool(data.get("orientation_reversed", False)),
    )
    handled = {"contacts", "quality", "search", "params", "center_of_mass", "boundary",
               "normals", "candidates", "image", "timings_ms", "orientation_reversed"}
    # found, condition, reason and any plain-valued field added since (reason_code, ...).
    plain: dict[str, Any] = {
        name: value
        for name, value in data.items()
        if name in _field_names(GraspResult)
        and name not in handled
        and (value is None or isinstance(value, str | int | float | bool))
    }  # fmt: skip
    return GraspResult(
        **plain,
        contacts=contacts,
        center_of_mass=com,
        quality=quality,
        search=search,
        timings_ms={str(k): float(v) for k, v in (data.get("timings_ms") or {}).items()},
        params=params,
        boundary=boundary,
        normals=Normals(normals=normals, fit_error=np.full(size, np.nan)),
        candidates=candidates,
    )


def _candidates(
    dual_points: list[Mapping[str, Any]] | None, points: np.ndarray, rho: float
) -> Candidates:
    rows = dual_points or []
    index = np.array([int(d["index"]) for d in rows], dtype=np.intp)
    dual = np.array([[float(d["dual"][0]), float(d["dual"][1])] for d in rows], np.float64)
    dual = dual.reshape(len(rows), 2)
    sign = np.array([int(d["sign"]) for d in rows], dtype=np.int8)
    for i, d in enumerate(rows):
        points[index[i]] = (float(d["point"][0]), float(d["point"][1]))
    d_order = np.hypot(dual[:, 0], dual[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        torque = sign / d_order
    normal = np.column_stack([dual[:, 1] * torque, -dual[:, 0] * torque])
    scale = rho if rho > 0 else 1.0
    wrench = np.column_stack([normal, torque / scale]).reshape(len(rows), 3)
    return Candidates(
        index=index,
        wrench=wrench,
        torque=torque,
        dual=dual,
        sign=sign,
        d=d_order,
        torque_scale=float(rho),
    )


def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


def _fields(cls: type, data: Mapping[str, Any]) -> dict[str, Any]:
    """The members of ``data`` that are fields of the dataclass ``cls``, lists as tuples."""
    names = _field_names(cls)
    return {k: _tuples(v) for k, v in data.items() if k in names}


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value
