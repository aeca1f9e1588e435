"""Stability map of the closed loop: SPEC, tasks, duration rule, rows, resumption on dask."""

from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _studies import pgroup_alive, study_process, wait_for_first
from stability_specs import cheap_spec, write_spec

from analysis import stability_map as sm
from planar_sim.runner import run_scenario
from planar_sim.scenario import ScenarioError, parse_scenario
from qprover.errors import ParameterError
from qprover.trajectory import RightBend

# --- SPEC ------------------------------------------------------------------------------


def test_example_spec_loads_and_spans_the_issue_grid():
    root = Path(__file__).resolve().parents[1]
    spec, base, _ = sm.load_spec(root / "analysis" / "stability_map_small.toml")
    v, r = spec.grid.axis("cruise_speed"), spec.grid.axis("radius")
    assert min(v) == 0.5 and max(v) == 3.0
    assert min(r) == 0.3 and max(r) == 3.0
    assert 2 <= len(spec.soils) <= 3
    tasks = sm.build_tasks(spec, base)
    assert len(tasks) == len(v) * len(r) * len(spec.soils) * len(spec.stacks)


def test_linspace_axis(tmp_path):
    text = cheap_spec(after=1.0).replace(
        "cruise_speed = [1.0, 1.5, 2.0]", "cruise_speed = {start = 0.5, stop = 3.0, num = 6}")
    spec, _, _ = sm.load_spec(write_spec(tmp_path, text))
    assert spec.grid.axis("cruise_speed") == [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]


@pytest.mark.parametrize(
    "old, new, match",
    [
        ('stacks = ["model-based/pinv"]', 'stacks = ["nope"]', "unknown stack"),
        ('soils = ["paper-dry-sand"]', 'soils = ["mud"]', "unknown soil preset"),
        ("radius = [0.5, 1.0, 1.5]", "radius = [0.5, -1.0]", "grid"),
        ("radius = [0.5, 1.0, 1.5]", "radius = [0.5, 0.5]", "repeat"),
        ("radius = [0.5, 1.0, 1.5]", "radius = []", "empty"),
        ('name = "cheap"', 'name = "cheap"\ncolour = "red"', "colour"),
        ("after_bend_s = 1.0", "after_bend_s = -1.0", "after_bend_s"),
        # a quoted number or a boolean is not one (pydantic's lax mode converted both)
        ("after_bend_s = 1.0", 'after_bend_s = "1.0"', "after_bend_s = '1.0'"),
        ("radius = [0.5, 1.0, 1.5]", 'radius = [0.5, "1.0"]', "radius"),
        ('base = "paper-right-bend"', 'base = "missing.toml"', "no such scenario file"),
        ('"reference.accel=2.0"', '"reference.accel=2.0", "reference.path=\\"circle\\""',
         "right-bend"),
    ],
)
def test_bad_spec_is_rejected_with_the_key(tmp_path, old, new, match):
    text = cheap_spec(after=1.0)
    assert old in text
    with pytest.raises(ScenarioError, match=match):
        sm.load_spec(write_spec(tmp_path, text.replace(old, new)))


def test_bad_grid_point_names_the_point(tmp_path):
    # clothoid 0.3 m on a 0.1 m radius needs more than the 0.6 rad turn
    text = cheap_spec(after=1.0).replace("reference.clothoid_length=0.1",
                                           "reference.clothoid_length=0.3")
    spec, base, src = sm.load_spec(write_spec(tmp_path, text.replace("[0.5, 1.0, 1.5]",
                                                                  "[0.1, 1.0]")))
    with pytest.raises(ScenarioError, match=r"radius = 0\.1 m.*angle"):
        sm.build_tasks(spec, base, src)


def test_a_stack_option_a_stack_refuses_names_the_grid_point_once(tmp_path):
    """An override that one stack does not take fails before any run, naming the grid
    point and the stack once (the prefix was once written twice)."""
    text = cheap_spec(after=1.0).replace('"reference.accel=2.0"',
                                           '"reference.accel=2.0", "controller.options.colour=1"')
    spec, base, src = sm.load_spec(write_spec(tmp_path, text))
    with pytest.raises(ScenarioError) as err:
        sm.validate_tasks(sm.build_tasks(spec, base, src))
    msg = str(err.value)
    assert msg.count("grid point") == 1 and "colour" in msg, msg


def test_relative_base_path_is_read_next_to_the_spec(tmp_path):
    from planar_sim.scenario import builtin_text

    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mybase.toml").write_text(
        builtin_text("paper-right-bend").replace("seed = 0", "seed = 7"))
    text = cheap_spec(after=1.0).replace('base = "paper-right-bend"', 'base = "mybase.toml"')
    p = tmp_path / "sub" / "spec.toml"
    p.write_text(text)
    _, base, src = sm.load_spec(p)
    assert base["seed"] == 7 and src.endswith("mybase.toml")


# --- tasks and the duration rule -------------------------------------------------------


@pytest.fixture(scope="module")
def cheap_tasks(tmp_path_factory):
    p = write_spec(tmp_path_factory.mktemp("spec"), after=1.5)
    spec, base, src = sm.load_spec(p)
    return spec, base, sm.build_tasks(spec, base, src)


def test_tasks_cover_the_grid_with_unique_stable_keys(cheap_tasks, tmp_path):
    spec, base, tasks = cheap_tasks
    assert len(tasks) == 9
    assert len({t.key for t in tasks}) == 9
    assert {(t.cruise_speed, t.radius) for t in tasks} == {
        (v, r) for v in (1.0, 1.5, 2.0) for r in (0.5, 1.0, 1.5)}
    again = sm.build_tasks(spec, base)
    assert [t.key for t in again] == [t.key for t in tasks]  # deterministic
    # the key ignores the SPEC's name, follows the physics
    renamed = sm.build_tasks(spec.model_copy(update={"name": "other"}), base)
    assert {t.key for t in renamed} == {t.key for t in tasks}
    base2 = dict(base, seed=1)
    assert not {t.key for t in sm.build_tasks(spec, base2)} & {t.key for t in tasks}
    durations = [t.duration for t in tasks]
    assert durations == sorted(durations, reverse=True)  # the longest first


def test_duration_rule_keeps_the_run_in_the_path(cheap_tasks):
    spec, _, tasks = cheap_tasks
    rule = spec.duration
    for t in tasks:
        sc = parse_scenario(t.scenario)
        assert sc.duration_s == pytest.approx(t.duration)
        assert sc.terrain.soil.preset == t.soil and sc.estimate is None
        ref = RightBend(**sc.reference.params())
        assert ref.params.cruise_speed == t.cruise_speed and ref.params.radius == t.radius
        accel = ref.params.accel
        v = t.cruise_speed
        assert ref.params.lead_in == pytest.approx(v * v / (2 * accel) + v * 0.33)
        t_bend_end = ref.time_at(ref.length - ref.params.run_out)
        assert t.duration - t_bend_end == pytest.approx(rule.after_bend_s, abs=1e-6)
        assert t.duration < ref.duration  # inside the path
        assert ref.time_at(ref.params.lead_in) >= v / accel  # bend after the ramp


def test_duration_rule_gives_the_papers_lead_in():
    """0.33 s of cruise after a 1 m/s^2 ramp to 1.7 m/s is the paper's 2.0 m lead-in."""
    v, a = 1.7, 1.0
    assert v * v / (2 * a) + v * 0.33 == pytest.approx(2.0, abs=0.01)


# --- one run ---------------------------------------------------------------------------


def test_run_task_row_matches_a_direct_run(cheap_tasks):
    _, _, tasks = cheap_tasks
    t = min(tasks, key=lambda t: t.duration)
    row = sm.run_task(t)
    assert set(row) == set(sm.COLUMNS)
    assert row["status"] == "ok" and row["key"] == t.key
    direct = run_scenario(parse_scenario(t.scenario), t.stack).metrics
    for k in ("stable", "rms_cross_track_m", "max_cross_track_m", "energy_J", "failure"):
        assert row[k] == direct.to_dict()[k]
    assert row["lateral_accel_mps2"] == pytest.approx(t.cruise_speed**2 / t.radius)
    json.dumps(row)  # JSON-ready


def test_run_task_turns_a_library_error_into_an_error_row(cheap_tasks):
    import dataclasses

    _, _, tasks = cheap_tasks
    bad = dict(tasks[0].scenario)
    bad["controller"] = dict(bad["controller"], gains={"k_nope": 1.0})
    row = sm.run_task(dataclasses.replace(tasks[0], scenario=bad))
    assert row["status"] == "error" and "k_nope" in row["error"]
    assert row["stable"] is None


# --- rows on disk ----------------------------------------------------------------------


def _fake_row(t, stable=True, status="ok"):
    row = {c: None for c in sm.COLUMNS}
    row.update(key=t.key, soil=t.soil, stack=t.stack, cruise_speed_mps=t.cruise_speed,
               radius_m=t.radius, status=status, stable=stable if status == "ok" else None,
               rms_cross_track_m=0.1 * t.radius, failure=None if stable else
               "wheel runaway (|R omega| > 34.00 m/s)", diverged_at_s=None if stable else 4.2,
               recovered=stable, partial=False, fallback_count=0)
    return row


def test_collect_rows_takes_only_the_grid_and_skips_corrupt_files(cheap_tasks, tmp_path):
    _, _, tasks = cheap_tasks
    for t in tasks[:5]:
        sm._write_row(tmp_path, _fake_row(t))
    runs = tmp_path / "runs"
    (runs / f"{tasks[5].key}.json").write_text('{"key": "')  # torn file
    (runs / "0123456789abcdef0123.json").write_text(json.dumps({"key": "0123456789abcdef0123"}))
    (runs / f"{tasks[6].key}.json").write_text(json.dumps({"key": "someone-else"}))
    done = sm._done_keys(tmp_path, {t.key for t in tasks})
    assert done == {t.key for t in tasks[:5]}
    df = sm.collect_rows(tmp_path, tasks)
    assert len(df) == 5 and df["key"].is_unique
    assert list(df.columns) == list(sm.COLUMNS)
    assert df["stable"].dtype == "boolean" and df["rms_cross_track_m"].dtype == "float64"
    df.to_parquet(tmp_path / "x.parquet")  # a consistent schema


def test_heatmap_draws_stable_unstable_and_error_cells(cheap_tasks):
    from analysis.stability_map import stability_heatmap

    _, _, tasks = cheap_tasks
    rows = [_fake_row(t, stable=(i % 3 != 0), status="error" if i == 4 else "ok")
            for i, t in enumerate(tasks)]
    df = pd.DataFrame(rows, columns=list(sm.COLUMNS)).astype(sm._DTYPES)
    fig = stability_heatmap(df, stack=tasks[0].stack, soil=tasks[0].soil,
                            lateral_limit_mps2=6.0)
    assert len(fig.axes) == 3  # two panels and a colour bar
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert "error" in texts and sum("runaway" in s for s in texts) == 3  # i = 0, 3, 6
    with pytest.raises(ParameterError, match="no rows"):
        stability_heatmap(df, stack="baseline", soil=tasks[0].soil)


def test_main_rejects_bad_input_before_running(tmp_path, capsys):
    assert sm.main(tmp_path / "none.toml", tmp_path / "out") == 2
    p = write_spec(tmp_path)
    assert sm.main(p, tmp_path / "out", sm.SweepRunOptions(workers=0, progress=False)) == 2
    assert sm.main(p, tmp_path / "out", sm.SweepRunOptions(
        scheduler="tcp://127.0.0.1:1", workers=2, progress=False)) == 2
    err = capsys.readouterr().err
    assert "workers" in err and "no such" in err


# --- the map on dask: kill part-way, re-run ---------------------------------------------


@pytest.mark.slow
def test_killed_map_completes_on_rerun_without_missing_or_duplicate_rows(tmp_path):
    """A 3 x 3 map on a 2-worker LocalCluster, killed (SIGKILL, client and workers) once
    the first results are on disk, then re-run on a cluster given by --scheduler."""
    from distributed import LocalCluster

    spec = write_spec(tmp_path, after=1.5)
    out = tmp_path / "out"
    runs = out / "runs"
    with study_process("analysis.stability_map", spec, out, capture=False) as proc:
        wait_for_first(proc, runs, "*.json", 120.0)
        assert proc.poll() is None, "the map finished or failed before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        for _ in range(200):  # the workers die with the group
            if not pgroup_alive(proc.pid):
                break
            time.sleep(0.05)
        assert not pgroup_alive(proc.pid)
    first = {p.stem: p.stat().st_mtime_ns for p in runs.glob("*.json")}
    assert 1 <= len(first) < 9, f"{len(first)} runs done when killed: expected part of 9"
    assert not (out / "map.parquet").exists()

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, host="127.0.0.1") as cluster:
        run = sm.run_stability_map(spec, out, sm.SweepRunOptions(
            scheduler=cluster.scheduler_address, progress=False, figures=True))
    assert run.complete and run.n_tasks == 9
    assert run.n_skipped == len(first) and run.n_run == 9 - len(first)
    assert run.n_failed == 0 and run.workers == 2
    df = pd.read_parquet(out / "map.parquet")
    spec_m, base, _ = sm.load_spec(spec)
    keys = {t.key for t in sm.build_tasks(spec_m, base)}
    assert len(df) == 9 and df["key"].is_unique and set(df["key"]) == keys
    assert set(zip(df["cruise_speed_mps"], df["radius_m"], strict=True)) == {
        (v, r) for v in (1.0, 1.5, 2.0) for r in (0.5, 1.0, 1.5)}
    assert (df["status"] == "ok").all() and df["stable"].notna().all()
    assert np.all(np.isfinite(df["rms_cross_track_m"]))
    for k, mtime in first.items():  # done runs were skipped, not re-run
        assert (runs / f"{k}.json").stat().st_mtime_ns == mtime
    assert (out / "heatmap_paper-dry-sand__model-based-pinv.png").stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["rows"] == 9

    # Nothing left to do: no cluster is started, the table is the same.
    again = sm.run_stability_map(spec, out, sm.SweepRunOptions(progress=False, figures=False))
    assert again.n_run == 0 and again.n_skipped == 9 and again.workers == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out / "map.parquet"), df)
    assert math.isfinite(run.elapsed_s)


def test_cell_counts_by_hand() -> None:
    """Stable runs, errors, and the stable runs the plan drove (share >= PLAN_DRIVEN);
    None for a stack without a plan share, or a table from before the metric."""
    df = pd.DataFrame({
        "soil": ["s"] * 6 + ["s"] * 2,
        "stack": ["predictive/qp"] * 6 + ["model-based/qp"] * 2,
        "status": ["ok", "ok", "ok", "ok", "ok", "error", "ok", "ok"],
        "stable": pd.array([True, True, True, False, True, None, True, False],
                           dtype="boolean"),
        "mpc_active_fraction": [1.0, sm.PLAN_DRIVEN, 0.5, 1.0, None, None, None, None],
    })
    # stable and driven: the 1.0 and the share at the threshold; not the 0.5, not the
    # unstable 1.0, not the stable run without a share
    assert sm.cell_counts(df, "s", "predictive/qp") == {
        "soil": "s", "stack": "predictive/qp", "runs": 6, "stable": 4, "errors": 1,
        "stable_plan_driven": 2}
    assert sm.cell_counts(df, "s", "model-based/qp")["stable_plan_driven"] is None
    old = df.drop(columns="mpc_active_fraction")
    assert sm.cell_counts(old, "s", "predictive/qp")["stable_plan_driven"] is None
    assert sm.cell_counts(old, "s", "predictive/qp")["stable"] == 4
    assert sm.cell_counts(df.iloc[:0], "s", "predictive/qp")["runs"] == 0
