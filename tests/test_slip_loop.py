"""Linearised slip loop: plant against finite differences, margins against independent checks.

References used here, independent of qprover.slip_loop's own code paths:

* the nonlinear wheel + quarter-body model written below with the validated
  ContactModel and slip_ratio, differentiated by central finite differences;
* closed-form margins of the continuous PI loop derived by hand (docs/stability.md);
* the frequency response of the loop's num/den evaluated with numpy alone on a very
  dense grid;
* python-control's own c2d of the 2-state plant and its stability_margins;
* the Jury criterion for the second-order discrete characteristic polynomial.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qprover.errors import ParameterError
from qprover.slip_loop import (
    LoopMargins,
    PIGains,
    SampleHold,
    analyze,
    loop_margins,
    loop_transfer,
    margin_map,
    minimal_plant,
    operating_point,
    pi_controller,
    plant,
    sampled_plant,
)
from qprover.terramechanics import (
    SLIP_SPEED_FLOOR,
    ContactModel,
    Soil,
    get_preset,
    preset_names,
    slip_ratio,
)
from qprover.vehicle import GRAVITY, VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()
HOLD = SampleHold(1e-3)


def _carries_the_rover(name: str) -> bool:
    try:
        ContactModel(get_preset(name), VEH.wheel).patch(VEH.normal_load)
    except ParameterError:
        return False  # sinks beyond the radius (the snows)
    return True


#: Presets on which the paper's rover does not sink beyond its wheel radius.
CARRYING = [n for n in preset_names() if _carries_the_rover(n)]


# ---------------------------------------------------------------------------------------
# The nonlinear model, written independently of slip_loop
# ---------------------------------------------------------------------------------------


def nonlinear_rhs(cm: ContactModel, veh: VehicleParams, x: np.ndarray, torque: float
                  ) -> np.ndarray:
    """d(omega, v)/dt of one wheel carrying the quarter mass (docs/theory.md, Eq. 3, Eq. 21)."""
    omega, v = float(x[0]), float(x[1])
    Fn = (veh.m_c + 4.0 * veh.m_r) * GRAVITY / 4.0
    s = slip_ratio(v, veh.radius * omega)
    Ft = cm.traction(s, Fn)
    Rr = cm.rolling_resistance(Fn)
    m_q = (veh.m_c + 4.0 * veh.m_r) / 4.0
    return np.array([(torque - veh.radius * Ft) / veh.J, (Ft - math.copysign(Rr, v)) / m_q])


def slip_out(veh: VehicleParams, x: np.ndarray) -> float:
    return float(slip_ratio(float(x[1]), veh.radius * float(x[0])))


def fd_linearisation(veh, soil, v0, s0):
    """A, B, C by central differences of the nonlinear model about (omega0, v0)."""
    cm = ContactModel(soil, veh.wheel)
    op = operating_point(veh, soil, v0, s0)
    x0 = np.array([op.omega0, v0])
    # sanity: the operating point does produce s0
    assert slip_out(veh, x0) == pytest.approx(s0, abs=1e-12)
    A = np.zeros((2, 2))
    C = np.zeros((1, 2))
    for j in range(2):
        h = 1e-6 * max(abs(x0[j]), 1e-2)
        e = np.zeros(2)
        e[j] = h
        A[:, j] = (nonlinear_rhs(cm, veh, x0 + e, 0.0) - nonlinear_rhs(cm, veh, x0 - e, 0.0)) / (
            2 * h
        )
        C[0, j] = (slip_out(veh, x0 + e) - slip_out(veh, x0 - e)) / (2 * h)
    B = ((nonlinear_rhs(cm, veh, x0, 1.0) - nonlinear_rhs(cm, veh, x0, -1.0)) / 2.0)[:, None]
    return A, B, C, op


# Driving, braking, s0 = 0, high slip, and one point under the speed floor.
POINTS = [(1.0, 0.2), (0.3, 0.5), (2.5, 0.85), (1.7, 0.0), (1.0, -0.3), (0.5, -0.8),
          (3.0, -0.05), (0.1, 0.9), (0.02, 0.3)]


@pytest.mark.parametrize(("v0", "s0"), POINTS)
def test_plant_matches_finite_differences(v0: float, s0: float) -> None:
    A_fd, B_fd, C_fd, op = fd_linearisation(VEH, SAND, v0, s0)
    sys = plant(VEH, SAND, v0, s0)
    np.testing.assert_allclose(sys.A, A_fd, rtol=2e-5, atol=1e-9 * np.abs(A_fd).max())
    np.testing.assert_allclose(sys.B, B_fd, rtol=1e-9)
    np.testing.assert_allclose(sys.C, C_fd, rtol=2e-5, atol=1e-9 * np.abs(C_fd).max())
    np.testing.assert_array_equal(sys.D, [[0.0]])
    assert op.floored == (v0 == 0.02)
    assert op.regime == ("driving" if s0 >= 0 else "braking")


@settings(max_examples=120, deadline=None)
@given(
    name=st.sampled_from(CARRYING),
    v0=st.floats(0.1, 8.0),
    s0=st.floats(-0.95, 0.95).filter(lambda s: abs(s) > 1e-3),
)
def test_plant_matches_finite_differences_on_every_preset(name: str, v0: float, s0: float
                                                          ) -> None:
    soil = get_preset(name)
    A_fd, _, C_fd, _ = fd_linearisation(VEH, soil, v0, s0)
    sys = plant(VEH, soil, v0, s0)
    np.testing.assert_allclose(sys.A, A_fd, rtol=1e-4, atol=1e-7 * np.abs(A_fd).max())
    np.testing.assert_allclose(sys.C, C_fd, rtol=1e-4, atol=1e-7 * np.abs(C_fd).max())


@pytest.mark.parametrize(("v0", "s0"), POINTS)
def test_slip_stationary_torque_holds_the_slip(v0: float, s0: float) -> None:
    # ds/dt = C f(x0, Gamma0) = 0 on the nonlinear model: the slip does not drift.
    cm = ContactModel(SAND, VEH.wheel)
    op = operating_point(VEH, SAND, v0, s0)
    x0 = np.array([op.omega0, v0])
    f = nonlinear_rhs(cm, VEH, x0, op.torque)
    eps = 1e-7
    ds_dt = (slip_out(VEH, x0 + eps * f) - slip_out(VEH, x0 - eps * f)) / (2 * eps)
    scale = abs(op.ds_domega * f[0]) + abs(op.ds_dv * f[1]) + 1e-12
    assert abs(ds_dt) < 1e-5 * scale
    assert op.acceleration == pytest.approx(f[1], rel=1e-12)


def test_hand_derived_values_at_zero_slip() -> None:
    # s0 = 0: ds/domega = R / v, ds/dv = -1 / v, k = F_m (l / K) / 2 (series of Eq. 5),
    # p = k (R^2 / J + 1 / m_q) / v, b = R / (J v).
    v0 = 1.3
    cm = ContactModel(SAND, VEH.wheel)
    patch = cm.patch(VEH.normal_load)
    k = patch.F_m * patch.l / SAND.K / 2.0
    m_q = 18.0 / 4.0
    op = operating_point(VEH, SAND, v0, 0.0)
    assert op.slope == pytest.approx(k, rel=1e-12)
    assert op.pole == pytest.approx(k * (0.1**2 / 1.03e-2 + 1.0 / m_q) / v0, rel=1e-12)
    assert op.gain == pytest.approx(0.1 / (1.03e-2 * v0), rel=1e-12)
    # docs/theory.md's sand (F_m = 29.83 N, l = 40.2 mm): p about 62 rad/s at 1 m/s
    assert op.pole * v0 == pytest.approx(62.2, abs=0.2)


@settings(max_examples=150, deadline=None)
@given(v0=st.floats(0.01, 10.0), s0=st.floats(-0.99, 0.99),
       w=st.floats(1e-3, 1e4))
def test_minimal_plant_has_the_frequency_response_of_the_full_one(v0, s0, w) -> None:
    op = operating_point(VEH, SAND, v0, s0)
    full = plant(op)
    mini = minimal_plant(op)
    g_full = complex(full(1j * w)[()] if np.ndim(full(1j * w)) == 0 else full(1j * w))
    g_min = complex(mini(1j * w))
    assert g_min == pytest.approx(g_full, rel=1e-9, abs=1e-15)
    eig = np.sort(np.linalg.eigvals(full.A).real)
    assert eig[0] == pytest.approx(-op.pole, rel=1e-9)
    assert abs(eig[1]) <= 1e-9 * op.pole  # the unobservable speed mode
    assert op.pole > 0.0 and op.gain > 0.0


def test_zoh_plant_equals_c2d_of_the_full_plant() -> None:
    for v0, s0 in [(0.2, 0.4), (1.5, -0.6), (3.0, 0.9)]:
        op = operating_point(VEH, SAND, v0, s0)
        ref = control.c2d(plant(op), 1e-3, "zoh")
        mine = sampled_plant(op, HOLD)
        for w in (1.0, 100.0, 3000.0):
            z = np.exp(1j * w * 1e-3)
            assert complex(mine(z)) == pytest.approx(complex(ref(z)), rel=1e-8)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        (dict(v0=0.005, s0=0.1), "v0"),
        (dict(v0=11.0, s0=0.1), "v0"),
        (dict(v0=float("nan"), s0=0.1), "v0"),
        (dict(v0=1.0, s0=1.0), "s0"),
        (dict(v0=1.0, s0=-1.0), "s0"),
    ],
)
def test_plant_rejects_bad_operating_points(kwargs, field) -> None:
    with pytest.raises(ParameterError, match=field):
        plant(VEH, SAND, **kwargs)


def test_plant_on_a_soil_that_cannot_carry_the_rover_raises() -> None:
    sinking = [n for n in preset_names() if n not in CARRYING]
    assert sinking  # the snows
    with pytest.raises(ParameterError, match="sinks"):
        plant(VEH, get_preset(sinking[0]), 1.0, 0.2)


def test_plant_rejects_wrong_types() -> None:
    with pytest.raises(ParameterError, match="VehicleParams"):
        plant("rover", SAND, 1.0, 0.1)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="Soil"):
        plant(VEH, "sand", 1.0, 0.1)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="required"):
        plant(VEH, SAND)
    op = operating_point(VEH, SAND, 1.0, 0.1)
    with pytest.raises(ParameterError, match="not both"):
        plant(op, SAND, 1.0, 0.1)


def test_plant_io_names() -> None:
    sys = plant(VEH, SAND, 1.0, 0.1)
    assert sys.input_labels == ["torque"]
    assert sys.output_labels == ["slip"]
    assert sys.state_labels == ["omega", "v"]
    assert control.isctime(sys, strict=True)


# ---------------------------------------------------------------------------------------
# PI, holds, validation
# ---------------------------------------------------------------------------------------


def test_pi_gains_validation_and_presets() -> None:
    assert PIGains.table_i() == PIGains(300.0, 1000.0)
    assert PIGains.fig10() == PIGains(100.0, 100.0)
    with pytest.raises(ParameterError, match="kp"):
        PIGains(-1.0, 1.0)
    with pytest.raises(ParameterError, match="ki"):
        PIGains(1.0, 0.0)
    for bad, field in [(dict(period=0.0), "period"), (dict(period=1e-3, method="tustin"),
                       "method"), (dict(period=1e-3, discretisation="x"), "discretisation"),
                       (dict(period=1e-3, pade_order=0), "pade_order")]:
        with pytest.raises(ParameterError, match=field):
            SampleHold(**bad)
    assert SampleHold.at_rate(500.0).period == pytest.approx(2e-3)


def test_discrete_pi_forms() -> None:
    g = PIGains(300.0, 1000.0)
    T = 1e-3
    z = np.exp(1j * 0.7)
    fwd = pi_controller(g, SampleHold(T))
    bwd = pi_controller(g, SampleHold(T, discretisation="backward"))
    assert complex(fwd(z)) == pytest.approx(300 + 1000 * T / (z - 1))
    assert complex(bwd(z)) == pytest.approx(300 + 1000 * T * z / (z - 1))
    with pytest.raises(ParameterError, match="OperatingPoint"):
        pi_controller(g, SampleHold(T, discretisation="implicit"))
    op = operating_point(VEH, SAND, 1.0, 0.3)
    imp = pi_controller(g, SampleHold(T, discretisation="implicit"), op)
    kg = 300 * T * op.ds_domega / op.J
    expect = ((300 - kg * op.R * op.slope) + 1000 * T / (z - 1)) / (1 + kg)
    assert complex(imp(z)) == pytest.approx(expect)


@pytest.mark.parametrize(("v0", "s0"), [(1.2, 0.3), (0.3, 0.6), (2.0, -0.4)])
def test_implicit_pi_linearises_slippi_step(v0: float, s0: float) -> None:
    # The implicit form's linear model against a finite difference of SlipPI.step itself.
    # With the integrator holding u0 = R F_t(s0), the frozen-kg term (proportional to
    # R F_t0 - u0, docs/stability.md) vanishes and dGamma/ds = -kq / (1 + kg) exactly.
    from qprover.control.slip_servo import SlipPI

    op = operating_point(VEH, SAND, v0, s0)
    patch = ContactModel(SAND, VEH.wheel).patch(VEH.normal_load)
    pi = SlipPI(300.0, 1000.0, torque_limit=1e6, rate_hz=1000.0, discretisation="implicit",
                radius=VEH.radius, inertia=VEH.J, patch=patch)
    kg = 300 * 1e-3 * op.ds_domega / op.J
    kq = 300 - kg * op.R * op.slope

    def torque(ds: float) -> float:
        pi.reset()
        pi.integral = [op.R * op.traction] * 4
        s = op.s0 + ds  # move the measured slip by moving the rim speed
        rw = op.v0 / (1 - s) if s >= 0 else op.v0 * (1 + s)
        return pi.step([op.s0] * 4, [op.v0] * 4, [rw / VEH.radius] * 4)[0]

    h = 1e-6
    assert torque(0.0) == pytest.approx(op.R * op.traction, rel=1e-12)
    dG_ds = (torque(h) - torque(-h)) / (2 * h)
    assert dG_ds == pytest.approx(-kq / (1 + kg), rel=1e-6)


# ---------------------------------------------------------------------------------------
# Margins
# ---------------------------------------------------------------------------------------


def hand_margins(op, gains):
    """Continuous L = K (s + wi) / (s (s + p)), K = kp b: exact crossover and PM."""
    K, wi, p = gains.kp * op.gain, gains.ki / gains.kp, op.pole
    # wc^2 solves w^4 + (p^2 - K^2) w^2 - K^2 wi^2 = 0; the root in a cancellation-free form
    q = K * K - p * p
    r = math.sqrt(q * q + 4 * K * K * wi * wi)
    wc2 = (q + r) / 2.0 if q >= 0 else 2 * K * K * wi * wi / (r - q)
    wc = math.sqrt(wc2)
    pm = 90.0 + math.degrees(math.atan(wc / wi) - math.atan(wc / p))
    return wc, pm


@settings(max_examples=150, deadline=None)
@given(v0=st.floats(0.05, 5.0), s0=st.floats(-0.95, 0.95), kp=st.floats(0.1, 1000.0),
       ki=st.floats(0.1, 5000.0))
def test_continuous_margins_match_hand_derivation(v0, s0, kp, ki) -> None:
    g = PIGains(kp, ki)
    row = analyze(VEH, SAND, v0, s0, g)
    wc, pm = hand_margins(operating_point(VEH, SAND, v0, s0), g)
    assert row.wc == pytest.approx(wc, rel=1e-8)
    assert row.pm_deg == pytest.approx(pm, abs=1e-6)
    assert row.gm == math.inf  # phase never reaches -180 deg
    assert row.stable
    assert row.ms >= 1.0  # strictly proper L: |S| -> 1 at high frequency


def numpy_loop(L):
    num = np.asarray(L.num[0][0], float)
    den = np.asarray(L.den[0][0], float)
    dt = L.dt if control.isdtime(L, strict=True) else 0.0

    def f(w):
        x = np.exp(1j * w * dt) if dt else 1j * w
        return np.polyval(num, x) / np.polyval(den, x)

    return f, dt


@pytest.mark.parametrize("sampling", [None, SampleHold(1e-3), SampleHold(1e-3, method="pade"),
                                      SampleHold(5e-4, discretisation="backward"),
                                      SampleHold(1e-3, discretisation="implicit")])
@pytest.mark.parametrize(("v0", "s0", "gains"), [(2.0, 0.1, PIGains.table_i()),
                                                 (1.0, 0.8, PIGains.table_i()),
                                                 (3.0, -0.4, PIGains.fig10()),
                                                 (0.7, 0.5, PIGains(20.0, 80.0))])
def test_margins_against_dense_numpy_evaluation(sampling, v0, s0, gains) -> None:
    op = operating_point(VEH, SAND, v0, s0)
    L = loop_transfer(op, gains, sampling)
    m = loop_margins(L)
    f, dt = numpy_loop(L)
    w_hi = math.pi / dt if dt else 1e6
    w = np.geomspace(1e-3, w_hi, 400_000)
    Lw = f(w)
    mag = np.abs(Lw)
    assert m.stable, "these cases are stable"
    # crossover: last sign change of log|L| on the dense grid (there is one here)
    i = np.flatnonzero(np.diff(np.sign(np.log(mag))))
    assert i.size == 1
    j = i[0]
    t = math.log(mag[j]) / (math.log(mag[j]) - math.log(mag[j + 1]))
    wc = math.exp(math.log(w[j]) + t * (math.log(w[j + 1]) - math.log(w[j])))
    pm = 180.0 + math.degrees(np.angle(f(wc)))
    pm = pm - 360.0 if pm > 180.0 else pm
    assert m.wc == pytest.approx(wc, rel=1e-6)
    assert m.pm_deg == pytest.approx(pm, abs=1e-3)
    ms = float(np.max(1.0 / np.abs(1.0 + Lw)))
    if not dt:
        ms = max(ms, 1.0)  # strictly proper: |S| -> 1 as w -> infinity
    assert m.ms == pytest.approx(ms, rel=1e-6)
    assert m.ms >= ms * (1 - 1e-12)  # refined peak is never below the grid's
    if m.bandwidth is not None:
        T = mag / np.abs(1 + Lw)
        k = np.flatnonzero(T < T[0] / math.sqrt(2))[0]
        assert w[k - 1] * (1 - 1e-6) <= m.bandwidth <= w[k] * (1 + 1e-6)
    # python-control agrees on the phase margin and crossover
    _, pm_ct, _, _, wc_ct, _ = control.stability_margins(L)
    assert pm_ct == pytest.approx(m.pm_deg, abs=1e-3)
    assert wc_ct == pytest.approx(m.wc, rel=1e-5)


def jury_stable(op, gains, T):
    """Forward discrete PI on the ZOH plant: z^2 + c1 z + c0, stable iff |c0| < 1, |c1| < 1 + c0."""
    a = math.exp(-op.pole * T)
    g = op.gain / op.pole * (1 - a)
    kp, ki = gains.kp, gains.ki
    c1 = kp * g - 1 - a
    c0 = a + g * (ki * T - kp)
    return abs(c0) < 1 and abs(c1) < 1 + c0


@settings(max_examples=200, deadline=None)
@given(v0=st.floats(0.05, 5.0), s0=st.floats(-0.95, 0.95), kp=st.floats(1.0, 1000.0),
       ki=st.floats(1.0, 3000.0))
def test_discrete_stability_matches_jury(v0, s0, kp, ki) -> None:
    g = PIGains(kp, ki)
    op = operating_point(VEH, SAND, v0, s0)
    expect = jury_stable(op, g, 1e-3)
    a = math.exp(-op.pole * 1e-3)
    gg = op.gain / op.pole * (1 - a)
    # keep away from the boundary, where rounding decides
    c1, c0 = kp * gg - 1 - a, a + gg * (ki * 1e-3 - kp)
    if min(abs(1 - abs(c0)), abs(1 + c0 - abs(c1))) < 1e-9:
        return
    m = loop_margins(loop_transfer(op, g, HOLD))
    assert m.stable == expect
    # the Nyquist-frequency gain margin: L(-1) = -g (2 kp - ki T) / (2 (1 + a))
    L_nyq = g.kp * 2 - g.ki * 1e-3
    if L_nyq > 0:
        assert m.gm <= 2 * (1 + a) / (gg * L_nyq) * (1 + 1e-9)


def test_table_i_sampled_loop_unstable_at_low_speed() -> None:
    # docs/stability.md: the literal 1 kHz PI with Table I's gains is unstable below ~1.5 m/s.
    g = PIGains.table_i()
    for v0 in (0.25, 0.5, 1.0):
        assert not analyze(VEH, SAND, v0, 0.0, g, HOLD).stable
    for v0 in (1.5, 2.0, 3.0):
        assert analyze(VEH, SAND, v0, 0.0, g, HOLD).stable
    # threshold from the Jury test, by bisection on v0 at s0 = 0
    lo, hi = 1.0, 1.5
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if jury_stable(operating_point(VEH, SAND, mid, 0.0), g, 1e-3):
            hi = mid
        else:
            lo = mid
    assert 1.4 < hi < 1.5
    assert not analyze(VEH, SAND, hi * 0.999, 0.0, g, HOLD).stable
    assert analyze(VEH, SAND, hi * 1.001, 0.0, g, HOLD).stable
    # continuous and implicit loops are stable there
    assert analyze(VEH, SAND, 0.25, 0.0, g).stable
    assert analyze(VEH, SAND, 0.25, 0.0, g, SampleHold(1e-3, discretisation="implicit")).stable


@settings(max_examples=100, deadline=None)
@given(v0=st.floats(0.1, 3.0), s0=st.floats(-0.9, 0.9), kp=st.floats(1.0, 500.0),
       ki=st.floats(1.0, 2000.0), samp=st.sampled_from([None, HOLD, SampleHold(1e-3,
       method="pade")]))
def test_ms_bounds_the_classical_margins(v0, s0, kp, ki, samp) -> None:
    # For a stable loop, GM >= Ms / (Ms - 1) and PM >= 2 asin(1 / (2 Ms)).
    row = analyze(VEH, SAND, v0, s0, PIGains(kp, ki), samp)
    if not row.stable:
        assert row.ms == math.inf
        return
    assert row.ms >= 0.0
    if row.ms > 1.0:
        assert row.gm >= row.ms / (row.ms - 1.0) * (1 - 1e-6)
        assert row.pm_deg >= math.degrees(2 * math.asin(min(1.0, 1 / (2 * row.ms)))) - 1e-4


def test_loop_margins_generic_and_validation() -> None:
    # a textbook loop: L = 4 / (s (s + 1)(s + 2)) has GM = 1.5 at w = sqrt(2)
    m = loop_margins(control.tf([4.0], [1.0, 3.0, 2.0, 0.0]))
    assert isinstance(m, LoopMargins)
    assert m.gm == pytest.approx(1.5, rel=1e-9)
    assert m.w_gm == pytest.approx(math.sqrt(2), rel=1e-9)
    assert m.gm_db == pytest.approx(20 * math.log10(1.5))
    ref = control.stability_margins(control.tf([4.0], [1.0, 3.0, 2.0, 0.0]))
    assert m.pm_deg == pytest.approx(ref[1], abs=1e-6)
    assert m.stable
    # unstable: L = 10 / (s (s + 1)(s + 2))
    u = loop_margins(control.tf([10.0], [1.0, 3.0, 2.0, 0.0]))
    assert not u.stable and u.gm < 1 and u.ms == math.inf and u.w_ms is None
    with pytest.raises(ParameterError, match="SISO"):
        loop_margins(control.ss(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))
    with pytest.raises(ParameterError, match="LTI"):
        loop_margins("L")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="omega"):
        loop_margins(control.tf([1.0], [1.0, 0.0]), omega=np.array([1.0, 0.5, 2.0]))


def test_margin_row_json_and_map() -> None:
    g = PIGains.table_i()
    mm = margin_map(VEH, SAND, [0.5, 2.0], [-0.5, 0.0, 0.6], g, HOLD)
    assert len(mm.rows) == 6
    assert [(r.v0, r.s0) for r in mm.rows][:3] == [(0.5, -0.5), (0.5, 0.0), (0.5, 0.6)]
    pm = mm.field("pm_deg")
    assert pm.shape == (2, 3)
    st_ = mm.field("stable")
    for i, r in enumerate(mm.rows):
        assert bool(st_.ravel()[i]) == r.stable
        assert pm.mask.ravel()[i] == (not math.isfinite(r.pm_deg))
        d = r.to_dict()
        assert set(d) >= {"v0", "s0", "kp", "ki", "gm", "pm_deg", "wc", "ms", "bandwidth",
                          "stable", "sampling", "gm_db"}
        for key in ("gm", "pm_deg", "ms"):
            assert d[key] is None or math.isfinite(d[key])
    assert not mm.all_stable  # Table I at 0.5 m/s, 1 kHz
    with pytest.raises(ParameterError, match="field"):
        mm.field("nope")


def test_floor_region_uses_the_regularised_slip() -> None:
    op = operating_point(VEH, SAND, 0.02, 0.3)
    assert op.floored
    assert op.ds_domega == pytest.approx(VEH.radius / SLIP_SPEED_FLOOR)
    assert op.ds_dv == pytest.approx(-1.0 / SLIP_SPEED_FLOOR)


def test_the_plant_and_pi_constants_by_their_definitions() -> None:
    """The operating point's static gain b / p is the first-order plant's DC gain; the
    PI zero is ki / kp (a pure integrator's at infinity); a hold's period, rate and
    Nyquist frequency are 1 / rate, 1 / T and pi / T."""
    op = operating_point(VEH, SAND, 1.0, 0.2)
    assert abs(op.pole - 1.0) > 0.1  # so that b / p and b p differ
    assert op.dc_gain == pytest.approx(op.gain / op.pole, rel=1e-15)
    assert float(control.dcgain(minimal_plant(op))) == pytest.approx(op.dc_gain, rel=1e-12)
    assert PIGains(kp=300.0, ki=1000.0).zero == pytest.approx(1000.0 / 300.0, rel=1e-15)
    assert PIGains(kp=0.0, ki=5.0).zero == math.inf
    assert PIGains(kp=0.05, ki=5.0).zero == pytest.approx(100.0, rel=1e-15)  # a small kp
    h = SampleHold.at_rate(1000.0)
    assert h.period == pytest.approx(1e-3, rel=1e-15)
    slow = SampleHold(period=2e-3)
    assert slow.rate_hz == pytest.approx(500.0, rel=1e-15)
    assert slow.nyquist == pytest.approx(math.pi / 2e-3, rel=1e-15)


def test_the_sampling_options_at_their_bounds() -> None:
    """A period of up to 1 s and a Padé order from 1 are a hold; 1.2 s is not."""
    assert SampleHold(period=1.0).period == 1.0
    assert SampleHold(period=1e-3, method="pade", pade_order=1).pade_order == 1
    with pytest.raises(ParameterError, match="period"):
        SampleHold(period=1.2)


def test_the_pade_plant_is_the_lag_with_half_a_period_of_delay() -> None:
    """With ``method="pade"`` the plant is b / (s + p) times the Padé approximant of
    exp(-s T / 2), the zero-order hold's delay: at 10 rad/s its frequency response is
    b / (j w + p) exp(-j w T / 2) to 1e-9 (order 3, T = 1 ms)."""
    op = operating_point(VEH, SAND, 1.0, 0.2)
    T, w = 1e-3, 10.0
    g = sampled_plant(op, SampleHold(period=T, method="pade", pade_order=3))
    got = complex(g(1j * w))
    want = op.gain / (1j * w + op.pole) * np.exp(-1j * w * T / 2.0)
    assert abs(got - want) < 1e-9 * abs(want)


def test_a_plant_without_a_positive_pole_is_refused_by_name() -> None:
    """A pole of 0 (a pure integrator: no stable slip equilibrium to linearise about) is
    refused with its value, by the first-order plant and by the PI's plant."""
    import dataclasses

    flat = dataclasses.replace(operating_point(VEH, SAND, 1.0, 0.2), pole=0.0)
    with pytest.raises(ParameterError, match=r"pole p = 0\.0"):
        minimal_plant(flat)
    with pytest.raises(ParameterError, match=r"pole p = 0\.0"):
        sampled_plant(flat)
