"""Stage 2: tangent regression and inward normals at each boundary point (paper 3.2)."""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from ._arrays import median, roll
from ._errors import InvalidBoundaryError, InvalidParameterError
from ._types import Boundary, Normals

__all__ = ["fit_normals"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def fit_normals(points: NDArray[np.float64], neighbors: int = 10) -> Normals:
    """Unit inward normal and fit error ``e_i`` at each point of a closed boundary.

    The tangent at ``P_i`` is the total-least-squares line (principal axis) of the
    window ``P[i-a] .. P[i+b]``, ``a = n // 2``, ``b = n - a`` (``n + 1`` points, indices
    modulo ``m``), which handles vertical tangents like any other. Its unit direction
    ``t`` is oriented along the direction of travel and the inward normal is
    ``n = (-t_y, t_x)`` (``docs/conventions.md``).

    Parameters
    ----------
    points : (m, 2) float64 array
        Closed boundary (px), ordered with the object on the right, ``m >= 3``.
    neighbors : int
        ``n`` of paper section 3.2 (the planner restricts it to even values, 2 to 200).

    Returns
    -------
    Normals
        ``normals``: (m, 2) unit inward normals. ``fit_error``: (m,) ``e_i`` in px^2.

    Notes
    -----
    The fit error is the residual of the fitted tangent as a first-order model of the
    boundary in its arc length ``s`` (cumulative polygonal length along the window,
    centred): ``P_j ~ P_mean + beta * s_j * t``, with ``t`` the total-least-squares
    direction and the speed ``beta`` fitted by least squares,

    ``e_i = sum_j |P_j - P_mean - beta * s_j * t|^2``  (px^2),

    i.e. the squared distances of the window's points from the line (the plain
    total-least-squares residual) plus the squared residuals of their progress along
    it. See ``docs/conventions.md``, "Fit error", for why.
    """
    p = _checked(points, neighbors)
    m = p.shape[0]
    n = int(neighbors)
    a = n // 2
    # The windows P[i-a] .. P[i+b] as views of one wrapped copy (no (m, n + 1, 2) gather).
    ext = p[np.arange(-a, m + n - a) % m]
    x = sliding_window_view(ext[:, 0], n + 1)
    y = sliding_window_view(ext[:, 1], n + 1)
    dx = x - x.mean(axis=1, keepdims=True)
    dy = y - y.mean(axis=1, keepdims=True)
    sxx = np.einsum("ij,ij->i", dx, dx)
    syy = np.einsum("ij,ij->i", dy, dy)
    sxy = np.einsum("ij,ij->i", dx, dy)
    tx, ty = _principal_axis(sxx, syy, sxy)

    # Arc length along the window, centred.
    step = np.hypot(np.diff(ext[:, 0]), np.diff(ext[:, 1]))
    arc = sliding_window_view(np.concatenate(((0.0,), np.cumsum(step))), n + 1)
    s = arc - arc.mean(axis=1, keepdims=True)
    along = dx * tx[:, None] + dy * ty[:, None]
    ss = np.einsum("ij,ij->i", s, s)
    su = np.einsum("ij,ij->i", s, along)
    beta = np.divide(su, ss, out=np.zeros(m), where=ss > 0)
    # The principal axis has no sense: take the one in which the boundary advances.
    sense = np.where(beta < 0, -1.0, 1.0)
    tx, ty, beta = tx * sense, ty * sense, beta * sense
    along *= sense[:, None]

    # n = (-t_y, t_x); adding 0.0 turns -0.0 into 0.0 (same answer, byte for byte).
    nx, ny = -ty + 0.0, tx + 0.0
    across = dx * nx[:, None] + dy * ny[:, None]
    progress = along - beta[:, None] * s
    fit_error = np.einsum("ij,ij->i", across, across) + np.einsum("ij,ij->i", progress, progress)
    return Normals(normals=np.column_stack((nx, ny)), fit_error=fit_error)


def _principal_axis(
    sxx: FloatArray, syy: FloatArray, sxy: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Unit eigenvector ``(t_x, t_y)`` of ``[[sxx, sxy], [sxy, syy]]``, largest eigenvalue.

    Exact for axis-aligned windows (``sxy == 0``), so the normals of horizontal and
    vertical edges are exactly ``(0, +-1)`` and ``(+-1, 0)``.
    """
    big = 0.5 * (sxx + syy) + np.hypot(0.5 * (sxx - syy), sxy)
    # Two proportional eigenvectors, (big - syy, sxy) and (sxy, big - sxx): take the one
    # with the larger norm, the better conditioned.
    first = (big - syy) >= (big - sxx)
    ux = np.where(first, big - syy, sxy)
    uy = np.where(first, sxy, big - sxx)
    norm = np.hypot(ux, uy)
    ok = norm > 0
    safe = np.where(ok, norm, 1.0)
    # Isotropic (or empty) scatter has no preferred direction; any is as good.
    tx = np.where(ok, ux / safe, 1.0)
    ty = np.where(ok, uy / safe, 0.0)
    aligned = sxy == 0
    tx = np.where(aligned, np.where(sxx >= syy, 1.0, 0.0), tx)
    ty = np.where(aligned, np.where(sxx >= syy, 0.0, 1.0), ty)
    return tx, ty


# --------------------------------------------------------------------------- robust profile

#: Arc length (px) of the chords, behind and ahead of a point, whose angle is the bend there.
BEND_REACH = 4.0
#: A bend of at least this many degrees, the largest within ``BEND_REACH``, is a corner:
#: no fit window crosses it. A curve of radius ``R`` bends by ``BEND_REACH / R`` radians:
#: below this lie the curves of radius above 5.7 px.
CORNER_BEND = 40.0
#: Fit windows stop this far (px) short of a corner, which smoothing and anti-aliasing
#: round over about this length.
CORNER_GUARD = 2.0
#: A window is shortened (by 30 % steps) while its points stray from their line by more than
#: ``STRAIGHT_RESIDUAL`` px RMS, or ``STRAIGHT_SLOPE`` times its length, whichever is more:
#: the first allows for a digital staircase, the second for a gentle curve (the residual
#: of a line fitted to an arc is 0.037 L^2 / R: the slope bounds its turn to about 15 deg).
STRAIGHT_RESIDUAL = 0.35
STRAIGHT_SLOPE = 0.01
#: Shortest fit window, in steps.
MIN_WINDOW = 4
#: The robust profile's fit-error threshold (degrees of bend): normals are trusted on
#: curves of radius above 7.6 px and from 2.5 px off a right-angled corner (``d`` px off a
#: corner that turns by ``phi``, the chord across it makes ``atan((4 - d) sin(phi) /
#: (d + (4 - d) cos(phi)))`` with the edge).
ROBUST_MAX_BEND = 30.0
#: The robust profile's largest window: this fraction of the boundary's points.
ROBUST_WINDOW_FRACTION = 1.0 / 8.0

#: Chords (px) of the bends the noise is read from where features are too close for
#: ``BEND_REACH`` (:func:`boundary_noise`), and the factor that puts that estimate on the
#: same scale: the sub-pixel stage's smoothing correlates the noise over about 1.5 px,
#: which chords this short see only in part; 2.3 is the ratio of the two estimates
#: measured on binary and anti-aliased discs and on the coins of ``skimage.data.coins()``.
NOISE_FINE_REACH = 2.0
NOISE_FINE_SCALE = 2.3

__all__ += ["boundary_noise", "fit_normals_adaptive", "robust_window"]


def robust_window(boundary: Boundary) -> tuple[int, float]:
    """The robust profile's fit window and fit-error threshold for this boundary.

    Parameters
    ----------
    boundary : Boundary
        The (sub-pixel) boundary the normals will be fitted to.

    Returns
    -------
    neighbors : int
        Largest window of :func:`fit_normals_adaptive`: an eighth of the boundary's points
        (an eighth of its length, in px, at its mean spacing), even, clamped to 8-200.
        It grows with the part, so that straight edges are fitted over a length that
        scales with them; the window of each point then shrinks where corners and
        curvature require.
    max_fit_error : float
        ``ROBUST_MAX_BEND`` degrees of bend (see :func:`fit_normals_adaptive`). The bend
        is measured over a fixed arc length (``BEND_REACH`` px) and has no unit, so the
        same threshold keeps the same curves and rejects the same corners on a part of
        any size: a curve of radius above 7.6 px passes, and so do the points of a
        straight edge from 2.5 px off a right-angled corner.
    """
    m = int(np.asarray(boundary.points).shape[0])
    neighbors = 2 * round(m * ROBUST_WINDOW_FRACTION / 2)
    return int(min(200, max(8, neighbors))), ROBUST_MAX_BEND


def fit_normals_adaptive(points: NDArray[np.float64], neighbors: int) -> Normals:
    """Unit inward normals that stay right up to a few px from corners, and the bend.

    The tangent at ``P_i`` is the total-least-squares line of a window ``P[i-a] ..
    P[i+b]`` chosen for that point (indices modulo ``m``):

    1. *Corners.* The bend at ``P_i`` is the angle between the chords from the point
       ``BEND_REACH`` px behind to ``P_i`` and from ``P_i`` to the point ``BEND_REACH``
       px ahead. A bend of at least ``CORNER_BEND`` degrees, the largest within
       ``BEND_REACH``, is a corner.
    2. *Windows that do not cross corners.* ``a = b = neighbors / 2`` where no corner is
       near; nearer than that to a corner, the window stops ``CORNER_GUARD`` px short of
       it and extends on the other side instead (up to ``neighbors`` steps in all), so a
       point beside a corner is fitted to its own edge: one-sided at the corner itself.
    3. *Windows that are straight.* Each window shrinks (its longer side first, so that it
       becomes centred, then both) while its points stray from their line by more than
       ``max(STRAIGHT_RESIDUAL, STRAIGHT_SLOPE * length)`` px RMS. On a curve, a centred
       window's tangent is right whatever its length; a shorter one is needed where the
       curvature changes (a gear's teeth) and where the window reaches past a feature.

    Parameters
    ----------
    points : (m, 2) float64 array
        Closed boundary (px), evenly spaced (as the sub-pixel stage,
        ``dualgrasp._subpixel``, leaves it), ordered with the object on the right,
        ``m >= 3``.
    neighbors : int
        Largest window, in steps (``n`` of paper section 3.2), at least 2; beyond a
        quarter of the boundary (no longer a tangent), it is cut to that.

    Returns
    -------
    Normals
        ``normals``: (m, 2) unit inward normals ``n = (-t_y, t_x)``, ``t`` the fitted
        tangent oriented along the direction of travel (``docs/conventions.md``).
        ``fit_error``: (m,) the bend at each point, in degrees (0 to 180):
        ``BEND_REACH / R`` radians on a curve of radius ``R``, the corner's turn at a
        corner, a few degrees of staircase noise on a straight edge. Unlike
        :func:`fit_normals`' residual it has no unit and does not grow with the window,
        so one threshold (:func:`robust_window`) suits parts of every size.

    Raises
    ------
    InvalidBoundaryError
        ``points`` is not an (m, 2) array of at least 3 finite points.
    InvalidParameterError
        ``neighbors`` is not an integer of at least 2.

    Notes
    -----
    Every window's sums come from prefix sums of the coordinates and their products, so
    the cost is a few dozen vectorised passes over the points whatever the windows: 1 to
    2 ms for 3000 points (more where many windows shrink, as on a gear).
    """
    _checked(points, neighbors)
    return _fit_adaptive(_Outline(points), neighbors)


def _fit_adaptive(outline: _Outline, neighbors: int) -> Normals:
    """:func:`fit_normals_adaptive` on a boundary's :class:`_Outline`."""
    return _fit_adaptive_windows(outline, neighbors)[0]


def _fit_adaptive_windows(outline: _Outline, neighbors: int) -> tuple[Normals, IntArray, IntArray]:
    """:func:`_fit_adaptive`, and each point's window: ``a`` steps behind, ``b`` ahead."""
    _checked_neighbors(neighbors)  # the points were checked by the outline
    q, spacing, reach, bend = outline.q, outline.spacing, outline.reach, outline.bend
    m = q.shape[0]
    n = min(int(neighbors), max(2, m // 8 * 2))
    guard = max(1, round(CORNER_GUARD / spacing))
    a, b = _corner_free_windows(bend, reach, guard, n, m)
    sums = _WindowSums(q, n + 1)
    shortest = min(MIN_WINDOW, n)
    _straighten(sums, a, b, STRAIGHT_SLOPE * spacing, shortest)
    lack = np.maximum(shortest - (a + b), 0)
    b = b + lack  # windows shrunk below the shortest grow back ahead of the point
    _, sxx, syy, sxy = sums.moments(a, b)
    tx, ty = _principal_axis(sxx, syy, sxy)
    i = np.arange(m)
    chord = q[(i + b) % m] - q[(i - a) % m]
    sense = np.where(tx * chord[:, 0] + ty * chord[:, 1] < 0, -1.0, 1.0)
    tx, ty = tx * sense, ty * sense
    # n = (-t_y, t_x); adding 0.0 turns -0.0 into 0.0 (same answer, byte for byte).
    normals = np.column_stack((-ty + 0.0, tx + 0.0))
    return Normals(normals=normals, fit_error=np.abs(bend)), a, b


def boundary_noise(points: NDArray[np.float64], max_bend: float = ROBUST_MAX_BEND) -> float:
    """How far the boundary's points stray from a smooth curve: its noise, in px.

    The bend at ``P_i`` (the angle between the chords ``BEND_REACH`` px behind and ahead,
    :func:`fit_normals_adaptive`) is ``2 h / L`` for a point ``h`` px off the chord of
    length ``2 L`` through its neighbours. On a smooth curve it changes slowly; what
    changes from point to point is noise (a staircase the smoothing left, anti-aliasing
    rounding, a photograph's grain). So the noise is the robust spread (1.4826 times the
    median absolute deviation) of the bend's own second difference ``b_i - (b_{i-j} +
    b_{i+j}) / 2``, ``j = 2 r`` (``r`` steps of ``BEND_REACH``; a curvature that changes
    linearly cancels), over the points where no bend of ``max_bend`` or more (a corner)
    lies under the chords involved. Turned into px (``h = b L / 2``) and divided by the
    standard deviation that independent noise of 1 px on every point would give that
    difference (``sqrt(1.75)``). Where features leave fewer than 5 % of the points for
    that (a small star, a fine gear), the same is read from bends over chords of
    ``NOISE_FINE_REACH`` px, ``j = r``, (``sqrt(4.375)``), times ``NOISE_FINE_SCALE``.

    Parameters
    ----------
    points : (m, 2) float64 array
        Closed, evenly spaced boundary (px), ``m >= 3``.
    max_bend : float
        Bends (degrees) at or above this are features, not noise.

    Returns
    -------
    float
        ``sigma`` (px): about 0.02-0.04 px for an anti-aliased picture, 0.1 px for a binary
        one after the sub-pixel stage's smoothing, 0.1-0.3 px for a photographed coin.
    """
    return _noise(_Outline(points), max_bend)


def _noise(outline: _Outline, max_bend: float) -> float:
    """:func:`boundary_noise` on a boundary's :class:`_Outline`."""
    q, spacing, reach = outline.q, outline.spacing, outline.reach
    m = q.shape[0]
    sharp = np.abs(outline.bend) >= max_bend
    # Bends over BEND_REACH, 2 r apart; where features leave too few points for that (a
    # small star, a fine gear), bends over chords of NOISE_FINE_REACH px, r' apart.
    fine = max(1, min(round(NOISE_FINE_REACH / spacing), (m - 1) // 4))
    for r, j, variance, scale in (
        (reach, 2 * reach, 1.75, 1.0),
        (fine, fine, 4.375, NOISE_FINE_SCALE),
    ):
        j = max(1, min(j, (m - 1) // 2))
        bend = np.radians(outline.bend if r == reach else _bend(q, r))
        # px of noise per radian of spread: h = b L / 2, over the difference's deviation.
        unit = scale * r * spacing / 2.0 / float(np.sqrt(variance))
        dev = np.abs(bend - 0.5 * (roll(bend, j) + roll(bend, -j)))
        calm = _away_from(sharp, min(j + r, (m - 1) // 2))
        if np.count_nonzero(calm) >= max(8, m // 20):
            break
    if not np.any(calm):
        calm = ~sharp if np.any(~sharp) else np.ones(m, dtype=np.bool_)
    spread = 1.4826 * median(dev[calm])
    return spread * unit


class _Outline:
    """What the robust fit and the noise estimate share of a closed boundary, computed
    once for both (the planner makes one, :func:`_noise` and :func:`_fit_adaptive` read
    it): its points about their mean ``q``, the mean spacing (px), ``BEND_REACH`` in
    steps and the bend over it (degrees).

    Raises ``InvalidBoundaryError`` as :func:`boundary_noise` does.
    """

    def __init__(self, points: NDArray[np.float64]) -> None:
        p = _checked(points, 2)
        self.q = p - p.mean(axis=0)
        self.spacing, self.reach = _spacing_and_reach(self.q)
        self.bend = _bend(self.q, self.reach)


def _away_from(mask: NDArray[np.bool_], span: int) -> NDArray[np.bool_]:
    """Points with no ``mask`` point within ``span`` steps either way (closed boundary)."""
    m = mask.shape[0]
    ext = np.concatenate((mask[-span:], mask, mask[:span])) if span else mask
    count = np.concatenate(((0,), np.cumsum(ext)))
    idx = np.arange(m)
    return np.asarray((count[idx + 2 * span + 1] - count[idx]) == 0)


def corner_indices(points: NDArray[np.float64]) -> IntArray:
    """Indices of the corners of a closed boundary, as :func:`fit_normals_adaptive` finds them.

    Parameters
    ----------
    points : (m, 2) float64 array
        Closed boundary (px), evenly spaced, ``m >= 3``.

    Returns
    -------
    (k,) intp array
        Ascending indices of the points where the bend is at least ``CORNER_BEND``
        degrees and the largest within ``BEND_REACH`` px.
    """
    q = np.asarray(points, dtype=np.float64)
    q = q - q.mean(axis=0)
    _, reach = _spacing_and_reach(q)
    return _corners(_bend(q, reach), reach)


def _spacing_and_reach(q: FloatArray) -> tuple[float, int]:
    """Mean step (px) of the closed polyline and ``BEND_REACH`` in steps."""
    m = q.shape[0]
    step = np.hypot(*(roll(q, -1) - q).T)
    spacing = float(step.mean()) or 1.0
    return spacing, max(1, min(round(BEND_REACH / spacing), (m - 1) // 2))


def _bend(q: FloatArray, reach: int) -> FloatArray:
    """Signed angle (degrees) between the chords ``P[i-r] -> P[i]`` and ``P[i] -> P[i+r]``."""
    u = q - roll(q, reach)
    v = roll(q, -reach) - q
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    dot = u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]
    return np.asarray(np.degrees(np.arctan2(cross, dot)), dtype=np.float64)


def _corners(bend: FloatArray, reach: int) -> IntArray:
    """Indices of the corners: bends of at least ``CORNER_BEND``, largest within ``reach``."""
    m = bend.shape[0]
    size = np.abs(bend)
    found = np.flatnonzero(size >= CORNER_BEND)
    if found.size:
        # The largest within ``reach`` either way (reach <= (m - 1) // 2: distinct points);
        # only the few points bent enough are compared with their neighbours.
        near = size[(found[:, None] + np.arange(-reach, reach + 1)) % m]
        found = found[size[found] >= near.max(axis=1)]
    if found.size > 1:
        # A flat top (equal bends side by side) is one corner, at its first point.
        first = np.ones(found.size, dtype=np.bool_)
        first[1:] = np.diff(found) > 1
        if found[0] == 0 and found[-1] == m - 1 and found.size < m:
            first[0] = False
        found = found[first]
    return np.asarray(found, dtype=np.intp)


def _corner_free_windows(
    bend: FloatArray, reach: int, guard: int, n: int, m: int
) -> tuple[IntArray, IntArray]:
    """Steps ``a`` behind and ``b`` ahead of each point that stay off the corners."""
    half = n // 2
    corners = _corners(bend, reach)
    if corners.size == 0:
        return np.full(m, half, dtype=np.intp), np.full(m, n - half, dtype=np.intp)
    i = np.arange(m)
    k = corners.size
    ahead = np.searchsorted(corners, i, side="left")
    behind = np.searchsorted(corners, i, side="right") - 1
    to_next = np.where(ahead < k, corners[ahead % k], corners[0] + m) - i
    to_prev = i - np.where(behind >= 0, corners[behind % k], corners[-1] - m)
    room_behind, room_ahead = to_prev - guard, to_next - guard
    a = np.clip(np.minimum(half, room_behind), 0, None)
    b = np.clip(np.minimum(n - half, room_ahead), 0, None)
    # Cut short on one side, the window extends on the other (a one-sided fit).
    b = np.where(a < half, np.clip(np.minimum(n - a, room_ahead), 0, None), b)
    a = np.where(b < n - half, np.clip(np.minimum(n - b, room_behind), 0, None), a)
    # Within the guard of a corner: the side away from it, as far as that side goes.
    short = a + b < min(MIN_WINDOW, n)
    ahead_side = short & (room_ahead >= room_behind)
    behind_side = short & ~ahead_side
    reach_ahead = np.clip(room_ahead, MIN_WINDOW, n)
    reach_behind = np.clip(room_behind, MIN_WINDOW, n)
    a = np.where(ahead_side, 0, np.where(behind_side, reach_behind, a))
    b = np.where(ahead_side, reach_ahead, np.where(behind_side, 0, b))
    return a.astype(np.intp), b.astype(np.intp)


def _straighten(sums: _WindowSums, a: IntArray, b: IntArray, slope: float, shortest: int) -> None:
    """Shrink the windows ``a``, ``b`` (in place) while their points stray from their
    line (:func:`fit_normals_adaptive`, step 3); ``slope`` is ``STRAIGHT_SLOPE`` times
    the spacing (px per step). Every pass shrinks the windows that remain by 30 %: it
    ends."""
    active = np.arange(a.shape[0])
    # _shrink's floor(0.7 * side) of every side length, looked up (windows only shrink).
    shorter = np.floor(0.7 * np.arange(int(max(a.max(initial=0), b.max(initial=0))) + 1))
    shorter = shorter.astype(np.intp)
    while active.size:
        wa, wb = a[active], b[active]
        residual = np.sqrt(np.maximum(_least_variance(*sums.moments(wa, wb, active)), 0.0))
        width = wa + wb
        tolerance = np.maximum(STRAIGHT_RESIDUAL, slope * width)
        bent = (residual > tolerance) & (width > shortest)
        active = active[bent]
        a[active], b[active] = _shrink(wa[bent], wb[bent], shorter)


def _shrink(a: IntArray, b: IntArray, shorter: IntArray | None = None) -> tuple[IntArray, IntArray]:
    """Shorten the longer side by 30 % (not below the other); both when they are equal.

    ``shorter``: ``floor(0.7 * v)`` for every ``v`` up to the longest side, if at hand.
    """
    if shorter is None:
        shorter_a = np.floor(0.7 * a).astype(np.intp)
        shorter_b = np.floor(0.7 * b).astype(np.intp)
    else:
        shorter_a, shorter_b = shorter[a], shorter[b]
    new_a = np.where(a > b, np.maximum(b, shorter_a), np.where(a == b, shorter_a, a))
    new_b = np.where(b > a, np.maximum(a, shorter_b), np.where(a == b, shorter_b, b))
    return new_a, new_b


def _least_variance(
    count: FloatArray, sxx: FloatArray, syy: FloatArray, sxy: FloatArray
) -> FloatArray:
    """Mean squared distance (px^2) of a window's points from its total-least-squares line."""
    small = 0.5 * (sxx + syy) - np.hypot(0.5 * (sxx - syy), sxy)
    return np.asarray(small / count, dtype=np.float64)


class _WindowSums:
    """Sums over the windows ``P[i-a] .. P[i+b]`` from prefix sums (wrapping around).

    The prefix sums of ``1, x, y, x^2, y^2, x y`` are kept as six contiguous columns:
    a window's sums are then gathers of flat arrays (cheaper than rows of six).
    """

    def __init__(self, q: FloatArray, reach: int) -> None:
        m = q.shape[0]
        self.reach = reach
        ext = q[np.arange(-reach, m + reach) % m]
        x, y = ext[:, 0], ext[:, 1]
        self.columns = tuple(_prefix(c) for c in (np.ones_like(x), x, y, x * x, y * y, x * y))
        self.index = np.arange(m) + reach

    def moments(
        self, a: IntArray, b: IntArray, at: IntArray | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Point count and scatter ``sxx, syy, sxy`` (px^2) about the mean of each window
        (of every point, or of the points ``at``)."""
        index = self.index if at is None else self.index[at]
        hi, lo = index + b + 1, index - a
        c0, c1, c2, c3, c4, c5 = self.columns
        count = c0[hi] - c0[lo]
        mx, my = (c1[hi] - c1[lo]) / count, (c2[hi] - c2[lo]) / count
        cmx = count * mx
        sxx = (c3[hi] - c3[lo]) - cmx * mx
        syy = (c4[hi] - c4[lo]) - count * my * my
        sxy = (c5[hi] - c5[lo]) - cmx * my
        return count, sxx, syy, sxy


def _prefix(values: FloatArray) -> FloatArray:
    """``0, v0, v0 + v1, ...``: the running sums (in order) after a leading zero."""
    out = np.zeros(values.shape[0] + 1)
    np.cumsum(values, out=out[1:])
    return out


def _checked(points: NDArray[np.float64], neighbors: int) -> NDArray[np.float64]:
    """The boundary as an (m, 2) float array, after the checks both fits share."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InvalidBoundaryError(f"points must be an (m, 2) array, got shape {p.shape}")
    m = p.shape[0]
    if m < 3:
        raise InvalidBoundaryError(f"a closed boundary needs at least 3 points, got {m}")
    if not np.all(np.isfinite(p)):
        raise InvalidBoundaryError("boundary points must be finite")
    _checked_neighbors(neighbors)
    return p


def _checked_neighbors(neighbors: int) -> None:
    if isinstance(neighbors, bool) or not isinstance(neighbors, int | np.integer):
        raise InvalidParameterError("neighbors must be an integer")
    if neighbors < 2:
        raise InvalidParameterError("neighbors must be at least 2")
