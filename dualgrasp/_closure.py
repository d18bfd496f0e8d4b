"""Force closure of four wrenches and how far inside it they are (paper 2.2 and 3.4 b).

Between the dual points (stage 3) and the searches (stage 4) in the pipeline's data-flow
order: both searches (:mod:`dualgrasp._search`, :mod:`dualgrasp._best`) and the quality
stage (:mod:`dualgrasp._quality`) take their predicates and measures from here, and this
module depends on nothing of the pipeline.

- *Force closure*, decided exactly (``docs/conventions.md``, "Force closure"): the null
  combination ``sum(lambda_i * w_i) = 0`` of four wrenches has ``lambda_i = (-1)^i
  det(w_j, w_k, w_l)``, and the group is in force closure exactly when the four
  ``lambda_i`` are non-zero and of one sign: on dual points, the paper's Polygon condition
  when the torque signs split 3-1 and its Cross condition when they split 2-2 (paper 2.2,
  taken strictly). Signs of determinants are certified by a rounding-error bound, or
  recomputed in exact rational arithmetic.
- *Measures*, in floating point: the Ferrari-Canny ``epsilon`` of a group in force
  closure (:func:`simplex_epsilon`, paper 3.4 b) and the signed distance that the best
  search climbs (:func:`signed_epsilon`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import InvalidParameterError
from ._types import Condition

__all__ = [
    "DET_REL_ERROR",
    "ROUNDING_EPSILON",
    "TINY",
    "abs_cross_terms",
    "condition_of",
    "cross3",
    "cross_condition",
    "det_sign",
    "exact_det_sign",
    "group_condition",
    "is_force_closure",
    "null_signs",
    "polygon_condition",
    "signed_epsilon",
    "simplex_epsilon",
]

FloatArray = NDArray[np.float64]
SignArray = NDArray[np.int8]

# Relative bound on the rounding error of a 3x3 determinant evaluated as a . (b x c)
# (and of a 3-term dot product): a few units of 2^-53 times the sum of the absolute
# products; 1e-15 is about nine units, a safe over-estimate.
DET_REL_ERROR = 1e-15
# Below this the products above may have underflowed, and the bound no longer holds.
TINY = 1e-270
# A group whose epsilon is below this holds only by the rounding of its inputs (two
# normals of a symmetric part that should be exactly opposite, say): not accepted.
ROUNDING_EPSILON = 1e-12
# The vertices of each face of a tetrahedron of four wrenches, face f opposite vertex f.
_FACES = np.array([[j for j in range(4) if j != skip] for skip in range(4)])


# --------------------------------------------------------------------------- predicates


def cross3(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a x b`` for broadcastable stacks of 3-vectors (``np.cross`` without its overhead)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    # Written into its place: on the region search's thousands of tetrahedra, stacking
    # the three components afterwards cost three times the arithmetic.
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    x = out[..., 0]
    np.multiply(a1, b2, out=x)
    x -= a2 * b1
    x = out[..., 1]
    np.multiply(a2, b0, out=x)
    x -= a0 * b2
    x = out[..., 2]
    np.multiply(a0, b1, out=x)
    x -= a1 * b0
    return out


def exact_det_sign(a: FloatArray, b: FloatArray, c: FloatArray) -> int:
    """Sign of ``det(a, b, c)`` in exact arithmetic, for the exact values of the floats.

    Every float is an integer over a power of two: over their largest denominator all
    nine are integers, and the determinant of those (Python integers, exact) has the
    sign of the original one (a positive factor, that denominator cubed, apart).
    """
    ratios = [float(v).as_integer_ratio() for v in (*a, *b, *c)]
    den = max(d for _, d in ratios)
    ax, ay, az, bx, by, bz, cx, cy, cz = (n * (den // d) for n, d in ratios)
    det = ax * (by * cz - bz * cy) + ay * (bz * cx - bx * cz) + az * (bx * cy - by * cx)
    return (det > 0) - (det < 0)


def abs_cross_terms(b: FloatArray, c: FloatArray) -> FloatArray:
    """Per component, the sum of the absolute products inside ``b x c``."""
    return np.stack(
        (
            np.abs(b[..., 1] * c[..., 2]) + np.abs(b[..., 2] * c[..., 1]),
            np.abs(b[..., 2] * c[..., 0]) + np.abs(b[..., 0] * c[..., 2]),
            np.abs(b[..., 0] * c[..., 1]) + np.abs(b[..., 1] * c[..., 0]),
        ),
        axis=-1,
    )


def _resolve(
    value: FloatArray, permanent: FloatArray, exact: object, *args: FloatArray
) -> SignArray:
    """Signs of the flat ``value``, certified by ``permanent`` or recomputed exactly."""
    sign = np.sign(value).astype(np.int8)
    sure = np.abs(value) > DET_REL_ERROR * permanent
    # An exactly zero permanent is an exactly zero value, unless products underflowed.
    zero = permanent == 0
    if np.any(zero):
        underflow_possible = any(np.any((np.abs(x) < 1e-90) & (x != 0)) for x in args)
        if not underflow_possible:
            sign[zero] = 0
            sure |= zero
    unsure = ~sure | ((permanent < TINY) & ~zero)
    if np.any(unsure):
        fn = exact
        assert callable(fn)
        for idx in np.flatnonzero(unsure):
            sign[idx] = fn(*(x[idx] for x in args))
    return sign


def det_sign(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> SignArray:
    """Exact sign of ``det(a, b, c)`` for broadcastable stacks of 3-vectors.

    Parameters
    ----------
    a, b, c : (..., 3) array_like of float64

    Returns
    -------
    int8 array of shape (...)
        -1, 0 or +1, exact for the given floating-point values.
    """
    a_, b_, c_ = np.broadcast_arrays(
        np.asarray(a, dtype=np.float64),
        np.asarray(b, dtype=np.float64),
        np.asarray(c, dtype=np.float64),
    )
    shape = a_.shape[:-1]
    a_, b_, c_ = (x.reshape(-1, 3) for x in (a_, b_, c_))
    value = np.einsum("ni,ni->n", a_, cross3(b_, c_))
    permanent = np.einsum("ni,ni->n", np.abs(a_), abs_cross_terms(b_, c_))
    return _resolve(value, permanent, exact_det_sign, a_, b_, c_).reshape(shape)


def null_signs(groups: FloatArray) -> SignArray:
    """Signs of ``lambda_i = (-1)^i det(others)`` for each group of four wrenches."""
    w = [groups[:, i] for i in range(4)]
    return np.stack(
        (
            det_sign(w[1], w[2], w[3]),
            -det_sign(w[0], w[2], w[3]),
            det_sign(w[0], w[1], w[3]),
            -det_sign(w[0], w[1], w[2]),
        ),
        axis=-1,
    ).astype(np.int8)


def _as_group(wrenches: ArrayLike) -> FloatArray:
    w = np.asarray(wrenches, dtype=np.float64)
    if w.shape != (4, 3) or not np.all(np.isfinite(w)):
        raise InvalidParameterError("expected four finite wrenches, an array of shape (4, 3)")
    return w


def _det_sign_of(a: tuple[float, ...], b: tuple[float, ...], c: tuple[float, ...]) -> int:
    """:func:`det_sign` of one triple, in Python floats (a single group's test costs
    microseconds, not the vectorised path's fixed overhead): the same certificate, the
    same exact fallback, so the same sign."""
    value = (
        a[0] * (b[1] * c[2] - b[2] * c[1])
        + a[1] * (b[2] * c[0] - b[0] * c[2])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
    )
    permanent = (
        abs(a[0]) * (abs(b[1] * c[2]) + abs(b[2] * c[1]))
        + abs(a[1]) * (abs(b[2] * c[0]) + abs(b[0] * c[2]))
        + abs(a[2]) * (abs(b[0] * c[1]) + abs(b[1] * c[0]))
    )
    if permanent >= TINY and abs(value) > DET_REL_ERROR * permanent:
        return 1 if value > 0 else -1
    return exact_det_sign(np.array(a), np.array(b), np.array(c))


def is_force_closure(wrenches: ArrayLike) -> bool:
    """Whether four wrenches positively span R^3, decided exactly.

    Parameters
    ----------
    wrenches : (4, 3) array_like
        ``(f_x, f_y, tau)`` rows, in any consistent units.

    Returns
    -------
    bool
        True when the wrenches have rank 3 and a strictly positive combination of them is
        zero, for the exact values of the floating-point inputs.
    """
    w0, w1, w2, w3 = (tuple(float(v) for v in row) for row in _as_group(wrenches))
    total = (
        _det_sign_of(w1, w2, w3)
        - _det_sign_of(w0, w2, w3)
        + _det_sign_of(w0, w1, w3)
        - _det_sign_of(w0, w1, w2)
    )
    return abs(total) == 4


def group_condition(wrenches: ArrayLike) -> Condition | None:
    """Which of the paper's conditions four wrenches satisfy, if any.

    Returns ``"polygon"`` (torque signs split 3-1 and the lone dual point strictly inside
    the triangle of the others), ``"cross"`` (2-2 and the equal-sign segments cross at a
    point interior to both), or ``None``. Wrenches with zero torque have no dual point
    and satisfy neither.
    """
    w = _as_group(wrenches)
    signs = np.sign(w[:, 2])
    if np.any(signs == 0) or not is_force_closure(w):
        return None
    return condition_of(signs.astype(np.int8))


def condition_of(signs: NDArray[np.int8]) -> Condition:
    """The paper's condition a group in force closure satisfies, from its torque signs.

    A 2-2 split of the four signs is the Cross condition, a 3-1 split the Polygon
    condition (4-0 cannot be in force closure).
    """
    return "cross" if int(np.sum(signs)) == 0 else "polygon"


def polygon_condition(wrenches: ArrayLike) -> bool:
    """Paper 2.2, Polygon condition, on the dual points of four wrenches (strict)."""
    return group_condition(wrenches) == "polygon"


def cross_condition(wrenches: ArrayLike) -> bool:
    """Paper 2.2, Cross condition, on the dual points of four wrenches (strict)."""
    return group_condition(wrenches) == "cross"


# --------------------------------------------------------------------------- measures


def simplex_epsilon(groups: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance from the origin to the nearest face of each tetrahedron of four wrenches.

    For four wrenches in force closure the origin is inside their convex hull (a
    tetrahedron), and this is the Ferrari-Canny ``epsilon``; the caller decides force
    closure (exactly) first, this only measures.

    Parameters
    ----------
    groups : (g, 4, 3) float64 array

    Returns
    -------
    (g,) float64 array
        Dimensionless (wrench units, ``docs/conventions.md``); 0 for a degenerate face.
    """
    g = np.asarray(groups, dtype=np.float64)
    t = g[:, _FACES]  # (g, 4 faces, 3 vertices, 3): all faces at once
    a = t[:, :, 0]
    normal = cross3(t[:, :, 1] - a, t[:, :, 2] - a)
    norm = np.sqrt(np.einsum("gfi,gfi->gf", normal, normal))
    dist = np.abs(np.einsum("gfi,gfi->gf", normal, a))
    with np.errstate(invalid="ignore", divide="ignore"):
        face = np.where(norm > 0, dist / np.where(norm > 0, norm, 1.0), 0.0)
    return np.asarray(face.min(axis=1))


def signed_epsilon(groups: FloatArray) -> FloatArray:
    """Signed distance from the origin to the nearest face of each tetrahedron.

    Positive inside (then equal to :func:`simplex_epsilon`), negative outside, ``-inf``
    for a flat tetrahedron. A float measure used to rank groups; force closure itself
    is decided exactly elsewhere.

    Parameters
    ----------
    groups : (..., 4, 3) float64 array
    """
    g = np.asarray(groups, dtype=np.float64)
    t = g[..., _FACES, :]  # (..., 4 faces, 3 vertices, 3); face f is opposite vertex f
    a = t[..., 0, :]
    normal = cross3(t[..., 1, :] - a, t[..., 2, :] - a)
    side = np.einsum("...i,...i->...", normal, g - a)
    norm = np.sqrt(np.einsum("...i,...i->...", normal, normal))
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = -np.einsum("...i,...i->...", normal, a) * np.sign(side) / norm
    dist = np.where((side != 0) & (norm > 0), dist, -np.inf)
    return np.asarray(dist.min(axis=-1))
