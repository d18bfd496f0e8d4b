"""The overlay PNG: panels, marks where the result says, robust dual view, determinism.

Most results here are built by hand (a square with analytic normals, hand-placed dual
points) so that each test knows exactly what must be drawn where, independently of the
pipeline; the last tests render the real pipeline's results.
"""

from __future__ import annotations

import dataclasses
import itertools
import re

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from dualgrasp import (
    Boundary,
    Candidates,
    Contact,
    GraspParams,
    GraspResult,
    Normals,
    Quality,
    SearchStats,
    plan_grasp_from_boundary,
    plan_grasp_from_image,
    render_overlay,
)
from dualgrasp._overlay import (
    AXIS,
    CONTACT,
    DUAL_PAD,
    HEADER,
    LINE,
    NEGATIVE,
    POSITIVE,
    _layout,
)

Color = tuple[int, int, int]


# --- hand-built results -------------------------------------------------------------


def square_boundary(side: int, offset: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ring of boundary pixels of a ``side`` px square, object on the right (clockwise on
    screen, y down), with its analytic inward normals."""
    s = side - 1
    pts: list[tuple[int, int]] = []
    nrm: list[tuple[int, int]] = []
    pts += [(x, 0) for x in range(s)]
    nrm += [(0, 1)] * s
    pts += [(s, y) for y in range(s)]
    nrm += [(-1, 0)] * s
    pts += [(x, s) for x in range(s, 0, -1)]
    nrm += [(0, -1)] * s
    pts += [(0, y) for y in range(s, 0, -1)]
    nrm += [(1, 0)] * s
    return np.array(pts, float) + offset, np.array(nrm, float)


def make_result(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    center: tuple[float, float],
    keep: NDArray[np.intp],
    chosen: list[int],
    *,
    dual: NDArray[np.float64] | None = None,
    image: NDArray[np.generic] | None = None,
    image_shape: tuple[int, int] | None = None,
    reason: str | None = None,
) -> GraspResult:
    """A result whose candidates are ``keep`` (boundary indices), sorted as the search
    sorts them, with the boundary indices ``chosen`` as contacts. ``dual`` overrides the
    dual points (in ``keep`` order) to place them by hand."""
    c = np.array(center)
    p = points[keep] - c
    n = normals[keep]
    tau = p[:, 0] * n[:, 1] - p[:, 1] * n[:, 0]
    duals = np.column_stack((-n[:, 1] / tau, n[:, 0] / tau)) if dual is None else dual
    order = np.lexsort((keep, np.hypot(duals[:, 0], duals[:, 1])))
    keep, tau, duals = keep[order], tau[order], duals[order]
    rho = float(np.hypot(*(points - c).T).max())
    sign = np.where(tau > 0, 1, -1).astype(np.int8)
    cands = Candidates(
        index=keep.astype(np.intp),
        wrench=np.column_stack((normals[keep], tau / rho)),
        torque=tau,
        dual=duals,
        sign=sign,
        d=np.hypot(duals[:, 0], duals[:, 1]),
        torque_scale=rho,
    )
    contacts = []
    for i in chosen:
        j = int(np.flatnonzero(keep == i)[0])
        contacts.append(
            Contact(
                index=i,
                point=(float(points[i, 0]), float(points[i, 1])),
                normal=(float(normals[i, 0]), float(normals[i, 1])),
                dual=(float(duals[j, 0]), float(duals[j, 1])),
                sign=int(sign[j]),
            )
        )
    found = bool(chosen)
    n_pos = int((sign > 0).sum())
    return GraspResult(
        found=found,
        condition="cross" if found else None,
        contacts=tuple(contacts),
        center_of_mass=center,
        quality=Quality(epsilon=0.25 if found else 0.0, torque_scale=rho),
        search=SearchStats(
            tested=len(keep),
            tested_positive=n_pos,
            tested_negative=len(keep) - n_pos,
            candidates=len(keep),
            boundary_points=len(points),
        ),
        timings_ms={"total": 1.0},
        params=GraspParams(),
        boundary=Boundary(points, c, 2500.0, image_shape=image_shape),
        normals=Normals(normals, np.zeros(len(points))),
        candidates=cands,
        reason=None if found else (reason or "no four candidate points are in force closure"),
        image=image,
    )


def square_result(
    side: int = 50, offset: float = 0.0, *, found: bool = True, **kw: object
) -> GraspResult:
    """The paper's square: candidates 5 px or more from a corner, and a Cross grasp at the
    sixth pixel from the corners (two positive dual points on the u axis, two negative on
    the v axis)."""
    points, normals = square_boundary(side, offset)
    s = side - 1
    along = np.arange(len(points)) % s
    keep = np.flatnonzero(np.minimum(along, s - along) >= 5).astype(np.intp)

    def at(x: float, y: float) -> int:
        return int(np.flatnonzero((points == (x + offset, y + offset)).all(axis=1))[0])

    chosen = [at(s - 5, 0), at(5, s), at(s, 5), at(0, s - 5)] if found else []
    center = (s / 2 + offset, s / 2 + offset)
    return make_result(points, normals, center, keep, chosen, **kw)  # type: ignore[arg-type]


def decode(png: bytes) -> NDArray[np.uint8]:
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    return np.asarray(img)


def pixel(img: NDArray[np.uint8], col: float, row: float) -> Color:
    b, g, r = img[round(row), round(col)]
    return int(b), int(g), int(r)


def near(img: NDArray[np.uint8], col: float, row: float, color: Color, radius: int) -> int:
    """How many pixels of exactly ``color`` lie in the square window around a point."""
    r0, c0 = round(row), round(col)
    win = img[max(r0 - radius, 0) : r0 + radius + 1, max(c0 - radius, 0) : c0 + radius + 1]
    return int((win == np.array(color, np.uint8)).all(axis=2).sum())


def square_png(side: int = 50, pad: int = 10) -> bytes:
    img = np.zeros((side + 2 * pad, side + 2 * pad), np.uint8)
    img[pad : pad + side, pad : pad + side] = 255
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return bytes(buf.tobytes())


# --- left panel ---------------------------------------------------------------------


def test_contacts_carry_the_contact_colour_where_the_result_puts_them() -> None:
    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    assert len(result.contacts) == 4
    for contact in result.contacts:
        assert pixel(img, *layout.left_to_canvas(*contact.point)) == CONTACT
    # ... and nowhere near the boundary's midpoints, which are not contacts.
    for x, y in [(24.5, 0), (49, 24.5), (24.5, 49), (0, 24.5)]:
        assert near(img, *layout.left_to_canvas(x, y), CONTACT, 3) == 0


def test_image_fills_the_left_panel_at_a_whole_upscale_factor() -> None:
    # A 70 px image is enlarged 5x (ceil(300 / 70)) with nearest neighbour: image pixel
    # (x, y) covers canvas columns 5x .. 5x + 4, rows HEADER + 5y .. + 4.
    img70 = np.zeros((70, 70), np.uint8)
    img70[10:60, 10:60] = 255
    result = square_result(offset=10.0, image=img70)
    img = decode(render_overlay(result))
    assert img.shape[1] == 350 + 1 + 350
    col, row = 5 * 40 + 2, HEADER + 5 * 40 + 2  # inside the object, away from every mark
    assert pixel(img, col, row) == (255, 255, 255)
    background = pixel(img, 5 * 3 + 2, HEADER + 5 * 66 + 2)
    assert background[0] == background[1] == background[2] < 200
    layout = _layout(result)
    for contact in result.contacts:
        x, y = contact.point
        assert layout.left_to_canvas(x, y) == pytest.approx((5 * x + 2, HEADER + 5 * y + 2))
        assert pixel(img, 5 * x + 2, HEADER + 5 * y + 2) == CONTACT
    # The separator between the panels runs the full body height.
    assert (img[HEADER : HEADER + 350, 350] == np.array(AXIS, np.uint8)).all()


def test_candidates_are_marked_in_their_sign_colour() -> None:
    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    cands = result.candidates
    contacts = np.array([layout.left_to_canvas(*c.point) for c in result.contacts])
    checked = 0
    for i, s in zip(cands.index, cands.sign, strict=True):
        col, row = layout.left_to_canvas(*result.boundary.points[i])
        if np.hypot(*(contacts - (col, row)).T).min() < 45:  # arrows and labels
            continue
        assert pixel(img, col, row) == (POSITIVE if s > 0 else NEGATIVE)
        checked += 1
    assert checked > 100
    # Boundary points that are not candidates (next to the corners) carry neither colour.
    corner = layout.left_to_canvas(*result.boundary.points[2])
    assert near(img, *corner, POSITIVE, 3) == near(img, *corner, NEGATIVE, 3) == 0


@pytest.mark.parametrize(
    ("shape", "left"),
    [((70, 70), (350, 350)), ((600, 1000), (800, 480)), ((400, 500), (500, 400))],
)
def test_left_panel_size_follows_the_image(shape: tuple[int, int], left: tuple[int, int]) -> None:
    h, w = shape
    result = square_result(offset=10.0, image=np.zeros((h, w), np.uint8))
    img = decode(render_overlay(result))
    left_w, left_h = left
    assert img.shape[1] == left_w + 1 + max(left_h, 300)
    assert (img[HEADER : HEADER + left_h, left_w] == np.array(AXIS, np.uint8)).all()
    # Same frame when only the image's size is known (no image kept): a blank canvas.
    blank = decode(render_overlay(square_result(offset=10.0, image_shape=(h, w))))
    assert blank.shape == img.shape


def test_sixteen_bit_image_renders_stretched() -> None:
    img16 = np.full((70, 70), 1000, np.uint16)
    img16[10:60, 10:60] = 3000  # a 12-bit-like range: shown stretched, not near black
    img = decode(render_overlay(square_result(offset=10.0, image=img16)))
    assert pixel(img, 5 * 40 + 2, HEADER + 5 * 40 + 2) == (255, 255, 255)


# --- dual panel ---------------------------------------------------------------------


def far_dual_result(far: tuple[float, float]) -> GraspResult:
    """Twelve dual points placed by hand within 0.1 of the origin, one at ``far``."""
    points, normals = square_boundary(50, 0.0)
    keep = np.arange(5, 70, 5, dtype=np.intp)  # 13 boundary indices
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    dual = np.vstack((0.1 * np.column_stack((np.cos(ang), np.sin(ang))), [far]))
    return make_result(points, normals, (24.5, 24.5), keep, [], dual=dual)


@pytest.mark.parametrize("far", [(1.0e6, 5.0e5), (-3.0e2, -1.0e9), (1e300, 0.0)])
def test_far_dual_points_are_clipped_to_the_border_and_marked(far: tuple[float, float]) -> None:
    result = far_dual_result(far)
    img = decode(render_overlay(result))
    layout = _layout(result)
    # The view fits the twelve near points, not the far one.
    assert 0.1 <= layout.view < 0.2
    col, row, clipped = layout.dual_to_canvas(*far)
    assert clipped
    # On the view's border, along the far point's ray from the origin.
    o_col, o_row, _ = layout.dual_to_canvas(0.0, 0.0)
    c_col, _, _ = layout.dual_to_canvas(layout.view, layout.view)
    half = c_col - o_col
    assert max(abs(col - o_col), abs(row - o_row)) == pytest.approx(half)
    ray = np.array(far) / np.hypot(*far)
    seen = np.array([col - o_col, row - o_row]) / np.hypot(col - o_col, row - o_row)
    assert seen @ ray == pytest.approx(1.0)
    sign = result.candidates.sign[-1]
    assert near(img, col, row, POSITIVE if sign > 0 else NEGATIVE, 2) > 0
    # The near points are spread over the view, each in its sign colour.
    cands = result.candidates
    for (u, v), s in zip(cands.dual[:-1], cands.sign[:-1], strict=True):
        col, row, clipped = layout.dual_to_canvas(u, v)
        assert not clipped
        assert np.hypot(col - o_col, row - o_row) > 0.5 * half
        assert pixel(img, col, row) == (POSITIVE if s > 0 else NEGATIVE)


def test_chosen_dual_points_are_ringed_and_inside_the_view() -> None:
    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    for contact in result.contacts:
        col, row, clipped = layout.dual_to_canvas(*contact.dual)
        assert not clipped
        assert near(img, col, row, CONTACT, 9) > 10
    # The unclipped dual point farthest from the chosen four (on screen) has no ring.
    rings = np.array([layout.dual_to_canvas(*c.dual)[:2] for c in result.contacts])
    others = [layout.dual_to_canvas(u, v) for u, v in result.candidates.dual]
    gap, col, row = max(
        (float(np.hypot(*(rings - (c, r)).T).min()), c, r) for c, r, clip in others if not clip
    )
    assert gap > 30
    assert near(img, col, row, CONTACT, 9) == 0


def test_no_candidates_renders_an_empty_dual_space() -> None:
    points, normals = square_boundary(50, 0.0)
    result = make_result(points, normals, (24.5, 24.5), np.zeros(0, np.intp), [])
    img = decode(render_overlay(result))
    body = img[HEADER : HEADER + 300]
    for color in (POSITIVE, NEGATIVE, CONTACT):
        assert not (body == np.array(color, np.uint8)).all(axis=2).any()


# --- no grasp, determinism, robustness ----------------------------------------------


def test_found_false_has_no_contacts_and_shows_the_reason() -> None:
    short = square_result(found=False, reason="no four of the points are in force closure")
    long = square_result(found=False, reason="a different reason " * 12)
    img_s, img_l = decode(render_overlay(short)), decode(render_overlay(long))
    layout = _layout(short)
    body = slice(HEADER, HEADER + layout.body_h)
    assert not (img_s[body] == np.array(CONTACT, np.uint8)).all(axis=2).any()
    # Same panels; the reason, drawn below them, changes the footer (and wraps).
    assert np.array_equal(img_s[body], img_l[body])
    assert img_l.shape[0] > img_s.shape[0]
    footer = slice(body.stop, img_s.shape[0])
    assert not np.array_equal(img_s[footer], img_l[footer])


def test_same_result_same_bytes_and_timings_do_not_matter() -> None:
    result = square_result()
    png = render_overlay(result)
    assert render_overlay(square_result()) == png
    later = dataclasses.replace(result, timings_ms={"total": 99.0})
    assert render_overlay(later) == png
    assert render_overlay(dataclasses.replace(result, quality=Quality(0.5, 1.0))) != png


def test_far_centre_of_mass_override_does_not_break_rendering() -> None:
    points, normals = square_boundary(50, 0.0)
    keep = np.arange(5, 40, dtype=np.intp)
    result = make_result(points, normals, (1.0e9, -1.0e9), keep, [])
    img = decode(render_overlay(result))
    assert img.shape[1] == 300 + 1 + 300


# --- the real pipeline --------------------------------------------------------------


def test_pipeline_image_result_marks_its_contacts() -> None:
    result = plan_grasp_from_image(square_png(), keep_image=True)
    assert result.found
    img = decode(render_overlay(result))
    layout = _layout(result)
    for contact in result.contacts:
        x, y = contact.point
        assert layout.left_to_canvas(x, y) == pytest.approx((5 * x + 2, HEADER + 5 * y + 2))
        assert pixel(img, 5 * x + 2, HEADER + 5 * y + 2) == CONTACT
        col, row, clipped = layout.dual_to_canvas(*contact.dual)
        assert not clipped
        assert near(img, col, row, CONTACT, 9) > 10
    assert render_overlay(plan_grasp_from_image(square_png(), keep_image=True)) == render_overlay(
        result
    )


def test_pipeline_boundary_result_without_grasp_renders() -> None:
    points, _ = square_boundary(50, 0.0)
    result = plan_grasp_from_boundary(points, GraspParams(min_quality=0.99))
    assert not result.found
    img = decode(render_overlay(result))
    assert img.shape[1] == 300 + 1 + 300
    assert not (img[HEADER : HEADER + 300] == np.array(CONTACT, np.uint8)).all(axis=2).any()


def test_objects_all_caption_says_what_happened_to_the_picture() -> None:
    """The caption's first line counts the grasped parts, not the largest part's verdict."""
    from dualgrasp._overlay import _summary_texts, picture_summary
    from tests import scenes

    img, _, _ = scenes.tray()
    result = plan_grasp_from_image(
        scenes.encode_png(img), GraspParams(objects="all"), keep_image=True
    )
    verdicts = [r.found for r in result.object_results]
    assert len(verdicts) >= 3 and any(verdicts) and not all(verdicts)
    lines = _summary_texts(result)
    first = lines[0]
    assert first.startswith(f"{sum(verdicts)} of {len(verdicts)} parts grasped; no grasp: ")
    assert first == picture_summary(result)
    # Every refused part is counted under its reason code.
    counted = re.findall(r"(\d+) ([a-z_]+)", first.split("no grasp: ")[1])
    codes = [r.reason_code for r in result.object_results if not r.found]
    assert {code: int(n) for n, code in counted} == {c: codes.count(c) for c in set(codes)}
    assert result.object is not None
    assert lines[1].startswith(f"part {result.object.id}: ")
    # A single part's caption is as before: its own verdict first.
    one = plan_grasp_from_image(scenes.encode_png(img))
    assert picture_summary(one) is None
    assert _summary_texts(one)[0].startswith(("grasp: ", "no grasp: "))


def _three_parts() -> GraspResult:
    """``objects="all"`` on a 200 x 150 px picture of three dark rectangles on light
    grey (the panel shows it at twice its size), the picture kept for the overlay."""
    img = np.full((150, 200), 215, np.uint8)
    for x, y, w, h in [(20, 20, 50, 36), (110, 15, 44, 44), (60, 90, 70, 40)]:
        img[y : y + h, x : x + w] = 35
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return plan_grasp_from_image(buf.tobytes(), GraspParams(objects="all"), keep_image=True)


def test_every_parts_contacts_are_drawn_where_they_are_on_a_scaled_panel() -> None:
    # objects="all" on a 200 x 150 px picture: the panel shows it at twice its size, so a
    # contact drawn at its picture coordinates is in the wrong place. Every part's four
    # contacts (the planned part's and every other's) carry the contact colour at the
    # panel position computed here from the scale alone.
    result = _three_parts()
    assert len(result.object_results) == 3 and all(r.found for r in result.object_results)
    canvas = decode(render_overlay(result))
    factor = 2  # ceil(300 / 200): the smallest whole upscale to the 300 px minimum

    def on_canvas(x: float, y: float) -> tuple[float, float]:
        return (x + 0.5) * factor - 0.5, HEADER + (y + 0.5) * factor - 0.5

    drawn = 0
    for part in result.object_results:
        for contact in part.contacts:
            assert pixel(canvas, *on_canvas(*contact.point)) == CONTACT, contact.point
            drawn += 1
    assert drawn == 12
    # ... and not at the picture coordinates (up and to the left of them).
    far = [c.point for r in result.object_results for c in r.contacts]
    assert sum(near(canvas, x, HEADER + y, CONTACT, 1) > 0 for x, y in far) < len(far) // 2


#: The overlay's palette as docs/library.md ("The overlay") documents it (BGR), written here
#: rather than read from the module, so that a colour changed in the code is caught: Okabe-Ito
#: blue (RGB 0, 114, 178) and orange (RGB 230, 159, 0) for the signs, the contacts' red,
#: the axes' and separator's grey.
DOCUMENTED_PALETTE: dict[str, Color] = {
    "positive": (178, 114, 0),
    "negative": (0, 159, 230),
    "contact": (60, 20, 220),
    "axis": (140, 140, 140),
}


def test_the_overlay_draws_in_the_documented_palette() -> None:
    img70 = np.zeros((70, 70), np.uint8)
    img70[10:60, 10:60] = 255
    result = square_result(offset=10.0, image=img70)
    img = decode(render_overlay(result))
    layout = _layout(result)
    # The separator between the panels, the full body height.
    assert (img[HEADER : HEADER + 350, 350] == np.array(DOCUMENTED_PALETTE["axis"])).all()
    for contact in result.contacts:
        assert pixel(img, *layout.left_to_canvas(*contact.point)) == DOCUMENTED_PALETTE["contact"]
    contacts = np.array([layout.left_to_canvas(*c.point) for c in result.contacts])
    signs = set()
    for i, s in zip(result.candidates.index, result.candidates.sign, strict=True):
        col, row = layout.left_to_canvas(*result.boundary.points[i])
        if np.hypot(*(contacts - (col, row)).T).min() >= 45:
            want = DOCUMENTED_PALETTE["positive" if s > 0 else "negative"]
            assert pixel(img, col, row) == want
            signs.add(int(s))
    assert signs == {-1, 1}


@pytest.mark.parametrize(("a", "b"), [(120.0, 70.0), (30.0, 45.0), (500.0, 200.0)])
def test_a_boundary_given_as_points_is_framed_by_its_bounding_box(a: float, b: float) -> None:
    """Without a picture the left panel shows the boundary's bounding box with a margin of
    8 % of its longer side all round, scaled (equally in x and y) so that the panel's
    longer side is from 300 to 800 px: each contact is drawn at the place that rule puts
    it (small, medium and large parts; wider and taller ones)."""
    t = np.linspace(0.0, 2 * np.pi, 400, endpoint=False)
    pts = np.column_stack([300 + a * np.cos(t), 200 + b * np.sin(t)])
    result = plan_grasp_from_boundary(pts)
    assert result.found
    img = decode(render_overlay(result))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    margin = 0.08 * float((hi - lo).max())
    span = float((hi - lo).max()) + 2 * margin
    scale = min(max(span, 300.0), 800.0) / span
    for c in result.contacts:
        col = (c.point[0] - lo[0] + margin) * scale
        row = HEADER + (c.point[1] - lo[1] + margin) * scale
        assert pixel(img, col, row) == DOCUMENTED_PALETTE["contact"], (c.point, col, row)


def _reddish(img: NDArray[np.uint8], col: float, row: float, radius: int) -> int:
    """Pixels within ``radius`` of ``(col, row)`` that are mostly the contacts' red (an
    anti-aliased 1 px line is blended with what lies under it)."""
    c, r = round(col), round(row)
    win = img[r - radius : r + radius + 1, c - radius : c + radius + 1].astype(int)
    return int(((win[..., 2] - win[..., 1]) > 80).sum())


def test_every_contact_has_its_normal_arrow_pointing_into_its_part() -> None:
    """Each contact's inward normal is drawn as an arrow in the contacts' colour from the
    contact into the part (the planned part's 0.12 of the panel's shorter side long, the
    other parts' 0.06): its red is found half-way along it, never as far outside."""
    result = _three_parts()
    canvas = decode(render_overlay(result))
    factor = 2  # a 200 x 150 picture on a 400 x 300 panel
    planned = result.object.id if result.object is not None else None
    checked = 0
    for part, part_result in zip(result.objects, result.object_results, strict=True):
        arrow = max(20.0, 0.12 * 300) if part.id == planned else max(14.0, 0.06 * 300)
        for c in part_result.contacts:
            x, y = c.point
            p = np.array([(x + 0.5) * factor - 0.5, HEADER + (y + 0.5) * factor - 0.5])
            n = np.array(c.normal)
            assert _reddish(canvas, *(p + 0.6 * arrow * n), 1) > 0, (part.id, c.point)
            assert _reddish(canvas, *(p - 0.6 * arrow * n), 1) == 0, (part.id, c.point)
            checked += 1
    assert checked == 12


def test_the_chosen_dual_points_are_numbered_radially_outward() -> None:
    """Each chosen dual point's number is written 15 px from it, away from the origin of
    the dual view (the chosen points sit near it, on different rays): the digit's
    contact-coloured strokes are there, on the far side of its ring."""
    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    left = layout.left_w + 1  # the dual panel starts after the separator
    o_u, o_v, _ = layout.dual_local(0.0, 0.0)
    for c in result.contacts:
        u, v, _ = layout.dual_local(*c.dual)
        ray = np.array([u - o_u, v - o_v])
        ray /= np.hypot(*ray)
        col, row = np.array([u, v]) + 15.0 * ray + (left, HEADER)
        assert near(img, col, row, DOCUMENTED_PALETTE["contact"], 3) >= 3, c.dual


def _axis_grey(img: NDArray[np.uint8]) -> NDArray[np.bool_]:
    """Pixels mostly the axes' grey (anti-aliased text is blended with the white)."""
    return np.asarray(np.abs(img.astype(int) - np.array(AXIS)).max(axis=2) < 60)


def test_the_axes_are_labelled_where_the_documented_layout_puts_them() -> None:
    """The dual view's axis names and its half-width: "u" 14 px from the panel's right
    edge, 6 px above the u axis; "v" 6 px right of the v axis, 6 px above the panel's
    bottom; the view's half-width 40 px left of the view's right border, 15 px below
    the u axis, and 4 px right of the v axis, 4 px above the view's top border (text
    baselines). Each is drawn there: its grey strokes match the text written at that
    place and not one pixel to any side (compared in the text's own box)."""
    from dualgrasp._overlay import _text

    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    side, left = layout.side, layout.left_w + 1
    panel = img[HEADER : HEADER + side, left : left + side]
    o_u, o_v, _ = layout.dual_local(0.0, 0.0)
    hi_u, hi_v, _ = layout.dual_local(layout.view, layout.view)
    view = f"{layout.view:.3g}"
    labels = [
        ("u", (side - 14, round(o_v) - 6)),
        ("v", (round(o_u) + 6, side - 6)),
        (view, (round(hi_u) - 40, round(o_v) + 15)),
        (view, (round(o_u) + 4, round(hi_v) - 4)),
    ]
    for text, (x, y) in labels:
        (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
        box = (slice(y - h - 3, y + base + 3), slice(x - 3, x + w + 3))
        seen = _axis_grey(panel[box])
        misfit = {}
        for dx, dy in itertools.product((-1, 0, 1), repeat=2):
            alone = np.full_like(panel, 255)
            _text(alone, text, (x + dx, y + dy), AXIS)
            misfit[dx, dy] = int((_axis_grey(alone[box]) ^ seen).sum())
        best = min(misfit.values())
        assert misfit[0, 0] == best and sorted(misfit.values())[1] > best + 5, (text, misfit)


def _reddish_mask(img: NDArray[np.uint8]) -> NDArray[np.bool_]:
    a = img.astype(int)
    return np.asarray((a[..., 2] - a[..., 1]) > 80)


def test_the_chosen_dual_points_carry_their_contacts_numbers_1_to_4() -> None:
    """The k-th contact's dual point is numbered k (1 to 4, as the left panel's contacts
    are): the red digit beside each ringed point matches the digit k written there
    better than any other digit (compared away from the ring)."""
    from dualgrasp._overlay import _label

    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    left = layout.left_w + 1
    o_u, o_v, _ = layout.dual_local(0.0, 0.0)
    for k, c in enumerate(result.contacts, start=1):
        u, v, _ = layout.dual_local(*c.dual)
        ray = np.array([u - o_u, v - o_v])
        at = np.array([u, v]) + 15.0 * ray / np.hypot(*ray)
        cx, cy = round(at[0] + left), round(at[1] + HEADER)
        seen = _reddish_mask(img[cy - 8 : cy + 9, cx - 7 : cx + 8])
        rows, cols = np.mgrid[cy - 8 : cy + 9, cx - 7 : cx + 8]
        off_ring = np.hypot(cols - (u + left), rows - (v + HEADER)) > 10.5
        misfit = {}
        for digit in "0123456789":
            alone = np.full((60, 60, 3), 255, np.uint8)
            _label(alone, digit, (30 + at[0] - round(at[0]), 30 + at[1] - round(at[1])))
            drawn = _reddish_mask(alone[22:39, 23:38])
            misfit[digit] = int(((drawn ^ seen) & off_ring).sum())
        assert min(misfit, key=lambda d: misfit[d]) == str(k), (k, misfit)


def test_the_centre_of_mass_is_a_black_cross_16_px_across() -> None:
    """The centre of mass is marked by a black cross, each arm 7 px from the centre plus
    its 2 px stroke's round end (16 px across in all), on a white halo: black exactly
    within 8 px of the centre along its row and its column."""
    result = square_result()
    img = decode(render_overlay(result))
    col, row = (round(v) for v in _layout(result).left_to_canvas(*result.center_of_mass))
    along_row = img[row, col - 12 : col + 13].max(axis=1)
    along_col = img[row - 12 : row + 13, col].max(axis=1)
    black = np.abs(np.arange(-12, 13)) <= 8
    for line in (along_row, along_col):
        assert ((line < 60) == black).all(), line.tolist()


def test_the_legend_entries_stand_apart() -> None:
    """Each legend entry (symbol, then its label) is followed by a blank gap before the
    next one on its row, wider than any space between the words of a label: in every
    legend row, the blank stretches of 12 px or more between its first and last ink
    are exactly one fewer than its entries."""
    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    y = HEADER + layout.body_h + LINE - 4 + LINE * len(layout.summary)
    assert len(layout.legend_rows) >= 1
    for row in layout.legend_rows:
        band = img[y - 13 : y + 5]
        ink = (band.astype(int) < 200).any(axis=2).any(axis=0)
        cols = np.flatnonzero(ink)
        blank = ~ink[cols[0] : cols[-1] + 1]
        edges = np.flatnonzero(np.diff(np.r_[0, blank.astype(int), 0]))
        runs = edges[1::2] - edges[::2]
        assert int((runs >= 12).sum()) == len(row) - 1, (row, runs.tolist())
        y += LINE


def test_the_work_area_is_framed_on_its_pixels_outer_edges() -> None:
    """The work area (``roi``) is framed by a 2 px green line centred on the outer edges
    of its first and last columns (pixel corners, half a pixel outside their centres):
    across the frame's left and right sides, the green's weighted centre is there to
    within 0.05 px, on a panel showing the picture at twice its size."""
    from dualgrasp._overlay import WORK_AREA

    img = np.full((150, 200), 215, np.uint8)
    for x, y, w, h in [(30, 30, 50, 36), (110, 25, 44, 44), (60, 90, 70, 40)]:
        img[y : y + h, x : x + w] = 35
    ok, buf = cv2.imencode(".png", img)
    assert ok
    roi = (12, 9, 176, 131)
    result = plan_grasp_from_image(
        buf.tobytes(), GraspParams(objects="all"), roi=roi, keep_image=True
    )
    assert result.work_area == roi
    canvas = decode(render_overlay(result))
    layout = _layout(result)
    x, y, w, h = roi
    row = round(layout.left_to_canvas(x + w / 2, y + h / 2)[1])
    background = float(canvas[row, 5, 2])  # left of the frame: the lightened picture
    assert background > 200 and WORK_AREA[2] < 50
    for edge in (x - 0.5, x + w - 0.5):
        want = layout.left_to_canvas(edge, y)[0]
        cols = np.arange(round(want) - 4, round(want) + 5)
        weight = np.clip(background - canvas[row, cols, 2].astype(float), 0.0, None)
        assert weight.sum() > 300
        assert abs(float((cols * weight).sum() / weight.sum()) - want) < 0.05, (edge, want)
    # The top and bottom sides, across them at the frame's middle column (no part and no
    # label there): each within 0.2 px of its pixels' outer edge (OpenCV's anti-aliasing
    # leaves them about 0.15 px low), and h picture px apart to within 0.05 px.
    col = round(layout.left_to_canvas(x + w / 2, y)[0])
    found = []
    for edge in (y - 0.5, y + h - 0.5):
        want = layout.left_to_canvas(x + w / 2, edge)[1]
        rows = np.arange(round(want) - 4, round(want) + 5)
        weight = np.clip(background - canvas[rows, col, 2].astype(float), 0.0, None)
        assert weight.sum() > 300
        found.append(float((rows * weight).sum() / weight.sum()))
        assert abs(found[-1] - want) < 0.2, (edge, want, found[-1])
    assert abs((found[1] - found[0]) - h * layout.sy) < 0.05, found


def test_each_parts_id_is_written_above_it_in_dark_text() -> None:
    """With ``objects="all"`` each part's id is written centred 9 px above its bounding
    box in dark text: the strokes are found there for every part. (The white halo
    drawn under the text does not show with opencv-python-headless 5.1: the text's own
    pass repaints it; not asserted.)"""
    result = _three_parts()
    canvas = decode(render_overlay(result))
    layout = _layout(result)
    assert len(result.objects) == 3
    for part in result.objects:
        bx, by, bw, _ = part.bbox
        u, v = layout.left_to_canvas(bx + bw / 2, by)
        col, row = round(u), round(v - 9.0)
        win = canvas[row - 7 : row + 8, col - 7 : col + 8].astype(int)
        assert (win.max(axis=2) < 80).sum() >= 10, part.id


def test_the_cross_conditions_segments_join_the_equal_sign_dual_points() -> None:
    """For a Cross grasp the dual panel joins the two positive chosen dual points, and
    the two negative ones, by a red segment (paper 2.2, figure 4): red is found half-way
    along each, away from the rings and numbers."""
    result = square_result()
    assert result.condition == "cross"
    img = decode(render_overlay(result))
    layout = _layout(result)
    left = layout.left_w + 1
    for sign in (1, -1):
        ends = [layout.dual_local(*c.dual)[:2] for c in result.contacts if c.sign == sign]
        assert len(ends) == 2
        mid = (np.array(ends[0]) + np.array(ends[1])) / 2 + (left, HEADER)
        assert _reddish(img, mid[0], mid[1], 1) > 0, sign


# --- stroke widths and radii, measured across the drawn strokes ----------------------


def _ink(values: NDArray[np.generic], background: float, ink: float) -> NDArray[np.float64]:
    """Each pixel's share of a stroke of colour channel value ``ink`` drawn over
    ``background`` (0: background alone, 1: the stroke's full colour); an anti-aliased
    stroke's shares summed across it give its width in px."""
    share = (background - np.asarray(values, float)) / (background - ink)
    return np.asarray(np.clip(share, 0.0, 1.0))


def test_the_dual_axes_are_1_px_lines() -> None:
    """The u and v axes are 1 px grey lines: across each, between the view's border and
    the axis' end (no dual point there), the grey's shares sum to 1 px plus at most
    its anti-aliased fringes (OpenCV spreads a line over 2 to 3 px; a 2 px line sums to
    3 and more)."""
    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    side, left = layout.side, layout.left_w + 1
    panel = img[HEADER : HEADER + side, left : left + side, 0]
    o_u, o_v, _ = layout.dual_local(0.0, 0.0)
    hi_u, hi_v, _ = layout.dual_local(layout.view, layout.view)
    # 3 px inside the axes' ends, past the clipped dual points' triangles (their tips
    # 5 px outside the view's border).
    out = round(side - DUAL_PAD / 2) - 3
    assert out > hi_u + 7 and out > hi_v + 7
    across_u = panel[round(o_v) - 4 : round(o_v) + 5, out]
    across_v = panel[out, round(o_u) - 4 : round(o_u) + 5]
    for name, values in (("u", across_u), ("v", across_v)):
        width = float(_ink(values, 255.0, AXIS[0]).sum())
        assert 1.0 <= width < 2.0, (name, values)


def test_the_contacts_normal_arrows_are_2_px_strokes() -> None:
    """Each contact's normal arrow is a 2 px red stroke (over a 4 px white one): across
    its shaft, 0.3 of its length from the contact, the red's shares sum to 2 px plus
    its anti-aliased fringes, between 2.5 and 4 (a 1 px stroke sums to under 2)."""
    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    arrow = max(20.0, 0.12 * min(layout.left_w, layout.left_h))
    for c in result.contacts:
        p = np.array(layout.left_to_canvas(*c.point))
        n = np.array(c.normal)
        across = p + 0.3 * arrow * n + np.arange(-4, 5)[:, None] * np.array([-n[1], n[0]])
        green = np.array([img[round(y), round(x), 1] for x, y in across])
        width = float(_ink(green, 255.0, CONTACT[1]).sum())
        assert 2.5 < width < 4.0, (c.point, green)


def test_the_chosen_dual_points_rings_have_a_radius_of_7_px() -> None:
    """Each chosen dual point is ringed by a 2 px red circle of radius 7 px: on the
    square, whose dual points all lie on the axes, the red across the axis through the
    ring (both ways, pixels 4 to 11 px from its centre) has its weighted distance from
    the centre at 7 px to within 0.3 px (a 7.7 px ring: 0.6 off)."""
    result = square_result()
    img = decode(render_overlay(result))
    layout = _layout(result)
    left = layout.left_w + 1
    ys, xs = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    for c in result.contacts:
        u, v, _ = layout.dual_local(*c.dual)
        u, v = u + left, v + HEADER
        on_u_axis = abs(c.dual[1]) < abs(c.dual[0])
        for sense in (1, -1):
            off = (ys - v) * sense if on_u_axis else (xs - u) * sense
            side_ways = np.abs(xs - u) if on_u_axis else np.abs(ys - v)
            d = np.hypot(xs - u, ys - v)
            keep = (off > 0) & (side_ways < 1.0) & (d >= 4.0) & (d <= 11.0)
            w = _ink(img[..., 1][keep], 255.0, CONTACT[1])
            radius = float((w * d[keep]).sum() / w.sum())
            assert abs(radius - 7.0) < 0.3, (c.dual, sense, radius)


def test_a_one_channel_picture_is_drawn_as_its_grey() -> None:
    """A picture given as rows x columns x 1 (a hand-built result's, an OpenCV read with
    one channel kept) is drawn exactly as the same grey picture in two dimensions."""
    img70 = np.zeros((70, 70), np.uint8)
    img70[10:60, 10:60] = 255
    img70[20:30, 40:50] = 128
    flat = render_overlay(square_result(offset=10.0, image=img70))
    one_channel = render_overlay(square_result(offset=10.0, image=img70[:, :, None]))
    assert one_channel == flat


def test_the_arrows_follow_slanted_normals_on_a_scaled_panel() -> None:
    """On a panel showing the picture at twice its size, a slanted normal keeps its
    direction (both of its components scaled alike): around each of a diamond's contacts
    (another part's, beside the planned rectangle) the contacts' red 6 to 12 px away
    (past the contact's disc, short of the next contact's marks) lies along the
    normal, its mean direction within 10 degrees of it (a normal with one component
    scaled by 1/2 and the other by 2 is 31 degrees off)."""
    img = np.full((150, 200), 215, np.uint8)
    img[15:65, 10:75] = 35  # 3,250 px: the planned part, the diamond (2,450 px) another
    diamond = np.array([[140, 40], [175, 75], [140, 110], [105, 75]], np.int32)
    cv2.fillConvexPoly(img, diamond, 35)
    ok, buf = cv2.imencode(".png", img)
    assert ok
    result = plan_grasp_from_image(buf.tobytes(), GraspParams(objects="all"), keep_image=True)
    canvas = decode(render_overlay(result)).astype(int)
    red = np.clip(canvas[..., 2] - canvas[..., 1] - 80, 0, None).astype(float)
    ys, xs = np.mgrid[0 : canvas.shape[0], 0 : canvas.shape[1]]
    factor = 2
    slanted = 0
    for part_result in result.object_results:
        for c in part_result.contacts:
            n = np.array(c.normal)
            if min(abs(n[0]), abs(n[1])) < 0.5:
                continue  # an axis-aligned normal keeps its direction anyway
            x, y = c.point
            px, py = (x + 0.5) * factor - 0.5, HEADER + (y + 0.5) * factor - 0.5
            d = np.hypot(xs - px, ys - py)
            ring = (d >= 6.0) & (d <= 12.0)
            w = red[ring]
            mean = np.array([(w * (xs[ring] - px)).sum(), (w * (ys[ring] - py)).sum()])
            angle = np.degrees(np.arccos(mean @ n / np.hypot(*mean)))
            assert angle < 10.0, (c.point, c.normal, angle)
            slanted += 1
    assert slanted == 4
