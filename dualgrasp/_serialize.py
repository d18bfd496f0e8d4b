"""A :class:`GraspResult` as plain JSON-ready data (the CLI's ``--json`` and the service).

Field names and units as in ``docs/conventions.md``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ._types import Contact, GraspResult

__all__ = ["result_to_dict"]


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
        ``sign``; empty when no grasp was found), ``center_of_mass``, ``quality``
        (``epsilon``, ``torque_scale``), ``search`` (the tested counts and problem
        sizes), ``timings_ms`` (per stage and ``total``), ``reason`` (``None`` when a
        grasp was found), ``reason_code`` (its stable code, ``ReasonCode``),
        ``orientation_reversed`` (the boundary given as points ran the
        other way and was reversed), ``params`` (every effective parameter), then
        ``dual_points`` when asked. Keys always come in this order; the nested
        ``quality``, ``search`` and ``params`` follow their dataclasses' fields.
    """
    out: dict[str, Any] = {
        "found": bool(result.found),
        "condition": result.condition,
        "contacts": [_contact(c) for c in result.contacts],
        "center_of_mass": [float(result.center_of_mass[0]), float(result.center_of_mass[1])],
        "quality": _plain(dataclasses.asdict(result.quality)),
        "search": _plain(dataclasses.asdict(result.search)),
        "timings_ms": {str(k): float(v) for k, v in result.timings_ms.items()},
        "reason": result.reason,
        "reason_code": result.reason_code,
        "orientation_reversed": bool(result.boundary.orientation_reversed),
        "params": _plain(dataclasses.asdict(result.params)),
    }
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


def _contact(contact: Contact) -> dict[str, Any]:
    return {
        "index": int(contact.index),
        "point": [float(contact.point[0]), float(contact.point[1])],
        "normal": [float(contact.normal[0]), float(contact.normal[1])],
        "dual": [float(contact.dual[0]), float(contact.dual[1])],
        "sign": int(contact.sign),
    }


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
