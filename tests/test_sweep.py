"""The sweep engine: samplers, batches, the crash-consistent Parquet store, the engine."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from analysis import sweep
from analysis.sweep import (
    JsonRowStore,
    ParquetStore,
    SamplerError,
    parse_parameter,
    saltelli_blocks,
    saltelli_unit,
    to_override,
    unit_design,
)
from planar_sim.scenario import apply_overrides, parse_scenario

# --- samplers --------------------------------------------------------------------------

PARAMS = {
    "terrain.soil.c": {"uniform": [500.0, 5000.0]},
    "terrain.soil.K": {"loguniform": [0.006, 0.03]},
    "vehicle.m_c": {"normal": [14.0, 6.0], "bounds": [10.0, 30.0]},
    "terrain.soil.phi": {"normal": [1.4, 0.5]},  # truncated to 0 < phi < pi/2
    "reference.cruise_speed": {"scale": [0.5, 1.5]},
    "terrain.soil.preset": {"choice": ["paper-dry-sand", "lete-sand", "snow-us"]},
}


@pytest.mark.parametrize("sampler", ["random", "sobol", "lhs"])
def test_every_distribution_stays_in_its_bounds(sampler: str) -> None:
    params = [parse_parameter(k, v, base_value=1.7) for k, v in PARAMS.items()]
    u = unit_design(sampler, 256, len(params), seed=3)
    assert u.shape == (256, len(params)) and np.all((u >= 0) & (u < 1))
    cols = {p.path: p.from_unit(u[:, j]) for j, p in enumerate(params)}
    c = np.array(cols["terrain.soil.c"])
    assert c.min() >= 500.0 and c.max() <= 5000.0 and c.max() - c.min() > 4000
    k = np.array(cols["terrain.soil.K"])
    assert k.min() >= 0.006 and k.max() <= 0.03
    # log-uniform: the median of log K is near the middle of the log range
    assert abs(np.median(np.log(k)) - 0.5 * (math.log(0.006) + math.log(0.03))) < 0.15
    m = np.array(cols["vehicle.m_c"])
    assert m.min() >= 10.0 and m.max() <= 30.0
    phi = np.array(cols["terrain.soil.phi"])
    assert phi.min() > 0.0 and phi.max() < math.pi / 2  # the Soil's valid range
    v = np.array(cols["reference.cruise_speed"])
    assert v.min() >= 0.85 - 1e-12 and v.max() <= 2.55 + 1e-12
    assert set(cols["terrain.soil.preset"]) == {"paper-dry-sand", "lete-sand", "snow-us"}
    assert all(isinstance(x, float) for x in c)  # Python floats: exact --set round trip


def test_normal_without_bounds_is_truncated_to_the_schema() -> None:
    p = parse_parameter("vehicle.m_c", {"normal": [1.0, 5.0]})
    assert p.bounds == (0.0, math.inf)  # VehicleSpec.m_c: gt = 0
    x = np.array(p.from_unit(np.linspace(0, 1, 101)))
    assert np.all(x > 0) and np.all(np.isfinite(x))


@pytest.mark.parametrize("sampler", ["random", "sobol", "lhs"])
def test_the_same_seed_draws_the_same_design(sampler: str) -> None:
    a, b = unit_design(sampler, 64, 4, seed=11), unit_design(sampler, 64, 4, seed=11)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, unit_design(sampler, 64, 4, seed=12))


def test_lhs_has_one_point_per_stratum() -> None:
    u = unit_design("lhs", 32, 3, seed=0)
    for j in range(3):
        assert sorted(np.floor(u[:, j] * 32).astype(int)) == list(range(32))


def test_saltelli_design_shape_and_blocks() -> None:
    n, d = 16, 3
    x = saltelli_unit(n, d, seed=5)
    assert x.shape == (n * (d + 2), d)
    assert np.array_equal(x, saltelli_unit(n, d, seed=5))
    blocks = saltelli_blocks(n, d)
    assert len(blocks) == len(x) and blocks[:d + 2] == ["A", "AB1", "AB2", "AB3", "B"]
    g = x.reshape(n, d + 2, d)
    a, b = g[:, 0, :], g[:, -1, :]
    for j in range(d):  # AB_j is A with column j from B
        ab = g[:, 1 + j, :]
        assert np.array_equal(ab[:, j], b[:, j])
        others = [k for k in range(d) if k != j]
        assert np.array_equal(ab[:, others], a[:, others])
    with pytest.raises(SamplerError, match="power of two"):
        saltelli_unit(12, d, seed=0)
    with pytest.raises(SamplerError, match="power of two"):
        unit_design("sobol", 12, d, seed=0)


@pytest.mark.parametrize(
    "spec, match",
    [
        ({"uniform": [2.0, 1.0]}, r'"x.y".uniform.*lo < hi'),
        ({"uniform": [1.0]}, r'"x.y".uniform.*2 numbers'),
        ({"loguniform": [0.0, 1.0]}, r'"x.y".loguniform.*0 < lo'),
        ({"normal": [1.0, 0.0]}, r'"x.y".normal.*sd > 0'),
        ({"normal": [1.0, 1.0], "bounds": [3.0, 2.0]}, r'"x.y".bounds'),
        ({"choice": []}, r'"x.y".choice'),
        ({"choice": [1, 1]}, "repeat"),
        ({"gamma": [1.0, 2.0]}, r'"x.y".gamma: unknown key'),
        ({"uniform": [0, 1], "normal": [0, 1]}, "exactly one"),
        ({"uniform": [0, 1], "bounds": [0, 1]}, "only a normal"),
        ({"scale": [0.5, 2.0]}, "no number"),
        (3.0, "expected a table"),
    ],
)
def test_bad_distribution_names_the_key(spec: Any, match: str) -> None:
    with pytest.raises(SamplerError, match=match):
        parse_parameter("x.y", spec)


def test_to_override_round_trips_exactly() -> None:
    rng = np.random.default_rng(0)
    values: list[Any] = [float(x) for x in rng.random(50) * 10.0 ** rng.integers(-8, 8, 50)]
    values += [1.0, 3, True, "wong-reece", 1e-5, 12345678.9]
    for v in values:
        text = to_override("a.b", v)
        got = apply_overrides({}, [text], "<test>")["a"]["b"]
        assert got == v and type(got) is type(v), (text, v)


def test_valid_bounds_reads_the_schema() -> None:
    assert sweep.valid_bounds("controller.s_max") == (0.0, 1.0)
    assert sweep.valid_bounds("terrain.soil.phi") == (0.0, math.pi / 2)
    assert sweep.valid_bounds("estimate.K") == (0.0, math.inf)
    assert sweep.valid_bounds("reference.radius") == (-math.inf, math.inf)


def test_grid_design_is_the_full_factorial() -> None:
    pts = sweep.grid_design({"v": [1, 2], "r": [0.5, 1.0, 1.5]})
    assert len(pts) == 6 and pts[0] == {"v": 1, "r": 0.5} and pts[-1] == {"v": 2, "r": 1.5}


# --- batches ---------------------------------------------------------------------------


def test_batch_size_keeps_several_tasks_per_worker() -> None:
    assert sweep.batch_size_for(1000, 2) == 8
    assert sweep.batch_size_for(9, 2) == 1
    assert sweep.batch_size_for(48, 2) == 4
    assert sweep.batch_size_for(0, 2) == 1
    groups = sweep.batches(list(range(10)), 4)
    assert [len(g.tasks) for g in groups] == [4, 4, 2] and [g.index for g in groups] == [0, 1, 2]


@dataclass(frozen=True)
class _T:
    key: str

    def base_row(self) -> dict[str, Any]:
        return {"key": self.key, "stack": "s"}


def _boom(task: _T) -> dict[str, Any]:
    if task.key == "b":
        raise ZeroDivisionError("no")
    return {**task.base_row(), "status": "ok", "error": None, "task_wall_s": 0.0}


def test_run_batch_turns_an_exception_into_an_error_row() -> None:
    out = sweep.run_batch(sweep.Batch(0, (_T("a"), _T("b"), _T("c"))), _boom)
    assert [r["key"] for r in out["rows"]] == ["a", "b", "c"]
    bad = out["rows"][1]
    assert bad["status"] == "error" and "ZeroDivisionError: no" in bad["error"]
    assert out["rows"][2]["status"] == "ok" and out["wall_s"] >= 0.0


def test_closed_loop_row_turns_a_bad_scenario_into_an_error_row() -> None:
    task = sweep.Task(key="k", stack="baseline", scenario={"name": "x", "duration_s": -1.0},
                      meta={"sample": 3})
    row = sweep.closed_loop_row(task)
    assert row["status"] == "error" and "duration_s" in row["error"]
    assert row["sample"] == 3 and row["stable"] is None and row["task_wall_s"] >= 0.0


# --- the stores ------------------------------------------------------------------------

DTYPES = {"key": "string", "sample": "Int64", "x": "float64", "stack": "string",
          "status": "string", "stable": "boolean"}


def _rows(keys: list[str]) -> list[dict[str, Any]]:
    return [{"key": k, "sample": i, "x": i / 3, "stack": "s", "status": "ok",
             "stable": i % 2 == 0} for i, k in enumerate(keys)]


def test_parquet_store_journal_resume_and_consolidate(tmp_path: Path) -> None:
    st = ParquetStore(tmp_path / "runs.parquet", DTYPES)
    st.prepare()
    keys = [f"k{i}" for i in range(10)]
    st.write(_rows(keys)[:4])
    assert st.done_keys(set(keys)) == set()  # buffered, not yet on disk
    st.flush()
    st.write(_rows(keys)[4:7])
    st.flush()
    assert len(list(st.parts_dir.glob("part-*.parquet"))) == 2
    (st.parts_dir / ".part-x.parquet.123.tmp").write_bytes(b"torn")  # a kill mid-write
    (st.parts_dir / "part-garbage.parquet").write_bytes(b"not parquet")
    again = ParquetStore(tmp_path / "runs.parquet", DTYPES)  # a new process
    again.prepare()
    assert not list(st.parts_dir.glob(".*.tmp"))
    assert again.done_keys(set(keys)) == set(keys[:7])
    df = again.consolidate(keys)
    assert list(df["key"]) == keys[:7] and list(df.columns) == list(DTYPES)
    assert df["stable"].dtype == "boolean" and df["x"].iloc[3] == 1.0
    assert [p.name for p in st.parts_dir.glob("part-*.parquet")] == ["part-garbage.parquet"]
    # a crash between writing runs.parquet and deleting a part: the row is read once
    again.write(_rows(keys)[7:])
    again.flush()
    again.write(_rows(keys)[:2])  # duplicates of rows already in runs.parquet
    again.flush()
    df2 = again.consolidate(keys)
    assert list(df2["key"]) == keys and df2["key"].is_unique
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "runs.parquet"), df2,
                                  check_dtype=False)


def test_json_store_reads_back_and_skips_torn_files(tmp_path: Path) -> None:
    st = JsonRowStore(tmp_path / "runs")
    st.prepare()
    st.write(_rows(["a", "b"]))
    (tmp_path / "runs" / "c.json").write_text('{"key": ')
    assert st.done_keys({"a", "b", "c"}) == {"a", "b"}
    assert [r["key"] for r in st.rows(["b", "c", "a"])] == ["b", "a"]


# --- the engine on a LocalCluster -------------------------------------------------------


def _cheap_tasks(n: int) -> list[sweep.Task]:
    import tomllib

    from planar_sim.scenario import builtin_text

    base = tomllib.loads(builtin_text("paper-right-bend"))
    tasks = []
    for i in range(n):
        data = apply_overrides(base, ["duration_s=0.3", to_override("terrain.soil.c",
                                                                    500.0 + 100 * i)],
                               "<test>")
        sc = parse_scenario(data)
        tasks.append(sweep.Task(key=sweep.run_key(sc, "model-based/pinv", 1),
                                stack="model-based/pinv", scenario=data,
                                meta={"sample": i, "terrain.soil.c": 500.0 + 100 * i}))
    return tasks


def test_run_sweep_runs_only_what_is_missing(tmp_path: Path) -> None:
    dt = {"key": "string", "sample": "Int64", "terrain.soil.c": "float64",
          "stack": "string", "status": "string", "error": "string",
          **sweep.METRIC_DTYPES, "task_wall_s": "float64"}
    tasks = _cheap_tasks(6)
    st = ParquetStore(tmp_path / "runs.parquet", dt)
    st.prepare()
    first = [sweep.closed_loop_row(t) for t in tasks[:2]]
    st.write(first)
    st.flush()
    run = sweep.run_sweep(tasks, st, workers=1, progress=False, batch_size=2)
    assert (run.n_skipped, run.n_run, run.n_failed, run.workers) == (2, 4, 0, 1)
    assert run.batch_size == 2 and not run.interrupted and run.run_s > 0
    df = st.consolidate([t.key for t in tasks])
    assert list(df["sample"]) == list(range(6)) and (df["status"] == "ok").all()
    assert os.listdir(st.parts_dir) == []
    again = sweep.run_sweep(tasks, st, workers=1, progress=False)
    assert again.n_run == 0 and again.workers == 0  # no cluster started


def test_local_cluster_workers_run_without_the_statistical_profiler() -> None:
    """The engine's LocalCluster starts its workers with dask's profiler off
    (cluster.WORKER_CONFIG), and leaves the caller's dask config as it was."""
    import dask

    from analysis.sweep.cluster import WORKER_CONFIG, client

    assert WORKER_CONFIG == {"distributed.worker.profile.enabled": False}
    before = dask.config.get("distributed.worker.profile.enabled")
    with client(None, 1) as (c, n):
        seen = c.run(lambda: __import__("dask").config.get("distributed.worker.profile.enabled"))
    assert n == 1 and list(seen.values()) == [False]
    assert dask.config.get("distributed.worker.profile.enabled") == before
