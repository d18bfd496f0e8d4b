"""Stage 5: quality of a grasp, the Ferrari-Canny epsilon (paper 3.4 b)."""

from __future__ import annotations

from numpy.typing import ArrayLike

__all__ = ["ferrari_canny_epsilon"]


def ferrari_canny_epsilon(wrenches: ArrayLike) -> float:
    """Radius of the largest origin-centred ball inside the hull of four wrenches."""
    raise NotImplementedError
