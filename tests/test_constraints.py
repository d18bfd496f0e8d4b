"""The hand constraints (``HandConstraints``) against a direct check of each group.

Points on an integer grid make the distances' squares exact integers and the origin fall
exactly on edges, so every boundary of the constraints (a pair exactly ``min_distance``
apart, exactly ``max_span`` apart, the centre of mass on an edge) is met on purpose.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from dualgrasp import HandConstraints

from .reference import com_strictly_inside


def direct(pts: np.ndarray, min_distance: float, com_inside: bool, max_span: float | None) -> bool:
    """Whether the four points meet the constraints, pair by pair (the documented rule)."""
    for a, b in itertools.combinations(range(4), 2):
        d = float(np.hypot(*(pts[a] - pts[b])))
        # The documented slack: a pair within 1e-9 (relative, on the square) of the
        # minimum distance meets it.
        if d * d < min_distance * min_distance * (1.0 - 1e-9) - 1e-12:
            return False
        if max_span is not None and d > max_span:
            return False
    return not com_inside or com_strictly_inside(pts)


GRID = np.array(list(itertools.product(range(-2, 3), repeat=2)), dtype=np.float64)
# 0.8 px: below one px, only coincident contacts are refused on the integer grid.
SETTINGS = [
    (md, com, span)
    for md, com, span in itertools.product([0.0, 0.8, 2.0, 2.5], [False, True], [None, 4.5, 5.0])
]


@pytest.mark.parametrize(("min_distance", "com_inside", "max_span"), SETTINGS)
def test_groups_and_replacements_agree_with_a_direct_check(
    min_distance: float, com_inside: bool, max_span: float | None
) -> None:
    """Every group and every one-contact replacement, accepted exactly when each pair
    meets the distances (ties included) and the centre of mass is strictly inside."""
    rng = np.random.default_rng(22)
    feas = HandConstraints(GRID, min_distance, com_inside, max_span)
    groups = rng.integers(0, len(GRID), size=(400, 4))
    want = np.array([direct(GRID[g], min_distance, com_inside, max_span) for g in groups])
    if feas.active:
        assert not want.all()  # the draw exercises the refusals
    np.testing.assert_array_equal(feas.groups(groups), want)
    for slot in range(4):
        mask = feas.replacements(groups[:8], slot)
        assert mask.shape == (8, len(GRID))
        for s, g in enumerate(groups[:8]):
            swapped = np.repeat(g[None], len(GRID), axis=0)
            swapped[:, slot] = np.arange(len(GRID))
            np.testing.assert_array_equal(mask[s], feas.groups(swapped), err_msg=f"{s} {slot}")


def test_a_pair_at_the_slack_of_the_minimum_distance_meets_it() -> None:
    """2.000000001 px squared, less the 1e-9 slack, is exactly 4: two contacts 2 px apart
    meet it (the slack keeps a pair exactly at the distance, whatever its rounding)."""
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 9.0], [9.0, 9.0]])
    md = 2.000000001
    assert md * md * (1.0 - 1e-9) == 4.0
    group = np.array([[0, 1, 2, 3]])
    assert HandConstraints(pts, md, False).groups(group).tolist() == [True]
    assert HandConstraints(pts, md, False, max_span=20.0).groups(group).tolist() == [True]
    assert HandConstraints(pts, md, False).replacements(group, 3)[0, 3]
    assert HandConstraints(pts, md, False, max_span=20.0).replacements(group, 3)[0, 3]
    # The pair at the slack as the replaced contact and a kept one (the reach's path
    # measures it from |p|^2 + |q|^2 - 2 p . q: 4 exactly here).
    assert HandConstraints(pts, md, False).replacements(group, 1)[0, 1]
    assert HandConstraints(pts, md, False, max_span=20.0).replacements(group, 1)[0, 1]
    # Just past the slack, it is refused.
    assert HandConstraints(pts, 2.00001, False).groups(group).tolist() == [False]


def test_active_says_whether_any_constraint_is_set() -> None:
    pts = GRID[:4]
    assert not HandConstraints(pts, 0.0, False).active
    assert HandConstraints(pts, 1.0, False).active
    assert HandConstraints(pts, 0.0, True).active
    assert HandConstraints(pts, 0.0, False, max_span=10.0).active
    # Without a reach, every pair is within reach, however far.
    far = np.array([[0.0, 0.0], [1e6, 0.0], [0.0, 1e6], [1e6, 1e6]])
    assert HandConstraints(far, 0.0, False).groups(np.array([[0, 1, 2, 3]])).tolist() == [True]
