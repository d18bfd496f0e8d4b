"""Touching parts are refused as one: two convex parts of one shade that touch through a
narrow neck are one region of the threshold; it is listed with ``reason_code``
``parts_touching``, never planned. One part with a waist (a screw's head and shank, a
T) is a part."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_image
from dualgrasp._scene import find_parts
from dualgrasp._scene._split import _touching


def _encoded(img: np.ndarray, seed: int) -> bytes:
    """``img`` (grey levels, float) blurred by 1 px, with sensor noise of 3 grey levels,
    as PNG."""
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    img += np.random.default_rng(seed).normal(0.0, 3.0, img.shape)
    ok, buf = cv2.imencode(".png", np.clip(np.rint(img), 0, 255).astype(np.uint8))
    assert ok
    return buf.tobytes()


def _grains(seed: int) -> bytes:
    """Two dark grains (grey 50) on a light table (grey 200), 640 x 480: an ellipse of
    120 x 36 px lying, a second of 36 x 110 px standing, the tip of the first touching
    the side of the second."""
    img = np.full((480, 640), 200.0)
    cv2.ellipse(img, (260, 240), (60, 18), 0, 0, 360, 50.0, -1)
    cv2.ellipse(img, (338, 240), (18, 55), 0, 0, 360, 50.0, -1)
    return _encoded(img, seed)


@pytest.mark.parametrize("seed", [0, 1])
def test_two_touching_grains_are_refused_as_touching(seed: int) -> None:
    r = plan_grasp_from_image(_grains(seed), GraspParams(objects="all"))
    assert len(r.objects) == 1
    (part,) = r.objects
    assert part.not_a_part is not None and "touching" in part.not_a_part
    assert (r.object_results[0].found, r.object_results[0].reason_code) == (
        False,
        "parts_touching",
    )


@pytest.mark.parametrize("shape", ["screw", "tee", "grain"])
def test_one_part_with_a_waist_is_a_part(shape: str) -> None:
    """A screw (a 30 x 40 px head, a 180 x 16 px shank), a T (a 220 x 30 px bar, a 30 x
    110 px stem) and one grain alone: each a part, planned."""
    img = np.full((480, 640), 200.0)
    if shape == "screw":
        img[220:260, 200:230] = 50.0
        img[232:248, 230:410] = 50.0
    elif shape == "tee":
        img[160:190, 200:420] = 50.0
        img[190:300, 295:325] = 50.0
    else:
        cv2.ellipse(img, (320, 240), (60, 18), 0, 0, 360, 50.0, -1)
    scene = find_parts(cv2.imdecode(np.frombuffer(_encoded(img, 0), np.uint8), 0))
    assert len(scene.parts) == 1 and scene.parts[0].not_a_part is None


def test_the_neck_must_be_narrow_against_both_pieces() -> None:
    """The same two discs (radius 40 px): touching (a neck of a few px) they are two
    parts; overlapping by half their radius (a neck wider than half their width, a part
    shaped so), one."""
    touching = np.zeros((200, 300), np.uint8)
    cv2.circle(touching, (100, 100), 40, 1, -1)
    cv2.circle(touching, (179, 100), 40, 1, -1)
    assert _touching(touching, 100) is not None
    overlapping = np.zeros((200, 300), np.uint8)
    cv2.circle(overlapping, (100, 100), 40, 1, -1)
    cv2.circle(overlapping, (160, 100), 40, 1, -1)
    assert _touching(overlapping, 100) is None


def _square_touching_disc(chip: tuple[int, int] = (0, 0), tab: int = 0) -> np.ndarray:
    """A 60 x 60 px square (x 60 to 119, y 70 to 129) touching a disc of radius 30 px
    on its right through a neck of 14 px; ``chip`` (depth, width px) bitten out of the
    square's top edge, ``tab`` px of a 10 px wide tab sticking out of its left side."""
    mask = np.zeros((240, 260), np.uint8)
    mask[70:130, 60:120] = 1
    depth, width = chip
    mask[70 : 70 + depth, 80 : 80 + width] = 0
    mask[95:105, 60 - tab : 60] = 1
    cv2.circle(mask, (149, 100), 30, 1, -1)
    return mask


def test_a_chipped_grain_is_still_convex() -> None:
    """A piece of solidity 0.94 (a square with a 14 x 15 px chip) is convex
    (``MIN_SOLIDITY`` 0.9): touching a disc, the two are refused as touching."""
    assert _touching(_square_touching_disc(chip=(14, 15)), 100) is not None


def test_a_piece_with_a_tab_is_not_a_grain() -> None:
    """A square with a 40 px tab (solidity about 0.8, a bracket's shape) touching a disc
    is no pair of convex pieces: not refused as touching (with a 10 px tab, solidity
    above 0.9, it is)."""
    assert _touching(_square_touching_disc(tab=10), 100) is not None
    assert _touching(_square_touching_disc(tab=40), 100) is None


def test_triangles_tip_to_tip_are_touching() -> None:
    """Two triangles meeting tip to tip through a neck of 4 px (a bow tie): the outline's
    convex hull has only 4 corners, enough to look for the neck."""
    mask = np.zeros((140, 160), np.uint8)
    cv2.fillPoly(mask, [np.array([[20, 20], [20, 120], [83, 70]])], 1)
    cv2.fillPoly(mask, [np.array([[140, 20], [140, 120], [77, 70]])], 1)
    outline = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0][0]
    assert len(cv2.convexHull(outline, returnPoints=False)) == 4
    assert _touching(mask, 100) is not None


def test_a_piece_of_exactly_min_piece_px_counts() -> None:
    """Two touching discs cut along the chord between the outline's two deepest
    concavities (2 px wide, pieces 4-connected, as documented): with ``min_piece`` the
    smaller piece's area they touch, with one px more they do not."""
    mask = np.zeros((200, 300), np.uint8)
    cv2.circle(mask, (100, 100), 40, 1, -1)
    cv2.circle(mask, (173, 100), 34, 1, -1)
    outline = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0][0]
    defects = cv2.convexityDefects(outline, cv2.convexHull(outline, returnPoints=False))
    deepest = defects.reshape(-1, 4)[np.argsort(-defects.reshape(-1, 4)[:, 3])[:2]]
    a, b = (tuple(int(v) for v in outline[k, 0]) for k in deepest[:, 2])
    cut = mask.copy()
    cv2.line(cut, a, b, 0, 2)
    _, labels = cv2.connectedComponents(cut, connectivity=4)
    smaller = int(np.sort(np.bincount(labels.ravel())[1:])[-2])
    assert smaller > 100
    assert _touching(mask, smaller) is not None
    assert _touching(mask, smaller + 1) is None
