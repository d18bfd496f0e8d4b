"""A part and its cast shadow in one region: the shadow split off.

A part lying on the table casts its shadow beside it, away from the lamp; where the
shadow is darker than the threshold it falls in the parts' class with the part that
casts it, and the two are one region. Planned as one, its outline runs along the
shadow's outer edge, not the part's: contacts there push on the table, and the centre
of mass is off (drawn scenes of coloured parts with soft shadows,
``bench.bench_shadow_corpus``: one grasp in three). A part's outline is the object's
edge, not its shadow's.

Colour tells them apart, by the physics of :mod:`._colour`: a cast shadow is the
background under less light, of the background's chromaticity at its own lightness
(Horprasert, Harwood & Davis, ICCV Frame-Rate Workshop 1999, here in CIELAB), and a part
is of its own colour. Only where colour can tell: on a table whose colour departs from
neutral by more than ``SHADOW_CONTRAST`` tolerances (as for the shadow rule of
``_find._refuse_foreign``). In each region fully in the work area:

1. **The part's colour**: the region's pixels that are not the background under any
   light (:func:`._colour.light_departure` beyond ``SHADOW_CONTRAST`` tolerances), as a
   colour under any light (:func:`._colour._light_model`, the spread of
   ``SURFACE_QUANTILE`` of them). None (a shadow alone; a part of the table's hue, a
   dark-yellow part on a yellow table, is a shadow to the camera as well), or a neutral
   one (metal, grey, black): nothing is split. A real shadow's umbra is lit by the
   room's light alone, near neutral whatever the lamp's colour on the table (a coin's
   shadow on a blue-lit sheet is grey, ``coins_tvycas_coins_half.jpg``), and is then
   of a neutral part's colour.
2. **Each pixel to the nearer colour** under its own light, the background's or the
   part's, where the two lie more than ``SHADOW_CONTRAST`` tolerances apart at its
   lightness, and darker than the background: the blend along the part's edge is split
   halfway, at the edge. The part's body is the largest piece of the rest (opened by
   ``BLEND_RADIUS``: the blend, the noise), with what it encloses.
3. **One offset** (:func:`_cast_by`): a flat part's shadow is its own outline moved
   away from the lamp. What lies beside the part that one offset of it explains is its
   shadow; the rest is the part's (its own shading, across from its shadow).
4. **A piece cut off** from the part (the region less the part) is its shadow only
   when most of it is of a shadow's colour; another (a part touching this one through a
   narrow neck, cut off with it) is a region of its own.
5. **The part is of its own colour** (its median departure from the background's
   under its light beyond ``SHADOW_CONTRAST`` tolerances) **and is judged again**: its
   outline, where the table lies beside it (its shadow and the shadow's penumbra left
   out, :func:`_judged_beside`), lies on edges as every region's must (no more of it off
   them than ``MAX_FLAT_SHARE``, or than of the whole region's). Otherwise the region
   stays whole (a part cut along its own shading, across its face: a brass key on a
   yellow table).

The shadow's pieces become regions of their own, listed as a cast shadow split off
(``_find``); in a part's surround they are the background under less light, and a part
beside its shadow is no fragment of it. Measured and not kept (``docs/scenes.md``): a
shadow pixel as one within the background's tolerance alone; the colour smoothed
before it is classified; the part's outline moved to the grey edge within a few px of
colour's; the shadow's edge required softer than the part's (the penumbra); splitting
on a neutral table too.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from ._colour import (
    CHROMA_SAMPLES,
    SHADOW_CONTRAST,
    SURFACE_QUANTILE,
    BackgroundLight,
    _light_model,
    lab_of,
    light_departure,
)
from ._regions import (
    EDGE_BAND,
    MAX_FLAT_SHARE,
    _cut_edges,
    _edge_evidence,
    _holes,
    _mask_stats,
    _nonzero,
)

#: The part's pixels (those colour does not call shadow) are opened by a disc of this
#: radius (px) before its body is taken: the pixels along its edge blend its colour with
#: the shadow's (the optics' blur, a JPEG's 4:2:0 chroma, two pixels wide), and single
#: pixels of its colour in the shadow are the sensor's noise. The moved outline that
#: explains a shadow is grown by as much (:func:`_cast_by`).
BLEND_RADIUS = 2
#: A shadow's offset from its part is found on a grid of at most this many cells across
#: the part's window and the shadow's reach (the discrete Fourier transform's cost; a
#: cell is one px up to a window of 512 px, and the offset is known to a cell).
OFFSET_GRID = 512


def _cast_by(body: NDArray[np.bool_], beside: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The pixels of ``beside`` that lie near the part (``body``) moved by one offset,
    the one that covers most of them.

    A flat part under a lamp far from it casts a shadow that is its own outline moved
    away from the lamp (by its height over the lamp's elevation: a translation), its edge
    softened by the penumbra; what lies beside the part that no one offset explains is no
    shadow it casts (a face of the part's own of the table's hue under less light,
    across from its real shadow).
    The offset is found by cross-correlation (how much of ``beside`` the moved part
    covers, by DFT), up to the farthest ``beside`` pixel's distance from the part and
    at most the radius of the part's largest inscribed disc (a part that lies flat is
    thinner than it is wide, and a lamp higher than 45 degrees casts its shadow no
    farther than the part is thick); ties go to the shortest offset, then the first in
    raster order. The masks are read on a grid of ``step`` px (at most ``OFFSET_GRID``
    cells across: the cost of the transform), so the offset is known to ``step`` px:
    near is within ``BLEND_RADIUS + step - 1`` px of the moved part.
    """
    if not beside.any():
        return beside
    far = cv2.distanceTransform((~body).view(np.uint8), cv2.DIST_L2, 3)
    # A part that lies flat is thinner than it is wide: under a lamp higher than 45
    # degrees its shadow lies within its largest inscribed disc's radius of it.
    inside = cv2.distanceTransform(body.view(np.uint8), cv2.DIST_L2, 3)
    reach = int(np.ceil(min(float(far[beside].max()), float(inside.max()))))
    h, w = body.shape
    step = -(-(max(h, w) + 2 * reach) // OFFSET_GRID)
    coarse = (-(-h // step), -(-w // step))
    pad = -(-reach // step)
    # Sizes OpenCV's DFT is fast at, and padding enough that no offset up to the reach
    # wraps round.
    size = (
        cv2.getOptimalDFTSize(coarse[0] + 2 * pad),
        cv2.getOptimalDFTSize(coarse[1] + 2 * pad),
    )
    grids = []
    for mask in (beside, body):
        grid = np.zeros(size)
        # Each cell the count of the mask's pixels in it (exact integers).
        cells = np.zeros((coarse[0] * step, coarse[1] * step))
        cells[:h, :w] = mask
        grid[pad : pad + coarse[0], pad : pad + coarse[1]] = cells.reshape(
            coarse[0], step, coarse[1], step
        ).sum(axis=(1, 3))
        grids.append(cv2.dft(grid, flags=cv2.DFT_COMPLEX_OUTPUT))
    # covered[dy, dx]: how much of beside the part moved by (dx, dy) cells covers,
    # offsets as indices modulo the size; rounded to exact ties.
    spectrum = cv2.mulSpectrums(grids[0], grids[1], 0, conjB=True)
    covered = np.rint(cv2.idft(spectrum, flags=cv2.DFT_SCALE | cv2.DFT_REAL_OUTPUT))
    dy = np.fft.fftfreq(size[0], 1.0 / size[0]).astype(np.int64)
    dx = np.fft.fftfreq(size[1], 1.0 / size[1]).astype(np.int64)
    length = np.hypot(dy[:, None], dx[None, :])
    covered[length > pad] = -1.0
    if covered.max() <= 0.0:
        return np.zeros_like(beside)  # no offset moves the part over any of it
    best = np.flatnonzero(covered == covered.max())
    pick = int(best[np.argmin(length.ravel()[best])])  # the first of the shortest
    oy, ox = int(dy[pick // size[1]]) * step, int(dx[pick % size[1]]) * step
    moved = np.zeros((h, w), np.uint8)
    moved[max(oy, 0) : h + min(oy, 0), max(ox, 0) : w + min(ox, 0)] = body[
        max(-oy, 0) : h - max(oy, 0), max(-ox, 0) : w - max(ox, 0)
    ]
    r = BLEND_RADIUS + step - 1
    near = cv2.dilate(moved, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    explained: NDArray[np.bool_] = beside & near.astype(bool)
    return explained


def _judged_beside(
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    shadow: NDArray[np.bool_],
    origin: tuple[int, int],
    limit: int,
    floor: float,
    sure: float,
) -> tuple[float, float | None]:
    """Part ``k``'s edge evidence (:func:`._regions._edge_evidence`) with its shadow
    (``shadow``, over ``k``'s old box at ``origin`` (row, column)) and the shadow's
    penumbra on the table (the background's pixels within ``EDGE_BAND[1]`` px of it)
    left out of the outside: the part's outline is judged where the table lies beside
    it, not where its own shadow does (darker than the table, and than a light part)."""
    h, w = labels.shape
    by, bx = origin
    pad = EDGE_BAND[1]
    y0, x0 = max(by - pad, 0), max(bx - pad, 0)
    y1, x1 = min(by + shadow.shape[0] + pad, h), min(bx + shadow.shape[1] + pad, w)
    around = labels[y0:y1, x0:x1]  # a view: the penumbra marked, then given back
    grown = np.zeros(around.shape, np.uint8)
    grown[by - y0 : by - y0 + shadow.shape[0], bx - x0 : bx - x0 + shadow.shape[1]] = shadow
    near = np.ones((2 * pad + 1, 2 * pad + 1), np.uint8)
    penumbra = cv2.dilate(grown, near).astype(bool) & (around == 0)
    around[penumbra] = -1
    judged = _edge_evidence(picture, labels, stats, k, limit, floor, sure)
    around[penumbra] = 0
    return judged


def _split_shadows(
    colour: NDArray[np.generic],
    light: BackgroundLight,
    picture: NDArray[np.generic],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    kept: list[int],
    evidence: dict[int, tuple[float, float | None]],
    limit: int,
    floor: float,
    sure: float,
) -> tuple[NDArray[np.int32], NDArray[np.float64], dict[int, int]]:
    """Split every region of ``kept`` fully in the work area that is a part and its cast
    shadow (module docstring), in place: the part keeps its label in ``labels``, each
    piece of the shadow gets a new one (those of ``limit`` px or more added to
    ``kept``). Returns the grown statistics and centroids, and each shadow piece's label
    with the part's it was split from."""
    h, w = labels.shape
    split: dict[int, int] = {}
    disc = cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (2 * BLEND_RADIUS + 1, 2 * BLEND_RADIUS + 1)
    )
    if float(np.hypot(*light.chromaticity)) * (light.lightness + 16.0) <= (
        SHADOW_CONTRAST * light.tolerance
    ):
        # A neutral table: its shadow is neutral, and the blend along a part's edge runs
        # from the part's colour to neutral at every lightness; measured on the drawn
        # scenes, the split then leaves the centre of mass 2.5 to 4.6 px off.
        return stats, centroids, split
    for k in list(kept):
        if _cut_edges(stats, k, w, h):
            continue
        bx, by = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        bw, bh = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        window = labels[by : by + bh, bx : bx + bw]  # a view: relabelled in place
        region = window == k
        rows, cols = _nonzero(region.view(np.uint8))
        lab = lab_of(colour[by : by + bh, bx : bx + bw], rows, cols)
        lightness = lab[:, 0]
        off_background = light_departure(lab, light)
        # The part's colour under its light, from the pixels that colour says are not the
        # background under any light; none: a shadow alone, or a part of the table's hue.
        own = off_background > SHADOW_CONTRAST * light.tolerance
        if int(np.count_nonzero(own)) < limit:
            continue
        pick = np.flatnonzero(own)
        pick = pick[np.linspace(0, pick.size - 1, min(pick.size, CHROMA_SAMPLES)).astype(np.intp)]
        surface = _light_model(lab[pick], SURFACE_QUANTILE)
        if float(np.hypot(*surface.chromaticity)) * (surface.lightness + 16.0) <= (
            SHADOW_CONTRAST * light.tolerance
        ):
            # A neutral part (metal, grey, black): a shadow's umbra, lit by the room's
            # light alone, is near neutral too, whatever the lamp's colour on the table.
            continue
        # Each pixel to the nearer of the two colours under its own light: a blend of the
        # part's and the shadow's is split halfway, at the edge the blur spread; a
        # shadow only where the two colours at its lightness lie far enough apart.
        apart = np.hypot(*(light.chromaticity - surface.chromaticity)) * (lightness + 16.0)
        shaded = (
            (lightness < light.lightness)
            & (apart > SHADOW_CONTRAST * light.tolerance)
            & (off_background < light_departure(lab, surface))
        )
        if int(np.count_nonzero(shaded)) < limit:
            continue
        shadow = np.zeros((bh, bw), np.uint8)
        shadow[rows[shaded], cols[shaded]] = 1
        rest = cv2.morphologyEx((region & (shadow == 0)).view(np.uint8), cv2.MORPH_OPEN, disc)
        n, pieces, piece_stats, _ = cv2.connectedComponentsWithStats(rest, connectivity=8)
        if n < 2:
            continue  # all shadow: the shadow rule judges it
        part = 1 + int(np.argmax(piece_stats[1:, cv2.CC_STAT_AREA]))
        body = pieces == part
        if int(piece_stats[part, cv2.CC_STAT_AREA]) < limit:
            continue
        # The shadow is what lies beside the part, outside it: the region's pixels off
        # the part joined to the outside; those in the part's holes are its own.
        others = region & ~body
        _, hole_labels, _, enclosed = _holes(np.where(body, k, 0).astype(np.int32), k)
        beside = _cast_by(body, others & ~enclosed[hole_labels])
        if int(np.count_nonzero(beside)) < limit:
            continue
        # The part: the piece of the rest that holds its body (what the shadow's offset
        # does not explain is the part's: its own shading, a blend along its edge).
        _, whole, _, _ = cv2.connectedComponentsWithStats(
            (region & ~beside).view(np.uint8), connectivity=8
        )
        keep = whole == whole[body][0]
        beside = region & ~keep
        if float(np.median(off_background[keep[rows, cols]])) <= (
            SHADOW_CONTRAST * light.tolerance
        ):
            continue  # the part itself is of a shadow's colour: colour cannot tell
        # The shadow's pieces as regions of their own, the part (its body and what it
        # encloses of the region) keeping its label; kept only when the part's outline
        # then lies on edges (no more of it off them than MAX_FLAT_SHARE, or than of the
        # whole region's): a part of the table's hue (a brass key on a yellow table) is
        # cut along its own shading instead, across its face, and stays whole.
        m, cast, cast_stats, cast_centroids = cv2.connectedComponentsWithStats(
            beside.view(np.uint8), connectivity=8
        )
        saved = window.copy()
        new = int(stats.shape[0])
        window[beside] = new - 1 + cast[beside]
        part_row, part_centre = _mask_stats(window == k, (bx, by))
        pieces_stats = cast_stats[1:].astype(np.int32)
        pieces_stats[:, cv2.CC_STAT_LEFT] += bx
        pieces_stats[:, cv2.CC_STAT_TOP] += by
        trial = np.vstack((stats, pieces_stats))
        trial[k] = part_row
        cut = _judged_beside(picture, labels, trial, k, beside, (by, bx), limit, floor, sure)
        if cut[0] > max(MAX_FLAT_SHARE, evidence[k][0]):
            window[:] = saved
            continue
        stats = trial
        centroids = np.vstack((centroids, cast_centroids[1:] + np.array((bx, by), np.float64)))
        centroids[k] = part_centre
        evidence[k] = cut
        # A piece is the shadow when most of it is of a shadow's colour; another (a part
        # touching this one, cut off with its shadow) is a region of its own, judged as
        # every region is.
        shaded_in = np.bincount(cast[shadow > 0], minlength=m)
        for j in range(new, new + m - 1):
            if 2 * int(shaded_in[j - new + 1]) >= int(stats[j, cv2.CC_STAT_AREA]):
                split[j] = k
            if int(stats[j, cv2.CC_STAT_AREA]) >= limit:
                kept.append(j)
                evidence[j] = _edge_evidence(picture, labels, stats, j, limit, floor, sure)
    return stats, centroids, split
