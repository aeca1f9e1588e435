"""The margins' less travelled branches against hand derivations and python-control:
the closed-loop bandwidth, the sensitivity peak at infinite frequency of a biproper
loop, a discrete loop's phase crossover at the Nyquist frequency, and the gain margin
in dB of a margin row (the mutation run found these untested)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qprover.slip_loop import PIGains, SampleHold, analyze, loop_margins
from qprover.terramechanics import Soil
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()
_DB_HALF_POWER = 20.0 * math.log10(1.0 / math.sqrt(2.0))  # -3.0103 dB


@settings(max_examples=40, deadline=None)
@given(k=st.floats(0.01, 1e4))
def test_the_bandwidth_of_an_integrator_loop_is_its_gain(k: float) -> None:
    """L = k / s: T = k / (s + k), |T(j w)| = 1 / sqrt(2) exactly at w = k."""
    m = loop_margins(control.tf([k], [1.0, 0.0]))
    assert m.bandwidth == pytest.approx(k, rel=1e-9)
    assert m.pm_deg == pytest.approx(90.0, abs=1e-9)  # |L| = 1 at w = k, arg -90 deg
    assert m.wc == pytest.approx(k, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(k=st.floats(0.01, 100.0), a=st.floats(0.01, 100.0))
def test_the_bandwidth_of_a_loop_without_integrator(k: float, a: float) -> None:
    """L = k / (s + a): T = k / (s + a + k), |T(0)| = k / (a + k) < 1, and |T| falls to
    half power of that at w = a + k exactly."""
    m = loop_margins(control.tf([k], [1.0, a]))
    assert m.bandwidth == pytest.approx(a + k, rel=1e-9)


@pytest.mark.parametrize(("v0", "s0", "kp", "ki"), [
    (1.0, 0.2, 300.0, 1000.0), (0.3, -0.3, 100.0, 100.0), (2.5, 0.6, 50.0, 400.0),
])
def test_the_slip_loops_bandwidth_is_python_controls(v0, s0, kp, ki) -> None:
    """The continuous slip loop's bandwidth against ``control.bandwidth`` of the closed
    loop at the same half-power drop."""
    row = analyze(VEH, SAND, v0, s0, PIGains(kp, ki))
    from qprover.slip_loop import loop_transfer, operating_point

    L = loop_transfer(operating_point(VEH, SAND, v0, s0), PIGains(kp, ki))
    ref = control.bandwidth(control.feedback(L, 1), dbdrop=_DB_HALF_POWER)
    assert row.bandwidth == pytest.approx(float(ref), rel=1e-6)


def test_a_biproper_loop_peaks_at_infinite_frequency() -> None:
    """L = -0.5 (s + 1) / (s + 2): 1 + L = 0.5 (s + 3) / (s + 2), stable; |S| rises
    from 1 / 0.75 at w = 0 to 1 / (1 - 0.5) = 2 at w -> inf."""
    m = loop_margins(control.tf([-1.0, -1.0], [2.0, 4.0]))  # leading coefficients -1, 2
    assert m.stable
    assert m.ms == pytest.approx(2.0, rel=1e-12)
    assert m.w_ms == math.inf
    # a biproper loop whose peak is finite keeps it: L = (s + 1) / (s + 2) has
    # |S| = |s + 2| / |2 s + 3|, at most 2 / 3 at w = 0 and 1 / 2 at infinity
    f = loop_margins(control.tf([1.0, 1.0], [1.0, 2.0]))
    assert f.stable and math.isfinite(f.w_ms)
    assert f.ms == pytest.approx(2.0 / 3.0, rel=1e-6)


@pytest.mark.parametrize("k", [0.3, 0.6, 1.2])
def test_a_discrete_phase_crossover_at_the_nyquist_frequency(k: float) -> None:
    """L(z) = k / (z + 0.5), T = 0.01 s: L(-1) = -2 k is real and negative, so the phase
    crosses -180 deg at w = pi / T; the closed-loop pole -0.5 - g k leaves the unit
    circle at g = 0.5 / k, the gain margin (python-control's ``stability_margins``
    reports none here)."""
    m = loop_margins(control.tf([k], [1.0, 0.5], 0.01))
    assert m.gm == pytest.approx(0.5 / k, rel=1e-12)
    assert m.w_gm == pytest.approx(math.pi / 0.01, rel=1e-12)
    assert m.stable is (k < 0.5)


def test_a_margin_rows_gain_margin_in_db() -> None:
    row = analyze(VEH, SAND, 0.5, 0.2, PIGains.table_i(), SampleHold(1e-3))
    assert math.isfinite(row.gm)
    assert row.gm_db == pytest.approx(20.0 * math.log10(row.gm), rel=1e-12)
    assert row.to_dict()["gm_db"] == pytest.approx(row.gm_db, rel=1e-12)
    inf = analyze(VEH, SAND, 1.0, 0.2, PIGains(300.0, 1000.0))  # continuous: no crossover
    assert inf.gm == math.inf and inf.gm_db == math.inf and inf.to_dict()["gm_db"] is None
    assert np.isfinite(inf.pm_deg)


def test_a_frequency_grid_is_checked_at_its_bounds() -> None:
    """Three increasing frequencies > 0 are a grid; two, a zero or a repeat are not; a
    discrete loop's grid may end at pi / T, not beyond."""
    from qprover.errors import ParameterError

    L = control.tf([1.0], [1.0, 1.0, 0.0])
    assert loop_margins(L, omega=np.array([0.1, 1.0, 10.0])).stable
    for bad in ([0.1, 1.0], [0.0, 1.0, 10.0], [0.1, 1.0, 1.0, 10.0]):
        with pytest.raises(ParameterError, match="omega"):
            loop_margins(L, omega=np.array(bad))
    Ld = control.tf([0.3], [1.0, 0.5], 0.01)
    ny = math.pi / 0.01
    assert loop_margins(Ld, omega=np.array([1.0, 10.0, ny])).gm == pytest.approx(0.5 / 0.3)
    with pytest.raises(ParameterError, match="pi / T"):
        loop_margins(Ld, omega=np.array([1.0, 10.0, ny * (1.0 + 1e-9)]))
