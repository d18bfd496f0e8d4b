"""Printed fiducial markers: a region that is an ArUco or AprilTag marker's print, or lies
within one, is no part (:func:`_refuse_fiducials`).

Robot cells carry printed fiducials (ArUco and AprilTag markers on the sheet or the
tray, for the camera's pose and scale). A threshold of the grey picture cannot tell a
print from a flat part of the same shade: a marker's black border and cells are a dark
square region on the sheet, with the white cells as its holes, exactly what a square
plate with bores would be. What tells them apart is the code: a marker's cells read a
word of a known dictionary (S. Garrido-Jurado, R. Munoz-Salinas, F. J. Madrid-Cuevas and
M. J. Marin-Jimenez, "Automatic generation and detection of highly reliable fiducial
markers under occlusion", *Pattern Recognition* 47(6), 2014; E. Olson, "AprilTag: a
robust and flexible visual fiducial system", ICRA 2011), which OpenCV's
``cv2.aruco.ArucoDetector`` decodes.

The detector is run only where a marker can be: on a window around each region whose
outer outline is a convex quadrilateral with holes (a marker's black border is a closed
ring of cells; its white cells are holes), each window shrunk to at most
``WINDOW_PX`` px: the cost is bounded by the number of such regions, and nothing at all
on a picture without one (the 600 px part of ``scripts/ab_speed.py``).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from ._regions import _cut_edges

#: The marker dictionaries looked for: the common ArUco families of 4 x 4, 5 x 5 and
#: 6 x 6 bits and AprilTag's 36h11 (the ROS and most robotics default). A larger
#: dictionary reads more of the random patterns a part could show as a code: a square
#: of 4 x 4 random bits decodes in one of the 50 words of ``DICT_4X4_50`` (each in four
#: rotations, and mirrored) with probability 50 * 4 * 2 / 2^16 = 0.6 %; in ``4X4_1000``
#: 12 %. The 5 x 5 and 6 x 6 families and 36h11 have more bits per word and larger
#: distances between words: below 0.1 % at 250 words and more. On the 245 pictures of
#: the shared corpora ``4X4_1000`` reads three false markers on two key photos,
#: ``4X4_50`` and the other three none (``docs/scenes.md``).
DICTIONARIES = ("DICT_4X4_50", "DICT_5X5_250", "DICT_6X6_250", "DICT_APRILTAG_36h11")
#: A window is shrunk (area interpolation) until its longer side is at most this
#: (px): a marker then spans about 170 px, 21 px a cell for the 8 x 8 cells (with the
#: border) of 36h11 and 6 x 6, more than the detector needs to read one (its default
#: adaptive-threshold windows reach 23 px), and each decoding costs a bounded time.
WINDOW_PX = 256
#: The window reaches this share of the region's longer side beyond its box: a marker's
#: quiet zone (the white margin it is printed with, at least a cell: 1/6 of the side
#: for 4 x 4 bits) and the detector's distance from the window's edge.
WINDOW_MARGIN = 0.25
#: A region's outline is a quadrilateral when its convex hull, simplified to within
#: this share of the hull's perimeter (Douglas-Peucker, ``cv2.approxPolyDP``), has four
#: corners: 5 % keeps a square's corners rounded by a blur of a few px, and not a
#: pentagon's.
QUAD_TOLERANCE = 0.05
#: ... and a convex one when its area (holes filled) is at least this share of its hull's
#: (a marker's outline: 0.97 and more; an L, a key, a jigsaw piece far below).
MIN_SOLIDITY = 0.9
#: A region is the marker's print when its outline lies within the marker's quadrilateral
#: grown by this share of a cell (px: the marker's side over its cells, border
#: included): the threshold's blurred edge and the detector's corners lie within half a
#: cell of the true outline, a part lying across the marker's edge reaches beyond it.
CELL_TOLERANCE = 0.5
#: What the refused region is called in its ``not_a_part``.
FIDUCIAL = "a printed fiducial marker"

_detector: cv2.aruco.ArucoDetector | None = None
_cells: tuple[int, ...] = ()


def _aruco() -> tuple[cv2.aruco.ArucoDetector, tuple[int, ...]]:
    """The one detector for :data:`DICTIONARIES` (made once per process) and each
    dictionary's cells along a side, its border included."""
    global _detector, _cells
    if _detector is None:
        dictionaries = [
            cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)) for name in DICTIONARIES
        ]
        detector = cv2.aruco.ArucoDetector(dictionaries[0], cv2.aruco.DetectorParameters())
        detector.setDictionaries(dictionaries)
        _cells = tuple(int(d.markerSize) + 2 for d in dictionaries)
        _detector = detector
    return _detector, _cells


def _is_quad(mask: NDArray[np.uint8]) -> bool:
    """Whether the region ``mask`` (1 on it, a margin of a pixel around) has one outer
    outline that is a convex quadrilateral (``QUAD_TOLERANCE``, ``MIN_SOLIDITY``) and at
    least one hole (a marker's white cells)."""
    contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    outer = [i for i in range(len(contours)) if hierarchy[0][i][3] < 0]
    if len(outer) != 1 or len(contours) < 2:
        return False
    contour = contours[outer[0]]
    hull = cv2.convexHull(contour)
    hull_area = float(cv2.contourArea(hull))
    if hull_area <= 0.0 or float(cv2.contourArea(contour)) < MIN_SOLIDITY * hull_area:
        return False
    corners = cv2.approxPolyDP(hull, QUAD_TOLERANCE * cv2.arcLength(hull, True), True)
    return len(corners) == 4


def _markers(window: NDArray[np.uint8]) -> list[tuple[NDArray[np.float64], float, str]]:
    """The markers decoded in ``window`` (grey, uint8), read as it is and mirrored (a
    webcam's picture is mirrored by default): each marker's four corners (px, in the
    window), its cell's size (px) and what was read (dictionary, id, mirrored)."""
    detector, cells = _aruco()
    found: list[tuple[NDArray[np.float64], float, str]] = []
    width = window.shape[1]
    for mirrored in (False, True):
        picture = cv2.flip(window, 1) if mirrored else window
        corners, ids, _, which = detector.detectMarkersMultiDict(picture)
        numbers = np.asarray(ids if ids is not None else (), np.int64).ravel()
        for quad, i, d in zip(corners, numbers, np.asarray(which).ravel(), strict=True):
            q = np.asarray(quad, np.float64).reshape(4, 2)
            if mirrored:
                q[:, 0] = width - 1 - q[:, 0]
            side = float(np.mean(np.linalg.norm(q - np.roll(q, 1, axis=0), axis=1)))
            name = DICTIONARIES[int(d)].removeprefix("DICT_")
            read = f"{name} id {int(i)}" + (", mirrored" if mirrored else "")
            found.append((q, side / cells[int(d)], read))
    return found


def _refuse_fiducials(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    kept: list[int],
    refused: dict[int, str],
    origin: tuple[int, int],
) -> None:
    """List as no part (in ``refused``) every region of ``kept`` whose outline lies within
    a printed fiducial marker decoded in ``picture`` (the work area as given, grey):
    the marker's print itself (its outline the marker's quadrilateral) and what lies
    inside it (a black cell that does not touch the border).

    Markers are looked for (:func:`_markers`) on a window around each region not yet
    refused whose outline is a convex quadrilateral with holes (:func:`_is_quad`), not
    cut by the work area's edge; a region lies within a marker when every point of its
    outer outline lies inside the marker's quadrilateral grown by ``CELL_TOLERANCE`` of
    a cell. ``origin`` is the work area's corner (px), for the text.
    """
    h, w = labels.shape
    quads: list[tuple[NDArray[np.float32], float, str]] = []
    top = 65535.0 if picture.dtype == np.uint16 else 255.0
    for k in kept:
        if k in refused:
            continue
        bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        if _cut_edges(stats, k, w, h):
            continue  # cut: no whole marker to decode
        if any(_inside(labels, stats, k, q, t) for q, t, _ in quads):
            continue  # within a marker already found: refused below
        mask = np.ascontiguousarray(
            (labels[by - 1 : by + bh + 1, bx - 1 : bx + bw + 1] == k).view(np.uint8)
        )
        if not _is_quad(mask):
            continue
        pad = int(WINDOW_MARGIN * max(bw, bh)) + 4
        x0, y0 = max(bx - pad, 0), max(by - pad, 0)
        x1, y1 = min(bx + bw + pad, w), min(by + bh + pad, h)
        window = np.asarray(picture[y0:y1, x0:x1], np.float64)
        if picture.dtype != np.uint8:
            window = window * (255.0 / top)
        grey: NDArray[np.uint8] = np.clip(np.rint(window), 0, 255).astype(np.uint8)
        scale = min(1.0, WINDOW_PX / max(grey.shape))
        if scale < 1.0:
            size = (max(1, round(grey.shape[1] * scale)), max(1, round(grey.shape[0] * scale)))
            grey = np.asarray(cv2.resize(grey, size, interpolation=cv2.INTER_AREA), np.uint8)
        for q, cell, read in _markers(grey):
            # Back to the work area's pixels (area interpolation maps pixel centres by
            # (u + 0.5) / scale - 0.5).
            corners = ((q + 0.5) / scale - 0.5 + (x0, y0)).astype(np.float32)
            quads.append((corners, CELL_TOLERANCE * cell / scale, read))
    if not quads:
        return
    for k in kept:
        if k in refused:
            continue
        for quad, t, read in quads:
            if _inside(labels, stats, k, quad, t):
                x, y = (int(v) for v in np.rint(quad.min(axis=0) + origin))
                refused[k] = (
                    f"it is {FIDUCIAL} or lies within one (decoded as {read}; its corners "
                    f"from {x}, {y}): print, not a part"
                )
                break


def _inside(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    quad: NDArray[np.float32],
    tolerance: float,
) -> bool:
    """Whether every point of region ``k``'s outer outline lies within ``tolerance`` px
    of the quadrilateral ``quad`` or inside it."""
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    lo = quad.min(axis=0) - tolerance
    hi = quad.max(axis=0) + tolerance
    if bx < lo[0] or by < lo[1] or bx + bw - 1 > hi[0] or by + bh - 1 > hi[1]:
        return False
    mask = np.ascontiguousarray((labels[by : by + bh, bx : bx + bw] == k).view(np.uint8))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    contour = quad.reshape(-1, 1, 2)
    return all(
        cv2.pointPolygonTest(contour, (float(p[0] + bx), float(p[1] + by)), True) >= -tolerance
        for c in contours
        for p in c.reshape(-1, 2)
    )
