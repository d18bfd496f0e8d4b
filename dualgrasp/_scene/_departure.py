"""The colour level: the parts that are not the table under any light.

The grey level thresholds a picture's grey. A part of nearly the table's grey is no region
there (a cream jigsaw piece on a flatbed scan's white lid), nor is a part whose outline a
shade of the table crosses (a pink piece in its own grey shadow on a white table): one
threshold cannot tell a shade of the table from a part of that grey. The table's colour
under any light can (``_colour.light_departure``: scaling the light scales ``L* + 16``,
``a*`` and ``b*`` alike, so a shade, a shadow or a lamp's fall-off keeps the table's
chromaticity; T. Horprasert, D. Harwood and L. S. Davis, "A statistical approach for
real-time robust background subtraction and shadow detection", ICCV Frame-Rate Workshop,
1999). Each pixel's departure from it, in units of the table's own tolerance (the 99th
percentile of its border pixels' departures: ``_colour.BACKGROUND_QUANTILE``), is the
picture this level thresholds, at ``DEPARTURE`` tolerances.

Its regions are judged as the grey level's are: a region is a part only when its outline
lies on edges all round in that picture (``_regions._edge_evidence``, at most
``MAX_FLAT_SHARE`` of it flat), and then by the grey level's own rules (on the background,
of no foreign colour, no fragment: :func:`_colour_level`). It adds a part only where the
grey level has none: farther than ``APART`` px from every grey-level part, and not where
one listed grey-level region covers half of it (:func:`_covered`: that object was judged
in grey, and its verdict stands). A smaller grey-level region that is no part and lies
mostly within it (its shadow line along an edge, its print) is taken into it; one that
lies partly within it, or was refused for lying against another object or touching one,
keeps it out (the departure tells no two colours apart: two parts of other hues
touching would be one region).

The map is read on the picture shrunk to ``MAP_SIDE`` px (area average: the regions, not
their pixels; the edge evidence is measured there); a kept region's outline is then found
again at full resolution in its own window. A part narrower than about three of the
map's pixels (3 px at 1000 px, 12 px on a 12 MP picture) is opened away there: it is the
grey level's alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import NDArray

from ._colour import (
    SHADOW_CONTRAST,
    SURFACE_QUANTILE,
    BackgroundLight,
    _light_model,
)
from ._regions import (
    EDGE_BAND,
    MAX_FLAT_SHARE,
    _edge_evidence,
    _holes,
    _mask_stats,
)

#: A pixel is not the table when it departs from the table's colour under its own light
#: by more than this many tolerances (the tolerance covers 99 % of the table's own
#: pixels): as ``_colour.SHADOW_CONTRAST`` tells a colour from the table's.
DEPARTURE = SHADOW_CONTRAST
#: The long side (px) of the picture the map is read in: the regions, not their pixels;
#: on a 12 MP picture (shrunk 4 times) a compact part of ``MIN_AREA_MAX_PX`` (1024 px)
#: keeps 64 of its pixels.
MAP_SIDE = 1000
#: A colour-level part lies farther than this (px) from every grey-level part: nearer,
#: it is that part's rim, halo or print.
APART = 3
#: A region of the map is found again at full resolution in its box grown by this many
#: of the map's pixels: where the threshold crosses the averaged edge differs by a few.
WINDOW_PAD = 8
#: The departure map is coded in hundredths of a tolerance (uint16): for the edge rule's
#: integral images, and as the picture a colour-level part's outline is refined in.
CODE = 100.0
#: A part's own departure is read at this percentile of its pixels beyond its edge's
#: blur (``EDGE_BAND``): its weaker stretches (a shaded side) are still part of it.
EDGE_QUANTILE = 10.0


def departure_map(colour: NDArray[np.generic], light: BackgroundLight) -> NDArray[np.float32]:
    """Each pixel's departure from the table's colour under its own light, in tolerances.

    Parameters
    ----------
    colour : (h, w, 3) uint8 or uint16 array
        BGR, as displayed.
    light : BackgroundLight
        The table's colour model (``_colour.background_models``).

    Returns
    -------
    (h, w) float32 array
    """
    return _departure_of(_lab(colour), light, colour.shape[:2])


def _departure_of(
    lab: NDArray[np.float32], light: BackgroundLight, shape: tuple[int, ...]
) -> NDArray[np.float32]:
    """:func:`departure_map` of pixels already in L*a*b* (``(h * w, 3)``):
    ``_colour.light_departure`` over the tolerance, written out in float32 for a whole
    picture (within a millionth of a tolerance of it)."""
    q = light.chromaticity.astype(np.float32)
    big, a, b = lab[:, 0], lab[:, 1], lab[:, 2]
    scale = big + np.float32(16.0)
    off = cv2.magnitude(a - q[0] * scale, b - q[1] * scale).ravel()
    brighter = big > np.float32(light.lightness)
    if bool(brighter.any()):
        # A glare: towards neutral from the table's chroma at its own lightness.
        ref = q * np.float32(light.lightness + 16.0)
        length2 = float(ref @ ref)
        ab = lab[brighter, 1:]
        t = np.clip(ab @ ref / np.float32(length2), 0.0, 1.0) if length2 > 0.0 else 0.0
        glare = cv2.magnitude(ab[:, 0] - t * ref[0], ab[:, 1] - t * ref[1]).ravel()
        off[brighter] = np.minimum(off[brighter], glare)
    out: NDArray[np.float32] = (off / np.float32(light.tolerance)).reshape(shape[0], shape[1])
    return out


def _lab(colour: NDArray[np.generic]) -> NDArray[np.float32]:
    """CIE L*a*b* of every pixel, ``(h * w, 3)``: as ``_colour.lab_of`` converts pixels,
    the whole window at once (float32, as OpenCV gives it)."""
    top = 255.0 if colour.dtype == np.uint8 else 65535.0
    pixels = np.asarray(colour, dtype=np.float32) / np.float32(top)
    return np.asarray(cv2.cvtColor(pixels, cv2.COLOR_BGR2Lab), np.float32).reshape(-1, 3)


def _coded(departure: NDArray[np.float32]) -> NDArray[np.uint16]:
    out: NDArray[np.uint16] = np.clip(np.rint(departure * CODE), 0, 65535).astype(np.uint16)
    return out


def _regions_of(departure: NDArray[np.float32]) -> tuple[int, NDArray[np.int32], NDArray[np.int32]]:
    """The connected regions past ``DEPARTURE``, opened by a 3 x 3 square (one pixel's
    noise is no region)."""
    above = cv2.morphologyEx(
        (departure > DEPARTURE).view(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)
    )
    n, labels, stats, _ = cv2.connectedComponentsWithStats(above, connectivity=8)
    return n, labels.astype(np.int32), stats.astype(np.int32)


def _judged(
    departure: NDArray[np.float32],
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    limit: int,
) -> tuple[float, float] | None:
    """Region ``k``'s edge evidence (the share of its outline off the edges, its edge
    step in tolerances) when it lies on edges all round, else ``None``. (What surrounds
    it is judged by the grey level's rules, in :func:`_colour_level`: the foreign-colour
    rule is the table's colour under any light too, and stricter.)"""
    share, edge = _edge_evidence(
        _coded(departure),
        labels,
        stats,
        k,
        limit,
        # Inside past the threshold, outside within the table's tolerance: a step of
        # DEPARTURE - 1 tolerances at least; a step of DEPARTURE is an edge of its own.
        (DEPARTURE - 1.0) * CODE,
        DEPARTURE * CODE,
    )
    if edge is None or share > MAX_FLAT_SHARE:
        return None
    return share, edge / CODE


#: A colour-level part: its mask over a window of the work area, the window
#: ``(x0, y0, x1, y1)`` (px), the departure map over it and the level its outline lies
#: at (tolerances).
ColourPart = tuple[NDArray[np.bool_], tuple[int, int, int, int], NDArray[np.float32], float]
#: ... and its evidence: the share of its outline off the edges, and its edge step in
#: units of the map's noise (the standard deviation of the table's departures).
Evidence = tuple[float, float | None]


def colour_parts(
    colour: NDArray[np.generic], light: BackgroundLight, limit: int
) -> list[tuple[ColourPart, Evidence]]:
    """The colour level's parts of a work area, as masks over it (full resolution).

    Parameters
    ----------
    colour : (h, w, 3) uint8 or uint16 array
        The work area in colour (BGR).
    light : BackgroundLight
        The table's colour model.
    limit : int
        Smallest part (px^2, full resolution).

    Returns
    -------
    list of ((mask, window, departure, level), (flat share, edge contrast))
        Each region past ``DEPARTURE`` that lies on edges all round, fully in view (a
        region at the work area's edge is left to the grey level, which says what the
        frame cuts), its holes of fewer than ``limit`` px filled: its mask over the
        window ``(x0, y0, x1, y1)`` of the work area, the departure map there and the
        level its outline lies at (tolerances); and its edge evidence on the shrunk map
        (the share of its outline off the edges, its edge step in units of that map's
        noise: the standard deviation of the table's departures there).
    """
    h, w = colour.shape[:2]
    s = max(1, math.ceil(max(h, w) / MAP_SIDE))
    small = cv2.resize(
        np.asarray(colour, dtype=colour.dtype.type),  # uint8 or uint16
        (max(1, w // s), max(1, h // s)),
        interpolation=cv2.INTER_AREA,
    )
    lab = _lab(small)
    departure = _departure_of(lab, light, small.shape)
    n, labels, stats = _regions_of(departure)
    # Not shrunk, the map is the picture's own: its windows are read from it.
    whole = (lab.reshape((*small.shape[:2], 3)), departure) if s == 1 else None
    hs, ws = departure.shape
    small_limit = max(1, limit // (s * s))
    table = departure[departure <= 1.0]
    noise = float(np.std(table)) if table.size > 1 else 0.0
    found = []
    for k in range(1, n):
        x, y, bw, bh, area = (int(v) for v in stats[k])
        if area < small_limit or x == 0 or y == 0 or x + bw == ws or y + bh == hs:
            continue
        evidence = _judged(departure, labels, stats, k, small_limit)
        if evidence is None:
            continue
        part = _at_full_resolution(colour, light, labels, stats, k, s, limit, whole)
        if part is not None:
            share, edge = evidence
            found.append((part, (share, edge / noise if noise > 0.0 else None)))
    return found


def _at_full_resolution(
    colour: NDArray[np.generic],
    light: BackgroundLight,
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    k: int,
    s: int,
    limit: int,
    whole: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None,
) -> ColourPart | None:
    """Region ``k`` of the shrunk map found again in the picture itself: the region past
    ``DEPARTURE`` in its window that overlaps it most, its specks' holes filled.
    ``whole``: the picture's L*a*b* (h, w, 3) and departure map when the map was not
    shrunk (``s`` 1), read instead of converting the window again."""
    h, w = colour.shape[:2]
    x, y, bw, bh = (int(v) for v in stats[k, :4])
    # The map's pixel is s px: its region's outline may lie a few of them off.
    pad = WINDOW_PAD * s
    x0, y0 = max(x * s - pad, 0), max(y * s - pad, 0)
    x1, y1 = min((x + bw) * s + pad, w), min((y + bh) * s + pad, h)
    # Averaged over s x s px as the map was (the scanner's halftone, the sensor's noise):
    # the same region, its outline at full resolution.
    if whole is not None:
        lab = whole[0][y0:y1, x0:x1]
        departure = whole[1][y0:y1, x0:x1]
    else:
        seen = cv2.blur(np.asarray(colour[y0:y1, x0:x1], dtype=colour.dtype.type), (s, s))
        lab = _lab(seen).reshape((y1 - y0, x1 - x0, 3))
        departure = _departure_of(lab.reshape(-1, 3), light, lab.shape)
    n, window, wstats = _regions_of(departure)
    if n < 2:
        return None
    seed = (labels[y0 // s : -(-y1 // s), x0 // s : -(-x1 // s)] == k).view(np.uint8)
    seed = cv2.resize(seed, (x1 - x0, y1 - y0), interpolation=cv2.INTER_NEAREST)
    counts = np.bincount(window[seed.view(np.bool_)], minlength=n)
    counts[0] = 0
    j = int(np.argmax(counts))
    if counts[j] == 0 or int(wstats[j, cv2.CC_STAT_AREA]) < limit:
        return None
    region = window == j
    wx, wy, ww, wh = (int(v) for v in wstats[j, :4])
    if (
        (wx == 0 and x0 > 0)
        or (wy == 0 and y0 > 0)
        or (wx + ww == x1 - x0 and x1 < w)
        or (wy + wh == y1 - y0 and y1 < h)
    ):
        return None  # larger at full resolution than its window: not the region shrunk
    # Its core, beyond its edge's blur: EDGE_BAND[1] px inside, or in a part narrower
    # than twice that its inner half (its middle line at least).
    depth = cv2.distanceTransform(region.view(np.uint8), cv2.DIST_L2, 3)
    core = depth >= min(float(EDGE_BAND[1]), 0.5 * float(depth.max()))
    # One colour under its own light, as the table is: the departure tells no two colours
    # apart from the table, and a region of two is two parts of other hues touching, or
    # a printed part: the grey level's to judge.
    if not _one_colour(region, lab, core, DEPARTURE * light.tolerance, limit):
        return None
    # Its outline where its edge is half-way from the table to the part (as Otsu's
    # threshold lies between two grey levels): at half the core's departure
    # (``EDGE_QUANTILE``: its weaker stretches too), not below DEPARTURE. At DEPARTURE
    # itself a part far from the table's colour would take in the outer foot of its
    # blurred edge, 2 to 3 px.
    level = max(DEPARTURE, 0.5 * float(np.percentile(departure[core], EDGE_QUANTILE)))
    if level > DEPARTURE:
        m, sub, sstats, _ = cv2.connectedComponentsWithStats(
            ((departure > level) & region).view(np.uint8), connectivity=8
        )
        if m < 2:
            return None
        biggest = 1 + int(np.argmax(sstats[1:, cv2.CC_STAT_AREA]))
        if int(sstats[biggest, cv2.CC_STAT_AREA]) < limit:
            return None
        region = sub == biggest
    _, holes, hstats, inside = _holes(region.astype(np.int32), 1)
    region = region | (inside & (hstats[:, cv2.CC_STAT_AREA] < limit))[holes]
    return region, (x0, y0, x1, y1), departure, level


def _colour_level(
    tinted: NDArray[np.generic],
    light: BackgroundLight,
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    kept: list[int],
    refused: dict[int, str],
    limit: int,
    shape: tuple[int, ...],
    origin: tuple[int, int],
    judge: Callable[[NDArray[np.int32], NDArray[np.int32], list[int], set[int]], set[int]],
    against: set[int],
) -> (
    tuple[
        NDArray[np.int32],
        NDArray[np.float64],
        dict[int, tuple[tuple[float, float | None], float]],
        NDArray[np.uint16],
    ]
    | None
):
    """The colour level's parts (``_departure``) added to ``labels`` and ``kept`` where
    the grey level has no part.

    A colour region is left out where a grey-level part lies within ``APART`` px of it
    (its rim, halo or print), and where one listed grey-level region, its holes filled,
    covers half of it or more (:func:`_covered`: that object was judged in grey). The rest
    are judged by the grey level's own rules (``judge``, given the labels with them in,
    their stats and labels, and the grey-level regions taken into them); those it
    refuses are left out too, the grey level's answer there as it was. A grey-level
    region that is no part and has at least half of its pixels within a kept one is
    taken into it (off the list: it was that part's shadow line or print); one that
    shares fewer gives those up and stays listed with the rest (``_restat``). A region
    that holds one of ``against`` (refused for lying against another object or touching
    one) is left out.

    Returns the stats and centroids with theirs appended, by label their evidence and
    the level their edges lie at in the picture returned last (the whole picture's
    size: their departure maps in their windows, ``CODE`` per tolerance); ``None`` when
    none is added.
    """
    found = colour_parts(tinted, light, limit)
    if not found:
        return None
    n = int(labels.max()) + 1
    grey = [k for k in kept if k < n]
    # Worked on copies: the caller's stand when nothing is added. ``first``: each
    # grey-level region's row before any pixel is taken from it.
    first, first_centres = stats, centroids
    stats, centroids = stats.copy(), centroids.copy()
    touched: set[int] = set()
    grey_parts = [k for k in grey if k not in refused]
    trials: list[
        tuple[
            int,
            tuple[slice, slice],
            NDArray[np.int32],
            list[int],
            tuple[float, float | None],
            tuple[int, int, int, int],
            NDArray[np.float32],
            float,
        ]
    ] = []
    rows: list[NDArray[np.int32]] = []
    centres: list[tuple[float, float]] = []
    size = 2 * APART + 1
    for (region, (wx0, wy0, wx1, wy1), departure, level), evidence in found:
        box = (slice(wy0, wy1), slice(wx0, wx1))
        window = labels[box]  # a view: labelled in place
        grown = cv2.dilate(region.view(np.uint8), np.ones((size, size), np.uint8)).view(np.bool_)
        if bool(np.isin(window[grown], grey_parts).any()):
            continue
        if _covered(labels, stats, grey, region, (wx0, wy0)):
            continue
        # Of the regions under it, only those listed count: a speck is no region.
        inside = {int(v) for v in np.unique(window[region])} & set(grey)
        taken = [
            j
            for j in sorted(inside)
            if 2 * int(np.count_nonzero(window[region] == j)) >= int(stats[j, cv2.CC_STAT_AREA])
        ]
        if against.intersection(inside):
            # It holds a region the grey level refused for lying against another object
            # or touching one: the colour level cannot tell two colours apart from the
            # table (two parts of other hues, touching, would be one region).
            continue
        if int(window[region].max(initial=0)) >= n:
            continue  # one found before it (their windows met at full resolution)
        # A region that stays listed and shares pixels with it (its shadow beside it,
        # or the grey level's part and shadow in one region) gives them up: the colour
        # level's outline is the part's, the rest stays that region's.
        shrunk = sorted(inside - set(taken))
        label = n + len(trials)
        trials.append(
            (label, box, window.copy(), taken, evidence, (wx0, wy0, wx1, wy1), departure, level)
        )
        window[region] = label
        touched.update(shrunk)
        row, centre = _mask_stats(region, (wx0, wy0))
        rows.append(row)
        centres.append(centre)
    if not trials:
        return None
    stats = np.vstack([stats, *rows]).astype(np.int32)
    centroids = np.vstack([centroids, np.array(centres, np.float64)])
    rejected = judge(labels, stats, [t[0] for t in trials], {j for t in trials for j in t[3]})
    measured: dict[int, tuple[tuple[float, float | None], float]] = {}
    picture = np.zeros(shape[:2], np.uint16)
    ox, oy = origin
    for label, box, saved, taken, evidence, (wx0, wy0, wx1, wy1), departure, level in reversed(
        trials
    ):
        if label in rejected:
            window = labels[box]
            wrote = window == label
            window[wrote] = saved[wrote]  # what it covered, as the grey level left it
            continue
        for j in taken:
            jx, jy = int(stats[j, cv2.CC_STAT_LEFT]), int(stats[j, cv2.CC_STAT_TOP])
            jw, jh = int(stats[j, cv2.CC_STAT_WIDTH]), int(stats[j, cv2.CC_STAT_HEIGHT])
            own = labels[jy : jy + jh, jx : jx + jw]
            own[own == j] = 0
            if j in kept:
                kept.remove(j)
            refused.pop(j, None)
        kept.append(label)
        measured[label] = (evidence, level * CODE)
        into = picture[oy + wy0 : oy + wy1, ox + wx0 : ox + wx1]
        np.maximum(into, _coded(departure), out=into)
    if not measured:
        return None
    for j in touched:
        # Its pixels are what the kept parts left of it: measured again, or, all given
        # back, the row it had.
        _restat(labels, stats, centroids, j, first[j], first_centres[j])
    return stats, centroids, measured, picture


def _covered(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    kept: list[int],
    region: NDArray[np.bool_],
    origin: tuple[int, int],
) -> bool:
    """Whether a listed grey-level region, its holes filled, covers at least half of
    ``region`` (a mask whose corner is ``origin`` in ``labels``): then the colour region
    is that region seen in colour (the grey level's verdict stands), or lies on it (a
    patch of another colour on a key: inside an object is no part)."""
    ox, oy = origin
    rh, rw = region.shape
    area = int(np.count_nonzero(region))
    for k in kept:
        x, y = int(stats[k, cv2.CC_STAT_LEFT]), int(stats[k, cv2.CC_STAT_TOP])
        w, h = int(stats[k, cv2.CC_STAT_WIDTH]), int(stats[k, cv2.CC_STAT_HEIGHT])
        # The overlap of the two boxes, in the region's window.
        x0, y0 = max(x, ox), max(y, oy)
        x1, y1 = min(x + w, ox + rw), min(y + h, oy + rh)
        if 2 * (x1 - x0) * (y1 - y0) < area or x1 <= x0 or y1 <= y0:
            continue
        own = (labels[y : y + h, x : x + w] == k).view(np.uint8)
        contours, _ = cv2.findContours(own, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        filled = np.zeros_like(own)
        cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
        overlap = filled[y0 - y : y1 - y, x0 - x : x1 - x].view(np.bool_)
        if (
            2 * int(np.count_nonzero(overlap & region[y0 - oy : y1 - oy, x0 - ox : x1 - ox]))
            >= area
        ):
            return True
    return False


def _restat(
    labels: NDArray[np.int32],
    stats: NDArray[np.int32],
    centroids: NDArray[np.float64],
    j: int,
    box: NDArray[np.int32],
    centre: NDArray[np.float64],
) -> None:
    """Region ``j``'s box, area and centroid again from its pixels (in place), after the
    colour level took some of them: its pixels lie within ``box``, the stats row it had
    before (``x, y, w, h, area``); with all of them there, that row and ``centre``."""
    x, y, w, h = (int(v) for v in box[:4])
    own = labels[y : y + h, x : x + w] == j
    count = int(np.count_nonzero(own))
    if count == int(box[cv2.CC_STAT_AREA]):
        stats[j], centroids[j] = box, centre
        return
    if count == 0:
        stats[j] = (x, y, 0, 0, 0)
        return
    row, (cx, cy) = _mask_stats(own, (x, y))
    stats[j] = row
    centroids[j] = (cx, cy)


def _one_colour(
    region: NDArray[np.bool_],
    lab: NDArray[np.float32],
    core: NDArray[np.bool_],
    spread: float,
    limit: int,
) -> bool:
    """Whether ``region`` is of one colour under its own light.

    Its colour is its core's (``_colour._light_model``: the median chromaticity and
    lightness of ``core``). It is one colour when its core departs from that by at most
    ``spread`` (Delta E, ``DEPARTURE`` of the table's tolerances) at the
    ``SURFACE_QUANTILE``-th percentile, and when what departs by more, beyond
    ``2 * EDGE_BAND[0]`` px of the largest piece of its own colour (its edge's blur
    into the table), is less than ``limit`` px: a part of another hue touching it, or a
    bar too thin to have a core, is not."""
    own = _light_model(lab[core].astype(np.float64), SURFACE_QUANTILE)
    if own.tolerance > spread:
        return False
    off = _departure_of(lab[region], own, (1, -1)).ravel() * np.float32(own.tolerance)
    same = np.zeros(region.shape, np.uint8)
    same[region] = off <= np.float32(spread)
    n, pieces, stats, _ = cv2.connectedComponentsWithStats(same, connectivity=8)
    if n < 2:
        return False
    biggest = (pieces == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).view(np.uint8)
    reach = 4 * EDGE_BAND[0] + 1
    grown = cv2.dilate(biggest, np.ones((reach, reach), np.uint8)).view(np.bool_)
    return int(np.count_nonzero(region & ~grown)) < limit
