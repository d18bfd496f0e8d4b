"""Stage 4: the search of paper section 3.4 and its Appendix, with exact predicates."""

from __future__ import annotations

from numpy.typing import ArrayLike

from ._types import Candidates, SearchOutcome

__all__ = ["cross_condition", "is_force_closure", "polygon_condition", "search_grasp"]


def is_force_closure(wrenches: ArrayLike) -> bool:
    """Whether four wrenches positively span R^3 (exact on the given values)."""
    raise NotImplementedError


def polygon_condition(wrenches: ArrayLike) -> bool:
    """Paper 2.2 Polygon condition on the dual points of four wrenches."""
    raise NotImplementedError


def cross_condition(wrenches: ArrayLike) -> bool:
    """Paper 2.2 Cross condition on the dual points of four wrenches."""
    raise NotImplementedError


def search_grasp(candidates: Candidates, *, margin: float = 0.0) -> SearchOutcome:
    """The Appendix search: first prefix of the ``d`` order holding a force-closure group."""
    raise NotImplementedError
