"""Stage 3b: keep-out zones, the places of the cell no finger may touch.

A cell controller knows what the picture does not: a fixture's clamps, a conveyor's
rails, a label that must not be touched. Each zone is a rectangle ``(x, y, w, h)`` or a
simple polygon ``((x, y), ...)`` in the picture (px), or in the part's plane (mm) with a
calibration (``docs/conventions.md``, "Keep-out zones"). A boundary point is *allowed*
when the fingertip's disc about it (radius ``finger_width / 2``: the finger's width is
the disc's diameter) does not overlap any zone, its edge included; only allowed points
are candidates of the search (between the dual points and the search in the pipeline's
order), so the best grasp is searched among them, not filtered afterwards.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._errors import InvalidParameterError

__all__ = [
    "MAX_POLYGON_VERTICES",
    "MAX_ZONES",
    "Zone",
    "allowed_points",
    "check_zones_in_picture",
    "normalize_zones",
    "parse_zones",
    "scale_zones",
    "zone_polygon",
]

FloatArray = NDArray[np.float64]
#: A keep-out zone: a rectangle ``(x, y, w, h)`` or a polygon ``((x, y), ...)``.
Zone = tuple[float, float, float, float] | tuple[tuple[float, float], ...]

#: Most zones one request may give: a cell's fixtures and rails, not a rasterised mask.
MAX_ZONES = 64
#: Most vertices of one polygon zone.
MAX_POLYGON_VERTICES = 256
#: Largest coordinate of a zone (px or mm): far beyond any picture or cell.
_MAX_COORD = 1e7


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InvalidParameterError(f"{what} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x) or abs(x) > _MAX_COORD:
        raise InvalidParameterError(f"{what} must be a finite number (|x| <= 1e7), got {value!r}")
    return x


def normalize_zones(zones: Any) -> tuple[Zone, ...]:
    """Zones as tuples of floats, checked: rectangles ``(x, y, w, h)``, polygons of pairs.

    Parameters
    ----------
    zones : sequence
        Each a rectangle ``[x, y, w, h]`` (``w, h > 0``) or a polygon ``[[x, y], ...]``
        of 3 to ``MAX_POLYGON_VERTICES`` vertices, simple (no two edges cross or touch
        but neighbours at their common vertex) and of non-zero area. At most
        ``MAX_ZONES``.

    Returns
    -------
    tuple
        ``(x, y, w, h)`` floats for a rectangle, ``((x, y), ...)`` for a polygon.

    Raises
    ------
    InvalidParameterError
        Naming the zone (``keep_out[i]``) and what is wrong with it.
    """
    if isinstance(zones, str | bytes) or not isinstance(zones, Sequence | np.ndarray):
        raise InvalidParameterError("keep_out must be a list of zones")
    if len(zones) > MAX_ZONES:
        raise InvalidParameterError(f"keep_out: {len(zones)} zones; at most {MAX_ZONES}")
    out: list[Zone] = []
    for i, zone in enumerate(zones):
        what = f"keep_out[{i}]"
        if isinstance(zone, str | bytes) or not isinstance(zone, Sequence | np.ndarray):
            raise InvalidParameterError(
                f"{what} must be a rectangle [x, y, w, h] or a polygon [[x, y], ...]"
            )
        items = list(zone)
        if items and all(not isinstance(v, Sequence | np.ndarray) for v in items):
            if len(items) != 4:
                raise InvalidParameterError(
                    f"{what}: a rectangle is [x, y, w, h] (4 numbers), got {len(items)}"
                )
            x, y, w, h = (_number(v, f"{what}[{k}]") for k, v in enumerate(items))
            if not (w > 0 and h > 0):
                raise InvalidParameterError(f"{what}: a rectangle's w and h must be > 0")
            out.append((x, y, w, h))
            continue
        if not 3 <= len(items) <= MAX_POLYGON_VERTICES:
            raise InvalidParameterError(
                f"{what}: a polygon has 3 to {MAX_POLYGON_VERTICES} vertices [x, y], "
                f"got {len(items)}"
            )
        vertices: list[tuple[float, float]] = []
        for k, v in enumerate(items):
            pair = isinstance(v, Sequence | np.ndarray) and not isinstance(v, str | bytes)
            if not pair or len(v) != 2:
                raise InvalidParameterError(f"{what}[{k}] must be a vertex [x, y]")
            vertices.append((_number(v[0], f"{what}[{k}][0]"), _number(v[1], f"{what}[{k}][1]")))
        poly = np.array(vertices, dtype=np.float64)
        if np.any(np.all(poly == np.roll(poly, -1, axis=0), axis=1)):
            raise InvalidParameterError(f"{what}: the polygon repeats a vertex")
        crossing = _self_intersection(poly)
        if crossing is not None:
            a, b = crossing
            raise InvalidParameterError(
                f"{what}: the polygon intersects itself (edges {a} and {b} cross or touch)"
            )
        if _area(poly) == 0:
            raise InvalidParameterError(f"{what}: the polygon has no area")
        out.append(tuple(vertices))
    return tuple(out)


def parse_zones(texts: Sequence[str]) -> tuple[Zone, ...]:
    """Zones from their text forms (the CLI's ``--keep-out``, the service's query).

    Each text is ``x,y,w,h`` (a rectangle) or JSON: a rectangle ``[x, y, w, h]``, a
    polygon ``[[x, y], ...]``, or a list of such zones.

    Raises
    ------
    InvalidParameterError
        Naming the zone (``keep_out[i]``, counted over all the texts).
    """
    import json

    zones: list[Any] = []
    for text in texts:
        body = text.strip()
        if body.startswith("["):
            try:
                value = json.loads(body, parse_constant=_no_constant)
            except (ValueError, RecursionError) as exc:
                raise InvalidParameterError(
                    f"keep_out[{len(zones)}]: not valid JSON ({exc})"
                ) from None
            if (
                isinstance(value, list)
                and value
                and all(isinstance(z, list) and z and isinstance(z[0], list) for z in value)
            ):
                zones.extend(value)  # a list of polygons
            elif (
                isinstance(value, list)
                and value
                and all(isinstance(z, list) for z in value)
                and not all(isinstance(v, list) and len(v) == 2 for v in value)
            ):
                zones.extend(value)  # a list of rectangles (or of mixed zones)
            else:
                zones.append(value)  # one zone
            continue
        parts = body.split(",")
        try:
            if len(parts) != 4:
                raise ValueError
            zones.append([float(v) for v in parts])
        except ValueError:
            raise InvalidParameterError(
                f"keep_out[{len(zones)}] must be 'x,y,w,h' (four numbers) or JSON "
                f"([x, y, w, h] or [[x, y], ...]), got {text!r}"
            ) from None
    return normalize_zones(zones)


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def _area(poly: FloatArray) -> float:
    x, y = poly[:, 0] - poly[:, 0].mean(), poly[:, 1] - poly[:, 1].mean()
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
    return np.sign((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
                   - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))  # fmt: skip


def _self_intersection(poly: FloatArray) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges that cross or touch, else None (edge ``i``
    runs from vertex ``i`` to ``i + 1``); O(n^2) on at most 256 vertices."""
    n = poly.shape[0]
    a, b = poly, np.roll(poly, -1, axis=0)
    i, j = np.triu_indices(n, 1)
    # Neighbours share a vertex: they are checked only for folding back on each other.
    adjacent = (j == i + 1) | ((i == 0) & (j == n - 1))
    p1, p2, q1, q2 = a[i], b[i], a[j], b[j]
    d1, d2 = _orient(p1, p2, q1), _orient(p1, p2, q2)
    d3, d4 = _orient(q1, q2, p1), _orient(q1, q2, p2)
    proper = (d1 * d2 <= 0) & (d3 * d4 <= 0)
    # Collinear pairs meet only when their extents overlap.
    collinear = (d1 == 0) & (d2 == 0)
    lo_p, hi_p = np.minimum(p1, p2), np.maximum(p1, p2)
    lo_q, hi_q = np.minimum(q1, q2), np.maximum(q1, q2)
    overlap = np.all((lo_p <= hi_q) & (lo_q <= hi_p), axis=1)
    meet = np.where(collinear, overlap, proper)
    # Adjacent edges meet at their shared vertex; they intersect only if they overlap
    # along a line (a spike folding back).
    meet = np.where(adjacent, collinear & _folds(p1, p2, q1, q2), meet)
    hit = np.flatnonzero(meet)
    if hit.size == 0:
        return None
    return int(i[hit[0]]), int(j[hit[0]])


def _folds(p1: FloatArray, p2: FloatArray, q1: FloatArray, q2: FloatArray) -> NDArray[np.bool_]:
    """Two collinear edges with a common vertex that run back over each other."""
    u, v = p2 - p1, q2 - q1
    # Shared vertex p2 == q1 (consecutive) or p1 == q2 (first and last): folding back
    # means the directions point against each other.
    return np.asarray(np.einsum("ij,ij->i", u, v) < 0)


def zone_polygon(zone: Zone) -> FloatArray:
    """A zone's vertices, (n, 2): a rectangle's four corners."""
    if len(zone) == 4 and not isinstance(zone[0], tuple):
        x, y, w, h = (float(v) for v in zone)
        return np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], dtype=np.float64)
    return np.array(zone, dtype=np.float64).reshape(-1, 2)


def scale_zones(zones: tuple[Zone, ...], factor: float) -> tuple[Zone, ...]:
    """Zones with every coordinate multiplied by ``factor`` (mm to planning units)."""
    out: list[Zone] = []
    for zone in zones:
        if len(zone) == 4 and not isinstance(zone[0], tuple):
            x, y, w, h = (float(v) * factor for v in zone)
            out.append((x, y, w, h))
        else:
            out.append(tuple((float(p[0]) * factor, float(p[1]) * factor) for p in zone))
    return tuple(out)


def check_zones_in_picture(
    zones: tuple[Zone, ...], shape: tuple[int, ...], to_picture: Any = None
) -> None:
    """Refuse a zone that lies wholly outside the picture (a unit or an axis mixed up).

    ``to_picture`` maps the zones' coordinates to picture pixels (a calibration's
    ``to_picture``, mm to px); ``None``: they are pixels. The picture's frame runs half
    a pixel beyond the outermost pixel centres (``docs/conventions.md``).
    """
    height, width = shape[:2]
    for i, zone in enumerate(zones):
        poly = zone_polygon(zone)
        where = "px"
        if to_picture is not None:
            poly = np.asarray(to_picture(poly), dtype=np.float64).reshape(-1, 2)
            where = "px once mapped from the plane (mm)"
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        if not np.all(np.isfinite(poly)) or (
            hi[0] < -0.5 or hi[1] < -0.5 or lo[0] > width - 0.5 or lo[1] > height - 0.5
        ):
            raise InvalidParameterError(
                f"keep_out[{i}] lies outside the {width}x{height} picture (its box x "
                f"{lo[0]:g} to {hi[0]:g}, y {lo[1]:g} to {hi[1]:g} {where})"
            )


def allowed_points(points: FloatArray, zones: tuple[Zone, ...], radius: float) -> NDArray[np.bool_]:
    """Per point, whether a disc of ``radius`` about it stays clear of every zone.

    A point is refused when it lies inside a zone (even-odd rule, its edge included) or
    within ``radius`` of one of its edges. Same units as the zones.

    Parameters
    ----------
    points : (m, 2) float64 array
    zones : tuple of zones
        As :func:`normalize_zones` returns them.
    radius : float
        The fingertip's half width, >= 0.

    Returns
    -------
    (m,) bool array
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ok = np.ones(pts.shape[0], dtype=bool)
    for zone in zones:
        poly = zone_polygon(zone)
        lo, hi = poly.min(axis=0) - radius, poly.max(axis=0) + radius
        near = np.flatnonzero(ok & np.all((pts >= lo) & (pts <= hi), axis=1))
        if near.size == 0:
            continue
        p = pts[near]
        a, b = poly, np.roll(poly, -1, axis=0)
        edge = b - a  # (n, 2)
        rel = p[:, None, :] - a[None, :, :]  # (k, n, 2)
        length2 = np.einsum("nd,nd->n", edge, edge)
        t = np.clip(np.einsum("knd,nd->kn", rel, edge) / length2, 0.0, 1.0)
        closest = rel - t[..., None] * edge
        dist2 = np.einsum("knd,knd->kn", closest, closest).min(axis=1)
        # Even-odd rule: a ray to +x crosses the edges whose y-span holds the point.
        ya, yb = a[None, :, 1], b[None, :, 1]
        py = p[:, None, 1]
        spans = (ya > py) != (yb > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            cross_x = a[None, :, 0] + (py - ya) * (edge[None, :, 0] / (yb - ya))
        inside = (np.count_nonzero(spans & (p[:, None, 0] < cross_x), axis=1) % 2) == 1
        hit = inside | (dist2 <= radius * radius)
        ok[near[hit]] = False
    return ok
