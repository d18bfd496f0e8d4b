"""Selection (``dualgrasp._scene._select``) on its own: each rule at its exact boundary, in
a work area away from the picture's origin (``x0 != y0``), so that an offset, a margin or
a distance off by a little gives another answer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualgrasp import InvalidParameterError, NoObjectError
from dualgrasp._scene import (
    FRAME_MARGIN,
    check_in_work_area,
    choose_part,
    find_parts,
    frame_points,
    part_at,
)

#: The work area: x from 30, y from 40 (its pixels' outer edges at x = 29.5 and 209.5,
#: y = 39.5 and 189.5).
ROI = (30, 40, 180, 150)


def _picture() -> np.ndarray:
    """A light 240 x 200 px picture (grey 200) with two dark 21 x 21 px squares (grey
    40), A at x 56 to 76, y 80 to 100 and B at x 90 to 110, y 120 to 140, and an 12 x 11
    px one, C, at x 39 to 50, y 136 to 146."""
    img = np.full((200, 240), 200, np.uint8)
    img[80:101, 56:77] = 40
    img[120:141, 90:111] = 40
    img[136:147, 39:51] = 40
    return img


def test_frame_points_lie_within_the_margin_of_each_edge_of_the_work_area() -> None:
    """A point is on the work area's edge when it is less than ``FRAME_MARGIN`` px from
    it (the edge half a pixel beyond the outermost pixel centres): on each of the four
    edges, ``FRAME_MARGIN`` - 0.02 px is on it, ``FRAME_MARGIN`` px is not."""
    x0, y0, w, h = ROI
    edges = {"left": x0 - 0.5, "right": x0 + w - 0.5, "top": y0 - 0.5, "bottom": y0 + h - 0.5}
    inward = {"left": 1.0, "right": -1.0, "top": 1.0, "bottom": -1.0}
    for edge, at in edges.items():
        for d, on in ((FRAME_MARGIN - 0.02, True), (FRAME_MARGIN, False)):
            c = at + inward[edge] * d
            point = [c, 110.0] if edge in ("left", "right") else [120.0, c]
            assert frame_points(np.array([point]), ROI).tolist() == [on], (edge, d)


def test_at_must_lie_within_the_work_areas_pixels_edges() -> None:
    """``at`` on the work area's outer pixel edge (half a pixel beyond the outermost
    centres) is in it, 0.01 px beyond is not: on each of the four edges."""
    x0, y0, w, h = ROI
    inside = [(x0 - 0.5, 100.0), (x0 + w - 0.5, 100.0), (100.0, y0 - 0.5), (100.0, y0 + h - 0.5)]
    for x, y in inside:
        check_in_work_area(x, y, ROI)
    for x, y in [
        (x0 - 0.51, 100.0),
        (x0 + w - 0.49, 100.0),
        (100.0, y0 - 0.51),
        (100.0, y0 + h - 0.49),
    ]:
        with pytest.raises(InvalidParameterError, match="outside the work area"):
            check_in_work_area(x, y, ROI)


def test_no_part_at_a_point_reports_the_exact_distance_to_the_nearest() -> None:
    """At (100, 90): A's nearest pixel is 24 px to the left, B's 30 px straight below,
    both beyond the window ``NEAREST_PART_PX`` + 1 px around the point; the distance
    reported is A's, exactly (a window reaching lower, or a part's offset off, would
    report B's or another)."""
    scene = find_parts(_picture(), roi=ROI)
    assert [p.bbox for p in scene.parts] == [(56, 80, 21, 21), (90, 120, 21, 21), (39, 136, 12, 11)]
    with pytest.raises(NoObjectError, match=r"the nearest one is 24\.0 px away"):
        part_at(scene, 100.0, 90.0)


def test_no_part_at_a_point_reports_the_distance_to_a_part_in_its_window() -> None:
    """At (125, 105) B's corner pixel (110, 120) is 15 px right and 15 below: in the
    window around the point, 21.2 px away, beyond ``NEAREST_PART_PX`` (20): no part,
    that distance reported; 1 px closer in x and in y (19.8 px), B is the part there."""
    scene = find_parts(_picture(), roi=ROI)
    with pytest.raises(NoObjectError, match=r"the nearest one is 21\.2 px away"):
        part_at(scene, 125.0, 105.0)
    assert part_at(scene, 124.0, 106.0).bbox == (90, 120, 21, 21)


def test_the_window_around_a_point_holds_every_pixel_within_reach() -> None:
    """At (66, 121) A's pixel (66, 100) is 21 px straight above, C's corner (50, 136)
    16 px left and 15 below (21.9 px): the window looked in reaches 21 px
    (``NEAREST_PART_PX`` + 1) each way, so the distance reported is A's, the nearest."""
    scene = find_parts(_picture(), roi=ROI)
    with pytest.raises(NoObjectError, match=r"the nearest one is 21\.0 px away, more than 20 px$"):
        part_at(scene, 66.0, 121.0)


def test_a_point_outside_the_scenes_area_is_said_to_be_so() -> None:
    """A point beyond the scene's area (a belt's, once the rails are off) is named so in
    the refusal; one inside it, though 0.01 px from its pixels' outer edge (half a pixel
    beyond the outermost centres), is not: on each of the four edges, 0.01 px inside and
    0.01 px beyond."""
    scene = find_parts(_picture(), roi=ROI)
    x0, y0, w, _ = ROI
    h = ROI[3]
    for x, y, off in [
        (x0 + w - 0.49, 110.0, True),
        (x0 + w - 0.51, 110.0, False),
        (150.0, y0 - 0.49, False),
        (150.0, y0 - 0.51, True),
        (x0 - 0.49, 110.0, False),
        (x0 - 0.51, 110.0, True),
        (150.0, y0 + h - 0.51, False),
        (150.0, y0 + h - 0.49, True),
    ]:
        with pytest.raises(NoObjectError) as err:
            part_at(scene, x, y)
        assert ("were looked for only in 30,40,180,150" in err.value.detail) is off, (x, y)


def _edge_picture() -> np.ndarray:
    """A light 240 x 200 px picture (grey 200) with three dark 12 x 12 px squares (grey
    40): D at x 150 to 161, y 81 to 92; E at x 95 to 106, y 55 to 66; F, 24 px wide, at
    x 18 to 41, y 100 to 111, across the work area's left edge (x 30 to 41 in view); G,
    24 px high, at x 180 to 191, y 28 to 51, across its top edge (y 40 to 51 in view)."""
    img = np.full((200, 240), 200, np.uint8)
    img[81:93, 150:162] = 40
    img[55:67, 95:107] = 40
    img[100:112, 18:42] = 40
    img[28:52, 180:192] = 40
    return img


def test_no_part_at_a_point_reports_the_nearest_beyond_its_window_too() -> None:
    """At (129, 60) D's corner pixel (150, 81) is 21 px right and 21 below: in the window
    around the point, 29.7 px away; E's pixel (106, 60) is 23 px straight left, beyond
    the window (21 px each way), and the nearest: the distance reported is E's. The
    window's nearest is the nearest of all only when a pixel beyond it cannot be nearer
    (``NEAREST_PART_PX`` + 1.5 px: beyond the window a pixel is 21.5 px off in x or y)."""
    scene = find_parts(_edge_picture(), roi=ROI)
    boxes = sorted(p.bbox for p in scene.parts)
    assert boxes == [(30, 100, 12, 12), (95, 55, 12, 12), (150, 81, 12, 12), (180, 40, 12, 12)]
    with pytest.raises(NoObjectError, match=r"the nearest one is 23\.0 px away"):
        part_at(scene, 129.0, 60.0)


def test_the_window_around_a_point_reaches_its_last_row_and_column() -> None:
    """At (97.4, 99) B's pixel (97, 120) is 21.004 px away, in the window's last row (21
    px below the point's), A's (76, 99) 21.4 px away in its first column: the distance
    reported is B's, the nearest. (A window one row shorter below would report A's,
    taken for exact within 21.5 px.)"""
    scene = find_parts(_picture(), roi=ROI)
    with pytest.raises(NoObjectError, match=r"the nearest one is 21\.0 px away"):
        part_at(scene, 97.4, 99.0)


def test_a_point_beyond_the_scenes_area_finds_a_part_at_its_edge() -> None:
    """F is cut by the work area's left edge: its pixels in view begin at its first
    column, x = 30. A point 19.5 px left of it, beyond the scene's area (on a rail, once
    a belt is the scene), is within ``NEAREST_PART_PX`` of F: F is the part there; 20.5
    px left, none is (the window around the point holds the area's first column).
    Likewise G above the top edge (its first row in view, y = 40)."""
    scene = find_parts(_edge_picture(), roi=ROI)
    f = next(p for p in scene.parts if p.bbox[0] == ROI[0])
    assert part_at(scene, ROI[0] - 19.5, 105.0).id == f.id
    with pytest.raises(NoObjectError, match=r"the nearest one is 20\.5 px away"):
        part_at(scene, ROI[0] - 20.5, 105.0)
    # likewise G, cut by the top edge (its first row in view y = 40), from above
    g = next(p for p in scene.parts if p.bbox[1] == ROI[1])
    assert part_at(scene, 185.0, ROI[1] - 19.5).id == g.id
    with pytest.raises(NoObjectError, match=r"the nearest one is 20\.5 px away"):
        part_at(scene, 185.0, ROI[1] - 20.5)


def test_the_largest_part_is_chosen_among_the_regions_that_are_parts() -> None:
    """``objects="largest"``: a region that is no part is passed over however large: of
    A and B (441 px each) and C (132 px), with A no part, B (the lowest ``id`` of the
    largest parts left); with A and B no part, C; with all three no part, A again (the
    largest region, when there is nothing else)."""
    parts = find_parts(_picture(), roi=ROI).parts
    a, b, c = parts
    assert (a.area, b.area, c.area) == (441, 441, 132)
    refused = [dataclasses.replace(p, not_a_part="no edge") for p in parts]
    assert choose_part(parts).id == a.id
    assert choose_part([refused[0], b, c]).id == b.id
    assert choose_part([refused[0], refused[1], c]).id == c.id
    assert choose_part(refused).id == a.id
