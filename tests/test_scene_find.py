"""The scene (``dualgrasp._scene._find``) on its own: a work area's and a mask's checks by
their messages, and the touching-parts check's window, on pictures drawn exactly."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import DualGraspError, InvalidParameterError
from dualgrasp._scene import find_parts, work_area
from dualgrasp._scene._split import TOUCHING
from tests.scenes import camera_png


@pytest.mark.parametrize(
    ("roi", "says"),
    [
        ((0, 0, 0, 5), "w and h > 0"),
        ((0, 0, 5, 0), "w and h > 0"),
        ((0, 0, 1, 5), "too small"),
        ((0, 0, 5, 1), "too small"),
        ((0, 0, 2, 3), "too small"),
    ],
)
def test_a_work_area_is_refused_for_what_is_wrong_with_it(
    roi: tuple[int, int, int, int], says: str
) -> None:
    """Empty (a side of 0 px) and too small (a side of 1 or 2 px) are two refusals, each
    saying which."""
    with pytest.raises(InvalidParameterError, match=says):
        work_area(roi, (240, 320))


def test_a_mask_of_another_size_is_refused() -> None:
    """A two-dimensional mask of another size than the picture, or one of its size with
    three channels: ``DualGraspError`` naming both sizes."""
    img = np.full((60, 80), 200, np.uint8)
    for mask in (np.zeros((60, 79), np.uint8), np.zeros((60, 80, 3), np.uint8)):
        with pytest.raises(DualGraspError, match="but the image is 80 x 60 px"):
            find_parts(img, mask=mask)


def _upper_piece(img: np.ndarray) -> int:
    """The area of the smaller piece of the dark region of ``img`` cut along the chord
    between its outline's two deepest concavities (2 px wide, 4-connected pieces), as
    ``_touching`` cuts it."""
    mask = (img < 128).astype(np.uint8)
    outline = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0][0]
    defects = cv2.convexityDefects(outline, cv2.convexHull(outline, returnPoints=False))
    rows = defects.reshape(-1, 4)
    deepest = rows[np.argsort(-rows[:, 3])[:2]]
    a, b = (tuple(int(v) for v in outline[k, 0]) for k in deepest[:, 2])
    cut = mask.copy()
    cv2.line(cut, a, b, 0, 2)
    _, labels = cv2.connectedComponents(cut, connectivity=4)
    return int(np.sort(np.bincount(labels.ravel())[1:])[-2])


@pytest.mark.parametrize("top", [60, 24])
def test_touching_parts_are_checked_on_the_whole_region(top: int) -> None:
    """Two touching discs (radius 34 px above, 40 below, dark on light; the upper one
    fully in view, or cut by the picture's top edge), with ``min_area`` the upper
    piece's area after the cut: refused as touching, which needs the upper disc's top
    row in the window the check looks at (its piece 1 px smaller would be below
    ``min_area``)."""
    img = np.full((240, 200), 200, np.uint8)
    cv2.circle(img, (100, top), 34, 40, -1)
    cv2.circle(img, (100, top + 73), 40, 40, -1)
    upper = _upper_piece(img)
    (part,) = find_parts(img, min_area=upper).parts
    assert part.not_a_part is not None and part.not_a_part.startswith(TOUCHING)
    (part,) = find_parts(img, min_area=upper + 1).parts
    assert part.not_a_part is None


def test_a_mark_on_a_plate_near_the_work_areas_edge_is_no_part() -> None:
    """A dark bar (grey 40) on a plate (grey 150, in the table's class at Otsu's threshold)
    on a table (grey 200); in the work area the plate starts 4 px from its left edge and
    the bar 7 px, closer than the ring read around the bar reaches (8 px): the bar's
    carrier, the plate, is found all the same (the ring clipped to the work area), and
    the bar is no part."""
    img = np.full((240, 320), 200.0)
    img[60:160, 20:110] = 150.0  # the plate
    img[80:140, 24:54] = 40.0  # the bar
    grey = cv2.imdecode(np.frombuffer(camera_png(img, 0), np.uint8), cv2.IMREAD_GRAYSCALE)
    (bar,) = find_parts(grey, roi=(16, 10, 280, 220)).parts
    assert bar.bbox[0] - 16 < 8
    assert bar.not_a_part is not None and "surrounds it" in bar.not_a_part
