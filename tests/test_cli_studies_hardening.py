"""Issue 12 for the study commands and the CLI layer: --version, a bad --out, a bad
stability-map override, an unreachable scheduler, Ctrl-C during a map, and progress."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pandas as pd
import pytest
from _studies import cli_text, study_process, wait_for_first
from stability_specs import cheap_spec, write_spec
from typer.testing import CliRunner

import qprover
from analysis import stability_map as sm
from analysis.cli import app

runner = CliRunner()


def _no_traceback(res) -> None:
    assert "Traceback" not in cli_text(res), cli_text(res)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception


# --- item 2: --version ------------------------------------------------------------------


def test_version_prints_and_exits_0() -> None:
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0, cli_text(res)
    assert res.output.strip() == f"qprover {qprover.__version__}"
    assert qprover.__version__ and qprover.__version__[0].isdigit()
    _no_traceback(res)


# --- item 4: --out checked before any work ---------------------------------------------


def _commands(tmp_path: Path) -> dict[str, list[str]]:
    spec = write_spec(tmp_path)
    return {
        "run": ["run", "circle"],
        "compare": ["compare", "circle", "--controllers", "baseline"],
        "soil": ["soil"],
        "fig10": ["analyze", "fig10"],
        "slip-loop": ["analyze", "slip-loop"],
        "stability-map": ["analyze", "stability-map", str(spec), "--workers", "1"],
    }


@pytest.mark.parametrize("command", ["run", "compare", "soil", "fig10", "slip-loop",
                                     "stability-map"])
@pytest.mark.parametrize("bad", ["proc", "file", "empty", "under-file"])
def test_bad_out_fails_fast_with_exit_2(tmp_path: Path, command: str, bad: str) -> None:
    f = tmp_path / "a-file"
    f.write_text("x")
    out = {"proc": "/proc/nope/x", "file": str(f), "empty": "",
           "under-file": str(f / "sub")}[bad]
    t0 = time.perf_counter()
    res = runner.invoke(app, [*_commands(tmp_path)[command], "--out", out])
    assert res.exit_code == 2, cli_text(res)
    assert "error: --out" in cli_text(res)
    _no_traceback(res)
    assert time.perf_counter() - t0 < 5.0  # before any work
    assert f.read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file", "spec.toml"]


def test_out_of_another_command_warns(tmp_path: Path) -> None:
    (tmp_path / "margins.json").write_text("{}")
    res = runner.invoke(app, ["soil", "--out", str(tmp_path)])
    assert res.exit_code == 0, cli_text(res)
    assert "warning" in cli_text(res) and "analyze slip-loop" in cli_text(res)
    assert (tmp_path / "fig4_traction.png").exists()


def test_new_nested_out_is_created(tmp_path: Path) -> None:
    res = runner.invoke(app, ["soil", "--out", str(tmp_path / "a" / "b")])
    assert res.exit_code == 0, cli_text(res)
    assert (tmp_path / "a" / "b" / "fig3_slip_map.png").exists()


# --- item 7: a bad override fails before any run ----------------------------------------


def test_bad_override_fails_before_any_run(tmp_path: Path) -> None:
    spec = write_spec(tmp_path, extra=', "controller.gains.k_f=-1"')
    out = tmp_path / "out"
    res = runner.invoke(app, ["analyze", "stability-map", str(spec), "--out", str(out),
                              "--workers", "1", "--no-progress"])
    assert res.exit_code == 2, cli_text(res)
    assert "k_f" in cli_text(res) and "grid point" in cli_text(res)
    _no_traceback(res)
    assert not out.exists()


# --- item 12: an unreachable scheduler ---------------------------------------------------


def test_unreachable_scheduler_exit_2_and_nothing_left(tmp_path: Path) -> None:
    spec = write_spec(tmp_path)
    out = tmp_path / "out"
    t0 = time.perf_counter()
    res = runner.invoke(app, ["analyze", "stability-map", str(spec), "--out", str(out),
                              "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "1",
                              "--no-progress"])
    assert res.exit_code == 2, cli_text(res)
    assert "tcp://127.0.0.1:1" in cli_text(res) and "scheduler" in cli_text(res)
    _no_traceback(res)
    assert time.perf_counter() - t0 < 20.0
    assert not out.exists()  # no runs/, no spec.toml


# --- item 8: Ctrl-C during a map ---------------------------------------------------------


@pytest.mark.slow
def test_ctrl_c_writes_what_finished_and_exits_130(tmp_path: Path) -> None:
    # a 5 x 5 grid (not the cheap 3 x 3): about 0.02 s a run, and 1 to 3 of 9 runs were
    # done at the Ctrl-C, too little left for the rest not to finish first on a faster host
    grid = ("cruise_speed = [1.0, 1.25, 1.5, 1.75, 2.0]\n"
            "radius = [0.5, 0.75, 1.0, 1.25, 1.5]\n")
    text = cheap_spec().replace("cruise_speed = [1.0, 1.5, 2.0]\nradius = [0.5, 1.0, 1.5]\n",
                                grid)
    assert grid in text
    spec = write_spec(tmp_path, text)
    total = 25
    out = tmp_path / "out"
    with study_process("analysis.stability_map", spec, out) as proc:
        wait_for_first(proc, out / "runs", "*.json", 120.0)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
        stdout, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    df = pd.read_parquet(out / "map.parquet")
    n = len(df)
    print(f"rows before the Ctrl-C: {n} of {total}")
    assert 1 <= n < total
    assert f"interrupted: {n} of {total} runs done, rerun the same command to resume" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"]
    # the re-run resumes
    assert sm.main(spec, out, sm.SweepRunOptions(workers=2, progress=False, figures=False)) == 0
    assert len(pd.read_parquet(out / "map.parquet")) == total


# --- item 14: progress ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "banner", "quiet"),
    [
        ("fig10", "Fig. 10 study", "-q"),
        pytest.param("slip-loop", "slip-loop study", "--no-progress", marks=pytest.mark.slow),
    ],
)
def test_study_shows_progress_unless_quiet(
    tmp_path: Path, command: str, banner: str, quiet: str
) -> None:
    res = runner.invoke(app, ["analyze", command, "--out", str(tmp_path / "a"),
                              "--no-figures"])
    assert res.exit_code == 0, cli_text(res)
    assert banner in cli_text(res)
    res = runner.invoke(app, ["analyze", command, "--out", str(tmp_path / "b"),
                              "--no-figures", quiet])
    assert res.exit_code == 0, cli_text(res)
    assert banner not in cli_text(res)
