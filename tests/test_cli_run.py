"""The command line: run, compare, scenarios, scenario show, analyze slip-loop, errors."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from analysis.cli import app

runner = CliRunner()
SHORT = ["--set", "duration_s=1.0"]


def test_run_writes_everything(tmp_path: Path) -> None:
    res = runner.invoke(app, ["run", "straight", "-c", "model-based/qp-exact", *SHORT,
                              "--out", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    names = {p.name for p in tmp_path.iterdir()}
    assert {"metrics.json", "log.parquet", "scenario.toml", "trace.png", "heading.png",
            "speed.png", "slips.png", "torques.png", "allocation.png"} <= names
    meta = json.loads((tmp_path / "metrics.json").read_text())
    assert meta["stack"] == "model-based/qp-exact" and meta["stable"] is True
    assert len(pd.read_parquet(tmp_path / "log.parquet")) == 1000
    # The resolved scenario reproduces the run's duration override.
    assert "duration_s = 1.0" in (tmp_path / "scenario.toml").read_text()


def test_compare_two_stacks(tmp_path: Path) -> None:
    res = runner.invoke(app, ["compare", "straight", "--controllers", "baseline,model-based/pinv",
                              *SHORT, "--out", str(tmp_path), "-q", "--no-figures"])
    assert res.exit_code == 0, res.output
    comp = json.loads((tmp_path / "comparison.json").read_text())["stacks"]
    assert set(comp) == {"baseline", "model-based/pinv"}
    assert "rms_cross_track_m" in comp["baseline"]
    assert (tmp_path / "model-based_pinv" / "log.parquet").exists()


def test_invalid_input_exits_2_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "out"
    for args in (["run", "straight", "--set", "controller.gains.k_f=-1"],
                 ["run", "straight", "--set", "duration_s=-1"],
                 ["run", "no-such-scenario"],
                 ["run", "straight", "-c", "model-based/nope"],
                 ["compare", "straight", "--controllers", "baseline,bogus"]):
        res = runner.invoke(app, [*args, "--out", str(out), "-q"])
        assert res.exit_code == 2, (args, res.output)
        assert not out.exists(), args
    res = runner.invoke(app, ["run", "straight", "--set", "controller.gains.k_f=-1",
                              "--out", str(out)])
    assert "controller.gains.k_f" in res.output and "-1" in res.output


def test_scenarios_and_show() -> None:
    res = runner.invoke(app, ["scenarios"])
    assert res.exit_code == 0 and "paper-right-bend" in res.output and "figure-eight" in res.output
    res = runner.invoke(app, ["scenario", "show", "paper-right-bend"])
    assert res.exit_code == 0 and 'path = "right-bend"' in res.output
    assert runner.invoke(app, ["scenario", "show", "nope"]).exit_code == 2


def test_analyze_slip_loop_margins(tmp_path: Path) -> None:
    res = runner.invoke(app, ["analyze", "slip-loop", "--out", str(tmp_path), "--no-figures"])
    assert res.exit_code == 0, res.output
    rows = json.loads((tmp_path / "margins.json").read_text())
    rows = rows["rows"] if isinstance(rows, dict) else rows
    keys = {"v0", "s0", "kp", "ki", "pm_deg", "ms", "bandwidth"}
    assert keys <= set(rows[0])


def test_ctrl_c_during_compare_keeps_what_ran(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from planar_sim import runner as runner_mod

    real_run = runner_mod.ClosedLoop.run
    calls = {"n": 0}

    def run_then_interrupt(self, progress=None, **kw):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == 2:  # Ctrl-C in the second stack, after 300 control steps
            ctrl = self.controller
            real_step = ctrl.step
            count = {"k": 0}

            def step(t, m):  # type: ignore[no-untyped-def]
                count["k"] += 1
                if count["k"] > 300:
                    raise KeyboardInterrupt
                return real_step(t, m)

            ctrl.step = step
        return real_run(self, progress, **kw)

    monkeypatch.setattr(runner_mod.ClosedLoop, "run", run_then_interrupt)
    res = runner.invoke(app, ["compare", "straight", "--controllers",
                              "baseline,model-based/pinv,model-based/qp", *SHORT,
                              "--out", str(tmp_path), "-q", "--no-figures"])
    assert res.exit_code == 130, res.output
    assert "Traceback" not in res.output
    record = json.loads((tmp_path / "comparison.json").read_text())
    assert record["complete"] is False and record["interrupted"] is True
    assert record["not_run"] == ["model-based/qp"]  # the third never started
    comp = record["stacks"]
    assert list(comp) == ["baseline", "model-based/pinv"]
    assert comp["baseline"]["partial"] is False and comp["baseline"]["status"] == "stable"
    assert comp["model-based/pinv"]["partial"] is True
    assert comp["model-based/pinv"]["status"] == "interrupted"
    assert len(pd.read_parquet(tmp_path / "model-based_pinv" / "log.parquet")) == 300
    meta = json.loads((tmp_path / "model-based_pinv" / "metrics.json").read_text())
    assert meta["partial"] is True and meta["status"] == "interrupted"
    assert meta["recovered"] is False and meta["diverged_at_s"] is None
    assert "interrupted: 1 of 3 stacks finished" in res.output


@pytest.mark.parametrize("name", ["wong-reece-curves", "wong-reece-published",
                                  "wong-reece-mismatch", "envelope", "estimation",
                                  "sensitivity", "loopshaped-vs-table1", "stall-guard",
                                  "stall-recovery", "plan-hold", "map-cell"])
def test_every_study_module_is_an_analyze_subcommand(name):
    """`qprover analyze NAME --help` reaches the study's own parser (exit 0, its usage)."""
    from analysis.cli import _ARGV_STUDIES

    r = CliRunner().invoke(app, ["analyze", name, "--help"])
    assert r.exit_code == 0, r.output
    assert "usage:" in r.output and "--out" in r.output
    assert name in _ARGV_STUDIES


def _three_stacks(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``qprover compare``'s every stack made three: one of each kind of refusal."""
    from qprover import control

    monkeypatch.setattr(control, "available",
                        lambda: ["baseline", "model-based/pinv", "model-based/qp"])


def test_compare_leaves_out_the_stacks_that_do_not_take_the_options(
        tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The stall-recovery bend's options are the qp stacks': the baseline takes no
    ``low_speed``, and pinv's second allocator no ``weights``. Every stack compared,
    those two are left out, said and listed; the run is complete."""
    _three_stacks(monkeypatch)
    res = runner.invoke(app, ["compare", "paper-right-bend-stall-recovery", "--set",
                              "duration_s=0.3", "--out", str(tmp_path), "--no-figures"])
    assert res.exit_code == 0, res.output
    record = json.loads((tmp_path / "comparison.json").read_text())
    assert list(record["stacks"]) == ["model-based/qp"]
    assert record["not_applicable"] == {"baseline": ["low_speed"],
                                        "model-based/pinv": ["weights"]}
    assert record["complete"] and record["not_run"] == []
    assert "note: baseline not run: it does not take the scenario's option(s) " \
           "['low_speed']" in res.output
    assert not (tmp_path / "baseline").exists()


def test_compare_of_a_named_stack_that_does_not_take_the_options_is_an_error(
        tmp_path: Path) -> None:
    res = runner.invoke(app, ["compare", "paper-right-bend-stall-recovery", "--controllers",
                              "baseline,model-based/qp", "--out", str(tmp_path), "-q"])
    assert res.exit_code == 2, res.output
    text = " ".join(res.output.split())
    assert ("controller.options.low_speed: stack 'baseline' does not take this option (an "
            "option of the model-based, adaptive and predictive stacks)") in text, text
    assert not tmp_path.exists() or not any(tmp_path.iterdir())


def test_an_option_no_stack_takes_is_an_error(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A misspelt option is taken by no stack: an error that names its key path and the
    closest option, not a stack left out (nor an empty comparison)."""
    _three_stacks(monkeypatch)
    res = runner.invoke(app, ["compare", "straight", "--set", "controller.options.low_sped=0.3",
                              "--out", str(tmp_path), "-q"])
    assert res.exit_code == 2, res.output
    text = " ".join(res.output.split())
    assert ("controller.options.low_sped is not an option of any of the stacks (did you mean "
            "'low_speed'?): the stacks take some of ['allocator_options', ") in text, text
    assert "stack 'baseline' takes" not in text  # not the first stack's list: every one's
    from qprover import control

    every = set().union(*(n for n in control.family_options().values() if n is not None))
    listed = text[text.index("the stacks take some of ["):].split("]")[0]
    assert {name.strip(" '") for name in listed.split("[")[1].split(",")} == every
    assert "not run" not in text
    assert not tmp_path.exists() or not any(tmp_path.iterdir())


@pytest.mark.parametrize(("stack", "override", "said"), [
    ("model-based/qp", "controller.allocator.wieghts=[1.0, 4.0]",
     "controller.allocator.wieghts is not an option of any of the allocators (did you mean "
     "'weights'?): allocator 'qp' takes some of ['backend', 'backend_options', "),
    ("model-based/pinv", "controller.allocator.wieghts=[1.0, 4.0]",
     "(did you mean 'weights'?): allocator 'pinv' takes no options"),
    ("baseline", "controller.allocator.wieghts=[1.0, 4.0]",
     "(did you mean 'weights'?): stack 'baseline' has no allocator"),
    ("model-based/pinv", "controller.allocator.weights=[1.0, 4.0]",
     "controller.allocator.weights: stack 'model-based/pinv' does not take this option (an "
     "option of the qp and qp-exact allocators)"),
    ("model-based/qp", "controller.options.low_speed_allocator_options={wieghts=[3.0, 4.0]}",
     "controller.options.low_speed_allocator_options.wieghts is not an option of any of the "
     "allocators (did you mean 'weights'?): allocator 'qp' takes some of ['backend', "),
    ("predictive/qp", 'controller.options.plan_hld="ramp"',
     "controller.options.plan_hld is not an option of any of the stacks (did you mean "
     "'plan_hold'?): stack 'predictive/qp' takes some of ['allocator_options', "),
])
def test_a_run_names_the_option_it_refuses_by_its_key_path(tmp_path: Path, stack: str,
                                                           override: str, said: str) -> None:
    out = tmp_path / "o"
    res = runner.invoke(app, ["run", "straight", "-c", stack, "--set", override,
                              "--out", str(out), "-q"])
    assert res.exit_code == 2, res.output
    text = " ".join(res.output.split())
    assert said in text, text
    assert "TypeError" not in text and "__init__" not in text
    assert not out.exists()


def test_the_baseline_leaves_an_allocator_option_alone() -> None:
    """An allocator option some allocator takes is not the baseline's concern: a scenario
    with one runs the baseline (it did before the options were checked up front)."""
    from planar_sim.runner import check_stack_options
    from planar_sim.scenario import load_scenario

    sc = load_scenario("straight", ["controller.allocator.weights=[1.0, 4.0]"])
    check_stack_options(sc, "baseline")
    check_stack_options(sc, "model-based/qp")


@pytest.mark.parametrize(("args", "said"), [
    (["-c", "model-based/qpp"], "<builtin straight>: stack 'model-based/qpp' is unknown (did "
                                "you mean 'model-based/qp'?): expected one of ['baseline', "),
    (["--set", "controller.stack='mb/qp'"], "controller.stack = 'mb/qp': expected one of "
                                            "['baseline', "),
])
def test_an_unknown_stack_is_named_where_it_was_asked_for(tmp_path: Path, args: list[str],
                                                          said: str) -> None:
    """A stack asked for on the command line is named as such (with the closest name);
    the scenario's own ``controller.stack`` by its key path."""
    out = tmp_path / "o"
    res = runner.invoke(app, ["run", "straight", *args, "--out", str(out), "-q"])
    assert res.exit_code == 2, res.output
    assert said in " ".join(res.output.split()), res.output
    assert not out.exists()


@pytest.mark.parametrize(("stack", "sets", "notes"), [
    ("baseline", ["controller.allocator.weights=[1.0, 4.0]"], ["[controller.allocator]"]),
    ("model-based/qp", ["controller.estimator.frozen=true"], ["[controller.estimator]"]),
    ("adaptive/qp", ["controller.estimator.frozen=true",
                     "controller.allocator.weights=[1.0, 4.0]"], []),
])
def test_run_notes_a_table_its_stack_does_not_use(tmp_path: Path, stack: str,
                                                  sets: list[str], notes: list[str]) -> None:
    """A scenario may set a table for other stacks than the one run (the baseline has no
    allocator, only the adaptive stacks an estimator); ``run`` says so rather than
    leaving it unsaid."""
    args = ["run", "straight", "-c", stack, "--set", "duration_s=0.05",
            "--out", str(tmp_path / "o"), "--no-figures"]
    for s in sets:
        args += ["--set", s]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    said = [line for line in res.output.splitlines() if line.startswith("note:")]
    assert said == [f"note: {stack} does not use the scenario's {t} (it is for other stacks)"
                    for t in notes]
