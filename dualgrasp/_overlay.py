"""Rendering: the part, its boundary and grasp, beside the dual force space (figs. 6, 7).

Coordinates, torque signs and dual points as in ``docs/conventions.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ._calibration import Calibration
from ._keepout import zone_polygon
from ._scene import frame_points
from ._types import GraspResult

__all__ = ["render_overlay"]

Color = tuple[int, int, int]

# BGR. The paper draws positive dual points black and negative ones white; on a light
# canvas white is invisible, so the Okabe-Ito blue / orange pair (told apart also by
# colour-blind readers) stands in for them, in both panels.
POSITIVE: Color = (178, 114, 0)
NEGATIVE: Color = (0, 159, 230)
CONTACT: Color = (60, 20, 220)
#: The next best grasps (``alternatives``): the contacts' colour, lighter.
ALTERNATIVE: Color = (170, 150, 245)
BOUNDARY: Color = (90, 90, 90)
CENTER: Color = (0, 0, 0)
AXIS: Color = (140, 140, 140)
VIEW_BORDER: Color = (215, 215, 215)
TEXT: Color = (30, 30, 30)
WHITE: Color = (255, 255, 255)
#: Parts other than the planned one, the frame stretches of cut parts, the work area.
PART: Color = (110, 110, 110)
CUT: Color = (160, 0, 200)
WORK_AREA: Color = (40, 140, 0)
#: With ``objects="all"``, the parts listed in the summary one by one (the rest counted).
SUMMARY_PARTS = 16

MIN_PANEL = 300
MAX_PANEL = 800
HEADER = 22
LINE = 18
FOOTER_PAD = 8
DUAL_PAD = 22
# The dual view is the square |u|, |v| <= R; R covers this quantile of the candidates'
# max(|u|, |v|) and the four chosen ones, times VIEW_MARGIN (see render_overlay).
VIEW_QUANTILE = 0.75
VIEW_MARGIN = 1.15
PNG_COMPRESSION = 3

_FONT = cv2.FONT_HERSHEY_SIMPLEX
_FONT_SCALE = 0.45
_SHIFT = 4
_ONE = 1 << _SHIFT
# Keeps fixed-point coordinates far inside int32 whatever the input (a centre of mass
# given far away, a dual point near infinity); cv2 clips the drawing to the panel anyway.
_COORD_LIMIT = 1.0e5


@dataclass(frozen=True, slots=True)
class _Layout:
    """Where everything goes on the canvas (canvas pixel coordinates: column, row).

    The left panel shows the part at scale ``(sx, sy)``: the point ``(x, y)`` of the
    source image lands on canvas column ``(x - x0) * sx - 0.5`` and row
    ``HEADER + (y - y0) * sy - 0.5`` (pixel centres map onto pixel centres). The right
    panel is a square of ``side`` px at column ``left_w + 1``; the dual view spans
    ``[-view, view]`` (1/px) on both axes, ``v`` pointing down as ``y`` does.
    """

    x0: float
    y0: float
    sx: float
    sy: float
    left_w: int
    left_h: int
    side: int
    view: float
    summary: tuple[str, ...]
    legend_rows: tuple[tuple[int, ...], ...]

    @property
    def body_h(self) -> int:
        return max(self.left_h, self.side)

    @property
    def width(self) -> int:
        return self.left_w + 1 + self.side

    @property
    def height(self) -> int:
        lines = len(self.summary) + len(self.legend_rows)
        return HEADER + self.body_h + lines * LINE + FOOTER_PAD

    def left_local(self, x: float, y: float) -> tuple[float, float]:
        return (x - self.x0) * self.sx - 0.5, (y - self.y0) * self.sy - 0.5

    def left_to_canvas(self, x: float, y: float) -> tuple[float, float]:
        u, v = self.left_local(x, y)
        return u, v + HEADER

    def dual_local(self, u: float, v: float) -> tuple[float, float, bool]:
        """Panel position of the dual point ``(u, v)``, and whether it was clipped.

        A point outside the view is moved along its ray from the origin onto the
        view's border.
        """
        clipped = False
        extent = max(abs(u), abs(v))
        if not math.isfinite(extent) or extent > self.view:
            clipped = True
            if not math.isfinite(extent):
                u, v = _finite_direction(u, v)
                extent = max(abs(u), abs(v))
            u, v = u * self.view / extent, v * self.view / extent
        center = self.side / 2 - 0.5
        half = self.side / 2 - DUAL_PAD
        return center + u / self.view * half, center + v / self.view * half, clipped

    def dual_to_canvas(self, u: float, v: float) -> tuple[float, float, bool]:
        cu, cv, clipped = self.dual_local(u, v)
        return cu + self.left_w + 1, cv + HEADER, clipped


def render_overlay(result: GraspResult) -> bytes:
    """Render a grasp as a PNG: the part on the left, the dual force space on the right.

    Left panel: the image kept with ``keep_image=True`` (lightened so the marks stand
    out), else a blank canvas of the image's size, or of the boundary's bounding box with
    a margin for a boundary given as points; for a picture of several parts, every part
    outlined and numbered by its ``id``, the stretches where the frame (or the work
    area's edge) cuts a part drawn thick in purple, the work area (when one was given) as
    a green rectangle, and with ``objects="all"`` each other part's four contacts and
    normals; the planned part's boundary; the candidate points (those
    that passed the fit filter and whose dual point is finite), coloured by torque sign;
    the centre of mass; the four contacts, numbered, with arrows along their inward
    normals. The panel keeps the image's size when it is 300 to 800 px, is shrunk to
    800 px or enlarged by a whole factor (nearest neighbour, pixels stay visible) to at
    least 300 px otherwise.

    Right panel: the dual force space as in the paper's figures 6 and 7, with the centre
    of mass at the origin and ``v`` pointing down as in the image: axes through the
    origin, every candidate's dual point (positive and negative torque sign in two
    colours, see the legend), the four chosen ones ringed and numbered, with the
    triangle (Polygon condition) or the two crossing segments (Cross condition) that make
    them span the space. Dual points grow without bound as a normal passes near the
    centre of mass, so the view is the square ``|u|, |v| <= R`` with
    ``R = 1.15 * max(q, c)``, ``q`` the 75th percentile of ``max(|u|, |v|)`` over the
    candidates and ``c`` its largest value over the chosen four; a point outside the view
    is drawn on the view's border, along its ray from the origin, as an outward
    triangle.

    Below: with ``objects="all"`` first what happened to the picture's parts ("4 of 6
    parts grasped; no grasp: 1 part_truncated, ..."), then the condition, the quality
    ``epsilon`` and torque scale of the planned part, the tested counts and the
    parameters, or the reason when no grasp was found, and the legend. Timings
    are left out so that the same input always yields the same PNG.

    Parameters
    ----------
    result : GraspResult
        From :func:`dualgrasp.plan_grasp_from_image` (with ``keep_image=True`` to show
        the picture) or :func:`dualgrasp.plan_grasp_from_boundary`.

    Returns
    -------
    bytes
        An 8-bit BGR PNG. The same result always gives the same bytes.
    """
    layout = _layout(result)
    canvas = np.full((layout.height, layout.width, 3), 255, np.uint8)
    canvas[HEADER : HEADER + layout.left_h, : layout.left_w] = _left_panel(result, layout)
    canvas[HEADER : HEADER + layout.side, layout.left_w + 1 :] = _dual_panel(result, layout)
    canvas[HEADER : HEADER + layout.body_h, layout.left_w] = AXIS
    _draw_texts(canvas, result, layout)
    ok, buf = cv2.imencode(".png", canvas, [cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION])
    if not ok:  # pragma: no cover - encoding an 8-bit BGR array cannot fail
        raise RuntimeError("PNG encoding failed")
    data: bytes = buf.tobytes()
    return data


# --- layout -------------------------------------------------------------------------


def _layout(result: GraspResult) -> _Layout:
    x0, y0, sx, sy, left_w, left_h = _frame(result)
    side = max(MIN_PANEL, left_h)
    width = left_w + 1 + side
    summary: list[str] = []
    for text in _summary_texts(result):
        summary.extend(_wrap(text, width - 12))
    return _Layout(
        x0=x0,
        y0=y0,
        sx=sx,
        sy=sy,
        left_w=left_w,
        left_h=left_h,
        side=side,
        view=_dual_view(result),
        summary=tuple(summary),
        legend_rows=_legend_rows(width - 12),
    )


def _frame(result: GraspResult) -> tuple[float, float, float, float, int, int]:
    """``(x0, y0, sx, sy, width, height)`` of the left panel (see :class:`_Layout`)."""
    shape = result.image.shape[:2] if result.image is not None else result.boundary.image_shape
    if shape is not None:
        h, w = int(shape[0]), int(shape[1])
        longest = max(h, w)
        if longest > MAX_PANEL:
            scale = MAX_PANEL / longest
            out_w, out_h = max(1, round(w * scale)), max(1, round(h * scale))
        elif longest < MIN_PANEL:
            factor = math.ceil(MIN_PANEL / longest)
            out_w, out_h = w * factor, h * factor
        else:
            out_w, out_h = w, h
        return -0.5, -0.5, out_w / w, out_h / h, out_w, out_h
    points = result.boundary.points
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    if not (math.isfinite(extent) and extent > 0):
        extent = 1.0
    margin = 0.08 * extent
    span = extent + 2 * margin
    scale = min(max(span, MIN_PANEL), MAX_PANEL) / span
    out_w = max(1, round((float(hi[0] - lo[0]) + 2 * margin) * scale))
    out_h = max(1, round((float(hi[1] - lo[1]) + 2 * margin) * scale))
    # The +0.5 undoes the pixel-centre shift of _Layout.left_local: no pixel grid here.
    x0 = float(lo[0]) - margin - 0.5 / scale
    y0 = float(lo[1]) - margin - 0.5 / scale
    return x0, y0, scale, scale, out_w, out_h


def _dual_view(result: GraspResult) -> float:
    """Half-width ``R`` (1/px) of the dual view: see :func:`render_overlay`."""
    cands = result.candidates
    if len(cands):
        extent = np.abs(_finite_duals(cands.dual)).max(axis=1)
        view = float(np.quantile(extent, VIEW_QUANTILE))
        for contact in result.contacts:
            chosen = max(abs(contact.dual[0]), abs(contact.dual[1]))
            if math.isfinite(chosen):
                view = max(view, chosen)
        view *= VIEW_MARGIN
    else:
        rho = cands.torque_scale
        # No dual point to show: frame the disc |f'| <= 1 / rho that no dual point can
        # enter (|tau| <= rho), so the empty panel still has a physical scale.
        view = 4.0 / rho if math.isfinite(rho) and rho > 0 else 1.0
    if not (math.isfinite(view) and view > 0):
        view = 1.0
    return view


def _finite_duals(dual: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.nan_to_num(np.asarray(dual, np.float64), nan=0.0, posinf=1e300, neginf=-1e300)


def _finite_direction(u: float, v: float) -> tuple[float, float]:
    u = 0.0 if math.isnan(u) else u
    v = 0.0 if math.isnan(v) else v
    if math.isinf(u) or math.isinf(v):
        u = math.copysign(1.0, u) if math.isinf(u) else 0.0
        v = math.copysign(1.0, v) if math.isinf(v) else 0.0
    if u == 0.0 and v == 0.0:
        u = 1.0
    return u, v


# --- left panel ---------------------------------------------------------------------


def _left_panel(result: GraspResult, layout: _Layout) -> NDArray[np.uint8]:
    size = (layout.left_w, layout.left_h)
    if result.image is not None:
        panel = _image_bgr(result.image, size)
    else:
        panel = np.full((layout.left_h, layout.left_w, 3), 255, np.uint8)
        cv2.rectangle(panel, (0, 0), (layout.left_w - 1, layout.left_h - 1), VIEW_BORDER, 1)

    _scene_marks(panel, result, layout)
    _keep_out_marks(panel, result, layout)
    points = result.boundary.points
    if len(points):
        local = (points - (layout.x0, layout.y0)) * (layout.sx, layout.sy) - 0.5
        cv2.polylines(panel, [_fixed(local)], True, BOUNDARY, 1, cv2.LINE_AA, _SHIFT)

    cands = result.candidates
    for i in range(len(cands) - 1, -1, -1):
        x, y = points[cands.index[i]]
        color = POSITIVE if cands.sign[i] > 0 else NEGATIVE
        _disc(panel, layout.left_local(float(x), float(y)), 1.6, color)
    _region_marks(panel, result, layout)

    _center_mark(panel, layout.left_local(*result.center_of_mass))

    arrow = max(20.0, 0.12 * min(layout.left_w, layout.left_h))
    # The next best grasps under the grasp, lighter, numbered by rank
    for rank, alternative in enumerate(result.alternatives, start=1):
        for contact in alternative.contacts:
            p = np.array(layout.left_local(*contact.point))
            n = np.array([contact.normal[0] * layout.sx, contact.normal[1] * layout.sy])
            n /= max(float(np.hypot(*n)), 1e-12)
            tip = p + 0.6 * arrow * n
            cv2.arrowedLine(panel, _pt(p), _pt(tip), ALTERNATIVE, 2, cv2.LINE_AA, _SHIFT, 0.3)
            _disc(panel, (float(p[0]), float(p[1])), 4.0, WHITE)
            _disc(panel, (float(p[0]), float(p[1])), 3.0, ALTERNATIVE)
            at = (round(p[0] - 10.0 * n[0]) - 3, round(p[1] - 10.0 * n[1]) + 4)
            _text(panel, f"{rank}", at, ALTERNATIVE)
    for k, contact in enumerate(result.contacts, start=1):
        p = np.array(layout.left_local(*contact.point))
        n = np.array([contact.normal[0] * layout.sx, contact.normal[1] * layout.sy])
        n /= max(float(np.hypot(*n)), 1e-12)
        tip = p + arrow * n
        cv2.arrowedLine(panel, _pt(p), _pt(tip), WHITE, 4, cv2.LINE_AA, _SHIFT, 0.25)
        cv2.arrowedLine(panel, _pt(p), _pt(tip), CONTACT, 2, cv2.LINE_AA, _SHIFT, 0.25)
        _label(panel, str(k), p - 14.0 * n)
    for contact in result.contacts:
        at = layout.left_local(*contact.point)
        _disc(panel, at, 6.0, WHITE)
        _disc(panel, at, 4.5, CONTACT)
    return panel


def _scene_marks(panel: NDArray[np.uint8], result: GraspResult, layout: _Layout) -> None:
    """Every part's outline and id, cut stretches, the work area, the other parts' grasps."""
    roi = result.work_area
    if roi is not None and result.image is not None:
        h, w = result.image.shape[:2]
        if roi != (0, 0, w, h):
            x, y, rw, rh = roi
            a = layout.left_local(x - 0.5, y - 0.5)
            b = layout.left_local(x + rw - 0.5, y + rh - 0.5)
            cv2.rectangle(panel, _pt(a), _pt(b), WORK_AREA, 2, cv2.LINE_AA, _SHIFT)
            _text(panel, "work area", (round(a[0]) + 4, round(a[1]) + 14), WORK_AREA)
    many = len(result.objects) > 1
    for part, outline in zip(result.objects, result.outlines, strict=False):
        local = (outline - (layout.x0, layout.y0)) * (layout.sx, layout.sy) - 0.5
        cv2.polylines(panel, [_fixed(local)], True, PART, 1, cv2.LINE_AA, _SHIFT)
        if part.touches_border and roi is not None:
            on = frame_points(outline, roi)
            ends = np.flatnonzero(on & np.roll(on, -1))
            segments = [_fixed(local[[i, (i + 1) % len(local)]]) for i in ends]
            if segments:
                cv2.polylines(panel, segments, False, CUT, 4, cv2.LINE_AA, _SHIFT)
        if many:
            bx, by, bw, _ = part.bbox
            u, v = layout.left_local(bx + bw / 2, by)
            _part_label(panel, str(part.id), (u, v - 9.0))
    arrow = max(14.0, 0.06 * min(layout.left_w, layout.left_h))
    chosen = result.object.id if result.object is not None else None
    for part, other in zip(result.objects, result.object_results, strict=False):
        if part.id == chosen:
            continue
        for contact in other.contacts:
            p = np.array(layout.left_local(*contact.point))
            n = np.array([contact.normal[0] * layout.sx, contact.normal[1] * layout.sy])
            n /= max(float(np.hypot(*n)), 1e-12)
            cv2.arrowedLine(panel, _pt(p), _pt(p + arrow * n), CONTACT, 1, cv2.LINE_AA, _SHIFT, 0.3)
            _disc(panel, (float(p[0]), float(p[1])), 3.5, WHITE)
            _disc(panel, (float(p[0]), float(p[1])), 2.5, CONTACT)


# --------------------------------------------------------------- the cell

KEEP_OUT: Color = (40, 40, 200)
REGION: Color = (60, 180, 60)


def _keep_out_marks(panel: NDArray[np.uint8], result: GraspResult, layout: _Layout) -> None:
    """The keep-out zones, shaded and outlined (mapped from the plane with a calibration)."""
    params = result.params
    if not params.keep_out:
        return
    shade = panel.copy()
    outlines = []
    for zone in params.keep_out:
        poly = zone_polygon(zone)
        if params.calibration is not None:
            poly = params.calibration.to_picture(poly)
        local = (np.asarray(poly) - (layout.x0, layout.y0)) * (layout.sx, layout.sy) - 0.5
        outlines.append(_fixed(local))
    cv2.fillPoly(shade, outlines, KEEP_OUT, cv2.LINE_AA, _SHIFT)
    cv2.addWeighted(shade, 0.3, panel, 0.7, 0.0, dst=panel)
    cv2.polylines(panel, outlines, True, KEEP_OUT, 1, cv2.LINE_AA, _SHIFT)


def _region_marks(panel: NDArray[np.uint8], result: GraspResult, layout: _Layout) -> None:
    """Each contact's independent region: a thick stretch of the boundary."""
    points = result.boundary.points
    m = len(points)
    for contact in result.contacts:
        region = contact.region
        if region is None or m == 0 or not np.all(np.isfinite(points[region.start_index])):
            continue
        count = (region.end_index - region.start_index) % m + 1
        idx = (region.start_index + np.arange(count)) % m
        stretch = points[idx]
        if not np.all(np.isfinite(stretch)):  # a result rebuilt from JSON: its ends only
            stretch = np.array([region.start_point, region.end_point])
        local = (stretch - (layout.x0, layout.y0)) * (layout.sx, layout.sy) - 0.5
        cv2.polylines(panel, [_fixed(local)], False, WHITE, 6, cv2.LINE_AA, _SHIFT)
        cv2.polylines(panel, [_fixed(local)], False, REGION, 4, cv2.LINE_AA, _SHIFT)


def _part_label(img: NDArray[np.uint8], text: str, center: tuple[float, float]) -> None:
    (w, h), _ = cv2.getTextSize(text, _FONT, 0.5, 1)
    org = (round(center[0] - w / 2), round(center[1] + h / 2))
    cv2.putText(img, text, org, _FONT, 0.5, WHITE, 4, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, 0.5, TEXT, 1, cv2.LINE_AA)


def _image_bgr(image: NDArray[np.generic], size: tuple[int, int]) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3:
        img = img[:, :, :3]
    if img.dtype != np.uint8:
        # 16-bit or float pictures are stretched to their own range, for display only.
        work = img.astype(np.float64)
        lo, hi = float(work.min()), float(work.max())
        work = (work - lo) * (255.0 / (hi - lo)) if hi > lo else np.full_like(work, 128.0)
        img = np.rint(work).astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_GRAY2BGR)
    h, w = img.shape[:2]
    if (w, h) != size:
        shrink = size[0] < w
        interp = cv2.INTER_AREA if shrink else cv2.INTER_NEAREST
        img = cv2.resize(np.ascontiguousarray(img), size, interpolation=interp)
    # Lighten into [144, 255] so that the dark marks stay readable on any picture.
    light = img.astype(np.uint16) * 7 // 16 + 144
    return np.ascontiguousarray(light.astype(np.uint8))


# --- right panel --------------------------------------------------------------------


def _dual_panel(result: GraspResult, layout: _Layout) -> NDArray[np.uint8]:
    side = layout.side
    panel = np.full((side, side, 3), 255, np.uint8)
    lo_u, lo_v, _ = layout.dual_local(-layout.view, -layout.view)
    hi_u, hi_v, _ = layout.dual_local(layout.view, layout.view)
    cv2.rectangle(panel, _pt((lo_u, lo_v)), _pt((hi_u, hi_v)), VIEW_BORDER, 1, cv2.LINE_8, _SHIFT)
    o_u, o_v, _ = layout.dual_local(0.0, 0.0)
    # Plain axes: arrowheads would look like the triangles of clipped dual points.
    edge = DUAL_PAD / 2
    cv2.line(panel, _pt((edge, o_v)), _pt((side - edge, o_v)), AXIS, 1, cv2.LINE_AA, _SHIFT)
    cv2.line(panel, _pt((o_u, edge)), _pt((o_u, side - edge)), AXIS, 1, cv2.LINE_AA, _SHIFT)
    _text(panel, "u", (side - 14, round(o_v) - 6), AXIS)
    _text(panel, "v", (round(o_u) + 6, side - 6), AXIS)
    _text(panel, f"{layout.view:.3g}", (round(hi_u) - 40, round(o_v) + 15), AXIS)
    _text(panel, f"{layout.view:.3g}", (round(o_u) + 4, round(hi_v) - 4), AXIS)

    cands = result.candidates
    duals = _finite_duals(cands.dual)
    # Nearest to the origin last, so that the points the search reads first stay on top.
    for i in range(len(cands) - 1, -1, -1):
        color = POSITIVE if cands.sign[i] > 0 else NEGATIVE
        u, v, clipped = layout.dual_local(float(duals[i, 0]), float(duals[i, 1]))
        if clipped:
            _outward_triangle(panel, (u, v), (o_u, o_v), color)
        else:
            _disc(panel, (u, v), 2.2, color)

    chosen = [layout.dual_local(*c.dual)[:2] for c in result.contacts]
    for a, b in _condition_edges(result):
        cv2.line(panel, _pt(chosen[a]), _pt(chosen[b]), CONTACT, 1, cv2.LINE_AA, _SHIFT)
    for k, p in enumerate(chosen, start=1):
        cv2.circle(panel, _pt(p), round(7.0 * _ONE), CONTACT, 2, cv2.LINE_AA, _SHIFT)
        # Radially outward: the chosen points sit near the origin, on different rays.
        ray = np.array([p[0] - o_u, p[1] - o_v])
        ray /= max(float(np.hypot(*ray)), 1e-12)
        _label(panel, str(k), np.array(p) + 15.0 * ray)
    return panel


def _condition_edges(result: GraspResult) -> list[tuple[int, int]]:
    """Pairs of contacts to join: the triangle of the Polygon condition or the two
    equal-sign segments of the Cross condition (paper section 2.2, figure 4)."""
    if len(result.contacts) != 4 or result.condition is None:
        return []
    signs = [c.sign for c in result.contacts]
    if result.condition == "polygon":
        majority = 1 if signs.count(1) == 3 else -1
        tri = [i for i, s in enumerate(signs) if s == majority]
        return [(tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])] if len(tri) == 3 else []
    pos = [i for i, s in enumerate(signs) if s > 0]
    neg = [i for i, s in enumerate(signs) if s < 0]
    if len(pos) != 2 or len(neg) != 2:
        return []
    return [(pos[0], pos[1]), (neg[0], neg[1])]


# --- text ---------------------------------------------------------------------------


def _summary_texts(result: GraspResult) -> list[str]:
    s = result.search
    tested = (
        f"tested {s.tested} of {s.candidates} candidates ({s.tested_positive} positive, "
        f"{s.tested_negative} negative); {s.boundary_points} boundary points"
    )
    params = "params: " + " ".join(
        f"{f.name}={_fmt(getattr(result.params, f.name))}"
        for f in dataclasses.fields(result.params)
    )
    q = result.quality
    if result.found:
        head = (
            f"grasp: {result.condition} condition, epsilon {q.epsilon:.4f} "
            f"(Ferrari-Canny, torque scale {q.torque_scale:.4g} {_unit(result)})"
        )
    else:
        head = f"no grasp: {result.reason or 'no four candidate points are in force closure'}"
    # The three quality figures and the measurement behind them (docs/robust.md).
    figures = (
        f"quality: epsilon {q.epsilon:.4f} at the contacts, region epsilon "
        f"{q.region_epsilon:.4f} within {_fmt(result.params.contact_tolerance)} "
        f"{_unit(result)}, P(force closure) {q.closure_probability:.3f}; normals within "
        f"{q.normal_sigma_deg:.2f} deg (boundary noise {q.noise_px:.3f} px)"
    )
    lines = [head, figures] if result.found else [head]
    if result.alternatives:
        lines.append(
            "next best grasps (light): "
            + "; ".join(
                f"{k}: region epsilon {a.quality.region_epsilon:.3f}"
                for k, a in enumerate(result.alternatives, start=1)
            )
        )
    picture = picture_summary(result)
    if picture is not None and result.object is not None:
        # objects=all: the picture comes first; the top level is one of its parts.
        lines[0] = f"part {result.object.id}: {head}"
        return [picture, *lines, *_parts_texts(result), tested, params]
    return [*lines, *_parts_texts(result), tested, params]


def picture_summary(result: GraspResult) -> str | None:
    """What happened to the picture's parts with ``objects="all"``, else None.

    ``"4 of 6 parts grasped; no grasp: 1 part_truncated, 1 below_quality_floor"``: the
    parts planned (``object_results``), how many hold a grasp, and the others counted by
    ``reason_code`` in their order of first appearance. The operator page words its
    headline the same way (``service/static/app.js``).
    """
    if result.object is None or not result.object_results:
        return None
    planned = result.object_results
    grasped = sum(r.found for r in planned)
    noun = "part" if len(planned) == 1 else "parts"
    more = " (more not planned)" if result.objects_truncated else ""
    text = f"{grasped} of {len(planned)} {noun}{more} grasped"
    codes: dict[str, int] = {}
    for r in planned:
        if not r.found:
            codes[str(r.reason_code)] = codes.get(str(r.reason_code), 0) + 1
    if codes:
        text += "; no grasp: " + ", ".join(f"{n} {code}" for code, n in codes.items())
    return text


def _parts_texts(result: GraspResult) -> list[str]:
    if result.object is None:
        return []
    cut = sum(p.touches_border for p in result.objects)
    more = " (more not listed)" if result.objects_truncated else ""
    x, y, w, h = result.object.bbox
    lines = [
        f"parts: {len(result.objects)}{more}, {cut} cut by the frame (purple); planned: "
        f"part {result.object.id} at [{x}, {y}, {w}, {h}]"
    ]
    if result.object_results:
        each = []
        for part, r in list(zip(result.objects, result.object_results, strict=False))[
            :SUMMARY_PARTS
        ]:
            what = f"epsilon {r.quality.epsilon:.3f}" if r.found else f"{r.reason_code}"
            each.append(f"{part.id}: {what}")
        rest = len(result.object_results) - SUMMARY_PARTS
        lines.append("; ".join(each) + (f"; {rest} more" if rest > 0 else ""))
    return lines


_LEGEND = (
    ("dot", POSITIVE, "positive dual point / candidate (tau > 0)"),
    ("dot", NEGATIVE, "negative dual point / candidate (tau < 0)"),
    ("ring", CONTACT, "chosen four, contacts and inward normals"),
    ("triangle", TEXT, "beyond the view, drawn on its border"),
    ("cross", CENTER, "centre of mass"),
)
_LEGEND_SYMBOL = 18
_LEGEND_GAP = 18


def _legend_rows(width: int) -> tuple[tuple[int, ...], ...]:
    rows: list[list[int]] = [[]]
    used = 0
    for i, (_, _, label) in enumerate(_LEGEND):
        item = _LEGEND_SYMBOL + _text_width(label) + _LEGEND_GAP
        if rows[-1] and used + item > width:
            rows.append([])
            used = 0
        rows[-1].append(i)
        used += item
    return tuple(tuple(r) for r in rows)


def _draw_texts(canvas: NDArray[np.uint8], result: GraspResult, layout: _Layout) -> None:
    if result.image is not None:
        h, w = result.image.shape[:2]
        left = f"image {w} x {h} px, {result.search.boundary_points} boundary points"
    elif result.boundary.image_shape is not None:
        h, w = result.boundary.image_shape
        left = f"boundary in a {w} x {h} px image"
    else:
        left = f"boundary of {result.search.boundary_points} points"
    _text(canvas, left, (6, HEADER - 7), TEXT)
    right = f"dual force space, 1/{_unit(result)} (view {layout.view:.3g})"
    _text(canvas, right, (layout.left_w + 7, HEADER - 7), TEXT)

    y = HEADER + layout.body_h + LINE - 4
    for line in layout.summary:
        _text(canvas, line, (6, y), TEXT)
        y += LINE
    for row in layout.legend_rows:
        x = 6
        for i in row:
            kind, color, label = _LEGEND[i]
            c = (x + 6.0, y - 4.5)
            if kind == "dot":
                _disc(canvas, c, 3.0, color)
            elif kind == "ring":
                cv2.circle(canvas, _pt(c), round(5.0 * _ONE), color, 2, cv2.LINE_AA, _SHIFT)
            elif kind == "triangle":
                _outward_triangle(canvas, c, (c[0], c[1] + 10.0), color)
            else:
                _center_mark(canvas, c)
            _text(canvas, label, (x + _LEGEND_SYMBOL, y), TEXT)
            x += _LEGEND_SYMBOL + _text_width(label) + _LEGEND_GAP
        y += LINE


def _wrap(text: str, width: int) -> list[str]:
    lines: list[str] = []
    current = ""
    for word in _ascii(text).split():
        trial = f"{current} {word}" if current else word
        if current and _text_width(trial) > width:
            lines.append(current)
            current = word
        else:
            current = trial
    if current:
        lines.append(current)
    return lines


def _ascii(text: str) -> str:
    # Hershey fonts have ASCII glyphs only.
    return text.encode("ascii", "replace").decode("ascii")


def _unit(result: GraspResult) -> str:
    """Length unit of the planning frame: mm with a calibration (the part's plane)."""
    return "px" if result.plane is None else "mm"


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, Calibration):  # its numbers are in the JSON answer
        if value.name is not None:
            return value.name
        return "mm_per_px" if value.mm_per_px is not None else "homography"
    return str(value)


def _text_width(text: str) -> int:
    (w, _), _ = cv2.getTextSize(_ascii(text), _FONT, _FONT_SCALE, 1)
    return int(w)


def _text(img: NDArray[np.uint8], text: str, org: tuple[int, int], color: Color) -> None:
    cv2.putText(img, _ascii(text), org, _FONT, _FONT_SCALE, color, 1, cv2.LINE_AA)


def _label(
    img: NDArray[np.uint8], text: str, center: tuple[float, float] | NDArray[np.float64]
) -> None:
    (w, h), _ = cv2.getTextSize(text, _FONT, 0.5, 2)
    org = (round(float(center[0]) - w / 2), round(float(center[1]) + h / 2))
    cv2.putText(img, text, org, _FONT, 0.5, WHITE, 4, cv2.LINE_AA)
    cv2.putText(img, text, org, _FONT, 0.5, CONTACT, 2, cv2.LINE_AA)


# --- shapes -------------------------------------------------------------------------


def _fixed(points: NDArray[np.float64]) -> NDArray[np.int32]:
    clipped = np.clip(points, -_COORD_LIMIT, _COORD_LIMIT)
    return np.rint(clipped * _ONE).astype(np.int32).reshape(-1, 1, 2)


def _pt(p: tuple[float, float] | NDArray[np.float64]) -> tuple[int, int]:
    u = min(max(float(p[0]), -_COORD_LIMIT), _COORD_LIMIT)
    v = min(max(float(p[1]), -_COORD_LIMIT), _COORD_LIMIT)
    return round(u * _ONE), round(v * _ONE)


def _disc(img: NDArray[np.uint8], center: tuple[float, float], radius: float, color: Color) -> None:
    cv2.circle(img, _pt(center), round(radius * _ONE), color, -1, cv2.LINE_AA, _SHIFT)


def _center_mark(img: NDArray[np.uint8], center: tuple[float, float]) -> None:
    cx, cy = center
    for color, thickness in ((WHITE, 4), (CENTER, 2)):
        cv2.line(img, _pt((cx - 7, cy)), _pt((cx + 7, cy)), color, thickness, cv2.LINE_AA, _SHIFT)
        cv2.line(img, _pt((cx, cy - 7)), _pt((cx, cy + 7)), color, thickness, cv2.LINE_AA, _SHIFT)


def _outward_triangle(
    img: NDArray[np.uint8],
    at: tuple[float, float],
    origin: tuple[float, float],
    color: Color,
) -> None:
    """A small triangle at ``at`` pointing away from ``origin``: a clipped dual point."""
    d = np.array([at[0] - origin[0], at[1] - origin[1]])
    d /= max(float(np.hypot(*d)), 1e-12)
    n = np.array([-d[1], d[0]])
    p = np.array(at)
    tri = np.array([p + 5.0 * d, p - 2.0 * d + 3.5 * n, p - 2.0 * d - 3.5 * n])
    cv2.fillPoly(img, [_fixed(tri)], color, cv2.LINE_AA, _SHIFT)
