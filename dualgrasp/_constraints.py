"""Hand constraints on a group of four contacts, applied inside the searches.

The paper names two weaknesses of its grasps (section 5): contacts may be too close for
real fingers, and the centre of mass may lie outside the quadrilateral of the contacts
(bad for a part that is lifted). Both searches take these constraints into account while
searching, not as a filter afterwards, so a feasible grasp is not lost behind an
infeasible one.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["HandConstraints"]

FloatArray = NDArray[np.float64]

# Relative slack on the squared minimum distance: far above the rounding of a difference
# of coordinates about a centre of mass (1e-16 relative), far below any length that
# matters to a hand (1e-9 of it).
_TIE = 1e-9


class HandConstraints:
    """What the hand needs of a group besides force closure .

    Parameters
    ----------
    points : (k, 2) float64 array
        Contact positions of the candidates relative to the centre of mass (px).
    min_distance : float
        Smallest distance between any two contacts (px), e.g. the finger width.
    com_inside : bool
        Require the centre of mass strictly inside the quadrilateral of the contacts.
    max_span : float or None
        The hand's reach: largest distance between any two contacts (px); None: no limit.
    """

    def __init__(
        self,
        points: FloatArray,
        min_distance: float,
        com_inside: bool,
        max_span: float | None = None,
    ) -> None:
        self.points = points  # contact positions relative to the centre of mass
        # Points exactly min_distance apart (1 px steps along a straight edge) meet it
        # whatever the rounding of the centre of mass they are measured from: the same
        # part listed from another vertex gets the same grasp.
        self.min_distance2 = min_distance * min_distance * (1.0 - _TIE)
        self.com_inside = com_inside
        self.max_span2 = np.inf if max_span is None else max_span * max_span
        #: A reach limit is set.
        self.spanned = max_span is not None
        # |p|^2 of every candidate, for the reach's squared distances.
        self._sq = np.einsum("md,md->m", points, points) if self.spanned else None

    @property
    def active(self) -> bool:
        return self.min_distance2 > 0 or self.com_inside or self.spanned

    def pair_ok(self, dist2: FloatArray) -> NDArray[np.bool_]:
        """Whether two contacts this far apart (squared) may both be used."""
        ok = dist2 >= self.min_distance2
        if self.spanned:
            ok &= dist2 <= self.max_span2
        return np.asarray(ok)

    def replacements(self, groups: NDArray[np.intp], slot: int) -> NDArray[np.bool_]:
        """(s, m) mask: may candidate j take ``slot`` of group s?"""
        s, m = groups.shape[0], self.points.shape[0]
        ok = np.ones((s, m), dtype=bool)
        others = np.delete(groups, slot, axis=1)  # (s, 3)
        if self.spanned:
            # Squared distances as |p|^2 + |q|^2 - 2 p . q, one matrix product: the reach
            # is checked against every candidate of every slot (the ascent's inner step).
            sq = self._sq
            assert sq is not None
            kept_pts = self.points[others].reshape(-1, 2)  # (3s, 2)
            d2 = (kept_pts @ self.points.T).reshape(s, 3, m)
            d2 *= -2.0
            d2 += sq[others][:, :, None]
            d2 += sq[None, None, :]
            ok &= d2.max(axis=1) <= self.max_span2
            if self.min_distance2 > 0:
                ok &= d2.min(axis=1) >= self.min_distance2
        elif self.min_distance2 > 0:
            diff = self.points[None, :, None, :] - self.points[others][:, None, :, :]
            ok &= np.all(self.pair_ok(np.einsum("smkd,smkd->smk", diff, diff)), axis=2)
        if self.min_distance2 > 0 or self.spanned:
            # The three that stay must also be far enough apart among themselves.
            kept = self.points[others]
            for a, b in ((0, 1), (0, 2), (1, 2)):
                gap = kept[:, a] - kept[:, b]
                ok &= self.pair_ok(np.einsum("sd,sd->s", gap, gap))[:, None]
        if self.com_inside:
            ok &= _com_inside(self.points[others], self.points)
        return ok

    def groups(self, groups: NDArray[np.intp]) -> NDArray[np.bool_]:
        """(s,) mask: does each whole group meet the constraints?"""
        pts = self.points[groups]  # (s, 4, 2)
        ok = np.ones(groups.shape[0], dtype=bool)
        if self.min_distance2 > 0 or self.spanned:
            diff = pts[:, :, None, :] - pts[:, None, :, :]
            dist2 = np.einsum("sabd,sabd->sab", diff, diff)
            iu = np.triu_indices(4, 1)
            ok &= np.all(self.pair_ok(dist2[:, iu[0], iu[1]]), axis=1)
        if self.com_inside:
            ok &= _com_inside_groups(pts)
        return ok


def _cross2(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])


def _com_inside_groups(pts: FloatArray) -> NDArray[np.bool_]:
    """(s,) whether the origin is strictly inside the convex hull of four points."""
    s = pts.shape[0]
    ok = np.zeros(s, dtype=bool)
    for tri in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)):
        a, b, c = (pts[:, i] for i in tri)
        o1, o2, o3 = _cross2(a, b), _cross2(b, c), _cross2(c, a)
        ok |= ((o1 > 0) & (o2 > 0) & (o3 > 0)) | ((o1 < 0) & (o2 < 0) & (o3 < 0))
    return ok


def _com_inside(others: FloatArray, points: FloatArray) -> NDArray[np.bool_]:
    """(s, m): origin strictly inside hull(others[s] + points[m])."""
    s, m = others.shape[0], points.shape[0]
    pts = np.empty((s, m, 4, 2))
    pts[:, :, :3] = others[:, None]
    pts[:, :, 3] = points[None]
    return _com_inside_groups(pts.reshape(-1, 4, 2)).reshape(s, m)
