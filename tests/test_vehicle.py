"""The rover's parameters: Table I, the project's two assumptions, and the derived
quantities (Eq. 21's loads, the wheel numbering, the maps of Eqs. 17-18) by hand.

The paper's wheel mass is 1 kg, at which ``4 m_r`` and ``4 / m_r`` agree, so the
derived masses and inertias are checked on a rover off the paper too.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from qprover.errors import ParameterError
from qprover.physics import lateral_moment
from qprover.terramechanics import Wheel
from qprover.vehicle import GRAVITY, VehicleParams

#: A rover off the paper: every mass and length other than Table I's.
OTHER = dict(m_c=10.0, m_r=2.0, J=0.02, radius=0.15, width=0.08, a=0.5, b=0.2,
             yaw_inertia=3.0, torque_limit=8.0)


def test_the_paper_is_table_one_and_the_two_assumptions() -> None:
    """Table I (m_r 1 kg, m_c 14 kg, J 1.03e-2 kg m^2, R 10 cm, w_w 6 cm, a 35 cm, b 23
    cm), the 5 N m motor limit, and the plate-plus-point-masses yaw inertia worked out by
    hand: (14 / 3 + 4) (0.35^2 + 0.23^2) = 8.6667 * 0.1754 = 1.52013 kg m^2."""
    v = VehicleParams.paper()
    assert (v.m_r, v.m_c, v.J, v.radius, v.width, v.a, v.b) == (
        1.0, 14.0, 1.03e-2, 0.10, 0.06, 0.35, 0.23)
    assert v.torque_limit == 5.0
    assert v.yaw_inertia == pytest.approx(1.520133333, rel=1e-9)
    assert v.wheel == Wheel(radius=0.10, width=0.06)
    assert GRAVITY == 9.81


def test_masses_loads_and_inertia_by_hand_off_the_paper() -> None:
    """m = m_c + 4 m_r = 18 kg; F_n = m g / 4 = 44.145 N (Eq. 21); the plate inertia
    10 (0.25 + 0.04) / 3 + 4 * 2 (0.25 + 0.04) = 0.96667 + 2.32 = 3.28667 kg m^2."""
    v = VehicleParams(**OTHER)
    assert v.total_mass == 18.0
    assert v.normal_load == pytest.approx(44.145, rel=1e-12)
    assert VehicleParams.plate_yaw_inertia(10.0, 2.0, 0.5, 0.2) == pytest.approx(
        3.2866666667, rel=1e-9)
    # paper() recomputes nothing from an override: the fields given replace Table I's
    p = VehicleParams.paper(m_r=2.0)
    assert p.total_mass == 22.0
    assert p.yaw_inertia == VehicleParams.paper().yaw_inertia


def test_the_wheel_numbering_and_the_maps_follow_the_moment_law() -> None:
    """Wheels 1-4 are rear right, front right, front left, rear left, at (-a, -b),
    (a, -b), (a, b), (-a, b); A_t and A_l are what M = sum(x_i F_y,i - y_i F_x,i) and
    F_X = sum F_x,i give for those positions (worked out here from the positions)."""
    v = VehicleParams(**OTHER)
    pos = v.wheel_positions
    np.testing.assert_array_equal(pos, [[-0.5, -0.2], [0.5, -0.2], [0.5, 0.2], [-0.5, 0.2]])
    x, y = pos[:, 0], pos[:, 1]
    np.testing.assert_array_equal(v.A_t, np.vstack([np.ones(4), -y]))
    np.testing.assert_array_equal(v.A_l, np.vstack([np.zeros(4), x]))
    f_l = (1.0, -2.0, 3.0, 0.5)
    assert (v.A_l @ f_l)[1] == pytest.approx(lateral_moment(v.a, *f_l), rel=1e-15)
    for arr in (v.wheel_positions, v.A_t, v.A_l):
        with pytest.raises(ValueError):
            arr[0, 0] = 1.0  # read-only


@given(m_c=st.floats(0.1, 100.0), m_r=st.floats(0.0, 10.0), a=st.floats(0.05, 2.0),
       b=st.floats(0.05, 2.0))
def test_the_plate_inertia_is_the_second_moment_of_its_parts(
        m_c: float, m_r: float, a: float, b: float) -> None:
    """A uniform 2a x 2b plate has m_c (a^2 + b^2) / 3 about its centre (the integral,
    checked here by the midpoint rule on a 40 x 40 grid, exact to 1e-3 relative), and the
    four wheels m_r (a^2 + b^2) each."""
    n = 40
    u = (np.arange(n) + 0.5) / n * 2.0 - 1.0  # cell centres over [-1, 1]
    xx, yy = np.meshgrid(a * u, b * u)
    plate = m_c * float(np.mean(xx * xx + yy * yy))
    wheels = 4.0 * m_r * (a * a + b * b)
    assert VehicleParams.plate_yaw_inertia(m_c, m_r, a, b) == pytest.approx(
        plate + wheels, rel=1e-3)


@pytest.mark.parametrize("field, value, expected", [
    ("m_r", -1.0, ">= 0"), ("m_c", 0.0, "> 0"), ("J", 0.0, "> 0"), ("radius", -0.1, "> 0"),
    ("b", 0.0, "> 0"), ("yaw_inertia", float("nan"), "finite"),
    ("torque_limit", 0.0, "> 0")])
def test_a_bad_field_is_named_with_its_value(field: str, value: float, expected: str) -> None:
    with pytest.raises(ParameterError, match=rf"VehicleParams\.{field} = .*{expected}"):
        VehicleParams(**{**OTHER, field: value})


def test_paper_refuses_an_unknown_override_by_name() -> None:
    with pytest.raises(ParameterError, match=r"no field\(s\) \['colour'\]"):
        VehicleParams.paper(colour=1.0)
    assert VehicleParams(**OTHER).replace(m_r=0.0).m_r == 0.0  # a massless wheel is valid
