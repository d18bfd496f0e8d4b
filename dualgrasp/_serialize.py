"""A :class:`GraspResult` as plain JSON-ready data (the CLI's ``--json`` and the service),
and back (``dualgrasp.client`` rebuilds the library's result from the service's answer).

Field names and units as in ``docs/conventions.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, cast

import numpy as np

from ._calibration import Calibration
from ._frame import PlaneFrame
from ._types import (
    Alternative,
    Boundary,
    Candidates,
    Contact,
    ContactRegion,
    Edge,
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
        ``planned_center_of_mass`` (px: the centre its grasp was planned about, the
        top level's ``center_of_mass`` for the planned part; the entry's
        ``center_of_mass`` stays the part's pixels' mean), ``center_of_mass_world``,
        ``frame``, ``units``, ``quality``, ``search``, ``reason``, ``reason_code``),
        ``objects_truncated``, ``exif_orientation`` (the EXIF orientation applied to the
        picture, 1 to 8; null for a boundary given as points), then ``alternatives`` when
        ``params.alternatives`` asks for them (each ``condition``, ``contacts``,
        ``quality`` as the grasp's), then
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
        "exif_orientation": result.exif_orientation,
    }
    for entry, part_result in zip(out["objects"], result.object_results, strict=False):
        com = part_result.center_of_mass
        entry.update(
            found=bool(part_result.found),
            condition=part_result.condition,
            contacts=[_contact(c) for c in part_result.contacts],
            # The entry's own ``center_of_mass`` is the part's (its pixels' mean); the
            # grasp was planned about this one (under perspective, the plane's).
            planned_center_of_mass=[float(com[0]), float(com[1])],
            **_world(part_result),
            quality=_plain(dataclasses.asdict(part_result.quality)),
            search=_plain(dataclasses.asdict(part_result.search)),
            reason=part_result.reason,
            reason_code=part_result.reason_code,
        )
    # Next best grasps, when asked for (the key is absent otherwise)
    if result.params.alternatives:
        out["alternatives"] = [
            {
                "condition": a.condition,
                "contacts": [_contact(c) for c in a.contacts],
                "quality": _plain(dataclasses.asdict(a.quality)),
            }
            for a in result.alternatives
        ]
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
        "not_a_part": part.not_a_part,
        "edge_share": None if part.edge_share is None else float(part.edge_share),
        "edge_contrast": None if part.edge_contrast is None else float(part.edge_contrast),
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
    if contact.region is not None:
        out["region"] = _region(contact.region)
    return out


def _region(region: ContactRegion) -> dict[str, Any]:
    """A contact's independent region: arcs in the answer's units, points px."""
    return {
        "start": float(region.start),
        "end": float(region.end),
        "length": float(region.length),
        "start_index": int(region.start_index),
        "end_index": int(region.end_index),
        "start_point": [float(region.start_point[0]), float(region.start_point[1])],
        "end_point": [float(region.end_point[0]), float(region.end_point[1])],
    }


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
    include_dual_points="dual_points" in d) == d`` for every ``d`` it produced (a
    picture or a boundary given as points, one part or ``objects="all"``, with or
    without a calibration).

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
        otherwise they are empty. ``params.calibration`` is a :class:`Calibration`;
        contacts carry their ``world_point`` and ``world_normal``; with
        ``center_of_mass_world``, ``plane`` is a :class:`PlaneFrame` of that
        calibration whose boundary (mm) is NaN except at the contacts, ``area`` NaN, and
        ``scale`` the ``mm_per_px`` of a scale alone, else NaN (the JSON does not carry
        it). ``object`` and ``objects`` are :class:`Part` s (``note`` follows from
        ``cut_edges``); with per-part entries (``objects="all"``), ``object_results``
        holds one result per entry, each with its ``planned_center_of_mass`` as its
        ``center_of_mass`` (the part's pixels' mean from an older service that sent
        none) and, with ``center_of_mass_world``, its ``plane`` as above: the planned
        part's with the top level's timings and candidates, every other with no timings
        and the top level's ``params``. ``image``, ``work_area`` and ``outlines`` are not in
        the JSON: ``None``, ``None``, ``()``.

    Raises
    ------
    ValueError
        ``data`` lacks a member the result needs (``found``, ``contacts``,
        ``center_of_mass``, ``quality``, ``search``, ``params``) or holds a value of the
        wrong kind (``InvalidParameterError`` for an invalid ``params`` member).
    """
    try:
        return _result_from_dict(data)
    except (KeyError, TypeError, IndexError) as exc:
        raise ValueError(f"not a grasp result: {exc!r}") from None


#: Members of a result that are not copied as plain values (rebuilt, or not in the JSON).
_HANDLED = frozenset(
    {"contacts", "quality", "search", "params", "center_of_mass", "boundary", "normals",
     "candidates", "image", "timings_ms", "orientation_reversed", "object", "objects",
     "object_results", "objects_truncated", "work_area", "outlines", "plane",
     "alternatives"}
)  # fmt: skip


def _result_from_dict(data: Mapping[str, Any]) -> GraspResult:
    params = _params(data["params"])
    top = _planned(data, params, _pair(data["center_of_mass"]))
    chosen = None if data.get("object") is None else _part(data["object"])
    entries = list(data.get("objects") or ())
    parts = tuple(_part(e) for e in entries)
    results: list[GraspResult] = []
    if entries and all(isinstance(e, Mapping) and "found" in e for e in entries):
        # objects="all": each entry also holds its part's own result.
        for entry, part in zip(entries, parts, strict=True):
            planned = entry.get("planned_center_of_mass")
            if chosen is not None and part.id == chosen.id:
                com = top.center_of_mass if planned is None else _pair(planned)
                results.append(_planned({**data, **entry}, params, com))
            else:
                com = part.center_of_mass if planned is None else _pair(planned)
                results.append(
                    dataclasses.replace(
                        _planned(entry, params, com, top_level=False),
                        # Every part of the picture shares its orientation.
                        exif_orientation=top.exif_orientation,
                    )
                )
    alternatives = tuple(
        Alternative(
            condition=a["condition"],
            contacts=tuple(_contact_from_dict(c) for c in a["contacts"]),
            quality=Quality(**_fields(Quality, a["quality"])),
        )
        for a in data.get("alternatives") or ()
    )
    return dataclasses.replace(
        top,
        object=chosen,
        objects=parts,
        object_results=tuple(results),
        objects_truncated=bool(data.get("objects_truncated", False)),
        alternatives=alternatives,
    )


def _planned(
    data: Mapping[str, Any],
    params: GraspParams,
    com: tuple[float, float],
    *,
    top_level: bool = True,
) -> GraspResult:
    """One part's result (no scene members) from ``data``'s per-result members; only the
    top level (``top_level``) carries timings, candidates and orientation, every part
    with ``center_of_mass_world`` its plane."""
    contacts = tuple(_contact_from_dict(c) for c in data["contacts"])
    quality = Quality(**_fields(Quality, data["quality"]))
    search = SearchStats(**_fields(SearchStats, data["search"]))
    dual_points = data.get("dual_points") if top_level else None
    size = max(
        [int(search.boundary_points)]
        + [c.index + 1 for c in contacts]
        + [int(d["index"]) + 1 for d in dual_points or ()]
    )
    points = np.full((size, 2), np.nan)
    normals = np.full((size, 2), np.nan)
    for c in contacts:
        points[c.index] = c.point
        normals[c.index] = c.normal
    candidates = _candidates(dual_points, points, quality.torque_scale)
    reversed_ = bool(data.get("orientation_reversed", False)) if top_level else False
    boundary = Boundary(
        points=points,
        center_of_mass=np.array(com, dtype=np.float64),
        area=math.nan,
        orientation_reversed=reversed_,
    )
    # found, condition, reason, reason_code and any plain-valued field added since.
    plain: dict[str, Any] = {
        name: value
        for name, value in data.items()
        if name in _field_names(GraspResult)
        and name not in _HANDLED
        and (value is None or isinstance(value, str | int | float | bool))
    }  # fmt: skip
    timings_ms = data.get("timings_ms") if top_level else None
    return GraspResult(
        **plain,
        contacts=contacts,
        center_of_mass=com,
        quality=quality,
        search=search,
        timings_ms={str(k): float(v) for k, v in (timings_ms or {}).items()},
        params=params,
        boundary=boundary,
        normals=Normals(normals=normals, fit_error=np.full(size, np.nan)),
        candidates=candidates,
        plane=_plane(data, params, size, contacts, reversed_),
    )


def _params(data: Mapping[str, Any]) -> GraspParams:
    values = _fields(GraspParams, data)
    calibration = data.get("calibration")
    # A nested dataclass: ``dataclasses.asdict`` turned it into a mapping.
    values["calibration"] = None if calibration is None else _calibration(calibration)
    return GraspParams(**values)


def _calibration(data: Mapping[str, Any]) -> Calibration:
    return Calibration(**_fields(Calibration, data))


def _contact_from_dict(data: Mapping[str, Any]) -> Contact:
    contact = Contact(**{k: v for k, v in _fields(Contact, data).items() if k != "region"})
    region = data.get("region")
    if isinstance(region, Mapping):
        values = _fields(ContactRegion, region)
        contact = dataclasses.replace(contact, region=ContactRegion(**values))
    world = data.get("world")
    if isinstance(world, Mapping) and "point" in world and "normal" in world:
        contact = dataclasses.replace(
            contact, world_point=_pair(world["point"]), world_normal=_pair(world["normal"])
        )
    return contact


def _part(data: Mapping[str, Any]) -> Part:
    bbox = tuple(int(v) for v in data["bbox"])
    if len(bbox) != 4:
        raise TypeError(f"bbox must be 4 integers, got {data['bbox']!r}")
    return Part(
        id=int(data["id"]),
        bbox=(bbox[0], bbox[1], bbox[2], bbox[3]),
        area=int(data["area"]),
        center_of_mass=_pair(data["center_of_mass"]),
        touches_border=bool(data["touches_border"]),
        cut_edges=cast("tuple[Edge, ...]", tuple(str(e) for e in data.get("cut_edges") or ())),
        not_a_part=None if data.get("not_a_part") is None else str(data["not_a_part"]),
        edge_share=None if data.get("edge_share") is None else float(data["edge_share"]),
        edge_contrast=None if data.get("edge_contrast") is None else float(data["edge_contrast"]),
    )


def _plane(
    data: Mapping[str, Any],
    params: GraspParams,
    size: int,
    contacts: tuple[Contact, ...],
    orientation_reversed: bool,
) -> PlaneFrame | None:
    """The part's plane as far as the JSON tells it: the calibration, the centre of mass
    and the contacts (mm)."""
    com = data.get("center_of_mass_world")
    calibration = params.calibration
    if com is None or calibration is None:
        return None
    points = np.full((size, 2), np.nan)
    for c in contacts:
        if c.world_point is not None:
            points[c.index] = c.world_point
    scale = calibration.mm_per_px
    exact = scale is not None and calibration.camera_matrix is None
    return PlaneFrame(
        calibration=calibration,
        scale=scale if scale is not None and exact else math.nan,
        boundary=Boundary(
            points=points,
            center_of_mass=np.array(_pair(com), dtype=np.float64),
            area=math.nan,
            orientation_reversed=orientation_reversed,
        ),
        exact_scale=exact,
    )


def _pair(value: Any) -> tuple[float, float]:
    return float(value[0]), float(value[1])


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
