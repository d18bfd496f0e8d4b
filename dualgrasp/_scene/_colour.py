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

A cast shadow is the background under less light. Scaling the light by ``k`` scales
CIE XYZ by ``k``, so ``L* + 16``, ``a*`` and ``b*`` all scale by ``k^(1/3)`` (above
the CIE formulas' linear toe, ``L*`` of 8): the ratio ``(a*, b*) / (L* + 16)``, the
colour's chromaticity, is the light's invariant. The background's colour under any
light is then ``chromaticity * (L* + 16)`` at the pixel's own lightness, and a pixel's
distance from it is its departure from the background's colour (the brightness and
chromaticity distortions of Horprasert, Harwood & Davis, *A statistical approach for
real-time robust background subtraction and shadow detection*, ICCV Frame-Rate
Workshop, 1999, in CIELAB). A glare or a lamp's highlight on the background adds the
light's own colour (the dichromatic reflection model, Shafer, *Color Res. Appl.* 10(4),
1985): brighter, towards neutral. A region darker than the background whose colour is
the background's under its light is a shadow (:func:`shadow_departure`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ._regions import (
    SURROUND_BAND,
    _inside_samples,
    _nonzero,
    _surround_ring,
    _surround_window,
)

#: The smallest chroma difference told apart (Delta E*ab, just noticeable; module
#: docstring): the tolerance of a background whose colour does not vary at all (a
#: drawn picture, a PNG).
CHROMA_JND = 2.3
#: The background's spread: the share of its own pixels (on the work area's border,
#: where the background fit starts too) whose chroma departure from theirs (median) the
#: tolerance covers. What departs more is not the background's noise, JPEG or tint.
BACKGROUND_QUANTILE = 99.0
#: A part's own colour under its light spreads by print, texture and dirt over a share of
#: its face: the departure (Delta E*ab) that nine in ten of its pixels stay within is its
#: tolerance (a hole of its colour under other light is its own face: a highlight).
SURFACE_QUANTILE = 90.0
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
#: A region is a shadow only where a shadow can be told from a neutral (grey, black,
#: metal) object: the background's colour under the region's light departs from
#: neutral by more than this many times the background's tolerance, so that a neutral
#: part lies at least that far from it (on a grey table no shadow is told by colour).
SHADOW_CONTRAST = 2.0


@dataclass(frozen=True, slots=True)
class BackgroundLight:
    """The background's colour, as the light leaves it (module docstring).

    Attributes
    ----------
    chromaticity : (2,) float64 array
        The median ``(a*, b*) / (L* + 16)`` of the background's pixels.
    lightness : float
        Their median ``L*``.
    tolerance : float
        The ``BACKGROUND_QUANTILE`` percentile of their departures from its colour under
        their own light (:func:`light_departure`), at least ``CHROMA_JND`` (Delta E*ab).
    """

    chromaticity: NDArray[np.float64]
    lightness: float
    tolerance: float


def lab_of(
    colour: NDArray[np.generic], rows: NDArray[np.intp], cols: NDArray[np.intp]
) -> NDArray[np.float64]:
    """The CIE L*a*b* colour of the pixels ``(rows, cols)`` of ``colour``.

    Parameters
    ----------
    colour : (h, w, 3) uint8 or uint16 array
        A BGR picture, as OpenCV decodes it.
    rows, cols : (n,) int arrays
        Pixel indices.

    Returns
    -------
    (n, 3) float64 array
        ``L*`` (0 to 100), ``a*`` and ``b*`` (D65; about -100 to 100).
    """
    top = 255.0 if colour.dtype == np.uint8 else 65535.0
    pixels = colour[rows, cols].astype(np.float32).reshape(-1, 1, 3) / np.float32(top)
    if pixels.shape[0] == 0:
        return np.zeros((0, 3), dtype=np.float64)
    lab = cv2.cvtColor(pixels, cv2.COLOR_BGR2Lab)
    return lab.reshape(-1, 3).astype(np.float64)


def chroma_of(
    colour: NDArray[np.generic], rows: NDArray[np.intp], cols: NDArray[np.intp]
) -> NDArray[np.float64]:
    """The chroma ``(a*, b*)`` of the pixels ``(rows, cols)`` of ``colour``
    (:func:`lab_of`'s last two columns)."""
    return lab_of(colour, rows, cols)[:, 1:]


def _border_lab(colour: NDArray[np.generic], objects: NDArray[np.bool_]) -> NDArray[np.float64]:
    """L*a*b* of the background class's pixels (``~objects``) in the work area's border
    band (``BORDER_BAND`` px), about ``CHROMA_SAMPLES`` of them (none: an empty array)."""
    h, w = objects.shape
    band = np.zeros((h, w), dtype=np.uint8)
    b = min(BORDER_BAND, h, w)
    band[:b, :] = band[h - b :, :] = 1
    band[:, :b] = band[:, w - b :] = 1
    band[objects] = 0
    rows, cols = _nonzero(band)
    step = max(1, rows.size // CHROMA_SAMPLES)
    return lab_of(colour, rows[::step], cols[::step])


def background_chroma(
    colour: NDArray[np.generic], objects: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], float] | None:
    """The background's chroma and its tolerance: the median ``(a*, b*)`` of the
    background class's pixels (``~objects``) in the work area's border band
    (``BORDER_BAND`` px), and the ``BACKGROUND_QUANTILE`` percentile of their departures
    from it, at least ``CHROMA_JND``. ``None`` when the band holds no background pixel.
    """
    lab = _border_lab(colour, objects)
    return _chroma_model(lab) if lab.shape[0] else None


def background_light(
    colour: NDArray[np.generic], objects: NDArray[np.bool_]
) -> BackgroundLight | None:
    """The background's colour as the light leaves it (:class:`BackgroundLight`), from
    the background class's pixels (``~objects``) in the work area's border band, as
    :func:`background_chroma` reads them. ``None`` when the band holds none.
    """
    lab = _border_lab(colour, objects)
    return _light_model(lab) if lab.shape[0] else None


def background_models(
    colour: NDArray[np.generic], objects: NDArray[np.bool_]
) -> tuple[tuple[NDArray[np.float64], float], BackgroundLight] | None:
    """:func:`background_chroma` and :func:`background_light` together, from one read of
    the border band. ``None`` when the band holds no background pixel."""
    lab = _border_lab(colour, objects)
    return (_chroma_model(lab), _light_model(lab)) if lab.shape[0] else None


def _chroma_model(lab: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """The background's median chroma and its tolerance, from its pixels' L*a*b*."""
    ab = lab[:, 1:]
    ref = np.median(ab, axis=0)
    off = np.hypot(ab[:, 0] - ref[0], ab[:, 1] - ref[1])
    return ref, max(float(np.percentile(off, BACKGROUND_QUANTILE)), CHROMA_JND)


def _light_model(
    lab: NDArray[np.float64], quantile: float = BACKGROUND_QUANTILE
) -> BackgroundLight:
    """:class:`BackgroundLight` from the background's pixels' L*a*b* (or a part's: its
    tolerance the ``quantile`` percentile of their departures, at least ``CHROMA_JND``)."""
    chromaticity = np.median(lab[:, 1:] / (lab[:, :1] + 16.0), axis=0)
    lightness = float(np.median(lab[:, 0]))
    # The departures do not depend on the tolerance: measured with none.
    off = light_departure(lab, BackgroundLight(chromaticity, lightness, 0.0))
    return BackgroundLight(
        chromaticity, lightness, max(float(np.percentile(off, quantile)), CHROMA_JND)
    )


def light_departure(lab: NDArray[np.float64], light: BackgroundLight) -> NDArray[np.float64]:
    """Each pixel's departure (Delta E*ab) from the background's colour under its own light.

    A pixel no brighter than the background: the distance of its ``(a*, b*)`` from the
    background's chromaticity times its ``L* + 16`` (a shadow, a lamp's fall-off: the
    light scaled). A brighter one may also be a glare (the light's own colour added,
    towards neutral): the smaller of that distance and its distance from the segment from
    the background's chroma to neutral.
    """
    scale = lab[:, 0] + 16.0
    q = light.chromaticity
    off: NDArray[np.float64] = np.hypot(lab[:, 1] - q[0] * scale, lab[:, 2] - q[1] * scale)
    brighter = lab[:, 0] > light.lightness
    if np.any(brighter):
        glare = _off_segment(lab[brighter, 1:], q * (light.lightness + 16.0))
        off[brighter] = np.minimum(off[brighter], glare)
    return off


def foreign_share(
    colour: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    model: tuple[NDArray[np.float64], float],
    light: BackgroundLight,
) -> float | None:
    """The share of the ring ``SURROUND_BAND`` px outside region ``k``'s outline (its
    holes' too, as :func:`._regions._surround_share`) whose chroma departs from the
    background's (``model``, :func:`background_chroma`) by more than the background's
    tolerance and more than the region's own chroma does (the median departure of its
    pixels), and which is not the background under another light either (``light``,
    :func:`background_light`: a shadow, a lamp's fall-off or its glare, within the
    tolerance of :func:`light_departure`): neither the background nor the blend of the
    region's colour with it. ``None`` when the ring is empty.
    """
    (y0, x0), region, rows, cols = _surround_ring(labels, stats, k)
    if rows.size == 0:
        return None
    ref, tolerance = model
    h, w = region.shape
    window = colour[y0 : y0 + h, x0 : x0 + w]
    lab = lab_of(window, rows, cols)
    off = np.hypot(lab[:, 1] - ref[0], lab[:, 2] - ref[1])
    # The region's own chroma, over an even grid of its pixels.
    area = int(stats[k, cv2.CC_STAT_AREA])
    inside = chroma_of(window, *_inside_samples(region, area, CHROMA_SAMPLES))
    own = float(np.median(np.hypot(inside[:, 0] - ref[0], inside[:, 1] - ref[1])))
    # A shadow, or a lamp's fall-off or glare, on the background changes the light, not
    # the surface: its colour is the background's under that light (module docstring),
    # which a neutral object darker than the background is not.
    lit = light_departure(lab, light) <= light.tolerance
    foreign = (off > max(tolerance, own)) & ~lit
    return float(np.count_nonzero(foreign)) / float(rows.size)


def _off_segment(ab: NDArray[np.float64], ref: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each chroma's distance to the segment from the neutral ``(0, 0)`` to ``ref``."""
    length2 = float(ref @ ref)
    t = np.clip(ab @ ref / length2, 0.0, 1.0) if length2 > 0.0 else np.zeros(len(ab))
    off: NDArray[np.float64] = np.hypot(ab[:, 0] - t * ref[0], ab[:, 1] - t * ref[1])
    return off


def shadow_departure(
    colour: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    light: BackgroundLight,
) -> float | None:
    """Region ``k``'s departure from the background's colour under its light (the median
    :func:`light_departure` of its pixels, over an even grid of them) when it could be a
    shadow: darker than the background (its median ``L*``), and where the background's
    colour at that lightness departs from neutral by more than ``SHADOW_CONTRAST``
    tolerances (so that a neutral object is told from it). ``None`` otherwise: then
    colour cannot say it is a shadow.
    """
    y0, y1, x0, x1 = _surround_window(labels, stats, k)
    region = (labels[y0:y1, x0:x1] == k).view(np.uint8)
    area = int(stats[k, cv2.CC_STAT_AREA])
    inside = lab_of(colour[y0:y1, x0:x1], *_inside_samples(region, area, CHROMA_SAMPLES))
    if inside.shape[0] == 0:
        return None
    lightness = float(np.median(inside[:, 0]))
    neutral = float(np.hypot(*light.chromaticity)) * (lightness + 16.0)
    if lightness >= light.lightness or neutral <= SHADOW_CONTRAST * light.tolerance:
        return None
    return float(np.median(light_departure(inside, light)))
