"""The compiled core: each numba kernel equals its interpreted form, and the plant's
Chipmunk handle equals pymunk's public API, bit for bit."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planar_sim import Simulator
from planar_sim.layout import BodyPrm, WheelState
from planar_sim.terrain import Rectangle, SoilPatch, Terrain
from planar_sim.wheel_kernel import advance_wheels
from qprover.errors import ParameterError
from qprover.terramechanics import ContactModel, Soil, get_preset
from qprover.validation import four
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()


def interpreted(kernel):  # type: ignore[no-untyped-def]
    """The interpreted form of a compiled kernel (itself under NUMBA_DISABLE_JIT=1)."""
    return getattr(kernel, "py_func", kernel)


SAND = Soil.paper_dry_sand()

finite = st.floats(-5.0, 5.0, allow_nan=False)


def _wheel_inputs(vx: float, spin: float, dl: float, law: float) -> tuple:
    sim = Simulator(VEH, SAND)
    ws = sim._wheels
    cm = ContactModel(SAND, VEH.wheel)
    for i in range(4):
        ws.set_constants(i, ws.constants(cm.patch(VEH.normal_load * (0.5 + 0.25 * i))))
    prm = ws.prm.copy()
    prm[5] = law
    st_ = np.zeros((len(WheelState), 4))
    st_[0] = [spin, -spin, 0.5 * spin, 2.0 * spin]
    st_[1] = [dl, -dl, 0.0, 0.5 * dl]
    return ws.consts.copy(), ws.geo.copy(), prm, st_


@settings(max_examples=200, deadline=None)
@given(vx=finite, vy=finite, r=finite, spin=st.floats(-60.0, 60.0), dl=st.floats(-0.02, 0.02),
       torque=st.floats(-3.0, 3.0), law=st.sampled_from([0.0, 1.0, 2.0]))
def test_wheel_kernel_equals_its_interpreted_form(
    vx: float, vy: float, r: float, spin: float, dl: float, torque: float, law: float
) -> None:
    consts, geo, prm, st_ = _wheel_inputs(vx, spin, dl, law)
    gam = (torque, -torque, 0.5 * torque, 0.0)
    out_c, out_p = np.zeros((len(WheelState), 4)), np.zeros((len(WheelState), 4))
    res_c = advance_wheels(consts, geo, prm, vx, vy, r, gam, st_, out_c)
    res_p = interpreted(advance_wheels)(consts, geo, prm, vx, vy, r, gam, st_, out_p)
    assert res_c[3] == res_p[3]
    np.testing.assert_allclose(res_c[:3], res_p[:3], rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(out_c, out_p, rtol=1e-13, atol=1e-15)


def test_wheel_kernel_flags_the_first_runaway_wheel() -> None:
    consts, geo, prm, st_ = _wheel_inputs(0.0, 0.0, 0.0, 0.0)
    st_[0] = [0.0, 2e3, math.nan, 0.0]  # rim speed 200 m/s on wheel 2, NaN on wheel 3
    _, _, _, bad = advance_wheels(consts, geo, prm, 0.0, 0.0, 0.0, (0.0,) * 4, st_,
                                  np.zeros((len(WheelState), 4)))
    assert bad == 1


def _trajectory(terrain: object, **kw: object) -> np.ndarray:
    sim = Simulator(VEH, terrain, **kw)  # type: ignore[arg-type]
    sim.reset(vx=0.3, yaw_rate=0.2, wheel_speeds=(4.0, 3.0, 6.0, 7.0))
    rows = []
    for k in range(1500):
        g = 1.5 * math.sin(1e-2 * k)
        sim.step((g, g, -0.5 * g, 2.0 - g))
        rows.append(sim.log_values())
    return np.array(rows)


@pytest.mark.parametrize(
    "kw",
    [{}, {"load_transfer": True}, {"substeps": 3}, {"lateral_relaxation": "ground"}],
    ids=["default", "load-transfer", "substeps", "ground-relaxation"],
)
def test_chipmunk_handles_equal_the_public_pymunk_api(kw: dict) -> None:
    """The memory-view handle, the C-function handle and pymunk's public API (the
    ``body_access`` option) give the same trajectory, bit for bit."""
    from planar_sim import body
    from planar_sim import substep as body_substep

    terrain = Terrain(SAND, [SoilPatch(Rectangle(0.1, -5.0, 10.0, 5.0), get_preset("lete-sand"))])
    assert body.memory_access_verified()  # the layout check passed on this pymunk
    handles = {"memory": body.ChipmunkMemoryBody, "functions": body.ChipmunkBody,
               "api": body.PublicBody}
    for access, cls in handles.items():
        sim = Simulator(VEH, SAND, body_access=access)
        assert isinstance(sim._cp, cls) and sim.body_access_used == access
    assert Simulator(VEH, SAND).body_access_used == "memory"  # the default
    assert (Simulator(VEH, SAND)._fused_sub is not None) == body_substep.FUSED_SUBSTEP
    assert Simulator(VEH, SAND, body_access="functions")._fused_sub is None
    memory = _trajectory(terrain, **kw)
    functions = _trajectory(terrain, body_access="functions", **kw)
    public = _trajectory(terrain, body_access="api", **kw)
    np.testing.assert_array_equal(memory, public)
    np.testing.assert_array_equal(functions, public)
    assert np.ptp(memory[:, 0]) > 0.3  # it moved (through the patch)


def test_memory_layout_check_rejects_a_wrong_layout(monkeypatch: pytest.MonkeyPatch) -> None:
    """The layout check can fail: with the velocity offset moved by one float it reports
    False (and the simulator would then use the C functions)."""
    from planar_sim import body

    lib, ffi = body.chipmunk_lib()
    assert body.memory_layout_verified(lib, ffi)
    monkeypatch.setattr(body, "_V", body._V + 1)
    assert not body.memory_layout_verified(lib, ffi)
    assert not body.memory_layout_verified(None, None)


def test_memory_handle_is_not_used_in_a_space_that_sleeps() -> None:
    import pymunk

    from planar_sim import body

    lib, ffi = body.chipmunk_lib()
    space = pymunk.Space()
    space.sleep_time_threshold = 0.5
    b = pymunk.Body(1.0, 1.0)
    space.add(b)
    assert isinstance(body.body_handle(space, b, lib, ffi, True), body.ChipmunkBody)
    space.sleep_time_threshold = math.inf
    assert isinstance(body.body_handle(space, b, lib, ffi, True), body.ChipmunkMemoryBody)


def test_memory_access_falls_back_to_the_c_functions_when_unverified(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """body_access="memory" uses the memory view only once the cached layout check has
    passed; when it fails the simulator uses the C functions (same trajectory)."""
    from planar_sim import body

    monkeypatch.setattr(body, "memory_access_verified", lambda: False)
    sim = Simulator(VEH, SAND, body_access="memory")
    assert isinstance(sim._cp, body.ChipmunkBody) and sim.body_access_used == "functions"


def test_pymunk_is_not_touched_at_import_and_the_layout_check_runs_once() -> None:
    """Importing planar_sim builds no pymunk.Space and runs no layout check; the first
    Simulator runs the check (one throwaway space), later ones reuse it."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import pymunk
        made = []
        class CountingSpace(pymunk.Space):
            def __init__(self, *a, **k):
                made.append(1)
                super().__init__(*a, **k)
        pymunk.Space = CountingSpace
        import planar_sim
        from planar_sim import body
        assert not made, made
        assert body.memory_access_verified.cache_info().currsize == 0
        assert body.chipmunk_lib.cache_info().currsize == 0
        from qprover.terramechanics import Soil
        from qprover.vehicle import VehicleParams
        planar_sim.Simulator(VehicleParams.paper(), Soil.paper_dry_sand())
        assert len(made) == 2, made  # the check's throwaway space and the plant's
        planar_sim.Simulator(VehicleParams.paper(), Soil.paper_dry_sand())
        assert len(made) == 3, made
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


# -- the controller's per-wheel layer ----------------------------------------------------

from qprover.control import kernels  # noqa: E402
from qprover.control.slip_servo import SlipPI  # noqa: E402
from qprover.control.traction import TractionControl  # noqa: E402

four_floats = st.lists(st.floats(-30.0, 30.0), min_size=4, max_size=4)


@settings(max_examples=200, deadline=None)
@given(vx=finite, vy=finite, r=finite, w=four_floats, dl=four_floats, dpp=four_floats)
def test_traction_update_kernel_equals_its_interpreted_form(vx, vy, r, w, dl, dpp) -> None:
    tc = TractionControl(VEH, SAND)
    outs = []
    for fn in (kernels.traction_update, interpreted(kernels.traction_update)):
        arrs = [np.array(dl) * 1e-3, np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4),
                np.zeros(4), np.array(dpp)]
        fn(vx, vy, r, np.array(w), tc._geo, tc._prm, *arrs)
        outs.append(np.array(arrs))
    np.testing.assert_allclose(outs[0], outs[1], rtol=1e-14, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(dp=st.lists(st.floats(-40.0, 40.0), min_size=4, max_size=4),
       sig=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
       s_max=st.sampled_from([0.5, 0.9, 1.0]))
def test_slip_targets_kernel_equals_its_interpreted_form(dp, sig, s_max) -> None:
    tab = TractionControl(VEH, SAND).slip_table
    res = []
    for fn in (kernels.slip_targets, interpreted(kernels.slip_targets)):
        prev, out = np.zeros(4), np.zeros(4)
        capped = fn(np.array(dp), np.array(sig), 6.95, s_max, tab._f_max, tab._inv_h,
                    tab.knots_s, tab.knots_ds, prev, out)
        res.append((capped, out, prev))
    assert res[0][0] == res[1][0]
    np.testing.assert_allclose(res[0][1], res[1][1], rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(res[0][2], np.array(dp))


@settings(max_examples=200, deadline=None)
@given(s_ref=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4), v=four_floats,
       w=st.lists(st.floats(-100.0, 100.0), min_size=4, max_size=4),
       integ=st.lists(st.floats(-5.0, 5.0), min_size=4, max_size=4),
       implicit=st.booleans())
def test_slip_pi_kernel_equals_its_interpreted_form(s_ref, v, w, integ, implicit) -> None:
    pi = SlipPI(discretisation="implicit" if implicit else "forward",
                patch=ContactModel(SAND, VEH.wheel).patch(VEH.normal_load))
    res = []
    for fn in (kernels.slip_pi, interpreted(kernels.slip_pi)):
        arrs = [np.array(integ), np.zeros(4), np.zeros(4), np.zeros(4)]
        fn(np.array(s_ref), np.array(v), np.array(w), pi._prm, *arrs)
        res.append(np.array(arrs))
    np.testing.assert_allclose(res[0], res[1], rtol=1e-14, atol=1e-15)


def test_four_accepts_four_numbers_and_rejects_the_rest() -> None:
    a = np.arange(4.0)
    assert four(a, "x") is a
    assert four([1, 2, 3, 4], "x").dtype == np.float64
    for bad in ([1.0, 2.0], "abcd", np.zeros((2, 2)), [1.0, None, 2.0, 3.0]):
        with pytest.raises(ParameterError, match=r"(?s)x = .*expected 4 finite real numbers"):
            four(bad, "x")


# -- the trajectory controller -------------------------------------------------------------

from qprover import trajectory  # noqa: E402
from qprover.control.tracking import TrackingGains, TrajectoryController  # noqa: E402
from qprover.measurement import Measurement  # noqa: E402


@pytest.mark.parametrize("heading", ["path", "time"])
@pytest.mark.parametrize("name", ["right-bend", "figure-eight", "lane-change"])
def test_compiled_tracking_step_equals_the_interpreted_one(name: str, heading: str) -> None:
    """A measured state wandering around the reference (with a jump that forces the
    projection's scan, and integrator hold on some steps): the same wrench and the same
    internal values from both forms."""
    refs = [trajectory.get(name), trajectory.get(name)]
    ctrls = [TrajectoryController(TrackingGains(), 1000.0, heading, compiled=flag)
             for flag in (True, False)]
    for r in refs:
        r.reset()
    rng = np.random.default_rng(3)
    for k in range(4000):
        t = k * 1e-3
        p = refs[0].sample(t)
        off = 0.3 * math.sin(2.0 * t) + 0.01 * rng.standard_normal()
        jump = 0.8 if k == 2500 else 0.0
        m = Measurement(t=t, x=p.x - off * math.sin(p.psi) + jump, y=p.y + off * math.cos(p.psi),
                        psi=p.psi + 0.2 * math.sin(3.0 * t), vx=p.v + 0.1 * math.cos(t),
                        vy=0.05 * math.sin(t), yaw_rate=0.3 * math.cos(2.0 * t),
                        wheel_speeds=np.zeros(4))
        hold = k % 7 == 0
        a = ctrls[0].step(t, m, refs[0], hold)
        b = ctrls[1].step(t, m, refs[1], hold)
        assert a == pytest.approx(b, rel=1e-12, abs=1e-10), k
    names = ["int_e_v", "int_e_psi", "e_v", "e_psi", "e_psi_dot", "d", "psi_tilde", "v_ref",
             "s_arc"]
    for n in names:
        assert getattr(ctrls[0], n) == pytest.approx(getattr(ctrls[1], n), rel=1e-12,
                                                     abs=1e-12), n
    assert refs[0].projector.fallbacks == refs[1].projector.fallbacks
    assert refs[0].compiled is not None


@settings(max_examples=100, deadline=None)
@given(u=finite, w=finite, r=finite, psi=st.floats(-4.0, 4.0), torque=st.floats(-5.0, 5.0))
def test_plant_substep_kernel_equals_its_interpreted_form(u, w, r, psi, torque) -> None:
    from planar_sim.wheel_kernel import plant_substep

    consts, geo, prm, st_ = _wheel_inputs(u, 3.0 * u, 0.001, 0.0)
    # tight bounds: the checks fire too
    body = BodyPrm.pack(h=1e-3, m=18.0, i_z=1.52, v2_max=2.0**2, r_max=3.0)
    gam = (torque, 0.3 * torque, -torque, 1.0)
    c, s = math.cos(psi), math.sin(psi)
    a = plant_substep(consts, geo, prm, body, u, w, r, c, s, gam, st_,
                      np.zeros((len(WheelState), 4)))
    b = interpreted(plant_substep)(consts, geo, prm, body, u, w, r, c, s, gam, st_,
                              np.zeros((len(WheelState), 4)))
    assert a[5] == b[5]
    np.testing.assert_allclose(a[:5], b[:5], rtol=1e-13, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(x=st.one_of(st.floats(0.0, 2e-3), st.floats(0.0, 50.0)))
def test_shear_fraction_matches_its_closed_form_and_its_interpreted_form(x: float) -> None:
    """The one Eq. 5 kernel, g(x) = 1 - (1 - e^-x)/x and g'(x), compiled, against its
    interpreted form (bit for bit) and against independent forms: the closed form in
    exp (x >= 1e-2) or a 12-term Taylor series summed exactly (x < 1e-2)."""
    from fractions import Fraction

    from qprover.physics import SERIES_X, shear_fraction

    g, gd = shear_fraction(x)
    assert (g, gd) == interpreted(shear_fraction)(x)
    if x >= 1e-2:
        e = math.exp(-x)
        assert g == pytest.approx(1.0 - (1.0 - e) / x, rel=1e-12)
        assert gd == pytest.approx((1.0 - e * (1.0 + x)) / (x * x), rel=1e-10)
    else:
        # g = sum_{k>=1} (-1)^(k+1) x^k / (k+1)!,  g' = sum_{k>=1} (-1)^(k+1) k x^(k-1) / (k+1)!
        fx = Fraction(x)
        fact = [math.factorial(k + 1) for k in range(13)]
        g_ref = sum((-1) ** (k + 1) * fx**k / fact[k] for k in range(1, 13))
        gd_ref = sum((-1) ** (k + 1) * k * fx ** (k - 1) / fact[k] for k in range(1, 13))
        # the series branch is exact to rounding; above SERIES_X the expm1 form loses
        # about eps / x to cancellation (g) and 2 eps / x (g')
        series = x < SERIES_X
        assert g == pytest.approx(float(g_ref), rel=1e-14 if series else 1e-12, abs=1e-300)
        assert gd == pytest.approx(float(gd_ref), rel=1e-12 if series else 1e-9, abs=1e-15)


# -- the allocation QP's cells ------------------------------------------------------------

from qprover.allocation import cells  # noqa: E402
from qprover.allocation.problem import AllocationQP  # noqa: E402

_cell_code = st.integers(-1, 1)
_bound = st.floats(-60.0, 60.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.tuples(_cell_code, _cell_code, _cell_code, _cell_code),
       st.lists(st.tuples(_bound, _bound), min_size=4, max_size=4),
       st.floats(-200.0, 200.0), st.floats(-60.0, 60.0), st.integers(1, 12),
       st.booleans())
def test_cell_walk_kernel_equals_its_interpreted_form(start, boxes, f_x, m_psi, max_walk,
                                                      enumerate_all) -> None:
    p = AllocationQP.for_vehicle(VEH, (1.0, 3.0))
    lo = np.array([min(b) for b in boxes])
    hi = np.array([max(b) for b in boxes])
    c_r, c_l = p.side_targets(f_x, m_psi)
    out = []
    for fn in (cells.walk_cells, interpreted(cells.walk_cells)):
        cell = np.full(4, cells.NO_CELL, dtype=np.int64)
        x = np.full(4, np.nan)
        res = fn(p.alpha, p.beta, p.regularization, c_r, c_l, lo, hi, *start, max_walk,
                 enumerate_all, cell, x)
        out.append((res, cell.tolist(), x.tolist()))
    assert out[0][0] == out[1][0] and out[0][1] == out[1][1]
    np.testing.assert_array_equal(out[0][2], out[1][2])


@pytest.mark.parametrize("stack", ["model-based/pinv", "model-based/qp"])
def test_fused_stack_front_equals_the_layers_called_one_by_one(stack: str) -> None:
    """The model-based stack's fused front (kernels.stack_front: tracking step and
    traction estimates in one call) against the stack with the interpreted trajectory
    controller, whose layers are called one by one: the same torques and estimates."""
    from qprover import control

    stacks = [control.get(stack, VEH, SAND, trajectory.get("figure-eight")) for _ in (0, 1)]
    stacks[1].tracking.compiled = False
    rng = np.random.default_rng(7)
    for k in range(3000):
        t = k * 1e-3
        p = stacks[0].reference.sample(t)
        off = 0.2 * math.sin(2.0 * t)
        m = Measurement(t=t, x=p.x - off * math.sin(p.psi), y=p.y + off * math.cos(p.psi),
                        psi=p.psi + 0.1 * math.sin(3.0 * t), vx=p.v + 0.1 * math.cos(t),
                        vy=0.05 * math.sin(t), yaw_rate=0.3 * math.cos(2.0 * t),
                        wheel_speeds=(p.v / VEH.radius) * (1.0 + 0.2 * rng.random(4)))
        a, b = (s.step(t, m) for s in stacks)
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, err_msg=str(k))
    for name in ("F_l", "lower", "upper", "sigma", "v_x", "d_l", "s_ref"):
        np.testing.assert_allclose(getattr(stacks[0].traction, name),
                                   getattr(stacks[1].traction, name), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(stacks[0].tracking.values, stacks[1].tracking.values,
                               rtol=1e-9, atol=1e-12)


def test_state_blocks_hold_the_named_arrays() -> None:
    """TractionControl.state and SlipPI.state: each named array is a view of the row
    that kernels.TRACTION_ROWS / SERVO_ROWS give it, the row the kernels' layouts
    TractionRow / ServoRow name (the fused kernels rely on it), and stays so after
    reset()."""
    def address(a: np.ndarray) -> int:
        return int(a.__array_interface__["data"][0])

    tc = TractionControl(VEH, SAND)
    servo = SlipPI()
    for _ in range(2):
        for k, name in enumerate(kernels.TRACTION_ROWS):
            assert kernels.TractionRow[name.upper()] == k  # the layout names the same row
            arr = getattr(tc, name)
            assert arr.base is tc.state and address(arr) == address(tc.state[k]), name
        for k, name in enumerate(kernels.SERVO_ROWS):
            assert kernels.ServoRow[name.upper()] == k
            arr = servo._sat if name == "saturated" else getattr(servo, name)
            assert arr.base is servo.state and address(arr) == address(servo.state[k]), name
        tc.reset()
        servo.reset()


# ---------------------------------------------------------------------------------------
# Compiled entry points (qprover.compiled.entry_point): the same numbers as the dispatcher
# ---------------------------------------------------------------------------------------


#: The entry-point tests are about compiled code; numba off there is none to check.
needs_jit = pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")),
                               reason="entry points of compiled kernels: numba is off")


@needs_jit
@pytest.mark.parametrize("stack, scenario", [("model-based/qp", "paper-right-bend"),
                                             ("predictive/qp", "paper-right-bend"),
                                             ("model-based/pinv", "lane-change-wong-reece")])
def test_entry_points_give_the_dispatchers_run_bit_for_bit(monkeypatch, stack, scenario):
    import qprover.compiled as compiled
    from planar_sim.runner import build_closed_loop
    from planar_sim.scenario import load_scenario
    from planar_sim.wheel_kernel import plant_substep

    sc = load_scenario(scenario, ["duration_s=1.5"])
    fast_loop = build_closed_loop(sc, stack)
    assert fast_loop.simulator._plant_substep is not plant_substep  # an entry
    fast = fast_loop.run()
    monkeypatch.setattr(compiled, "FAST_ENTRY", False)
    slow_loop = build_closed_loop(sc, stack)
    assert slow_loop.simulator._plant_substep is plant_substep  # the dispatcher
    slow = slow_loop.run()
    assert fast.columns == slow.columns
    keep = [j for j, c in enumerate(fast.columns) if not c.endswith("_time_s")]  # clocks
    assert np.array_equal(fast.data[:, keep], slow.data[:, keep], equal_nan=True)


@needs_jit
def test_entry_point_refuses_a_wrong_type_and_falls_back_without_numba():
    from planar_sim.wheel_kernel import log_pose
    from qprover.compiled import entry_point

    row = np.zeros(8)
    ep = entry_point(log_pose, row, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert ep is not log_pose  # an entry, not the dispatcher
    ep(row, 1, 1, 2.0, 3.0, 4.0, 5.0, 6.0)  # an int where a float64 goes converts
    assert row.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0]
    with pytest.raises(TypeError):
        ep(np.zeros(8, dtype=np.float32), 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(TypeError):
        ep(row, 0, "x", 0.0, 0.0, 0.0, 0.0, 0.0)
    plain = interpreted(log_pose)  # no .compile (as under NUMBA_DISABLE_JIT): itself comes back
    assert entry_point(plain, row, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) is plain


def test_four_copies_a_strided_view_for_the_kernels():
    base = np.arange(8.0)
    view = base[::2]
    out = four(view, "x")
    assert out.flags.c_contiguous and np.array_equal(out, [0.0, 2.0, 4.0, 6.0])
    assert out is not view


@settings(max_examples=60, deadline=None)
@given(n=st.floats(0.5, 1.5), k_phi=st.floats(2e5, 3e6), c=st.floats(0.0, 3000.0),
       phi=st.floats(0.3, 0.8), K=st.floats(0.004, 0.04), Fn=st.floats(5.0, 80.0),
       pieces=st.sampled_from([1, 7, 64, 1024]))
def test_slip_table_knots_are_the_patch_inversion_bit_for_bit(n, k_phi, c, phi, K, Fn, pieces):
    """The compiled knots of SlipTable against ContactPatch.slip_for_traction and
    traction_slope called knot by knot (the table's interpreted construction)."""
    from hypothesis import assume

    from qprover.control.traction import SlipTable
    from qprover.terramechanics import Wheel

    soil = Soil.from_bekker(n=n, k_c=1e3, k_phi=k_phi, c=c, phi=phi, K=K)
    try:
        patch = ContactModel(soil, Wheel.paper()).patch(Fn)
    except ParameterError:  # a load that sinks the wheel past its radius
        assume(False)
    tab = SlipTable(patch, pieces)
    h = patch.F_tmax / pieces
    s = [patch.slip_for_traction(i * h) for i in range(pieces)] + [1.0]
    assert tab.knots_s.tolist() == s
    assert tab.knots_ds.tolist() == [h / patch.traction_slope(x) for x in s]


@settings(max_examples=150, deadline=None)
@given(length=st.floats(1e-3, 6.0), k0=st.floats(-4.0, 4.0), k1=st.floats(-4.0, 4.0),
       psi0=st.floats(-7.0, 7.0))
def test_clothoid_knots_kernel_equals_its_interpreted_form(length, k0, k1, psi0) -> None:
    """The clothoid's knot table, compiled, against its interpreted form, bit for bit,
    and against a direct composite Simpson integration of the heading (independent,
    to 1e-9 m)."""
    from qprover.trajectory.geometry import (
        _GL_NODE_ARRAY,
        _GL_WEIGHT_ARRAY,
        Clothoid,
        clothoid_knots,
    )

    c = Clothoid(length, k0, k1, 0.3, -0.2, psi0)
    args = (0.3, -0.2, psi0, c.k0, c.dk, c._h, c._n, _GL_NODE_ARRAY, _GL_WEIGHT_ARRAY)
    kx, ky = clothoid_knots(*args)
    px, py = interpreted(clothoid_knots)(*args)
    assert kx.tolist() == px.tolist() and ky.tolist() == py.tolist()
    assert kx.tolist() == c._kx
    u = np.linspace(0.0, length, 4001)
    psi = psi0 + u * (c.k0 + 0.5 * c.dk * u)
    from scipy.integrate import simpson

    assert abs(0.3 + simpson(np.cos(psi), x=u) - kx[-1]) < 1e-9
    assert abs(-0.2 + simpson(np.sin(psi), x=u) - ky[-1]) < 1e-9


def test_put_writes_a_record_at_its_offset() -> None:
    """compiled.put, compiled and interpreted: the values in order from ``start``, the
    rest of the row untouched."""
    from qprover.compiled import put

    for fn in (put, interpreted(put)):
        row = np.full(6, -1.0)
        fn(row, 2, (1.5, -2.0, 3.25))
        np.testing.assert_array_equal(row, [-1.0, -1.0, 1.5, -2.0, 3.25, -1.0])
