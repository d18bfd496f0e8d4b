"""A region's surround in colour: whether what lies beside it is the background, or the
blend of the region's own colour with it, or another object.

The parts are segmented on the grey picture (:func:`dualgrasp.decode_image`); a colour
picture says more about what surrounds a region than its grey level. Colours are
compared by their chroma, the CIE 1976 L*a*b* coordinates ``(a*, b*)`` (OpenCV's
``COLOR_BGR2Lab`` of the picture scaled to 0..1, D65 white), in which a difference of
about 2.3 is just noticeable (Sharma, *Digital Color Imaging Handbook*, 2003; Mahy,
Van Eycken & Oosterlinck, Color Res. Appl. 19(2), 1994). Lightness is left out: a
cast shadow or a lamp's fall-off changes it, not the colour of what they fall on.

The physics: the picture of an edge between a region of chroma ``c_r`` and the
background ``c_b`` is a blend of the two (the optics' blur, a JPEG's chroma
subsampling), so every pixel of the ring just outside a region lying on the background
has a chroma on the segment from ``c_b`` to ``c_r``: no farther from the background's
than the region's own, up to the background's own spread. A ring pixel farther than
both is neither background nor the region's blur: another object lies there.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from ._regions import SURROUND_BAND, _inside_samples, _nonzero, _surround_ring

#: The smallest chroma difference told apart (Delta E*ab, just noticeable; module
#: docstring): the tolerance of a background whose colour does not vary at all (a
#: drawn picture, a PNG).
CHROMA_JND = 2.3
#: The background's spread: the share of its own pixels (on the work area's border,
#: where the background fit starts too) whose chroma departure from theirs (median) the
#: tolerance covers. What departs more is not the background's noise, JPEG or tint.
BACKGROUND_QUANTILE = 99.0
#: The border band (px) the background's chroma is read in: twice the surround's reach.
BORDER_BAND = 2 * SURROUND_BAND[1]
#: A region is no part when its ring is of a foreign colour (farther from the
#: background's chroma than the tolerance and than the region's own) along more than
#: this share of it. Parts lying alone on the development photographs have 0.03 at
#: most (a saturated part's colour bleeds into the ring through a JPEG's chroma
#: subsampling, by less than its own chroma); the pieces of keys, coins and jigsaw
#: pieces that the grey threshold cut out of a coloured object, against its rest, 0.17
#: to 0.71. A part touching another object along a tenth of its surround has no room
#: for a finger there either.
MAX_FOREIGN_SHARE = 0.1
#: Pixels read for a chroma statistic (a median or a quantile: a few thousand fix it).
CHROMA_SAMPLES = 1 << 14


def chroma_of(
    colour: NDArray[np.generic], rows: NDArray[np.intp], cols: NDArray[np.intp]
) -> NDArray[np.float64]:
    """The chroma ``(a*, b*)`` of the pixels ``(rows, cols)`` of ``colour``.

    Parameters
    ----------
    colour : (h, w, 3) uint8 or uint16 array
        A BGR picture, as OpenCV decodes it.
    rows, cols : (n,) int arrays
        Pixel indices.

    Returns
    -------
    (n, 2) float64 array
        CIE L*a*b* ``a*`` and ``b*`` (D65; about -100 to 100).
    """
    top = 255.0 if colour.dtype == np.uint8 else 65535.0
    pixels = colour[rows, cols].astype(np.float32).reshape(-1, 1, 3) / np.float32(top)
    if pixels.shape[0] == 0:
        return np.zeros((0, 2), dtype=np.float64)
    lab = cv2.cvtColor(pixels, cv2.COLOR_BGR2Lab)
    return lab.reshape(-1, 3)[:, 1:].astype(np.float64)


def background_chroma(
    colour: NDArray[np.generic], objects: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], float] | None:
    """The background's chroma and its tolerance: the median ``(a*, b*)`` of the
    background class's pixels (``~objects``) in the work area's border band
    (``BORDER_BAND`` px), and the ``BACKGROUND_QUANTILE`` percentile of their departures
    from it, at least ``CHROMA_JND``. ``None`` when the band holds no background pixel.
    """
    h, w = objects.shape
    band = np.zeros((h, w), dtype=np.uint8)
    b = min(BORDER_BAND, h, w)
    band[:b, :] = band[h - b :, :] = 1
    band[:, :b] = band[:, w - b :] = 1
    band[objects] = 0
    rows, cols = _nonzero(band)
    if rows.size == 0:
        return None
    step = max(1, rows.size // CHROMA_SAMPLES)
    ab = chroma_of(colour, rows[::step], cols[::step])
    ref = np.median(ab, axis=0)
    off = np.hypot(ab[:, 0] - ref[0], ab[:, 1] - ref[1])
    return ref, max(float(np.percentile(off, BACKGROUND_QUANTILE)), CHROMA_JND)


def foreign_share(
    colour: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    model: tuple[NDArray[np.float64], float],
) -> float | None:
    """The share of the ring ``SURROUND_BAND`` px outside region ``k``'s outline (its
    holes' too, as :func:`._regions._surround_share`) whose chroma departs from the
    background's (``model``, :func:`background_chroma`) by more than the background's
    tolerance and more than the region's own chroma does (the median departure of its
    pixels): neither the background nor the blend of the region's colour with it.
    ``None`` when the ring is empty.
    """
    (y0, x0), region, rows, cols = _surround_ring(labels, stats, k)
    if rows.size == 0:
        return None
    ref, tolerance = model
    h, w = region.shape
    window = colour[y0 : y0 + h, x0 : x0 + w]
    ab = chroma_of(window, rows, cols)
    off = np.hypot(ab[:, 0] - ref[0], ab[:, 1] - ref[1])
    # The region's own chroma, over an even grid of its pixels.
    area = int(stats[k, cv2.CC_STAT_AREA])
    inside = chroma_of(window, *_inside_samples(region, area, CHROMA_SAMPLES))
    own = float(np.median(np.hypot(inside[:, 0] - ref[0], inside[:, 1] - ref[1])))
    # A shadow, or a lamp's fall-off or glare, on the background changes the light, not
    # the surface: under a white light its chroma moves from the background's towards
    # the neutral (0, 0) (a*, b* scale with the cube root of the light, as L* + 16
    # does), along the segment from one to the other.
    lit = _off_segment(ab, ref) <= tolerance
    foreign = (off > max(tolerance, own)) & ~lit
    return float(np.count_nonzero(foreign)) / float(rows.size)


def _off_segment(ab: NDArray[np.float64], ref: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each chroma's distance to the segment from the neutral ``(0, 0)`` to ``ref``."""
    length2 = float(ref @ ref)
    t = np.clip(ab @ ref / length2, 0.0, 1.0) if length2 > 0.0 else np.zeros(len(ab))
    off: NDArray[np.float64] = np.hypot(ab[:, 0] - t * ref[0], ab[:, 1] - t * ref[1])
    return off
