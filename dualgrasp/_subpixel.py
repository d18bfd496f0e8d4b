"""Stage 1c (robust profile): the pixel boundary made sub-pixel, between boundary and normals.

A pixel boundary is a staircase on the pixel grid, so tangents fitted to it depend on how
the part lies on that grid. This stage puts the boundary where the grey levels say the
edge is and, where they cannot say (a binary image, or no image at all), smooths the
staircase away. Method and reasons: ``docs/robust.md``; coordinates and orientation:
``docs/conventions.md``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from ._arrays import median, roll
from ._boundary import segment_lengths
from ._errors import InvalidParameterError
from ._image import _otsu
from ._normals import corner_indices
from ._types import Boundary

__all__ = ["GREY_EDGE_NOISE", "STAIRCASE_NOISE", "picture_noise", "subpixel_boundary"]

FloatArray = NDArray[np.float64]

#: Gaussian smoothing (px of arc length) of a staircase: a binary image's edge, or a
#: pixel chain given as points. Wide enough to flatten the short steps of a digital line,
#: narrow enough to keep bends that are not corners (corners it does not cross); the
#: long, rare steps of a nearly axis-aligned line are left to the tangent fit, whose
#: window spans them.
SIGMA_STAIRCASE = 1.5
#: Position noise (px) a binary picture's pixel staircase leaves on the boundary after the
#: smoothing: the edge is known to within its pixel (uniform over 1 px: ``1 / sqrt(12)``
#: px), averaged over the ``2 sqrt(pi) SIGMA_STAIRCASE`` px a Gaussian of that width
#: weighs: 0.125 px. A binary picture shows no sensor noise (the threshold took it): what
#: its outline does beyond this is its shape (``docs/robust.md``, "Measurement").
STAIRCASE_NOISE = float(1.0 / np.sqrt(12.0) / np.sqrt(2.0 * np.sqrt(np.pi) * 1.5))
#: Position error (px) of the sub-pixel crossing itself on a clean 8-bit grey edge (the
#: bilinear interpolant's bias, the grey levels' rounding): the boundary noise measured on
#: anti-aliased discs of radius 20-250 px is 0.024-0.034 px.
GREY_EDGE_NOISE = 0.035
#: Most boundary points :func:`picture_noise` reads the grey levels about.
NOISE_SAMPLES = 512
#: Gaussian smoothing (px) of a boundary placed on grey levels: only the crossings' noise.
SIGMA_GREY = 0.7
#: Smoothing (px) of the pixel chain for the directions along which grey levels are read.
SIGMA_DIRECTION = 2.0
#: A boundary given as points is resampled when consecutive points are farther apart (px).
MAX_SPACING = 1.5
#: Most points of a resampled boundary given as points (bounds the work on huge outlines).
MAX_RESAMPLED = 20_000
#: The edge is looked for along the outward normal from ``-PROFILE_IN`` to ``PROFILE_OUT``
#: px about each boundary pixel centre, sampled every ``PROFILE_STEP`` px. The edge of the
#: segmentation lies within a pixel diagonal of the boundary pixels' centres.
PROFILE_IN = 1.5
PROFILE_OUT = 2.5
PROFILE_STEP = 0.25
#: Fraction of the pixels about the boundary that must hold an intermediate grey level
#: (in the middle half between the background and object levels) for the edge to count as
#: grey; a binary image has none, an anti-aliased or blurred edge some 10 % and more.
MIN_GREY_FRACTION = 0.02
#: Regula falsi steps on the exact bilinear interpolant within the 0.25 px bracket; the
#: interpolant is quadratic there, so one step leaves an error of about 1e-4 px.
REFINE = 1
# cv2.remap refuses images with a side of SHRT_MAX (32767) px or more.
_REMAP_LIMIT = 32767
# Images up to this many pixels about the boundary are converted to float32 at once;
# larger ones tile by tile, in tiles of _TILE px.
_WHOLE_IMAGE = 1 << 20
_TILE = 128


def subpixel_boundary(
    boundary: Boundary,
    image: NDArray[np.generic] | None,
    *,
    level: float | None = None,
    max_points: int | None = None,
) -> Boundary:
    """Sub-pixel boundary: on the grey-level edge where there is one, smoothed otherwise.

    Parameters
    ----------
    boundary : Boundary
        A pixel boundary from :func:`dualgrasp.boundary_from_mask` with the ``image`` it
        was segmented from, or a boundary given as points (from
        :func:`dualgrasp.boundary_from_points`) with ``image=None``.
    image : (height, width) uint8, uint16 or bool array, or None
        The grey image, in the boundary's coordinates (``docs/conventions.md``).
    level : float, optional
        The segmentation threshold ``t`` in grey levels of the image's own range (the
        bright class is ``image > t``), as given to :func:`dualgrasp.segment_image`.
        ``None``: Otsu's threshold, computed as :func:`dualgrasp.segment_image` does.
    max_points : int, optional
        Without an image: the most points a resampled boundary gets (``MAX_RESAMPLED``
        when omitted, and never more), e.g. a service's point limit, so that resampling
        a polygon's vertices never makes more work than the limit allows.

    Returns
    -------
    Boundary
        Only ``points`` change; the orientation (object on the right), ``center_of_mass``,
        ``area`` (the region's, holes excluded: the outer polygon's own area would count
        the holes), ``orientation_reversed`` and ``image_shape`` are the input's.

        * With an image: the same number of points. The pixel chain is resampled at even
          arc-length steps and each point moved along the (smoothed) outward normal to
          where the bilinearly interpolated image crosses the iso-level; the iso-level is
          the middle of the gap between the grey levels nearest ``t`` on either side among
          the pixels about the boundary (``t + 0.5`` where every level occurs, the
          midpoint of the two levels of a binary image), so the sub-pixel boundary is the
          edge of the very segmentation that gave the pixel boundary. The crossings are
          then evened out along the arc length again and smoothed: ``SIGMA_GREY`` px where
          the edge has grey levels, ``SIGMA_STAIRCASE`` px where the image is binary (the
          crossings of a binary image still form a staircase). A point whose profile does
          not cross the level (noise, a part one pixel thin) is moved by the median of the
          others' moves.
        * Either way, the smoothing stops at corners (bends found as
          :func:`dualgrasp._normals.fit_normals_adaptive` finds them), which so stay sharp.
        * Without an image: a boundary with consecutive points more than ``MAX_SPACING``
          px apart is resampled uniformly along its arc length, at 1 px (at most
          ``MAX_RESAMPLED`` points), so sparse polygon vertices get points all along their
          edges; one whose coordinates are all integers is a pixel chain (possibly with
          its straight runs compressed to their ends): it is resampled evenly if it was
          not, and smoothed with ``SIGMA_STAIRCASE`` px. Other points are kept exactly
          on their polygon (a polygon given as floats is taken as exact).

    Raises
    ------
    InvalidParameterError
        ``image`` is not a 2-D uint8, uint16 or bool array, or ``level`` is not a finite
        number.

    Notes
    -----
    A fixed number of vectorised passes over the points (no loop per point) and over the
    pixels about them only: 2-3 ms for 3000 points, whatever the image size (and 1 ms
    more with ``level=None``, for Otsu's threshold).
    """
    return _subpixel_boundary(boundary, image, level=level, max_points=max_points)[0]


def _subpixel_boundary(
    boundary: Boundary,
    image: NDArray[np.generic] | None,
    *,
    level: float | None = None,
    max_points: int | None = None,
) -> tuple[Boundary, bool]:
    """:func:`subpixel_boundary`, and whether the edge has grey levels (False for a
    binary picture's staircase and for a boundary given as points)."""
    if image is None:
        cap = MAX_RESAMPLED if max_points is None else min(MAX_RESAMPLED, int(max_points))
        if cap < 3:
            raise InvalidParameterError("max_points must be at least 3")
        return _from_points(boundary, cap), False
    img = np.asarray(image)
    if img.dtype == np.bool_:
        img = img.view(np.uint8)
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16) or img.size == 0:
        raise InvalidParameterError(
            f"image must be a 2-D uint8, uint16 or bool array, got {img.dtype} of shape {img.shape}"
        )
    if level is None:
        t = float(_otsu(img))
    else:
        if isinstance(level, bool) or not isinstance(level, int | float | np.integer | np.floating):
            raise InvalidParameterError("level must be a number or None")
        t = float(level)
        if not math.isfinite(t):
            raise InvalidParameterError("level must be a finite number")
    return _from_image(boundary, img, t)


# --------------------------------------------------------------------------- polylines


def _resample(points: FloatArray, count: int) -> FloatArray:
    """``count`` points evenly spaced along the closed polyline, from its first point."""
    seg = segment_lengths(points)
    keep = seg > 0
    if not keep.all():
        points, seg = points[keep], seg[keep]
    cum = np.concatenate(((0.0,), np.cumsum(seg)))
    at = np.arange(count, dtype=np.float64) * (cum[-1] / count)
    closed = np.vstack((points, points[:1]))
    return np.column_stack((np.interp(at, cum, closed[:, 0]), np.interp(at, cum, closed[:, 1])))


def _smooth(points: FloatArray, sigma: float, spacing: float | None = None) -> FloatArray:
    """Circular Gaussian smoothing of an evenly spaced closed polyline (``sigma`` in px;
    ``spacing``: its mean segment length, when the caller has it)."""
    m = points.shape[0]
    if spacing is None:
        spacing = float(segment_lengths(points).mean())
    s = sigma / spacing if spacing > 0 else 0.0
    if s < 0.2:  # narrower than a fifth of a step: the kernel is a single tap
        return points
    half = min(math.ceil(3.0 * s), (m - 1) // 2)
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / s) ** 2)
    kernel /= kernel.sum()
    ext = points[np.arange(-half, m + half) % m]
    return np.column_stack(
        (
            np.convolve(ext[:, 0], kernel, mode="valid"),
            np.convolve(ext[:, 1], kernel, mode="valid"),
        )
    )


def _smooth_between_corners(points: FloatArray, sigma: float) -> FloatArray:
    """:func:`_smooth` that does not average across a corner, which so stays sharp.

    Each point is the Gaussian mean of the points of its own stretch between corners
    (:func:`dualgrasp._normals.corner_indices`), the kernel cut at the corners.
    """
    m = points.shape[0]
    spacing = float(segment_lengths(points).mean())
    out = _smooth(points, sigma, spacing)
    corners = corner_indices(points)
    s = sigma / spacing if spacing > 0 else 0.0
    if corners.size == 0 or s < 0.2:
        return out
    half = min(math.ceil(3.0 * s), (m - 1) // 2)
    offsets = np.arange(-half, half + 1)
    kernel = np.exp(-0.5 * (offsets / s) ** 2)
    # Only the points within a kernel of a corner differ from the plain smoothing.
    near = np.unique((corners[:, None] + offsets[None, :]) % m)
    # A stretch starts at its corner: tap j of point i is cut off when a corner c lies in
    # (i, j] (ahead) or (j, i] (behind); counted with prefix sums over the wrapped indices.
    flags = np.zeros(m, dtype=np.intp)
    flags[corners] = 1
    count = np.concatenate(((0,), np.cumsum(flags[np.arange(-half, m + half) % m])))
    i = near[:, None] + half  # positions in the wrapped run
    j = i + offsets[None, :]
    between = count[np.maximum(i, j) + 1] - count[np.minimum(i, j) + 1]
    weights = np.where(between == 0, kernel[None, :], 0.0)
    weights /= weights.sum(axis=1, keepdims=True)
    taps = points[(near[:, None] + offsets[None, :]) % m]
    out[near] = np.einsum("ij,ijk->ik", weights, taps)
    return out


def _signed_area(points: FloatArray) -> float:
    x, y = (points - points.mean(axis=0)).T
    return 0.5 * float(np.dot(x, roll(y, -1)) - np.dot(roll(x, -1), y))


def _with_points(boundary: Boundary, points: FloatArray) -> Boundary:
    return Boundary(
        points=np.ascontiguousarray(points, dtype=np.float64),
        center_of_mass=boundary.center_of_mass,
        area=boundary.area,
        orientation_reversed=boundary.orientation_reversed,
        image_shape=boundary.image_shape,
    )


def _usable(points: FloatArray) -> bool:
    """Finite and still positively oriented (smoothing a tiny boundary could fold it)."""
    return bool(np.all(np.isfinite(points))) and _signed_area(points) > 0


# --------------------------------------------------------------------------- no image


def _from_points(boundary: Boundary, cap: int = MAX_RESAMPLED) -> Boundary:
    p = np.asarray(boundary.points, dtype=np.float64)
    m = p.shape[0]
    digital = bool(np.all(p == np.round(p)))
    seg = segment_lengths(p)
    if float(seg.max(initial=0.0)) > MAX_SPACING:
        count = min(cap, max(m, math.ceil(float(seg.sum()))))
        p = _resample(_canonical_start(p), count)
    elif digital:
        p = _resample(_canonical_start(p), m)
    if digital:
        p = _smooth_between_corners(p, SIGMA_STAIRCASE)
    return _with_points(boundary, p) if _usable(p) else boundary


def _canonical_start(points: FloatArray) -> FloatArray:
    """The closed polyline from its topmost point (leftmost of those): resampled from
    there, a polygon gives the same points whichever vertex its caller listed first, so
    the same part given clockwise or counter-clockwise gets the same grasp."""
    first = int(np.lexsort((points[:, 0], points[:, 1]))[0])
    return roll(points, -first)


# --------------------------------------------------------------------------- image


def _bilinear(img: NDArray[np.generic], x: FloatArray, y: FloatArray) -> FloatArray:
    """Exact bilinear interpolation at ``(x, y)`` (px), the border replicated (any dtype)."""
    h, w = img.shape
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    x0 = np.minimum(x.astype(np.intp), max(w - 2, 0))
    y0 = np.minimum(y.astype(np.intp), max(h - 2, 0))
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    v00, v01 = img[y0, x0].astype(np.float64), img[y0, x1].astype(np.float64)
    v10, v11 = img[y1, x0].astype(np.float64), img[y1, x1].astype(np.float64)
    top = v00 * (1.0 - fx) + v01 * fx
    bottom = v10 * (1.0 - fx) + v11 * fx
    return np.asarray(top * (1.0 - fy) + bottom * fy, dtype=np.float64)


def picture_noise(
    pixel_boundary: NDArray[np.float64],
    points: NDArray[np.float64],
    image: NDArray[np.generic],
    level: float,
    grey: bool | None = None,
) -> float:
    """How far (px) the picture's own noise can move the sub-pixel boundary's points.

    What a picture can get wrong about an edge, not what the edge does (a real outline's
    detail is its shape):

    - a binary picture (no grey levels across the edge, as :func:`subpixel_boundary`
      decides it): its pixel staircase, ``STAIRCASE_NOISE``;
    - a grey one: the sub-pixel crossing's own error on a clean 8-bit edge,
      ``GREY_EDGE_NOISE``, and the sensor's (and JPEG's) grey-level noise over the edge's
      slope, ``sigma_grey / g``, averaged over the ``2 sqrt(pi) SIGMA_GREY`` px the
      crossings' smoothing weighs, added in quadrature. ``sigma_grey`` is the robust
      spread (1.4826 x the median absolute value) of the second difference of pixels 3, 5
      and 7 px either side of the edge along its normal, over ``sqrt(6)``, with the
      grey levels' own quantisation (``1 / sqrt(12)``) added; ``g`` the median slope
      (grey levels per px) across the edge, from 1 px either side.

    Parameters
    ----------
    pixel_boundary : (m, 2) float64 array
        The traced boundary's pixel centres (px), in ``image``'s coordinates.
    points : (k, 2) float64 array
        The sub-pixel boundary (:func:`subpixel_boundary`), object on the right.
    image : (height, width) uint8, uint16 or bool array
        The grey image the boundary was found in.
    level : float
        The segmentation threshold.
    grey : bool, optional
        Whether the edge has grey levels, when the sub-pixel stage has decided it
        (``_subpixel_boundary``); decided here as it does otherwise.

    Returns
    -------
    float
        ``sigma`` (px).
    """
    img = np.asarray(image)
    if img.dtype == np.bool_:
        img = img.view(np.uint8)
    if grey is None:
        pixels = np.rint(np.asarray(pixel_boundary)).astype(np.intp)
        grey = len(pixels) > 0 and _iso_level(img, pixels, level)[1]
    if not grey:
        return STAIRCASE_NOISE
    q = np.asarray(points, dtype=np.float64)
    t = roll(q, -2) - roll(q, 2)
    # Medians of a few hundred points are as good as of all: at most NOISE_SAMPLES of
    # them, evenly spaced along the boundary.
    every = max(1, q.shape[0] // NOISE_SAMPLES)
    q, t = q[::every], t[::every]
    t /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-12)[:, None]
    out = np.column_stack((t[:, 1], -t[:, 0]))  # outward: the object is on the right
    h, w = img.shape

    def at(offset: float, exact: bool = False) -> FloatArray:
        x, y = q[:, 0] + offset * out[:, 0], q[:, 1] + offset * out[:, 1]
        if exact:
            return _bilinear(img, x, y)
        # Whole pixels: interpolation would average the noise away.
        xi = np.clip(np.rint(x).astype(np.intp), 0, w - 1)
        yi = np.clip(np.rint(y).astype(np.intp), 0, h - 1)
        return np.asarray(img[yi, xi], dtype=np.float64)

    slope = float(np.median(np.abs(at(-1.0, True) - at(1.0, True)))) / 2.0
    second = np.concatenate(
        [at(sign * 3.0) - 2.0 * at(sign * 5.0) + at(sign * 7.0) for sign in (1.0, -1.0)]
    )
    spread = 1.4826 * float(np.median(np.abs(second))) / float(np.sqrt(6.0))
    spread = float(np.hypot(spread, 1.0 / np.sqrt(12.0)))
    sensor = spread / max(slope, 1e-12) / float(np.sqrt(2.0 * np.sqrt(np.pi) * SIGMA_GREY))
    return float(np.hypot(sensor, GREY_EDGE_NOISE))


def _iso_level(img: NDArray[np.generic], pixels: NDArray[np.intp], t: float) -> tuple[float, bool]:
    """The crossing level about the boundary pixels, and whether their edge has grey levels."""
    h, w = img.shape
    step = np.arange(-1, 2)
    xs = np.clip(pixels[:, 0, None] + step, 0, w - 1)
    ys = np.clip(pixels[:, 1, None] + step, 0, h - 1)
    v = np.take(img, (ys[:, :, None] * w + xs[:, None, :]).ravel())
    # Grey levels are integers: their counts give the extremes, the means (of exact
    # integer sums, so the same as the floats' means) and the middle's count.
    counts = np.bincount(v).astype(np.int64)
    level = np.arange(counts.size, dtype=np.int64)
    above = level > t
    n_above = int(counts[above].sum())
    if n_above == 0 or n_above == v.size:
        return t + 0.5, False
    present = counts > 0
    below_max = int(level[present & ~above].max())
    above_min = int(level[present & above].min())
    iso = 0.5 * (float(below_max) + float(above_min))
    lo = int(counts[~above] @ level[~above]) / (v.size - n_above)
    hi = int(counts[above] @ level[above]) / n_above
    quarter = 0.25 * (hi - lo)
    middle = int(counts[(level > lo + quarter) & (level < hi - quarter)].sum())
    return iso, middle >= MIN_GREY_FRACTION * v.size


def _from_image(boundary: Boundary, img: NDArray[np.generic], t: float) -> tuple[Boundary, bool]:
    """The sub-pixel boundary on the image, and whether its edge has grey levels."""
    pts = np.asarray(boundary.points, dtype=np.float64)
    m = pts.shape[0]
    h, w = img.shape
    pixels = np.rint(pts).astype(np.intp)
    iso, grey = _iso_level(img, pixels, t)
    # Even spacing first, so that the smoothing and the fits weigh arc length, not pixels
    # (the diagonal steps of a pixel chain are 1.4 times longer than the others).
    origin = _resample(pts, m)
    guide = _smooth(origin, SIGMA_DIRECTION)
    tangent = roll(guide, -1) - roll(guide, 1)
    length = np.hypot(tangent[:, 0], tangent[:, 1])
    tangent /= np.where(length > 0, length, 1.0)[:, None]
    outward = np.column_stack((tangent[:, 1], -tangent[:, 0]))

    # Only the pixels about the boundary are read: the cost does not grow with the image.
    reach = math.ceil(max(PROFILE_IN, PROFILE_OUT)) + 2
    x_lo = max(math.floor(float(origin[:, 0].min())) - reach, 0)
    y_lo = max(math.floor(float(origin[:, 1].min())) - reach, 0)
    x_hi = min(math.ceil(float(origin[:, 0].max())) + reach, w - 1)
    y_hi = min(math.ceil(float(origin[:, 1].max())) + reach, h - 1)
    if x_hi - x_lo < 1 or y_hi - y_lo < 1:  # the boundary is not in this image
        return _from_points(boundary), grey
    crop = img[y_lo : y_hi + 1, x_lo : x_hi + 1]  # a view: converted tile by tile
    local = origin - np.array([x_lo, y_lo], dtype=np.float64)

    steps = np.arange(-PROFILE_IN, PROFILE_OUT + PROFILE_STEP / 2, PROFILE_STEP)
    sx = local[:, 0, None] + steps[None, :] * outward[:, 0, None]
    sy = local[:, 1, None] + steps[None, :] * outward[:, 1, None]
    # OpenCV quantises bilinear weights to 1/32 px: enough to bracket the crossing, which
    # is then refined on the exact interpolant.
    profile = _remap(crop, sx, sy)
    inside_value = img[np.clip(pixels[:, 1], 0, h - 1), np.clip(pixels[:, 0], 0, w - 1)].astype(
        np.float64
    )
    sign = 1.0 if float(np.mean(inside_value)) > iso else -1.0
    # sign * (profile - iso) > 0, without the products: a difference of floats is
    # positive exactly when the first is the larger.
    inside = profile > iso if sign > 0 else profile < iso
    crossing = inside[:, :-1] & ~inside[:, 1:]
    # Of several crossings (noise), the one nearest where the pixel edge would be.
    distance = np.where(crossing, np.abs(steps[:-1] + PROFILE_STEP / 2 - 0.5), np.inf)
    j = np.argmin(distance, axis=1)
    found = np.isfinite(distance[np.arange(m), j])

    def f(s: FloatArray) -> FloatArray:
        x = local[:, 0] + s * outward[:, 0]
        y = local[:, 1] + s * outward[:, 1]
        return sign * (_bilinear(crop, x, y) - iso)

    a, b = steps[j], steps[j] + PROFILE_STEP
    # f at both ends of the brackets in one pass (elementwise: the same values).
    ends = _bilinear(
        crop,
        np.concatenate((local[:, 0] + a * outward[:, 0], local[:, 0] + b * outward[:, 0])),
        np.concatenate((local[:, 1] + a * outward[:, 1], local[:, 1] + b * outward[:, 1])),
    )
    fa, fb = sign * (ends[:m] - iso), sign * (ends[m:] - iso)
    for _ in range(REFINE):  # regula falsi on the exact interpolant, inside the bracket
        gap = fa - fb
        ok = gap > 0
        s = np.where(ok, a + fa / np.where(ok, gap, 1.0) * (b - a), 0.5 * (a + b))
        s = np.clip(s, a, b)
        fs = f(s)
        left = fs > 0
        a, fa = np.where(left, s, a), np.where(left, fs, fa)
        b, fb = np.where(left, b, s), np.where(left, fb, fs)
    gap = fa - fb
    ok = gap > 0
    s = np.where(ok, a + fa / np.where(ok, gap, 1.0) * (b - a), 0.5 * (a + b))
    s = np.where(found, s, median(s[found]) if found.any() else 0.5)
    # The moves fan the points out at convex bends and crowd them at concave ones: even
    # them out again, or long windows would weigh one side of a point more than the other.
    moved = _resample(origin + s[:, None] * outward, m)
    moved = _smooth_between_corners(moved, SIGMA_GREY if grey else SIGMA_STAIRCASE)
    return (_with_points(boundary, moved) if _usable(moved) else _from_points(boundary)), grey


def _remap(img: NDArray[np.generic], x: FloatArray, y: FloatArray) -> FloatArray:
    """Bilinear samples of ``img`` at ``(x, y)`` (px), any shape, the border replicated.

    A small image is converted to float32 once; a large one only in the tiles of
    ``_TILE`` px that hold samples (with the pixel beyond them), so that the cost follows
    the boundary's length, not the picture's size, and OpenCV's remap (which takes no side
    of 32767 px or more) sees small images only. Every sample reads the same four pixels
    either way, with the same weights.
    """
    shape = x.shape
    # OpenCV's remap reads float32 maps: rounded to float32 first, a coordinate less its
    # tile's (integer) origin is exact, so a tile's sample has the whole picture's
    # fraction, and the same bilinear weights.
    fx = x.ravel().astype(np.float32).astype(np.float64)
    fy = y.ravel().astype(np.float32).astype(np.float64)
    h, w = img.shape
    if img.size <= _WHOLE_IMAGE and max(h, w) < _REMAP_LIMIT:
        whole = np.ascontiguousarray(img, dtype=np.float32)
        return _remap_float(whole, fx, fy).reshape(shape)
    across = (w - 1) // _TILE + 1
    tx = np.floor(np.clip(fx, 0.0, w - 1.0)).astype(np.intp) // _TILE
    ty = np.floor(np.clip(fy, 0.0, h - 1.0)).astype(np.intp) // _TILE
    key = ty * across + tx
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    starts = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
    ends = np.r_[starts[1:], sorted_key.size]
    out = np.empty(fx.size, dtype=np.float64)
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        row, col = divmod(int(sorted_key[a]), across)
        x0, y0 = max(col * _TILE - 1, 0), max(row * _TILE - 1, 0)
        x1, y1 = min((col + 1) * _TILE + 2, w), min((row + 1) * _TILE + 2, h)
        tile = np.ascontiguousarray(img[y0:y1, x0:x1], dtype=np.float32)
        idx = order[a:b]
        out[idx] = _remap_float(tile, fx[idx] - x0, fy[idx] - y0)
    return out.reshape(shape)


def _remap_float(img: NDArray[np.float32], x: FloatArray, y: FloatArray) -> FloatArray:
    """Bilinear samples of a float32 image at flat ``(x, y)`` (the maps stay < 32767)."""
    flat_x, flat_y = x.astype(np.float32), y.astype(np.float32)
    if flat_x.size < _REMAP_LIMIT:  # one row of samples
        map_x, map_y = flat_x.reshape(1, -1), flat_y.reshape(1, -1)
    else:
        cols = 1024
        rows = -(-flat_x.size // cols)
        pad = rows * cols - flat_x.size
        map_x = np.pad(flat_x, (0, pad)).reshape(rows, cols)
        map_y = np.pad(flat_y, (0, pad)).reshape(rows, cols)
    out = cv2.remap(
        img, map_x, map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return np.asarray(out.ravel()[: flat_x.size], dtype=np.float64)
