"""Issue 12: the command line as a new user meets it (bad inputs, Ctrl-C, exit codes,
file modes, tables, the regression's golden file). Every CLI case checks the exit code
and that no traceback is printed; runs are short (``duration_s`` 0.2-1 s)."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest
from rich.console import Console
from typer.testing import CliRunner

from analysis.cli import app
from planar_sim import jobs as jobs_mod
from planar_sim import regression
from planar_sim import runner as runner_mod
from planar_sim.jobs import metrics_table
from planar_sim.scenario import MAX_PHYSICS_STEPS, ScenarioError, load_scenario

cli = CliRunner()
SHORT = ["--set", "duration_s=0.2"]


def _ok(res, code: int) -> None:  # type: ignore[no-untyped-def]
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output, res.output
    assert not isinstance(res.exception, Exception) or isinstance(res.exception, SystemExit), \
        res.exception


# -- 1. built-in names first ----------------------------------------------------------


def test_folder_named_like_a_builtin_does_not_hide_it(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.chdir(tmp_path)
    (tmp_path / "circle").mkdir()
    (tmp_path / "straight").mkdir()
    assert load_scenario("circle").name == "circle"
    res = cli.invoke(app, ["run", "straight", *SHORT, "--out", "straight", "-q", "--no-figures"])
    _ok(res, 0)
    _ok(cli.invoke(app, ["scenarios"]), 0)
    # a missing .toml is read as a file and named as such
    res = cli.invoke(app, ["run", "nope.toml", "--out", "o", "-q"])
    _ok(res, 2)
    assert "no such scenario file" in res.output


# -- 3. compile outside the timed loop -------------------------------------------------


def test_compile_time_is_not_in_the_timed_run(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    def slow_warm_up(self) -> float:  # type: ignore[no-untyped-def]
        if self.needs_warm_up():
            time.sleep(1.0)
            runner_mod._WARMED.add(runner_mod._warm_key(self))
            return 1.0
        return 0.0

    # Load the kernels in this process first, so that the timed run below holds no real
    # compile (run alone on a cold or busy machine it otherwise might).
    sc = load_scenario("straight", ["duration_s=0.2"])
    runner_mod.build_closed_loop(sc, sc.controller.stack).warm_up()
    monkeypatch.setattr(runner_mod, "_WARMED", set())
    monkeypatch.setattr(runner_mod.ClosedLoop, "warm_up", slow_warm_up)
    monkeypatch.setattr(jobs_mod, "_said", set())
    res = cli.invoke(app, ["run", "straight", *SHORT, "--out", str(tmp_path), "--no-figures"])
    _ok(res, 0)
    assert res.output.count(jobs_mod.COMPILING) == 1
    meta = json.loads((tmp_path / "metrics.json").read_text())
    assert meta["compile_time_s"] == 1.0
    assert meta["wall_time_s"] < 0.9  # 0.2 s simulated: far less than the 1 s "compile"


def test_a_compare_says_it_compiles_once_in_a_log(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Off a terminal (a CI log), the compile notice is one line for the whole process,
    not one for each stack that warms up."""
    warmed = []

    def quick_warm_up(self) -> float:  # type: ignore[no-untyped-def]
        if self.needs_warm_up():
            warmed.append(self.stack)
            runner_mod._WARMED.add(runner_mod._warm_key(self))
        return 0.0

    monkeypatch.setattr(runner_mod, "_WARMED", set())
    monkeypatch.setattr(runner_mod.ClosedLoop, "warm_up", quick_warm_up)
    monkeypatch.setattr(jobs_mod, "_said", set())
    res = cli.invoke(app, ["compare", "straight", "--controllers", "baseline,model-based/pinv",
                           *SHORT, "--out", str(tmp_path), "--no-figures"])
    _ok(res, 0)
    assert warmed == ["baseline", "model-based/pinv"]
    assert res.output.count(jobs_mod.COMPILING) == 1


def test_warm_up_runs_once_per_kind_and_keeps_the_run_identical(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(runner_mod, "_WARMED", set())
    sc = load_scenario("straight", ["duration_s=0.2"])
    loop = runner_mod.build_closed_loop(sc, "model-based/qp")
    assert loop.needs_warm_up()
    cold = loop.run(warm_up=False)
    assert loop.warm_up() > 0.0 and not loop.needs_warm_up()
    assert loop.warm_up() == 0.0
    warm = loop.run()
    # the throwaway copy leaves the run untouched (all but the measured solve times)
    import numpy as np

    keep = [i for i, c in enumerate(cold.columns) if "time" not in c]
    assert cold.columns == warm.columns
    np.testing.assert_array_equal(cold.data[:, keep], warm.data[:, keep])


# -- 5. values that used to pass validation and then crash ----------------------------


@pytest.mark.parametrize(("override", "key"), [
    ("initial.x=nan", "initial.x"),
    ("seed=-1", "seed"),
    ("seed=true", "seed"),
    ("simulation.dt=1e-9", "simulation.dt"),
    ("initial.vx=200", "initial.vx"),
    ("initial.wheel_speeds=[2000.0, 0.0, 0.0, 0.0]", "initial.wheel_speeds.0"),
    # a quoted number or a boolean is not read as a number (pydantic's lax mode, and
    # float() in the library's checks, would convert both)
    ('duration_s="7"', "duration_s = '7'"),
    ("initial.vx=true", "initial.vx = True"),
    ('controller.gains.k_f="2"', "controller.gains.k_f = '2'"),
    ('initial.wheel_speeds=[0, 0, 0, "1"]', "initial.wheel_speeds.3 = '1'"),
    ('reference.cruise_speed="1.0"', "reference.cruise_speed = '1.0'"),
    ('simulation.options.lateral_cap="5"', "lateral_cap = '5'"),
])
def test_bad_values_exit_2_naming_the_key(tmp_path: Path, override: str, key: str) -> None:
    out = tmp_path / "out"
    res = cli.invoke(app, ["run", "straight", "--set", override, "--out", str(out), "-q"])
    _ok(res, 2)
    assert key in res.output
    assert not out.exists()


def test_number_of_steps_is_bounded() -> None:
    with pytest.raises(ScenarioError, match="physics steps") as info:
        load_scenario("straight", ["duration_s=600", "simulation.dt=1e-5"])
    assert f"{MAX_PHYSICS_STEPS:,}" in str(info.value)


# -- 6. error wording: key path, value, expectation ------------------------------------


@pytest.mark.parametrize(("override", "present", "absent"), [
    ("controller.allocator.weights=[1.0]", ["controller.allocator.weights"],
     ["controller.weights"]),
    ("simulation.options.substeps=0", ["simulation.options.substeps = 0"],
     ["simulation.substeps"]),
    ("simulation.options.bogus=1", ["simulation.options.bogus", "lateral_relaxation"],
     ["'vehicle'", "'dt'", "'seed'"]),
    ('controller.allocator.backend="qpsolvers:nope"',
     ["controller.allocator.backend = 'qpsolvers:nope'"], []),
    ("controller.slip_gains.kp=-300", ["controller.slip_gains.kp = -300", ">= 0"],
     ["SlipGainsSpec", "literal"]),
    ("terrain.patches=[{soil={preset='lete-sand'}, rectangle=[1.0, 2.0]}]",
     ["terrain.patches.0.rectangle = [1.0, 2.0]", "expected 4 values"],
     ["rectangle.2", "Field required"]),
    ("duration_s=nan", ["duration_s = nan", "not finite"], ["600"]),
    # a stack option the scenario sets from a key of its own: that key, not a clash
    # (rate_hz, gains: a TypeError) or an option silently overridden (s_max, slip_kp)
    ("controller.options.rate_hz=500", ["'rate_hz' is the scenario's own controller.rate_hz"],
     ["TypeError"]),
    ("controller.options.gains={k_f=1.0}", ["'gains' is the scenario's own [controller.gains]"],
     ["TypeError"]),
    ("controller.options.s_max=0.5", ["'s_max' is the scenario's own controller.s_max"], []),
    ("controller.options.slip_kp=100", ["'slip_kp' is the scenario's own [controller.slip_gains]"],
     []),
    ("controller.options.allocator_options={weights=[1.0, 4.0]}",
     ["'allocator_options' is the scenario's own [controller.allocator]"], []),
])
def test_error_wording(tmp_path: Path, override: str, present: list[str],
                       absent: list[str]) -> None:
    res = cli.invoke(app, ["run", "straight", "-c", "model-based/qp", "--set", override,
                           "--out", str(tmp_path / "o"), "-q"])
    _ok(res, 2)
    text = " ".join(res.output.split())
    for p in present:
        assert p in text, (p, res.output)
    for a in absent:
        assert a not in text, (a, res.output)


def test_missing_field_is_named_plainly(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('name = "s"\n')
    res = cli.invoke(app, ["run", str(f), "--out", str(tmp_path / "o"), "-q"])
    _ok(res, 2)
    assert "duration_s is missing" in res.output and "{...}" not in res.output


# -- 9, 10. Ctrl-C in run; one exit-code rule ------------------------------------------


def _patch_step(monkeypatch, which: int, exc: type[BaseException], after: int = 100) -> None:  # type: ignore[no-untyped-def]
    real_run = runner_mod.ClosedLoop.run
    calls = {"n": 0}

    def run(self, progress=None, **kw):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        if calls["n"] == which:
            real_step, count = self.controller.step, {"k": 0}

            def step(t, m):  # type: ignore[no-untyped-def]
                count["k"] += 1
                if count["k"] > after:
                    raise exc() if exc is KeyboardInterrupt else exc("forced", last_state=None)
                return real_step(t, m)

            self.controller.step = step
        return real_run(self, progress, **kw)

    monkeypatch.setattr(runner_mod.ClosedLoop, "run", run)


def test_ctrl_c_during_run_writes_the_partial_run(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    _patch_step(monkeypatch, 1, KeyboardInterrupt)
    res = cli.invoke(app, ["run", "straight", *SHORT, "--out", str(tmp_path), "-q",
                           "--no-figures"])
    _ok(res, 130)
    assert "interrupted" in res.output
    meta = json.loads((tmp_path / "metrics.json").read_text())
    assert meta["partial"] is True and meta["status"] == "interrupted"
    assert meta["recovered"] is False


def test_compare_exits_1_when_a_stack_diverges_like_run(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from planar_sim.errors import SimulationError

    _patch_step(monkeypatch, 2, SimulationError)
    res = cli.invoke(app, ["compare", "straight", "--controllers", "baseline,model-based/pinv",
                           *SHORT, "--out", str(tmp_path), "-q", "--no-figures"])
    _ok(res, 1)
    record = json.loads((tmp_path / "comparison.json").read_text())
    assert record["complete"] is True
    assert record["stacks"]["model-based/pinv"]["status"] == "diverged"
    _patch_step(monkeypatch, 1, SimulationError)
    res = cli.invoke(app, ["run", "straight", *SHORT, "--out", str(tmp_path / "r"), "-q",
                           "--no-figures"])
    _ok(res, 1)


def test_compare_lists_a_stack_that_fails_at_its_first_step_and_runs_the_rest(
        tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A stack whose run diverges before two control steps leaves no log: the comparison
    names it in ``failed_at_start``, runs the stacks after it, and exits 1."""
    from planar_sim.errors import SimulationError

    _patch_step(monkeypatch, 1, SimulationError, after=0)
    res = cli.invoke(app, ["compare", "straight", "--controllers", "baseline,model-based/pinv",
                           *SHORT, "--out", str(tmp_path), "-q", "--no-figures"])
    _ok(res, 1)
    assert "error: baseline: " in " ".join(res.output.split())
    record = json.loads((tmp_path / "comparison.json").read_text())
    assert record["failed_at_start"] == ["baseline"]
    assert list(record["stacks"]) == ["model-based/pinv"] and record["not_run"] == []
    assert record["complete"] is True and record["interrupted"] is False
    assert not (tmp_path / "baseline").exists() and (tmp_path / "model-based_pinv").is_dir()


# -- 11. qprover regress ----------------------------------------------------------------


@pytest.fixture
def golden() -> dict:
    return json.loads(regression.DEFAULT_GOLDEN.read_text())


def test_golden_ships_with_the_package() -> None:
    assert regression.DEFAULT_GOLDEN.parent == Path(regression.__file__).parent
    assert regression.DEFAULT_GOLDEN.is_file()
    assert regression.missing_cases(regression.load_golden()) == []


def test_regress_finds_its_golden_file_anywhere(tmp_path: Path, monkeypatch, golden) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(regression, "compute", lambda cases, progress=None: golden)
    res = cli.invoke(app, ["regress"])
    _ok(res, 0)
    assert "no regression" in res.output
    res = cli.invoke(app, ["regress", "--golden", "nope.json"])
    _ok(res, 2)
    assert "no such golden file" in res.output and "--update" not in res.output
    assert not (tmp_path / "nope.json").exists()


def test_regress_reports_a_deleted_case(tmp_path: Path, monkeypatch, golden) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setattr(regression, "compute", lambda cases, progress=None: golden)
    del golden["straight"]["baseline"]
    f = tmp_path / "g.json"
    f.write_text(json.dumps(golden))
    res = cli.invoke(app, ["regress", "--golden", str(f)])
    _ok(res, 1)
    assert "REGRESSION straight / baseline: (case)" in res.output


def test_regress_lists_moved_numbers_without_failing(tmp_path: Path, monkeypatch, golden) -> None:  # type: ignore[no-untyped-def]
    now = json.loads(json.dumps(golden))
    now["straight"]["baseline"]["energy_J"] *= 1.1          # moved, no tolerance
    now["circle"]["baseline"]["rms_cross_track_m"] *= 3.0   # a regression, listed once
    monkeypatch.setattr(regression, "compute", lambda cases, progress=None: now)
    res = cli.invoke(app, ["regress"])
    _ok(res, 1)
    assert "moved (not a regression) straight / baseline: energy_J was" in res.output
    assert "1 stored number(s) moved" in res.output
    assert "REGRESSION circle / baseline: rms_cross_track_m worsened" in res.output
    assert "moved (not a regression) circle" not in res.output
    now["circle"]["baseline"]["rms_cross_track_m"] = golden["circle"]["baseline"][
        "rms_cross_track_m"]
    res = cli.invoke(app, ["regress"])
    _ok(res, 0)
    assert "no regression" in res.output and "energy_J" in res.output


@pytest.mark.parametrize(("mutate", "message"), [
    (lambda text, g: text[:-20], "not valid JSON"),
    (lambda text, g: json.dumps({**g, "no-such-scenario": g["straight"]}),
     "'no-such-scenario' is not a built-in scenario"),
    (lambda text, g: json.dumps({"straight": {"baseline": {"stable": True}}}),
     "lacks the metric(s)"),
])
def test_regress_bad_golden_exits_2(tmp_path: Path, monkeypatch, golden, mutate,  # type: ignore[no-untyped-def]
                                    message: str) -> None:
    monkeypatch.setattr(regression, "compute", lambda cases, progress=None: golden)
    f = tmp_path / "g.json"
    f.write_text(mutate(json.dumps(golden), golden))
    res = cli.invoke(app, ["regress", "--golden", str(f)])
    _ok(res, 2)
    assert message in res.output


# -- 13. file modes follow the umask ---------------------------------------------------


def test_output_files_follow_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        res = cli.invoke(app, ["run", "straight", *SHORT, "--out", str(tmp_path / "a"), "-q"])
        _ok(res, 0)
        files = [p for p in (tmp_path / "a").iterdir()]
        assert {"metrics.json", "log.parquet", "scenario.toml", "trace.png"} <= \
            {p.name for p in files}
        for p in files:
            assert p.stat().st_mode & 0o777 == 0o644, p
        os.umask(0o077)
        p = runner_mod.write_atomic(tmp_path / "b" / "x.json", lambda q: q.write_text("{}"))
        assert p.stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


# -- 15. readable tables -----------------------------------------------------------------


def test_compare_table_fits_80_columns() -> None:
    import qprover.control as control

    stacks = control.available()
    rows = {s: {"status": "stable", "stable": True, "rms_cross_track_m": 0.1234,
                "realtime_factor": 42.0, "energy_J": 12345.0} for s in stacks}
    console = Console(width=80, record=True, file=open(os.devnull, "w"))
    console.print(metrics_table("paper-right-bend: comparison", rows))
    text = console.export_text()
    assert "…" not in text
    heads = " ".join(line for line in text.splitlines() if "metric" in line)
    for name in stacks:  # every stack has a column, under its abbreviated name
        short = name.replace("model-based/", "mb/").replace("adaptive/", "ad/")
        short = short.replace("predictive/", "pr/")
        assert f" {short} " in heads, heads
    # the notes are wrapped at the console's 80 columns, not at the last table's width
    assert any(line.startswith("mb = model-based; ad = adaptive; pr = predictive;")
               for line in text.splitlines()), text
    assert all(len(line) <= 80 for line in text.splitlines())


def test_the_table_gives_mpc_fallbacks_where_a_predictive_stack_is() -> None:
    def text(rows: dict) -> str:  # type: ignore[type-arg]
        console = Console(width=80, record=True, file=open(os.devnull, "w"))
        console.print(metrics_table("t", rows))
        return console.export_text()

    row = {"stable": True, "fallback_count": 0, "mpc_fallback_count": 0}
    assert "MPC fallbacks" not in text({"baseline": row, "model-based/qp": row})
    shown = text({"model-based/qp": row, "predictive/qp": {**row, "mpc_fallback_count": 7}})
    line = next(ln for ln in shown.splitlines() if "MPC fallbacks" in ln)
    assert [c.strip() for c in line.split("│") if c.strip()][-2:] == ["0", "7"]


def test_piped_stdout_starts_with_the_table(tmp_path: Path) -> None:
    res = cli.invoke(app, ["compare", "straight", "--controllers", "baseline,model-based/qp",
                           *SHORT, "--out", str(tmp_path), "--no-figures"])
    _ok(res, 0)
    assert res.stdout.strip() and not res.stdout.startswith("\n"), repr(res.stdout[:80])


# -- 16. the resolved scenario says what was overridden --------------------------------


def test_overridden_description_says_so() -> None:
    sc = load_scenario("circle", ["reference.radius=3.0"])
    assert "overridden: reference.radius=3.0" in sc.description
    assert load_scenario("circle").description.endswith("dry sand")
