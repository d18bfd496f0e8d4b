"""GraspParams' documented ranges, at their edges, and the plane frame's unit change.

Each range a parameter documents is tried just inside and just outside both of its ends:
a bound moved by one, a ``<`` turned ``<=``, an ``and`` turned ``or`` in the checks
accept a value the docstring refuses or refuse one it promises (the error a caller sees
is :class:`InvalidParameterError`, naming the parameter).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from dualgrasp import Calibration, GraspParams, InvalidParameterError
from dualgrasp._types import Boundary, PlaneFrame

#: (parameter, values accepted, values refused): the documented range's edges.
RANGES: list[tuple[str, list[Any], list[Any]]] = [
    ("profile", ["robust", "paper"], ["fast"]),
    ("neighbors", [None, 2, 4, 198, 200], [0, 1, 3, 202, True, 4.0]),
    ("max_fit_error", [None, 1e-9, 5.0], [0.0, -1.0, float("nan"), True]),
    ("margin", [0.0, 0.5, 0.999], [1.0, -0.01, float("inf"), True, "0"]),
    ("select", [None, "best", "first"], ["worst", ""]),
    ("min_quality", [None, 0.0, 0.999], [1.0, -0.001, float("nan")]),
    ("contact_tolerance", [None, 0.0, 1e6], [-0.5, 1e6 + 1, "1", True, float("inf")]),
    ("min_contact_distance", [None, 0.0, 3.5], [-0.1, float("nan")]),
    ("com_inside", [False, True], [1, None]),
    ("threshold", [None, 0, 65535], [-1, 65536, True, 1.0]),
    ("invert", [None, False, True], [1, "yes"]),
    ("objects", ["largest", "all"], ["every"]),
    ("truncated", ["refuse", "allow"], ["clip"]),
    ("min_area", [None, 1, 2, 1 << 40], [0, -5, (1 << 40) + 1, True, 2.0]),
    ("max_objects", [1, 1024], [0, 1025, True]),
    ("calibration", [None, Calibration(mm_per_px=0.5)], [0.5]),
    ("finger_width", [None, 0.0, 1e6], [-0.1, 1e6 + 1, float("nan")]),
    ("max_span", [None, 1e-9, 1e6], [0.0, -1.0, 1e6 + 1]),
    ("min_region", [0.0, 1e6], [-0.1, 1e6 + 1, float("nan")]),
    ("contact_regions", [False, True], [1, None]),
    ("alternatives", [0, 1, 8], [-1, 9, True, 1.0]),
]


@pytest.mark.parametrize(("name", "accepted", "refused"), RANGES, ids=[r[0] for r in RANGES])
def test_each_parameter_accepts_its_range_and_refuses_beyond(
    name: str, accepted: list[Any], refused: list[Any]
) -> None:
    for value in accepted:
        params = GraspParams(**{name: value})
        assert getattr(params, name) == value or value is None
    for value in refused:
        with pytest.raises(InvalidParameterError, match=name):
            GraspParams(**{name: value})


def test_keep_out_in_mm_becomes_planning_units() -> None:
    """A keep-out zone in mm is divided by the frame's mm per planning unit (not
    multiplied), like every other length: with 2 mm per unit a 10 mm square is 5 units."""
    boundary = Boundary(np.zeros((3, 2)), np.zeros(2), 0.0)
    frame = PlaneFrame(Calibration(mm_per_px=2.0), 2.0, boundary)
    params = GraspParams(
        keep_out=((10.0, 20.0, 4.0, 6.0), ((0.0, 0.0), (8.0, 0.0), (0.0, 8.0))),
        finger_width=3.0,
        max_span=50.0,
    )
    planned = frame.params_in_plane(params)
    assert planned.keep_out == ((5.0, 10.0, 2.0, 3.0), ((0.0, 0.0), (4.0, 0.0), (0.0, 4.0)))
    assert planned.finger_width == 1.5
    assert planned.max_span == 25.0
