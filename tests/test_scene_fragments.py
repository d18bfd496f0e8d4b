"""A region that continues into a region that is no part is a fragment of a larger
object, not a whole part on the background: listed as no part, never planned (a letter
at the edge of a key, whose neighbours lie on the key; a piece of a jigsaw piece cut off
along its print)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, Part, plan_grasp_from_image
from dualgrasp._scene import find_parts
from tests.scenes import camera_png

#: The gap (px) between the mark at the plate's edge and the mark above it: beyond the
#: 1 px blur and the edge bands (the outline there still lies on an edge), within the
#: 8 px the surround is read over.
GAP = 6


def _picture(plate: bool, seed: int) -> bytes:
    """A 640 x 480 table (grey 200); unless ``plate`` is False, a 360 x 240 plate (grey
    150) on it; three dark marks (grey 40, 60 x 120 px) on the plate and a fourth, 60 x
    154 px, ``GAP`` px below the right one, across the plate's lower edge (most of its
    surround is the table). Blurred by 1 px, sensor noise of 3 grey levels, as PNG."""
    img = np.full((480, 640), 200.0)
    if plate:
        img[120:360, 140:500] = 150.0
    for x in (180, 280, 380):
        img[180:300, x : x + 60] = 40.0
    img[300 + GAP : 460, 380:440] = 40.0
    return camera_png(img, seed)


def _edge_mark(parts: Sequence[Part]) -> Part:
    (mark,) = [p for p in parts if p.bbox[1] > 300]
    return mark


@pytest.mark.parametrize("seed", [0, 1])
def test_a_mark_continuing_into_marks_on_an_object_is_no_part(seed: int) -> None:
    """The three marks lie on the plate (their surround is no background: no part); the
    fourth's surround is mostly the table, but it lies ``GAP`` px from one of them: a
    fragment of what lies on the plate."""
    r = plan_grasp_from_image(_picture(True, seed), GraspParams(objects="all"))
    assert len(r.objects) == 4
    assert all(p.not_a_part is not None for p in r.objects)
    mark = _edge_mark(r.objects)
    assert mark.not_a_part is not None and "continues" in mark.not_a_part
    assert not any(g.found for g in r.object_results)
    assert {g.reason_code for g in r.object_results} == {"not_a_part"}


@pytest.mark.parametrize("seed", [0, 1])
def test_marks_close_together_on_the_background_are_parts(seed: int) -> None:
    """Without the plate every mark lies on the table: none is refused, so none is a
    fragment of a refused one, however close they lie."""
    scene = find_parts(cv2.imdecode(np.frombuffer(_picture(False, seed), np.uint8), 0))
    assert len(scene.parts) == 4
    assert all(p.not_a_part is None for p in scene.parts)


def _plate_with_print(seed: int) -> bytes:
    """A 640 x 480 table (grey 200) holding a dark 300 x 200 plate (grey 90) with a light
    120 x 80 inlay (grey 165: a label, a polished face) at its right end (its right side
    on the table: an object with an edge) and, printed on the inlay 4 px from its upper
    edge, a dark mark (grey 40, 60 x 20 px): within 8 px of the plate's own pixels.
    Blurred by 1 px, sensor noise of 3 grey levels, as PNG."""
    img = np.full((480, 640), 200.0)
    img[140:340, 170:470] = 90.0
    img[200:280, 350:470] = 165.0
    img[204:224, 380:440] = 40.0
    return camera_png(img, seed)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_part_is_no_fragment_of_the_print_on_it(seed: int) -> None:
    """The mark lies on the inlay (its surround is no background: no part) and within
    8 px of the plate; the mark's box lies within the plate's, so it is the plate's
    print, and the plate is a part, grasped, not a fragment of it."""
    r = plan_grasp_from_image(_plate_with_print(seed), GraspParams(objects="all"))
    (mark,) = [p for p in r.objects if p.bbox[3] < 40]
    assert mark.not_a_part is not None and "lies on another object" in mark.not_a_part
    (plate,) = [p for p in r.objects if p.bbox[2] > 250]
    assert plate.not_a_part is None
    (grasp,) = [g for p, g in zip(r.objects, r.object_results, strict=True) if p is plate]
    assert grasp.found
