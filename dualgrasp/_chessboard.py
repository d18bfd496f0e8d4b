"""Calibrating a cell: the homography of a chessboard's plane from one picture of it.

Lay a printed chessboard where the parts lie (its plane is the parts' plane), take one
picture with the cell's camera, and this gives the homography that the planner's
``calibration`` takes (``docs/conventions.md``, "Frames and units").
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from ._calibration import Calibration
from ._errors import InvalidParameterError, NoChessboardError
from ._image import decode_image

__all__ = ["calibrate_chessboard", "parse_inner_corners"]

#: Half-size (px) of the search window of :func:`cv2.cornerSubPix`.
_SUBPIX_WINDOW = 5
#: The board is searched for in a copy of the picture whose longer side is at most this
#: (px): OpenCV's search grows with about the 4.5th power of the side on a picture of
#: anything else (noise: 0.2 s at 640 px, 1.3 s at 1000, 12 s at 1600 on one loaded
#: core), so a large picture without a board would run past any time limit. A board that
#: fills a third of the picture still has squares of 30 px there; its corners are then
#: refined in the full picture.
DETECT_SIDE = 1024


def parse_inner_corners(text: str) -> tuple[int, int]:
    """``"9x6"`` -> ``(9, 6)``: inner corners per row and per column, each 3 to 100."""
    parts = str(text).lower().replace("*", "x").split("x")
    try:
        if len(parts) != 2:
            raise ValueError
        cols, rows = int(parts[0]), int(parts[1])
    except ValueError:
        raise InvalidParameterError(
            f"inner_corners must be COLSxROWS (inner corners per row and per column, e.g. "
            f"9x6), got {text!r}"
        ) from None
    # OpenCV's board search needs more than two inner corners each way.
    if not (3 <= cols <= 100 and 3 <= rows <= 100):
        raise InvalidParameterError("inner_corners: each count must be from 3 to 100")
    return cols, rows


def calibrate_chessboard(
    data: bytes,
    inner_corners: tuple[int, int],
    square_mm: float,
    *,
    max_pixels: int | None = None,
    note: str | None = None,
) -> dict[str, Any]:
    """The homography of a chessboard's plane, as a calibration file holds it.

    Parameters
    ----------
    data : bytes
        An encoded picture of the board (PNG, JPEG, ...), taken by the cell's camera.
    inner_corners : (cols, rows)
        Inner corners per row and per column (a board of 10 x 7 squares has 9 x 6).
    square_mm : float
        Side of a square (mm), > 0.
    max_pixels : int, optional
        Refuse a larger image (``ImageTooLargeError``).
    note : str, optional
        Stored as the file's ``note``.

    Returns
    -------
    dict
        ``homography`` (9 numbers, row-major, scaled so that the last is exactly 1:
        pixel ``(x, y, 1)`` to the board's plane ``(X, Y, W)`` in mm; origin at the first
        inner corner OpenCV reports, ``X`` along its row, ``Y`` along its column),
        ``reprojection_error_px`` (RMS distance in the
        picture between the detected corners and the board's corners mapped back, px),
        ``board`` (``inner_corners``, ``square_mm``), ``image_size`` ``[width, height]``
        (px: the calibration then refuses pictures of another size, whose pixels are not
        these) and ``note``. :func:`dualgrasp.calibration_from_dict` reads it.

    Raises
    ------
    NoChessboardError
        The board is not found in the picture (all its inner corners must be in view).
    InvalidParameterError, UnsupportedImageError, ImageTooLargeError
    """
    cols, rows = inner_corners
    if not (isinstance(square_mm, int | float) and not isinstance(square_mm, bool)) or not (
        math.isfinite(square_mm) and square_mm > 0
    ):
        raise InvalidParameterError(f"square_mm must be a finite number > 0, got {square_mm!r}")
    image = decode_image(data, max_pixels=max_pixels)
    grey = np.asarray(image if image.dtype == np.uint8 else image // 257, dtype=np.uint8)
    # The fast check rejects a picture without a board in milliseconds (without it, the
    # search takes minutes on a large picture of anything else).
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    scale = min(1.0, DETECT_SIDE / max(grey.shape))
    small = grey
    if scale < 1.0:
        size = (max(1, round(grey.shape[1] * scale)), max(1, round(grey.shape[0] * scale)))
        small = np.asarray(cv2.resize(grey, size, interpolation=cv2.INTER_AREA), np.uint8)
    found, corners = cv2.findChessboardCorners(small, (cols, rows), flags=flags)
    if not found or corners is None:
        raise NoChessboardError(
            f"no chessboard of {cols} x {rows} inner corners found in the picture: the whole "
            "board, with a light margin around it, must be in view (inner_corners counts the "
            "corners where four squares meet, per row x per column)"
        )
    window = _SUBPIX_WINDOW
    if scale < 1.0:
        # Back to the full picture's pixels (OpenCV's pixel centres: x_full + 0.5 =
        # (x_small + 0.5) / scale); the window covers the few pixels of the reduced
        # copy's uncertainty.
        corners = ((corners + 0.5) / scale - 0.5).astype(np.float32)
        window = max(_SUBPIX_WINDOW, math.ceil(3 / scale))
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    corners = cv2.cornerSubPix(grey, corners, (window, window), (-1, -1), criteria)
    picture = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    k = np.arange(cols * rows)
    board = np.column_stack((k % cols, k // cols)).astype(np.float64) * float(square_mm)
    h, _ = cv2.findHomography(picture, board, 0)
    if h is None:  # pragma: no cover - a found board always has a homography
        raise NoChessboardError("the chessboard's corners do not determine a homography")
    h = h / h[2, 2]
    calibration = Calibration(homography=tuple(float(v) for v in h.ravel()))
    back = calibration.to_picture(board)
    error = float(np.sqrt(np.mean(np.sum((back - picture) ** 2, axis=1))))
    return {
        **calibration.to_dict(),
        "reprojection_error_px": round(error, 4),
        "board": {"inner_corners": [cols, rows], "square_mm": float(square_mm)},
        "image_size": [int(image.shape[1]), int(image.shape[0])],
        "note": note
        if note is not None
        else (
            f"chessboard {cols}x{rows} inner corners, {square_mm:g} mm squares; origin at "
            "the first inner corner, X along its row"
        ),
    }
