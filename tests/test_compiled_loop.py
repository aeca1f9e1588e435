"""The runner's compiled loop (planar_sim.compiled_loop) against the Python loop: the
same log bit for bit, the same counters and flags, each hand-back point taken, and the
cases it must leave to the Python loop."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import planar_sim.runner as runner
from planar_sim.compiled_loop import COMPILED_LOOP, CompiledLoop, Phase
from planar_sim.options import SanityLimits
from planar_sim.runner import ClosedLoop, RunResult, build_closed_loop
from planar_sim.scenario import apply_overrides, builtin_text, load_scenario, parse_scenario
from planar_sim.simulator import Simulator
from qprover.errors import ParameterError

pytestmark = pytest.mark.skipif(not COMPILED_LOOP, reason="no compiled loop here "
                                "(NUMBA_DISABLE_JIT or a pymunk without cpSpaceStep)")


@pytest.fixture
def phases(monkeypatch: pytest.MonkeyPatch) -> list[Phase]:
    """The phases the compiled loop's calls return, in order (the loop ran when any)."""
    seen: list[Phase] = []
    real = CompiledLoop.run

    def run(self: CompiledLoop, k0: int, k1: int, buf: Any) -> tuple[int, Phase]:
        k, phase = real(self, k0, k1, buf)
        seen.append(phase)
        return k, phase

    monkeypatch.setattr(CompiledLoop, "run", run)
    return seen


def _scenario(name: str, *sets: str) -> Any:
    return parse_scenario(apply_overrides(__import__("tomllib").loads(builtin_text(name)),
                                          list(sets), "<t>"))


def _plain(v: Any) -> Any:
    """A diagnostics value in a form == compares, NaN equal to NaN (as its repr)."""
    if isinstance(v, str | dict):
        return repr(v)
    return repr(np.asarray(v, dtype=float).tolist())


def _state(loop: ClosedLoop) -> dict[str, Any]:
    """Everything of the stack and the plant that the loop hands back, after a run."""
    ctrl: Any = loop.controller
    sim = loop.simulator
    out: dict[str, Any] = {
        "fused_periods": ctrl.fused_periods, "fallback_count": ctrl.fallback_count,
        "projector": (ctrl.reference.projector.arc_position,
                      ctrl.reference.projector.fallbacks),
        "diagnostics": {k: _plain(v) for k, v in ctrl.diagnostics.items() if "time" not in k},
        "t_sim": sim.t, "state": sim.state, "accel": (sim._ax, sim._ay),
    }
    est = getattr(ctrl, "estimator", None)
    if est is not None:  # an adaptive stack: the estimate, the fits, the rebuild clock
        out.update(est_values=_plain(est.values), solves=est.solves, changes=est.changes,
                   rebuilds=ctrl.rebuilds, since=ctrl._since, pending=ctrl._pending)
    for role in ("allocator", "low_speed_allocator"):
        alloc = getattr(ctrl, role, None)
        for name in ("calls", "hot_starts", "interior", "fallbacks", "exhaustive_calls"):
            if alloc is not None and hasattr(alloc, name):
                out[f"{role}.{name}"] = getattr(alloc, name)
    return out


def _run(loop: ClosedLoop, compiled: bool) -> tuple[RunResult, dict[str, Any]]:
    loop.compiled_loop = compiled
    res = loop.run(warm_up=False)
    return res, _state(loop)


def _same(a: tuple[RunResult, dict[str, Any]], b: tuple[RunResult, dict[str, Any]]) -> None:
    ra, rb = a[0], b[0]
    assert ra.columns == rb.columns
    keep = [i for i, c in enumerate(ra.columns) if not c.endswith("_time_s")]  # wall clocks
    np.testing.assert_array_equal(ra.data[:, keep], rb.data[:, keep])
    ma = {k: v for k, v in ra.metrics.to_dict().items() if "time" not in k and "realtime" not in k}
    mb = {k: v for k, v in rb.metrics.to_dict().items() if "time" not in k and "realtime" not in k}
    assert ma == mb
    assert ra.error == rb.error
    assert ra.estimation == rb.estimation
    assert a[1] == b[1]


@pytest.mark.parametrize("stack", ["model-based/qp", "model-based/qp-exact",
                                   "model-based/pinv", "model-based/closed-form", "baseline"])
def test_compiled_loop_is_the_python_loop_bit_for_bit(stack: str, phases: list[Phase]) -> None:
    """The paper's bend: the log, the metrics, the counters and the plant's final state
    the same; with qp the periods that reach OSQP leave the loop (Phase.FRONT) and come
    back."""
    sc = load_scenario("paper-right-bend")
    compiled = _run(build_closed_loop(sc, stack), True)
    n_calls = len(phases)
    python = _run(build_closed_loop(sc, stack), False)
    assert len(phases) == n_calls  # the Python loop made no call
    _same(compiled, python)
    assert compiled[1]["fused_periods"] > 0.9 * len(compiled[0].data)
    assert phases[-1] is Phase.DONE
    assert (Phase.FRONT in phases) == (stack == "model-based/qp")  # OSQP's periods
    if stack == "model-based/qp":
        st = compiled[1]
        assert st["allocator.calls"] > st["allocator.hot_starts"] + st["allocator.interior"]


def test_compiled_loop_runs_the_periods_in_one_call() -> None:
    """Without OSQP periods (pinv) the stack's step runs from Python once, in the first
    period; every other period runs in the compiled loop, fused."""
    loop = build_closed_loop(load_scenario("paper-right-bend"), "model-based/pinv")
    ctrl: Any = loop.controller
    cls = type(ctrl)
    calls = {"n": 0}
    real = cls.step

    def counting(self: Any, t: float, m: Any) -> Any:
        calls["n"] += 1
        return real(self, t, m)

    cls.step = counting  # on the class: still the stack's own step, so the loop applies
    try:
        res = loop.run(warm_up=False)
    finally:
        cls.step = real
    assert calls["n"] == 1
    assert ctrl.fused_periods == len(res.data) == 7200


@pytest.mark.parametrize("sets", [(), ("controller.options.low_speed_blend=0.1",)])
def test_compiled_loop_hands_the_stall_to_the_low_speed_allocator(
        sets: tuple[str, ...], phases: list[Phase]) -> None:
    """The stall-recovery scenario, switched or mixed over a band: the recovery's periods
    leave the loop at Phase.FRONT, run in Python (the mix of the two allocations too),
    and the loop resumes."""
    sc = _scenario("paper-right-bend-stall-recovery", *sets)
    compiled = _run(build_closed_loop(sc), True)
    python = _run(build_closed_loop(sc), False)
    _same(compiled, python)
    assert Phase.FRONT in phases and Phase.DONE in phases
    slow = [v for k, v in compiled[1].items() if k.startswith("low_speed_allocator.")]
    assert sum(slow) > 0
    assert 0 < compiled[1]["fused_periods"] < len(compiled[0].data)


@pytest.mark.parametrize("stack", ["model-based/qp", "baseline"])
def test_compiled_loop_on_the_wong_reece_plant_and_a_lane_change(stack: str,
                                                                 phases: list[Phase]) -> None:
    for name in ("paper-right-bend-wong-reece", "lane-change"):
        sc = _scenario(name, "duration_s=3.0")
        phases.clear()
        _same(_run(build_closed_loop(sc, stack), True),
              _run(build_closed_loop(sc, stack), False))
        assert phases[-1] is Phase.DONE


def test_compiled_loop_in_small_calls_and_with_progress(monkeypatch: pytest.MonkeyPatch,
                                                        phases: list[Phase]) -> None:
    """Calls of 7 periods, and calls cut at each progress report: the same log, and the
    same progress reports as the Python loop."""
    sc = _scenario("paper-right-bend", "duration_s=2.0")
    reports: dict[bool, list[tuple[float, float]]] = {}
    results = {}
    for compiled in (True, False):
        got: list[tuple[float, float]] = []
        loop = build_closed_loop(sc, "model-based/qp")
        loop.compiled_loop = compiled
        results[compiled] = (loop.run(lambda t, d, got=got: got.append((t, d)),
                                      warm_up=False),
                             _state(loop))
        reports[compiled] = got
    assert reports[True] == reports[False] and len(reports[True]) > 100
    assert phases.count(Phase.DONE) >= len(reports[True]) - 1  # a call per report
    monkeypatch.setattr(runner, "_CHUNK", 7)
    phases.clear()
    small = _run(build_closed_loop(sc, "model-based/qp"), True)
    assert phases.count(Phase.DONE) >= 2000 / 7 - 1
    _same(small, results[False])
    _same(results[True], results[False])


def _on_plant(sc: Any, stack: str, *, limits: SanityLimits | None = None,
              torque_limit: float | None = None) -> ClosedLoop:
    """The loop of ``sc`` on a plant of its own: with these bounds, or motors of this
    torque limit [N m] (the stack keeps the scenario's vehicle)."""
    loop = build_closed_loop(sc, stack)
    old = loop.simulator
    v = old.vehicle if torque_limit is None else dataclasses.replace(
        old.vehicle, torque_limit=torque_limit)
    sim = Simulator(v, old.terrain, old.dt, limits=limits)
    return dataclasses.replace(loop, simulator=sim)


@pytest.mark.parametrize("stack, limits, what", [
    ("model-based/qp", SanityLimits(body_speed=0.8), "body speed"),
    ("baseline", SanityLimits(body_speed=0.8), "body speed"),
    # the straight start spins all four wheels up alike: wheel 1, index 0, is the first
    # to pass the rim-speed bound
    ("model-based/pinv", SanityLimits(rim_speed=0.8), "wheel 1")])
def test_compiled_loop_hands_a_divergence_to_the_plant_step(
        stack: str, limits: SanityLimits, what: str, phases: list[Phase]) -> None:
    """The plant's step would leave its bounds (the body speed in the acceleration, or
    a wheel's rim speed): the loop stops with that period logged (Phase.PLANT), the
    Python step raises the named error, the run is partial with the same rows and the
    same message."""
    sc = load_scenario("paper-right-bend")
    compiled = _run(_on_plant(sc, stack, limits=limits), True)
    python = _run(_on_plant(sc, stack, limits=limits), False)
    assert compiled[0].partial and what in (compiled[0].error or ""), compiled[0].error
    _same(compiled, python)
    assert phases[-1] is Phase.PLANT


def test_compiled_loop_hands_non_finite_torques_to_the_plant(phases: list[Phase]) -> None:
    """A slip PI gain of NaN from the second period on makes the torques NaN: the loop
    stops before logging them (Phase.TORQUES) and the plant refuses them, as it does
    from the Python loop."""
    sc = load_scenario("paper-right-bend")
    messages = []
    for compiled in (True, False):
        loop = build_closed_loop(sc, "model-based/pinv")
        loop.compiled_loop = compiled
        cls: Any = type(loop.controller)
        real = cls.step

        def break_after_first(self: Any, t: float, m: Any, real: Any = real) -> Any:
            out = real(self, t, m)
            self.slip_servo.kp = float("nan")  # read by the next period
            return out

        cls.step = break_after_first  # on the class: the compiled loop still applies
        try:
            with pytest.raises(ParameterError, match="torques") as err:
                loop.run(warm_up=False)
        finally:
            cls.step = real
        messages.append(str(err.value))
        if compiled:
            assert phases == [Phase.TORQUES]
    assert messages[0] == messages[1]


def test_compiled_loop_leaves_what_it_does_not_cover_to_python() -> None:
    """Noisy sensors, a soil patch, load transfer, a slip schedule, an excited adaptive
    stack, a replaced step: no compiled loop (the plan or the plant parts are None); the
    model-based, adaptive and baseline stacks have one."""
    from planar_sim.compiled_loop import compiled_loop

    sc = load_scenario("paper-right-bend")

    def loop_of(sc: Any, stack: str = "model-based/qp", **sim_kw: Any) -> ClosedLoop:
        loop = build_closed_loop(sc, stack)
        if sim_kw:
            old = loop.simulator
            sim = Simulator(old.vehicle, old.terrain, old.dt, **sim_kw)
            loop = dataclasses.replace(loop, simulator=sim)
        loop.compiled_loop = False
        loop.run(warm_up=False)  # makes the stack's fused period, as the first period does
        return loop

    def has_loop(loop: ClosedLoop) -> bool:
        return compiled_loop(loop.simulator, loop.controller, 1, 1e-3, 12, 26) is not None

    assert has_loop(loop_of(sc))
    assert not has_loop(loop_of(sc, load_transfer=True))
    assert not has_loop(loop_of(sc, body_access="functions"))
    assert not has_loop(loop_of(sc, substeps=2))
    assert not has_loop(loop_of(_scenario("paper-right-bend", "sensors.yaw_rate.sigma=0.01")))
    assert not has_loop(loop_of(_scenario(
        "paper-right-bend",
        "terrain.patches=[{soil={preset='lete-sand'}, rectangle=[1.0, -1.0, 2.0, 1.0]}]")))
    assert has_loop(loop_of(sc, "adaptive/qp"))
    assert not has_loop(loop_of(_scenario("paper-right-bend",
                                          "controller.options.excitation=0.2"), "adaptive/qp"))
    assert has_loop(loop_of(sc, "baseline"))
    loopshaped = 'controller.slip_gains="loopshaped"'
    assert not has_loop(loop_of(_scenario("paper-right-bend", loopshaped)))
    loop = loop_of(sc)
    loop.simulator.measure = loop.simulator.measure  # type: ignore[method-assign]
    assert not has_loop(loop)
    loop = loop_of(sc)
    loop.controller.fused_period = False  # type: ignore[attr-defined]
    assert not has_loop(loop)


def test_compiled_loop_backs_off_when_periods_keep_leaving(phases: list[Phase]) -> None:
    """OSQP at every period (both certified guesses off): each call stops at once, so
    the runner keeps the next periods in Python, longer each time; the log is still the
    Python loop's, and the loop made far fewer calls than there are periods."""
    sc = _scenario("paper-right-bend", "duration_s=2.0", "controller.allocator.hot_start=false",
                   "controller.allocator.interior_shortcut=false")
    compiled = _run(build_closed_loop(sc, "model-based/qp"), True)
    python = _run(build_closed_loop(sc, "model-based/qp"), False)
    _same(compiled, python)
    assert phases and set(phases) == {Phase.FRONT}
    assert len(phases) < 20  # 16, 32, 64 ... periods in Python between calls


@pytest.mark.parametrize(("name", "stack"), [
    ("straight-soil-mismatch", "adaptive/qp"),  # the estimate moves: fits and rebuilds
    ("paper-right-bend-wong-reece", "adaptive/qp"),
    ("paper-right-bend-stall-recovery", "adaptive/qp"),  # the low-speed allocator too
])
def test_compiled_loop_runs_the_adaptive_stack_bit_for_bit(name: str, stack: str,
                                                            phases: list[Phase]) -> None:
    """The adaptive stack: each closed window of its estimator leaves the loop
    (Phase.TAIL: the fit and any rebuild in Python) and the loop resumes; the log, the
    estimate, the fits, the rebuilds and the rebuild clock are the Python loop's."""
    sc = load_scenario(name)
    compiled = _run(build_closed_loop(sc, stack), True)
    python = _run(build_closed_loop(sc, stack), False)
    _same(compiled, python)
    assert phases.count(Phase.TAIL) >= len(compiled[0].data) // 100  # a window: 50 periods
    if name == "straight-soil-mismatch":
        assert compiled[1]["rebuilds"] > 0


@pytest.mark.parametrize("stack", ["model-based/pinv", "baseline"])
def test_compiled_loop_clips_at_the_plants_own_torque_limit(stack: str) -> None:
    """A plant whose motors are weaker than the stack's model (2 N m against 5), started
    at 1.5 m/s, faster than the reference: the stack asks for more than 2 N m either way
    (with pinv, every wheel brakes beyond it), the plant applies +-2 N m, in the compiled
    loop as in the Python one."""
    sc = load_scenario("paper-right-bend", ["duration_s=3.0", "initial.vx=1.5",
                                            "initial.wheel_speeds=[15.0, 15.0, 15.0, 15.0]"])
    compiled = _run(_on_plant(sc, stack, torque_limit=2.0), True)
    python = _run(_on_plant(sc, stack, torque_limit=2.0), False)
    _same(compiled, python)
    assert compiled[1]["fused_periods"] > 0.9 * len(compiled[0].data)
    tau = np.column_stack([compiled[0][f"torque_{i}"] for i in range(1, 5)])
    assert tau.max() > 2.1 and tau.min() < -2.1  # the clip acted both ways
    if stack == "model-based/pinv":
        assert np.all(tau.min(axis=0) < -2.1)  # on every wheel
    strong = _run(build_closed_loop(sc, stack), True)
    assert not np.array_equal(compiled[0]["x"], strong[0]["x"])  # and it mattered
