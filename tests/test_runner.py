"""The closed-loop host: results, logs, reliability (divergence, Ctrl-C, bad scenarios)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from planar_sim import SimulationError, Simulator
from planar_sim.runner import build_closed_loop, run_scenario
from planar_sim.scenario import (
    ScenarioError,
    StackOptionError,
    apply_overrides,
    builtin_names,
    builtin_text,
    load_scenario,
    parse_scenario,
    scenario_to_toml,
)
from qprover.terramechanics import Soil
from qprover.vehicle import VehicleParams

SHORT = ["duration_s=1.5"]


@pytest.fixture(scope="module")
def straight_run():
    return run_scenario(load_scenario("straight", ["duration_s=3.0"]), "model-based/qp-exact")


def test_log_has_one_row_per_control_step(straight_run) -> None:
    r = straight_run
    assert r.data.shape == (3000, len(r.columns))
    assert np.all(np.isfinite(r["x"])) and np.all(np.isfinite(r["ctrl_DP_1"]))
    np.testing.assert_allclose(np.diff(r["t"]), 1e-3, rtol=1e-9)
    for name in ("ctrl_s_ref_1", "ctrl_lower_4", "ctrl_F_X", "ctrl_M_psi", "torque_3",
                 "meas_vx", "ref_v", "cross_track", "slip_2", "rim_speed_1"):
        assert name in r.columns
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == r.columns
    np.testing.assert_array_equal(r["rim_speed_2"], 0.1 * r["omega_2"])


def test_log_values_match_the_snapshot() -> None:
    sim = Simulator(VehicleParams.paper(), Soil.paper_dry_sand())
    sim.reset(vx=1.0, yaw_rate=0.3, wheel_speeds=(12.0, 9.0, 8.0, 11.0))
    for _ in range(30):
        sim.step((1.0, 2.0, -1.0, 0.5))
    st = sim.state
    expected = [st.x, st.y, st.psi, st.vx, st.vy, st.yaw_rate, *st.wheel_speeds, *st.slips,
                *st.d_l, *st.wheel_forces[:, 0], *st.wheel_forces[:, 1]]
    assert sim.log_values() == pytest.approx(expected, abs=0, rel=0)
    assert len(Simulator.LOG_FIELDS) == len(expected)


def test_straight_line_tracks(straight_run) -> None:
    m = straight_run.metrics
    assert m.stable and m.recovered and not m.partial
    assert m.max_cross_track_m < 0.01


def test_deterministic() -> None:
    sc = load_scenario("paper-right-bend", SHORT)
    a = run_scenario(sc, "model-based/qp")
    b = run_scenario(sc, "model-based/qp")
    cols = [c for c in a.columns if c != "ctrl_alloc_time_s"]
    idx = [a.columns.index(c) for c in cols]
    np.testing.assert_array_equal(a.data[:, idx], b.data[:, idx])


def test_unattainable_request_reports_unstable_without_exception() -> None:
    sc = load_scenario("paper-right-bend", ["reference.cruise_speed=3.0",
                                            "reference.radius=0.3", "duration_s=5.0"])
    r = run_scenario(sc, "model-based/qp")
    assert not r.metrics.stable
    assert r.metrics.diverged_at_s is not None and r.metrics.failure
    assert not r.partial and r.data.shape[0] == 5000


def test_divergence_keeps_partial_log(tmp_path: Path) -> None:
    loop = build_closed_loop(load_scenario("straight", SHORT), "baseline")
    sim = loop.simulator
    real_step = sim.step
    calls = {"n": 0}

    def failing_step(tau):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == 700:
            raise SimulationError("injected divergence", last_state=sim.state)
        real_step(tau)

    sim.step = failing_step  # type: ignore[method-assign]
    r = loop.run()
    assert r.partial and "diverged" in (r.error or "")
    assert r.data.shape[0] == 700 and not r.metrics.stable
    r.save(tmp_path)
    meta = json.loads((tmp_path / "metrics.json").read_text())
    assert meta["partial"] is True and "injected" in meta["error"]
    assert len(pd.read_parquet(tmp_path / "log.parquet")) == 700


def test_interrupt_keeps_a_readable_partial_log(tmp_path: Path) -> None:
    loop = build_closed_loop(load_scenario("straight", SHORT), "model-based/pinv")
    ctrl = loop.controller
    real = ctrl.step
    calls = {"n": 0}

    def interrupted(t, m):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == 400:
            raise KeyboardInterrupt
        return real(t, m)

    ctrl.step = interrupted  # type: ignore[method-assign]
    r = loop.run()
    assert r.partial and "interrupted" in (r.error or "")
    r.save(tmp_path, csv=True)
    df = pd.read_csv(tmp_path / "log.csv")
    assert len(df) == 399
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left behind


def test_scenario_round_trip_and_builtins() -> None:
    names = builtin_names()
    for required in ("paper-right-bend", "straight", "circle", "lane-change", "s-curve",
                     "figure-eight"):
        assert required in names
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name
        back = parse_scenario(__import__("tomllib").loads(scenario_to_toml(sc)))
        assert back.model_dump() == sc.model_dump()
    soils = {load_scenario(n).terrain.soil.preset for n in names}
    assert len(soils) >= 2  # at least one built-in on another preset
    assert "paper-right-bend" in builtin_text("paper-right-bend")


def test_bad_scenarios_name_file_key_and_value(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(builtin_text("straight").replace("cruise_speed = 1.0", "cruise_speed = -1.0"))
    with pytest.raises(ScenarioError, match=r"bad\.toml.*reference\.cruise_speed = -1\.0"):
        build_closed_loop(load_scenario(f))
    with pytest.raises(ScenarioError, match=r"controller\.rate_hz = 0"):
        load_scenario("straight", ["controller.rate_hz=0"])
    with pytest.raises(ScenarioError, match=r"terrain\.soil\.preset"):
        load_scenario("straight", ["terrain.soil.preset='moon'"])
    with pytest.raises(ScenarioError, match=r"unexpected_key"):
        load_scenario("straight", ["controller.unexpected_key=1"])
    with pytest.raises(ScenarioError, match=r"controller\.gains\.k_dpsi = -3"):
        build_closed_loop(load_scenario("straight", ["controller.gains.k_dpsi=-3"]))
    with pytest.raises(ScenarioError, match="whole number of physics steps"):
        build_closed_loop(load_scenario("straight", ["controller.rate_hz=300"]))
    with pytest.raises(ScenarioError, match=r"key\.path=value"):
        apply_overrides({}, ["no-equals-sign"], "x")


def test_a_stack_that_does_not_take_the_scenarios_options() -> None:
    """The refusal names the file, the stack and the options (those of a table inside
    ``[controller.options]`` too), keeps its type and attributes through the file's
    prefix and a pickle; an option the stack does take but with a bad value is not
    one."""
    import pickle

    sc = load_scenario("paper-right-bend-stall-recovery")
    with pytest.raises(StackOptionError) as info:
        build_closed_loop(sc, "baseline")
    e = info.value
    assert (e.stack, e.names) == ("baseline", ("low_speed",))
    assert str(e) == ("<builtin paper-right-bend-stall-recovery>: controller.options."
                      "low_speed: stack 'baseline' does not take this option (an option of "
                      "the model-based, adaptive and predictive stacks)")
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is StackOptionError and (back.stack, back.names, str(back)) == (
        e.stack, e.names, str(e))
    with pytest.raises(StackOptionError, match=r"controller\.options\."
                       r"low_speed_allocator_options\.weights: stack 'model-based/pinv' does "
                       r"not take this option \(an option of the qp and qp-exact allocators\)"
                       ) as nested:
        build_closed_loop(sc, "model-based/pinv")
    assert nested.value.names == ("weights",)
    # an option the stack takes, with a bad value: a ScenarioError of another kind
    bad = load_scenario("paper-right-bend-stall-recovery", ["controller.options.low_speed=-1"])
    with pytest.raises(ScenarioError, match="low_speed") as other:
        build_closed_loop(bad, "model-based/qp")
    assert not isinstance(other.value, StackOptionError)
    assert ScenarioError("x").at("f.toml").args == ("f.toml: x",)


def test_overrides_parse_toml_values() -> None:
    data = apply_overrides({"a": {"b": 1}}, ["a.b=2.5", "a.c='x'", "d.e=[1, 2]", "f=true"], "s")
    assert data == {"a": {"b": 2.5, "c": "x"}, "d": {"e": [1, 2]}, "f": True}


def test_soil_estimate_mismatch_is_used() -> None:
    loop = build_closed_loop(load_scenario("straight-soil-mismatch"))
    assert loop.controller.soil == Soil.paper_dry_sand()  # type: ignore[attr-defined]
    assert loop.simulator.terrain.default != Soil.paper_dry_sand()
    assert math.isfinite(loop.simulator.terrain.default.k_phi)


def test_soil_overrides_carry_the_lateral_law() -> None:
    """``terrain.soil.phi`` / ``K`` move mu_ls = tan(phi) and d_ls = K with them (the
    preset's relation), for the plant and for the controller's ``estimate``; a given
    ``mu_ls`` or ``d_ls`` wins."""
    over = ["terrain.soil.phi=0.6", "terrain.soil.K=0.02", "estimate.preset='paper-dry-sand'",
            "estimate.phi=0.5", "estimate.d_ls=0.004"]
    loop = build_closed_loop(load_scenario("straight", over))
    true = loop.simulator.terrain.default
    assert true.mu_ls == pytest.approx(math.tan(0.6), rel=1e-14)
    assert true.d_ls == pytest.approx(0.02, rel=1e-14)
    est = loop.controller.soil  # type: ignore[attr-defined]
    assert est.mu_ls == pytest.approx(math.tan(0.5), rel=1e-14)
    assert (est.K, est.d_ls) == (Soil.paper_dry_sand().K, 0.004)


def test_terrain_patches_from_the_scenario() -> None:
    sc = load_scenario("straight", [
        "duration_s=1.0",
        "terrain.patches=[{soil={preset='lete-sand'}, rectangle=[2.0, -1.0, 4.0, 1.0]},"
        " {soil={preset='rubicon-sandy-loam'}, polygon=[[5.0, -1.0], [7.0, -1.0], [6.0, 1.0]]}]",
    ])
    terrain = build_closed_loop(sc).simulator.terrain
    assert terrain.soil_at(3.0, 0.0) != terrain.soil_at(0.0, 0.0)
    assert terrain.soil_at(6.0, 0.0) != terrain.soil_at(3.0, 0.0)
    with pytest.raises(ScenarioError, match="exactly one of"):
        load_scenario("straight", ["terrain.patches=[{soil={preset='lete-sand'}}]"])


def test_loopshaped_slip_gains_are_scheduled_on_speed() -> None:
    sc = load_scenario("paper-right-bend", ["duration_s=2.5",
                                            "controller.slip_gains='loopshaped'"])
    loop = build_closed_loop(sc, "model-based/qp-exact")
    sched = loop.controller.slip_schedule  # type: ignore[attr-defined]
    assert sched is not None
    kp1, _ = sched.gains_at(1.0)
    kp2, _ = sched.gains_at(2.0)
    assert kp2 > kp1 > 0.0  # the design raises the gain with speed (plant gain ~ 1/v)
    r = loop.run()
    servo = loop.controller.slip_servo  # type: ignore[attr-defined]
    assert (servo.kp, servo.ki) == pytest.approx(sched.gains_at(r["meas_vx"][-1]))
    assert r.metrics.stable


@pytest.mark.parametrize("stack", ["baseline", "model-based/qp"])
def test_stack_log_values_match_diagnostics(stack: str) -> None:
    loop = build_closed_loop(load_scenario("paper-right-bend", ["duration_s=0.5"]), stack)
    r = loop.run()
    ctrl = loop.controller
    diag = ctrl.diagnostics
    vals = dict(zip(ctrl.LOG_FIELDS, ctrl.log_values(), strict=True))  # type: ignore[attr-defined]
    for key, v in diag.items():
        if isinstance(v, np.ndarray):
            for i in range(4):
                np.testing.assert_equal(vals[f"{key}_{i + 1}"], v[i]) if key != "torques" else None
        elif isinstance(v, bool | int | float) and key != "t":
            assert vals[key] == pytest.approx(float(v), nan_ok=True)
    assert r["ctrl_F_X"][-1] == pytest.approx(diag["F_X"])


class _ListLogged:
    """A stack seen through an adapter without ``log_into``: the runner then logs it
    through the row list."""

    def __init__(self, inner) -> None:  # type: ignore[no-untyped-def]
        self._inner = inner
        self.LOG_FIELDS = inner.LOG_FIELDS

    def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
        if name == "log_into":
            raise AttributeError(name)
        return getattr(self._inner, name)


@pytest.mark.parametrize("stack", ["baseline", "model-based/qp", "model-based/pinv"])
def test_direct_log_equals_the_row_list_log(stack: str) -> None:
    """The fast path (plant and stack write their fields into the row, compiled) and
    the row-list path give the same log, bit for bit."""
    sc = load_scenario("paper-right-bend", ["duration_s=1.0"])
    fast = build_closed_loop(sc, stack).run()
    loop = build_closed_loop(sc, stack)
    loop.controller = _ListLogged(loop.controller)  # type: ignore[assignment]
    slow = loop.run()
    assert fast.columns == slow.columns
    timed = fast.columns.index("ctrl_alloc_time_s")  # a wall-clock time: not repeatable
    keep = [i for i in range(len(fast.columns)) if i != timed]
    np.testing.assert_array_equal(fast.data[:, keep], slow.data[:, keep])


@pytest.mark.parametrize("stack", ["baseline", "model-based/qp", "model-based/qp-exact"])
def test_log_into_writes_log_values(stack: str) -> None:
    loop = build_closed_loop(load_scenario("paper-right-bend", ["duration_s=0.2"]), stack)
    sim, ctrl = loop.simulator, loop.controller
    for k in range(150):
        ctrl.step(k * 1e-3, sim.measure())
        sim.step((1.0, 1.2, 0.8, 1.0))
    for obj in (sim, ctrl):
        n = len(obj.LOG_FIELDS)  # type: ignore[attr-defined]
        row = np.full(n + 5, np.nan)
        obj.log_into(row, 3)  # type: ignore[attr-defined]
        # (the baseline logs NaN for its desired slips: compare NaN as equal)
        np.testing.assert_array_equal(row[3:3 + n], obj.log_values())  # type: ignore[attr-defined]
        assert np.isnan(row[:3]).all() and np.isnan(row[3 + n:]).all()


def test_a_controller_returning_three_torques_gets_a_named_error() -> None:
    """The direct log's kernel does not bounds-check, so the runner checks the torques
    (found in review): three torques raise a ParameterError naming the stack."""
    from qprover.errors import ParameterError

    sc = load_scenario("paper-right-bend", ["duration_s=0.05"])
    loop = build_closed_loop(sc, "model-based/qp")
    step = loop.controller.step
    loop.controller.step = lambda t, m: step(t, m)[:3]  # type: ignore[method-assign]
    with pytest.raises(ParameterError, match=r"model-based/qp torques .* expected 4"):
        loop.run()


@pytest.mark.parametrize("bad", [lambda tau: tau.reshape(4, 1), lambda tau: list(tau[:3])],
                         ids=["column", "three-in-a-list"])
def test_malformed_torques_get_the_named_error(bad) -> None:
    from qprover.errors import ParameterError

    sc = load_scenario("paper-right-bend", ["duration_s=0.05"])
    loop = build_closed_loop(sc, "model-based/qp")
    step = loop.controller.step
    loop.controller.step = lambda t, m: bad(step(t, m))  # type: ignore[method-assign]
    with pytest.raises(ParameterError, match="torques"):
        loop.run()


def test_log_io_writes_each_number_in_its_column() -> None:
    """The log's measurement block: the pose and velocities at ``start``, the wheel
    speeds and the torques at ``wheels``; nothing else in the row is touched."""
    from planar_sim.compiled_loop import log_io

    row = np.full(30, np.nan)
    log_io(row, 2, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, np.array([7.0, 8.0, 9.0, 10.0]),
           np.array([11.0, 12.0, 13.0, 14.0]), 17)
    expected = np.full(30, np.nan)
    expected[2:8] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    expected[17:25] = np.arange(7.0, 15.0)
    np.testing.assert_array_equal(row, expected)  # NaN where nothing was written


@pytest.mark.parametrize("stack", ["model-based/qp", "adaptive/pinv", "baseline"])
def test_ideal_sensors_log_the_plant_as_measured(stack: str) -> None:
    """With ideal sensors the measurement columns are the plant's, sample for sample
    (both are the state at the period's start), and the torques are the stack's, finite."""
    r = run_scenario(load_scenario("paper-right-bend", ["duration_s=2.0"]), stack)
    for q in ("x", "y", "psi", "vx", "vy", "yaw_rate"):
        np.testing.assert_array_equal(r[f"meas_{q}"], r[q])
    for i in range(1, 5):
        np.testing.assert_array_equal(r[f"meas_omega_{i}"], r[f"omega_{i}"])
        tau = np.asarray(r[f"torque_{i}"])
        assert np.all(np.isfinite(tau)) and np.ptp(tau) > 0.1, i


def test_check_option_names_lists_what_every_part_takes(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A key no stack (or no allocator) takes is refused with the options any of them
    takes; a key some stack takes passes (which stacks take it is
    ``check_stack_options``'s question); a table whose parts do not all say what they
    take is left to their constructors."""
    from planar_sim.runner import check_option_names
    from qprover import allocation, control

    check_option_names(load_scenario("paper-right-bend-stall-recovery"))  # options some take
    sc = load_scenario("straight", ["controller.allocator.wieghts=[1.0, 4.0]"])
    with pytest.raises(ScenarioError) as info:
        check_option_names(sc)
    text = str(info.value)
    assert text.startswith("controller.allocator.wieghts is not an option of any of the "
                           "allocators (did you mean 'weights'?): the allocators take some of [")
    every = set().union(*(n for a in allocation.available()
                          if (n := allocation.options_of(a)) is not None))
    assert all(repr(name) in text for name in every)
    sc = load_scenario("straight", ["controller.options.low_sped=0.3"])
    with pytest.raises(ScenarioError, match=r"controller\.options\.low_sped .*'low_speed'"):
        check_option_names(sc)
    undeclared = {**control.family_options(), "model-based": None}
    monkeypatch.setattr(control, "family_options", lambda: undeclared)
    check_option_names(sc)  # an outside family might take it: its constructor will say
