"""Printed fiducial markers (ArUco, AprilTag) on the sheet are print, not parts: a region
that is a decoded marker's print, or lies within one, is listed as no part and never
planned; a part beside it is planned, and a square plate with bores that reads no code
stays a part."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_image
from dualgrasp._scene import find_parts
from dualgrasp._scene._fiducials import FIDUCIAL, _is_quad
from tests.scenes import camera_png

#: The sheet's and the print's grey levels (a white sheet, black toner, a dark part).
SHEET, INK, PART = 215.0, 35.0, 60.0
#: A marker's side (px), its cells about 19 to 25 px: as the markers of a cell's camera.
SIDE = 150


def _marker(name: str, marker_id: int) -> np.ndarray:
    """The marker ``marker_id`` of dictionary ``name`` drawn ``SIDE`` px wide in grey
    levels ``INK`` and ``SHEET`` (a one-cell black border, as printed)."""
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    bits = cv2.aruco.generateImageMarker(d, marker_id, SIDE, borderBits=1)
    return np.where(bits > 127, SHEET, INK)


def _sheet(*, mirrored: bool = False, plate: bool = False) -> np.ndarray:
    """A 900 x 600 white sheet holding an ArUco 4 x 4 marker (id 7) at the upper left,
    an AprilTag 36h11 (id 3) at the lower right and a dark L-shaped part between them;
    with ``plate`` a 150 px square dark plate with four round bores (no code) at the
    upper right. ``mirrored``: the picture as a webcam gives it, flipped left to right."""
    img = np.full((600, 900), SHEET)
    img[60 : 60 + SIDE, 60 : 60 + SIDE] = _marker("DICT_4X4_50", 7)
    img[390 : 390 + SIDE, 690 : 690 + SIDE] = _marker("DICT_APRILTAG_36h11", 3)
    # The L: a 220 x 60 bar and a 60 x 160 arm.
    img[360:420, 300:520] = PART
    img[260:420, 300:360] = PART
    if plate:
        img[60 : 60 + SIDE, 690 : 690 + SIDE] = PART
        yy, xx = np.mgrid[0:600, 0:900]
        for cx, cy in ((730, 100), (800, 100), (730, 170), (800, 170)):
            img[(xx - cx) ** 2 + (yy - cy) ** 2 <= 14**2] = SHEET
    return img[:, ::-1].copy() if mirrored else img


def _inside(bbox: tuple[int, int, int, int], x: int, y: int, side: int, width: int) -> bool:
    """Whether ``bbox`` lies within the square at ``x, y`` of ``side`` px (a picture
    ``width`` px wide, mirrored when ``x`` is negative: then from the right edge)."""
    if x < 0:
        x = width + x - side
    bx, by, bw, bh = bbox
    return x - 2 <= bx and y - 2 <= by and bx + bw <= x + side + 2 and by + bh <= y + side + 2


@pytest.mark.parametrize(("mirrored", "seed"), [(False, 0), (True, 1)])
def test_markers_are_print_and_the_part_beside_them_is_grasped(mirrored: bool, seed: int) -> None:
    """Both markers' regions (their border and any cell apart from it) are no part,
    decoded (named in the text, mirrored or not); the L is the one part and is grasped."""
    data = camera_png(_sheet(mirrored=mirrored), seed)
    r = plan_grasp_from_image(data, GraspParams(objects="all"))
    sign = -1 if mirrored else 1
    boxes = ((60 if sign > 0 else -60, 60), (690 if sign > 0 else -690, 390))
    print_regions = [
        p for p in r.objects if any(_inside(p.bbox, x, y, SIDE, 900) for x, y in boxes)
    ]
    assert len(print_regions) >= 2
    for p in print_regions:
        assert p.not_a_part is not None and FIDUCIAL in p.not_a_part
        assert ("mirrored" in p.not_a_part) == mirrored
    texts = " ".join(p.not_a_part or "" for p in print_regions)
    assert "4X4_50 id 7" in texts and "APRILTAG_36h11 id 3" in texts
    parts = [p for p in r.objects if p.not_a_part is None]
    assert len(parts) == 1
    (grasp,) = [g for p, g in zip(r.objects, r.object_results, strict=True) if p is parts[0]]
    assert grasp.found
    w, h = parts[0].bbox[2:]
    assert abs(w - 220) <= 3 and abs(h - 160) <= 3
    assert {g.reason_code for g in r.object_results if not g.found} == {"not_a_part"}


def test_a_square_plate_with_bores_is_no_marker() -> None:
    """A dark square with four white bores is the shape the detector is run on (a convex
    quadrilateral with holes) but reads no code: it stays a part beside the markers."""
    img = cv2.imdecode(np.frombuffer(camera_png(_sheet(plate=True), 2), np.uint8), 0)
    scene = find_parts(img)
    (plate,) = [p for p in scene.parts if _inside(p.bbox, 690, 60, SIDE, 900)]
    assert plate.not_a_part is None
    assert sum(p.not_a_part is None for p in scene.parts) == 2
    assert sum(FIDUCIAL in (p.not_a_part or "") for p in scene.parts) >= 2


def test_a_given_mask_is_taken_as_it_is() -> None:
    """With a mask the caller's segmentation says what the parts are: a marker's print
    in it is a part (nothing is decoded)."""
    img = _sheet()
    mask = np.where(img < (SHEET + INK) / 2, 255, 0).astype(np.uint8)
    scene = find_parts(img.astype(np.uint8), mask=mask)
    assert not any(FIDUCIAL in (p.not_a_part or "") for p in scene.parts)
    assert any(_inside(p.bbox, 60, 60, SIDE, 900) for p in scene.parts)


def test_in_a_work_area_the_marker_is_named_in_whole_picture_coordinates() -> None:
    """With a ``roi`` the marker is still refused, its corners given in the whole
    picture's pixels (the ArUco marker's box at 60, 60), and a 16-bit picture reads as
    its 8-bit one."""
    img = cv2.imdecode(np.frombuffer(camera_png(_sheet(), 3), np.uint8), 0)
    for picture in (img, img.astype(np.uint16) * 257):
        scene = find_parts(picture, roi=(20, 30, 860, 560))
        texts = [p.not_a_part for p in scene.parts if "4X4_50 id 7" in (p.not_a_part or "")]
        assert texts
        x, y = (int(v) for v in texts[0].split("corners from ")[1].split(")")[0].split(", "))
        assert abs(x - 60) <= 2 and abs(y - 60) <= 2


def _clean_marker_sheet(shape: tuple[int, int], at: tuple[int, int]) -> np.ndarray:
    """A sheet of ``shape`` px holding the ArUco 4 x 4 marker (id 7) with its upper left
    corner at ``at`` (row, column), drawn exactly (no camera): its cells 25 px."""
    img = np.full(shape, SHEET)
    y, x = at
    img[y : y + SIDE, x : x + SIDE] = _marker("DICT_4X4_50", 7)
    return img


@pytest.mark.parametrize(("left", "within"), [(218, True), (219, False)])
def test_a_speck_is_the_markers_print_within_half_a_cell_of_its_edge(
    left: int, within: bool
) -> None:
    """A dark speck (4 px wide, 5 tall) beside the marker's right edge, in its white quiet
    zone. The detector puts the marker's corners on its border's outermost pixels (columns
    60 and 209: a side of 149 px, a cell of 24.8 px, half a cell 12.4 px): the speck's
    farthest column 12 px beyond column 209 lies within half a cell and it is refused with
    the marker; 13 px beyond, it is a part. (A cell measured on the marker's diagonals, a
    wider tolerance, gives the other answer.)"""
    img = _clean_marker_sheet((300, 300), (60, 60))
    img[120:125, left : left + 4] = PART
    scene = find_parts(img.astype(np.uint8), min_area=10)
    (speck,) = [p for p in scene.parts if p.bbox[0] == left]
    assert (speck.not_a_part is not None and FIDUCIAL in speck.not_a_part) == within
    assert any(FIDUCIAL in (p.not_a_part or "") for p in scene.parts if p.area > 10000)


def _turned_marker() -> tuple[np.ndarray, np.ndarray]:
    """The clean marker sheet (400 x 400 px, the marker at 125, 125) turned by 30 degrees
    about its centre, and the turn (a 2 x 3 affine matrix)."""
    canvas = _clean_marker_sheet((400, 400), (125, 125))
    turn = cv2.getRotationMatrix2D((199.5, 199.5), 30, 1.0)
    img = cv2.warpAffine(canvas, turn, (400, 400), flags=cv2.INTER_LINEAR, borderValue=SHEET)
    return img, turn


def test_a_speck_in_the_corner_of_a_turned_markers_box_is_not_within_it() -> None:
    """The marker turned by 30 degrees: a dark speck (6 x 6 px) 3 px inside the corner of
    the marker's bounding box lies within the box but far (30 px and more) outside the
    marker's quadrilateral: a part, while the marker is refused (the outline is tested
    against the quadrilateral, not only the box)."""
    img, turn = _turned_marker()
    square = np.array([[[124.5, 124.5], [274.5, 124.5], [274.5, 274.5], [124.5, 274.5]]])
    x0, y0 = (int(v) for v in np.ceil(cv2.transform(square, turn)[0].min(axis=0)))
    img[y0 + 3 : y0 + 9, x0 + 3 : x0 + 9] = PART
    scene = find_parts(np.clip(np.rint(img), 0, 255).astype(np.uint8), min_area=10)
    (speck,) = [p for p in scene.parts if p.bbox == (x0 + 3, y0 + 3, 6, 6)]
    assert speck.not_a_part is None
    (marker,) = [p for p in scene.parts if p.area > 10000]
    assert marker.not_a_part is not None and FIDUCIAL in marker.not_a_part


def test_a_bar_beside_a_turned_markers_edge_reaching_beyond_half_a_cell_is_a_part() -> None:
    """The turned marker (its corners found at 98, 172; 227, 98; 301, 227; 172, 301, a
    cell of 24.8 px): a dark bar (8 x 13 px) in its quiet zone beside the edge from the
    top corner to the right one, upright while the edge slants. Its upper left and lower
    right corners lie 9 px out of the marker, its lower left 3 px, but its upper right
    15 px: beyond half a cell (12.4 px), so it is a part (every point of its outline is
    tested, not some of them), and the marker is refused."""
    img, _ = _turned_marker()
    img[102:115, 240:248] = PART
    scene = find_parts(np.clip(np.rint(img), 0, 255).astype(np.uint8), min_area=10)
    (bar,) = [p for p in scene.parts if p.bbox == (240, 102, 8, 13)]
    assert bar.not_a_part is None
    (marker,) = [p for p in scene.parts if p.area > 10000]
    assert marker.not_a_part is not None and FIDUCIAL in marker.not_a_part


def test_a_plate_with_bores_a_px_from_the_pictures_corner_is_a_part() -> None:
    """The square plate with four bores (a convex quadrilateral with holes: the detector
    is run around it) 1 px from the picture's top and left edges, not on them: its
    outline's window is taken with a margin of one px (row and column 0), and it stays a
    part."""
    img = np.full((300, 300), SHEET)
    img[1:151, 1:151] = PART
    yy, xx = np.mgrid[0:300, 0:300]
    for cx, cy in ((41, 41), (111, 41), (41, 111), (111, 111)):
        img[(xx - cx) ** 2 + (yy - cy) ** 2 <= 14**2] = SHEET
    (plate,) = find_parts(img.astype(np.uint8)).parts
    assert plate.bbox == (1, 1, 150, 150)
    assert plate.not_a_part is None


@pytest.mark.parametrize("side", ["left", "top", "right", "bottom"])
@pytest.mark.parametrize(("beyond", "within"), [(12, True), (13, False)])
def test_a_speck_exactly_half_a_cell_from_the_marker_is_its_print(
    side: str, beyond: int, within: bool
) -> None:
    """The marker drawn 145 px wide at 60, 60: the detector's corners at columns and rows
    60 and 204 (a side of 144 px, a cell of 24 px, half a cell exactly 12 px). A speck (4
    by 5 px) beside each side, its farthest pixel exactly 12 px beyond the marker's
    outline, lies within the tolerance (``>=``, and its box not beyond the grown box) and
    is refused with the marker; 13 px beyond, it is a part."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    bits = cv2.aruco.generateImageMarker(d, 7, 145, borderBits=1)
    img = np.full((300, 300), SHEET)
    img[60:205, 60:205] = np.where(bits > 127, SHEET, INK)
    near, far = 60 - beyond, 204 + beyond  # the speck's outermost row or column
    across = {"left": (near, near + 4), "top": (near, near + 4)}
    across |= {"right": (far - 3, far + 1), "bottom": (far - 3, far + 1)}
    a, b = across[side]
    if side in ("left", "right"):
        img[120:125, a:b] = PART
    else:
        img[a:b, 120:125] = PART
    scene = find_parts(img.astype(np.uint8), min_area=10)
    (speck,) = [p for p in scene.parts if p.area == 20]
    assert (speck.not_a_part is not None and FIDUCIAL in speck.not_a_part) == within


@pytest.mark.parametrize("mirrored", [False, True])
def test_a_large_markers_shrunk_window_maps_back_to_the_picture(mirrored: bool) -> None:
    """An ArUco 4 x 4 marker drawn 420 px wide (cells of 70 px) at 200, 40 on a 1000 x
    700 sheet: its window (the box and a quarter of its side around it, clipped by the
    picture's top edge: 638 x 569 px, not square) is shrunk to 256 px across for the
    detector, each side by the same factor. The corners found there map back to the
    marker's own corner in the picture (never outside the print, at most 2 px inside),
    mirrored or not, and the half-cell tolerance is a picture's half cell (35 px): a
    speck whose farthest column lies 30 px beyond the marker's edge is its print."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    bits = cv2.aruco.generateImageMarker(d, 7, 420, borderBits=1)
    img = np.full((700, 1000), SHEET)
    img[40:460, 200:620] = np.where(bits > 127, SHEET, INK)
    img[200:210, 644:650] = PART  # its column 649 is 30 px beyond the marker's 619
    if mirrored:
        img = img[:, ::-1]
    scene = find_parts(np.ascontiguousarray(img).astype(np.uint8), min_area=20)
    (marker,) = [p for p in scene.parts if p.area > 10000]
    assert marker.not_a_part is not None
    read = "4X4_50 id 7, mirrored;" if mirrored else "4X4_50 id 7;"
    assert read in marker.not_a_part
    corner = marker.not_a_part.split("corners from ")[1].split(")")[0]
    x, y = (int(v) for v in corner.split(", "))
    left = 1000 - 620 if mirrored else 200
    assert left <= x <= left + 2 and 40 <= y <= 42
    (speck,) = [p for p in scene.parts if p.area == 60]
    assert speck.not_a_part is not None and FIDUCIAL in speck.not_a_part


def _plate_mask(*, bores: bool = True, cut: int = 0, notch: bool = False) -> np.ndarray:
    """A 150 px square plate as :func:`_is_quad` takes a region (1 on it, a margin of a
    px around): with a round bore (radius 14 px), its upper right corner cut off by a
    45 degree chord whose legs are ``cut`` px, or with a notch 60 px wide and 100 deep
    cut into its top side (its hull still the square)."""
    m = np.zeros((152, 152), np.uint8)
    m[1:151, 1:151] = 1
    yy, xx = np.mgrid[0:152, 0:152]
    m[(150 - xx) + (yy - 1) < cut] = 0
    if notch:
        m[1:101, 60:120] = 0
    if bores:
        m[(xx - 40) ** 2 + (yy - 120) ** 2 <= 14**2] = 0
    return m


def test_the_detector_is_run_only_around_convex_quadrilaterals_with_holes() -> None:
    """The regions a marker is looked for around: a square plate with a bore (a marker's
    border and its white cells: one hole is enough); not one without holes (no marker's
    print has none), nor one whose hull is the square but whose outline is not convex (a
    notch of 60 x 100 px in its top side: a solidity of 0.73, below 0.9), nor a pentagon:
    the square with a corner cut off by a chord of legs 46 px lies more than 5 % of its
    perimeter off the quadrilateral, while a cut of 32 px (a corner rounded, a blur)
    stays within it."""
    assert _is_quad(_plate_mask())
    assert not _is_quad(_plate_mask(bores=False))
    assert not _is_quad(_plate_mask(notch=True))
    assert _is_quad(_plate_mask(cut=32))
    assert not _is_quad(_plate_mask(cut=46))


def test_a_plate_exactly_nine_tenths_of_its_hull_is_convex_enough() -> None:
    """``MIN_SOLIDITY`` is a least share, the bound itself within: a plate of 101 x 101 px
    (its outline through the pixel centres 100 x 100 px: its hull's area 10,000 px^2)
    with a bore and a notch 76 px wide and 13 deep in its top side (1,000 px^2 of the
    outline's area: 9,000 px^2 left, exactly 0.9 of the hull's) is a convex
    quadrilateral with a hole."""
    m = np.zeros((103, 103), np.uint8)
    m[1:102, 1:102] = 1
    m[1:14, 6:82] = 0
    yy, xx = np.mgrid[0:103, 0:103]
    m[(xx - 50) ** 2 + (yy - 92) ** 2 <= 6**2] = 0
    assert _is_quad(m)


def test_a_marker_3_px_from_the_pictures_corner_is_decoded() -> None:
    """The ArUco 4 x 4 marker drawn 3 px from the picture's top and left edges (the
    detector finds no marker nearer than 3 px to its picture's edge): its window starts
    at the picture's own row and column 0, nothing of the picture cut off, and the
    marker is decoded and refused."""
    img = _clean_marker_sheet((300, 300), (3, 3))
    (marker,) = find_parts(img.astype(np.uint8)).parts
    assert marker.bbox == (3, 3, SIDE, SIDE)
    assert marker.not_a_part is not None and "4X4_50 id 7" in marker.not_a_part


def test_the_detector_is_run_around_a_plate_whose_bore_is_a_px_from_its_edge(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Four dark plates (60 px square), each with a bore (radius 10 px) whose wall is 1 px
    thick at the plate's top, bottom, left or right edge: each is a convex quadrilateral
    with a hole only with that row or column of it, and a marker is looked for around
    each (the region is taken whole, with its margin), none found: four windows, four
    parts."""
    from dualgrasp._scene import _fiducials

    windows: list[tuple[int, ...]] = []
    markers = _fiducials._markers

    def counted(window: np.ndarray) -> list[tuple[np.ndarray, float, str]]:
        windows.append(window.shape)
        return markers(window)

    monkeypatch.setattr(_fiducials, "_markers", counted)
    img = np.full((300, 400), SHEET)
    yy, xx = np.mgrid[0:300, 0:400]
    for (x, y), (dx, dy) in zip(
        ((40, 40), (160, 40), (40, 180), (160, 180)),
        ((30, 11), (30, 48), (11, 30), (48, 30)),
        strict=True,
    ):
        img[y : y + 60, x : x + 60] = PART
        img[(xx - x - dx) ** 2 + (yy - y - dy) ** 2 <= 10**2] = SHEET
    scene = find_parts(img.astype(np.uint8))
    assert len(scene.parts) == 4 and all(p.not_a_part is None for p in scene.parts)
    assert len(windows) == 4


def test_a_cell_within_a_marker_found_is_not_looked_at_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The ArUco 5 x 5 marker id 3 (150 px) has a black cell apart from its border: it
    lies within the marker found around the border (which comes first, in raster order),
    so its own shape is not even checked (one region checked, the border), and it is
    refused with the marker."""
    from dualgrasp._scene import _fiducials

    checked: list[tuple[int, ...]] = []
    is_quad = _fiducials._is_quad

    def counted(mask: np.ndarray) -> bool:
        checked.append(mask.shape)
        return is_quad(mask)

    monkeypatch.setattr(_fiducials, "_is_quad", counted)
    img = np.full((300, 300), SHEET)
    img[60:210, 60:210] = _marker("DICT_5X5_250", 3)
    scene = find_parts(img.astype(np.uint8), min_area=10)
    assert len(scene.parts) == 2
    assert all(FIDUCIAL in (p.not_a_part or "") for p in scene.parts)
    assert checked == [(152, 152)]


def test_a_faint_marker_in_a_16_bit_picture_reads_as_in_its_8_bit_one() -> None:
    """A marker printed faint and light (grey 235 on a 250 sheet: 15 grey levels): the
    16-bit picture (each level times 257) gives the detector the 8-bit picture's window
    level for level, so it is decoded in both, with the same text; a window scaled a
    tenth off (brighter: the sheet and the ink both clipped at white; darker: 13 levels
    of contrast) is not decoded."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    bits = cv2.aruco.generateImageMarker(d, 7, SIDE, borderBits=1)
    img = np.full((300, 300), 250, np.uint8)
    img[60 : 60 + SIDE, 60 : 60 + SIDE] = np.where(bits > 127, 250, 235)
    texts = []
    for picture in (img, img.astype(np.uint16) * 257):
        (marker,) = find_parts(picture).parts
        assert marker.not_a_part is not None and "4X4_50 id 7" in marker.not_a_part
        texts.append(marker.not_a_part)
    assert texts[0] == texts[1]


@pytest.mark.parametrize(("sheet", "ink"), [(255, 241), (14, 0)])
def test_a_marker_at_the_ends_of_the_grey_scale_keeps_its_contrast(sheet: int, ink: int) -> None:
    """The detector reads a marker of 14 grey levels of contrast and not one of 13
    (checked: ink 242 on 255, or 0 on 13, is not decoded). Printed at 14 levels at an end
    of the scale (ink 241 on a white 255 sheet, or ink 0 on a 14 sheet), the marker is
    decoded: the window is passed to the detector level for level, its white and black
    not clipped a level in."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    bits = cv2.aruco.generateImageMarker(d, 7, SIDE, borderBits=1)
    img = np.full((300, 300), sheet, np.uint8)
    img[60 : 60 + SIDE, 60 : 60 + SIDE] = np.where(bits > 127, sheet, ink)
    (marker,) = find_parts(img).parts
    assert marker.not_a_part is not None and "4X4_50 id 7" in marker.not_a_part
