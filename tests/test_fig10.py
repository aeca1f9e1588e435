"""Fig. 10 reproduced: the slip step response of one wheel from rest (s* = 0.8, Kp = Ki = 100).

References: the nonlinear one-wheel model (planar_sim.OneWheelSimulator + SlipPI), the
linear loop of qprover.slip_loop re-derived here as a plain numpy recursion / scipy ODE,
and the exact slip formula of docs/theory.md.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from analysis.fig10 import (
    FIG10_S_REF,
    fig10_study,
    linear_prediction,
    simulate_step,
    start_analysis,
    tail_rate,
)
from qprover.errors import ParameterError
from qprover.slip_loop import PIGains, SampleHold, operating_point
from qprover.terramechanics import ContactModel, get_preset
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
SOIL = get_preset("paper-dry-sand")
GAINS = PIGains.fig10()
HOLD_IMPLICIT = SampleHold.at_rate(1000.0, method="c2d", discretisation="implicit")
HOLD_FORWARD = SampleHold.at_rate(1000.0, method="c2d", discretisation="forward")


@pytest.fixture(scope="module")
def responses():
    return {d: simulate_step(VEH, SOIL, discretisation=d, duration_s=3.0)
            for d in ("implicit", "forward")}


# --- the nonlinear response ------------------------------------------------------------


@pytest.mark.parametrize("disc", ["implicit", "forward"])
def test_response_converges_to_the_desired_slip(responses, disc):
    """Tolerance: |s - 0.8| < 0.05 from 50 ms, < 0.01 from 1.5 s, < 0.003 at 3 s."""
    r = responses[disc]
    e = np.abs(FIG10_S_REF - r.slip)
    assert np.all(e[r.t >= 0.05] < 0.05)
    assert np.all(e[r.t >= 1.5] < 0.01)
    assert e[-1] < 0.003
    # It converges from below, monotonically after the start (no limit cycle).
    tail = r.slip[r.t >= 0.1]
    assert np.all(np.diff(tail) >= -1e-9)
    assert np.all(tail < FIG10_S_REF)


def test_torque_stays_within_the_limit_and_the_wheel_accelerates(responses):
    for r in responses.values():
        assert np.all(np.abs(r.torque) <= VEH.torque_limit + 1e-12)
        assert r.v[-1] > 5.0  # about 2.8 m/s^2 of acceleration at s = 0.8
        assert np.all(np.isfinite(r.slip))


def test_tail_rate_is_the_slow_closed_loop_pole(responses):
    """The tail decays at the PI's slow closed-loop pole, about Ki / (Kp + p/b) (~1 rad/s),
    which does not depend on the speed: nonlinear fit within 8 % of the linear pole."""
    lin = linear_prediction(VEH, SOIL, 0.5, sampling=HOLD_IMPLICIT)
    rate_lin = -lin.slow_pole
    assert 0.9 < rate_lin < 1.1
    for r in responses.values():
        rate = tail_rate(r.t, r.slip, r.s_ref, 0.5, 2.5)
        assert rate == pytest.approx(rate_lin, rel=0.08)


def test_linear_prediction_follows_the_nonlinear_tail(responses):
    """Frozen at v0 = 0.1 m/s the linear loop predicts the tail to 0.005 of slip."""
    lin = linear_prediction(VEH, SOIL, 0.1, sampling=HOLD_IMPLICIT, duration_s=3.0)
    r = responses["implicit"]
    w = r.t >= 0.5
    assert np.max(np.abs(lin.slip[w] - r.slip[w])) < 0.005


# --- t = 0+ ----------------------------------------------------------------------------


def test_start_the_exact_slip_jumps_the_measured_one_is_continuous(responses):
    r = responses["implicit"]
    st = start_analysis(r)
    # At t = 0+ (v = 0, omega > 0 grows faster than v), the exact slip jumps to
    # 1 - a_v / a_rim, far from the 0 at rest (Fig. 3)...
    assert st.exact_slip_after_first_step > 0.8
    assert st.exact_slip_after_first_step == pytest.approx(
        1.0 - r.v[1] / r.rim_speed[1], abs=1e-12)
    assert st.first_step_rim_accel > 5.0 * st.first_step_body_accel
    # ...while the measured slip, regularised below 0.05 m/s, rises over a few samples.
    assert st.slip_after_first_step < 0.5 * st.exact_slip_after_first_step
    assert st.max_jump_measured < 0.4
    assert st.t_leave_floor is not None and st.t_leave_floor < 0.01
    after = r.t >= st.t_leave_floor
    np.testing.assert_allclose(r.slip[after], r.slip_exact[after], atol=1e-12)
    assert st.t_within_5pct is not None and st.t_within_5pct < 0.05


def test_start_forward_pi_rings_under_the_floor(responses):
    """Under the floor ds/domega = R/floor: the forward PI's sampled loop gain
    Kp R^2 T / (J floor) = 1.94 is near 2, so it rings for a few ms, then settles."""
    st = start_analysis(responses["forward"])
    gain = GAINS.kp * VEH.radius**2 * 1e-3 / (VEH.J * 0.05)
    assert 1.8 < gain < 2.0
    assert st.max_jump_measured > 0.8
    assert st.saturated_until is not None and st.saturated_until < 0.01
    assert st.t_within_5pct is not None and st.t_within_5pct < 0.05


def test_start_analysis_rejects_a_response_not_from_rest(responses):
    r = responses["implicit"]
    import dataclasses

    moved = dataclasses.replace(r, v=r.v + 0.1)
    with pytest.raises(ParameterError, match="from rest"):
        start_analysis(moved)


# --- the linear prediction against independent re-derivations --------------------------


def _hand_recursion(v0, hold, n):
    """The affine linear loop written out: exact ZOH plant, SlipPI's update literally."""
    op = operating_point(VEH, SOIL, v0, FIG10_S_REF)
    patch = ContactModel(SOIL, VEH.wheel).patch(VEH.normal_load)
    p, b, T = op.pole, op.gain, hold.period
    a = math.exp(-p * T)
    g = b / p * (1.0 - a)
    kp, kiT = GAINS.kp, GAINS.ki * T
    kg = kp * T * op.ds_domega / op.J
    s, integ = 0.0, 0.0
    out = np.empty(n)
    for k in range(n):
        out[k] = s
        e = FIG10_S_REF - s
        if hold.discretisation == "implicit":
            ft = patch.traction(op.s0) + op.slope * (s - op.s0)  # F_t linearised at s0
            u = (kp * e + kg * op.R * ft + integ) / (1.0 + kg)
        else:
            u = kp * e + integ
        integ += kiT * e
        s = op.s0 + a * (s - op.s0) + g * (u - op.torque)
    return out


@pytest.mark.parametrize("hold", [HOLD_IMPLICIT, HOLD_FORWARD], ids=["implicit", "forward"])
@pytest.mark.parametrize("v0", [0.1, 0.7, 2.5])
def test_linear_prediction_matches_hand_recursion(hold, v0):
    lin = linear_prediction(VEH, SOIL, v0, sampling=hold, duration_s=0.5)
    ref = _hand_recursion(v0, hold, lin.t.size)
    np.testing.assert_allclose(lin.slip, ref, atol=1e-9)


@pytest.mark.parametrize("v0", [0.3, 1.5])
def test_continuous_linear_prediction_matches_scipy_ode(v0):
    op = operating_point(VEH, SOIL, v0, FIG10_S_REF)

    def rhs(_t, x):
        s, integ = x
        e = FIG10_S_REF - s
        u = GAINS.kp * e + integ
        return [-op.pole * (s - op.s0) + op.gain * (u - op.torque), GAINS.ki * e]

    lin = linear_prediction(VEH, SOIL, v0, sampling=None, duration_s=1.0)
    sol = solve_ivp(rhs, (0.0, 1.0), [0.0, 0.0], t_eval=lin.t, method="Radau",
                    rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(lin.slip, sol.y[0], atol=2e-6)


# --- errors and files ------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(discretisation="tustin"), "discretisation"),
        (dict(s_ref=1.0), "s_ref"),
        (dict(duration_s=-1.0), "duration_s"),
        (dict(rate_hz=1000.0, dt=3e-4), "whole number"),
        (dict(gains=(100, 100)), "gains"),
    ],
)
def test_simulate_step_rejects_bad_input(kw, field):
    with pytest.raises(ParameterError, match=field):
        simulate_step(VEH, SOIL, **kw)


def test_study_writes_its_files(tmp_path):
    study = fig10_study(tmp_path, duration_s=0.6, linear_speeds=(0.5,), tail_window=(0.2, 0.5))
    names = sorted(p.name for p in study.files)
    assert names == ["fig10.json", "fig10.png", "fig10_linear.parquet",
                     "fig10_nonlinear.parquet"]
    d = json.loads((tmp_path / "fig10.json").read_text())
    assert [r["discretisation"] for r in d["nonlinear"]] == ["implicit", "forward"]
    assert d["nonlinear"][0]["start"]["exact_slip_after_first_step"] > 0.8
    import pandas as pd

    nl = pd.read_parquet(tmp_path / "fig10_nonlinear.parquet")
    assert len(nl) == 2 * 600
    assert "tail rate" in study.summary()
