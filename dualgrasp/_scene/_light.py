"""Light and background: the background surface, its noise, and the threshold of the
parts' class (flattened, checked against the noise, or from the smoothed picture).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from .._arrays import median
from .._errors import NoObjectError
from .._image import _bright_is_background, _otsu, segment_image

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
#: The background fit reads every ``FLAT_STEP``-th pixel of every ``FLAT_STEP``-th row,
#: every few more on a big picture: about ``FLAT_SAMPLES`` samples at most (ample for
#: six coefficients and a median).
FLAT_STEP = 8
FLAT_SAMPLES = 40_000
#: A sure edge (:func:`_sure_step`) steps by at least this share of the threshold's
#: distance from the background's level: the whole of it, the step of an edge whose
#: inside lies past the threshold and whose outside lies at the background's level.
SURE_EDGE = 1.0
#: The background's level for :func:`_sure_step` is read on every ``SURE_GRID``-th pixel
#: of every ``SURE_GRID``-th row (a median: a sixteenth of the pixels fix it).
SURE_GRID = 4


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
    image: NDArray[np.generic], invert: bool | None, level: int, *, from_border: bool = False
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
    if from_border:
        # The background to start is its class on the grid's outermost rows and columns
        # (the border is the background), and of the rest of its class only what lies
        # within the clip of a plane through those: not an object the threshold put in
        # the background's class (a key's body around its engraved letters).
        grid = np.zeros((math.ceil(h / step), math.ceil(w / step)), dtype=np.bool_)
        grid[[0, -1], :] = grid[:, [0, -1]] = True
        on = background & grid.ravel()
        if int(np.count_nonzero(on)) >= 12:
            # A plane through the border (a lamp to one side tilts it), by least squares:
            # a quadric is undetermined when the background meets only two opposite edges
            # of the border (a belt between rails).
            plane = basis[on][:, :3]
            tilt = np.linalg.lstsq(plane, sample[on], rcond=None)[0]
            residual = sample - basis[:, :3] @ tilt
            spread = _robust_sigma(residual[on])
            background &= np.abs(residual) <= max(FLAT_CLIP * spread, 1.0)
    # The rounds depend on the samples, the grid and the starting background alone: a
    # fit that starts where a recent one did ends where it did (the surround rule's fit
    # from the border, on a picture whose border plane keeps the first fit's background).
    key = (h, w, step, sample.tobytes(), background.tobytes())
    try:  # (one look-up: another thread may drop the entry meanwhile)
        return _RECENT_FITS[key]
    except KeyError:
        pass
    result = _robust_rounds(sample, basis, background, step)
    _RECENT_FITS[key] = result
    while len(_RECENT_FITS) > _RECENT_FITS_KEPT:
        _RECENT_FITS.pop(next(iter(_RECENT_FITS)), None)  # the oldest (insertion order)
    return result


#: The last few background fits by their exact inputs (a picture is fitted twice at
#: most: its segmentation's fit, and the surround rule's from the border). Forgotten
#: when the next picture's parts are looked for (:func:`_forget_fits`): a picture planned
#: again is fitted again, so that planning one picture over and over (a benchmark) costs
#: what a new picture costs.
_RECENT_FITS: dict[tuple[int, int, int, bytes, bytes], _Fit | None] = {}
_RECENT_FITS_KEPT = 2


def _forget_fits() -> None:
    """Forget the recent background fits (a new picture)."""
    _RECENT_FITS.clear()


def _robust_rounds(
    sample: NDArray[np.float64],
    basis: NDArray[np.float64],
    background: NDArray[np.bool_],
    step: int,
) -> _Fit | None:
    """The rounds of :func:`_fit_background` from the background samples ``background``
    (its result, read-only)."""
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
    if result is not None:
        for array in result[:3]:
            array.flags.writeable = False  # shared by the fits that start alike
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


def _curvature_sigma(samples: NDArray[np.float64]) -> float:
    """The noise of a grid of samples from their second differences along rows and
    columns, ``s[i-1] - 2 s[i] + s[i+1]`` (of independent noise: variance 6 sigma^2),
    divided by sqrt(6): blind to the parts' level, as :func:`_neighbour_sigma`, and to a
    light that varies linearly over three samples too (a lamp's slope is no noise). As
    :func:`_robust_sigma`, bounded below as in :func:`_spread_near` (integer levels). The
    idea of Immerkaer's estimator (J. Immerkaer, "Fast noise variance estimation", CVIU
    64(2), 1996), which differences away the picture's structure, on a sparse grid."""
    if min(samples.shape) < 3:
        return 0.0
    d = np.concatenate(
        (
            (samples[:, :-2] - 2.0 * samples[:, 1:-1] + samples[:, 2:]).ravel(),
            (samples[:-2, :] - 2.0 * samples[1:-1, :] + samples[2:, :]).ravel(),
        )
    )
    sigma = _robust_sigma(d)
    return max(sigma, _spread_near(d - float(np.median(d)), sigma)) / math.sqrt(6.0)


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


def _sure_step(
    picture: NDArray[np.generic], objects: NDArray[np.bool_], level: float, floor: float
) -> float:
    """The step (grey levels) from which an outline pixel lies on an edge whatever the
    rest of its region's outline steps: ``SURE_EDGE`` times the distance between the
    threshold ``level`` of ``picture`` (bright class ``> level``) and the background's
    level (the median of the pixels outside ``objects``), at least ``floor``; infinite
    when every pixel is an object's.

    The edge rule (:func:`._regions._edge_evidence`) calls an outline pixel flat when its
    step is below half its region's edge step (the 90th percentile of its steps): a
    threshold crossing a lamp's smooth light steps by the light's slope over the bands'
    few pixels, a part's edge by its contrast. A part whose own contrast varies along its
    outline (a key's highlights beside its shaded blade, a printed jigsaw piece) then
    has flat stretches where its edge is plain: a silver key on dark wood steps by 60 to
    90 grey levels along its blade and by 175 at its highlights. A step as large as the
    threshold's distance from the background is an edge of its own: the pixels inside
    lie past the threshold and those outside at the background's level, which a
    threshold crossing of smooth light (inside and outside both within its slope of the
    threshold) never gives.
    """
    grid = np.asarray(picture)[::SURE_GRID, ::SURE_GRID][~objects[::SURE_GRID, ::SURE_GRID]]
    if grid.size == 0:
        return math.inf
    base = float(np.median(grid))
    return max(SURE_EDGE * abs(level + 0.5 - base), floor)


def _background_residual(
    picture: NDArray[np.generic], dark_parts: bool, otsu: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], float] | None:
    """The background model of ``picture`` (a work area as given): the coefficients of
    its robust surface, fitted as :func:`flatten_background` fits it but started from
    the border (:func:`_fit_background` with ``from_border``; the background the bright
    class of Otsu's threshold when ``dark_parts``), the picture's size (h, w) for
    :func:`_surface_at`,
    and the tolerance (grey levels) within which a pixel is background: the test by
    which the fit takes a sample as background, ``FLAT_CLIP`` robust standard
    deviations of its residuals (the noise, and what the surface does not follow of the
    light), at least one grey level. ``None`` when there is nothing to fit. ``otsu``:
    Otsu's threshold of ``picture``, when known.
    """
    img = np.ascontiguousarray(picture)
    level = _otsu(img) if otsu is None else otsu
    fit = _fit_background(img, dark_parts, level, from_border=True)
    if fit is None:
        return None
    coef, _, _, sigma, _ = fit
    h, w = img.shape[:2]
    return coef, np.array([h, w], dtype=np.float64), max(FLAT_CLIP * sigma, 1.0)


#: Rows of the background surface evaluated at once by :func:`_surface_over` (its float64
#: temporaries: a few MB on a 12 MP picture's rows).
SURFACE_ROWS = 64


def _surface_over(
    coef: NDArray[np.float64], size: NDArray[np.float64], shape: tuple[int, int]
) -> NDArray[np.float32]:
    """:func:`_surface_at` at every pixel of a picture of ``shape`` (h, w), rounded to
    float32: the same float64 operations in the same order on the same coordinates, by
    broadcasting a block of rows against the columns (no grid of coordinates, bounded
    temporaries), so the same values bit for bit."""
    h, w = shape
    u = np.arange(w, dtype=np.float64) / max(float(size[1]) - 1.0, 1.0) - 0.5
    v = np.arange(h, dtype=np.float64) / max(float(size[0]) - 1.0, 1.0) - 0.5
    c = [float(x) for x in coef]
    # The column terms once: _surface_at's ``c0 + c1 u``, ``c3 u u`` and ``c4 u``.
    row_free, uu, cu = c[0] + c[1] * u, c[3] * u * u, c[4] * u
    out = np.empty((h, w), dtype=np.float32)
    for r in range(0, h, SURFACE_ROWS):
        b = v[r : r + SURFACE_ROWS, None]
        out[r : r + b.shape[0]] = row_free + c[2] * b + uu + cu * b + c[5] * b * b
    return out


def _surface_at(
    coef: NDArray[np.float64],
    size: NDArray[np.float64],
    rows: NDArray[np.intp],
    cols: NDArray[np.intp],
) -> NDArray[np.float64]:
    """The background surface of :func:`_fit_background` (coefficients ``coef``, fitted
    on a picture of ``size`` (h, w)) at the pixels ``rows``, ``cols``."""
    h, w = float(size[0]), float(size[1])
    u = cols.astype(np.float64) / max(w - 1.0, 1.0) - 0.5
    v = rows.astype(np.float64) / max(h - 1.0, 1.0) - 0.5
    c = [float(x) for x in coef]
    return np.asarray(
        c[0] + c[1] * u + c[2] * v + c[3] * u * u + c[4] * u * v + c[5] * v * v,
        dtype=np.float64,
    )
