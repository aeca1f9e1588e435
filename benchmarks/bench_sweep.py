"""Throughput, speed-up and scheduling overhead of the sweep engine (issue 15, speed).

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--runs 1000] [--speedup-runs 128]
[--repeat 2] [--stack model-based/qp] [--json FILE]``.

* **1,000 runs**: ``--runs`` closed-loop runs of the paper's bend (``paper-right-bend``,
  7.2 s, the stack ``--stack``) with the soil drawn at random (c, phi, K as in
  ``analysis/specs/robustness-bend.toml``), on a 2-worker LocalCluster whose kernels are
  loaded first (``warm_closed_loops`` on every worker, outside the timing). The time is
  that of the engine's task loop (submit, run, collect, write the Parquet journal); the
  cluster's start and stop are printed apart.
* **Speed-up**: the same ``--speedup-runs`` runs with 1 worker, then with 2 (fresh
  stores, warm workers), ``--repeat`` rounds in one invocation: the ratio of the loop
  times per round and of the best loop times.
* **Profiler** (``--profiler-rounds N``): the same runs on 1 worker with dask's
  statistical profiler on and off (the engine turns it off: ``analysis.sweep.cluster``),
  alternating, N rounds: the mean run of each.
* **Overhead**: per configuration, ``1 - sum(run wall) / (workers x loop time)``: the
  share of the workers' time not spent inside a run (scheduling, transfer, writing,
  the idle tail of the last batches); and the in-batch cost ``sum(batch wall) -
  sum(run wall)``.

The cores are shared with whatever else runs on the machine: the load average before
and after each phase is printed with the numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
import tomllib
from functools import partial
from pathlib import Path
from typing import Any

from analysis.sweep import (
    METRIC_DTYPES,
    ParquetStore,
    Task,
    parse_parameter,
    run_key,
    run_sweep,
    to_override,
    unit_design,
    warm_closed_loops,
)
from planar_sim.scenario import apply_overrides, builtin_text, parse_scenario

PARAMS = {"terrain.soil.c": {"uniform": [500.0, 5000.0]},
          "terrain.soil.phi": {"uniform": [0.44, 0.66]},
          "terrain.soil.K": {"loguniform": [0.006, 0.03]}}


def tasks_for(n: int, stack: str, seed: int = 0) -> list[Task]:
    """``n`` runs of the paper's bend with a random soil (controller on the nominal)."""
    base = tomllib.loads(builtin_text("paper-right-bend"))
    params = [parse_parameter(k, v) for k, v in PARAMS.items()]
    u = unit_design("random", n, len(params), seed)
    cols = [p.from_unit(u[:, j]) for j, p in enumerate(params)]
    out = []
    for i in range(n):
        vals = {p.path: cols[j][i] for j, p in enumerate(params)}
        sets = ['estimate.preset="paper-dry-sand"',
                *(to_override(k, v) for k, v in vals.items())]
        data = apply_overrides(base, sets, "<bench>")
        sc = parse_scenario(data)
        out.append(Task(key=run_key(sc, stack, 1), stack=stack, scenario=data,
                        meta={"sample": i, **vals}))
    return out


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def host_probe(stack: str, repeat: int = 3) -> float:
    """CPU time [us] per control step of one warm closed loop of the bend in this process
    (best of ``repeat``): how fast the host is at the moment, since the wall-clock loop
    time of the sweep moves with it."""
    from planar_sim.runner import build_closed_loop
    from planar_sim.scenario import load_scenario

    sc = load_scenario("paper-right-bend")
    n = round(sc.duration_s * sc.controller.rate_hz)
    build_closed_loop(sc, stack).run()
    best = math.inf
    for _ in range(repeat):
        loop = build_closed_loop(sc, stack)
        t0 = time.process_time()
        loop.run(warm_up=False)
        best = min(best, time.process_time() - t0)
    return round(best / n * 1e6, 2)


def once(tasks: list[Task], workers: int, root: Path) -> dict[str, Any]:
    """Run ``tasks`` from scratch on ``workers`` warm workers; the timings."""
    dtypes = {"key": "string", "sample": "Int64", **dict.fromkeys(PARAMS, "float64"),
              "stack": "string", "status": "string", "error": "string", **METRIC_DTYPES,
              "task_wall_s": "float64"}
    store = ParquetStore(root / f"w{workers}-{len(tasks)}" / "runs.parquet", dtypes)
    load0 = _load()
    t0 = time.perf_counter()
    run = run_sweep(tasks, store, workers=workers, progress=False,
                    warm=partial(warm_closed_loops, tasks[0].scenario, [tasks[0].stack]))
    total = time.perf_counter() - t0
    df = store.consolidate([t.key for t in tasks])
    assert len(df) == len(tasks) and run.n_failed == 0, "the benchmark sweep is incomplete"
    return {
        "workers": workers, "runs": len(tasks), "batch_size": run.batch_size,
        "loop_s": round(run.loop_s, 3), "total_s": round(total, 3),
        "cluster_s": round(run.cluster_s, 3), "warm_s": round(run.warm_s, 3),
        "run_sum_s": round(run.run_s, 3), "mean_run_s": round(run.run_s / len(tasks), 4),
        "runs_per_s": round(len(tasks) / run.loop_s, 3),
        "overhead_fraction": round(run.overhead_fraction, 4),
        "in_batch_overhead_s": round(run.batch_s - run.run_s, 4),
        "stable": int(df["stable"].fillna(False).sum()),
        "errors": int((df["status"] != "ok").sum()),
        "load_before": load0, "load_after": _load(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--speedup-runs", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=2, help="rounds of 1 then 2 workers")
    ap.add_argument("--stack", default="model-based/qp")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    ap.add_argument("--profiler-rounds", type=int, default=0,
                    help="rounds of --speedup-runs on 1 worker with dask's profiler on, "
                         "then off (the engine's default), alternating")
    a = ap.parse_args()
    print(f"cores: {os.cpu_count()}, load average: {_load()}, stack: {a.stack}")
    res: dict[str, Any] = {"cores": os.cpu_count(), "stack": a.stack}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        small = tasks_for(a.speedup_runs, a.stack, seed=1)
        rounds = []
        # 1, 2, 1, 2, ...: a burst of other load hits both
        for r in range(a.repeat if a.speedup_runs else 0):
            one = once(small, 1, root / f"r{r}")
            two = once(small, 2, root / f"r{r}")
            rounds.append({"one": one, "two": two,
                           "speedup": round(one["loop_s"] / two["loop_s"], 3)})
            print(f"speed-up, {a.speedup_runs} runs, round {r + 1}: 1 worker "
                  f"{one['loop_s']:.1f} s (mean run {one['mean_run_s']:.3f} s), 2 workers "
                  f"{two['loop_s']:.1f} s (mean run {two['mean_run_s']:.3f} s) -> "
                  f"{rounds[-1]['speedup']:.2f}x (overhead {one['overhead_fraction']:.1%} / "
                  f"{two['overhead_fraction']:.1%}; load {one['load_before']} -> "
                  f"{two['load_after']})")
        if rounds:  # --repeat 0 or --speedup-runs 0: the 1,000 runs alone
            best1 = min(x["one"]["loop_s"] for x in rounds)
            best2 = min(x["two"]["loop_s"] for x in rounds)
            res["speedup"] = {"rounds": rounds, "best_one_s": best1, "best_two_s": best2,
                              "speedup_of_best": round(best1 / best2, 3)}
            print(f"speed-up of the best loop times: {best1:.1f} s / {best2:.1f} s = "
                  f"{best1 / best2:.2f}x")
        if a.profiler_rounds:
            from analysis.sweep import cluster

            prof: dict[str, list[float]] = {"on": [], "off": []}
            for r in range(a.profiler_rounds):
                for mode in ("on", "off"):
                    cluster.WORKER_CONFIG["distributed.worker.profile.enabled"] = mode == "on"
                    out = once(small, 1, root / f"p{r}{mode}")
                    prof[mode].append(out["mean_run_s"])
            cluster.WORKER_CONFIG["distributed.worker.profile.enabled"] = False
            res["profiler"] = prof
            print(f"dask's worker profiler, {a.speedup_runs} runs on 1 worker, mean run [s]: "
                  f"on {prof['on']}, off {prof['off']}; off / on of the sums "
                  f"{sum(prof['off']) / sum(prof['on']):.3f}")
        if a.runs:
            probe0 = host_probe(a.stack)
            big = once(tasks_for(a.runs, a.stack, seed=0), 2, root)
            big["host_probe_us_per_step"] = [probe0, host_probe(a.stack)]
            res["thousand"] = big
            print(f"host probe (CPU per control step of one run, before / after): "
                  f"{probe0} / {big['host_probe_us_per_step'][1]} us")
            print(f"{a.runs} runs on 2 workers: loop {big['loop_s']:.1f} s "
                  f"({big['runs_per_s']:.2f} runs/s, mean run {big['mean_run_s']:.3f} s, "
                  f"batch {big['batch_size']}), cluster start+stop {big['cluster_s']:.1f} s, "
                  f"warm-up {big['warm_s']:.1f} s, overhead {big['overhead_fraction']:.1%}, "
                  f"in-batch {big['in_batch_overhead_s']:.3f} s; load {big['load_before']} "
                  f"-> {big['load_after']}")
    print(json.dumps(res, indent=2))
    if a.json is not None:
        a.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
