"""The slip PI (Section III-E, Fig. 9): torque limits, anti-windup after a long
saturation, the two discretisations against the low-speed instability (docs/stability.md), and
golden values. The plant is an independent single wheel written here (explicit Euler
at 10 us sub-steps between 1 kHz control samples, the ground speed held constant as on
a treadmill)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qprover.control import SlipPI
from qprover.errors import ParameterError
from qprover.terramechanics import SLIP_SPEED_FLOOR, ContactModel, Soil, Wheel, slip_scalar
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()
PATCH = ContactModel(Soil.paper_dry_sand(), Wheel.paper()).patch(V.normal_load)
R, J = V.radius, V.J


def servo(**kw):
    kw.setdefault("torque_limit", V.torque_limit)
    return SlipPI(radius=R, inertia=J, patch=PATCH, **kw)


def treadmill(ctrl, s_ref, v, T, *, locked_until=0.0, omega0=None, substeps=100):
    """Run one wheel (wheel 1 of the servo; the others mirror it) at ground speed v.

    Until ``locked_until`` the wheel is blocked (omega = 0). Returns (t, s, torque)."""
    dt = 1.0 / ctrl.rate_hz
    h = dt / substeps
    om = v / R if omega0 is None else omega0
    ts, ss, gs = [], [], []
    for k in range(round(T / dt)):
        t = k * dt
        g = ctrl.step([s_ref(t)] * 4, [v] * 4, [om] * 4)[0]
        ts.append(t)
        ss.append(ctrl.s[0])
        gs.append(g)
        for _ in range(substeps):
            if t < locked_until:
                om = 0.0
                break
            s = slip_scalar(v, R * om)
            om += h * (g - R * PATCH.traction(s)) / J
    return np.array(ts), np.array(ss), np.array(gs)


class WindupPI:
    """A textbook PI without anti-windup (the output clipped, the integral not)."""

    def __init__(self, kp, ki, lim, rate_hz=1000.0):
        self.kp, self.ki, self.lim, self.rate_hz = kp, ki, lim, rate_hz
        self.i = 0.0
        self.s = [0.0] * 4

    def step(self, s_ref, v, w):
        s = slip_scalar(v[0], R * w[0])
        self.s = [s] * 4
        e = s_ref[0] - s
        self.i += self.ki * e / self.rate_hz
        return [max(-self.lim, min(self.lim, self.kp * e + self.i))] * 4


# ---------------------------------------------------------------------------------------
# Limits and anti-windup
# ---------------------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(
    s_ref=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
    v=st.lists(st.floats(-5.0, 5.0), min_size=4, max_size=4),
    w=st.lists(st.floats(-200.0, 200.0), min_size=4, max_size=4),
    disc=st.sampled_from(["forward", "implicit"]),
    n=st.integers(1, 30),
)
def test_torques_respect_the_limit_and_the_integrators_stay_bounded(s_ref, v, w, disc, n):
    c = servo(discretisation=disc)
    for _ in range(n):
        tq = c.step(s_ref, v, w)
        for i in range(4):
            assert abs(tq[i]) <= V.torque_limit
            assert abs(c.integral[i]) <= V.torque_limit
            assert c.saturated[i] == (abs(tq[i]) == V.torque_limit)
        assert c.s == pytest.approx([slip_scalar(v[i], R * w[i]) for i in range(4)], abs=1e-15)


@pytest.mark.parametrize("disc", ["implicit", "forward"])
def test_no_overshoot_from_windup_after_a_long_saturation(disc):
    """The wheel is blocked for 2 s while the servo asks for s* = 0.3 (torque at its
    limit all the time), then released at 3 m/s. The clamped integrator lets the slip
    settle without the overshoot that a wound-up integrator produces."""
    s_ref = 0.3
    v = 3.0  # fast enough for both discretisations to be stable
    c = servo(discretisation=disc)
    t, s, g = treadmill(c, lambda t: s_ref, v, 3.0, locked_until=2.0)
    locked = t < 2.0
    assert np.all(g[locked][10:] == V.torque_limit)  # saturated the whole time
    assert max(abs(i) for i in c.integral) <= V.torque_limit
    after = s[t >= 2.0]
    assert after.max() < s_ref + 0.05  # no wind-up overshoot
    assert after[-100:] == pytest.approx(s_ref, abs=2e-3)  # and it settles

    naive = WindupPI(300.0, 1000.0, V.torque_limit)
    t2, s2, _ = treadmill(naive, lambda t: s_ref, v, 3.0, locked_until=2.0)
    assert s2[t2 >= 2.0].max() > 0.9  # the same scenario, wound up: the wheel spins up


def reference_pi_step(s_ref, v, w, integral, *, implicit, kp=300.0, ki=1000.0, dt=1e-3,
                      lim=V.torque_limit):
    """The slip PI as docs/control.md states it, written again here: the torques and the
    new integrators. Implicit: Gamma = (K_p e + K_p g R F_t(s) + I) / (1 + K_p g) with
    g = dt |ds/domega| / J. Anti-windup: while saturated, integrate only an error that
    unwinds; the integral is clamped at the torque limit."""
    from qprover import physics

    torques, new = [], []
    for i in range(4):
        s, ds_drw, _ = physics.slip_partials(v[i], R * w[i], SLIP_SPEED_FLOOR)
        e = s_ref[i] - s
        if implicit:
            kg = kp * dt * R * abs(ds_drw) / J
            u = (kp * e + kg * R * PATCH.traction(s) + integral[i]) / (1.0 + kg)
        else:
            u = kp * e + integral[i]
        if u > lim:
            out, grow = lim, e < 0.0
        elif u < -lim:
            out, grow = -lim, e > 0.0
        else:
            out, grow = u, True
        integ = integral[i] + (ki * dt * e if grow else 0.0)
        torques.append(out)
        new.append(min(lim, max(-lim, integ)))
    return torques, new


@settings(max_examples=200, deadline=None)
@given(
    s_ref=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
    v=st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4),
    w=st.lists(st.floats(-60.0, 60.0), min_size=4, max_size=4),
    i0=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
    disc=st.sampled_from(["forward", "implicit"]),
    lim=st.sampled_from([V.torque_limit, 1.0]),
)
def test_the_servo_is_the_documented_pi_with_conditional_integration(s_ref, v, w, i0, disc,
                                                                     lim):
    # Three steps from a random integrator state: saturated and unsaturated wheels,
    # errors that wind up and that unwind, both clamps. A torque limit of 1 N m, below
    # R F_tmax = 2.2 N m, lets the implicit form's traction term saturate the output
    # against the error, where only an unwinding error may be integrated.
    c = servo(discretisation=disc, torque_limit=lim)
    c.integral = [lim * x for x in i0]
    state = c.integral.tolist()
    for _ in range(3):
        tq = c.step(s_ref, v, w)
        ref_tq, state = reference_pi_step(s_ref, v, w, state, implicit=disc == "implicit",
                                          lim=lim)
        assert list(tq) == pytest.approx(ref_tq, rel=1e-12, abs=1e-12)
        assert c.integral.tolist() == pytest.approx(state, rel=1e-12, abs=1e-12)


def test_anti_windup_holds_the_integral_while_saturated_the_way_of_the_error():
    # s* = 0.05 above a rolling wheel (s = 0): K_p e = 15 N m > 5 N m, saturated, and the
    # error pushes further into the limit: the integral does not move. Driven backward
    # (s* = -0.05), the same at the other limit.
    for s_star in (0.05, -0.05):
        c = servo(discretisation="forward")
        for _ in range(20):
            tq = c.step([s_star] * 4, [1.0] * 4, [1.0 / R] * 4)
        assert tq[0] == pytest.approx(V.torque_limit if s_star > 0 else -V.torque_limit)
        assert c.integral.tolist() == [0.0] * 4
    # Saturated against the error: a 1 N m motor, below R F_tmax, on a wheel under the
    # speed floor (v = 0.02 m/s, R omega = 0.04 m/s: s = 0.4, ds/d(R omega) = 1 / floor),
    # asked for s* = 0.39. The implicit form's traction term holds the output at the
    # limit although the error is negative: that error unwinds the integral, so it is
    # integrated (1 - 1000 * 1e-3 * 0.01). The same mirrored at the lower limit.
    for sign in (1.0, -1.0):
        c = servo(discretisation="implicit", torque_limit=1.0)
        c.integral = [sign] * 4
        tq = c.step([0.39 * sign] * 4, [0.02 * sign] * 4, [0.04 * sign / R] * 4)
        assert c.s[0] == pytest.approx(0.4 * sign, rel=1e-12)
        assert tq[0] == sign  # saturated
        assert c.integral.tolist() == pytest.approx([0.99 * sign] * 4, rel=1e-12)
    # A negative integral beyond the limit is clamped at -limit, not +limit.
    c = servo(discretisation="forward", kp=0.0)
    c.integral = [-V.torque_limit] * 4
    c.step([-0.5] * 4, [1.0] * 4, [1.0 / R] * 4)
    assert c.integral.tolist() == [-V.torque_limit] * 4


# ---------------------------------------------------------------------------------------
# Discretisation (docs/theory.md, "Known sensitivities of the closed loop")
# ---------------------------------------------------------------------------------------


def _tail_stats(s, n=300):
    tail = s[-n:]
    return float(np.ptp(tail)), float(np.mean(tail))


def test_forward_pi_limit_cycles_at_low_speed_and_the_implicit_form_does_not():
    v = 0.5  # loop gain R K_p dt / (J v) = 5.8 > 2
    _, s_fwd, _ = treadmill(servo(discretisation="forward"), lambda t: 0.1, v, 1.5)
    _, s_imp, _ = treadmill(servo(discretisation="implicit"), lambda t: 0.1, v, 1.5)
    ptp_fwd, _ = _tail_stats(s_fwd)
    ptp_imp, mean_imp = _tail_stats(s_imp)
    assert ptp_fwd > 0.05  # limit cycle
    assert ptp_imp < 1e-4
    assert mean_imp == pytest.approx(0.1, abs=1e-4)


def test_both_forms_are_stable_at_high_speed():
    v = 4.0  # loop gain 0.73 < 2
    for disc in ("forward", "implicit"):
        _, s, _ = treadmill(servo(discretisation=disc), lambda t: 0.2, v, 1.5)
        ptp, mean = _tail_stats(s)
        assert ptp < 1e-3 and mean == pytest.approx(0.2, abs=1e-3), disc


# ---------------------------------------------------------------------------------------
# Golden values
# ---------------------------------------------------------------------------------------


def test_forward_form_is_the_textbook_pi():
    c = servo(discretisation="forward")
    v, w = 2.0, 2.0 / R * 1.05  # s = 1 - 1/1.05
    s = 1.0 - 1.0 / 1.05
    tq = c.step([0.06] * 4, [v] * 4, [w] * 4)
    e = 0.06 - s
    assert tq[0] == pytest.approx(300.0 * e)
    assert c.integral[0] == pytest.approx(1000.0 * e * 1e-3)
    tq = c.step([0.06] * 4, [v] * 4, [w] * 4)
    assert tq[0] == pytest.approx(300.0 * e + 1000.0 * e * 1e-3)


def test_implicit_form_holds_the_equilibrium_torque():
    """At s = s* with the integrator at R F_t(s*), the output is R F_t(s*): the wheel is
    in balance and stays there."""
    c = servo(discretisation="implicit")
    v = 0.8
    s_star = 0.25
    w = v / (1.0 - s_star) / R
    c.integral = [R * PATCH.traction(s_star)] * 4
    tq = c.step([s_star] * 4, [v] * 4, [w] * 4)
    assert c.s[0] == pytest.approx(s_star, abs=1e-14)
    assert tq[0] == pytest.approx(R * PATCH.traction(s_star), rel=1e-12)


def test_implicit_form_reduces_to_the_forward_form_when_sampling_fast():
    kw = dict(rate_hz=1e7)
    a, b = servo(discretisation="implicit", **kw), servo(discretisation="forward", **kw)
    args = ([0.3] * 4, [1.0] * 4, [11.0] * 4)
    assert a.step(*args)[0] == pytest.approx(b.step(*args)[0], rel=1e-4)


def test_the_defaults_are_the_paper_rover_and_table_i():
    c = SlipPI()
    assert (c.kp, c.ki) == (300.0, 1000.0)  # Table I's slip gains
    assert (c.radius, c.inertia, c.torque_limit) == (V.radius, V.J, V.torque_limit)
    assert SlipPI(kp=0.0, ki=0.0).kp == 0.0  # a zero gain is a servo without that term


def test_reset_and_validation():
    c = servo()
    c.step([0.5] * 4, [1.0] * 4, [5.0] * 4)
    assert any(c.saturated) and c.torque.any() and c.s.any()
    c.reset()
    assert c.integral.tolist() == [0.0] * 4
    assert c.s.tolist() == [0.0] * 4 and c.torque.tolist() == [0.0] * 4
    assert c.saturated == [False] * 4
    with pytest.raises(ParameterError, match=r"SlipPI\.integral"):
        c.integral = [1.0, 2.0]
    with pytest.raises(ParameterError, match="s_ref"):
        c.step([0.5] * 3, [1.0] * 4, [5.0] * 4)
    with pytest.raises(ParameterError, match="discretisation"):
        servo(discretisation="tustin")
    with pytest.raises(ParameterError, match="torque_limit"):
        SlipPI(torque_limit=0.0)
    with pytest.raises(ParameterError, match="kp"):
        SlipPI(kp=-1.0)
