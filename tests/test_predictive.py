"""The predictive stacks (issue 16): the MPC's QP against cvxpy, the prediction model
against the plant, the fallback path, determinism and input validation."""

from __future__ import annotations

import math

import numpy as np
import osqp
import pytest

from qprover import control
from qprover.control.predictive import PredictiveStack
from qprover.errors import ParameterError
from qprover.predictive.model import IX_U, IX_WL, IX_WR, NU, NX, ModelPrm, model_step, rollout
from qprover.predictive.mpc import (
    CondensedStructure,
    SparseStructure,
    fill_condensed,
    fill_sparse,
    state_pattern,
)

cp = pytest.importorskip("cvxpy")


# ---------------------------------------------------------------------------------------
# The QP against cvxpy
# ---------------------------------------------------------------------------------------


def _random_instance(rng: np.random.Generator, N: int) -> dict[str, np.ndarray]:
    """Linearised dynamics, nominal errors and bounds of a plausible size."""
    As = np.zeros((N, NX, NX))
    Bs = np.zeros((N, NX, NU))
    pi, pj = state_pattern()
    for k in range(N):
        A = np.eye(NX)
        A[pi, pj] += 0.05 * rng.standard_normal(pi.size)
        As[k] = A
        Bs[k] = 0.01 * rng.standard_normal((NX, NU))
    nodes = np.zeros((N + 1, 9))
    nodes[:, 2] = rng.uniform(-math.pi, math.pi, N + 1)  # path headings
    nodes[:, 5:9] = 0.3 * rng.standard_normal((N + 1, 4))  # nominal errors
    ubar = rng.uniform(-10.0, 10.0, (N, NU))
    lower = np.array([-20.0, -15.0])
    upper = np.array([8.0, 12.0])
    ubar = np.clip(ubar, lower, upper)
    dp_prev = rng.uniform(-5.0, 5.0, NU)
    wts = np.array([400.0, 20.0, 20.0, 5.0, 1e-3, 2e-2, 5.0, 0.0, 5.0])
    return dict(As=As, Bs=Bs, nodes=nodes, ubar=ubar, lower=lower, upper=upper,
                dp_prev=dp_prev, wts=wts)


def _cvxpy_plan(inst: dict[str, np.ndarray]) -> tuple[np.ndarray, float]:
    """The same QP written out in states and inputs with cvxpy (an independent
    transcription of the cost of ``docs/control.md``)."""
    As, Bs, nodes, ubar = inst["As"], inst["Bs"], inst["nodes"], inst["ubar"]
    q_d, q_psi, q_v, q_s, r_f, r_du, term = inst["wts"][:7]
    N = ubar.shape[0]
    dx = cp.Variable((N + 1, NX))
    du = cp.Variable((N, NU))
    cons = [dx[0] == 0]
    for k in range(N):
        cons.append(dx[k + 1] == As[k] @ dx[k] + Bs[k] @ du[k])
    cons += [du >= inst["lower"] - ubar, du <= inst["upper"] - ubar]
    cost = 0
    for k in range(1, N + 1):
        f = term if k == N else 1.0
        psi = nodes[k, 2]
        n = np.array([-math.sin(psi), math.cos(psi)])
        t = np.array([math.cos(psi), math.sin(psi)])
        cost += f * (q_d * cp.square(nodes[k, 5] + n @ dx[k, :2])
                     + q_psi * cp.square(nodes[k, 6] + dx[k, 2])
                     + q_v * cp.square(nodes[k, 7] + dx[k, 3])
                     + q_s * cp.square(nodes[k, 8] + t @ dx[k, :2]))
    u = ubar + du
    cost += r_f * cp.sum_squares(u)
    cost += r_du * cp.sum_squares(u[0] - inst["dp_prev"])
    cost += r_du * cp.sum_squares(u[1:] - u[:-1])
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return np.asarray(du.value), float(prob.value)


_STRICT = dict(eps_abs=1e-12, eps_rel=1e-12, polishing=True, max_iter=200000,
               verbose=False, adaptive_rho_interval=25)


def _filled(form: str, inst: dict[str, np.ndarray], init: float
            ) -> tuple[SparseStructure | CondensedStructure, np.ndarray, np.ndarray,
                       np.ndarray, np.ndarray, np.ndarray]:
    """The QP of one instance in one form, filled by its kernel into arrays (and work
    arrays) that start at ``init``: ``(structure, Pv, q, Av, lo, hi)``. The condensed A,
    the identity, is set at construction, not filled: it starts at ones."""
    N = inst["ubar"].shape[0]
    st: SparseStructure | CondensedStructure = (
        SparseStructure(N) if form == "sparse" else CondensedStructure(N))
    Pv, Av = np.full(st.nP, init), np.full(st.nA, init)
    q, lo, hi = np.full(st.n, init), np.full(st.m, init), np.full(st.m, init)
    if isinstance(st, SparseStructure):
        fill_sparse(inst["As"], inst["Bs"], inst["nodes"], inst["ubar"], inst["lower"],
                    inst["upper"], inst["dp_prev"], inst["wts"], st.pi, st.pj, Pv, q, Av,
                    lo, hi)
    else:
        Av = np.ones(st.nA)
        fill_condensed(inst["As"], inst["Bs"], inst["nodes"], inst["ubar"], inst["lower"],
                       inst["upper"], inst["dp_prev"], inst["wts"],
                       np.full((NX, N * NU), init), np.full((4, N * NU), init),
                       np.full((N * NU, N * NU), init), Pv, q, lo, hi)
    return st, Pv, q, Av, lo, hi


def _osqp_plan(form: str, inst: dict[str, np.ndarray]) -> np.ndarray:
    N = inst["ubar"].shape[0]
    st, Pv, q, Av, lo, hi = _filled(form, inst, 0.0)
    P = st.P.copy()
    P.data = Pv[st.P_perm]
    A = st.A.copy()
    A.data = Av[st.A_perm]
    solver = osqp.OSQP()
    solver.setup(P, q, A, lo, hi, **_STRICT)
    res = solver.solve(raise_error=False)
    assert res.info.status_val == 1, res.info.status
    return np.asarray(res.x[st.off_u:]).reshape(N, NU)


@pytest.mark.parametrize("form", ["condensed", "sparse"])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_qp_matches_cvxpy(form: str, seed: int) -> None:
    """Both QP forms have cvxpy's optimum to 1e-6 N on random instances (some bounds
    active)."""
    inst = _random_instance(np.random.default_rng(seed), N=8)
    ref, _ = _cvxpy_plan(inst)
    plan = _osqp_plan(form, inst)
    assert np.max(np.abs(plan - ref)) < 1e-6


@pytest.mark.parametrize("form", ["condensed", "sparse"])
def test_the_fill_kernels_write_every_value(form: str) -> None:
    """Each fill writes every value of the QP it refreshes: from arrays of NaN it gives
    the same P, q, A, l, u as from arrays of ones (the stack allocates them once and
    refreshes them in place at every solve, so a value left unwritten would be stale)."""
    inst = _random_instance(np.random.default_rng(5), N=6)
    filled = [np.concatenate(_filled(form, inst, init)[1:]) for init in (np.nan, 1.0)]
    assert np.all(np.isfinite(filled[0]))
    np.testing.assert_array_equal(filled[0], filled[1])


# ---------------------------------------------------------------------------------------
# The prediction model against the plant
# ---------------------------------------------------------------------------------------

planar_sim = pytest.importorskip("planar_sim")


@pytest.fixture(scope="module")
def bend_run():  # type: ignore[no-untyped-def]
    from planar_sim.runner import run_scenario
    from planar_sim.scenario import load_scenario

    return run_scenario(load_scenario("paper-right-bend", ["duration_s=4.0"]),
                        "model-based/qp")


def test_prediction_model_against_the_plant(bend_run) -> None:  # type: ignore[no-untyped-def]
    """Over one horizon (1 s) from the plant's state, driven by the drawbar pulls the
    model-based stack commanded, the model stays within 0.10 m and 0.10 rad of the plant
    through the paper's bend (measured: 0.021 m and 0.063 rad at worst, docs/control.md)."""
    r = bend_run
    stack = PredictiveStack()
    h, N = stack.model_dt, stack.N
    per = round(h / (r["t"][1] - r["t"][0]))
    d_ls = stack.traction.patch.d_ls
    R = stack.vehicle.radius
    DP = r.wheels("ctrl_DP")
    worst_pos = worst_psi = 0.0
    for t0 in np.arange(0.5, 2.95, 0.1):
        i0 = round(t0 * 1000)
        x0 = np.array([r["x"][i0], r["y"][i0], r["psi"][i0], r["vx"][i0], r["vy"][i0],
                       r["yaw_rate"][i0], *(r[f"d_l_{j}"][i0] / d_ls for j in range(1, 5)),
                       0.0, 0.0])
        x0[IX_WR] = R * r["omega_1"][i0]
        x0[IX_WL] = R * r["omega_4"][i0]
        dps = np.array([[DP[i0 + k * per:i0 + (k + 1) * per, 0].mean(),
                         DP[i0 + k * per:i0 + (k + 1) * per, 3].mean()] for k in range(N)])
        xs = np.zeros((N + 1, NX))
        rollout(stack.prm, stack.geo, h, stack.substeps, x0, dps, np.ones(2), xs)
        idx = [i0 + k * per for k in range(N + 1)]
        worst_pos = max(worst_pos, float(np.max(np.hypot(xs[:, 0] - r["x"][idx],
                                                          xs[:, 1] - r["y"][idx]))))
        worst_psi = max(worst_psi, float(np.max(np.abs(xs[:, 2] - r["psi"][idx]))))
    assert worst_pos < 0.10
    assert worst_psi < 0.10


@pytest.mark.parametrize("u", [0.5, 1.0, 1.7])
def test_model_step_is_continuous_at_the_torque_limit(u: float) -> None:
    """The ideal servo's step and the torque-limited one meet where the torque the ideal
    step needs reaches the limit: the rim speed after one sub-step is continuous in the
    target slip (docs/control.md). The torque of the ideal step once left out the change
    of traction over the step, and the rim speed then fell by about half of its step
    where the limit was reached."""
    stack = PredictiveStack()
    x = np.zeros(NX)
    x[IX_U] = u
    x[IX_WR] = x[IX_WL] = u  # rolling
    s_grid = np.linspace(0.0, 0.9, 9001)
    w_next = np.empty(s_grid.size)
    out = np.empty(NX)
    h = stack.model_dt / stack.substeps
    for i, s in enumerate(s_grid):
        model_step(stack.prm, stack.geo, h, 1, x, np.array([s, s]), np.ones(2), out)
        w_next[i] = out[IX_WR]
    steps = np.abs(np.diff(w_next))
    assert np.ptp(w_next) > 0.05  # the scan reaches the limit: the step saturates
    assert w_next[-1] == pytest.approx(w_next[-2], abs=1e-12)  # at the limit, flat
    assert steps.max() < 10.0 * np.median(steps[steps > 0]) + 1e-9


# ---------------------------------------------------------------------------------------
# Closed loop: fallback, determinism
# ---------------------------------------------------------------------------------------


def _run(stack: str, duration: float = 2.5, **options):  # type: ignore[no-untyped-def]
    from planar_sim.runner import build_closed_loop
    from planar_sim.scenario import load_scenario, parse_scenario

    d = load_scenario("paper-right-bend", [f"duration_s={duration}"]).model_dump()
    d["controller"]["options"].update(options)
    loop = build_closed_loop(parse_scenario(d, "test"), stack)
    return loop, loop.run()


def test_the_log_gives_the_wrench_asked_of_the_wheels() -> None:
    """ctrl_F_X, ctrl_M_psi are the plan's wrench while it acts (what the allocator
    delivers when unsaturated) and the paper's law's otherwise (law_F_X, law_M_psi)."""
    from qprover.vehicle import VehicleParams

    _, res = _run("predictive/pinv", 1.5)
    V = VehicleParams.paper()
    F = np.column_stack([res["ctrl_F_X"], res["ctrl_M_psi"]])
    delivered = res.wheels("ctrl_DP") @ V.A_t.T + res.wheels("ctrl_F_l") @ V.A_l.T
    free = res["ctrl_saturated"] == 0.0
    assert free.sum() > 100
    assert np.allclose(delivered[free], F[free], rtol=1e-9, atol=1e-9)
    law = np.column_stack([res["ctrl_law_F_X"], res["ctrl_law_M_psi"]])
    active = res["ctrl_mpc_active"] == 1.0
    assert active.sum() > 100 and not np.allclose(F[active], law[active])
    assert np.array_equal(F[~active], law[~active])


def test_fallback_is_the_papers_law() -> None:
    """An MPC that never converges (one OSQP iteration) falls back to the paper's law at
    every solve, counts each, and the closed loop is then that of model-based/qp."""
    loop, res = _run("predictive/qp", 1.5, osqp_settings={"max_iter": 1}, stall_guard=0.0,
                     low_speed_allocator_options=None)
    c = loop.controller
    assert c.mpc_solves == 75
    assert c.mpc_fallback_count == c.mpc_solves
    assert res["ctrl_mpc_fallback_count"][-1] == c.mpc_solves
    _, ref = _run("model-based/qp", 1.5)
    np.testing.assert_allclose(res.wheels("torque"), ref.wheels("torque"), rtol=0, atol=1e-12)


def test_fallback_on_an_exception() -> None:
    """A solver that raises is a counted fallback, and the loop goes on."""
    stack = control.get("predictive/qp")

    def boom(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise RuntimeError("solver exploded")

    stack._solve_once = boom  # type: ignore[method-assign]
    from qprover.measurement import Measurement

    m = Measurement(t=0.0, x=0.0, y=0.0, psi=0.0, vx=0.5, vy=0.0, yaw_rate=0.0,
                    wheel_speeds=np.full(4, 5.0))
    for i in range(45):
        tq = stack.step(i * 1e-3, m)
        assert np.all(np.isfinite(tq))
    assert stack.mpc_fallback_count == 3
    assert "solver exploded" in stack.diagnostics["mpc_status"]


def test_a_failed_osqp_set_up_is_counted_named_and_silent(capfd) -> None:  # type: ignore[no-untyped-def]
    """OSQP refuses the settings at every set-up during the run: each MPC period falls
    back to the paper's law, is counted, and names OSQP's error; nothing reaches the
    terminal (OSQP itself prints "ERROR in validate_settings"). (Given to the
    constructor, such settings are refused there: the next test. Here they are put in
    after it, to reach the run-time path.)"""
    from planar_sim.runner import build_closed_loop
    from planar_sim.scenario import load_scenario

    loop = build_closed_loop(load_scenario("paper-right-bend", ["duration_s=0.2"]),
                             "predictive/qp")
    c = loop.controller
    c.osqp_settings["rho"] = -1.0
    res = loop.run()
    assert not res.partial
    assert c.mpc_fallback_count == 10  # every 20 ms for 0.2 s
    # and the run's metrics say so (they once gave only the allocator's fallbacks, 0 here)
    assert res.metrics.mpc_fallback_count == 10
    assert res.metrics.fallback_count == 0
    assert c.diagnostics["mpc_status"] == "exception: OSQPException OSQP_SETTINGS_VALIDATION_ERROR"
    out, err = capfd.readouterr()
    assert "ERROR" not in out + err


@pytest.mark.parametrize(("settings", "why"), [
    ({"eps_ab": 1e-4}, r"OSQP has no setting 'eps_ab' \(did you mean 'eps_abs'\?\)$"),
    ({"eps_abs": 1e-4, "zzz": 1}, r"\{'zzz': 1\}: OSQP has no setting 'zzz'$"),  # alone
    ({"rho": -1.0}, "OSQP_SETTINGS_VALIDATION_ERROR"),
    ({"max_iter": 0}, "OSQP_SETTINGS_VALIDATION_ERROR"),
    ({"eps_abs": "a"}, "a value of the wrong type"),
])
def test_osqp_settings_that_osqp_refuses_are_refused_at_construction(
        capfd, settings: dict, why: str) -> None:  # type: ignore[no-untyped-def, type-arg]
    """A misspelt or invalid OSQP setting is a ParameterError naming the field and the
    settings, not 50 counted fallbacks per second of a run that then follows the
    paper's law (what a typo gave before); OSQP's own message stays off the terminal."""
    with pytest.raises(ParameterError, match=r"PredictiveStack\.osqp_settings = .*" + why):
        control.get("predictive/qp", osqp_settings=settings)
    out, err = capfd.readouterr()
    assert "ERROR" not in out + err
    assert control.get("predictive/qp", osqp_settings={"eps_abs": 1e-4}
                       ).osqp_settings["eps_abs"] == 1e-4


def test_deterministic_and_reset() -> None:
    """Two runs, and a run after reset, give bit-identical logs."""
    loop, a = _run("predictive/qp", 2.5)
    _, b = _run("predictive/qp", 2.5)
    keep = [i for i, name in enumerate(a.columns) if not name.endswith("time_s")]  # wall
    np.testing.assert_array_equal(a.data[:, keep], b.data[:, keep])
    c = loop.run()
    np.testing.assert_array_equal(a.data[:, keep], c.data[:, keep])
    assert loop.controller.mpc_fallback_count == 0
    assert a.metrics.mpc_fallback_count == 0


# ---------------------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------------------


def test_stall_recovery_default() -> None:
    """With a weighted allocator the guard's recovery is on by default; None turns it off;
    the pseudo-inverse has no weights and no recovery."""
    assert control.get("predictive/qp").low_speed_allocator is not None
    assert control.get("predictive/qp", low_speed_allocator_options=None
                       ).low_speed_allocator is None
    assert control.get("predictive/pinv").low_speed_allocator is None
    # False says the same from a scenario file, which cannot write None
    assert control.get("predictive/qp", low_speed_allocator_options=False
                       ).low_speed_allocator is None
    for bad in ([3.0, 1.0], "off", True):
        with pytest.raises(ParameterError, match=r"low_speed_allocator_options = .*a dict"):
            control.get("predictive/qp", low_speed_allocator_options=bad)


def test_a_scenario_turns_the_stall_recovery_off_with_false() -> None:
    """``controller.options.low_speed_allocator_options = false`` in a scenario runs the
    stack as None does from Python: the same log to the bit."""
    from planar_sim.runner import build_closed_loop
    from planar_sim.scenario import load_scenario

    sc = load_scenario("paper-right-bend", [
        "duration_s=1.0", "controller.stack='predictive/qp'",
        "controller.options.low_speed_allocator_options=false"])
    a = build_closed_loop(sc)
    assert a.controller.low_speed_allocator is None
    _, b = _run("predictive/qp", 1.0, low_speed_allocator_options=None)
    ra = a.run()
    keep = [i for i, name in enumerate(ra.columns) if not name.endswith("time_s")]
    np.testing.assert_array_equal(ra.data[:, keep], b.data[:, keep])


def test_registered() -> None:
    names = control.available()
    assert "predictive/qp" in names and "predictive/pinv" in names
    s = control.get("predictive/qp")
    assert s.name == "predictive/qp"
    with pytest.raises(ParameterError, match="allocator"):
        control.get("predictive/nope")


@pytest.mark.parametrize(
    ("options", "named"),
    [
        ({"horizon_s": -1.0}, "horizon_s"),
        ({"horizon_s": 1.01}, "horizon_s"),
        ({"horizon_s": 0.04}, "horizon_s"),
        ({"model_dt": 0.0}, "model_dt"),
        ({"mpc_rate_hz": 30.0}, "mpc_rate_hz"),
        ({"mpc_rate_hz": 2000.0}, "mpc_rate_hz"),
        ({"mpc_rate_hz": math.nan}, "mpc_rate_hz"),
        ({"weights": {"cross_track": -1.0}}, "weights.cross_track"),
        ({"weights": {"cross_track": 0.0}}, "weights.cross_track"),
        ({"weights": {"terminal": 0.0}}, "weights.terminal"),
        ({"weights": {"terminal": -1.0}}, "weights.terminal"),
        ({"weights": {"heading": math.inf}}, "weights.heading"),
        ({"weights": {"bogus": 1.0}}, "weights.bogus"),
        ({"weights": [1.0]}, "weights"),
        ({"formulation": "dense"}, "formulation"),
        ({"iterations": 0}, "iterations"),
        ({"substeps": 1.5}, "substeps"),
        ({"speed_planning": "yes"}, "speed_planning"),
        ({"servo_tau": 0.0}, "servo_tau"),
        ({"stall_guard": -0.1}, "stall_guard"),
        ({"stall_guard_release": 0.3}, "stall_guard_release"),  # below stall_guard
        ({"stall_guard_release": math.nan}, "stall_guard_release"),
        ({"stall_guard": 0.5, "stall_guard_release": 0.45}, "stall_guard_release"),
        ({"plan_hold": "cubic"}, "plan_hold = 'cubic': expected one of"),
        ({"model_dt": 0.25}, "model_dt"),  # at most 0.2 s
        ({"horizon_s": 6.0}, "horizon_s"),  # at most 5 s (150 whole steps)
        ({"stall_guard": 5.5}, "stall_guard"),  # at most 5 m/s
        ({"substeps": 0}, "substeps"),
        ({"substeps": 51}, "substeps"),
        ({"stall_guard_release": 10.5}, "stall_guard_release"),  # at most 10 m/s
        ({"servo_tau": 1.5}, "servo_tau"),  # at most 1 s
    ],
)
def test_bad_options_name_the_option(options: dict, named: str) -> None:
    with pytest.raises(ParameterError, match=named.replace(".", r"\.")):
        control.get("predictive/qp", **options)


def test_the_defaults_are_the_documented_ones() -> None:
    """The defaults that docs/control.md states: the weights, a 1 s horizon of 25 steps
    of 40 ms at 50 Hz, a 5 ms servo, the guard at 0.4 m/s released at 0.45 m/s, and a
    lateral acceleration limit of 0.9 of 4 mu_ls F_n / m (5.4 m/s^2 on the paper's sand,
    from Table I by hand: mu_ls F_n = 27.05 N per wheel, m = 18 kg)."""
    s = PredictiveStack()
    assert s.weights == {"cross_track": 800.0, "heading": 50.0, "speed": 40.0,
                         "along_track": 5.0, "force": 1e-4, "rate": 0.03,
                         "terminal": 20.0}
    assert (s.horizon_s, s.model_dt, s.N, s.mpc_rate_hz) == (1.0, 0.04, 25, 50.0)
    assert s.servo_tau == 0.005
    assert (s.stall_guard, s.stall_guard_release) == (0.4, pytest.approx(0.45))
    assert s.lateral_accel_limit == pytest.approx(0.9 * 4.0 * 27.052 / 18.0, rel=1e-4)
    assert s.lateral_accel_limit == pytest.approx(5.41, abs=0.005)
    assert (s.formulation, s.plan_hold, s.iterations) == ("condensed", "zero", 1)
    assert (s.speed_planning, s.merge_allocation) == (False, False)
    # the guard's recovery, a forward-force priority below low_speed, is on by default
    # with the weighted allocators: there low_speed is 0.3 m/s
    qp = control.get("predictive/qp")
    assert qp.low_speed == 0.3
    assert qp.low_speed_allocator.weights == (3.0, pytest.approx(1.0 / qp.vehicle.b))
    # the model's plastic limit of d_l: the traction layer's lateral_cap (5) times d_ls
    assert s.prm[ModelPrm.D_MAX] == pytest.approx(5.0 * 0.0115)
    assert s.prm[ModelPrm.MU_FN] == pytest.approx(27.052, rel=1e-4)  # mu_ls F_n [N]
    assert s.name == "predictive/pinv" and s.low_speed_allocator is None


def test_a_low_guard_still_guards() -> None:
    """A guard of 0.05 m/s takes over from a rover at rest while the reference moves."""
    from qprover.measurement import Measurement

    stack = control.get("predictive/qp", stall_guard=0.05)
    m = Measurement(t=1.0, x=0.0, y=0.0, psi=0.0, vx=0.0, vy=0.0, yaw_rate=0.0,
                    wheel_speeds=np.zeros(4))
    stack.step(1.0, m)
    assert stack.diagnostics["mpc_guarded"] and stack.guard_engagements == 1


@pytest.mark.parametrize("options", [{"substeps": 1}, {"substeps": 50},
                                     {"horizon_s": 0.08}, {"model_dt": 0.2, "horizon_s": 5.0},
                                     {"stall_guard": 5.0, "stall_guard_release": 5.0},
                                     {"mpc_rate_hz": 0.05}, {"lateral_accel_limit": 0.05},
                                     {"servo_tau": 1.0}, {"stall_guard_release": 10.0}])
def test_options_at_their_bounds_are_accepted(options: dict) -> None:  # type: ignore[type-arg]
    s = control.get("predictive/qp", **options)
    for key, val in options.items():
        assert getattr(s, key) == val


@pytest.mark.parametrize(
    ("release", "expected", "engagements"),
    [
        # no hysteresis (release = stall_guard): the guard follows the speed across 0.4
        (0.4, [1, 0, 1, 0, 0, 0, 0, 1, 0], 3),
        # the default: released only above 0.45 m/s, engaged again only below 0.4 m/s
        (None, [1, 1, 1, 1, 1, 0, 0, 1, 1], 2),
        (0.45, [1, 1, 1, 1, 1, 0, 0, 1, 1], 2),
        (0.6, [1, 1, 1, 1, 1, 1, 1, 1, 1], 1),
    ],
)
def test_stall_guard_hysteresis(release: float | None, expected: list[int],
                                engagements: int) -> None:
    """The guard engages below ``stall_guard`` and, with ``stall_guard_release``, lets go
    only above it; while engaged the wheels are asked the paper's law's wrench; the log
    and the diagnostics say so, and ``reset`` clears the counts."""
    from qprover.measurement import Measurement

    stack = control.get("predictive/qp", **({} if release is None else
                                            {"stall_guard_release": release}))
    assert stack.stall_guard_release == pytest.approx(0.45 if release is None else release)
    speeds = [0.39, 0.41, 0.39, 0.42, 0.44, 0.46, 0.41, 0.39, 0.449]
    col = stack.LOG_FIELDS.index("mpc_guarded")
    row = np.zeros(len(stack.LOG_FIELDS))
    got = []
    for i, v in enumerate(speeds):
        m = Measurement(t=0.0, x=0.0, y=0.0, psi=0.0, vx=v, vy=0.0, yaw_rate=0.0,
                        wheel_speeds=np.full(4, v / 0.1))
        stack.step(1.0 + i * 1e-3, m)  # the reference moves at 1 m/s by then
        d = stack.diagnostics
        got.append(int(d["mpc_guarded"]))
        stack.log_into(row, 0)
        assert row[col] == float(d["mpc_guarded"])
        assert d["mpc_active"]  # a plan exists: only the guard decides
        acting = (d["F_X"], d["M_psi"]) == (d["law_F_X"], d["law_M_psi"])
        assert acting == bool(d["mpc_guarded"])
    assert got == expected
    assert stack.guard_engagements == engagements
    assert stack.guard_steps == sum(expected)
    stack.reset()
    assert stack.guard_engagements == 0 and stack.guard_steps == 0


def test_the_default_release_follows_the_guard() -> None:
    """The default release is the guard's speed plus STALL_GUARD_BAND (0.05 m/s)."""
    from qprover.control.predictive import STALL_GUARD_BAND

    assert STALL_GUARD_BAND == 0.05
    assert control.get("predictive/qp", stall_guard=0.6).stall_guard_release == \
        pytest.approx(0.65)
    assert control.get("predictive/qp").stall_guard_release == pytest.approx(0.45)


def test_stall_guard_release_stops_the_chatter_on_the_wong_reece_bend() -> None:
    """On the Wong-Reece bend the plan slows the rover and the paper's law speeds it up,
    so without hysteresis (a release at the guard's 0.4 m/s) the guard switches on and
    off every few periods; with the default release at 0.45 m/s it engages far less
    often (docs/results.md, *The stall guard's chatter*)."""
    from planar_sim.runner import build_closed_loop
    from planar_sim.scenario import load_scenario

    counts = {}
    for release in (0.4, None):
        sets = ["duration_s=4.5"]
        if release is not None:
            sets.append(f"controller.options.stall_guard_release={release}")
        loop = build_closed_loop(load_scenario("paper-right-bend-wong-reece", sets),
                                 "predictive/qp")
        res = loop.run()
        c = loop.controller
        g = res["ctrl_mpc_guarded"]
        assert c.guard_steps == int(g.sum())
        assert c.guard_engagements == int(np.count_nonzero(np.diff(np.r_[0.0, g]) > 0))
        counts[release] = c.guard_engagements
    assert counts[0.4] > 5 * max(counts[None], 1)


def test_low_speed_allocator_is_honoured() -> None:
    """The model-based stack's stall recovery (``low_speed_allocator_options``) applies
    below the plan too: a stopped rover whose reference moves uses the other allocator."""
    from qprover.measurement import Measurement

    stack = control.get("predictive/qp", low_speed=0.3,
                        low_speed_allocator_options={"weights": (3.0, 1.0 / 0.23)})
    calls = {"slow": 0, "main": 0}
    slow, main = stack.low_speed_allocator, stack.allocator

    def counted(alloc, key):  # type: ignore[no-untyped-def]
        inner = alloc.allocate_into  # the stacks' entry of the cell allocators

        def allocate_into(*args, **kwargs):  # type: ignore[no-untyped-def]
            calls[key] += 1
            return inner(*args, **kwargs)
        return allocate_into

    slow.allocate_into = counted(slow, "slow")
    main.allocate_into = counted(main, "main")
    m = Measurement(t=0.0, x=0.0, y=0.0, psi=0.0, vx=0.05, vy=0.0, yaw_rate=0.0,
                    wheel_speeds=np.full(4, 0.5))
    for i in range(40):
        stack.step(1.0 + i * 1e-3, m)  # the reference moves at 1 m/s by then
    assert calls["slow"] == 40 and calls["main"] == 0


def test_mpc_active_fraction_is_the_share_the_plan_drove() -> None:
    """The run metric is the share of periods with a plan in use (``ctrl_mpc_active``) and
    no stall guard (``ctrl_mpc_guarded``), from the log; the stacks without a plan report
    None. A guard just under the lane change's 1 m/s holds the paper's law for a third of
    the run, while a plan stays in use all along."""
    from planar_sim.runner import run_scenario
    from planar_sim.scenario import load_scenario

    for sets, lo, hi in ((["duration_s=2.5"], 0.99, 1.0),
                         (["duration_s=2.5", "controller.options.stall_guard=0.95"], 0.5, 0.8)):
        res = run_scenario(load_scenario("lane-change", sets), "predictive/qp")
        a, g = res["ctrl_mpc_active"], res["ctrl_mpc_guarded"]
        share = res.metrics.mpc_active_fraction
        assert share == float(np.mean(a * (1.0 - g) > 0.5)), sets
        assert lo <= share <= hi, (sets, share)
    assert float(np.mean(a)) == 1.0 and float(np.mean(g)) > 0.2  # the guard, not a fallback
    mb = run_scenario(load_scenario("lane-change", ["duration_s=0.5"]), "model-based/qp")
    assert mb.metrics.mpc_active_fraction is None


def test_small_positive_weights_are_accepted() -> None:
    """``cross_track`` and ``terminal`` must be above 0, and any value above 0 will do."""
    s = control.get("predictive/qp", weights={"cross_track": 0.05, "terminal": 0.05})
    assert (s.weights["cross_track"], s.weights["terminal"]) == (0.05, 0.05)


def _rolling(t: float):  # type: ignore[no-untyped-def]
    """The measurement of a rover rolling at 1 m/s near the paper's bend, at time t."""
    from qprover.measurement import Measurement

    return Measurement(t=t, x=1.5, y=0.02, psi=0.01, vx=1.0, vy=0.01, yaw_rate=0.05,
                       wheel_speeds=np.array([10.6, 10.6, 10.4, 10.4]))


def _stepped(n: int = 3, **options: object) -> tuple[PredictiveStack, list[float]]:
    """A predictive stack stepped n periods from a rover rolling at 1 m/s on the paper's
    bend, the first period a solve; returns it and the period times."""
    stack = control.get("predictive/qp", **options)
    ts = [2.0 + i / stack.rate_hz for i in range(n)]
    for t in ts:
        stack.step(t, _rolling(t))
    return stack, ts


def test_the_solve_starts_from_the_measured_state() -> None:
    """The prediction starts from the measurement: pose, body velocities, the traction
    layer's patch displacements in units of d_ls, and each side's mean rim speed."""
    stack, _ = _stepped(1)
    x0 = stack._xs[0]
    np.testing.assert_array_equal(x0[:6], [1.5, 0.02, 0.01, 1.0, 0.01, 0.05])
    tc = stack.traction
    np.testing.assert_allclose(x0[6:10], tc.d_l / tc.patch.d_ls, rtol=1e-15)
    assert np.any(x0[6:10] != 0.0)
    R = stack.vehicle.radius
    assert (x0[IX_WR], x0[IX_WL]) == (pytest.approx(10.6 * R), pytest.approx(10.4 * R))


def test_the_nominal_is_the_last_plan_shifted() -> None:
    """Between solves the nominal inputs are the last plan shifted by the time since it,
    in whole model steps, and held at its end."""
    stack, ts = _stepped(1)
    plan = stack._plan.copy()
    h = stack.model_dt
    np.testing.assert_array_equal(stack._nominal(ts[0]), plan)
    np.testing.assert_array_equal(stack._nominal(ts[0] + 0.5 * h), plan)
    shifted = stack._nominal(ts[0] + 3 * h)
    np.testing.assert_array_equal(shifted[:-3], plan[3:])
    np.testing.assert_array_equal(shifted[-3:], np.repeat(plan[-1:], 3, axis=0))


def test_the_mpc_time_is_measured_and_reset() -> None:
    """``mpc_time_s`` is the last solve's wall time (above 0, below a second here), and
    a new or reset stack reports 0 and no solve."""
    fresh = control.get("predictive/qp")
    assert fresh.diagnostics["mpc_time_s"] == 0.0
    stack, _ = _stepped(2)
    d = stack.diagnostics
    assert 0.0 < d["mpc_time_s"] < 1.0
    assert d["mpc_solves"] == 1 and d["mpc_active"]
    stack.reset()
    d = stack.diagnostics
    assert (d["mpc_time_s"], d["mpc_solves"], d["mpc_active"]) == (0.0, 0, False)


def test_the_plan_asks_the_wheels_its_own_wrench() -> None:
    """While the plan acts, the wrench asked of the wheels is the plan's: F_X = 2 (DP_R +
    DP_L) and M_psi = 2 b (DP_R - DP_L) plus the lateral forces' moment, sum x_i F_l,i
    (Eq. 18 as corrected, by hand from the wheel positions)."""
    stack, ts = _stepped(1)
    right, left = stack._plan_pull(ts[0])
    d = stack.diagnostics
    x = np.array(stack.vehicle.wheel_positions)[:, 0]
    F_l = np.asarray(d["F_l"])
    assert np.any(F_l != 0.0)
    assert d["F_X"] == pytest.approx(2.0 * (right + left), rel=1e-12)
    assert d["M_psi"] == pytest.approx(2.0 * stack.vehicle.b * (right - left) + x @ F_l,
                                       rel=1e-12, abs=1e-12)
    assert (d["F_X"], d["M_psi"]) != (d["law_F_X"], d["law_M_psi"])


def test_the_side_bounds_of_the_plan() -> None:
    """Each side's pull is bounded by its two wheels' bounds and by what the slip cap
    gives, with the side's rolling resistance: lo = max(lower_i, lower_j, -cap - sigma
    R_r), hi = max(lo, min(upper_i, upper_j, cap - sigma R_r)); the plan stays in them,
    and the rate term starts from each side's mean applied pull."""
    stack, _ = _stepped(1)
    tc = stack.traction
    rr, cap = tc.patch.R_r, stack.traction_cap
    assert cap > 0.0 and rr > 0.0
    for side, (i, j) in enumerate(((0, 1), (2, 3))):
        sig = 0.5 * (tc.sigma[i] + tc.sigma[j])
        assert stack._sig2[side] == sig == 1.0  # rolling forward
        lo = max(tc.lower[i], tc.lower[j], -cap - sig * rr)
        hi = max(lo, min(tc.upper[i], tc.upper[j], cap - sig * rr))
        assert (stack._lo2[side], stack._hi2[side]) == (lo, hi)
        tol = 2.0 * (1e-3 + 1e-3 * max(abs(lo), abs(hi)))  # OSQP's eps_abs, eps_rel
        assert np.all(stack._plan[:, side] >= lo - tol)
        assert np.all(stack._plan[:, side] <= hi + tol)
        dp = np.asarray(stack.diagnostics["DP"])
        assert stack._dp_applied[side] == pytest.approx(0.5 * (dp[i] + dp[j]), rel=1e-12)


def test_the_log_row_is_the_diagnostics() -> None:
    """Every MPC column of the log row holds its diagnostic, and the model-based
    columns are the model-based stack's."""
    stack, _ = _stepped(2)
    start = 5  # the stack's columns follow the plant's in the loop's row
    row = np.full(start + len(stack.LOG_FIELDS) + 3, np.nan)
    stack.log_into(row, start)
    d = stack.diagnostics
    for name in ("mpc_active", "mpc_fallback_count", "mpc_iter", "mpc_time_s", "law_F_X",
                 "law_M_psi", "mpc_guarded", "F_X", "M_psi"):
        assert row[start + stack.LOG_FIELDS.index(name)] == float(d[name]), name
    assert d["mpc_iter"] > 0 and d["mpc_time_s"] > 0.0
    assert np.all(np.isfinite(row[start:start + len(stack.LOG_FIELDS)]))
    assert np.all(np.isnan(row[:start])) and np.all(np.isnan(row[-3:]))  # nothing else


def test_the_first_solve_starts_from_the_papers_pulls() -> None:
    """With no plan to shift, the first linearisation point is the paper's law's pulls
    allocated to the wheels, each side's mean (wheels 1-2 right, 3-4 left), clipped to
    the side bounds, at every step of the horizon."""
    stack, ts = _stepped(1)
    stack._plan = None
    seen = []
    solve_once = stack._solve_once

    def spy(t, x0, ubar, *rest):  # type: ignore[no-untyped-def]
        seen.append(ubar.copy())
        return solve_once(t, x0, ubar, *rest)

    stack._solve_once = spy  # type: ignore[method-assign]
    t = ts[0] + 1.0 / stack.rate_hz
    ok, plan = stack.solve_mpc(t, _rolling(t), np.array([1.0, 3.0, -2.0, -4.0]))
    assert ok and plan is not None
    assert len(seen) == stack.iterations
    seed = np.array([2.0, -3.0])
    assert np.all(stack._lo2 < seed) and np.all(seed < stack._hi2)  # not clipped
    np.testing.assert_array_equal(seen[0], np.repeat(seed[None, :], stack.N, axis=0))
    # a seed beyond the bounds is clipped to them
    stack._plan = None
    seen.clear()
    stack.solve_mpc(t, _rolling(t), np.array([1e4, 1e4, -1e4, -1e4]))
    np.testing.assert_array_equal(seen[0][:, 0], stack._hi2[0])
    np.testing.assert_array_equal(seen[0][:, 1], stack._lo2[1])


def test_the_ramp_starts_from_the_pull_of_the_period_before_the_solve() -> None:
    """At a solve, the ramp hold starts from what the previous plan gave one period
    before it (the last pull that acted), not from what it would give at the solve or
    after it. With the MPC at 25 Hz the solves fall on whole model steps, where the
    previous plan's row changes, so the three readings differ."""
    stack = control.get("predictive/qp", plan_hold="ramp", mpc_rate_hz=25.0)
    every = stack._every
    assert every / stack.rate_hz == pytest.approx(stack.model_dt)  # a solve per model step
    dt = 1.0 / stack.rate_hz
    checked = 0
    for i in range(2 * every + 1):
        t = 2.0 + i * dt
        if i % every == 0 and i > 0:
            before, at, after = (stack._plan_pull(t + k * dt) for k in (-1, 0, 1))
            assert before != at and before != after
        stack.step(t, _rolling(t))
        if i % every == 0 and i > 0:
            assert stack._use_plan and not stack._guarded
            assert stack._pull_from == before
            checked += 1
    assert checked == 2


class _RecordingSolver:
    """An OSQP workspace that keeps the info of every solve it makes."""

    def __init__(self, inner: osqp.OSQP) -> None:
        self.inner = inner
        self.infos: list[object] = []

    def update(self, **kw: object) -> None:
        self.inner.update(**kw)

    def warm_start(self, **kw: object) -> None:
        self.inner.warm_start(**kw)

    def solve(self, **kw: object):  # type: ignore[no-untyped-def]
        res = self.inner.solve(**kw)
        self.infos.append(res.info)
        return res


def test_the_solve_times_are_osqp_s_update_and_solve_times() -> None:
    """``solve_times`` (what the benchmark reads) holds, for each OSQP solve, the time
    OSQP reports for its solve plus that of the update before it."""
    stack, ts = _stepped(1)
    rec = _RecordingSolver(stack._solver)
    stack._solver = rec
    n0 = len(stack.solve_times)
    for i in range(1, stack._every + 1):  # to the next solve, which updates the workspace
        t = ts[0] + i / stack.rate_hz
        stack.step(t, _rolling(t))
    assert len(rec.infos) == stack.iterations == len(stack.solve_times) - n0
    for info, kept in zip(rec.infos, stack.solve_times[n0:], strict=True):
        assert info.update_time > 0.0  # type: ignore[attr-defined]
        assert kept == float(info.solve_time) + float(info.update_time)  # type: ignore[attr-defined]
