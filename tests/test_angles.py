"""The one rule of angle wrapping, (-pi, pi]: its scalar form (inlined in the kernels),
its array form (the metrics) and the compiled form agree bit for bit, and each is the
definition: the angle less a whole number of turns, in (-pi, pi]."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qprover.angles import wrap_angle, wrap_angles
from qprover.compiled import jit
from qprover.control import wrap_angle as control_wrap
from qprover.metrics import wrap_angle as metrics_wrap


@jit
def _compiled(a: float) -> float:
    return wrap_angle(a)


ANGLES = st.floats(-1e4, 1e4, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(a=ANGLES)
def test_every_form_is_the_definition(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    turns = (a - w) / (2.0 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)
    assert _compiled(a) == w
    assert wrap_angles(np.array([a]))[0] == w
    assert control_wrap is wrap_angle
    assert metrics_wrap(a) == w


@pytest.mark.parametrize(("a", "want"), [
    (math.pi, math.pi), (-math.pi, math.pi), (0.0, 0.0), (3 * math.pi, math.pi),
    (-3 * math.pi, math.pi), (2 * math.pi + 0.1, 0.1), (-0.1, -0.1),
])
def test_the_ends_of_the_interval(a: float, want: float) -> None:
    """pi stays pi and -pi becomes pi: the interval is (-pi, pi]."""
    assert wrap_angle(a) == pytest.approx(want, abs=1e-12)
    assert wrap_angle(a) > -math.pi


def test_the_array_form_is_the_scalar_form_element_by_element() -> None:
    rng = np.random.default_rng(4)
    x = np.r_[rng.normal(0.0, 20.0, 2000), [math.pi, -math.pi, -0.0, 7 * math.pi]]
    assert np.array_equal(wrap_angles(x), np.array([wrap_angle(float(v)) for v in x]))
    assert wrap_angles(x.reshape(4, -1)).shape == (4, 501)


@settings(max_examples=200, deadline=None)
@given(a=st.floats(-math.pi, math.pi, allow_nan=False))
def test_an_angle_in_the_interval_is_returned_to_the_bit(a: float) -> None:
    if a == -math.pi:
        a = math.pi
    assert wrap_angle(a) == a
    assert _compiled(a) == a
    assert wrap_angles(np.array([a]))[0] == a
