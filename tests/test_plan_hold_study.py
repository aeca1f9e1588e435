"""The plan-hold study (``qprover analyze plan-hold``): its metric by hand, its
refusals, its table and its place as a subcommand."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from analysis import plan_hold
from qprover.errors import ParameterError


def test_largest_wrench_step_by_hand() -> None:
    log = {"ctrl_F_X": np.array([0.0, 1.0, 11.0, 8.0, 30.0, 31.0]),
           "ctrl_mpc_active": np.array([1.0, 1.0, 1.0, 1.0, 0.0, 1.0])}
    # steps 1, 10, 3 between active periods; 22 (into a fallback) and 1 (out of it) not
    assert plan_hold.largest_wrench_step(log) == 10.0
    log["ctrl_mpc_active"] = np.array([1.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    assert plan_hold.largest_wrench_step(log) is None
    with pytest.raises(ParameterError, match="no column 'ctrl_mpc_active'"):
        plan_hold.largest_wrench_step({"ctrl_F_X": np.zeros(3)})


def test_a_row_is_the_run_with_that_hold() -> None:
    """The row's metrics are those of the same run made by hand, and the ramp's largest
    step is far below the zero hold's on the lane change."""
    from planar_sim.runner import run_scenario
    from planar_sim.scenario import load_scenario

    rows = {h: plan_hold.hold_row("lane-change", "predictive/qp", h, ["duration_s=3"])
            for h in ("zero", "ramp")}
    by_hand = run_scenario(load_scenario("lane-change", [
        "duration_s=3", "controller.options.plan_hold='ramp'"]), "predictive/qp")
    timing = {"wall_time_s", "realtime_factor", "allocation_time_us_median",
              "allocation_time_us_p99"}
    mine = {k: v for k, v in rows["ramp"].metrics.items() if k not in timing}
    assert mine == {k: v for k, v in by_hand.metrics.to_dict().items() if k not in timing}
    assert len(mine) > 10
    z, r = rows["zero"].largest_wrench_step_N, rows["ramp"].largest_wrench_step_N
    assert z is not None and r is not None and r < 0.2 * z
    assert rows["ramp"].hold == "ramp" and rows["zero"].metrics != rows["ramp"].metrics


@pytest.mark.parametrize(("args", "message"), [
    (("lane-change", "model-based/qp", "ramp", ()), "expected a predictive stack"),
    (("lane-change", "predictive/qp", "cubic", ()), "--hold = 'cubic': expected one of"),
    (("lane-change", "predictive/qp", "ramp", ("controller.options.plan_hold='zero'",)),
     "plan_hold is the study's --hold"),
])
def test_refusals_name_what_is_wrong(args: tuple, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ParameterError, match=message):
        plan_hold.hold_row(*args)


def test_cli_writes_the_table_and_the_json(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    code = plan_hold.cli(["--scenario", "lane-change", "--hold", "zero", "--hold", "ramp",
                          "--set", "duration_s=2", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "dF max N" in out and "lane-change" in out and " ramp " in out
    rows = json.loads((tmp_path / "holds.json").read_text())["rows"]
    assert [r["hold"] for r in rows] == ["zero", "ramp"]
    assert all(r["metrics"]["stable"] for r in rows)
    assert plan_hold.cli(["--scenario", "lane-change", "--stack", "baseline",
                          "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_defaults_are_the_predictive_scenarios() -> None:
    from planar_sim.scenario import builtin_names

    assert set(plan_hold.DEFAULT_SCENARIOS) <= set(builtin_names())
    assert plan_hold.DEFAULT_STACKS == ("predictive/qp",)


# -- over nudged starts: the runs, the paired comparison, the command line ---------------

def _row(hold: str, rms: list[float], steps: list[float | None] | None = None,
         nudges: list[float] | None = None) -> plan_hold.HoldRow:
    nudges = nudges if nudges is not None else [1e-12 * (k + 1) for k in range(len(rms) - 1)]
    steps = steps if steps is not None else [1.0] * len(rms)

    def m(v: float) -> dict:  # type: ignore[type-arg]
        return {"rms_cross_track_m": v, "max_cross_track_m": 2 * v,
                "torque_change_rms_Nm": 0.5, "stable": True}

    return plan_hold.HoldRow(
        scenario="s", stack="predictive/qp", hold=hold, largest_wrench_step_N=steps[0],
        metrics=m(rms[0]),
        nudged=tuple(plan_hold.NudgedRun(dy, st, m(v))
                     for dy, st, v in zip(nudges, steps[1:], rms[1:], strict=True)))


def test_paired_holds_by_hand() -> None:
    """Differences -0.1 .. -0.5 and +0.6 (ranks 1-6, W+ = 6): of the 64 sign patterns, 14
    have W+ <= 6, so the exact two-sided p is 2 * 14 / 64 = 0.4375."""
    ref = _row("zero", [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    other = _row("ramp", [0.9, 1.8, 2.7, 3.6, 4.5, 6.6])
    (q,) = plan_hold.paired_holds([ref, other], metrics=["rms_cross_track_m"])
    assert (q.hold, q.against, q.n, q.lower, q.higher) == ("ramp", "zero", 6, 5, 1)
    assert q.median_difference == pytest.approx(-0.25)  # between -0.3 and -0.2
    assert q.p_value == pytest.approx(0.4375)
    # every difference 0: no evidence either way; a hold against itself
    (same,) = plan_hold.paired_holds([ref, _row("linear", [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])],
                                     metrics=["rms_cross_track_m"])
    assert (same.lower, same.higher, same.median_difference, same.p_value) == (0, 0, 0.0, 1.0)


def test_paired_holds_skips_what_cannot_be_paired() -> None:
    ref = _row("zero", [1.0, 2.0, 3.0], steps=[None, 4.0, None])
    other = _row("ramp", [0.5, 1.0, 1.5], steps=[1.0, 2.0, 3.0])
    (q,) = plan_hold.paired_holds([ref, other], metrics=["largest_wrench_step_N"])
    assert (q.n, q.lower, q.median_difference) == (1, 1, -2.0)  # only the pair with a step
    none = _row("ramp", [0.5, 1.0, 1.5], steps=[None, None, None])
    (q,) = plan_hold.paired_holds([ref, none], metrics=["largest_wrench_step_N"])
    assert (q.n, q.median_difference, q.p_value) == (0, None, None)
    moved = _row("ramp", [0.5, 1.0, 1.5], nudges=[1e-9, 2e-9])  # other starts: not paired
    assert plan_hold.paired_holds([ref, moved]) == []
    assert plan_hold.paired_holds([ref]) == []
    assert [q.metric for q in plan_hold.paired_holds([ref, other])] == list(
        plan_hold.PAIRED_METRICS)


def test_nudged_runs_are_the_runs_of_those_starts() -> None:
    from planar_sim.runner import run_scenario
    from planar_sim.scenario import load_scenario

    row = plan_hold.hold_row("lane-change", "predictive/qp", "ramp", ["duration_s=1.5"],
                             nudges=[1e-3, -1e-3])
    assert [n.nudge_m for n in row.nudged] == [1e-3, -1e-3]
    by_hand = run_scenario(load_scenario("lane-change", [
        "duration_s=1.5", "controller.options.plan_hold='ramp'", "initial.y=-1e-3"]),
        "predictive/qp").metrics.to_dict()
    timing = {"wall_time_s", "realtime_factor", "allocation_time_us_median",
              "allocation_time_us_p99"}
    mine = row.nudged[1].metrics
    assert {k: v for k, v in mine.items() if k not in timing} == {
        k: v for k, v in by_hand.items() if k not in timing}
    # a 1 mm move shows in the tracking: the three runs are three different runs
    rms = row.values("rms_cross_track_m")
    assert len(set(rms)) == 3 and rms[0] == row.metrics["rms_cross_track_m"]


@pytest.mark.parametrize(("kw", "message"), [
    ({"nudges": [0.0]}, r"nudge = 0\.0: expected a finite move"),
    ({"nudges": [2e-3]}, r"nudge = 0\.002: expected a finite move"),
    ({"overrides": ["initial.y=0.1"], "nudges": [1e-9]}, "initial.y is the study's nudge"),
])
def test_nudge_refusals(kw: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ParameterError, match=message):
        plan_hold.hold_row("lane-change", "predictive/qp", "ramp", **kw)


def test_cli_with_nudges_writes_the_pairs(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    code = plan_hold.cli(["--scenario", "lane-change", "--hold", "zero", "--hold", "ramp",
                          "--nudge", "1e-3", "--nudge=-1e-3", "--set", "duration_s=1.5",
                          "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "median [min, max]" in out and "paired, start by start" in out
    assert out.count("  3/3  ") == 2  # each hold: 3 stable runs of 3 (as built, 2 moves)
    data = json.loads((tmp_path / "holds.json").read_text())
    assert [len(r["nudged"]) for r in data["rows"]] == [2, 2]
    assert {(p["hold"], p["against"], p["n"]) for p in data["paired"]} == {("ramp", "zero", 3)}
    assert plan_hold.cli(["--scenario", "lane-change", "--nudge", "0.5",
                          "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "y").exists()
