"""Shifts along a closed outline, whose points follow one another cyclically."""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["roll"]

_T = TypeVar("_T", bound=np.generic)


def roll(x: NDArray[_T], shift: int) -> NDArray[_T]:
    """``np.roll(x, shift, axis=0)``, the same array, from two slices.

    ``np.roll``'s general path costs a few times more on the outlines of a plan (a few
    thousand points, dozens of shifts per plan).
    """
    n = x.shape[0]
    k = shift % n if n else 0
    return np.concatenate((x[n - k :], x[: n - k]))
