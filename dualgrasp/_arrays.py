"""Array helpers the stages share: shifts along a closed outline, medians.

Each returns exactly what its numpy counterpart returns, from fewer operations: the
pipeline calls them dozens of times a plan on a few thousand values, where numpy's
general paths cost a few times the arithmetic.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["median", "roll"]

_T = TypeVar("_T", bound=np.generic)


def roll(x: NDArray[_T], shift: int) -> NDArray[_T]:
    """``np.roll(x, shift, axis=0)``: the points of a closed outline shifted along it."""
    n = x.shape[0]
    k = shift % n if n else 0
    return np.concatenate((x[n - k :], x[: n - k]))


def median(values: NDArray[np.floating]) -> float:
    """``float(np.median(values))`` of a 1-D float array: NaN if it holds one or is empty.

    The middle value, or the mean of the two middle values, of one partition: the
    operations of ``np.median``'s own path, without its generality.
    """
    n = values.shape[0]
    if n == 0:
        return float("nan")
    half = n // 2
    kth = [half, n - 1] if n % 2 else [half - 1, half, n - 1]
    part = np.partition(values, kth)  # NaNs sort last: part[-1] tells
    if np.isnan(part[-1]):
        return float("nan")
    # Summed from 0.0, as numpy's reduction (-0.0 comes out 0.0).
    if n % 2:
        return float(0.0 + part[half])
    return float((0.0 + part[half - 1] + part[half]) / 2)
