"""Stage 1b: object mask or given points -> ordered outer boundary and centre of mass.

See ``docs/conventions.md`` for coordinates and orientation.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._types import Boundary

__all__ = ["boundary_from_mask", "boundary_from_points"]


def boundary_from_mask(
    mask: NDArray[np.bool_], *, center_of_mass: Sequence[float] | None = None
) -> Boundary:
    """Outer boundary of the largest object in ``mask`` (8-connected, object on the right)."""
    raise NotImplementedError


def boundary_from_points(
    points: ArrayLike, *, center_of_mass: Sequence[float] | None = None
) -> Boundary:
    """Validate and normalise a boundary given as ordered ``(x, y)`` points."""
    raise NotImplementedError
