"""Stage 2: tangent regression and inward normals at each boundary point (paper 3.2)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._types import Normals

__all__ = ["fit_normals"]


def fit_normals(points: NDArray[np.float64], neighbors: int = 10) -> Normals:
    """Unit inward normal and fit error ``e_i`` at each point of a closed boundary."""
    raise NotImplementedError
