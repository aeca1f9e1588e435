"""The four-wheel plant: signs, steady cruise, rest, coast-down, step-size convergence,
low-speed stability, load transfer, terrain look-up, determinism and bad input."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from planar_sim import (
    OneWheelSimulator,
    Rectangle,
    SanityLimits,
    SimState,
    SimulationError,
    Simulator,
    SoilPatch,
    Terrain,
)
from qprover.errors import ParameterError, QproverError
from qprover.terramechanics import ContactModel, Soil, get_preset, slip_ratio
from qprover.vehicle import GRAVITY, VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()
PATCH = ContactModel(SAND, VEH.wheel).patch(VEH.normal_load)
R = VEH.radius


def rolling(v: float, **kw) -> Simulator:
    """A simulator rolling straight at v [m/s] with free-rolling wheels (R omega = v)."""
    sim = Simulator(VEH, SAND, **kw)
    sim.reset(vx=v, wheel_speeds=(v / R,) * 4)
    return sim


def run(sim: Simulator, torques, seconds: float) -> list[SimState]:
    out = []
    for _ in range(round(seconds / sim.dt)):
        sim.step(torques)
        out.append(sim.state)
    return out


# -- 2. signs -----------------------------------------------------------------------------


@pytest.mark.parametrize("start_speed", [0.0, 1.0])
def test_right_wheels_turn_left_and_left_wheels_turn_right(start_speed: float) -> None:
    """Positive torque on the right wheels (1, 2) alone gives yaw rate > 0, and the
    reverse for the left wheels (3, 4); from rest and rolling at 1 m/s."""
    right = run(rolling(start_speed), (2.0, 2.0, 0.0, 0.0), 1.0)
    left = run(rolling(start_speed), (0.0, 0.0, 2.0, 2.0), 1.0)
    assert right[-1].psi > 0.0 and left[-1].psi < 0.0
    assert np.mean([s.yaw_rate for s in right]) > 0.0
    assert np.mean([s.yaw_rate for s in left]) < 0.0
    # Mirror symmetry: the two runs are reflections of each other.
    assert right[-1].psi == pytest.approx(-left[-1].psi, rel=1e-9)
    assert right[-1].y == pytest.approx(-left[-1].y, rel=1e-9, abs=1e-12)


def test_forward_torque_moves_forward_and_reverse_moves_back() -> None:
    fwd = run(rolling(0.0), (2.0,) * 4, 1.0)[-1]
    back = run(rolling(0.0), (-2.0,) * 4, 1.0)[-1]
    assert fwd.x > 0.1 and fwd.vx > 0.0 and np.all(fwd.slips > 0.0)
    assert back.x == pytest.approx(-fwd.x, rel=1e-9)
    assert np.all(back.slips < 0.0)


@settings(max_examples=40, deadline=None)
@given(
    torques=st.tuples(*[st.floats(-6.0, 6.0)] * 4),
    v0=st.floats(-2.0, 2.0),
    spin=st.floats(-3.0, 3.0),
)
def test_random_commands_stay_finite_and_mirror_exactly(torques, v0: float, spin: float) -> None:
    """Any constant torques from any straight rolling start: 0.2 s stays finite with
    |s| <= 1, and swapping the left and right torques mirrors the run exactly
    (y, psi, yaw rate and lateral quantities change sign, wheels swap sides)."""
    g1, g2, g3, g4 = torques
    om0 = (v0 + spin) / R
    a = Simulator(VEH, SAND)
    b = Simulator(VEH, SAND)
    a.reset(vx=v0, wheel_speeds=(om0,) * 4)
    b.reset(vx=v0, wheel_speeds=(om0,) * 4)
    for _ in range(200):
        a.step((g1, g2, g3, g4))
        b.step((g4, g3, g2, g1))  # wheel 1 <-> 4, 2 <-> 3: the mirror image
    sa, sb = a.state, b.state
    arr = np.array([sa.x, sa.y, sa.psi, sa.vx, sa.vy, *sa.wheel_speeds, *sa.d_l])
    assert np.all(np.isfinite(arr)) and np.all(np.abs(sa.slips) <= 1.0)
    assert sb.x == pytest.approx(sa.x, rel=1e-9, abs=1e-12)
    assert sb.y == pytest.approx(-sa.y, rel=1e-9, abs=1e-12)
    assert sb.psi == pytest.approx(-sa.psi, rel=1e-9, abs=1e-12)
    assert sb.yaw_rate == pytest.approx(-sa.yaw_rate, rel=1e-9, abs=1e-12)
    assert sb.wheel_speeds[::-1] == pytest.approx(sa.wheel_speeds, rel=1e-9, abs=1e-12)
    assert sb.d_l[::-1] == pytest.approx(-sa.d_l, rel=1e-9, abs=1e-12)


# -- 3. steady cruise ---------------------------------------------------------------------


@pytest.mark.parametrize("v", [0.3, 1.0, 1.7])
def test_steady_cruise_at_gamma_equal_R_times_Rr(v: float) -> None:
    """Four torques Gamma = R R_r at the slip where F_t = R_r: DP = 0, the speed holds.

    Tolerance: the speed stays within 1e-9 m/s over 3 s, |DP| < 1e-9 N, the slip
    within 1e-9 of s* = F_t^-1(R_r).
    """
    s_star = PATCH.slip_for_traction(PATCH.R_r)
    omega = v / (R * (1.0 - s_star))  # s = 1 - v / (R omega)
    sim = Simulator(VEH, SAND)
    sim.reset(vx=v, wheel_speeds=(omega,) * 4)
    gamma = R * PATCH.R_r
    states = run(sim, (gamma,) * 4, 3.0)
    end = states[-1]
    assert abs(end.vx - v) < 1e-9
    assert end.x == pytest.approx(3.0 * v, rel=1e-9)
    assert np.max(np.abs(end.wheel_forces[:, 0])) < 1e-9  # DP = F_t - R_r = 0
    assert np.allclose(end.traction, PATCH.R_r, rtol=0, atol=1e-9)
    assert np.allclose(end.slips, s_star, rtol=0, atol=1e-9)
    assert abs(end.vy) < 1e-12 and abs(end.yaw_rate) < 1e-12


# -- 4. rest and coast-down ---------------------------------------------------------------


def test_at_rest_with_zero_torque_stays_exactly_at_rest() -> None:
    sim = Simulator(VEH, SAND)
    states = run(sim, (0.0, 0.0, 0.0, 0.0), 2.0)
    for s in (states[0], states[-1]):
        assert (s.x, s.y, s.psi, s.vx, s.vy, s.yaw_rate) == (0.0,) * 6
        assert np.all(s.wheel_speeds == 0.0) and np.all(s.d_l == 0.0)
        assert np.all(s.wheel_forces == 0.0) and np.all(s.slips == 0.0)


@pytest.mark.parametrize("gamma", [0.3, -0.6])
def test_at_rest_under_a_torque_below_R_Rr_no_creep(gamma: float) -> None:
    """|Gamma| < R R_r cannot overcome the rolling resistance: the body stays exactly
    where it is (the stick law), the wheels settle at the slip where F_t = Gamma / R."""
    assert abs(gamma) < R * PATCH.R_r
    sim = Simulator(VEH, SAND)
    end = run(sim, (gamma,) * 4, 2.0)[-1]
    assert (end.x, end.y, end.vx, end.vy) == (0.0, 0.0, 0.0, 0.0)
    assert np.allclose(end.traction, gamma / R, rtol=1e-9)
    assert np.allclose(end.wheel_forces[:, 0], 0.0, atol=1e-12)  # R_r balances F_t


@pytest.mark.parametrize("v0", [0.05, 0.3, 1.0, 2.0])
def test_coast_down_decelerates_monotonically_to_rest_and_stays(v0: float) -> None:
    """Zero torque from v0: vx never increases, never changes sign, reaches rest."""
    states = run(rolling(v0), (0.0,) * 4, 2.5)
    vx = np.array([s.vx for s in states])
    assert np.all(np.diff(vx) <= 0.0), "the speed increased"
    assert np.all(vx >= 0.0), "the speed changed sign"
    assert vx[-1] < 1e-12
    # The stop time under 4 R_r, the four wheels' spin inertia J / R^2 adding to the
    # mass (they roll without much slip); stopped = below 1 mm/s (the stick law then
    # halves the speed at each step: a tail of about 12 ms down to 1e-6 m/s).
    t_stop = states[int(np.argmax(vx < 1e-3))].t
    decel = 4 * PATCH.R_r / (VEH.total_mass + 4 * VEH.J / R**2)
    assert t_stop == pytest.approx(v0 / decel, rel=0.03, abs=0.003)
    omega = np.array([s.wheel_speeds for s in states])
    assert np.all(np.abs(omega[-1]) < 1e-9)
    assert np.all(omega >= -1e-300)  # at most a denormal of the wrong sign
    # No chatter: the wheels' deceleration never reverses by more than rounding.
    assert np.all(np.diff(omega, axis=0) <= 1e-12)


def test_start_from_rest_at_full_torque_is_finite() -> None:
    """From v = 0, omega = 0 under the torque limit (and beyond: saturated)."""
    states = run(rolling(0.0), (50.0, 5.0, 5.0, 5.0), 1.0)
    arr = np.array([[s.vx, *s.wheel_speeds, *s.slips] for s in states])
    assert np.all(np.isfinite(arr))
    first = states[0]
    assert np.all(first.slips > 0.0) and np.all(first.slips <= 1.0)
    assert states[-1].vx > 0.5
    # Torques beyond the limit are saturated: wheel 1 behaves as the others.
    assert np.allclose(states[-1].wheel_speeds, states[-1].wheel_speeds[1])


# -- integration scheme: step size and low speed ------------------------------------------


def _trajectory(dt: float, torques, v0: float, seconds: float) -> np.ndarray:
    sim = Simulator(VEH, SAND, dt=dt)
    sim.reset(vx=v0, wheel_speeds=(v0 / R,) * 4)
    every = round(1e-2 / dt)  # compare on a common 10 ms grid
    rows = []
    for k in range(round(seconds / dt)):
        sim.step(torques)
        if (k + 1) % every == 0:
            s = sim.state
            rows.append([s.t, s.x, s.y, s.psi, s.vx, s.vy, s.yaw_rate, *(R * s.wheel_speeds)])
    return np.array(rows)


@pytest.mark.parametrize(
    ("torques", "v0"),
    [((1.5, 1.5, 0.5, 0.5), 1.0), ((1.9, 1.9, 1.3, 1.3), 0.0), ((0.0,) * 4, 1.0)],
    ids=["turn", "launch-from-rest", "coast"],
)
def test_halving_dt_changes_the_trajectory_little(torques, v0: float) -> None:
    """dt = 1 ms against 0.5 ms over 3 s: positions within 5 mm, heading within
    2 mrad, body and rim speeds within 5 mm/s (the scheme is first order: halving dt
    halves the error, so this bounds the 1 ms error by about twice these)."""
    a = _trajectory(1e-3, torques, v0, 3.0)
    b = _trajectory(5e-4, torques, v0, 3.0)
    assert np.allclose(a[:, 0], b[:, 0])
    assert np.max(np.hypot(a[:, 1] - b[:, 1], a[:, 2] - b[:, 2])) < 5e-3
    assert np.max(np.abs(a[:, 3] - b[:, 3])) < 2e-3
    assert np.max(np.abs(a[:, 4:6] - b[:, 4:6])) < 5e-3
    assert np.max(np.abs(a[:, 7:] - b[:, 7:])) < 5e-3


@pytest.mark.parametrize("gamma", [0.0, 0.72, 1.5])
def test_stable_and_accurate_at_0p05_m_s(gamma: float) -> None:
    """At v = 0.05 m/s the spin time constant J v / (R^2 dF_t/ds) is about 1 ms, the
    step itself. The linearly implicit spin update stays smooth (no oscillation of
    omega) and agrees with dt = 0.1 ms: rim speed within 2 mm/s, speed within 1 mm/s."""
    coarse = _trajectory(1e-3, (gamma,) * 4, 0.05, 0.5)
    fine = _trajectory(1e-4, (gamma,) * 4, 0.05, 0.5)
    assert np.all(np.isfinite(coarse))
    assert np.max(np.abs(coarse[:, 4] - fine[:, 4])) < 1e-3
    assert np.max(np.abs(coarse[:, 7:] - fine[:, 7:])) < 2e-3
    sim = rolling(0.05)
    om = np.array([s.wheel_speeds[0] for s in run(sim, (gamma,) * 4, 0.2)])
    d = np.diff(om)
    flips = np.count_nonzero(np.sign(d[1:]) * np.sign(d[:-1]) < 0)
    assert flips <= 1, f"omega oscillates: {flips} reversals"


@pytest.mark.parametrize("gamma", [0.72, 1.5])
def test_stable_when_the_step_is_ten_times_the_spin_time_constant(gamma: float) -> None:
    """A stiff soil (K = d_ls = 1 mm): at the slip floor the spin time constant is
    0.086 ms, so h / tau = 12 at dt = 1 ms, where an explicit update would diverge. The
    linearly implicit update stays monotone and agrees with dt = 20 us: body speed
    within 1 mm/s, rim speed within 3 mm/s over 0.2 s."""
    stiff = SAND.replace(K=0.001, d_ls=0.001)
    p = ContactModel(stiff, VEH.wheel).patch(VEH.normal_load)
    tau = VEH.J * 0.05 / (R**2 * p.traction_slope(0.0))
    assert 1e-3 / tau > 10.0
    res = []
    for dt in (1e-3, 2e-5):
        sim = Simulator(VEH, stiff, dt=dt)
        sim.reset(vx=0.05, wheel_speeds=(0.5,) * 4)
        every = round(1e-3 / dt)
        om = []
        for k in range(round(0.2 / dt)):
            sim.step((gamma,) * 4)
            if (k + 1) % every == 0:
                om.append(sim.state.wheel_speeds[0])
        res.append((sim.state.vx, np.array(om)))
    (v_c, om_c), (v_f, om_f) = res
    d = np.diff(om_c)
    assert np.count_nonzero(np.sign(d[1:]) * np.sign(d[:-1]) < 0) == 0
    assert abs(v_c - v_f) < 1e-3
    assert np.max(np.abs(R * (om_c - om_f))) < 3e-3


def test_substeps_match_a_smaller_dt() -> None:
    """substeps = 2 at dt = 1 ms is the same integration as dt = 0.5 ms."""
    a = Simulator(VEH, SAND, dt=1e-3, substeps=2)
    b = Simulator(VEH, SAND, dt=5e-4)
    for s in (a, b):
        s.reset(vx=1.0, wheel_speeds=(10.0,) * 4)
    for _ in range(500):
        a.step((1.5, 1.5, 0.5, 0.5))
        b.step((1.5, 1.5, 0.5, 0.5))
        b.step((1.5, 1.5, 0.5, 0.5))
    sa, sb = a.state, b.state
    assert sa.t == pytest.approx(sb.t)
    assert (sa.x, sa.y, sa.psi) == pytest.approx((sb.x, sb.y, sb.psi), abs=1e-12)


def test_one_wheel_and_four_wheels_integrate_the_same_law() -> None:
    """Straight line: each of the four wheels behaves as the one-wheel model carrying
    M/4 (same spin update, same stick law); to rounding."""
    sim = Simulator(VEH, SAND)
    one = OneWheelSimulator(VEH, SAND)
    for k in range(1500):
        g = 3.0 if k < 700 else 0.0  # launch from rest, then coast to rest
        sim.step((g,) * 4)
        one.step(g)
        if k % 50 == 0:
            s, o = sim.state, one.state
            assert s.vx == pytest.approx(o.v, rel=1e-9, abs=1e-12)
            assert s.x == pytest.approx(o.x, rel=1e-9, abs=1e-12)
            assert s.wheel_speeds[0] == pytest.approx(o.omega, rel=1e-9, abs=1e-12)
            assert s.slips[0] == pytest.approx(o.slip, rel=1e-9, abs=1e-12)
            assert s.wheel_forces[0, 0] == pytest.approx(o.drawbar_pull, rel=1e-9, abs=1e-9)


def test_one_wheel_slip_step_from_rest() -> None:
    """The Fig. 10 set-up: from rest under a torque, the slip is finite at every step,
    starts at 1 (v = 0, omega > 0) after the first milliseconds, then settles."""
    one = OneWheelSimulator(VEH, SAND)
    slips = []
    for _ in range(2000):
        one.step(2.0)
        slips.append(one.state.slip)
    slips_a = np.array(slips)
    assert np.all(np.isfinite(slips_a)) and np.all(np.abs(slips_a) <= 1.0)
    assert one.state.v > 0.5
    # Late in the run, the slip changes slowly (no chatter).
    assert np.max(np.abs(np.diff(slips_a[-500:]))) < 1e-3


# -- the wheel law, against its definition ------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    v=st.floats(-3.0, 3.0),
    rw=st.floats(-5.0, 5.0),
    gamma=st.floats(-5.0, 5.0),
)
def test_one_sub_step_matches_the_documented_update(v: float, rw: float, gamma: float) -> None:
    """One sub-step of the one-wheel model against the update written from the docs
    with ContactPatch's own methods: slip_ratio, F_t, dF_t/ds, linear implicit spin."""
    h, J, m = 1e-3, VEH.J, VEH.total_mass / 4.0
    one = OneWheelSimulator(VEH, SAND, dt=h)
    one.reset(v=v, omega=rw / R)
    s = slip_ratio(v, rw)
    ft = PATCH.traction(s)
    # ds/d(R omega), from the formula's branches (zero where the raw value is clipped;
    # at exactly s = +-1 the one-sided slope inward is kept).
    den = max(abs(rw), abs(v), 0.05)
    if abs((rw - v) / den) > 1.0:
        dsd = 0.0
    elif abs(rw) >= abs(v) and abs(rw) > 0.05:
        dsd = v / (rw * abs(rw))
    else:
        dsd = 1.0 / den
    k = PATCH.traction_slope(s) * dsd * R
    d_om = h * (gamma - R * ft) / (J + h * R * k)
    ft_lin = min(max(ft + k * d_om, -PATCH.F_tmax), PATCH.F_tmax)
    q = ft_lin + 0.5 * m / h * v
    dp = ft_lin - PATCH.R_r if q > PATCH.R_r else (
        ft_lin + PATCH.R_r if q < -PATCH.R_r else -0.5 * m / h * v)
    one.step(gamma)
    st_ = one.state
    assert st_.omega == pytest.approx(rw / R + d_om, rel=1e-12, abs=1e-12)
    assert st_.traction == pytest.approx(ft_lin, rel=1e-10, abs=1e-10)
    assert st_.drawbar_pull == pytest.approx(dp, rel=1e-10, abs=1e-9)
    assert st_.v == pytest.approx(v + h * dp / m, rel=1e-12, abs=1e-12)
    assert st_.x == pytest.approx(h * v, rel=1e-12, abs=1e-15)  # pymunk's order


def test_the_resultant_equals_four_forces_at_the_contact_points() -> None:
    """One sub-step against a separate pymunk body given the same start state and the
    four reported wheel forces through apply_force_at_local_point at the wheel
    positions: the same pose and velocity to rounding."""
    import pymunk

    sim = rolling(1.0)
    run(sim, (2.0, 1.8, 0.4, 0.2), 0.4)  # turning and skidding: all forces non-zero
    before = sim.state
    sim.step((2.0, 1.8, 0.4, 0.2))
    after = sim.state
    space = pymunk.Space()
    body = pymunk.Body(VEH.total_mass, VEH.yaw_inertia)
    space.add(body)
    c, s = math.cos(before.psi), math.sin(before.psi)
    body.position = (before.x, before.y)
    body.angle = before.psi
    body.velocity = (c * before.vx - s * before.vy, s * before.vx + c * before.vy)
    body.angular_velocity = before.yaw_rate
    assert np.all(np.abs(after.wheel_forces) > 1e-3)
    for (xi, yi), (fx, fy) in zip(VEH.wheel_positions, after.wheel_forces, strict=True):
        body.apply_force_at_local_point((float(fx), float(fy)), (float(xi), float(yi)))
    space.step(sim.dt)
    vx, vy = body.velocity
    cn, sn = math.cos(body.angle), math.sin(body.angle)
    assert body.position.x == pytest.approx(after.x, abs=1e-12)
    assert body.position.y == pytest.approx(after.y, abs=1e-12)
    assert body.angle == pytest.approx(after.psi, abs=1e-12)
    assert cn * vx + sn * vy == pytest.approx(after.vx, abs=1e-12)
    assert cn * vy - sn * vx == pytest.approx(after.vy, abs=1e-12)
    assert body.angular_velocity == pytest.approx(after.yaw_rate, abs=1e-12)


def test_state_slips_are_slip_ratio_of_the_state() -> None:
    sim = rolling(1.0)
    run(sim, (2.0, 1.0, 0.5, -0.5), 0.7)
    s = sim.state
    for i, (_x, y) in enumerate(VEH.wheel_positions):
        vx = s.vx - s.yaw_rate * y
        assert s.slips[i] == slip_ratio(vx, R * s.wheel_speeds[i])


def test_state_is_an_immutable_snapshot() -> None:
    sim = rolling(1.0)
    a = sim.state
    assert sim.state is a  # cached until the next step
    sim.step((1.0,) * 4)
    b = sim.state
    assert b is not a and b.t > a.t and a.t == 0.0
    assert a != b and a == a  # equality by value, arrays included
    with pytest.raises(AttributeError):
        a.x = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        a.wheel_speeds[0] = 1.0
    assert a.wheel_forces.shape == (4, 2) and a.sinkage.shape == (4,)
    assert np.allclose(a.sinkage, PATCH.z) and np.allclose(a.normal_loads, VEH.normal_load)


# -- lateral relaxation -------------------------------------------------------------------


@pytest.mark.parametrize("law", ["max", "rim", "ground"])
def test_lateral_relaxation_law_holds_step_by_step(law: str) -> None:
    """In a skidding turn, each step's d_l follows the documented implicit update
    ``d_l' = (d_l + h v_y,i) / (1 + h V_roll / l)`` from the previous state (V_roll
    with the new spin rate), to rounding."""
    L, h = PATCH.l, 1e-3
    sim = Simulator(VEH, SAND, lateral_relaxation=law)
    sim.reset(vx=1.0, wheel_speeds=(10.0,) * 4)
    prev = sim.state
    for k in range(600):
        sim.step((3.0, 3.0, -1.0, -1.0) if k < 300 else (0.5, 0.5, 0.5, 0.5))
        cur = sim.state
        for i, (xi, yi) in enumerate(VEH.wheel_positions):
            vx = prev.vx - prev.yaw_rate * yi
            vy = prev.vy + prev.yaw_rate * xi
            rim = abs(R * cur.wheel_speeds[i])
            v_roll = {"max": max(rim, abs(vx)), "rim": rim,
                      "ground": max(rim, math.hypot(vx, vy))}[law]
            expected = (prev.d_l[i] + h * vy) / (1.0 + h * v_roll / L)
            assert cur.d_l[i] == pytest.approx(expected, rel=1e-9, abs=1e-15)
            # Eq. 6 (corrected) on the new d_l is the applied lateral force.
            assert cur.wheel_forces[i, 1] == PATCH.lateral_force(cur.d_l[i])
        prev = cur
    assert abs(sim.state.psi) > 0.1  # it did turn and skid


def test_lateral_cap_bounds_the_patch_displacement() -> None:
    """|d_l| <= lateral_cap * d_ls at every step (here a cap of 1 d_ls, which a 0.5 m/s
    sideways slide without rolling reaches), and no cap with lateral_cap = inf."""
    d_ls = PATCH.d_ls
    capped = Simulator(VEH, SAND, lateral_cap=1.0)
    free = Simulator(VEH, SAND, lateral_cap=math.inf)
    for sim in (capped, free):
        sim.reset(vy=0.5)  # sliding sideways, wheels not rolling
    peak = {"capped": 0.0, "free": 0.0}
    for _ in range(300):
        capped.step((0.0,) * 4)
        free.step((0.0,) * 4)
        peak["capped"] = max(peak["capped"], float(np.max(np.abs(capped.state.d_l))))
        peak["free"] = max(peak["free"], float(np.max(np.abs(free.state.d_l))))
    assert peak["capped"] == pytest.approx(d_ls, rel=1e-12)
    assert peak["free"] > 2.0 * d_ls


def test_sideways_slide_without_rolling_springs_back_under_max_law() -> None:
    """Documented property of the relaxation law: with no rolling (V_roll = 0 under
    "max"), d_l does not relax, so Eq. 6 acts as a lossless spring: a body sliding
    sideways at 0.1 m/s stops within a few mm and springs back at the same speed. The
    "ground" law relaxes d_l with the sliding speed too and loses energy."""
    peaks = {}
    for law in ("max", "ground"):
        sim = Simulator(VEH, SAND, lateral_relaxation=law)
        sim.reset(vy=0.1)
        vy = np.array([s.vy for s in run(sim, (0.0,) * 4, 2.0)])
        peaks[law] = -vy.min()
        assert np.max(np.abs([sim.state.y])) < 0.01
    assert peaks["max"] == pytest.approx(0.1, rel=1e-3)
    assert peaks["ground"] < 0.095


def test_rim_relaxation_law_differs_for_a_skidding_wheel() -> None:
    """With locked wheels (omega = 0) moving forward and sideways, the "max" law
    relaxes d_l with |v_x| and the "rim" law does not relax it at all."""
    res = {}
    for law in ("max", "rim"):
        sim = Simulator(VEH, SAND, lateral_relaxation=law)
        sim.reset(vx=1.0, vy=0.05)
        sim.step((0.0,) * 4)
        res[law] = (sim.state.d_l[0], R * sim.state.wheel_speeds[0])
    h, L = 1e-3, PATCH.l
    rim_speed = res["rim"][1]  # the skidding wheel spun up a little within the step
    assert 0.0 < rim_speed < 0.1
    assert res["rim"][0] == pytest.approx(h * 0.05 / (1.0 + h * rim_speed / L), rel=1e-12)
    assert res["max"][0] == pytest.approx(h * 0.05 / (1.0 + h * 1.0 / L), rel=1e-12)
    assert res["max"][0] < res["rim"][0]


# -- load transfer ------------------------------------------------------------------------


def test_load_transfer_off_by_default_and_on_when_asked() -> None:
    plain = rolling(0.5)
    run(plain, (4.0,) * 4, 0.2)
    assert np.all(plain.state.normal_loads == VEH.normal_load)
    sim = rolling(0.5, load_transfer=True, cg_height=0.2)
    run(sim, (4.0,) * 4, 0.2)
    n = sim.state.normal_loads
    # Accelerating forward: the rear wheels (1, 4) carry more than the front (2, 3).
    assert n[0] > n[1] and n[3] > n[2]
    assert n.sum() == pytest.approx(VEH.total_mass * GRAVITY, abs=0.03)
    ax = sim.state.wheel_forces[:, 0].sum() / VEH.total_mass
    expected = VEH.total_mass * 0.2 * ax / (4 * VEH.a)  # per wheel, front to rear
    assert n[0] - VEH.normal_load == pytest.approx(expected, rel=0.05)
    assert sim.state.sinkage[0] > sim.state.sinkage[1]


def test_load_transfer_in_a_left_turn_loads_the_right_wheels() -> None:
    sim = rolling(1.0, load_transfer=True)
    run(sim, (2.0, 2.0, 0.6, 0.6), 1.5)
    n = sim.state.normal_loads
    assert sim.state.yaw_rate > 0.0
    assert n[0] + n[1] > n[2] + n[3]


def test_load_transfer_is_the_documented_law_to_its_quantum() -> None:
    """docs/simulator.md: F_n,i = F_n0 - M h (x_i a_x / (4 a^2) + y_i a_y / (4 b^2)),
    from the body acceleration of the last sub-step (the wheel forces' resultant over
    M, read one sub-step later here: within 2 quanta), rounded to LOAD_QUANTUM =
    0.01 N: in an accelerating left turn, both axes (each moves a load by about 5 N)."""
    from planar_sim.simulator import LOAD_QUANTUM

    assert LOAD_QUANTUM == 0.01
    h = 0.2
    sim = rolling(1.0, load_transfer=True, cg_height=h)
    run(sim, (2.0, 2.0, 0.6, 0.6), 1.5)
    s = sim.state
    M = VEH.total_mass
    ax, ay = s.wheel_forces.sum(axis=0) / M
    assert ax > 0.5 and ay > 0.5  # both transfers are large
    xy = np.array(VEH.wheel_positions)
    expected = VEH.normal_load - M * h * (xy[:, 0] * ax / (4 * VEH.a**2)
                                          + xy[:, 1] * ay / (4 * VEH.b**2))
    assert np.all(np.abs(s.normal_loads - expected) <= 2 * LOAD_QUANTUM)
    steps = s.normal_loads / LOAD_QUANTUM
    np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-6)


def test_a_reset_starts_from_the_static_loads_and_the_given_body_velocity() -> None:
    """After a reset (even from a run that moved the loads) the first sub-step carries
    the static loads (no acceleration remembered), and a reset with a heading and a
    lateral velocity puts the body-frame velocity back as given."""
    from planar_sim.simulator import LOAD_QUANTUM

    sim = rolling(1.0, load_transfer=True, cg_height=0.2)
    run(sim, (2.0, 2.0, 0.6, 0.6), 0.5)
    assert np.ptp(sim.state.normal_loads) > 1.0
    sim.reset(psi=0.7, vx=1.0, vy=0.3, yaw_rate=0.2, wheel_speeds=(10.0,) * 4)
    s = sim.state
    assert (s.psi, s.vx, s.vy, s.yaw_rate) == pytest.approx((0.7, 1.0, 0.3, 0.2),
                                                            rel=1e-12, abs=1e-12)
    sim.step((0.0,) * 4)
    static = round(VEH.normal_load / LOAD_QUANTUM) * LOAD_QUANTUM
    np.testing.assert_allclose(sim.state.normal_loads, static, rtol=0, atol=1e-9)


@pytest.mark.parametrize(("scale", "model", "carries_four"), [
    (0.2, "bekker-janosi", False),  # carries F_n0, sinks beyond its radius at 4 F_n0
    (0.27, "wong-reece", False),  # Bekker carries 4 F_n0, Wong-Reece does not
    (0.4, "wong-reece", True),  # both carry 4 F_n0 (Wong-Reece not 6 F_n0)
])
def test_load_transfer_asks_every_soil_to_carry_the_whole_rover(
        scale: float, model: str, carries_four: bool) -> None:
    """Under load transfer a wheel may carry up to 4 F_n0 (the whole rover): the plant
    refuses at construction a soil that cannot, naming the load, and accepts it without
    load transfer."""
    soft = SAND.replace(k_phi=SAND.k_phi * scale, k_c=SAND.k_c * scale)
    Simulator(VEH, soft, wheel_model=model)
    if carries_four:
        Simulator(VEH, soft, wheel_model=model, load_transfer=True)
    else:
        with pytest.raises(ParameterError, match=r"176\.58 N"):
            Simulator(VEH, soft, wheel_model=model, load_transfer=True)


@pytest.mark.parametrize("psi", [math.pi / 2, -2.5])
def test_wheels_find_their_soil_at_any_heading(psi: float) -> None:
    """The soil under each wheel comes from its world position, X + R(psi) (x_i, y_i):
    with the rover turned, a patch that covers only the world points of wheels 2 and 3
    (front) sinks those two alone."""
    other = get_preset("lete-sand")
    z_other = ContactModel(other, VEH.wheel).patch(VEH.normal_load).z
    c, s = math.cos(psi), math.sin(psi)
    pts = [(c * x - s * y, s * x + c * y) for x, y in VEH.wheel_positions]
    shapes = [Rectangle(px - 0.05, py - 0.05, px + 0.05, py + 0.05) for px, py in pts[1:3]]
    terrain = Terrain(SAND, [SoilPatch(shape, other) for shape in shapes])
    sim = Simulator(VEH, terrain)
    sim.reset(psi=psi)
    sim.step((0.0,) * 4)
    z = sim.state.sinkage
    assert (z[1], z[2]) == (z_other, z_other) and (z[0], z[3]) == (PATCH.z, PATCH.z)


def test_a_relaxation_length_need_only_be_positive() -> None:
    assert Simulator(VEH, SAND, relaxation_length=0.05).relaxation_length == 0.05
    with pytest.raises(ParameterError, match="relaxation_length"):
        Simulator(VEH, SAND, relaxation_length=0.0)


def test_a_stuck_rover_loses_the_documented_share_of_its_velocity_per_sub_step() -> None:
    """docs/simulator.md: the stick mass m_s = 1/2 min(M/4, I_z/(4 b^2)) per wheel, so
    that a stuck rover's surge speed shrinks by the factor 1 - 4 m_s / M per sub-step
    (exactly: the wheels turn with the ground, no traction) and its yaw rate by about
    1 - 4 m_s b^2 / I_z."""
    M, Iz, b = VEH.total_mass, VEH.yaw_inertia, VEH.b
    m_s = 0.5 * min(M / 4, Iz / (4 * b * b))
    sim = Simulator(VEH, SAND)
    v = 1e-3  # [m/s], far below the stick threshold
    sim.reset(vx=v, wheel_speeds=(v / R,) * 4)
    sim.step((0.0,) * 4)
    assert sim.state.vx / v == pytest.approx(1 - 4 * m_s / M, rel=1e-9)
    sim.reset(yaw_rate=v / b, wheel_speeds=(-v / R, -v / R, v / R, v / R))
    sim.step((0.0,) * 4)
    assert sim.state.yaw_rate / (v / b) == pytest.approx(1 - 4 * m_s * b * b / Iz, abs=2e-3)


def test_a_reset_clears_the_wheel_forces_and_the_plant_tolerance_is_documented() -> None:
    """After a run and a reset the state carries no force from the run (the wheels'
    traction, drawbar pull and lateral force are zero until the first sub-step); the
    Wong-Reece plant's sinkage tolerance is docs/wong-reece.md's 1e-8."""
    from planar_sim.wheel_set import WONG_REECE_TOL

    assert WONG_REECE_TOL == 1e-8
    sim = rolling(1.0)
    run(sim, (2.0, 2.0, 0.6, 0.6), 0.2)
    assert np.all(np.abs(sim.state.wheel_forces) > 0.0)
    sim.reset(vx=1.0, wheel_speeds=(10.0,) * 4)
    s = sim.state
    assert np.all(s.wheel_forces == 0.0) and np.all(s.traction == 0.0)
    assert np.all(s.d_l == 0.0)


def test_the_simulator_has_the_documented_defaults() -> None:
    """docs/simulator.md: G at 0.10 m above the ground (load transfer only), the lateral
    patch's plastic cap at 5 d_ls, load transfer off, one sub-step."""
    sim = Simulator(VEH, SAND)
    assert (sim.cg_height, sim.lateral_cap, sim.load_transfer, sim.substeps) == (
        0.10, 5.0, False, 1)


# -- terrain ------------------------------------------------------------------------------


def test_wheels_take_the_soil_of_the_patch_under_them() -> None:
    """Driving from the sand onto a patch of another soil: the front wheels (2, 3) see
    it first (their sinkage changes), then the rear wheels (1, 4)."""
    other = get_preset("lete-sand")
    z_other = ContactModel(other, VEH.wheel).patch(VEH.normal_load).z
    terrain = Terrain(SAND, [SoilPatch(Rectangle(1.0, -5.0, 50.0, 5.0), other)])
    sim = Simulator(VEH, terrain)
    sim.reset(x=0.0, vx=1.0, wheel_speeds=(10.0,) * 4)
    seen_front_only = False
    for _ in range(1500):
        sim.step((1.0,) * 4)
        s = sim.state
        front_x = s.x + VEH.a
        rear_x = s.x - VEH.a
        if front_x > 1.0 + 0.01 and rear_x < 1.0 - 0.01:
            assert s.sinkage[1] == z_other and s.sinkage[2] == z_other
            assert s.sinkage[0] == PATCH.z and s.sinkage[3] == PATCH.z
            seen_front_only = True
    assert seen_front_only
    assert np.all(sim.state.sinkage == z_other)


def test_a_uniform_terrain_equals_the_bare_soil() -> None:
    a = rolling(1.0)
    b = Simulator(VEH, Terrain(SAND))
    b.reset(vx=1.0, wheel_speeds=(10.0,) * 4)
    for _ in range(300):
        a.step((2.0, 1.0, 1.0, 2.0))
        b.step((2.0, 1.0, 1.0, 2.0))
    assert a.state.x == b.state.x and a.state.psi == b.state.psi


# -- 5. determinism -----------------------------------------------------------------------


def test_two_runs_are_bit_identical() -> None:
    rng = np.random.default_rng(7)
    torques = rng.uniform(-5.0, 5.0, (800, 4))
    terrain = Terrain(SAND, [SoilPatch(Rectangle(0.2, -1.0, 1.0, 1.0), get_preset("lete-sand"))])
    runs = []
    for _ in range(2):
        sim = Simulator(VEH, terrain, load_transfer=True)
        sim.reset(vx=0.5, wheel_speeds=(5.0,) * 4)
        rows = []
        for tq in torques:
            sim.step(tq)
            s = sim.state
            rows.append([s.x, s.y, s.psi, s.vx, s.vy, s.yaw_rate, *s.wheel_speeds, *s.d_l,
                         *s.wheel_forces.ravel(), *s.normal_loads])
        runs.append(np.array(rows))
    assert runs[0].tobytes() == runs[1].tobytes()


def test_reset_replays_the_same_run() -> None:
    sim = rolling(1.0)
    first = [s.x for s in run(sim, (2.0, 2.0, 1.0, 1.0), 0.5)]
    sim.reset(vx=1.0, wheel_speeds=(10.0,) * 4)
    second = [s.x for s in run(sim, (2.0, 2.0, 1.0, 1.0), 0.5)]
    assert first == second


# -- 6. bad input and divergence ----------------------------------------------------------


@pytest.mark.parametrize(
    "torques",
    [
        (1.0, 1.0, 1.0),
        (1.0, 1.0, 1.0, 1.0, 1.0),
        np.ones(3),
        np.ones((4, 1)),
        np.ones((2, 2)),
        (1.0, float("nan"), 1.0, 1.0),
        (1.0, 1.0, float("inf"), 1.0),
        np.array([1.0, 1.0, 1.0, -np.inf]),
        ("a", 1.0, 1.0, 1.0),
        ("1.0", 1.0, 1.0, 1.0),
        [True, 1.0, 1.0, 1.0],
        (np.ones(2), 1.0, 1.0, 1.0),
        (np.ones(1), 1.0, 1.0, 1.0),
        (1.0, 1.0, 1.0, 1j),
        None,
        3.0,
    ],
)
def test_bad_torques_raise_value_error(torques) -> None:
    sim = Simulator(VEH, SAND)
    with pytest.raises(ValueError, match="torques"):
        sim.step(torques)
    assert sim.state.t == 0.0  # nothing advanced


def test_good_torque_types_are_accepted() -> None:
    sim = Simulator(VEH, SAND)
    for tq in ((1, 1, 1, 1), [1.0, 1.0, 1.0, 1.0], np.ones(4), np.ones(4, dtype=np.float32),
               (np.float64(1.0),) * 4, [np.array(1.0)] * 4, np.arange(4)):
        sim.step(tq)
    assert sim.state.t == pytest.approx(7e-3)


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf")])
def test_non_positive_or_non_finite_dt_raises(dt: float) -> None:
    with pytest.raises(ValueError, match="dt"):
        Simulator(VEH, SAND, dt=dt)


@pytest.mark.parametrize(
    "kw",
    [
        dict(substep=2),
        dict(substeps=0),
        dict(substeps=1.5),
        dict(cg_height=-0.1),
        dict(load_transfer=1),
        dict(lateral_relaxation="min"),
        dict(relaxation_length=0.0),
        dict(lateral_cap=0.0),
        dict(slip_floor=0.0),
        dict(seed="x"),
        dict(sensors="ideal"),
        dict(limits=(1, 2, 3)),
        dict(body_access="direct"),
        dict(body_access=None),
    ],
)
def test_bad_options_raise_value_error_naming_them(kw) -> None:
    name = next(iter(kw))
    with pytest.raises(ValueError, match=name):
        Simulator(VEH, SAND, **kw)


def test_body_access_error_names_the_field_the_value_and_the_choices() -> None:
    with pytest.raises(
        ParameterError, match=r"Simulator\.body_access = 'mem' \(did you mean 'memory'\?\): "
        r"expected 'memory' .*'functions' .*or 'api'"
    ):
        Simulator(VEH, SAND, body_access="mem")  # type: ignore[arg-type]
    for access in ("memory", "functions", "api"):
        assert Simulator(VEH, SAND, body_access=access).body_access == access


def test_bad_vehicle_and_terrain_raise() -> None:
    with pytest.raises(ParameterError, match="vehicle"):
        Simulator("paper", SAND)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="terrain"):
        Simulator(VEH, "sand")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kw",
    [dict(vx=float("nan")), dict(wheel_speeds=(1.0, 2.0)), dict(d_l=(0, 0, 0, np.inf)),
     dict(speed=1.0), dict(psi="north"), dict(wheel_speeds="abcd"),
     dict(wheel_speeds=(1.0, 2.0, 3.0, None))],
)
def test_bad_reset_raises(kw) -> None:
    sim = Simulator(VEH, SAND)
    with pytest.raises(ValueError, match=next(iter(kw))):
        sim.reset(**kw)


def _reported(err: BaseException, pattern: str) -> float:
    """The number that ``pattern`` (a regex, ``{}`` where the number stands) finds in
    the message of ``err``."""
    found = re.search(pattern.replace("{}", r"([-0-9.e+]+)"), str(err))
    assert found is not None, str(err)
    return float(found[1])


def test_divergence_raises_with_the_last_good_state() -> None:
    """A wheel spinning up without bound (the torque limit on a low rim-speed bound)
    raises SimulationError before the bound is crossed; the plant keeps the last good
    state, the same the error carries."""
    sim = Simulator(VEH, SAND, limits=SanityLimits(rim_speed=3.0))
    with pytest.raises(SimulationError, match="rim speed") as info:
        for _ in range(5000):
            sim.step((5.0, 0.0, 0.0, 0.0))
    err = info.value
    assert isinstance(err, QproverError)
    rim = _reported(err, r"wheel 1 rim speed \|R omega\| = {} m/s")
    assert 3.0 < rim < 3.1  # the sub-step ahead that would cross the bound
    last = err.last_state
    assert isinstance(last, SimState)
    assert R * abs(last.wheel_speeds[0]) < 3.0
    assert np.all(np.isfinite(last.wheel_speeds))
    assert sim.state == last
    # It raises again rather than stepping past the bound.
    with pytest.raises(SimulationError):
        sim.step((5.0, 0.0, 0.0, 0.0))
    # And stays usable: a gentler command steps on from there.
    sim.step((0.0, 0.0, 0.0, 0.0))
    assert sim.state.t > last.t


@pytest.mark.parametrize("access", ["memory", "functions", "api"])
def test_body_speed_bound_raises(access: str) -> None:
    """The check looks one sub-step ahead on every body path (the memory path's fused
    kernel and the others' ``plant_substep``): the last good state is inside the bound."""
    sim = Simulator(VEH, SAND, limits=SanityLimits(body_speed=0.5), body_access=access)
    sim.reset(vx=0.45, wheel_speeds=(4.5,) * 4)
    with pytest.raises(SimulationError, match="body speed") as info:
        for _ in range(3000):
            sim.step((5.0,) * 4)
    assert info.value.last_state.speed < 0.5
    assert sim.body_access_used == access
    ahead = _reported(info.value, "body speed {} m/s")
    assert 0.5 < ahead < 0.51


@pytest.mark.parametrize("access", ["memory", "functions", "api"])
def test_yaw_rate_bound_raises_one_sub_step_ahead(access: str) -> None:
    sim = Simulator(VEH, SAND, limits=SanityLimits(yaw_rate=0.3), body_access=access)
    sim.reset(vx=0.2, yaw_rate=0.25, wheel_speeds=(-3.0, -3.0, 6.0, 6.0))
    with pytest.raises(SimulationError, match="yaw rate") as info:
        for _ in range(3000):
            sim.step((-5.0, -5.0, 5.0, 5.0))
    assert abs(info.value.last_state.yaw_rate) < 0.3
    ahead = _reported(info.value, "yaw rate {} rad/s")
    assert 0.3 < abs(ahead) < 0.31



@settings(max_examples=60, deadline=None)
@example(u=0.3, w=0.05, r=0.2, psi=0.4, gam=(-5.0, -5.0, 5.0, 5.0), spin=1.1, margin=1e-6,
         inside=False, bound="yaw", wheel_out=False)  # a skid turn's moment, just outside
@example(u=0.3, w=0.05, r=0.2, psi=0.4, gam=(-5.0, -5.0, 5.0, 5.0), spin=1.1, margin=1e-6,
         inside=True, bound="yaw", wheel_out=False)
@example(u=0.5, w=0.2, r=0.1, psi=-1.0, gam=(5.0, 5.0, 5.0, 5.0), spin=1.2, margin=1e-6,
         inside=False, bound="speed", wheel_out=False)  # full drive, just outside
@given(u=st.floats(-1.5, 1.5), w=st.floats(-0.4, 0.4), r=st.floats(-1.5, 1.5),
       psi=st.floats(-3.1, 3.1), gam=st.tuples(*[st.floats(-5.0, 5.0)] * 4),
       spin=st.floats(0.8, 1.3), margin=st.floats(1e-9, 0.05),
       inside=st.booleans(), bound=st.sampled_from(["speed", "yaw"]),
       wheel_out=st.booleans())
def test_plant_substep_checks_the_state_one_sub_step_ahead(
        u, w, r, psi, gam, spin, margin, inside, bound, wheel_out) -> None:
    """``plant_substep`` is ``advance_wheels``, then the body accelerations F/M and the
    check of the state one sub-step ahead, (u, w, r) + h (F_x/M, F_y/M, M_z/I_z), against
    the speed and yaw-rate bounds, then the force turned to the world frame: all written
    out here, with the bound set just above or just below that next state."""
    from planar_sim.layout import BodyPrm, WheelPrm
    from planar_sim.wheel_kernel import advance_wheels, plant_substep

    sim = Simulator(VEH, SAND)
    sim.reset(vx=u, vy=w, yaw_rate=r, wheel_speeds=(spin * u / R,) * 4)
    ws = sim._wheels
    if wheel_out:  # every rim speed past its bound: the wheel's code wins
        ws.prm[WheelPrm.RIM_LIMIT] = -1.0
    FX, FY, MZ, bad_wheel = advance_wheels(ws.consts, ws.geo, ws.prm, u, w, r, gam, ws.st,
                                           ws.st_n.copy())
    body = sim._body_prm.copy()
    h, M, Iz = body[BodyPrm.H], body[BodyPrm.M], body[BodyPrm.I_Z]
    ax, ay = FX / M, FY / M  # in the kernel's order of operations: exact comparisons
    un, wn, rn = u + h * ax, w + h * ay, r + h * MZ / Iz
    edge = margin if inside else -margin  # relative, or absolute near zero
    if bound == "speed":
        v2n = un * un + wn * wn
        body[BodyPrm.V2_MAX] = v2n + edge * max(v2n, 1e-2)
        expected = 4 if not inside else -1
    else:
        body[BodyPrm.R_MAX] = abs(rn) + edge * max(abs(rn), 1e-2)
        expected = 5 if not inside else -1
    if bad_wheel >= 0:
        expected = bad_wheel
    c, sn = math.cos(psi), math.sin(psi)
    fxw, fyw, mz, ax_k, ay_k, bad = plant_substep(ws.consts, ws.geo, ws.prm, body, u, w, r,
                                                  c, sn, gam, ws.st, ws.st_n)
    assert bad == expected
    assert (ax_k, ay_k, mz) == pytest.approx((ax, ay, MZ), rel=1e-14, abs=1e-12)
    assert (fxw, fyw) == pytest.approx((c * FX - sn * FY, sn * FX + c * FY), rel=1e-14,
                                       abs=1e-12)


def test_non_finite_forces_raise_simulation_error() -> None:
    """A NaN inside the plant (here forced through a corrupt wheel state) is caught
    before it reaches pymunk: SimulationError, and the body state stays finite."""
    sim = rolling(1.0)
    run(sim, (1.0,) * 4, 0.1)
    sim._wheels.omega[2] = math.nan  # simulate an internal fault
    with pytest.raises(SimulationError):
        sim.step((1.0,) * 4)
    s = sim.state
    assert math.isfinite(s.x) and math.isfinite(s.vx) and math.isfinite(s.yaw_rate)


def test_one_wheel_bad_input_and_divergence() -> None:
    with pytest.raises(ValueError, match="dt"):
        OneWheelSimulator(VEH, SAND, dt=0.0)
    with pytest.raises(ValueError, match="masse"):
        OneWheelSimulator(VEH, SAND, masse=4.0)
    one = OneWheelSimulator(VEH, SAND)
    for bad in (float("nan"), float("inf"), "1", None, (1.0,)):
        with pytest.raises(ValueError, match="torque"):
            one.step(bad)  # type: ignore[arg-type]
    one = OneWheelSimulator(VEH, SAND, limits=SanityLimits(rim_speed=2.0))
    with pytest.raises(SimulationError) as info:
        for _ in range(5000):
            one.step(5.0)
    assert R * info.value.last_state.omega < 2.0
    rim = _reported(info.value, r"wheel 1 rim speed \|R omega\| = {} m/s")
    assert 2.0 < rim < 2.1  # the sub-step ahead that would cross the bound
    one.reset(v=0.0)
    for _ in range(100):
        one.step(0.0)
    assert one.state.v == 0.0 and one.state.x == 0.0


@pytest.mark.parametrize("value", ["abc", [1.0], {"a": 1}, math.nan])
@pytest.mark.parametrize("option", Simulator._OPTIONS)
def test_every_option_refuses_a_wrong_kind_of_value_by_name(option: str, value: object) -> None:
    """Each keyword of the simulator, given text, a list, a table or a NaN where it
    takes none of them, is refused with an error that names it (a list or a table for
    ``lateral_relaxation`` or ``wheel_model`` escaped as "unhashable type")."""
    with pytest.raises(QproverError, match=re.escape(option)):
        Simulator(VehicleParams.paper(), Soil.paper_dry_sand(), **{option: value})
