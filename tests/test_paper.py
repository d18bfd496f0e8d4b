"""The paper's own example (section 4, figure 6): the 50 x 50 pixel square."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dualgrasp import GraspParams, plan_grasp_from_boundary, plan_grasp_from_image

from .reference import appendix_search, exact_force_closure

PAPER = GraspParams(profile="paper")


def square_png(side: int = 50, offset: tuple[int, int] = (17, 23)) -> bytes:
    img = np.zeros((side + 40, side + 46), np.uint8)
    x0, y0 = offset
    img[y0 : y0 + side, x0 : x0 + side] = 255
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def pixel_from_corner(point: tuple[float, float], x0: int, y0: int, side: int) -> int:
    """1-based rank of a boundary pixel along its edge from the nearest corner."""
    x, y = point
    lo_x, hi_x, lo_y, hi_y = x0, x0 + side - 1, y0, y0 + side - 1
    if y in (lo_y, hi_y):
        return int(min(x - lo_x, hi_x - x)) + 1
    assert x in (lo_x, hi_x)
    return int(min(y - lo_y, hi_y - y)) + 1


def test_square_grasp_at_the_sixth_pixel_from_the_corners() -> None:
    result = plan_grasp_from_image(square_png(), PAPER)
    assert result.found
    assert len(result.contacts) == 4
    ranks = [pixel_from_corner(c.point, 17, 23, 50) for c in result.contacts]
    assert ranks == [6, 6, 6, 6]
    # The four fingers touch the four different sides.
    normals = {tuple(np.round(c.normal).astype(int)) for c in result.contacts}
    assert normals == {(1, 0), (-1, 0), (0, 1), (0, -1)}
    # Figure 6: "tested points: 4 positives and 4 negatives".
    assert result.search.tested <= 8
    assert (result.search.tested_positive, result.search.tested_negative) in (
        (4, 4),
        (4, 3),
        (3, 4),
    )
    w = result.candidates.wrench[
        [result.candidates.index.tolist().index(c.index) for c in result.contacts]
    ]
    assert exact_force_closure(w)
    assert result.quality.epsilon > 0


def test_square_counts_equal_the_literal_appendix() -> None:
    result = plan_grasp_from_image(square_png(), PAPER)
    group, condition, tested = appendix_search(result.candidates.wrench)
    assert tested == result.search.tested
    assert condition == result.condition
    assert group is not None
    assert [int(result.candidates.index[g]) for g in group] == [c.index for c in result.contacts]


@pytest.mark.parametrize("offset", [(10, 10), (11, 30), (33, 12)])
def test_square_anywhere_in_the_image(offset: tuple[int, int]) -> None:
    result = plan_grasp_from_image(square_png(offset=offset), PAPER)
    ranks = [pixel_from_corner(c.point, *offset, 50) for c in result.contacts]
    assert ranks == [6, 6, 6, 6]


def test_square_as_a_boundary_of_points() -> None:
    """The same square given as its boundary pixels (the paper's text files)."""
    from_image = plan_grasp_from_image(square_png(), PAPER)
    pts = from_image.boundary.points
    result = plan_grasp_from_boundary(pts[::-1], PAPER)  # the other orientation
    assert result.boundary.orientation_reversed
    assert result.found
    ranks = [pixel_from_corner(c.point, 17, 23, 50) for c in result.contacts]
    assert ranks == [6, 6, 6, 6]
