"""Errors raised by dualgrasp.

Every error is a :class:`ValueError` (bad arguments, in the scikit-image tradition)
carrying a stable machine-readable ``code``; the service maps these codes to
HTTP problem responses in one place, so a code, once published, never changes.
"""

from __future__ import annotations

__all__ = [
    "CalibrationImageSizeError",
    "DualGraspError",
    "ImageTooLargeError",
    "InvalidBoundaryError",
    "InvalidParameterError",
    "NoChessboardError",
    "NoObjectError",
    "TooManyBoundaryPointsError",
    "UnsupportedImageError",
]


class DualGraspError(ValueError):
    """Base class of every error the library raises on bad input."""

    code: str = "invalid_input"

    def __init__(self, detail: str) -> None:
        super().__init__(detail)
        self.detail = detail


class InvalidParameterError(DualGraspError):
    """A parameter value is out of its documented range."""

    code = "invalid_parameter"


class CalibrationImageSizeError(InvalidParameterError):
    """The picture is not of the size the calibration was made for (binned, cropped, or
    another camera mode): its pixels are not the calibrated ones, so the mm would be wrong.

    An :class:`InvalidParameterError` (the calibration does not fit the picture) with a
    code of its own, so a cell controller can tell it from a mistyped value.
    """

    code = "calibration_image_size"


class UnsupportedImageError(DualGraspError):
    """The bytes are not an image in a supported format (PNG, JPEG, BMP, TIFF, WebP)."""

    code = "unsupported_image"


class ImageTooLargeError(DualGraspError):
    """The image declares more pixels than the caller allows."""

    code = "image_too_large"


class NoObjectError(DualGraspError):
    """The image holds no object to grasp (empty or uniform after segmentation)."""

    code = "no_object"


class InvalidBoundaryError(DualGraspError):
    """A boundary given as points is unusable (too short, not finite, degenerate, self-crossing)."""

    code = "invalid_boundary"


class NoChessboardError(DualGraspError):
    """A calibration picture in which the chessboard is not found."""

    code = "no_chessboard"


class TooManyBoundaryPointsError(DualGraspError):
    """The part's boundary has more points than the caller allows (checked before the work)."""

    code = "too_many_boundary_points"
