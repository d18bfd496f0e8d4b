"""The stages' array helpers give numpy's own answers, bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dualgrasp._arrays import median, roll

_VALUES = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _same(a: float, b: float) -> bool:
    return (np.isnan(a) and np.isnan(b)) or (a == b and np.signbit(a) == np.signbit(b))


@settings(max_examples=400, deadline=None)
@given(
    arrays(np.float64, st.integers(1, 60), elements=_VALUES)
    | arrays(np.float32, st.integers(1, 60), elements=st.floats(width=32))
    | arrays(np.float64, st.integers(1, 60), elements=st.sampled_from([-0.0, 0.0, 1.0, -2.0]))
)
def test_median_is_numpys(values: np.ndarray) -> None:
    assert _same(median(values), float(np.median(values)))


def test_median_of_nothing_is_nan() -> None:
    assert np.isnan(median(np.empty(0)))


@settings(max_examples=200, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(0, 30), st.sampled_from([1, 2])))
    | arrays(np.bool_, st.integers(0, 30)),
    st.integers(-70, 70),
)
def test_roll_is_numpys_along_the_outline(x: np.ndarray, shift: int) -> None:
    if x.ndim == 2 and x.shape[1] == 1:
        x = x[:, 0]
    expected = np.roll(x, shift, axis=0)
    out = roll(x, shift)
    assert out.dtype == expected.dtype and out.shape == expected.shape
    assert out.tobytes() == expected.tobytes()
