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
