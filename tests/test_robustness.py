"""The robustness study: SPEC, paired design, statistics, resume, --set reruns, clusters."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from _studies import cli_text, kill_group, study_process, wait_for_first
from scipy.stats import binomtest, chi2
from typer.testing import CliRunner

from analysis import robustness as rb
from analysis.cli import app

runner = CliRunner()

# A cheap study: 1.2 s of the paper's bend (the ramp), two stacks.
TINY = textwrap.dedent("""\
    name = "tiny"
    base = "paper-right-bend"
    overrides = ["estimate.preset=\\"paper-dry-sand\\"", "duration_s={duration}"]
    stacks = ["baseline", "model-based/pinv"]
    samples = {samples}
    seed = 4
    sampler = "{sampler}"

    [parameters]
    "terrain.soil.c"   = {{ uniform = [500.0, 5000.0] }}
    "terrain.soil.phi" = {{ uniform = [0.44, 0.66] }}
    "terrain.soil.K"   = {{ loguniform = [0.006, 0.03] }}
    "vehicle.m_c"      = {{ normal = [14.0, 1.0] }}
    """)


def _spec(tmp_path: Path, *, samples: int = 4, sampler: str = "lhs",
          duration: float = 1.2, text: str | None = None) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(text if text is not None else TINY.format(samples=samples, sampler=sampler,
                                                           duration=duration))
    return p


# --- statistics ------------------------------------------------------------------------


def test_wilson_interval_against_a_hand_computed_value() -> None:
    # 8 of 10, z = 1.96: centre (0.8 + 0.19207) / 1.38415 = 0.71674, half-width
    # 1.95996 sqrt(0.016 + 0.0096036) / 1.38415 = 0.22658 -> [0.49016, 0.94332]
    lo, hi = rb.wilson(8, 10)
    assert lo == pytest.approx(0.49016, abs=5e-5) and hi == pytest.approx(0.94332, abs=5e-5)
    # 0 of 20: [0, z^2 / (n + z^2)] = [0, 3.8415 / 23.8415] = [0, 0.16113]
    lo, hi = rb.wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.16113, abs=5e-5)
    assert rb.wilson(20, 20)[1] == 1.0 and rb.wilson(0, 0) == (0.0, 1.0)
    assert rb.wilson(256, 256)[1] == 1.0  # not 1 - 1e-16 (a negative error bar)


@pytest.mark.parametrize("b, c", [(0, 0), (0, 5), (3, 11), (10, 10), (25, 7), (1, 40),
                                  (120, 90)])
def test_mcnemar_against_scipy(b: int, c: int) -> None:
    got = rb.mcnemar(b, c)
    exact = binomtest(min(b, c), b + c, 0.5).pvalue if b + c else 1.0
    assert got["p_exact"] == pytest.approx(exact, rel=1e-9, abs=1e-15)
    if b + c and b != c:
        x = (abs(b - c) - 1) ** 2 / (b + c)
        assert got["chi2_cc"] == pytest.approx(x)
        assert got["p_chi2_cc"] == pytest.approx(chi2.sf(x, 1), rel=1e-9)


def test_summary_and_paired_comparison_on_a_known_table() -> None:
    spec = rb.RobustnessSpec(name="t", stacks=["baseline", "model-based/qp"], samples=6,
                             parameters={"x": {}})
    rows = []
    va = [True, True, False, False, True, False]
    vb = [True, False, True, True, True, True]
    for i in range(6):
        for s, v in (("baseline", va[i]), ("model-based/qp", vb[i])):
            rows.append({"sample": i, "stack": s, "status": "ok", "error": None,
                         "stable": v, "failure": None if v else "wheel runaway (|R omega| > 3)",
                         "rms_cross_track_m": 0.1 if v else 2.0})
    rows[-1].update(status="error", error="AllocationError: boom", stable=None, failure=None)
    df = pd.DataFrame(rows).astype({"stable": "boolean"})
    s = rb.summarize(df, spec, 12)
    a, b = s["stacks"]["baseline"], s["stacks"]["model-based/qp"]
    assert (a["runs"], a["stable"], a["pass_rate"]) == (6, 3, 0.5)
    assert a["failures"] == {"wheel runaway": 3} and a["ci95"] == list(rb.wilson(3, 6))
    assert (b["stable"], b["errors"]) == (4, 1)
    assert b["failures"] == {"wheel runaway": 1, "error: AllocationError": 1}
    (p,) = s["paired"]
    assert (p["both_pass"], p["only_a"], p["only_b"], p["neither"]) == (2, 1, 2, 1)
    assert p["mcnemar_p"] == pytest.approx(binomtest(1, 3, 0.5).pvalue)
    assert s["complete"]
    assert a["stable_plan_driven"] is None and b["stable_plan_driven"] is None
    # a plan share on the second stack's rows: passed and >= 0.9 are samples 0, 2, 3
    share = [None if r["stack"] == "baseline" else x for r, x in zip(
        rows, [None, 1.0, None, 0.5, None, 1.0, None, 0.95, None, 0.2, None, None],
        strict=True)]
    s2 = rb.summarize(df.assign(mpc_active_fraction=share), spec, 12)
    assert s2["stacks"]["model-based/qp"]["stable_plan_driven"] == 3
    assert s2["stacks"]["baseline"]["stable_plan_driven"] is None


# --- the SPEC and the design -----------------------------------------------------------


def test_the_shipped_specs_load_and_draw() -> None:
    root = Path(__file__).resolve().parents[1] / "analysis" / "specs"
    for p in sorted(root.glob("robustness-*.toml")):
        spec, _base, _src, params = rb.load_spec(p)
        design = rb.draw_design(spec, params)
        n = spec.samples * (len(params) + 2) if spec.sampler == "sobol" else spec.samples
        assert len(design) == n >= 256
        assert "model-based/qp" in spec.stacks


def test_the_predictive_wong_reece_specs_draw_the_wong_reece_soils() -> None:
    """docs/figures/predictive/robustness/: the predictive stack on the same 256 soils as
    robustness-bend-wong-reece.toml (docs/results.md pairs them sample by sample), with
    the stall guard without hysteresis and released at 0.45 m/s."""
    root = Path(__file__).resolve().parents[1]
    ref_spec, _b, _s, ref_params = rb.load_spec(
        root / "analysis" / "specs" / "robustness-bend-wong-reece.toml")
    ref = rb.draw_design(ref_spec, ref_params)
    for name, release in (("wong-reece-predictive", 0.4),
                          ("wong-reece-predictive-release", 0.45)):
        spec, _base, _src, params = rb.load_spec(
            root / "docs" / "figures" / "predictive" / "robustness" / f"{name}.toml")
        assert rb.draw_design(spec, params).values == ref.values
        assert spec.stacks == ["predictive/qp"]
        assert f"controller.options.stall_guard_release={release}" in spec.overrides
        assert set(ref_spec.overrides) <= set(spec.overrides)


def test_design_is_paired_and_seeded(tmp_path: Path) -> None:
    spec, base, src, params = rb.load_spec(_spec(tmp_path, samples=8, sampler="random"))
    d1, d2 = rb.draw_design(spec, params), rb.draw_design(spec, params)
    assert d1.values == d2.values
    tasks = rb.build_tasks(spec, base, params, d1, src)
    assert len(tasks) == 16 and len({t.key for t in tasks}) == 16
    by_sample: dict[int, list[Any]] = {}
    for t in tasks:
        by_sample.setdefault(t.meta["sample"], []).append(t)
    for i, ts in by_sample.items():  # sample i: the same scenario for every stack
        assert [t.stack for t in ts] == spec.stacks
        assert all(t.scenario == ts[0].scenario and t.meta == ts[0].meta for t in ts)
        assert ts[0].scenario["terrain"]["soil"]["c"] == d1.values[i]["terrain.soil.c"]
    other = spec.model_copy(update={"seed": 5})
    assert rb.draw_design(other, params).values != d1.values


def test_sobol_spec_draws_the_saltelli_design(tmp_path: Path) -> None:
    spec, _base, _src, params = rb.load_spec(_spec(tmp_path, samples=4, sampler="sobol"))
    d = rb.draw_design(spec, params)
    assert len(d) == 4 * (4 + 2) and d.blocks is not None and d.blocks[:2] == ["A", "AB1"]
    with pytest.raises(Exception, match="power of two"):
        rb.load_spec(_spec(tmp_path, samples=6, sampler="sobol"))


def test_a_sample_that_repeats_another_gets_a_row_of_its_own(tmp_path: Path) -> None:
    """With a ``choice`` parameter a Saltelli design's matrices draw the same row now and
    then (docs/robustness.md's own SPEC did, and stopped with "two tasks share a key"):
    each such sample gets a key of its own, and the study runs every sample."""
    text = TINY.format(samples=8, sampler="sobol", duration=1.2)
    text = text.replace('stacks = ["baseline", "model-based/pinv"]', 'stacks = ["baseline"]')
    text += '"terrain.model" = { choice = ["bekker-janosi", "wong-reece"] }\n'
    spec, base, src, params = rb.load_spec(_spec(tmp_path, text=text))
    design = rb.draw_design(spec, params)
    plain = [tuple(sorted(v.items())) for v in design.values]
    assert len(set(plain)) < len(plain)  # the design repeats samples
    tasks = rb.build_tasks(spec, base, params, design, src)
    keys = [t.key for t in tasks]
    assert len(set(keys)) == len(keys) == len(design)
    first: dict[tuple[Any, ...], str] = {}
    for t, values in zip(tasks, plain, strict=True):
        if values in first:  # a repeat: the first one's key and its own sample index
            assert t.key == f"{first[values]}~{t.meta['sample']}"
        else:
            first[values] = t.key
            assert "~" not in t.key


@pytest.mark.parametrize(
    "old, new, key",
    [
        ('"vehicle.m_c"      = { normal = [14.0, 1.0] }',
         '"vehicle.m_c"      = { gauss = [14.0, 1.0] }', '"vehicle.m_c".gauss'),
        ("{ uniform = [500.0, 5000.0] }", "{ uniform = [5000.0, 500.0] }",
         '"terrain.soil.c".uniform'),
        ('stacks = ["baseline", "model-based/pinv"]', 'stacks = ["nope"]', "stacks"),
        ('sampler = "lhs"', 'sampler = "grid"', "sampler"),
        ("seed = 4", "seed = 4\ncolour = 1", "colour"),
        ("seed = 4", 'seed = "4"', "seed"),  # a quoted number is not one
        ("seed = 4", "seed = true", "seed"),
        ("{ uniform = [500.0, 5000.0] }", '{ uniform = ["500.0", 5000.0] }',
         '"terrain.soil.c".uniform'),
        ('"vehicle.m_c"      = { normal = [14.0, 1.0] }',
         '"vehicle.colour"   = { uniform = [1.0, 2.0] }', "vehicle.colour"),
        ('"vehicle.m_c"      = { normal = [14.0, 1.0] }',
         '"controller.s_max" = { uniform = [0.5, 1.5] }', "controller.s_max"),
        ('"vehicle.m_c"      = { normal = [14.0, 1.0] }',
         '"terrain.soil.n" = { uniform = [-1.0, 1.0] }', "n"),
    ],
)
def test_bad_spec_exits_2_naming_the_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    text = TINY.format(samples=4, sampler="lhs", duration=1.2)
    assert old in text
    out = tmp_path / "out"
    t0 = time.perf_counter()
    res = runner.invoke(app, ["analyze", "robustness", str(_spec(tmp_path, text=text.replace(
        old, new))), "--out", str(out), "--workers", "1", "--no-progress"])
    assert res.exit_code == 2, cli_text(res)
    assert "error:" in cli_text(res) and key in cli_text(res) and "Traceback" not in cli_text(res)
    assert time.perf_counter() - t0 < 30.0
    assert not out.exists()  # nothing written


def test_a_sample_that_makes_an_invalid_scenario_is_named(tmp_path: Path) -> None:
    text = TINY.format(samples=8, sampler="lhs", duration=1.2).replace(
        '"vehicle.m_c"      = { normal = [14.0, 1.0] }',
        '"controller.s_max" = { uniform = [0.5, 1.5] }')
    res = runner.invoke(app, ["analyze", "robustness", str(_spec(tmp_path, text=text)),
                              "--out", str(tmp_path / "o"), "--no-progress"])
    assert res.exit_code == 2
    assert "sample " in cli_text(res) and "controller.s_max=1." in cli_text(res)


def test_a_stack_option_a_stack_refuses_names_the_sample_once(tmp_path: Path) -> None:
    """An override that a stack does not take fails before any run, naming the sample and
    the stack once per line (the prefix was once written twice)."""
    text = TINY.format(samples=4, sampler="lhs", duration=1.2).replace(
        '"duration_s=1.2"]', '"duration_s=1.2", "controller.options.colour=1"]')
    assert "colour" in text
    res = runner.invoke(app, ["analyze", "robustness", str(_spec(tmp_path, text=text)),
                              "--out", str(tmp_path / "o"), "--no-progress"])
    assert res.exit_code == 2
    lines = [ln for ln in cli_text(res).splitlines() if "colour" in ln]
    assert lines and all(ln.count("sample ") == 1 for ln in lines), cli_text(res)


# --- a study: outputs, --set rerun, resume ---------------------------------------------


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("tiny")
    spec = _spec(d, samples=4, sampler="sobol", duration=1.2)
    out = d / "out"
    res = runner.invoke(app, ["analyze", "robustness", str(spec), "--out", str(out),
                              "--workers", "2", "--no-progress"])
    assert res.exit_code == 0, cli_text(res)
    return spec, out


def test_study_writes_the_table_summary_sensitivity_and_figures(tiny_study) -> None:
    spec_path, out = tiny_study
    df = pd.read_parquet(out / "runs.parquet")
    spec, _, _, params = rb.load_spec(spec_path)
    assert len(df) == 24 * 2 and df["key"].is_unique
    assert {"sample", "stack", "status", "error", "stable", "failure", "task_wall_s",
            "block", *(p.path for p in params)} <= set(df.columns)
    from qprover.metrics import RunMetrics

    assert set(RunMetrics.__dataclass_fields__) <= set(df.columns)
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] and set(s["stacks"]) == set(spec.stacks)
    for st in s["stacks"].values():
        assert st["runs"] == 8  # the A and B blocks
        assert st["ci95"][0] <= st["pass_rate"] <= st["ci95"][1]
    assert len(s["paired"]) == 1 and 0.0 <= s["paired"][0]["mcnemar_p"] <= 1.0
    sens = json.loads((out / "sensitivity.json").read_text())
    assert sens["method"].startswith("Sobol")
    assert set(sens["stacks"]) == set(spec.stacks)
    for name in ("pass_rate", "cdf_rms_cross_track", "verdict_scatter", "sensitivity"):
        assert (out / f"{name}.png").stat().st_size > 0


def test_one_sample_rerun_with_qprover_run_set_is_bit_identical(tiny_study,
                                                                tmp_path: Path) -> None:
    spec_path, out = tiny_study
    spec, _, _, params = rb.load_spec(spec_path)
    df = pd.read_parquet(out / "runs.parquet")
    row = df[(df["stack"] == "model-based/pinv") & (df["sample"] == 5)].iloc[0]
    values = {p.path: row[p.path] for p in params}
    values = {k: float(v) for k, v in values.items()}
    sets = rb.sample_overrides(spec, values)
    args = ["run", spec.base, "--controller", "model-based/pinv", "--out",
            str(tmp_path / "one"), "--no-figures", "-q"]
    for s in sets:
        args += ["--set", s]
    res = runner.invoke(app, args)
    assert res.exit_code in (0, 1), cli_text(res)
    m = json.loads((tmp_path / "one" / "metrics.json").read_text())
    m = m.get("metrics", m)
    timing = {"wall_time_s", "realtime_factor", "allocation_time_us_median",
              "allocation_time_us_p99"}
    from qprover.metrics import RunMetrics

    for f in RunMetrics.__dataclass_fields__:
        if f in timing:
            continue
        a, b = row[f], m[f]
        if a is None or (isinstance(a, float) and math.isnan(a)) or a is pd.NA:
            assert b is None, f
        else:
            assert a == b, (f, a, b)  # to the last bit


@pytest.mark.slow
def test_ctrl_c_then_rerun_loses_no_row_and_duplicates_none(tmp_path: Path) -> None:
    # 240 runs of 6 s of the bend: the study lasts several times the store's 1 s flush
    # interval, so that it cannot finish between its first part file and the Ctrl-C. With
    # 48 runs, and later with 240 runs of 1.5 s (about 1.2 s of work on 2 workers, on
    # Python 3.13), it once did.
    samples = 120
    n = 2 * samples
    spec = _spec(tmp_path, samples=samples, sampler="random", duration=6.0)
    out = tmp_path / "out"
    with study_process("analysis.robustness", spec, out) as proc:
        wait_for_first(proc, out / "runs.parquet.parts", "part-*.parquet", 180.0)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole group
        stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr, stderr
    df1 = pd.read_parquet(out / "runs.parquet")
    print(f"rows before the Ctrl-C: {len(df1)} of {n}")
    assert 1 <= len(df1) < n and df1["key"].is_unique
    s1 = json.loads((out / "summary.json").read_text())
    assert not s1["complete"] and s1["interrupted"] and s1["rows"] == len(df1)
    assert f"interrupted: {len(df1)} of {n} runs done" in stderr
    assert rb.main(spec, out, rb.SweepRunOptions(workers=2, progress=False, figures=False)) == 0
    df2 = pd.read_parquet(out / "runs.parquet")
    _spec_m, _params, _design, tasks = rb.prepare_study(spec)
    assert len(df2) == n and df2["key"].is_unique
    assert set(df2["key"]) == {t.key for t in tasks}
    kept = df2.set_index("key").loc[df1["key"]]  # the first rows were kept, not re-run
    assert np.array_equal(kept["task_wall_s"].to_numpy(), df1["task_wall_s"].to_numpy())
    assert json.loads((out / "summary.json").read_text())["complete"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_the_same_command_on_an_external_scheduler_with_two_workers(tmp_path: Path) -> None:
    """A `dask scheduler` and two `dask worker` processes on 127.0.0.1, started here."""
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    bindir = Path(sys.executable).parent
    procs = [subprocess.Popen([str(bindir / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [str(bindir / "dask"), "worker", addr, "--nthreads", "1", "--nworkers", "1",
                 "--no-dashboard", "--host", "127.0.0.1"], env=env,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        from distributed import Client

        with Client(addr, timeout=60) as c:
            c.wait_for_workers(2, timeout=120)
        spec = _spec(tmp_path, samples=4, sampler="lhs", duration=0.5)
        out = tmp_path / "out"
        res = runner.invoke(app, ["analyze", "robustness", str(spec), "--out", str(out),
                                  "--scheduler", addr, "--no-progress"])
        assert res.exit_code == 0, cli_text(res)
        assert "2 workers" in cli_text(res)
        s = json.loads((out / "summary.json").read_text())
        assert s["complete"] and s["workers"] == 2 and s["rows"] == 8
    finally:
        for p in procs:
            kill_group(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                kill_group(p.pid)


def _saltelli_table(tmp_path: Path, samples: int, seed: int) -> tuple[Any, Any, Any, Any]:
    """A Sobol spec and a made-up table of its ``samples (D + 2)`` runs of one stack:
    uniform parameters ``u``, rms = u0 + u1^2 / 2 (``stable`` is the caller's)."""
    spec, _base, _src, params = rb.load_spec(_spec(tmp_path, samples=samples, sampler="sobol"))
    n = samples * (len(params) + 2)
    u = np.random.default_rng(seed).random((n, len(params)))
    df = pd.DataFrame({p.path: u[:, j] for j, p in enumerate(params)})
    df["sample"] = np.arange(n)
    df["stack"] = spec.stacks[0]
    df["status"] = "ok"
    df["rms_cross_track_m"] = u[:, 0] + 0.5 * u[:, 1] ** 2
    return spec, params, df, u


def test_sobol_intervals_are_the_same_from_one_run_to_the_next(tmp_path: Path) -> None:
    """The bootstrap intervals of the Sobol indices are seeded from the spec's seed, a
    seed of 0 included (SALib takes 0 as "no seed"): the same table gives the same
    sensitivity.json twice."""
    spec, params, df, u = _saltelli_table(tmp_path, 8, seed=1)
    df["stable"] = u[:, 0] > 0.4
    one = rb.sensitivity(df, spec.model_copy(update={"seed": 0}), params)
    two = rb.sensitivity(df, spec.model_copy(update={"seed": 0}), params)
    rms = one["stacks"][spec.stacks[0]]["rms_cross_track_m"]
    assert rms[params[0].path]["S1_ci95"] is not None
    assert one == two


def test_too_few_failures_give_a_note_not_sobol_indices(tmp_path: Path) -> None:
    """With fewer than MIN_VERDICTS failures the failure indices are noise (the bend's
    model-based stacks: 2 of 768, ST intervals of +-1.6): the study writes a note in
    their place, and still the indices of the rms. Enough failures give indices."""
    spec, params, df, u = _saltelli_table(tmp_path, 16, seed=3)
    n = len(df)
    stable = np.ones(n, dtype=bool)
    stable[[3, 40]] = False
    df["stable"] = stable
    res = rb.sensitivity(df, spec, params)["stacks"][spec.stacks[0]]
    assert res["failure"] == {"note": f"2 failures in {n} runs: fewer than "
                                      f"{rb.MIN_VERDICTS} of one verdict, too few to "
                                      "apportion (no indices)", "failures": 2}
    assert "failure_ranking" not in res
    assert res["rms_cross_track_m"][params[0].path]["ST"] is not None
    df["stable"] = ~stable  # 2 passes: the same rule from the other side
    assert "note" in rb.sensitivity(df, spec, params)["stacks"][spec.stacks[0]]["failure"]
    df["stable"] = u[:, 0] > 0.4
    many = rb.sensitivity(df, spec, params)["stacks"][spec.stacks[0]]
    assert many["failure"][params[0].path]["ST"] > 0.5
