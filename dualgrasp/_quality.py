"""Stage 5: quality of a grasp, the Ferrari-Canny epsilon (paper 3.4 b)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._dual import simplex_epsilon
from ._search import is_force_closure

__all__ = ["ferrari_canny_epsilon"]


def ferrari_canny_epsilon(wrenches: ArrayLike) -> float:
    """Ferrari-Canny ``epsilon`` of four unit-force contacts.

    Parameters
    ----------
    wrenches : (4, 3) array_like
        ``(n_x, n_y, tau / rho)`` rows (``docs/conventions.md``), unit normal forces.

    Returns
    -------
    float
        Radius of the largest ball centred at the origin inside the convex hull of the
        four wrenches: dimensionless, 0 when they are not in force closure.
    """
    w = np.asarray(wrenches, dtype=np.float64)
    if not is_force_closure(w):
        return 0.0
    return float(simplex_epsilon(w[None])[0])
