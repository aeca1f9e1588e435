"""The paper's claim over a neighbourhood of gains, and the closed loop's known sensitivities.

``docs/theory.md`` (*Known sensitivities of the closed loop*) asks that the claim
(baseline unstable, model-based stable on the paper's bend) be reported over a stated
neighbourhood of trajectory gains, and that the sensitivities to the desired-slip cap,
the lateral relaxation law and the QP weights be measured. This script runs the paper's
scenario over such grids:

* ``claim``: baseline, model-based/pinv and model-based/qp over 48 gain sets around the
  defaults (k_dpsi in {4, 8, 16, 25} x k_ppsi in {7.5, 15, 30, 60} x k_f in {1, 2, 4});
  the other gains at their defaults (``qprover.control.TrackingGains``);
* ``slip-cap``: model-based/qp-exact with s_max in {0.8, 0.9, 0.95, 0.99} (k_f = 2);
* ``relaxation``: the plant's lateral relaxation law "max" (default), "rim", "ground"
  for baseline and model-based/qp-exact (k_f = 2);
* ``weights``: model-based/qp-exact with the moment weight w_psi at 0.1, 1 and 10 times
  the default 1/b (k_f = 2);
* ``low-speed-priority``: model-based/qp-exact over the 48 gain sets, without and with
  a force priority while nearly stopped (``low_speed_allocator_options``, weights
  (3, 1/b), below 0.15 m/s and below 0.3 m/s);
* ``recovery-blend``: model-based/qp-exact over the 48 gain sets with that priority,
  switched at 0.3 m/s (``low_speed_blend`` = 0) or mixed over a band below ``low_speed``
  (:class:`qprover.control.stall_recovery.StallRecovery`): 0.1 and 0.2 m/s below
  0.3 m/s, and 0.1 and 0.2 m/s centred on 0.3 m/s (``low_speed`` 0.35 and 0.4).

``qp-exact`` solves the same QP as ``qp`` exactly and faster (``docs/results.md``), so the
sensitivity studies use it. Usage::

    .venv/bin/python -m analysis.sensitivity --out results/sensitivity [--jobs 2]
        [--studies claim,...] [--set terrain.model='wong-reece']

Writes ``runs.parquet`` (one row per run) and ``summary.json``, and prints the tables
that ``docs/results.md`` quotes.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from multiprocessing import Pool
from pathlib import Path
from typing import Any

import pandas as pd

from planar_sim.runner import run_scenario, write_atomic, write_text_atomic
from planar_sim.scenario import load_scenario

K_DPSI = (4.0, 8.0, 16.0, 25.0)
K_PPSI = (7.5, 15.0, 30.0, 60.0)
K_F = (1.0, 2.0, 4.0)
B = 0.23  # half track of the paper's rover [m]
#: The recovery-blend study's (low_speed, low_speed_blend) [m/s].
BLENDS = ((0.3, 0.0), (0.3, 0.1), (0.3, 0.2), (0.35, 0.1), (0.4, 0.2))


def _gain_sets(k_f: tuple[float, ...] = K_F) -> list[dict[str, float]]:
    return [dict(k_dpsi=d, k_ppsi=p, k_f=f) for d, p, f in itertools.product(K_DPSI, K_PPSI, k_f)]


def tasks() -> list[dict[str, Any]]:
    """Every run of the studies: study, label, stack, overrides, gains."""
    out: list[dict[str, Any]] = []

    def add(study: str, label: str, stack: str, gains: dict[str, float], extra: list[str]) -> None:
        sets = [f"controller.gains.{k}={v}" for k, v in gains.items()]
        out.append(dict(study=study, label=label, stack=stack, **gains,
                        overrides=sets + extra))

    for g in _gain_sets():
        for stack in ("baseline", "model-based/pinv", "model-based/qp"):
            add("claim", "default", stack, g, [])
    for g in _gain_sets((2.0,)):
        for cap in (0.8, 0.9, 0.95, 0.99):
            add("slip-cap", f"s_max={cap}", "model-based/qp-exact", g,
                [f"controller.s_max={cap}"])
        for law in ("max", "rim", "ground"):
            for stack in ("baseline", "model-based/qp-exact"):
                add("relaxation", law, stack, g,
                    [f"simulation.options.lateral_relaxation='{law}'"])
        for factor in (0.1, 1.0, 10.0):
            add("weights", f"w_psi={factor:g}/b", "model-based/qp-exact", g,
                [f"controller.allocator.weights=[1.0, {factor / B!r}]"])
    priority = f"controller.options.low_speed_allocator_options={{weights=[3.0, {1.0 / B!r}]}}"
    for g in _gain_sets():
        add("low-speed-priority", "off", "model-based/qp-exact", g, [])
        for v in (0.15, 0.3):
            add("low-speed-priority", f"force priority below {v} m/s", "model-based/qp-exact", g,
                [priority, f"controller.options.low_speed={v}"])
    for g in _gain_sets():
        for low, blend in BLENDS:
            add("recovery-blend", f"band {blend} m/s below {low} m/s", "model-based/qp-exact",
                g, [priority, f"controller.options.low_speed={low}",
                    f"controller.options.low_speed_blend={blend}"])
    return out


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Run one task and return its row (task fields plus the run's metrics)."""
    sc = load_scenario("paper-right-bend", task["overrides"])
    m = run_scenario(sc, task["stack"]).metrics.to_dict()
    row = {k: v for k, v in task.items() if k != "overrides"}
    row.update(m)
    return row


def summarise(df: pd.DataFrame) -> dict[str, Any]:
    """Fractions stable / recovered / stalled per (study, label, stack)."""
    out: dict[str, Any] = {}
    for key, g in df.groupby(["study", "label", "stack"], sort=False):
        study, label, stack = (str(k) for k in key)  # type: ignore[union-attr]
        failures = g["failure"].fillna("")
        out.setdefault(study, []).append(dict(
            label=label,
            stack=stack,
            runs=len(g),
            stable=int(g["stable"].sum()),
            recovered=int(g["recovered"].sum()),
            stalled=int(failures.str.contains("stalled").sum()),
            runaway=int(failures.str.contains("runaway").sum()),
            left_corridor=int(failures.str.contains("cross-track").sum()),
            median_rms_cross_track_m=float(g["rms_cross_track_m"].median()),
        ))
    if "claim" not in set(df.study):
        return out
    claim = df[df.study == "claim"].pivot_table(
        index=["k_dpsi", "k_ppsi", "k_f"], columns="stack", values="stable", aggfunc="first")
    paper = claim[(~claim["baseline"].astype(bool))
                  & claim["model-based/pinv"].astype(bool)
                  & claim["model-based/qp"].astype(bool)]
    out["claim_holds_on"] = dict(gain_sets=len(claim), holds=len(paper),
                                 baseline_unstable=int((~claim["baseline"].astype(bool)).sum()))
    by_damping = {}
    for d, g in claim.groupby(level="k_dpsi"):
        holds = ((~g["baseline"].astype(bool)) & g["model-based/qp"].astype(bool)).sum()
        by_damping[str(d)] = dict(gain_sets=len(g), holds=int(holds),
                                  baseline_unstable=int((~g["baseline"].astype(bool)).sum()),
                                  qp_stable=int(g["model-based/qp"].astype(bool).sum()))
    out["claim_by_k_dpsi"] = by_damping
    return out


STUDIES = ("claim", "slip-cap", "relaxation", "weights", "low-speed-priority",
           "recovery-blend")


def main(out: Path, jobs: int = 2, studies: tuple[str, ...] = STUDIES,
         overrides: tuple[str, ...] = ()) -> None:
    todo = [t for t in tasks() if t["study"] in studies]
    for t in todo:  # the common overrides first: a study's own keys win
        t["overrides"] = [*overrides, *t["overrides"]]
    print(f"{len(todo)} runs of paper-right-bend on {jobs} processes"
          + (f" with {list(overrides)}" if overrides else ""))
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with Pool(jobs) as pool:
        # in the tasks' order, so that runs.parquet and summary.json come out the same
        # whichever run finishes first
        for i, row in enumerate(pool.imap(run_task, todo), 1):
            rows.append(row)
            if i % 20 == 0:
                print(f"  {i}/{len(todo)} done ({time.perf_counter() - t0:.0f} s)")
    df = pd.DataFrame(rows)
    summary = summarise(df)
    write_atomic(out / "runs.parquet", lambda p: df.to_parquet(p, index=False))
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    for study in studies:
        print(f"\n== {study}")
        print(pd.DataFrame(summary[study]).to_string(index=False))
    if "claim_holds_on" in summary:
        print("\nclaim (baseline unstable, pinv and qp stable):", summary["claim_holds_on"])
        print("claim by heading damping k_dpsi:", json.dumps(summary["claim_by_k_dpsi"]))
    print(f"\nwrote {out}/runs.parquet and summary.json in {time.perf_counter() - t0:.0f} s")


def cli(argv: list[str] | None = None) -> int:
    """The study's command line (``--out``, ``--jobs``, ``--studies``, ``--set``)."""
    from .study_cli import study_parser

    ap = study_parser(__doc__, whole=True, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("results/sensitivity"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--studies", default=",".join(STUDIES),
                    help=f"comma-separated subset of {', '.join(STUDIES)}")
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    help="a scenario override for every run, key.path=value (repeatable), "
                         "e.g. terrain.model='wong-reece'")
    a = ap.parse_args(argv)
    main(a.out, a.jobs, tuple(x.strip() for x in a.studies.split(",") if x.strip()),
         tuple(a.overrides))
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
