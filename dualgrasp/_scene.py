"""Stage 1b: the scene - the parts of a picture, its frame and its work area.

Between the image (stage 1a, :mod:`dualgrasp._image`) and the boundary (stage 1c,
:mod:`dualgrasp._boundary`). The paper (section 3.1) leaves the boundary to standard
computer vision and takes it as given: one object's, all of it a surface. A cell camera's
picture holds several parts, some cut by the frame, under uneven light. This stage turns a
picture into *parts*: the connected regions of the segmentation, each with its place in
the picture and whether the picture's frame (or the work area's edge) cuts it, and says
which boundary points lie on that cut, where there is no surface to push on
(``Boundary.on_frame``). Coordinates as in ``docs/conventions.md``: always those of the
whole picture, also with a work area.

Uneven lighting ("a lamp to one side") is handled by *background flattening*: a smooth
surface (a polynomial of degree 2 in ``x`` and ``y``) is fitted by least squares to the
grey levels of the background, found robustly (within a few standard deviations of the
noise of the fit), and subtracted before Otsu's threshold is taken (see
:func:`flatten_background`). Otsu's threshold is then checked against the background's
noise: a tiny part in a noisy picture makes it split the noise instead, and then the
parts are what stands out from the background in the smoothed picture (``_stand_out``).
On a flattened or smoothed picture a region is a part only when its outline lies on
edges all round (``_flat_share``): what the fit leaves of a lamp's light crosses the
threshold too, and a piece of a part is not a part.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from ._arrays import median
from ._errors import DualGraspError, InvalidParameterError, NoObjectError
from ._image import _bright_is_background, _otsu, segment_image
from ._types import Edge, Part

__all__ = [
    "FRAME_MARGIN",
    "NEAREST_PART_PX",
    "Scene",
    "check_in_work_area",
    "choose_part",
    "default_min_area",
    "find_parts",
    "flatten_background",
    "frame_points",
    "part_at",
    "part_mask",
    "work_area",
]

IntArray = NDArray[np.intp]

#: Boundary points closer than this (px) to the frame or the work area's edge are not a
#: surface: the cut runs along the outermost pixel centres, and the sub-pixel stage may
#: move them by up to a pixel either way; a real edge that close to the frame cannot be
#: told from the cut anyway.
FRAME_MARGIN = 2.0
#: ``objects``/``at``: a pixel outside every part picks the nearest one within this (px).
NEAREST_PART_PX = 20.0
#: Default ``min_area``: this share of the picture (or the work area), at least
#: ``MIN_AREA_PX`` and at most ``MIN_AREA_MAX_PX``; smaller regions are specks (noise,
#: dust), not parts. The cap keeps a small part of a camera-sized picture a part: a share
#: alone grows with the sensor (6000 px at 12 MP would throw away a 110 x 88 px part).
MIN_AREA_SHARE = 0.0005
MIN_AREA_PX = 16
MIN_AREA_MAX_PX = 1024
#: Flattening is applied only when the fitted background varies across the picture by
#: more than this share of the image's range (about 10 grey levels in 8 bits): an evenly
#: lit picture is segmented exactly as without it.
FLAT_MIN_RANGE = 0.04
#: Rounds of the robust background fit (at most; it stops when the background samples
#: stop changing).
FLAT_ROUNDS = 6
#: A grid sample is background when within this many robust standard deviations of the
#: fitted surface.
FLAT_CLIP = 3.0
#: Otsu's threshold is trusted when at least this many robust standard deviations of
#: the background's noise away from the background's level (a split of the noise itself
#: lies within about one).
SEPARATION = 4.0
#: Otherwise: the picture is smoothed by a Gaussian of this standard deviation (px) ...
SMOOTH_SIGMA = 1.5
#: ... and parts are the pixels farther than this many standard deviations of the
#: smoothed noise from the background (a 12 MP picture of pure Gaussian noise has none).
STANDOUT = 6.0
#: ... and by at least this many grey levels (of an 8-bit picture, scaled to its depth).
MIN_STANDOUT = 3.0
#: ... after subtracting the median of a window of ``LOCAL_WINDOW`` px (what the
#: polynomial leaves of a real lamp), taken on the picture shrunk ``LOCAL_STEP`` times.
LOCAL_WINDOW = 528
LOCAL_STEP = 16
#: On a flattened or smoothed picture a region is a part only when its outline lies on
#: edges all round (:func:`_flat_share`): at most this share of it may cross flat
#: picture (a part found whole has none, or a few hundredths at most; a lamp-lit part
#: cut by the threshold where the light changes, from a twentieth, one arm of an L or the
#: end of a slot, to nine tenths) ...
MAX_FLAT_SHARE = 0.04
#: ... an edge being a step of at least ``EDGE_FLOOR`` grey levels (8 bits) between the
#: means of ``EDGE_BAND`` (from, to; px) inside and outside the outline, within
#: ``EDGE_WINDOW`` px along it.
EDGE_FLOOR = 5.0
#: ... and in the smoothed picture of at least this many standard deviations of its noise
#: (the threshold's choice of pixels makes up to four of the noise alone; a part found
#: there stands out by six, ``STANDOUT``).
EDGE_NOISE = 5.0
EDGE_BAND = (2, 6)
EDGE_WINDOW = 10
#: The background fit reads every ``FLAT_STEP``-th pixel of every ``FLAT_STEP``-th row,
#: every few more on a big picture: about ``FLAT_SAMPLES`` samples at most (ample for
#: six coefficients and a median).
FLAT_STEP = 8
FLAT_SAMPLES = 40_000


@dataclass(frozen=True, slots=True)
class Scene:
    """The parts of a picture.

    Attributes
    ----------
    parts : tuple of Part
        Every part, in ``id`` order.
    labels : (h, w) int32 array
        Over the work area: the connected regions' labels (0 for background); part
        ``id`` is the region ``label_of[id]``, specks are regions of no part.
    label_of : (n,) int32 array
        The region label of each part, by ``id``.
    roi : (x, y, w, h) tuple of int
        The work area (px); the whole picture when none was given. On a belt between
        rails (``_belt_band``), the belt: the parts were looked for there alone, and its
        edges along the rails cut them as the frame does.
    shape : (height, width)
        Of the whole picture.
    edges : (height, width) uint8 or uint16 array
        The grey image in which the parts' edges lie at grey level ``level``: the picture
        itself, its flattened version, or the given mask (0 / 255).
    level : float
        Threshold ``t`` of the segmentation (bright class ``edges > t``).
    min_area : int
        Effective smallest part (px^2).
    flattened : bool
        The background was flattened (uneven lighting).
    smoothed : bool
        Otsu's threshold split the background's noise (a tiny part in a noisy picture):
        the parts were found in the smoothed picture instead, which is then ``edges``
        (see ``_stand_out``).
    """

    parts: tuple[Part, ...]
    labels: NDArray[np.int32]
    label_of: NDArray[np.int32]
    roi: tuple[int, int, int, int]
    shape: tuple[int, int]
    edges: NDArray[np.generic]
    level: float
    min_area: int
    flattened: bool
    smoothed: bool = False


def work_area(roi: Sequence[int] | None, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    """Validate a work area ``(x, y, w, h)`` (px) against a picture of ``shape``.

    Raises
    ------
    InvalidParameterError
        Not four integers, empty or negative, or not inside the picture.
    """
    height, width = shape
    if roi is None:
        return 0, 0, width, height
    values = tuple(roi)
    if len(values) != 4 or not all(
        isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values
    ):
        raise InvalidParameterError("roi must be four integers x,y,w,h (px)")
    x, y, w, h = (int(v) for v in values)
    if x < 0 or y < 0 or w <= 0 or h <= 0:
        raise InvalidParameterError(f"roi {x},{y},{w},{h}: x and y must be >= 0, w and h > 0 (px)")
    if x + w > width or y + h > height:
        raise InvalidParameterError(
            f"roi {x},{y},{w},{h} is not inside the {width} x {height} px picture"
        )
    if w < 3 or h < 3:
        raise InvalidParameterError(f"roi {x},{y},{w},{h} is too small: at least 3 x 3 px")
    return x, y, w, h


def default_min_area(area_px: int) -> int:
    """The default ``min_area`` for a picture or work area of ``area_px`` pixels.

    ``MIN_AREA_SHARE`` of it, at least ``MIN_AREA_PX`` and at most ``MIN_AREA_MAX_PX``
    (a 32 x 32 px region): 154 px at 640 x 480, 960 px at 1600 x 1200, 1024 px from
    about 2 MP up.
    """
    return min(MIN_AREA_MAX_PX, max(MIN_AREA_PX, math.ceil(MIN_AREA_SHARE * area_px)))


def flatten_background(
    image: NDArray[np.generic], *, invert: bool | None = None
) -> tuple[NDArray[np.generic], int, bool]:
    """Remove a smooth lighting gradient from the background, then threshold (Otsu).

    Parameters
    ----------
    image : (h, w) uint8 or uint16 array
    invert : bool, optional
        Polarity as in :func:`dualgrasp.segment_image` (``None``: from the border).

    Returns
    -------
    flat : array of the image's dtype
        ``image - B + mean(B)`` (rounded, clipped to the range), with ``B`` the
        background surface; the image itself when it is evenly lit.
    level : int
        Otsu's threshold of ``flat``.
    flattened : bool
        Whether the image was changed.

    Notes
    -----
    ``B`` is the least-squares polynomial of degree 2 in ``x`` and ``y`` through the grey
    levels of the background, read on a grid every ``FLAT_STEP`` px, fitted robustly:
    the first background is the class of Otsu's threshold of the raw picture that
    dominates the border (or as ``invert`` says); then each round fits ``B`` to the
    background found so far and takes as background every sample within ``FLAT_CLIP``
    robust standard deviations (1.4826 x the median absolute residual) of it, until the
    set stops changing (at most ``FLAT_ROUNDS`` rounds). The first Otsu class may hold
    only half of a lamp-lit background (the bright side goes to the other class); the
    residual test takes it back, and keeps every part out of the fit whatever its size.
    A lamp to one side, vignetting and a tilted light all make such a smooth surface.
    When ``B`` varies by less than ``FLAT_MIN_RANGE`` of the range, the picture is left
    as it is.
    """
    flat, level, flattened, _ = _flatten(np.asarray(image), invert)
    return flat, level, flattened


def _flatten(
    image: NDArray[np.generic], invert: bool | None
) -> tuple[NDArray[np.generic], int, bool, _Fit | None]:
    """:func:`flatten_background`, and the background fit it made."""
    img = np.asarray(image)
    top = float(np.iinfo(img.dtype).max)
    level = _otsu(img)  # once: the fit starts from its classes
    fit = _fit_background(img, invert, level)
    if fit is None:
        return img, level, False, None
    coef, fitted, _, _, _ = fit
    if float(fitted.max() - fitted.min()) < FLAT_MIN_RANGE * top:
        return img, level, False, fit  # evenly lit: today's segmentation, unchanged
    flat = _subtract_surface(img, coef, top)
    return flat, _otsu(flat), True, fit


#: A background fit: coefficients, fitted surface and background samples on the grid,
#: the robust standard deviation of the background's residuals, the grid step (px).
_Fit = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], float, int]


def _grid_step(h: int, w: int) -> int:
    """``FLAT_STEP``, coarser on big pictures: at most about ``FLAT_SAMPLES`` samples."""
    return max(FLAT_STEP, math.ceil(math.sqrt(h * w / FLAT_SAMPLES)))


def _fit_background(
    image: NDArray[np.generic], invert: bool | None, level: int
) -> _Fit | None:
    """Robust fit of the background surface on the sample grid, from the classes of
    Otsu's threshold ``level`` of the picture.

    Returns the coefficients, the fitted surface and the background samples (both on
    the grid, raveled) and the robust standard deviation of the background's residuals
    (grey levels); ``None`` when there is nothing to fit.
    """
    img = np.asarray(image)
    h, w = img.shape
    step = _grid_step(h, w)
    sample = img[0:h:step, 0:w:step].astype(np.float64).ravel()
    basis = _grid_basis(h, w, step)
    # invert=True: the dark class is the object, so the bright one is the background.
    bright_bg = _bright_is_background(img > level) if invert is None else bool(invert)
    background = (sample > level) if bright_bg else (sample <= level)
    result = None
    for _ in range(FLAT_ROUNDS):
        if int(np.count_nonzero(background)) < basis.shape[1] * 4:
            break
        # Normal equations: six unknowns, tens of thousands of samples, coordinates
        # normalised to [-0.5, 0.5] (well conditioned); an SVD would cost ten times more.
        rows = basis[background]
        try:
            coef = np.asarray(
                np.linalg.solve(rows.T @ rows, rows.T @ sample[background]), dtype=np.float64
            )
        except np.linalg.LinAlgError:  # the background lies on a line: nothing to fit
            break
        fitted = np.asarray(basis @ coef, dtype=np.float64)
        residual = sample - fitted
        sigma = _robust_sigma(residual[background])
        result = (coef, fitted, background, sigma, step)
        # A floor of one grey level: on a clean picture sigma is 0 and the background
        # exactly the first class.
        again = np.abs(residual) <= max(FLAT_CLIP * sigma, 1.0)
        if np.array_equal(again, background):
            break
        background = again
    return result


@lru_cache(maxsize=8)
def _grid_basis(h: int, w: int, step: int) -> NDArray[np.float64]:
    """The surface's six monomials at the sample grid's points (read-only; a camera's
    pictures share one size, so it is made once)."""
    # Normalised coordinates keep the normal equations well conditioned.
    cols = np.arange(0, w, step, dtype=np.float64) / max(w - 1, 1) - 0.5
    rows_v = np.arange(0, h, step, dtype=np.float64) / max(h - 1, 1) - 0.5
    u = np.tile(cols, rows_v.size)
    v = np.repeat(rows_v, cols.size)
    basis = np.column_stack((np.ones_like(u), u, v, u * u, u * v, v * v))
    basis.flags.writeable = False
    return basis


def _robust_sigma(values: NDArray[np.float64]) -> float:
    """Standard deviation of the bulk of ``values`` from the median absolute deviation
    (1.4826 x MAD: exact for Gaussian noise, blind to the outliers' values)."""
    if values.size == 0:
        return 0.0
    return 1.4826 * median(np.abs(values - median(values)))


def _spread_near(residual: NDArray[np.float64], sigma: float) -> float:
    """Standard deviation of the residuals within ``3 sigma + 3`` levels of zero (the
    background's bulk, its outliers left out)."""
    near = residual[np.abs(residual) <= 3.0 * sigma + 3.0]
    return float(near.std()) if near.size else 0.0


def _subtract_surface(
    img: NDArray[np.generic], coef: NDArray[np.float64], top: float
) -> NDArray[np.generic]:
    h, w = img.shape
    u = np.arange(w, dtype=np.float64) / max(w - 1, 1) - 0.5
    v = np.arange(h, dtype=np.float64) / max(h - 1, 1) - 0.5
    # The constant term drops out: only the variation is removed.
    _, cu, cv, cuu, cuv, cvv = (float(c) for c in coef)
    along_u, along_v = cu * u + cuu * u * u, cv * v + cvv * v * v
    # Keep the mean level: only the variation is removed. The mean of the surface is
    # separable (the grid is a product), so it costs nothing.
    mean = float(along_u.mean() + along_v.mean() + cuv * u.mean() * v.mean())
    # float32 on the whole picture (a 12 MP picture: half the memory traffic of float64;
    # grey levels need 8 or 16 of its 24 bits): image - (row terms + column terms +
    # the cross term as an outer product).
    out = img.astype(np.float32)
    out -= (along_u - mean).astype(np.float32)[None, :]
    out -= along_v.astype(np.float32)[:, None]
    out -= np.outer((cuv * v).astype(np.float32), u.astype(np.float32))
    np.clip(out, 0.0, top, out=out)
    if img.dtype == np.uint8:
        flat: NDArray[np.generic] = cv2.convertScaleAbs(out)  # rounds half to even, as rint
        return flat
    return np.rint(out).astype(img.dtype)


def _stand_out(
    flat: NDArray[np.generic], level: int, invert: bool | None, fit: _Fit | None
) -> tuple[NDArray[np.generic], int, bool, float] | None:
    """Check Otsu's threshold against the background's noise; replace it when it fails.

    Otsu's threshold maximises the between-class variance. When the parts are a tiny
    share of a noisy picture (a 100 px part in 12 MP), splitting the background's own
    noise in half scores higher than separating the parts, and the "parts" become half
    the background. So the threshold is trusted only when it lies at least
    ``SEPARATION`` robust standard deviations of the noise from the background's level
    (always on a clean picture: no noise). Otherwise the picture is smoothed (a Gaussian
    of ``SMOOTH_SIGMA`` px, which divides white noise by about 5) and its local
    background subtracted (:func:`_local_flatten`), the pixels farther than
    ``STANDOUT`` standard deviations of the smoothed noise from the background's level
    are the parts' (on the side, bright or dark, with more of them, or as
    ``invert`` says), and the threshold is halfway between the background's level and
    the median of those pixels: on a straight edge the blur moves the half-way level
    nowhere. When no pixel passes that cut, the noise is read again from the differences
    of neighbouring samples (:func:`_neighbour_sigma`): a big part of low contrast
    inflates the spread of all samples, not those.

    Returns
    -------
    None when Otsu's threshold stands; else the smoothed picture (the image's dtype),
    its threshold (bright class ``> t``), the polarity (``True``: dark parts) and the
    noise of the smoothed picture (grey levels, from neighbouring samples:
    :func:`_neighbour_sigma`).

    Raises
    ------
    NoObjectError
        No pixel stands out from the background's noise: there is no part.
    """
    img = np.asarray(flat)
    if fit is None:
        return None
    _, _, background, sigma, step = fit
    h, w = img.shape
    # The background's level in the flattened picture, on the fit's background samples.
    grid = img[0:h:step, 0:w:step].astype(np.float64).ravel()
    base = median(grid[background])
    # A camera's integer levels: when nearly all the background sits on two or three
    # levels (noise of about one level, a JPEG's smoothing), the MAD collapses to a
    # rounding residue although the spread is a grey level, and Otsu's split of that
    # noise would pass for a part: the standard deviation of the samples near the
    # background's level bounds the noise from below (0 on a truly uniform background).
    sigma = max(sigma, _spread_near(grid[background] - base, sigma))
    top = float(np.iinfo(img.dtype).max)
    if sigma == 0.0:
        return None
    if abs(level + 0.5 - base) >= SEPARATION * sigma:
        # Far from the noise, and the other class must also differ from the background
        # by a few grey levels: a JPEG of an empty table is one level with a few blocks
        # of the next, which Otsu splits (a part is tens of levels away).
        side = grid <= level if base > level + 0.5 else grid > level
        if not side.any() or abs(median(grid[side]) - base) >= (MIN_STANDOUT * top / 255.0):
            return None
    blurred = cv2.GaussianBlur(img.astype(np.float32), (0, 0), SMOOTH_SIGMA)
    smooth = _local_flatten(np.asarray(blurred, dtype=np.float32), base, top)
    # The smoothed picture's level and noise from all its samples (the parts here are a
    # sliver of it): the background by Otsu's split is one side of the noise, whose spread
    # is half the noise's, which would let an empty table's JPEG blocks pass the cut.
    samples = smooth[0:h:step, 0:w:step].astype(np.float64)
    sgrid = samples.ravel()
    s_base = median(sgrid)
    s_sigma = _robust_sigma(sgrid)
    s_sigma = max(s_sigma, _spread_near(sgrid - s_base, s_sigma))  # as above
    # A JPEG's block edges survive the smoothing with heavier tails than white noise: a
    # part must also stand out by a few grey levels (of 8 bits; an empty table has none).
    cut = max(STANDOUT * s_sigma, MIN_STANDOUT * top / 255.0)
    chosen, n, dark_parts = _beyond(smooth, s_base, cut, invert)
    near = _neighbour_sigma(samples)
    if n == 0 and near < s_sigma:
        # The spread of all samples is the noise's while the parts are a sliver of the
        # picture; a big part of low contrast makes them two populations and inflates it
        # (a 400 px plate 10 grey levels off a noisy table: five times the noise) until
        # nothing passes the cut, and their median may be the part's. The differences of
        # neighbouring samples (8 px or more apart: independent noise on the same side of
        # an edge, but for a few) are the noise's whatever the parts' size, and the
        # smoothed picture has little of it: Otsu's threshold of its samples splits the
        # two populations, the background being the class of the border (or as
        # ``invert`` says), when their levels lie ``STANDOUT`` of that noise apart. The
        # parts found so are kept only when they stand out whole (``_flat_share``).
        out = _as_picture(smooth, img.dtype, top)
        split = _two_populations(out[0:h:step, 0:w:step], near, invert)
        if split is None:
            raise NoObjectError(
                f"no part stands out from the background: Otsu's threshold {level} splits "
                f"the background's noise (level {base:.0f}, noise {sigma:.1f} grey levels), "
                f"and no pixel of the smoothed picture is more than {cut:.1f} grey levels "
                "from its local background, nor its samples two populations"
            )
        s_base, part_level, dark_parts = split
        return out, math.floor((s_base + part_level) / 2.0), dark_parts, near
    if n == 0:
        raise NoObjectError(
            f"no part stands out from the background: Otsu's threshold {level} splits the "
            f"background's noise (level {base:.0f}, noise {sigma:.1f} grey levels), and no "
            f"pixel of the smoothed picture is more than {cut:.1f} grey levels "
            f"{'below' if dark_parts else 'above'} its local background"
        )
    part_level = median(smooth[chosen])
    t = math.floor((s_base + part_level) / 2.0)
    return _as_picture(smooth, img.dtype, top), t, dark_parts, near


def _as_picture(smooth: NDArray[np.float32], dtype: np.dtype[Any], top: float) -> NDArray[Any]:
    """The smoothed picture in the image's dtype (clipped in place, rounded)."""
    np.clip(smooth, 0.0, top, out=smooth)
    if dtype == np.uint8:
        out: NDArray[Any] = cv2.convertScaleAbs(smooth)  # rounds, in one pass
        return out
    return np.rint(smooth).astype(dtype)


def _beyond(
    smooth: NDArray[np.float32], base: float, cut: float, invert: bool | None
) -> tuple[NDArray[np.bool_], int, bool]:
    """The pixels farther than ``cut`` from ``base`` on the parts' side (the side with
    more of them, or as ``invert`` says), their count, and whether the parts are dark."""
    bright = smooth > base + cut
    dark = smooth < base - cut
    n_bright, n_dark = int(np.count_nonzero(bright)), int(np.count_nonzero(dark))
    dark_parts = n_dark > n_bright if invert is None else bool(invert)
    return (dark, n_dark, True) if dark_parts else (bright, n_bright, False)


def _two_populations(
    samples: NDArray[Any], noise: float, invert: bool | None
) -> tuple[float, float, bool] | None:
    """Otsu's split of a smoothed picture's samples into background and parts: the
    background's level, the parts' and whether they are dark; ``None`` when the two
    levels are less than ``STANDOUT`` times ``noise`` (and ``MIN_STANDOUT`` grey levels)
    apart or a class is empty."""
    t = _otsu(np.ascontiguousarray(samples))
    bright = samples > t
    # ``invert``: dark parts, a bright background.
    bright_bg = _bright_is_background(bright) if invert is None else bool(invert)
    if bool(bright.all()) or not bool(bright.any()):
        return None
    high, low = float(np.median(samples[bright])), float(np.median(samples[~bright]))
    top = float(np.iinfo(samples.dtype).max)
    if high - low < max(STANDOUT * noise, MIN_STANDOUT * top / 255.0):
        return None
    return (high, low, True) if bright_bg else (low, high, False)


def _neighbour_sigma(samples: NDArray[np.float64]) -> float:
    """The noise of a grid of samples from the differences of neighbours (along rows and
    columns), divided by sqrt(2): blind to the level of the parts, which a neighbour
    shares but at their edges. As :func:`_robust_sigma`, bounded below as in
    :func:`_spread_near` (integer levels)."""
    d = np.concatenate((np.diff(samples, axis=1).ravel(), np.diff(samples, axis=0).ravel()))
    sigma = _robust_sigma(d)
    return max(sigma, _spread_near(d - float(np.median(d)), sigma)) / math.sqrt(2.0)


def _local_flatten(smooth: NDArray[np.float32], base: float, top: float) -> NDArray[np.float32]:
    """Subtract a local background: the median over ``LOCAL_WINDOW`` px around each pixel.

    The polynomial leaves what a real lamp's fall-off does not follow (a few grey levels,
    worst in the corners): more than a smoothed picture's noise, which would make fake
    parts of it. The median of a window many times a part's size is the background's
    level under the part. Computed on the picture shrunk ``LOCAL_STEP`` times (area
    average), coded in quarter grey levels (8-bit scale) around ``base`` in uint8, for
    OpenCV's constant-time median of any window; then enlarged (bilinear).
    """
    h, w = smooth.shape
    small = cv2.resize(
        smooth, (max(1, w // LOCAL_STEP), max(1, h // LOCAL_STEP)), interpolation=cv2.INTER_AREA
    )
    unit = top / 1020.0  # a quarter of a grey level in 8 bits
    coded = np.clip(np.rint((small - base) / unit + 128.0), 0.0, 255.0).astype(np.uint8)
    ksize = max(3, (LOCAL_WINDOW // LOCAL_STEP) | 1)
    median = cv2.medianBlur(coded, ksize).astype(np.float32) * unit + (base - 128.0 * unit)
    local = cv2.resize(median, (w, h), interpolation=cv2.INTER_LINEAR)
    out: NDArray[np.float32] = smooth - local + np.float32(base)
    return out


def find_parts(
    image: NDArray[np.generic],
    *,
    threshold: int | None = None,
    invert: bool | None = None,
    mask: NDArray[np.generic] | None = None,
    roi: Sequence[int] | None = None,
    min_area: int | None = None,
) -> Scene:
    """Segment a picture into parts.

    Parameters
    ----------
    image : (height, width) uint8 or uint16 array
        The grey picture (:func:`dualgrasp.decode_image`).
    threshold, invert
        As in :func:`dualgrasp.segment_image`. With ``threshold`` the threshold is
        global, as given; without it the background is flattened first when it is
        unevenly lit (:func:`flatten_background`), and Otsu's threshold is checked
        against the background's noise: when it splits the noise instead of separating
        parts, the parts are the regions of the smoothed picture that stand out from the
        background (``_stand_out``), or there is none. With ``invert=None`` the polarity
        is the border's, except for a part on a belt between fixtures that hold most of
        the border (``_on_a_belt``): then the other polarity, when it has a part fully in
        view. When a part is still a belt reaching two opposite edges with every other
        part on it (``_belt_band``), the parts are looked for on the belt alone (the
        scene's ``roi``): rails, belt and part are three grey levels, of which one
        threshold of the whole picture makes two classes.
    mask : (height, width) array, optional
        A segmentation made elsewhere; then nothing is thresholded. Part pixels: ``True``
        in a bool mask; the 1s of a mask holding only 0 and 1 (any dtype); otherwise from
        half the range up: ``>= 128`` in uint8, ``>= 32768`` in uint16 (a mask saved as
        JPEG rings; its ringing stays out). Another dtype with other values is
        ``DualGraspError`` (``invalid_input``).
    roi : (x, y, w, h), optional
        The work area (px): only that rectangle is looked at, and its edge cuts parts as
        the frame does.
    min_area : int, optional
        Smallest part (px^2); ``None``: :func:`default_min_area` of the work area.

    Returns
    -------
    Scene

    Raises
    ------
    NoObjectError
        No part (the picture is uniform, holds only specks, or nothing stands out from
        the background's noise).
    InvalidParameterError, DualGraspError
        A bad ``roi`` (``invalid_parameter``), a mask of another size (``invalid_input``).
    """
    img = np.asarray(image)
    shape = (int(img.shape[0]), int(img.shape[1]))
    x0, y0, w, h = work_area(roi, shape)
    crop = img[y0 : y0 + h, x0 : x0 + w]
    flattened = smoothed = False
    noise = 0.0
    limit = default_min_area(w * h) if min_area is None else int(min_area)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape[:2] != shape or m.ndim != 2:
            raise DualGraspError(
                f"the mask is {_size(m.shape)} but the image is {shape[1]} x {shape[0]} px: "
                "a mask must have the image's size and one channel (an encoded mask in "
                "colour is read as its grey conversion)"
            )
        part_pixels, rule = _mask_rule(m)
        edges: NDArray[np.generic] = np.where(part_pixels, 255, 0).astype(np.uint8)
        level = 127.0
        objects = edges[y0 : y0 + h, x0 : x0 + w] != 0
        if not objects.any():
            raise NoObjectError(f"the mask holds no part pixel ({rule}) in the work area")
        regions = _regions(objects, limit)
    else:
        objects, flat, level, flattened, smoothed, noise = _segment(crop, threshold, invert)
        regions = _regions(objects, limit)
        if invert is None and _on_a_belt(regions[1], regions[2], regions[4], limit):
            # The other class is the part: segment again, that polarity given.
            other = bool(objects.flat[0]) == (float(flat.flat[0]) > level)
            again = _segment(crop, threshold, other)
            turned = _regions(again[0], limit)
            if any(not _cut_edges(turned[2], k, w, h) for k in turned[4]):
                objects, flat, level, flattened, smoothed, noise = again
                regions = turned
        band = _belt_band(*regions, limit) if invert is None and threshold is None else None
        if band is not None:
            objects, flat, level, flattened, smoothed, noise, regions = _on_the_belt(
                crop, band, limit
            )
            x0, y0, w, h = x0 + band[0], y0 + band[1], band[2], band[3]
        edges = img
        if flattened or smoothed:
            edges = img.copy()
            edges[y0 : y0 + h, x0 : x0 + w] = flat
    n, labels, stats, centroids, kept = regions
    if (flattened or smoothed) and kept:
        # A lamp's light that the background fit leaves crosses the threshold too: such
        # a region's outline runs partly (or wholly) across flat picture, not along a
        # part's edge, and its centre of mass is not a part's. Only regions that stand
        # out all round are parts. An edge steps by a few grey levels at least, and in
        # the smoothed picture by more than what the threshold's own choice of pixels
        # makes of its (correlated) noise.
        floor = max(EDGE_FLOOR * float(np.iinfo(img.dtype).max) / 255.0, EDGE_NOISE * noise)
        share = {k: _flat_share(flat, labels, stats, k, limit, floor) for k in kept}
        whole = [k for k in kept if share[k] <= MAX_FLAT_SHARE]
        if not whole:
            k = max(kept, key=lambda j: int(stats[j, cv2.CC_STAT_AREA]))
            raise NoObjectError(
                f"no part stands out as a whole from the background: the outline of the "
                f"largest region ({int(stats[k, cv2.CC_STAT_AREA])} px) lies on no edge "
                f"(a step of {floor:.1f} grey levels) along {share[k]:.0%} of its length: "
                "the threshold crosses the lamp's light or the noise there, not a part's edge"
            )
        kept = whole
        if smoothed:
            for k in kept:
                _fill_specks(labels, stats, centroids, k, limit)
    if not kept:
        largest = int(stats[1:, cv2.CC_STAT_AREA].max()) if n > 1 else 0
        raise NoObjectError(
            f"no part: the largest region has {largest} px, below min_area={limit} px; "
            "smaller regions are ignored as specks: lower min_area to keep a smaller part"
            + (f" (min_area={largest} keeps this one)" if largest else "")
        )
    # Stable ids: top to bottom, then left to right (by bounding box), then raster order
    # of the labels (OpenCV numbers components in raster order of their first pixel).
    kept.sort(key=lambda k: (int(stats[k, cv2.CC_STAT_TOP]), int(stats[k, cv2.CC_STAT_LEFT]), k))
    parts = []
    for i, k in enumerate(kept):
        bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        cut = _cut_edges(stats, k, w, h)
        parts.append(
            Part(
                id=i,
                bbox=(bx + x0, by + y0, bw, bh),
                area=int(stats[k, cv2.CC_STAT_AREA]),
                center_of_mass=(float(centroids[k, 0]) + x0, float(centroids[k, 1]) + y0),
                touches_border=bool(cut),
                cut_edges=tuple(cut),
            )
        )
    return Scene(
        parts=tuple(parts),
        labels=np.asarray(labels, dtype=np.int32),
        label_of=np.array(kept, dtype=np.int32),
        roi=(x0, y0, w, h),
        shape=shape,
        edges=edges,
        level=level,
        min_area=limit,
        flattened=flattened,
        smoothed=smoothed,
    )


#: Up to this many regions their statistics are measured region by region
#: (:func:`_label_regions`); beyond, in OpenCV's labelling pass.
FEW_REGIONS = 16


def _label_regions(
    objects: NDArray[np.bool_],
) -> tuple[int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64]]:
    """The 8-connected regions of ``objects``: their count (the background's included),
    labels, statistics and centroids, as ``cv2.connectedComponentsWithStatsWithAlgorithm``
    gives them with Grana's block-based labelling, for every region but the background
    (row 0, left zero).

    OpenCV's statistics cost three to four times its labelling (an update of a region's
    box and sums at every pixel; more when its threads compete for the cores), while a
    picture holds a few parts: the labelling alone, then per region a few vectorised
    passes (its mask, the mask's bounding box, the box's row and column counts). The
    same integers; the centroids are the same divisions of the same exact integer sums
    (OpenCV's ``double(sum) / area``, Python's correctly rounded ``int / int``: equal
    below 2^53). Salt noise makes thousands of regions: OpenCV's own pass then.
    """
    binary = np.ascontiguousarray(objects).view(np.uint8)
    n, found = cv2.connectedComponentsWithAlgorithm(binary, 8, cv2.CV_32S, cv2.CCL_GRANA)
    if n - 1 > FEW_REGIONS:
        n, found, measured, middles = cv2.connectedComponentsWithStatsWithAlgorithm(
            binary, 8, cv2.CV_32S, cv2.CCL_GRANA
        )
        return (
            n,
            np.asarray(found, dtype=np.int32),
            np.asarray(measured, dtype=np.int32),
            np.asarray(middles, dtype=np.float64),
        )
    labels = np.asarray(found, dtype=np.int32)
    stats = np.zeros((n, 5), dtype=np.int32)
    centroids = np.zeros((n, 2), dtype=np.float64)
    for k in range(1, n):
        mask = (labels == k).view(np.uint8)  # 1 on the region
        x, y, w, h = cv2.boundingRect(mask)
        box = mask[y : y + h, x : x + w]
        # Column and row counts (exact in int32), then exact int64 moments.
        cols = cv2.reduce(box, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
        rows = cv2.reduce(box, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
        area = int(cols.sum())
        sum_x = int(cols @ np.arange(x, x + w, dtype=np.int64))
        sum_y = int(rows @ np.arange(y, y + h, dtype=np.int64))
        stats[k] = (x, y, w, h, area)
        centroids[k] = (sum_x / area, sum_y / area)
    return n, labels, stats, centroids


def _mask_rule(given: NDArray[np.generic]) -> tuple[NDArray[np.bool_], str]:
    """A mask's part pixels, and the rule that chose them (for the reason).

    A bool mask: ``True``. A mask of only 0 and 1 (any dtype): the 1s. Otherwise an 8-bit
    mask is part from 128 up and a 16-bit one from 32768 up (half the range): a mask saved
    as JPEG rings around its edges (grey levels 1 to 127 outside a 0/255 outline), which
    "non-zero" would make part. Other dtypes are refused unless 0/1: no half of their
    range is a convention.
    """
    mask: NDArray[Any] = np.asarray(given)
    if mask.dtype == np.bool_:
        return mask, "True"
    lo, hi = mask.min(), mask.max()
    if lo >= 0 and hi <= 1 and (mask.dtype.kind in "ui" or bool(np.all((mask == 0) | (mask == 1)))):
        return mask != 0, "value 1 of a 0/1 mask"
    if mask.dtype == np.uint8:
        return mask >= 128, ">= 128, half the 8-bit range"
    if mask.dtype == np.uint16:
        return mask >= 32768, ">= 32768, half the 16-bit range"
    raise DualGraspError(
        f"a mask of {mask.dtype} with values {lo} to {hi}: a mask must be bool, uint8 or "
        "uint16 (part from half the range up), or hold only 0 and 1"
    )


def _segment(
    crop: NDArray[np.generic], threshold: int | None, invert: bool | None
) -> tuple[NDArray[np.bool_], NDArray[np.generic], float, bool, bool, float]:
    """The object class of the work area (flattened, checked against the noise).

    Returns the object pixels, the picture their edges lie in, its threshold (bright
    class ``> level``), whether it was flattened and smoothed, and the smoothed
    picture's noise (grey levels; 0 when not smoothed).
    """
    flat = crop
    t: int | None = threshold
    polarity = invert
    flattened = smoothed = False
    noise = 0.0
    if threshold is None and int(crop.min()) != int(crop.max()):
        flat, t, flattened, fit = _flatten(crop, invert)
        standout = _stand_out(flat, t, invert, fit)
        if standout is not None:
            flat, t, polarity, noise = standout
            smoothed = True
    objects = segment_image(flat, threshold=t, invert=polarity)
    level = float(t if t is not None else _otsu(np.ascontiguousarray(crop)))
    return objects, flat, level, flattened, smoothed, noise


def _regions(
    objects: NDArray[np.bool_], limit: int
) -> tuple[int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64], list[int]]:
    """Connected regions (8-connected) and the labels of those of ``limit`` px or more."""
    n, labels, stats, centroids = _label_regions(objects)
    # Vectorised: salt noise makes hundreds of thousands of regions, nearly all specks.
    kept = (np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= limit) + 1).tolist()
    return (
        int(n),
        np.asarray(labels, dtype=np.int32),
        np.asarray(stats, dtype=np.int32),
        np.asarray(centroids, dtype=np.float64),
        kept,
    )


def _fill_specks(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    k: int,
    limit: int,
) -> None:
    """Give region ``k`` its holes of fewer than ``limit`` px (in place: its labels,
    area and centroid).

    In a smoothed noisy picture the threshold leaves pinholes in a part where its level
    comes near the threshold (the lamp's side of it): specks of the background class, as
    the regions below ``limit`` are specks of the parts' class, and not holes, whose
    absence would move the part's centre of mass to the other side (3 to 4 px on a 400
    px plate).
    """
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    window = labels[by : by + bh, bx : bx + bw]  # a view: filled in place
    n, holes, hole, inside = _holes(window, k)
    speck = inside & (hole[:, cv2.CC_STAT_AREA] < limit)
    if n < 2 or not bool(speck.any()):
        return
    window[speck[holes]] = k
    mask = (window == k).view(np.uint8)
    cols = cv2.reduce(mask, 0, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
    rows = cv2.reduce(mask, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S).ravel().astype(np.int64)
    area = int(cols.sum())
    stats[k, cv2.CC_STAT_AREA] = area
    centroids[k] = (
        int(cols @ np.arange(bx, bx + bw, dtype=np.int64)) / area,
        int(rows @ np.arange(by, by + bh, dtype=np.int64)) / area,
    )


def _holes(
    labels: NDArray[np.int32], k: int
) -> tuple[int, NDArray[np.int32], NDArray[np.int32], NDArray[np.bool_]]:
    """The regions of everything but region ``k`` in ``labels`` (4-connected: the dual of
    the regions' 8-connectivity): their count, labels and statistics, and which of them
    reach no edge of ``labels`` (the holes of ``k``; label 0, ``k`` itself, is none)."""
    h, w = labels.shape
    rest = np.ascontiguousarray(labels != k).view(np.uint8)
    n, hole_labels, stats, _ = cv2.connectedComponentsWithStats(rest, connectivity=4)
    x, y = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
    inside = (
        (x > 0)
        & (y > 0)
        & (x + stats[:, cv2.CC_STAT_WIDTH] < w)
        & (y + stats[:, cv2.CC_STAT_HEIGHT] < h)
    )
    inside[0] = False
    return int(n), np.asarray(hole_labels, np.int32), np.asarray(stats, np.int32), inside


def _flat_share(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    limit: int,
    floor: float,
) -> float:
    """The share of region ``k``'s outline that lies on no edge of ``picture``.

    At each outline pixel the step across the outline is the mean of ``picture`` over
    the region's pixels ``EDGE_BAND`` px inside minus that over the background's
    (label 0) as far outside, both within ``EDGE_WINDOW`` px of it; the part's edge step
    is the 90th percentile of the steps (signed as the region's median step). A pixel
    lies on no edge when its step is below half the edge step, and the whole outline
    when the edge step is below ``floor`` (grey levels): a threshold crossing a lamp's
    smooth light steps by its slope over the bands' distance (one to three grey levels)
    and, in a smoothed picture, by what its choice of pixels makes of their correlated
    noise (up to four times its standard deviation); a part's edge by its contrast.

    The outline is the outer one and those of the region's holes of ``limit`` px or
    more (a hole's outside is the hole); its pixels within ``FRAME_MARGIN`` + 1 px of
    the work area's edge are the cut, not looked at.
    """
    h, w = labels.shape
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    pad = EDGE_BAND[1] + EDGE_WINDOW + 1
    x0, y0 = max(bx - pad, 0), max(by - pad, 0)
    x1, y1 = min(bx + bw + pad, w), min(by + bh + pad, h)
    window = labels[y0:y1, x0:x1]
    # Masks of 0 / 1 and OpenCV's saturating operations: each band is the difference of
    # two nested ones.
    region = (window == k).view(np.uint8)
    # Square bands (separable, five times cheaper than round ones in OpenCV).
    near, far = (np.ones((2 * r + 1, 2 * r + 1), np.uint8) for r in EDGE_BAND)
    rep = cv2.BORDER_REPLICATE
    inside = cv2.subtract(
        cv2.erode(region, near, borderType=rep), cv2.erode(region, far, borderType=rep)
    )
    outside = cv2.bitwise_and(
        cv2.subtract(cv2.dilate(region, far), cv2.dilate(region, near)),
        (window == 0).view(np.uint8),
    )
    # The outer outline and those of holes of ``limit`` px or more (a hole of the
    # background class moves the centre of mass as much as a missing piece does); the
    # noise's pinholes are specks, no edge.
    contours, tree = cv2.findContours(region, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    traced = [
        c
        for c, (_, _, _, parent) in zip(contours, tree[0], strict=True)
        if parent < 0 or cv2.contourArea(c) >= limit
    ]
    cols, rows = np.vstack(traced).reshape(-1, 2).T
    margin = int(FRAME_MARGIN) + 1
    on = (
        (cols + x0 >= margin)
        & (rows + y0 >= margin)
        & (cols + x0 < w - margin)
        & (rows + y0 < h - margin)
    )
    rows, cols = rows[on], cols[on]
    if rows.size == 0:
        return 0.0
    grey: NDArray[Any] = np.ascontiguousarray(picture[y0:y1, x0:x1])
    # Window sums at the outline pixels from integral images (a box filter would sum
    # every pixel's window).
    wh, ww = region.shape
    r0, r1 = np.maximum(rows - EDGE_WINDOW, 0), np.minimum(rows + EDGE_WINDOW + 1, wh)
    c0, c1 = np.maximum(cols - EDGE_WINDOW, 0), np.minimum(cols + EDGE_WINDOW + 1, ww)

    def total(a: NDArray[Any]) -> NDArray[np.float64]:
        s = cv2.integral(a, sdepth=cv2.CV_64F)  # exact: integers below 2^53
        return np.asarray(s[r1, c1] - s[r0, c1] - s[r1, c0] + s[r0, c0], dtype=np.float64)

    n_in, n_out = total(inside), total(outside)
    both = (n_in > 0) & (n_out > 0)
    if not bool(both.any()):
        return 0.0
    sum_in = total(cv2.bitwise_and(grey, grey, mask=inside))
    sum_out = total(cv2.bitwise_and(grey, grey, mask=outside))
    step = sum_in[both] / n_in[both] - sum_out[both] / n_out[both]
    step = step if float(np.median(step)) >= 0.0 else -step
    edge = float(np.percentile(step, 90))
    if edge < floor:
        return 1.0
    return float(np.count_nonzero(step < 0.5 * edge)) / float(step.size)


def _cut_edges(stats: NDArray[np.int32], k: int, w: int, h: int) -> list[Edge]:
    """The edges of a ``w`` x ``h`` work area that region ``k`` reaches (as a part's
    ``cut_edges``)."""
    bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
    cut: list[Edge] = []
    if bx == 0:
        cut.append("left")
    if by == 0:
        cut.append("top")
    if bx + bw == w:
        cut.append("right")
    if by + bh == h:
        cut.append("bottom")
    return cut


def _on_a_belt(
    labels: NDArray[np.int32], stats: NDArray[np.int32], kept: list[int], limit: int
) -> bool:
    """Whether the border's class was the wrong background: a part on a belt or tray
    whose fixtures (side rails) hold most of the picture's border.

    Then the "part" is the belt itself: one part spans the work area (it reaches two
    opposite edges) and has a hole of at least ``limit`` px fully in view (the real part,
    of the other class), and every part fully in view lies in one of its holes (the belt
    seen through a real part's own hole: a plate with a bore). A part that spans the frame
    is planned by nobody (it is cut), so taking its hole costs nothing when the picture
    really is of such a part; a part fully in view outside its holes keeps the border's
    choice.
    """
    h, w = labels.shape
    in_view = [k for k in kept if not _cut_edges(stats, k, w, h)]
    for k in kept:
        cut = _cut_edges(stats, k, w, h)
        if not ({"left", "right"} <= set(cut) or {"top", "bottom"} <= set(cut)):
            continue
        _, hole_labels, hole, inside = _holes(labels, k)
        if not bool(np.any(inside & (hole[:, cv2.CC_STAT_AREA] >= limit))):
            continue
        if all(inside[hole_labels[_a_pixel(labels, stats, j)]] for j in in_view):
            return True
    return False


#: A belt meets each of the two edges it reaches along at least this share (inverse) of
#: its width: a part cut by the frame at one end (a third of a belt's width, say) still
#: leaves it most of that edge.
BELT_REACH = 3
#: The belt's edges along the rails are taken this many px inside them: the blurred
#: transition from rail to belt holds grey levels of neither (what lies deeper in it,
#: JPEG ringing, is ``RAIL_EDGE``'s). A plate 3 px from a rail keeps its edge there (2
#: would put it within ``FRAME_MARGIN`` of the belt's edge: below the quality floor).
BELT_MARGIN = 1


def _belt_band(
    n: int,
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    kept: list[int],
    limit: int,
) -> tuple[int, int, int, int] | None:
    """The belt of a picture of a belt between rails, as ``(x, y, w, h)`` in the work
    area, or ``None``; from the regions as :func:`_regions` gives them.

    The belt is a part that reaches two opposite edges (``left`` and ``right``, or
    ``top`` and ``bottom``) along at least a third of its extent on each, within a band
    narrower than the work area (the rails lie beyond, in the other class): a belt meets
    the frame along its whole width, where a large part cut by two edges meets it along
    a chord. Every other part must lie within the band, so that nothing found is lost
    by looking there alone. The rails and the belt are two classes of the picture's
    threshold, and a part on the belt, of a third grey level, shares a class with one
    of them (merged with the belt, or with a rail it touches, its bore seen as a part):
    only on the belt alone are the belt and the part the two classes.
    """
    h, w = labels.shape
    for k in kept:
        bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        cut = set(_cut_edges(stats, k, w, h))
        across = {"left", "right"} <= cut and bh < h - 2 * BELT_MARGIN
        along = {"top", "bottom"} <= cut and bw < w - 2 * BELT_MARGIN
        if across == along:  # neither, or a part reaching all four edges
            continue
        if across:
            ends = labels[by : by + bh, [0, w - 1]] == k
            band = (0, by + BELT_MARGIN, w, bh - 2 * BELT_MARGIN)
        else:
            ends = (labels[[0, h - 1], bx : bx + bw] == k).T
            band = (bx + BELT_MARGIN, 0, bw - 2 * BELT_MARGIN, h)
        reach = np.count_nonzero(ends, axis=0)  # the part's pixels on each of the two edges
        if int(reach.min()) * BELT_REACH < ends.shape[0]:
            continue
        if band[2] < 3 or band[3] < 3:
            continue
        inside = all(
            int(stats[j, cv2.CC_STAT_LEFT]) >= bx
            and int(stats[j, cv2.CC_STAT_TOP]) >= by
            and int(stats[j, cv2.CC_STAT_LEFT] + stats[j, cv2.CC_STAT_WIDTH]) <= bx + bw
            and int(stats[j, cv2.CC_STAT_TOP] + stats[j, cv2.CC_STAT_HEIGHT]) <= by + bh
            for j in kept
            if j != k
        )
        if inside:
            return band
    return None


#: A region of the belt lying wholly within this many px of a rail is the rail's edge
#: (the blur's transition, a JPEG's ringing, which stays within the 8 px block holding
#: the edge), not a part.
RAIL_EDGE = 8


def _on_the_belt(
    area: NDArray[np.generic], band: tuple[int, int, int, int], limit: int
) -> tuple[
    NDArray[np.bool_],
    NDArray[np.generic],
    float,
    bool,
    bool,
    float,
    tuple[int, NDArray[np.int32], NDArray[np.int32], NDArray[np.float64], list[int]],
]:
    """:func:`_segment` and :func:`_regions` of the belt ``band`` (``x, y, w, h`` in the
    work area ``area``) alone: the belt is the background, its class the one whose
    background fit is the belt (:func:`_belt_is_bright`); regions along a rail's edge
    are dropped.

    Raises
    ------
    NoObjectError
        Nothing but the belt (an empty belt).
    """
    bx, by, bw, bh = band
    crop = area[by : by + bh, bx : bx + bw]
    # Rails above and below (the band is as wide as the work area): the belt meets the
    # frame at its left and right ends.
    across = bw == area.shape[1]
    where = f"rows {by} to {by + bh - 1}" if across else f"columns {bx} to {bx + bw - 1}"
    try:
        bright_belt = _belt_is_bright(np.ascontiguousarray(crop))
        segmented = _segment(crop, None, bright_belt)  # invert=True: dark parts
    except NoObjectError as exc:
        raise NoObjectError(
            f"no part on the belt (what spans the work area, {where}): {exc.detail}"
        ) from exc
    n, labels, stats, centroids, kept = _regions(segmented[0], limit)
    side_lo = stats[:, cv2.CC_STAT_TOP] if across else stats[:, cv2.CC_STAT_LEFT]
    extent = stats[:, cv2.CC_STAT_HEIGHT] if across else stats[:, cv2.CC_STAT_WIDTH]
    depth = bh if across else bw
    kept = [
        k
        for k in kept
        if not (side_lo[k] + extent[k] <= RAIL_EDGE or side_lo[k] >= depth - RAIL_EDGE)
    ]
    if not kept:
        raise NoObjectError(
            f"no part on the belt (what spans the work area, {where}): only the rails' "
            "edges stand out from it"
        )
    return (*segmented, (n, labels, stats, centroids, kept))


def _belt_is_bright(crop: NDArray[np.generic]) -> bool:
    """Whether the belt is the bright class of its band: of the two polarities' robust
    background fits, those that take in most of the band (the belt is most of it), the
    one that fits closer (the smaller noise: the belt is one smooth surface).

    Not the class of the band's border (its sides run along the rails, a transition
    or JPEG ringing of neither level), nor of its two ends: under a lamp along the belt
    the ends differ by more than a part differs from the belt, and Otsu's threshold of
    the raw band splits the belt into its dim and its bright end. Nor the larger share
    alone: a fit started on a part can swallow the whole band with a noise of many grey
    levels.
    """
    level = _otsu(crop)
    scores = []
    for dark_parts in (True, False):
        fit = _fit_background(crop, dark_parts, level)
        if fit is None:
            scores.append((False, -math.inf))
            continue
        share = float(np.count_nonzero(fit[2])) / fit[2].size
        scores.append((2 * share >= 1.0, -fit[3]))
    return scores[0] >= scores[1]


def _a_pixel(labels: NDArray[np.int32], stats: NDArray[np.int32], k: int) -> tuple[int, int]:
    """(row, column) of one pixel of region ``k``, found in its bounding box."""
    x, y = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
    bh, bw = int(stats[k, cv2.CC_STAT_HEIGHT]), int(stats[k, cv2.CC_STAT_WIDTH])
    box = labels[y : y + bh, x : x + bw]
    row, col = np.unravel_index(int(np.argmax(box == k)), box.shape)
    return y + int(row), x + int(col)


def _size(shape: tuple[int, ...]) -> str:
    if len(shape) < 2:
        return f"of shape {shape}"
    extra = f" x {shape[2]} channels" if len(shape) > 2 else ""
    return f"{shape[1]} x {shape[0]} px{extra}"


def part_mask(scene: Scene, part: Part) -> tuple[NDArray[np.bool_], tuple[int, int]]:
    """The part's own pixels within its bounding box, and the box's offset ``(x, y)``."""
    x, y, w, h = part.bbox
    rx, ry = scene.roi[0], scene.roi[1]
    window = scene.labels[y - ry : y - ry + h, x - rx : x - rx + w]
    return window == scene.label_of[part.id], (x, y)


def frame_points(points: NDArray[np.float64], roi: tuple[int, int, int, int]) -> NDArray[np.bool_]:
    """Which boundary points lie on the frame or the work area ``roi``'s edge (no surface).

    A point is on it when it is within ``FRAME_MARGIN`` px of an edge that cuts the
    picture (``x = x0 - 0.5`` on the left, ``x0 + w - 0.5`` on the right, likewise in
    ``y``: pixel centres are integers, the picture ends half a pixel beyond them).
    """
    x0, y0, w, h = roi
    p = np.asarray(points, dtype=np.float64)
    left = p[:, 0] - (x0 - 0.5)
    right = (x0 + w - 0.5) - p[:, 0]
    top = p[:, 1] - (y0 - 0.5)
    bottom = (y0 + h - 0.5) - p[:, 1]
    nearest = np.minimum(np.minimum(left, right), np.minimum(top, bottom))
    return np.asarray(nearest < FRAME_MARGIN)


def choose_part(parts: Sequence[Part]) -> Part:
    """``objects="largest"``: the largest part fully in view, else the largest cut one.

    Of equal areas the lowest ``id``.
    """
    whole = [p for p in parts if not p.touches_border]
    pool = whole or list(parts)
    return max(pool, key=lambda p: (p.area, -p.id))


def part_at(scene: Scene, x: float, y: float) -> Part:
    """``at=x,y``: the part holding that pixel, else the nearest within ``NEAREST_PART_PX``.

    A point outside the scene's ``roi`` is looked for too: a point outside the work area
    the caller gave is refused before segmenting (:func:`check_in_work_area`), and one
    on a belt's rail (the scene's ``roi`` is then the belt) may be next to a part.

    Raises
    ------
    InvalidParameterError
        ``(x, y)`` is not two finite numbers.
    NoObjectError
        No part within ``NEAREST_PART_PX`` px (the detail gives the distance).
    """
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InvalidParameterError("at must be two finite numbers x,y (px)")
    col, row = round(x), round(y)
    rx, ry, rw, rh = scene.roi
    part_of = {int(label): part for label, part in zip(scene.label_of, scene.parts, strict=True)}
    if rx <= col < rx + rw and ry <= row < ry + rh:
        held = part_of.get(int(scene.labels[row - ry, col - rx]))
        if held is not None:
            return held
    # Distance from (x, y) to the nearest pixel centre of each part, looked for only in
    # the window NEAREST_PART_PX around it.
    reach = math.ceil(NEAREST_PART_PX) + 1
    c0, c1 = max(col - reach - rx, 0), min(col + reach - rx + 1, rw)
    r0, r1 = max(row - reach - ry, 0), min(row + reach - ry + 1, rh)
    best: tuple[float, int] | None = None
    if c0 < c1 and r0 < r1:
        window = scene.labels[r0:r1, c0:c1]
        rows, cols = np.nonzero(np.isin(window, scene.label_of))
        if rows.size:
            d = np.hypot(cols + c0 + rx - x, rows + r0 + ry - y)
            k = int(np.argmin(d))  # the first of equal distances, in raster order
            best = (float(d[k]), int(window[rows[k], cols[k]]))
    if best is not None and best[0] <= NEAREST_PART_PX:
        return part_of[best[1]]
    # Nothing in the window: the distance to the nearest part's pixels, exactly.
    dist = min(_distance_to_part(scene, p, x, y) for p in scene.parts) if best is None else best[0]
    off = ""
    if not (rx - 0.5 <= x <= rx + rw - 0.5 and ry - 0.5 <= y <= ry + rh - 0.5):
        # Not the caller's work area (checked before segmenting): a belt's, the rails off.
        off = f" (parts were looked for only in {rx},{ry},{rw},{rh}: the belt between the rails)"
    raise NoObjectError(
        f"no part at ({x:g}, {y:g}): the nearest one is {dist:.1f} px away, more than "
        f"{NEAREST_PART_PX:g} px{off}"
    )


def check_in_work_area(x: float, y: float, roi: tuple[int, int, int, int]) -> None:
    """``at=x,y`` must lie in the work area ``roi``: parts are looked for only there.

    Its pixels' edges are half a pixel beyond their centres, as the picture's.

    Raises
    ------
    InvalidParameterError
        ``(x, y)`` is outside the work area.
    """
    rx, ry, rw, rh = roi
    if not (rx - 0.5 <= x <= rx + rw - 0.5 and ry - 0.5 <= y <= ry + rh - 0.5):
        raise InvalidParameterError(
            f"at ({x:g}, {y:g}) is outside the work area roi {rx},{ry},{rw},{rh}: parts are "
            "looked for only in the work area"
        )


def _distance_to_part(scene: Scene, part: Part, x: float, y: float) -> float:
    own, (ox, oy) = part_mask(scene, part)
    rows, cols = np.nonzero(own)
    return float(np.min(np.hypot(cols + ox - x, rows + oy - y)))
