"""The Wong-Reece plant (``[terrain] model = "wong-reece"``, ``Simulator(wheel_model=...)``):
well-posed from rest, its wheel forces those of :class:`qprover.terramechanics.WongReece`,
the compiled wheel law equal to its interpreted form, bad input named."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planar_sim import Simulator
from planar_sim.layout import WheelState
from planar_sim.scenario import load_scenario
from planar_sim.wheel_kernel import advance_wheels, wr_wheel
from planar_sim.wheel_set import wong_reece_row
from qprover.errors import ParameterError
from qprover.physics.wong_reece import wr_wheel_slopes
from qprover.terramechanics import Soil, WongReece, get_preset
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()


def interpreted(kernel):  # type: ignore[no-untyped-def]
    return getattr(kernel, "py_func", kernel)


def test_at_rest_without_torque_the_rover_stays_at_rest() -> None:
    """DP(s = 0) < 0 on this model: the stick law must hold the rover, not push it back."""
    sim = Simulator(VEH, SAND, wheel_model="wong-reece")
    for _ in range(500):
        sim.step((0.0, 0.0, 0.0, 0.0))
    s = sim.state
    assert abs(s.vx) < 1e-9 and abs(s.x) < 1e-9
    np.testing.assert_allclose(s.wheel_speeds, 0.0, atol=1e-9)


def test_driving_forces_are_those_of_the_wong_reece_model() -> None:
    """After a straight acceleration, each wheel's drawbar pull and torque balance are
    those of WongReece.solve at its slip and load (to the implicit step's linearisation)."""
    sim = Simulator(VEH, SAND, wheel_model="wong-reece")
    for _ in range(1500):
        sim.step((1.2, 1.2, 1.2, 1.2))
    s = sim.state
    assert s.vx > 0.3
    wr = WongReece(SAND, VEH.wheel)
    for i in range(4):
        ref = wr.solve(float(s.slips[i]), float(s.normal_loads[i]))
        assert s.wheel_forces[i, 0] == pytest.approx(ref.drawbar_pull, rel=0.02, abs=0.05)
        assert s.traction[i] == pytest.approx(ref.torque / VEH.radius, rel=0.02, abs=0.05)
        assert s.sinkage[i] == pytest.approx(ref.sinkage, rel=1e-4)


def test_the_plant_differs_from_the_bekker_janosi_plant_and_the_default_is_unchanged() -> None:
    runs = {}
    for model in (None, "bekker-janosi", "wong-reece"):
        kw = {} if model is None else {"wheel_model": model}
        sim = Simulator(VEH, SAND, **kw)
        for _ in range(800):
            sim.step((1.0, 1.0, 1.0, 1.0))
        runs[model] = sim.state
    assert runs[None] == runs["bekker-janosi"]  # the default, bit for bit
    assert runs["wong-reece"].vx != pytest.approx(runs["bekker-janosi"].vx, rel=1e-3)


def test_backward_travel_mirrors_the_wheel() -> None:
    """Driving backwards is the mirrored wheel, F(s) -> -F(-s), outside the blend band;
    inside it (|v_x| < band) the two frames are blended, so the forces pass rest smoothly."""
    p = wong_reece_row(SAND, VEH.wheel)
    fn = VEH.normal_load
    fwd = wr_wheel(0.3, 1.0, fn, 0.0, p, 0.05)
    bwd = wr_wheel(-0.3, -1.0, fn, 0.0, p, 0.05)
    assert bwd[1] == pytest.approx(-fwd[1], rel=1e-12)  # thrust
    assert bwd[3] == pytest.approx(-fwd[3], rel=1e-12)  # torque
    assert bwd[2] == pytest.approx(fwd[2], rel=1e-12)  # resistance magnitude
    # the plant solves the sinkage to 1e-8 (WONG_REECE_TOL), the library to 1e-12
    assert fwd[3] == pytest.approx(WongReece(SAND, VEH.wheel).solve(0.3, fn).torque, rel=1e-6)
    mid = wr_wheel(0.3, 0.0, fn, 0.0, p, 0.05)
    f = wr_wheel_slopes(0.3, fn, 0.0, p)
    m = wr_wheel_slopes(-0.3, fn, 0.0, p)
    assert mid[3] == pytest.approx(0.5 * f[3] - 0.5 * m[3], rel=1e-9)
    assert mid[1] == pytest.approx(0.5 * f[1] - 0.5 * m[1], rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(s=st.floats(-0.9, 0.9), vx_over_band=st.floats(-1.5, 1.5), band=st.floats(0.01, 0.2),
       z0=st.floats(0.0, 0.03))
def test_the_blend_through_rest_is_linear_in_the_speed(s: float, vx_over_band: float,
                                                       band: float, z0: float) -> None:
    """``docs/simulator.md``'s law, every output: with ``w = clip(1/2 + v_x / (2 band),
    0, 1)``, F = w F(s) + (1 - w) M(-s), where M mirrors the signed outputs (thrust H,
    torque T) and keeps the magnitudes (z, R_s, the slopes, Fy_max)."""
    p = wong_reece_row(SAND, VEH.wheel)
    fn = VEH.normal_load
    vx = vx_over_band * band
    w = min(1.0, max(0.0, 0.5 + 0.5 * vx_over_band))
    fwd = np.array(wr_wheel_slopes(s, fn, z0, p))
    mirrored = np.array(wr_wheel_slopes(-s, fn, z0, p)) * [1, -1, 1, -1, 1, 1, 1]
    expected = w * fwd + (1.0 - w) * mirrored
    got = np.array(wr_wheel(s, vx, fn, z0, p, band))
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(vx=st.floats(-2.0, 2.0), vy=st.floats(-0.5, 0.5), r=st.floats(-2.0, 2.0),
       spin=st.floats(-40.0, 40.0), torque=st.floats(-3.0, 3.0))
def test_wong_reece_wheel_law_equals_its_interpreted_form(vx: float, vy: float, r: float,
                                                          spin: float, torque: float) -> None:
    sim = Simulator(VEH, SAND, wheel_model="wong-reece")
    ws = sim._wheels
    st_ = np.zeros((len(WheelState), 4))
    st_[WheelState.OMEGA] = [spin, -spin, 0.5 * spin, 2.0 * spin]
    st_[WheelState.Z] = [0.0, 0.011, 0.012, 0.0]
    gam = (torque, -torque, 0.5 * torque, 0.0)
    out_c, out_p = np.zeros_like(st_), np.zeros_like(st_)
    a = advance_wheels(ws.consts, ws.geo, ws.prm, vx, vy, r, gam, st_, out_c)
    b = interpreted(advance_wheels)(ws.consts, ws.geo, ws.prm, vx, vy, r, gam, st_, out_p)
    assert a[3] == b[3]
    np.testing.assert_allclose(a[:3], b[:3], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out_c, out_p, rtol=1e-9, atol=1e-12)


def test_bad_input_is_named() -> None:
    with pytest.raises(ParameterError, match="wheel_model = 'nope'"):
        Simulator(VEH, SAND, wheel_model="nope")
    with pytest.raises(ParameterError):  # snow cannot carry the paper's wheel on this model
        Simulator(VEH, get_preset("snow-us"), wheel_model="wong-reece")


def test_the_scenario_key_selects_the_plant() -> None:
    sc = load_scenario("straight", ["terrain.model='wong-reece'"])
    assert sc.terrain.model == "wong-reece"
    assert load_scenario("straight").terrain.model == "bekker-janosi"
    from planar_sim.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r"terrain\.model"):
        load_scenario("straight", ["terrain.model='wong'"])


@settings(max_examples=40, deadline=None)
@given(s=st.floats(-0.95, 1.0), load=st.floats(0.3, 1.6))
def test_the_plant_slopes_are_the_partial_derivatives_at_the_solved_sinkage(
        s: float, load: float) -> None:
    """``wr_wheel_slopes``' dT/ds and dH/ds are the partial slopes of T and H in s at the
    solved sinkage (``docs/wong-reece.md``): against central differences of the stress
    integrals at the same entry angle, to the one-sided step's truncation error (near
    s = 1 the step is taken backwards)."""
    from qprover.physics.wong_reece import WR_NODES, WR_R, gauss_nodes, wr_integrals

    p = wong_reece_row(SAND, VEH.wheel)
    fn = load * VEH.normal_load
    z, H, _rs, T, dT, dH, _fy = wr_wheel_slopes(s, fn, 0.0, p)
    th = float(np.arccos(1.0 - z / p[WR_R]))
    u, w = gauss_nodes(WR_NODES)
    h = 1e-6
    lo, hi = max(-1.0, s - h), min(1.0, s + h)
    a = wr_integrals(lo, th, p, u, w)
    b = wr_integrals(hi, th, p, u, w)
    dT_ref = (b[3] - a[3]) / (hi - lo)
    dH_ref = (b[4] - a[4]) / (hi - lo)
    # the one-sided step of 1e-4 errs by about 1e-4 |T''| / 2: a few 1e-3 of the slope
    assert dT == pytest.approx(dT_ref, rel=2e-2, abs=2e-3)
    assert dH == pytest.approx(dH_ref, rel=2e-2, abs=2e-2)
    assert dT > 0.0  # the torque grows with slip at a fixed sinkage
    # the forces themselves are the integrals' at that angle
    c = wr_integrals(s, th, p, u, w)
    assert T == pytest.approx(c[3], rel=1e-12, abs=1e-12)
    assert H == pytest.approx(c[4], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("torque", [0.2, 0.5, 1.0])
@pytest.mark.parametrize("speed", [0.0, 0.02, 0.05, 0.2])
def test_the_spin_settles_monotonically_at_low_speed(speed: float, torque: float) -> None:
    """``docs/simulator.md``: the linearly implicit spin step multiplies the error by
    1 / (1 + h lambda), so the spin approaches its steady state without overshoot at any
    speed. Here on the Wong-Reece wheel at rest, below, at and above the slip floor, where
    h lambda reaches about 10 at the plant's 1 ms sub-step (an explicit step would
    oscillate). The body's speed is held; the motor torque [N m] is a step, below the
    torque at zero slip (0.38 N m: the wheel slows) and above it. At the end the wheel's
    torque balances the motor's."""
    sim = Simulator(VEH, SAND, wheel_model="wong-reece")
    ws = sim._wheels
    gam = (torque,) * 4
    state = np.zeros((len(WheelState), 4))
    state[WheelState.OMEGA] = speed / VEH.radius  # rolling: s = 0
    nxt = np.zeros_like(state)
    spins = []
    for _ in range(400):
        advance_wheels(ws.consts, ws.geo, ws.prm, speed, 0.0, 0.0, gam, state, nxt)
        state, nxt = nxt, state
        spins.append(state[WheelState.OMEGA, 0])
    step = np.diff(np.array(spins))
    assert np.all(step >= -1e-12) or np.all(step <= 1e-12)  # monotone: no overshoot
    # settled: the wheel's torque balances the motor's (F_t = T / R = Gamma / R)
    assert state[WheelState.F_T, 0] * VEH.radius == pytest.approx(torque, rel=1e-6)
