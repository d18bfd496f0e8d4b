"""How the camera sees the part's plane: a typed, validated calibration and its mapping.

A :class:`Calibration` maps picture pixels ``(x, y)`` to points ``(X, Y)`` (mm) of the
plane the part lies on, in one of two forms: a scale (``mm_per_px``: the camera looks
straight down) or a plane homography (``homography``: any camera pose), optionally after
undoing the lens distortion (``camera_matrix`` and ``dist_coeffs``, OpenCV's model and
conventions, as :func:`cv2.undistortPoints`). It is a parameter like any other
(:attr:`dualgrasp.GraspParams.calibration`), so a logged result carries the numbers it
was planned with. Frames and units: ``docs/conventions.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import InvalidParameterError

__all__ = ["Calibration", "calibration_from_dict", "calibration_from_options"]

FloatArray = NDArray[np.float64]

#: Range of the footprint of a pixel on the part (mm per px): outside it is not a camera.
MIN_MM_PER_PX = 1e-6
MAX_MM_PER_PX = 1e3
#: A homography whose determinant is below this fraction of the cube of its largest entry
#: has no inverse worth the name (the picture of the plane collapses to a line).
SINGULAR_DET = 1e-12
#: Keys a calibration file may hold besides the calibration itself (for people).
INFO_KEYS = ("note", "reprojection_error_px", "board", "image_size", "name")


@dataclass(frozen=True, slots=True)
class Calibration:
    """How the camera sees the part's plane: picture pixels to millimetres in the plane.

    Exactly one of ``mm_per_px`` and ``homography``; ``camera_matrix`` and
    ``dist_coeffs`` together or not at all.

    Parameters
    ----------
    mm_per_px : float or None
        Millimetres per pixel, the same along x and y (the camera looks straight down):
        ``(X, Y) = mm_per_px * (x, y)``. From ``1e-6`` to ``1e3``.
    homography : tuple of 9 floats or None
        Row-major 3 x 3 matrix ``H`` mapping a pixel ``(x, y, 1)`` to the plane
        ``(X, Y, W)``: the point is ``(X / W, Y / W)`` in mm. Finite and invertible.
    camera_matrix : tuple of 4 floats or None
        ``(fx, fy, cx, cy)`` (px) of OpenCV's pinhole model; with ``dist_coeffs`` the lens
        distortion is undone first (:func:`cv2.undistortPoints` with ``P = K``), and the
        scale or homography then applies to the undistorted pixels.
    dist_coeffs : tuple of 4 or 5 floats or None
        OpenCV's ``(k1, k2, p1, p2[, k3])``.
    name : str or None
        The name the calibration was read under (``calibration=NAME``), for the record.

    Raises
    ------
    InvalidParameterError
        Naming the parameter at fault.
    """

    mm_per_px: float | None = None
    homography: tuple[float, ...] | None = None
    camera_matrix: tuple[float, ...] | None = None
    dist_coeffs: tuple[float, ...] | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        if (self.mm_per_px is None) == (self.homography is None):
            raise InvalidParameterError("calibration: give exactly one of mm_per_px and homography")
        if self.mm_per_px is not None:
            s = self.mm_per_px
            if not (_is_number(s) and MIN_MM_PER_PX <= float(s) <= MAX_MM_PER_PX):
                raise InvalidParameterError(
                    f"mm_per_px must be a number from {MIN_MM_PER_PX:g} to {MAX_MM_PER_PX:g} "
                    f"(mm per px), got {s!r}"
                )
            object.__setattr__(self, "mm_per_px", float(s))
        if self.homography is not None:
            h = _numbers(self.homography, "homography", (9,))
            m = np.array(h).reshape(3, 3)
            det = float(np.linalg.det(m))
            big = float(np.abs(m).max())
            if not (big > 0 and abs(det) > SINGULAR_DET * big**3):
                raise InvalidParameterError(
                    "homography is singular (determinant 0): it does not map the picture "
                    "onto a plane"
                )
            object.__setattr__(self, "homography", h)
        if (self.camera_matrix is None) != (self.dist_coeffs is None):
            raise InvalidParameterError("camera_matrix and dist_coeffs go together")
        if self.camera_matrix is not None:
            k = _numbers(self.camera_matrix, "camera_matrix", (4,))
            if not (k[0] > 0 and k[1] > 0):
                raise InvalidParameterError("camera_matrix: fx and fy must be > 0 (px)")
            object.__setattr__(self, "camera_matrix", k)
        if self.dist_coeffs is not None:
            object.__setattr__(
                self, "dist_coeffs", _numbers(self.dist_coeffs, "dist_coeffs", (4, 5))
            )
        if self.name is not None and not isinstance(self.name, str):
            raise InvalidParameterError("calibration name must be a string")

    # ----------------------------------------------------------------------- mapping

    def to_plane(self, points: ArrayLike) -> FloatArray:
        """Pixels ``(x, y)`` of the picture to points ``(X, Y)`` (mm) of the plane.

        Parameters
        ----------
        points : (n, 2) array_like
            Picture coordinates (px, ``docs/conventions.md``).

        Returns
        -------
        (n, 2) float64 array

        Raises
        ------
        InvalidParameterError
            The homography sends one of the points to infinity (it lies on or beyond the
            horizon of the plane).
        """
        p = _as_points(points)
        if self.camera_matrix is not None:
            p = self._undistort(p)
        if self.mm_per_px is not None:
            return p * self.mm_per_px
        h = self.matrix
        w = p @ h[2, :2] + h[2, 2]
        _check_w(w)
        return np.asarray((p @ h[:2, :2].T + h[:2, 2]) / w[:, None], dtype=np.float64)

    def to_picture(self, points: ArrayLike) -> FloatArray:
        """Points ``(X, Y)`` (mm) of the plane to pixels ``(x, y)`` of the picture."""
        q = _as_points(points)
        if self.mm_per_px is not None:
            p = q / self.mm_per_px
        else:
            inv = np.linalg.inv(self.matrix)
            w = q @ inv[2, :2] + inv[2, 2]
            _check_w(w)
            p = (q @ inv[:2, :2].T + inv[:2, 2]) / w[:, None]
        if self.camera_matrix is not None:
            p = self._distort(p)
        return p

    @property
    def matrix(self) -> FloatArray:
        """``H`` as a 3 x 3 array (the scale as ``diag(s, s, 1)``)."""
        if self.homography is not None:
            return np.array(self.homography, dtype=np.float64).reshape(3, 3)
        assert self.mm_per_px is not None
        return np.diag([self.mm_per_px, self.mm_per_px, 1.0])

    def _k(self) -> tuple[FloatArray, FloatArray]:
        assert self.camera_matrix is not None and self.dist_coeffs is not None
        fx, fy, cx, cy = self.camera_matrix
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        return k, np.array(self.dist_coeffs, dtype=np.float64)

    def _undistort(self, p: FloatArray) -> FloatArray:
        k, d = self._k()
        # The iterative solver, run to convergence: the default five steps leave pixels of
        # error in the corners of a strongly distorted picture.
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
        out = cv2.undistortPoints(p.reshape(-1, 1, 2), k, d, R=None, P=k, criteria=criteria)
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)

    def _distort(self, p: FloatArray) -> FloatArray:
        """OpenCV's distortion model (the inverse of :meth:`_undistort`)."""
        assert self.camera_matrix is not None and self.dist_coeffs is not None
        fx, fy, cx, cy = self.camera_matrix
        k1, k2, p1, p2, *rest = self.dist_coeffs
        k3 = rest[0] if rest else 0.0
        x, y = (p[:, 0] - cx) / fx, (p[:, 1] - cy) / fy
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.column_stack((xd * fx + cx, yd * fy + cy))

    def to_dict(self) -> dict[str, Any]:
        """The JSON a calibration file holds (``calibration=NAME``), without the name."""
        out: dict[str, Any] = {}
        for key in ("mm_per_px", "homography", "camera_matrix", "dist_coeffs"):
            value = getattr(self, key)
            if value is not None:
                out[key] = list(value) if isinstance(value, tuple) else value
        return out


def calibration_from_options(
    *,
    mm_per_px: float | str | None = None,
    homography: str | Sequence[float] | None = None,
    camera_matrix: str | Sequence[float] | None = None,
    dist_coeffs: str | Sequence[float] | None = None,
) -> Calibration | None:
    """The calibration given as query parameters or command-line options, if any.

    Parameters
    ----------
    mm_per_px : float or str, optional
    homography, camera_matrix, dist_coeffs : str or sequence of float, optional
        Comma-separated numbers (``"h11,h12,...,h33"``) or sequences of numbers.

    Returns
    -------
    Calibration or None
        None when none of them is given.

    Raises
    ------
    InvalidParameterError
        A value does not parse or is out of range, ``mm_per_px`` and ``homography`` are
        both given, or ``camera_matrix``/``dist_coeffs`` come without either.
    """
    if mm_per_px is None and homography is None:
        if camera_matrix is not None or dist_coeffs is not None:
            raise InvalidParameterError(
                "camera_matrix and dist_coeffs undo the lens distortion before mm_per_px or "
                "homography: give one of those too"
            )
        return None
    if mm_per_px is not None and homography is not None:
        raise InvalidParameterError(
            "give one calibration form: mm_per_px, homography or calibration, not several"
        )
    scale = None
    if mm_per_px is not None:
        scale = _parse_number(mm_per_px, "mm_per_px")
    return Calibration(
        mm_per_px=scale,
        homography=_parse_list(homography, "homography"),
        camera_matrix=_parse_list(camera_matrix, "camera_matrix"),
        dist_coeffs=_parse_list(dist_coeffs, "dist_coeffs"),
    )


def calibration_from_dict(doc: Mapping[str, Any], *, name: str | None = None) -> Calibration:
    """A calibration from the JSON of a calibration file (``dualgrasp calibrate``'s output).

    Parameters
    ----------
    doc : mapping
        ``mm_per_px`` or ``homography`` (9 numbers), optionally ``camera_matrix`` and
        ``dist_coeffs``; ``note``, ``reprojection_error_px``, ``board`` and
        ``image_size`` are for people and ignored; ``name`` (as ``result.params`` echoes
        it) is kept unless ``name`` is given.
    name : str, optional
        Recorded in the calibration.

    Raises
    ------
    InvalidParameterError
        Not an object, an unknown key, or an invalid calibration.
    """
    if not isinstance(doc, Mapping):
        raise InvalidParameterError("a calibration file must hold a JSON object")
    known = ("mm_per_px", "homography", "camera_matrix", "dist_coeffs")
    unknown = sorted(set(doc) - set(known) - set(INFO_KEYS))
    if unknown:
        raise InvalidParameterError(
            f"calibration: unknown key(s) {', '.join(map(repr, unknown))}; expected "
            f"{', '.join(known)} (and {', '.join(INFO_KEYS)} for people)"
        )
    values = {k: doc.get(k) for k in known}
    for key in ("homography", "camera_matrix", "dist_coeffs"):
        if values[key] is not None and not isinstance(values[key], list):
            raise InvalidParameterError(f"calibration: {key} must be a list of numbers")
    scale = values["mm_per_px"]
    if scale is not None and not _is_number(scale):
        raise InvalidParameterError("calibration: mm_per_px must be a number")
    return Calibration(
        mm_per_px=scale,
        homography=None if values["homography"] is None else tuple(values["homography"]),
        camera_matrix=None if values["camera_matrix"] is None else tuple(values["camera_matrix"]),
        dist_coeffs=None if values["dist_coeffs"] is None else tuple(values["dist_coeffs"]),
        name=name if name is not None else doc.get("name"),
    )


# --------------------------------------------------------------------------- helpers


def _is_number(x: object) -> bool:
    return (
        isinstance(x, int | float | np.integer | np.floating)
        and not isinstance(x, bool | np.bool_)
        and math.isfinite(float(x))
    )


def _numbers(values: object, what: str, sizes: tuple[int, ...]) -> tuple[float, ...]:
    count = " or ".join(map(str, sizes))
    if not isinstance(values, tuple | list) or len(values) not in sizes:
        got = len(values) if isinstance(values, tuple | list) else type(values).__name__
        raise InvalidParameterError(f"{what} must be {count} numbers, got {got}")
    if not all(_is_number(v) for v in values):
        raise InvalidParameterError(f"{what} must be {count} finite numbers")
    return tuple(float(v) for v in values)


def _parse_number(value: float | str, what: str) -> float:
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            raise InvalidParameterError(f"{what} must be a number, got {value!r}") from None
    return value


def _parse_list(value: str | Sequence[float] | None, what: str) -> tuple[float, ...] | None:
    if value is None:
        return None
    if isinstance(value, str):
        try:
            return tuple(float(v) for v in value.split(","))
        except ValueError:
            raise InvalidParameterError(
                f"{what} must be comma-separated numbers, got {value!r}"
            ) from None
    return tuple(value)


def _as_points(points: ArrayLike) -> FloatArray:
    return np.asarray(points, dtype=np.float64).reshape(-1, 2)


def _check_w(w: FloatArray) -> None:
    """Every point in front of the horizon, on the same side (one sign of ``W``)."""
    if w.size == 0:
        return
    sign = 1.0 if float(np.median(w)) > 0 else -1.0
    scale = float(np.abs(w).max())
    if not (np.all(np.isfinite(w)) and np.all(sign * w > 1e-9 * scale)):
        raise InvalidParameterError(
            "homography: the part's boundary crosses the horizon of the plane (W = 0), "
            "so it does not map the part onto the plane"
        )
