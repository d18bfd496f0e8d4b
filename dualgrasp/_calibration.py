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
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import CalibrationImageSizeError, InvalidParameterError

__all__ = ["Calibration", "calibration_from_dict", "calibration_from_options"]

#: The keys of a calibration file that are the calibration (``Calibration``'s fields but
#: the name), in the order :meth:`Calibration.to_dict` writes them.
CALIBRATION_KEYS = ("mm_per_px", "homography", "camera_matrix", "dist_coeffs", "image_size")

FloatArray = NDArray[np.float64]

#: Range of the footprint of a pixel on the part (mm per px): outside it is not a camera.
MIN_MM_PER_PX = 1e-6
MAX_MM_PER_PX = 1e3
#: A homography whose smallest singular value is below this fraction of its largest
#: (its reciprocal condition number; scale-free, as a homography is defined up to scale)
#: has no inverse worth the name: the picture of the plane collapses towards a line, and
#: mapping back loses more than 1e-12 / 2.2e-16 ~ 4 of float64's 16 digits.
SINGULAR_RCOND = 1e-12
#: Keys a calibration file may hold besides the calibration itself (for people).
INFO_KEYS = ("note", "reprojection_error_px", "board", "name")
#: Largest side (px) of a picture a calibration can record: beyond any camera.
MAX_IMAGE_SIDE = 1_000_000
#: The array shapes each matrix may come in (the flat form is the one stored): the 3 x 3
#: matrices also as OpenCV gives them, the distortion also as a row or a column.
_SHAPES: dict[str, tuple[tuple[int, ...], ...]] = {
    "homography": ((9,), (3, 3)),
    "camera_matrix": ((4,), (3, 3)),
    "dist_coeffs": ((4,), (5,), (1, 4), (1, 5), (4, 1), (5, 1)),
}


@dataclass(frozen=True, slots=True, init=False)
class Calibration:
    """How the camera sees the part's plane: picture pixels to millimetres in the plane.

    Exactly one of ``mm_per_px`` and ``homography``; ``camera_matrix`` and
    ``dist_coeffs`` together or not at all. The matrices are array_like (tuples, lists,
    nested lists, numpy arrays) and are stored as tuples of floats, flat and row-major.

    Parameters
    ----------
    mm_per_px : float or None
        Millimetres per pixel, the same along x and y (the camera looks straight down):
        ``(X, Y) = mm_per_px * (x, y)``. From ``1e-6`` to ``1e3``.
    homography : tuple of 9 floats or None
        Row-major 3 x 3 matrix ``H`` mapping a pixel ``(x, y, 1)`` to the plane
        ``(X, Y, W)``: the point is ``(X / W, Y / W)`` in mm. Finite and invertible.
        Given as 9 numbers or as a 3 x 3 array.
    camera_matrix : tuple of 4 floats or None
        ``(fx, fy, cx, cy)`` (px) of OpenCV's pinhole model; with ``dist_coeffs`` the lens
        distortion is undone first (:func:`cv2.undistortPoints` with ``P = K``), and the
        scale or homography then applies to the undistorted pixels. Given as 4 numbers or
        as OpenCV's 3 x 3 ``K`` (no skew, last row ``0, 0, 1``).
    dist_coeffs : tuple of 4 or 5 floats or None
        OpenCV's ``(k1, k2, p1, p2[, k3])``, flat, or a row or a column as OpenCV gives.
    image_size : (width, height) tuple of int or None
        The size (px) of the pictures the calibration was made for (a calibration file
        records it). A picture of another size (binned, cropped, another camera mode) is
        refused (:class:`CalibrationImageSizeError`): its pixels are not the calibrated
        ones, so the mm would be wrong. None: any picture.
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
    image_size: tuple[int, int] | None = None
    name: str | None = None

    def __init__(
        self,
        mm_per_px: float | None = None,
        homography: ArrayLike | None = None,
        camera_matrix: ArrayLike | None = None,
        dist_coeffs: ArrayLike | None = None,
        image_size: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        # The fields hold the values as given until __post_init__ checks and normalises
        # them (it also runs when a validator such as pydantic fills the fields itself).
        for key, value in (
            ("mm_per_px", mm_per_px),
            ("homography", homography),
            ("camera_matrix", camera_matrix),
            ("dist_coeffs", dist_coeffs),
            ("image_size", image_size),
            ("name", name),
        ):
            object.__setattr__(self, key, value)
        self.__post_init__()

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
            h = _numbers(self.homography, "homography")
            rcond = _reciprocal_condition(np.array(h).reshape(3, 3))
            if not rcond >= SINGULAR_RCOND:
                raise InvalidParameterError(
                    "homography is singular or nearly so: its smallest singular value is "
                    f"{rcond:.3g} of its largest (below {SINGULAR_RCOND:g}), so it does not "
                    "map the picture onto a plane"
                )
            object.__setattr__(self, "homography", h)
        if (self.camera_matrix is None) != (self.dist_coeffs is None):
            raise InvalidParameterError("camera_matrix and dist_coeffs go together")
        if self.camera_matrix is not None:
            k = _numbers(self.camera_matrix, "camera_matrix")
            if len(k) == 9:
                k = _pinhole(k)
            if not (k[0] > 0 and k[1] > 0):
                raise InvalidParameterError("camera_matrix: fx and fy must be > 0 (px)")
            object.__setattr__(self, "camera_matrix", k)
        if self.dist_coeffs is not None:
            object.__setattr__(self, "dist_coeffs", _numbers(self.dist_coeffs, "dist_coeffs"))
        if self.image_size is not None:
            object.__setattr__(self, "image_size", _image_size(self.image_size))
        if self.name is not None and not isinstance(self.name, str):
            raise InvalidParameterError("calibration name must be a string")

    def check_picture(self, shape: tuple[int, ...]) -> None:
        """Refuse a picture of another size than the one the calibration was made for.

        Parameters
        ----------
        shape : tuple of int
            The picture's array shape, ``(height, width[, channels])``: the whole picture
            (a work area is part of it; a mask alone is the picture).

        Raises
        ------
        CalibrationImageSizeError
            ``image_size`` is known and differs from the picture's.
        """
        if self.image_size is None:
            return
        height, width = int(shape[0]), int(shape[1])
        want_w, want_h = self.image_size
        if (width, height) == (want_w, want_h):
            return
        what = "calibration" if self.name is None else f"calibration {self.name!r}"
        raise CalibrationImageSizeError(
            f"{what} was made for {want_w} x {want_h} px pictures, but this picture is "
            f"{width} x {height} px: its pixels are not the calibrated ones (binned, "
            "cropped or another camera mode), so the mm would be wrong. Send the camera's "
            "full picture (roi=x,y,w,h looks at part of it), or calibrate at this size"
        )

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
        h = self._unit_matrix()
        w = p @ h[2, :2] + h[2, 2]
        _check_w(w)
        return np.asarray((p @ h[:2, :2].T + h[:2, 2]) / w[:, None], dtype=np.float64)

    def to_picture(self, points: ArrayLike) -> FloatArray:
        """Points ``(X, Y)`` (mm) of the plane to pixels ``(x, y)`` of the picture."""
        q = _as_points(points)
        if self.mm_per_px is not None:
            p = q / self.mm_per_px
        else:
            inv = np.linalg.inv(self._unit_matrix())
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

    def _unit_matrix(self) -> FloatArray:
        """``H`` over its largest entry: the same mapping (``H`` is defined up to scale),
        with no product overflowing however large the entries given."""
        h = self.matrix
        return h / float(np.abs(h).max())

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
        for key in CALIBRATION_KEYS:
            value = getattr(self, key)
            if value is not None:
                out[key] = list(value) if isinstance(value, tuple) else value
        return out


def calibration_from_options(
    *,
    mm_per_px: float | str | None = None,
    homography: str | ArrayLike | None = None,
    camera_matrix: str | ArrayLike | None = None,
    dist_coeffs: str | ArrayLike | None = None,
) -> Calibration | None:
    """The calibration given as query parameters or command-line options, if any.

    Parameters
    ----------
    mm_per_px : float or str, optional
    homography, camera_matrix, dist_coeffs : str or array_like, optional
        Comma-separated numbers (``"h11,h12,...,h33"``) or numbers in any form
        :class:`Calibration` takes (a 3 x 3 array, a list, ...). These forms record no
        picture size (``image_size``): a calibration file does.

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
        ``mm_per_px`` or ``homography`` (9 numbers, or 3 lists of 3), optionally
        ``camera_matrix`` and ``dist_coeffs``, and ``image_size`` ``[width, height]``
        (px: pictures of another size are then refused); ``note``,
        ``reprojection_error_px`` and ``board`` are for people and ignored; ``name`` (as
        ``result.params`` echoes it) is kept unless ``name`` is given.
    name : str, optional
        Recorded in the calibration.

    Raises
    ------
    InvalidParameterError
        Not an object, an unknown key, or an invalid calibration.
    """
    if not isinstance(doc, Mapping):
        raise InvalidParameterError("a calibration file must hold a JSON object")
    known = CALIBRATION_KEYS
    unknown = sorted(set(doc) - set(known) - set(INFO_KEYS))
    if unknown:
        raise InvalidParameterError(
            f"calibration: unknown key(s) {', '.join(map(repr, unknown))}; expected "
            f"{', '.join(known)} (and {', '.join(INFO_KEYS)} for people)"
        )
    values = {k: doc.get(k) for k in known}
    scale = values["mm_per_px"]
    if scale is not None and not _is_number(scale):
        raise InvalidParameterError("calibration: mm_per_px must be a number")
    return Calibration(**values, name=name if name is not None else doc.get("name"))


# --------------------------------------------------------------------------- helpers


def _is_number(x: object) -> bool:
    return (
        isinstance(x, int | float | np.integer | np.floating)
        and not isinstance(x, bool | np.bool_)
        and math.isfinite(float(x))
    )


def _numbers(values: object, what: str) -> tuple[float, ...]:
    """The numbers of an array_like of one of ``what``'s shapes (``_SHAPES``), flat and
    row-major, each a finite real number (a bool is no number)."""
    shapes = _SHAPES[what]
    count = " or ".join(map(str, sorted({math.prod(s) for s in shapes})))
    forms = ", ".join(" x ".join(map(str, s)) for s in shapes if len(s) > 1)
    array = _as_array(values)
    if array is None or array.shape not in shapes:
        got = (
            type(values).__name__
            if array is None or array.ndim == 0
            else " x ".join(map(str, array.shape))
        )
        raise InvalidParameterError(f"{what} must be {count} numbers ({forms}), got {got}")
    flat = array.reshape(-1)
    if flat.dtype == object:
        ok = all(_is_number(v) for v in flat)
    else:
        ok = flat.dtype.kind in "iuf" and bool(np.all(np.isfinite(flat)))
    if not ok:
        raise InvalidParameterError(f"{what} must be {count} finite numbers")
    return tuple(float(v) for v in flat)


def _as_array(values: object) -> NDArray[Any] | None:
    """``values`` as an array, its elements as given; None for what is no array of
    numbers at all (a text, a mapping, a nesting numpy cannot square)."""
    if isinstance(values, np.ndarray):
        return values
    if isinstance(values, str | bytes | Mapping):
        return None
    try:
        # dtype=object keeps each element as given, so a bool or a string among numbers
        # is seen (a numeric array would turn True into 1).
        return np.asarray(values, dtype=object)
    except (ValueError, TypeError):
        return None


def _reciprocal_condition(m: FloatArray) -> float:
    """Smallest over largest singular value of ``m`` (0 for a zero matrix).

    ``m`` is divided by its largest entry first, so no entry's size (finite, up to
    float64's 1.8e308) can overflow the computation.
    """
    big = float(np.abs(m).max())
    if not big > 0:
        return 0.0
    s = np.linalg.svd(m / big, compute_uv=False)
    return float(s[-1] / s[0])


def _pinhole(k: tuple[float, ...]) -> tuple[float, ...]:
    """``(fx, fy, cx, cy)`` of OpenCV's 3 x 3 camera matrix ``K`` (row-major)."""
    fx, skew, cx, zero_1, fy, cy, zero_2, zero_3, one = k
    if skew != 0 or zero_1 != 0 or zero_2 != 0 or zero_3 != 0 or one != 1:
        raise InvalidParameterError(
            "camera_matrix as 3 x 3 must be OpenCV's K = [[fx, 0, cx], [0, fy, cy], "
            "[0, 0, 1]] (no skew)"
        )
    return fx, fy, cx, cy


def _image_size(value: object) -> tuple[int, int]:
    """``(width, height)``: two integers from 1 to ``MAX_IMAGE_SIDE`` (px)."""
    if isinstance(value, np.ndarray):
        items: list[object] = value.tolist() if value.ndim == 1 else [value]
    elif isinstance(value, tuple | list):
        items = list(value)
    else:
        items = [value]
    ok = len(items) == 2 and all(
        isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)
        and 1 <= int(v) <= MAX_IMAGE_SIDE
        for v in items
    )  # fmt: skip
    if not ok:
        raise InvalidParameterError(
            f"image_size must be [width, height]: two integers from 1 to {MAX_IMAGE_SIDE} "
            f"(px), got {value!r}"
        )
    return int(items[0]), int(items[1])  # type: ignore[call-overload]


def _parse_number(value: float | str, what: str) -> float:
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            raise InvalidParameterError(f"{what} must be a number, got {value!r}") from None
    return value


def _parse_list(value: str | ArrayLike | None, what: str) -> ArrayLike | None:
    if isinstance(value, str):
        try:
            return tuple(float(v) for v in value.split(","))
        except ValueError:
            raise InvalidParameterError(
                f"{what} must be comma-separated numbers, got {value!r}"
            ) from None
    return value  # Calibration checks the numbers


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
