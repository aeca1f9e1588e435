"""The model-based stack's fused control period (qprover.control.period) against its
layered path: the same numbers bit for bit, the same counters, each branch taken."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planar_sim.runner import RunResult, build_closed_loop
from planar_sim.scenario import apply_overrides, builtin_text, load_scenario, parse_scenario
from qprover import control
from qprover.allocation.cells import NEEDS_SOLVER
from qprover.control.period import FUSED_PERIOD, PERIOD_FIELDS, period_args
from qprover.terramechanics import Soil
from qprover.trajectory import RightBend
from qprover.vehicle import VehicleParams

pytestmark = pytest.mark.skipif(not FUSED_PERIOD, reason="no fused period here (NUMBA_DISABLE_JIT "
                                "or not Linux)")


def _counters(ctrl: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"fallback_count": ctrl.fallback_count,
                           "projector_fallbacks": ctrl.reference.projector.fallbacks}
    if hasattr(ctrl, "rebuilds"):  # an adaptive stack
        out["rebuilds"] = ctrl.rebuilds
    for role in ("allocator", "low_speed_allocator"):
        alloc = getattr(ctrl, role, None)
        if alloc is None:
            continue
        for name in ("calls", "hot_starts", "interior", "fallbacks", "exhaustive_calls"):
            if hasattr(alloc, name):
                out[f"{role}.{name}"] = getattr(alloc, name)
    return out


def _run(sc: Any, stack: str, fused: bool) -> tuple[RunResult, dict[str, Any], int]:
    loop = build_closed_loop(sc, stack)
    loop.controller.fused_period = fused  # type: ignore[attr-defined]
    res = loop.run(warm_up=False)
    ctrl = loop.controller
    return res, _counters(ctrl), ctrl.fused_periods  # type: ignore[attr-defined]


def _same_log(a: RunResult, b: RunResult) -> None:
    assert a.columns == b.columns
    keep = [i for i, c in enumerate(a.columns) if not c.endswith("_time_s")]  # wall clocks
    np.testing.assert_array_equal(a.data[:, keep], b.data[:, keep])
    ma = {k: v for k, v in a.metrics.to_dict().items() if "time" not in k}
    mb = {k: v for k, v in b.metrics.to_dict().items() if "time" not in k}
    assert ma == mb


def _scenario(name: str, *sets: str, duration: float | None = None) -> Any:
    data = apply_overrides(__import__("tomllib").loads(builtin_text(name)),
                           [*sets, *([f"duration_s={duration}"] if duration else [])], "<t>")
    return parse_scenario(data)


@pytest.mark.parametrize("stack", ["model-based/qp", "model-based/qp-exact",
                                   "model-based/pinv", "model-based/closed-form"])
def test_fused_period_is_the_layered_path_bit_for_bit(stack: str) -> None:
    """The paper's bend: every logged value (but the wall-clock columns), every metric
    and every counter the same; most periods fused, and for qp some periods on OSQP
    (the cells' no-answer branch of the fused path)."""
    sc = load_scenario("paper-right-bend")
    fused, c_fused, n_fused = _run(sc, stack, True)
    layered, c_layered, n_layered = _run(sc, stack, False)
    _same_log(fused, layered)
    assert c_fused == c_layered
    n = len(fused.data)
    assert n_layered == 0 and n_fused > 0.9 * n
    if stack == "model-based/qp":
        answered = c_fused["allocator.hot_starts"] + c_fused["allocator.interior"]
        assert c_fused["allocator.calls"] > answered  # OSQP was asked, from the fused path
        assert n_fused == answered


@pytest.mark.parametrize("name", ["paper-right-bend", "paper-right-bend-wong-reece",
                                  "lane-change"])
def test_baseline_fused_period_is_its_layered_path_bit_for_bit(name: str) -> None:
    """The baseline's period as one compiled call (baseline_period) against the
    interpreted trajectory controller's path: the same log, metrics and counters (the
    Wong-Reece bend diverges: the same partial run)."""
    sc = load_scenario(name)
    fused, c_fused, n_fused = _run(sc, "baseline", True)
    layered, c_layered, n_layered = _run(sc, "baseline", False)
    _same_log(fused, layered)
    assert fused.error == layered.error
    assert c_fused == c_layered
    assert n_layered == 0 and n_fused == len(fused.data)


def test_adaptive_fused_period_is_its_layered_path_bit_for_bit() -> None:
    """The adaptive stack on a soil it must learn: its estimator's windows close and
    the slip table is rebuilt (the rebuild clock's due period, in the fused tail as in
    the layered one), with the same log, metrics and counters. At 7 Hz the rebuilds
    fall between the estimator's 50 ms windows (every 143 periods), so the fused
    period's own due check decides when the table changes."""
    sc = _scenario("straight-soil-mismatch", "controller.options.rebuild_hz=7.0", duration=3.0)
    fused, c_fused, n_fused = _run(sc, "adaptive/qp", True)
    layered, c_layered, n_layered = _run(sc, "adaptive/qp", False)
    _same_log(fused, layered)
    assert c_fused == c_layered
    assert n_layered == 0 and n_fused > 0.5 * len(fused.data)
    assert c_fused["rebuilds"] > 3  # the estimate moved: the table was rebuilt


def test_fused_period_on_the_wong_reece_plant_with_a_wrong_soil() -> None:
    """A plant that is not the controller's model (the saturated, slipping branch)."""
    sc = _scenario("paper-right-bend-wong-reece", duration=4.0)
    fused, c_fused, _ = _run(sc, "model-based/qp", True)
    layered, c_layered, _ = _run(sc, "model-based/qp", False)
    _same_log(fused, layered)
    assert c_fused == c_layered


@pytest.mark.parametrize("sets", [(), ("controller.options.low_speed_blend=0.1",)])
def test_fused_period_hands_the_stall_to_the_low_speed_allocator(sets: tuple[str, ...]
                                                                 ) -> None:
    """The stall-recovery scenario, switched or mixed over a band: the recovery's periods
    leave the kernel (its code LOW_SPEED) and run layered (the mix of the two
    allocations too), with the same numbers as the layered path."""
    sc = _scenario("paper-right-bend-stall-recovery", *sets)
    stack = sc.controller.stack
    fused, c_fused, n_fused = _run(sc, stack, True)
    layered, c_layered, _ = _run(sc, stack, False)
    _same_log(fused, layered)
    assert c_fused == c_layered
    slow = {k: v for k, v in c_fused.items() if k.startswith("low_speed_allocator.")}
    assert slow and sum(slow.values()) > 0  # the low-speed allocator did answer
    assert 0 < n_fused < len(fused.data)


def _fused_against_layered(n: int, seed: int, stall: range = range(0),
                           stall_speed: float = 0.0, **kw: Any) -> tuple[Any, Any]:
    """A fused and a layered model-based/qp stack (options ``kw``) fed the same noisy
    measurements of a rover rolling at about 0.4 m/s (at ``stall_speed`` [m/s] over
    ``stall``): equal torques at every step and equal counters; returns (fused,
    layered)."""
    from qprover.measurement import Measurement

    v = VehicleParams.paper()
    a = control.get("model-based/qp", v, Soil.paper_dry_sand(), RightBend.paper(), **kw)
    b = control.get("model-based/qp", v, Soil.paper_dry_sand(), RightBend.paper(), **kw)
    b.fused_period = False  # type: ignore[attr-defined]
    rng = np.random.default_rng(seed)
    for k in range(n):
        t = k * 1e-3
        vx = stall_speed if k in stall else 0.4 + 0.1 * rng.standard_normal()
        w = np.full(4, vx / v.radius) + rng.standard_normal(4)
        m = Measurement(t=t, x=0.3 * t, y=0.01 * rng.standard_normal(), psi=0.0, vx=vx,
                        vy=0.0, yaw_rate=0.1 * rng.standard_normal(), wheel_speeds=w)
        np.testing.assert_array_equal(a.step(t, m), b.step(t, m))
    assert _counters(a) == _counters(b)
    return a, b


def test_fused_step_matches_layered_step_by_step() -> None:
    """Two stacks fed the same measurements: equal torques at every step, through a
    rest start, a stall (the low-speed allocator) and rolling again."""
    b = VehicleParams.paper().b
    a, _ = _fused_against_layered(400, 3, range(100, 200),
                                  low_speed_allocator_options={"weights": (3.0, 1.0 / b)})
    assert 0 < a.fused_periods < 400


def test_fused_step_at_the_low_speed_threshold_is_the_layered_step() -> None:
    """At a measured speed of exactly ``low_speed`` (0.15 m/s) the rover is not stalled
    (``|vx| < low_speed``), in the fused period as in the layered path, while the
    reference moves faster."""
    b = VehicleParams.paper().b
    a, _ = _fused_against_layered(400, 4, range(250, 350), stall_speed=0.15,
                                  low_speed_allocator_options={"weights": (3.0, 1.0 / b)})
    assert a.low_speed == 0.15 and a.fused_periods == 400


@pytest.mark.parametrize("stack", ["model-based/qp", "model-based/pinv", "baseline"])
def test_fused_periods_log_the_time_of_their_allocation(stack: str) -> None:
    """The allocation's wall time [s] that a fused period logs (the one column the
    bit-for-bit comparisons leave out): at least 0, below 10 ms on every period, and
    not 0 on all of them."""
    sc = _scenario("paper-right-bend", duration=2.0)
    res, _, n_fused = _run(sc, stack, True)
    assert n_fused > 0.9 * len(res.data)
    t_alloc = res.data[:, res.columns.index("ctrl_alloc_time_s")]
    assert np.all(t_alloc >= 0.0) and np.all(t_alloc < 0.01), (t_alloc.min(), t_alloc.max())
    assert np.count_nonzero(t_alloc) > 0.5 * len(t_alloc)


def test_a_fused_step_the_cells_cannot_answer_goes_to_the_solver() -> None:
    """With the cells' hot start and interior shortcut off, a fused period stops after
    its first layer whenever the QP needs its back end (NEEDS_SOLVER), and the stack
    finishes it in the Python layers: the torques are those of the layered stack at
    every step, and OSQP answered the calls."""
    a, _ = _fused_against_layered(
        200, 5, allocator_options={"hot_start": False, "interior_shortcut": False})
    alloc = a.allocator
    assert alloc.calls == 200 and alloc.hot_starts == 0 and alloc.interior == 0
    if a.fused_period:  # numba on: the fused path ran, and no period finished in it
        assert a.fused_periods == 0


def test_fused_period_hands_a_bad_request_to_the_layered_fallback() -> None:
    """A measurement that makes the request non-finite: the cells refuse it
    (BAD_REQUEST), the stack finishes the period layered and falls back, counted, as the
    layered path does; the next periods are fused again."""
    v = VehicleParams.paper()
    a = control.get("model-based/qp", v, Soil.paper_dry_sand(), RightBend.paper())
    b = control.get("model-based/qp", v, Soil.paper_dry_sand(), RightBend.paper())
    b.fused_period = False  # type: ignore[attr-defined]
    from qprover.measurement import Measurement

    for k in range(60):
        t = k * 1e-3
        vx = 1e308 if k == 30 else 0.3  # F_X overflows to inf at k = 30
        m = Measurement(t=t, x=0.3 * t, y=0.0, psi=0.0, vx=vx, vy=0.0, yaw_rate=0.0,
                        wheel_speeds=np.full(4, 3.0))
        np.testing.assert_array_equal(a.step(t, m), b.step(t, m))
        assert a.diagnostics["fallback"] == b.diagnostics["fallback"]
    assert a.fallback_count == b.fallback_count >= 1
    assert _counters(a) == _counters(b)
    assert a.fused_periods == 59  # type: ignore[attr-defined]


def test_fused_period_off_for_a_slip_schedule_and_a_foreign_allocator() -> None:
    """Only the exact allocator types it knows, and no gain schedule."""
    from qprover.allocation import SaturatedQP

    class MyQP(SaturatedQP):  # a subclass may change allocate: the layered path
        pass

    v = VehicleParams.paper()
    stack = control.get("model-based/qp", v, Soil.paper_dry_sand(), RightBend.paper())
    stack.allocator = MyQP(v)  # type: ignore[attr-defined]
    from qprover.measurement import Measurement

    m = Measurement(t=0.0, x=0.0, y=0.0, psi=0.0, vx=0.2, vy=0.0, yaw_rate=0.0,
                    wheel_speeds=np.full(4, 2.0))
    stack.step(0.0, m)
    assert stack.fused_periods == 0  # type: ignore[attr-defined]

    class Schedule:
        def gains_at(self, v: float) -> tuple[float, float]:
            return 300.0, 1000.0

    stack = control.get("model-based/qp", v, Soil.paper_dry_sand(), RightBend.paper(),
                        slip_schedule=Schedule())
    stack.step(0.0, m)
    assert stack.fused_periods == 0  # type: ignore[attr-defined]


def test_period_args_names_missing_fields_and_refuses_strided_arrays() -> None:
    fields = {f: np.zeros(4) for f in PERIOD_FIELDS}
    with pytest.raises(TypeError, match=r"missing fields \['gains'\]"):
        period_args(**{k: v for k, v in fields.items() if k != "gains"})
    with pytest.raises(TypeError, match=r"unknown fields \['bogus'\]"):
        period_args(**fields, bogus=1.0)
    with pytest.raises(ValueError, match="dp is not C-contiguous"):
        period_args(**{**fields, "dp": np.zeros(8)[::2]})


def test_no_answer_code_is_the_cells_code() -> None:
    """The kernel's 'finish in Python' codes do not collide with a cell answer."""
    from qprover.control.period import LOW_SPEED

    assert LOW_SPEED < NEEDS_SOLVER

