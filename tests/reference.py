"""Independent references for the tests: the Appendix run literally, and force closure.

Nothing here is shared with the library's search: the Appendix loop is O(k^4) exactly as
printed in the paper, and its Polygon and Cross conditions are the paper's geometric
statements (a point strictly inside a triangle, two segments crossing at a point interior
to both) evaluated in exact integer arithmetic on homogeneous dual points.
"""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
from numpy.typing import NDArray


def _to_int_homogeneous(w: NDArray[np.float64]) -> list[tuple[int, int, int]]:
    """Exact integer multiples of the float wrenches (a common power-of-two scale)."""
    fr = [[Fraction(float(v)) for v in row] for row in w]
    den = 1
    for row in fr:
        for v in row:
            den = den * v.denominator // math.gcd(den, v.denominator)
    return [tuple(int(v * den) for v in row) for row in fr]  # type: ignore[misc]


def det_sign_reference(
    a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64]
) -> int:
    """Sign of ``det(a, b, c)`` in ``fractions.Fraction`` arithmetic: exact, and free of
    the library's own exact path (its integers over a common denominator)."""
    m = [[Fraction(float(v)) for v in r] for r in (a, b, c)]
    d = (
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    )
    return (d > 0) - (d < 0)


def _sgn(x: int) -> int:
    return (x > 0) - (x < 0)


class _Duals:
    """Dual points of the plane tau = 1 in homogeneous integers, with torque signs.

    A dual point ``(x/z, y/z)`` is kept as ``(x, y, z)``; the orientation of three of them
    is ``sign(det) * sign(z_a z_b z_c)``.
    """

    def __init__(self, wrenches: NDArray[np.float64]) -> None:
        self.h = _to_int_homogeneous(wrenches)
        self.sign = [_sgn(z) for _, _, z in self.h]
        self._cache: dict[tuple[int, int, int], int] = {}

    def orient(self, a: int, b: int, c: int) -> int:
        key = (a, b, c)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        (ax, ay, az), (bx, by, bz), (cx, cy, cz) = self.h[a], self.h[b], self.h[c]
        det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
        val = _sgn(det) * self.sign[a] * self.sign[b] * self.sign[c]
        self._cache[key] = val
        return val

    def polygon(self, g: tuple[int, int, int, int]) -> bool:
        """One point of the other sign strictly inside the triangle of three of one sign."""
        for lone in g:
            rest = [p for p in g if p != lone]
            if any(self.sign[p] == self.sign[lone] for p in rest):
                continue
            if len({self.sign[p] for p in rest}) != 1:
                continue
            a, b, c = rest
            o = (self.orient(a, b, lone), self.orient(b, c, lone), self.orient(c, a, lone))
            if o[0] != 0 and o[0] == o[1] == o[2]:
                return True
        return False

    def cross(self, g: tuple[int, int, int, int]) -> bool:
        """Two of each sign, and the two equal-sign segments cross inside both."""
        pos = [p for p in g if self.sign[p] > 0]
        neg = [p for p in g if self.sign[p] < 0]
        if len(pos) != 2 or len(neg) != 2:
            return False
        (a, b), (c, d) = pos, neg
        return (
            self.orient(a, b, c) * self.orient(a, b, d) < 0
            and self.orient(c, d, a) * self.orient(c, d, b) < 0
        )


ROUNDING_EPSILON = 1e-12  # the library's floor: closure by rounding alone is refused


def face_epsilon(g: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance from the origin to the nearest face plane of tetrahedra (n, 4, 3)."""
    best = np.full(g.shape[0], np.inf)
    for skip in range(4):
        a, b, c = (g[:, i] for i in range(4) if i != skip)
        n = np.cross(b - a, c - a)
        d = np.abs((n * a).sum(axis=1)) / np.maximum(np.linalg.norm(n, axis=1), 1e-300)
        best = np.minimum(best, d)
    return best


def appendix_search(
    wrenches: NDArray[np.float64], accept: object = None, margin: float = 0.0
) -> tuple[tuple[int, int, int, int] | None, str | None, int]:
    """The Appendix's Main(Boundary) on candidates already sorted by ``d``.

    Returns ``(group, condition, tested)`` with the group as positions in the order,
    the three earlier points lexicographically smallest and the new point last. A group
    must also reach ``epsilon >= max(margin, ROUNDING_EPSILON)``; ``accept`` is an
    optional extra test of a group (the hand constraints).
    """
    w = np.asarray(wrenches, dtype=np.float64)
    floor = max(margin, ROUNDING_EPSILON)

    def good(g: tuple[int, int, int, int]) -> bool:
        if face_epsilon(w[list(g)][None])[0] < floor:
            return False
        return accept is None or bool(accept(g))  # type: ignore[operator]

    duals = _Duals(wrenches)
    k = len(duals.h)
    for t in range(k):  # For each PointInfo in Boundary
        for rest in itertools.combinations(range(t), 3):  # Combination(PointInfo, Analyzed)
            g = (*rest, t)
            cond = "polygon" if duals.polygon(g) else "cross" if duals.cross(g) else None
            if cond is not None and good(g):
                return g, cond, t + 1
    return None, None, k


def exact_force_closure(w: NDArray[np.float64]) -> bool:
    """Rank 3 and a strictly positive null combination, by exact Gaussian elimination."""
    rows = [[Fraction(float(w[j, i])) for j in range(4)] for i in range(3)]  # 3 x 4 matrix
    pivots: list[int] = []
    r = 0
    for col in range(4):
        piv = next((i for i in range(r, 3) if rows[i][col] != 0), None)
        if piv is None:
            continue
        rows[r], rows[piv] = rows[piv], rows[r]
        inv = 1 / rows[r][col]
        rows[r] = [v * inv for v in rows[r]]
        for i in range(3):
            if i != r and rows[i][col] != 0:
                f = rows[i][col]
                rows[i] = [a - f * b for a, b in zip(rows[i], rows[r], strict=True)]
        pivots.append(col)
        r += 1
    if r != 3:
        return False
    free = next(c for c in range(4) if c not in pivots)
    lam = [Fraction(0)] * 4
    lam[free] = Fraction(1)
    for i, col in enumerate(pivots):
        lam[col] = -rows[i][free]
    return all(v > 0 for v in lam) or all(v < 0 for v in lam)


def _orient_all(duals: _Duals, w: NDArray[np.float64], a, b, c):  # type: ignore[no-untyped-def]
    """Orientation of dual-point triangles (a, b, c) (index arrays): float, then exact."""
    pa, pb, pc = w[a], w[b], w[c]
    det = np.einsum("ij,ij->i", pa, np.cross(pb, pc))
    # A generous bound on the rounding error: 1e-13 times the sum of |products|.
    bound = 1e-13 * (
        np.abs(pa[:, 0]) * (np.abs(pb[:, 1] * pc[:, 2]) + np.abs(pb[:, 2] * pc[:, 1]))
        + np.abs(pa[:, 1]) * (np.abs(pb[:, 0] * pc[:, 2]) + np.abs(pb[:, 2] * pc[:, 0]))
        + np.abs(pa[:, 2]) * (np.abs(pb[:, 0] * pc[:, 1]) + np.abs(pb[:, 1] * pc[:, 0]))
    )
    zs = np.sign(pa[:, 2]) * np.sign(pb[:, 2]) * np.sign(pc[:, 2])
    out = (np.sign(det) * zs).astype(np.int64)
    for k in np.flatnonzero(np.abs(det) <= bound):
        out[k] = duals.orient(int(a[k]), int(b[k]), int(c[k]))
    return out


def appendix_search_vectorized(
    wrenches: NDArray[np.float64], margin: float = 0.0
) -> tuple[tuple[int, int, int, int] | None, str | None, int]:
    """The same as :func:`appendix_search`, each step's triples evaluated at once.

    The paper's two geometric conditions, written out for the four points (i, j, l, t)
    of every group from the orientations of its four triangles.
    """
    w = np.asarray(wrenches, dtype=np.float64)
    duals = _Duals(w)
    s = np.sign(w[:, 2]).astype(np.int64)
    k = w.shape[0]
    tri = np.empty((0, 3), dtype=np.intp)
    for t in range(3, k):
        # Every triple of the first t points (not in lexicographic order: see below).
        pi, pj = np.triu_indices(t - 1, 1)
        tri = np.vstack((tri, np.column_stack((pi, pj, np.full_like(pi, t - 1)))))
        i, j, l = tri[:, 0], tri[:, 1], tri[:, 2]
        tt = np.full_like(i, t)
        o_ijl = _orient_all(duals, w, i, j, l)
        o_ijt = _orient_all(duals, w, i, j, tt)
        o_ilt = _orient_all(duals, w, i, l, tt)
        o_jlt = _orient_all(duals, w, j, l, tt)
        si, sj, sl, st = s[i], s[j], s[l], s[t]

        def inside(x, y, z):  # type: ignore[no-untyped-def]
            return (x != 0) & (x == y) & (y == z)

        poly = (
            ((st != si) & (si == sj) & (sj == sl) & inside(o_ijt, o_jlt, -o_ilt))
            | ((sl != si) & (si == sj) & (sj == st) & inside(o_ijl, -o_jlt, o_ilt))
            | ((sj != si) & (si == sl) & (sl == st) & inside(-o_ijl, o_jlt, o_ijt))
            | ((si != sj) & (sj == sl) & (sl == st) & inside(o_ijl, o_ilt, -o_ijt))
        )
        cross = (
            ((si == sj) & (sl == st) & (si != sl) & (o_ijl * o_ijt < 0) & (o_ilt * o_jlt < 0))
            | ((si == sl) & (sj == st) & (si != sj) & (o_ijl * o_ilt > 0) & (o_ijt * o_jlt > 0))
            | ((si == st) & (sj == sl) & (si != sj) & (o_ijt * o_ilt < 0) & (o_ijl * o_jlt < 0))
        )
        ok = poly | cross
        if np.any(ok):
            hits = np.flatnonzero(ok)
            groups = np.stack(
                (w[i[hits]], w[j[hits]], w[l[hits]], np.broadcast_to(w[t], (len(hits), 3))), 1
            )
            ok[hits[face_epsilon(groups) < max(margin, ROUNDING_EPSILON)]] = False
        if np.any(ok):
            hits = np.flatnonzero(ok)
            f = int(hits[np.lexsort((l[hits], j[hits], i[hits]))[0]])
            g = (int(i[f]), int(j[f]), int(l[f]), t)
            return g, ("polygon" if poly[f] else "cross"), t + 1
    return None, None, k


def region_epsilon_reference(wrench: NDArray[np.float64], placements: list[list[int]]) -> float:
    """Region epsilon by its definition: the smallest epsilon over every choice of one
    placement per finger (``placements[f]``: rows of ``wrench`` finger ``f`` may land on),
    0 as soon as one choice is not in force closure (exact elimination)."""
    worst = math.inf
    for choice in itertools.product(*placements):
        w = wrench[list(choice)]
        if len(set(choice)) < 4 or not exact_force_closure(w):
            return 0.0
        worst = min(worst, float(face_epsilon(w[None])[0]))
    return worst


def com_strictly_inside(pts: NDArray[np.float64]) -> bool:
    """The origin strictly inside the convex hull of four 2-D points (exact orientation
    tests on the float values, as fractions)."""
    q = [(Fraction(float(x)), Fraction(float(y))) for x, y in pts]
    for a, b, c in itertools.combinations(range(4), 3):
        (ax, ay), (bx, by), (cx, cy) = q[a], q[b], q[c]
        o = [ax * by - ay * bx, bx * cy - by * cx, cx * ay - cy * ax]
        if all(v > 0 for v in o) or all(v < 0 for v in o):
            return True
    return False


def region_scores_float(
    wrench: NDArray[np.float64], placed: NDArray[np.intp]
) -> NDArray[np.float64]:
    """Region epsilon of every group of four candidates at once, in floats: (C(k, 4),).

    ``placed[c]`` are the rows of ``wrench`` candidate ``c``'s finger may land on. For
    each group, the smallest face distance over every choice of one placement per
    finger, 0 when a choice is not in force closure (signs of the null combination
    from ``numpy.linalg.det``). Returns the values and the groups, in
    ``itertools.combinations`` order.
    """
    k, s = placed.shape
    groups = np.array(list(itertools.combinations(range(k), 4)), dtype=np.intp)
    grid = np.array(list(itertools.product(range(s), repeat=4)), dtype=np.intp)
    out = np.empty(len(groups))
    for lo in range(0, len(groups), 256):
        g = groups[lo : lo + 256]
        rows = placed[g[:, None, :], grid[None, :, :]]  # (b, s^4, 4)
        w = wrench[rows]  # (b, s^4, 4, 3)
        flat = w.reshape(-1, 4, 3)
        lam = np.stack(
            [np.linalg.det(np.delete(flat, i, axis=1)) * (-1) ** i for i in range(4)], axis=1
        )
        closed = np.all(lam > 0, axis=1) | np.all(lam < 0, axis=1)
        eps = np.where(closed, face_epsilon(flat), 0.0).reshape(len(g), -1)
        out[lo : lo + 256] = eps.min(axis=1)
    return out, groups  # type: ignore[return-value]
