"""The whole paper pipeline on generated parts: the search equals the Appendix run literally.

Issue 2's acceptance: on a few hundred generated shapes (polygons, ellipses, stars, shapes
with holes, rotated copies, random star-shaped polygons), through the real pipeline with
the paper's parameters, the search tests exactly as many points as the Appendix, returns
its group, and every grasp returned is in force closure by an independent check.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from dualgrasp import (
    GraspParams,
    GraspResult,
    NoObjectError,
    plan_grasp_from_boundary,
    plan_grasp_from_image,
)

from . import shapes
from .reference import appendix_search_vectorized, exact_force_closure

PAPER = GraspParams(profile="paper")


def png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def check(result: GraspResult) -> None:
    cands = result.candidates
    group, condition, tested = appendix_search_vectorized(cands.wrench)
    assert result.search.tested == tested
    assert result.condition == condition
    assert result.found == (group is not None)
    if group is not None:
        assert [c.index for c in result.contacts] == [int(cands.index[g]) for g in group]
        assert exact_force_closure(cands.wrench[list(group)])
        assert result.quality.epsilon > 0
        # Each contact's dual point and sign agree with its normal and the COM.
        for c in result.contacts:
            p = np.subtract(c.point, result.center_of_mass)
            tau = p[0] * c.normal[1] - p[1] * c.normal[0]
            assert c.sign == np.sign(tau)
            assert np.allclose(c.dual, (-c.normal[1] / tau, c.normal[0] / tau), rtol=1e-9)
    else:
        assert result.contacts == () and result.reason


SHAPES = [s for s in shapes.generated_shapes()] + [shapes.square(), shapes.ellipse(1.15)]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.name)
@pytest.mark.parametrize("angle", [0.0, 7.0, 30.0, 45.0, 90.0, 133.0])
@pytest.mark.parametrize("size", [40, 90])
def test_rendered_shapes(shape: shapes.Shape, angle: float, size: int) -> None:
    part = shape.transformed(angle, size, (size * 0.7 + 3.3, size * 0.7 + 5.1))
    img = part.render((int(size * 1.4) + 10, int(size * 1.4) + 12))
    check(plan_grasp_from_image(png(img), PAPER))


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.name)
def test_shapes_as_boundary_points(shape: shapes.Shape) -> None:
    """The boundary pixels of a rendered part, given as points (the paper's text files)."""
    part = shape.transformed(11.0, 70, (60.2, 58.7))
    img = part.render((125, 125))
    pixels = plan_grasp_from_image(png(img), PAPER).boundary.points
    check(plan_grasp_from_boundary(pixels, PAPER))
    check(plan_grasp_from_boundary(pixels[::-1], PAPER))


@settings(
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(3, 14),
    size=st.integers(20, 80),
    angle=st.floats(0, 360),
)
def test_random_star_shaped_polygons(seed: int, n: int, size: int, angle: float) -> None:
    rng = np.random.default_rng(seed)
    outer = shapes.random_star_polygon(rng, n)
    part = shapes.Shape("random", outer).transformed(angle, size / 2, (size * 0.6, size * 0.6))
    img = part.render((int(size * 1.2) + 4, int(size * 1.2) + 4))
    try:
        result = plan_grasp_from_image(png(img), PAPER)
    except NoObjectError:
        # Rendered too thin to have an area (a line): refused, as tests/test_boundary.py
        # checks; nothing to compare here.
        assume(False)
        raise
    check(result)


def test_some_shapes_have_no_grasp() -> None:
    """A thin ring-free blob with few straight pixels: the paper's filter leaves < 4."""
    part = shapes.disc().transformed(0, 12, (10.3, 10.6))
    result = plan_grasp_from_image(png(part.render((22, 22))), PAPER)
    check(result)
    assert not result.found
