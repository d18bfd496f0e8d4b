"""The scene (``dualgrasp._scene._find``) on its own: a work area's and a mask's checks by
their messages, and the touching-parts check's window, on pictures drawn exactly."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import DualGraspError, InvalidParameterError
from dualgrasp._scene import find_parts, work_area
from dualgrasp._scene._split import TOUCHING, _partition, _pieces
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
    """The area of the upper disc's piece of the dark region of ``img`` as the watershed
    of :mod:`._split` shares it out (its pieces and partition), computed on the region
    with a margin of 4 px on every side: what the check sees when its window holds the
    whole region."""
    mask = np.pad((img < 128).astype(np.uint8), 4)
    dist = np.asarray(cv2.distanceTransform(mask, cv2.DIST_L2, 5), np.float32)
    found = _pieces(dist)
    assert found is not None and len(found.cores) == 2
    owner = _partition(mask, found.cores, found.levels)
    upper = 1 + int(np.argmin([y for y, _ in found.peaks]))
    return int(np.count_nonzero(owner == upper))


def _two_discs(top: int) -> np.ndarray:
    """Two touching discs, dark (40) on light (200): radius 34 px centred at row ``top``,
    radius 40 px 73 px below it (they overlap by a px: a neck of about 24 px)."""
    img = np.full((240, 200), 200, np.uint8)
    cv2.circle(img, (100, top), 34, 40, -1)
    cv2.circle(img, (100, top + 73), 40, 40, -1)
    return img


@pytest.mark.parametrize("top", [60, 36])
def test_touching_parts_are_checked_on_the_whole_region(top: int) -> None:
    """Two touching discs (the upper one 26 px from the picture's top edge, or 2 px: its
    top row at row 2, the check's window then reaching row 1, not the frame), with
    ``min_area`` the upper piece's area: refused as touching, which needs the whole region
    in the window the check looks at, with background around it (the upper piece 1 px
    smaller would be below ``min_area``; a window cut or without its margin changes the
    distance transform and the pieces)."""
    img = _two_discs(top)
    upper = _upper_piece(img)
    (part,) = find_parts(img, min_area=upper).parts
    assert part.not_a_part is not None and part.not_a_part.startswith(TOUCHING)
    (part,) = find_parts(img, min_area=upper + 1).parts
    assert part.not_a_part is None


@pytest.mark.parametrize("turned", [False, True])
def test_a_disc_cut_by_the_pictures_top_edge_is_no_touching_part(turned: bool) -> None:
    """The same two discs with the upper one centred at row 24, cut by the picture's top
    edge: its piece's outline there is the frame's (the window's top edge is the frame),
    so it is no part and the pair refuses nothing, for a ``min_area`` well below its
    area, while the same discs 2 px clear of the edge are refused at that ``min_area``.
    ``turned``: the picture transposed, the disc cut by the left edge."""

    def picture(top: int) -> np.ndarray:
        img = _two_discs(top)
        return np.ascontiguousarray(img.T) if turned else img

    (part,) = find_parts(picture(24), min_area=2000).parts
    assert part.not_a_part is None
    (part,) = find_parts(picture(36), min_area=2000).parts
    assert part.not_a_part is not None and part.not_a_part.startswith(TOUCHING)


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


def _two_squares() -> np.ndarray:
    """Two dark squares (60 px, grey 40 on 200) one above the other, joined by a neck 20
    px wide and 20 long that runs along their left sides, 2 px from the picture's left
    edge: the neck's outline on that side is the squares' left edge."""
    img = np.full((180, 160), 200, np.uint8)
    img[10:70, 2:62] = 40
    img[70:90, 2:22] = 40
    img[90:150, 2:62] = 40
    return img


@pytest.mark.parametrize("side", ["left", "top", "right", "bottom"])
def test_the_touching_check_sees_the_background_beside_a_neck_on_the_windows_edge(
    side: str,
) -> None:
    """The two squares joined by a neck along one side of their bounding box, 2 px from
    the picture's edge on that side (turned and mirrored for each side): refused as
    touching parts. The check's window must hold a px of background beyond the region on
    every side: without it the distance transform (which takes what lies beyond its
    picture as far) sees no edge beside the neck, finds it as thick as the squares'
    half-width, and the two squares one piece."""
    img = _two_squares()
    turned = {"left": img, "top": img.T, "right": img[:, ::-1], "bottom": img.T[::-1]}[side]
    (part,) = find_parts(np.ascontiguousarray(turned), min_area=500).parts
    assert part.not_a_part is not None and part.not_a_part.startswith(TOUCHING)


def test_a_mark_on_a_plate_cut_by_the_work_areas_bottom_edge_is_a_part() -> None:
    """The dark bar on the plate of the test above, in a work area whose bottom edge
    cuts the plate (a work area wider than tall): the bar's carrier reaches the work
    area's edge, so it is of the border, the background (a belt, a second board of the
    table), and the bar is a part; the same bar in a work area holding the whole plate is
    no part."""
    img = np.full((240, 320), 200.0)
    img[60:160, 20:110] = 150.0  # the plate
    img[80:140, 40:70] = 40.0  # the bar
    grey = cv2.imdecode(np.frombuffer(camera_png(img, 0), np.uint8), cv2.IMREAD_GRAYSCALE)
    (bar,) = find_parts(grey, roi=(16, 10, 280, 140)).parts
    assert bar.bbox[1] + bar.bbox[3] < 140 + 10 and bar.not_a_part is None
    (bar,) = find_parts(grey, roi=(16, 10, 280, 220)).parts
    assert bar.not_a_part is not None and "surrounds it" in bar.not_a_part


def test_the_belts_other_polarity_is_read_from_one_and_the_same_pixel() -> None:
    """A dark part (grey 40) on a bright belt (200) between dark rails (35) along the top
    and bottom edges: the border's class, dark, is the rails, the bright belt spans the
    picture with the part as its hole, and the other polarity, dark, is taken: the rails
    (cut) and the part. A bright speck (4 x 4 px, below ``min_area``) in the picture's
    last corner, on the lower rail, changes nothing: the polarity the segmentation took
    is read from its first pixel, in ``objects`` and in the picture alike."""
    img = np.full((240, 320), 200, np.uint8)
    img[:60] = 35
    img[180:] = 35
    img[95:145, 120:200] = 40
    speck = img.copy()
    speck[-4:, -4:] = 200
    for picture in (img, speck):
        scene = find_parts(picture)
        assert scene.roi == (0, 0, 320, 240)
        boxes = sorted(p.bbox for p in scene.parts)
        assert boxes == [(0, 0, 320, 60), (0, 180, 320, 60), (120, 95, 80, 50)]
        (part,) = [p for p in scene.parts if not p.cut_edges]
        assert part.not_a_part is None


def test_a_fragment_names_what_it_continues_into_in_the_pictures_coordinates() -> None:
    """The fragments' scene (tests/test_scene_fragments.py: three dark marks on a plate,
    a fourth across the plate's lower edge 6 px below the right one) in a work area at
    20, 30: the fourth is a fragment, and its text gives the right mark's box in the
    whole picture's pixels (at 380, 180), not the work area's."""
    from tests.test_scene_fragments import _picture

    grey = cv2.imdecode(np.frombuffer(_picture(True, 0), np.uint8), cv2.IMREAD_GRAYSCALE)
    scene = find_parts(grey, roi=(20, 30, 600, 440))
    (mark,) = [p for p in scene.parts if p.bbox[1] > 300]
    assert mark.not_a_part is not None and "continues" in mark.not_a_part
    x, y = (int(v) for v in mark.not_a_part.split("its box at ")[1].split(")")[0].split(", "))
    assert abs(x - 380) <= 2 and abs(y - 180) <= 2


def test_a_mark_on_a_plate_held_all_round_by_a_frame_is_a_part() -> None:
    """A dark bar (grey 40) on a plate (150) that a dark frame (40, 20 px wide) holds all
    round, on a table (200): the bar's surround is the plate, off the background, but the
    plate's whole outline runs along the frame, a region: no pixel of it has both sides in
    view, so the plate shows no edge (no step at all) and the bar is not refused for lying
    on it; the frame and the bar are the parts."""
    img = np.full((240, 320), 200.0)
    img[40:200, 60:260] = 40.0  # the frame
    img[60:180, 80:240] = 150.0  # the plate inside it
    img[90:150, 130:160] = 40.0  # the bar
    grey = cv2.imdecode(np.frombuffer(camera_png(img, 0), np.uint8), cv2.IMREAD_GRAYSCALE)
    scene = find_parts(grey)
    assert sorted(p.bbox for p in scene.parts) == [(60, 40, 200, 160), (130, 90, 30, 60)]
    assert all(p.not_a_part is None for p in scene.parts)


def test_the_polarity_is_read_right_when_the_first_pixel_is_at_the_threshold() -> None:
    """The surround tests' scene inverted (a dark table, grey 55; a plate, 105; three
    bright bars, 215) thresholded at 160 as given, with the picture's first pixel at
    exactly 160: that pixel is of the dark class (the bright class is above the
    threshold), so the polarity read from it is bright parts, the background model is
    the dark table's, and the bars, which lie on the plate, are no part."""
    img = np.full((480, 640), 55.0)
    img[120:360, 140:500] = 105.0  # the plate
    for x in (180, 280, 380):
        img[180:300, x : x + 60] = 215.0  # the bars
    grey = cv2.imdecode(np.frombuffer(camera_png(img, 0), np.uint8), cv2.IMREAD_GRAYSCALE)
    grey[0, 0] = 160
    scene = find_parts(grey, threshold=160)
    assert len(scene.parts) == 3
    assert all(p.not_a_part is not None and "surrounds it" in p.not_a_part for p in scene.parts)
