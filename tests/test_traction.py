"""Traction control (Section III-D): the DP bounds, the force-to-slip inversion round
trip, the slip table's accuracy and the lateral-force estimate's relaxation law."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from qprover.control import DEFAULT_SLIP_CAP, TractionControl
from qprover.control.traction import SlipTable
from qprover.errors import ParameterError
from qprover.terramechanics import ContactModel, Soil, Wheel, get_preset, preset_names
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()
SOIL = Soil.paper_dry_sand()
CM = ContactModel(SOIL, Wheel.paper())
FN = V.normal_load


def tc(**kw):
    return TractionControl(V, SOIL, **kw)


def test_patch_is_the_eq21_load_on_the_estimated_soil():
    t = tc()
    assert t.patch.Fn == pytest.approx((14.0 + 4.0) * 9.81 / 4.0)  # Eq. 21
    assert t.patch.F_tmax == pytest.approx(CM.max_traction(FN))
    assert t.patch.R_r == pytest.approx(CM.rolling_resistance(FN))
    # docs/theory.md, the paper's sand in numbers: F_tmax = 21.55 N, R_r = 6.951 N
    assert t.patch.F_tmax == pytest.approx(21.6, abs=0.05)
    assert t.patch.R_r == pytest.approx(7.0, abs=0.05)


def test_bounds_in_forward_travel_are_plus_minus_ftmax_minus_rr():
    t = tc()
    t.update(1.0, 0.0, 0.0, [10.0] * 4)
    F, Rr = CM.max_traction(FN), CM.rolling_resistance(FN)
    assert t.lower == pytest.approx([-F - Rr] * 4, abs=1e-12)
    assert t.upper == pytest.approx([F - Rr] * 4, abs=1e-12)


def test_bounds_in_reverse_travel_put_rr_on_the_other_side():
    t = tc()
    t.update(-1.0, 0.0, 0.0, [-10.0] * 4)
    F, Rr = CM.max_traction(FN), CM.rolling_resistance(FN)
    assert t.lower == pytest.approx([-F + Rr] * 4, abs=1e-12)
    assert t.upper == pytest.approx([F + Rr] * 4, abs=1e-12)


def test_bounds_follow_each_wheel_in_a_pivot():
    t = tc()
    # Pivot clockwise: the left wheels (y = +b) move forward, the right ones backward.
    t.update(0.0, 0.0, -1.0, [0.0] * 4)
    Rr = t.patch.R_r
    assert t.sigma == pytest.approx([-1.0, -1.0, 1.0, 1.0])
    assert t.upper[0] == pytest.approx(t.force_cap + Rr)
    assert t.upper[2] == pytest.approx(t.force_cap - Rr)


def test_torque_limit_tightens_the_bounds():
    v = V.replace(torque_limit=1.0)  # 1 N m / 0.1 m = 10 N < F_tmax
    t = TractionControl(v, SOIL)
    t.update(1.0, 0.0, 0.0, [10.0] * 4)
    assert t.force_cap == pytest.approx(10.0)
    assert t.upper == pytest.approx([10.0 - t.patch.R_r] * 4)


def test_static_resistance_at_rest_takes_the_side_of_the_push():
    t = tc()
    t.update(0.0, 0.0, 0.0, [0.0] * 4)
    assert t.sigma.tolist() == [0.0] * 4
    t.slip_targets([5.0, 5.0, -5.0, -5.0])
    t.update(0.0, 0.0, 0.0, [0.0] * 4)
    assert t.sigma == pytest.approx([1.0, 1.0, -1.0, -1.0])
    # continuous in the speed: halfway up the ramp, halfway blended
    t.update(0.5 * t.sign_speed, 0.0, 0.0, [0.0] * 4)
    assert t.sigma == pytest.approx([1.0, 1.0, 0.0, 0.0])


@settings(max_examples=300, deadline=None)
@given(vx=st.floats(-0.5, 0.5), dp=st.floats(-20.0, 20.0), band=st.floats(0.25, 8.0))
def test_travel_sign_is_the_module_docstring_law(vx, dp, band):
    # sigma = r + (1 - |r|) clip(DP*_prev / static_band), r = clip(v_x / sign_speed):
    # a band other than 1 N tells DP / band from DP * band, and speeds up to 10 sign
    # speeds test the clip of r on both sides of 1.
    t = tc(static_band=band, sign_speed=0.05)
    sigma = t.travel_sign(vx, dp)
    r = min(1.0, max(-1.0, vx / 0.05))
    q = min(1.0, max(-1.0, dp / band))
    assert sigma == pytest.approx(r + (1.0 - abs(r)) * q, abs=1e-15)
    assert -1.0 <= sigma <= 1.0
    if abs(vx) >= 0.05:
        assert sigma == math.copysign(1.0, vx)  # moving: the side of travel, whatever DP


def test_measured_wheel_slips_use_each_wheel_centre_speed():
    # v_x,i = v_x - r y_i: turning left (r > 0) the right wheels (y = -b) are the outer,
    # faster ones; each slip is Eq. 1 at its own wheel-centre speed.
    from qprover import physics
    from qprover.control import kernels

    ys = np.array([-V.b, -V.b, V.b, V.b])
    w = np.array([12.0, 12.5, 9.0, 8.5])  # wheel spin rates [rad/s]
    v_x, s = np.zeros(4), np.zeros(4)
    kernels.wheel_slips(1.0, 0.8, w, V.radius, ys, 0.05, v_x, s)
    np.testing.assert_allclose(v_x, [1.0 + 0.8 * V.b] * 2 + [1.0 - 0.8 * V.b] * 2, rtol=1e-15)
    assert s.tolist() == [physics.slip(v_x[i], V.radius * w[i], 0.05) for i in range(4)]


@settings(max_examples=300, deadline=None)
@given(dp=st.lists(st.floats(-40.0, 30.0), min_size=4, max_size=4),
       vx=st.floats(-2.0, 2.0))
def test_force_to_slip_round_trip(dp, vx):
    """s* = inverse Eq. 5 (DP* + sigma R_r); F_t(s*) - sigma R_r gives DP* back unless
    the slip is capped, and then |s*| = s_max and the request is beyond F_t(s_max)."""
    t = tc()
    t.update(vx, 0.0, 0.0, [vx / V.radius] * 4)
    s = list(t.slip_targets(dp))
    p = t.patch
    for i in range(4):
        sig = t.sigma[i]
        ft_req = dp[i] + sig * p.R_r
        assert abs(s[i]) <= DEFAULT_SLIP_CAP
        if abs(s[i]) < DEFAULT_SLIP_CAP:
            assert p.traction(s[i]) - sig * p.R_r == pytest.approx(dp[i], abs=1e-6)
        else:
            assert abs(ft_req) >= p.traction(DEFAULT_SLIP_CAP) - 1e-6
            assert math.copysign(1.0, s[i]) == math.copysign(1.0, ft_req)
    assert t.capped == any(abs(x) >= DEFAULT_SLIP_CAP for x in s)


def test_slip_cap_is_configurable_up_to_the_literal_inversion():
    t = tc(s_max=1.0)
    t.update(1.0, 0.0, 0.0, [10.0] * 4)
    assert t.slip_targets([100.0, -100.0, 0.0, 1.0])[:2].tolist() == [1.0, -1.0]
    with pytest.raises(ParameterError, match="s_max"):
        tc(s_max=1.2)
    with pytest.raises(ParameterError, match="s_max"):
        tc(s_max=0.0)


@pytest.mark.parametrize("name", preset_names())
def test_slip_table_equals_the_exact_inversion(name):
    try:
        patch = ContactModel(get_preset(name), Wheel.paper()).patch(FN)
    except ParameterError:
        pytest.skip(f"{name} cannot carry the wheel")
    table = SlipTable(patch)
    ft = np.linspace(-1.05 * patch.F_tmax, 1.05 * patch.F_tmax, 4001)
    err = max(abs(table(float(f)) - patch.slip_for_traction(float(f))) for f in ft)
    assert err < 1e-8
    if name == "paper-dry-sand":
        assert err < 1e-9


def test_slip_for_drawbar_pull_single_wheel():
    t = tc()
    s = t.slip_for_drawbar_pull(5.0, v_x=1.0)
    assert t.patch.traction(s) - t.patch.R_r == pytest.approx(5.0, abs=1e-6)


# ---------------------------------------------------------------------------------------
# Lateral-force estimate
# ---------------------------------------------------------------------------------------


def test_lateral_estimate_reaches_the_relaxation_fixed_point_and_opposes_sliding():
    t = tc(lateral_cap=math.inf)
    vx, vy = 1.0, 0.05  # sliding left at 5 cm/s while driving at 1 m/s
    w = [vx / V.radius] * 4
    for _ in range(3000):
        t.update(vx, vy, 0.0, w)
    d_fixed = vy * t.patch.l / vx  # d(d_l)/dt = 0
    assert t.d_l == pytest.approx([d_fixed] * 4, rel=1e-9)
    expect = CM.lateral_force(d_fixed, FN)
    assert t.F_l == pytest.approx([expect] * 4, rel=1e-12)
    assert all(f < 0.0 for f in t.F_l)  # the soil pushes back to the right


def test_lateral_estimate_matches_the_ode_solution():
    """Implicit Euler at 1 kHz against solve_ivp of d(d_l)/dt = v_lat - v_roll / l d_l,
    for a yawing, accelerating rover (each wheel its own v_lat and v_roll)."""
    pos = V.wheel_positions
    l = tc().patch.l

    def inputs(time):
        vx = 0.2 + 0.5 * time
        vy = 0.05 * math.sin(3 * time)
        r = 0.8 * math.cos(2 * time)
        w = [(vx - r * pos[i, 1]) / V.radius * 1.1 for i in range(4)]
        return vx, vy, r, w

    def rhs(time, d):
        vx, vy, r, w = inputs(time)
        out = []
        for i in range(4):
            v_lat = vy + r * pos[i, 0]
            v_roll = max(abs(V.radius * w[i]), abs(vx - r * pos[i, 1]))
            out.append(v_lat - v_roll / l * d[i])
        return out

    T = 1.0
    sol = solve_ivp(rhs, (0.0, T), [0.0] * 4, rtol=1e-10, atol=1e-13, dense_output=True)
    scale = float(np.max(np.abs(sol.y)))
    assert scale > 5e-3  # the test is not trivially near zero

    def worst_error(rate_hz):
        est = tc(lateral_cap=math.inf, rate_hz=rate_hz)
        dt = 1.0 / rate_hz
        worst = 0.0
        for k in range(1, round(T / dt) + 1):
            est.update(*inputs(k * dt))
            worst = max(worst, float(np.max(np.abs(np.array(est.d_l) - sol.sol(k * dt)))))
        return worst

    e1, e2 = worst_error(1000.0), worst_error(2000.0)
    assert e1 < 1e-2 * scale  # within 1 % at the control rate
    assert e1 / e2 == pytest.approx(2.0, rel=0.1)  # first order: the scheme converges


def test_lateral_displacement_is_held_at_the_plastic_limit():
    t = tc()
    for _ in range(2000):
        t.update(0.0, 0.3, 0.0, [0.0] * 4)  # sliding sideways at rest: nothing relaxes
    assert t.d_l == pytest.approx([5.0 * SOIL.d_ls] * 4)


def test_reset_clears_the_estimates():
    t = tc()
    t.update(-1.0, 0.1, 0.2, [10.0] * 4)
    t.slip_targets([5.0, -5.0, 5.0, -5.0])
    t.reset()
    assert t.d_l.tolist() == [0.0] * 4 and t.F_l.tolist() == [0.0] * 4
    # and every other block: as built, forward-travel bounds on the side of R_r
    Rr = t.patch.R_r
    for block in (t.sigma, t.v_x, t.dp_prev, t.s_ref):
        assert block.tolist() == [0.0] * 4
    assert t.lower.tolist() == [-t.force_cap - Rr] * 4
    assert t.upper.tolist() == [t.force_cap - Rr] * 4
    assert not t.capped


def test_the_static_band_reaches_the_compiled_update():
    # At rest the side of R_r is the last pull over the band, clip(DP / band): a band of
    # 4 N and pulls of +-2 N give +-0.5 through update() (the kernel's 1 / band).
    t = tc(static_band=4.0)
    t.slip_targets([2.0, 2.0, -2.0, -2.0])
    t.update(0.0, 0.0, 0.0, [0.0] * 4)
    assert t.sigma == pytest.approx([0.5, 0.5, -0.5, -0.5], abs=1e-15)


def test_bad_arguments_raise():
    with pytest.raises(ParameterError, match="soil"):
        TractionControl(V, "sand")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="rate_hz"):
        tc(rate_hz=-1.0)


def test_use_patch_makes_the_parts_those_built_on_the_patch() -> None:
    """A traction control built on one soil and given another's patch (the adaptive
    stack's rebuild) has the kernel constants, force cap and slip table of one built on
    the other soil, bit for bit; so has a slip servo given that patch."""
    from qprover.control import SlipPI

    v = VehicleParams.paper()
    sand, loam = Soil.paper_dry_sand(), get_preset("rubicon-sandy-loam")
    moved = TractionControl(v, sand)
    built = TractionControl(v, loam)
    moved.use_patch(built.patch, loam)
    assert moved.patch is built.patch and moved.soil is loam
    assert moved.force_cap == built.force_cap
    np.testing.assert_array_equal(moved.kernel_args()[1], built.kernel_args()[1])
    got, ref = moved.slip_table.kernel_args(), built.slip_table.kernel_args()
    assert got[:2] == ref[:2]
    for a, b in zip(got[2:], ref[2:], strict=True):
        np.testing.assert_array_equal(a, b)
    keep = TractionControl(v, sand)
    keep.use_patch(built.patch, loam, retabulate=False)  # the table is the caller's
    assert keep.slip_table.kernel_args()[0] == TractionControl(v, sand).patch.F_tmax
    servo = SlipPI(patch=TractionControl(v, sand).patch)
    servo.use_patch(built.patch)
    np.testing.assert_array_equal(servo.kernel_constants(),
                                  SlipPI(patch=built.patch).kernel_constants())
    servo.use_patch(None)
    np.testing.assert_array_equal(servo.kernel_constants(), SlipPI().kernel_constants())
    with pytest.raises(ParameterError, match=r"SlipPI\.patch"):
        servo.use_patch("sand")  # type: ignore[arg-type]
