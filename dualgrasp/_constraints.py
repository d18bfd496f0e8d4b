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
    """

    def __init__(
        self,
        points: FloatArray,
        min_distance: float,
        com_inside: bool,
    ) -> None:
        self.points = points  # contact positions relative to the centre of mass
        # Points exactly min_distance apart (1 px steps along a straight edge) meet it
        # whatever the rounding of the centre of mass they are measured from: the same
        # part listed from another vertex gets the same grasp.
        self.min_distance2 = min_distance * min_distance * (1.0 - _TIE)
        self.com_inside = com_inside

    @property
    def active(self) -> bool:
        return self.min_distance2 > 0 or self.com_inside

    def replacements(self, groups: NDArray[np.intp], slot: int) -> NDArray[np.bool_]:
        """(s, m) mask: may candidate j take ``slot`` of group s?"""
        s, m = groups.shape[0], self.points.shape[0]
        ok = np.ones((s, m), dtype=bool)
        others = np.delete(groups, slot, axis=1)  # (s, 3)
        if self.min_distance2 > 0:
            diff = self.points[None, :, None, :] - self.points[others][:, None, :, :]
            ok &= np.all(np.einsum("smkd,smkd->smk", diff, diff) >= self.min_distance2, axis=2)
            # The three that stay must also be far enough apart among themselves.
            kept = self.points[others]
            for a, b in ((0, 1), (0, 2), (1, 2)):
                gap = kept[:, a] - kept[:, b]
                ok &= (np.einsum("sd,sd->s", gap, gap) >= self.min_distance2)[:, None]
        if self.com_inside:
            ok &= _com_inside(self.points[others], self.points)
        return ok

    def groups(self, groups: NDArray[np.intp]) -> NDArray[np.bool_]:
        """(s,) mask: does each whole group meet the constraints?"""
        pts = self.points[groups]  # (s, 4, 2)
        ok = np.ones(groups.shape[0], dtype=bool)
        if self.min_distance2 > 0:
            diff = pts[:, :, None, :] - pts[:, None, :, :]
            dist2 = np.einsum("sabd,sabd->sab", diff, diff)
            iu = np.triu_indices(4, 1)
            ok &= np.all(dist2[:, iu[0], iu[1]] >= self.min_distance2, axis=1)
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
