"""The predictive stack against model-based/qp, in one run (issue 16's targets).

For each case (the paper's bend; paper-right-bend at 3 m/s with a minimum radius of 3 m;
the lane change) both stacks are run in closed loop on planar_sim and their metrics are
printed with the MPC's solve times (OSQP's solve plus update time, median and p99), the
whole MPC step (linearisation, condensing, OSQP, the shift) and the closed loop's real
time factor. Then the design comparisons on the paper's bend: condensed against sparse
QP, the plan's wrench re-allocated at 1 kHz (default) against the plan's pulls used as
DP* (``merge_allocation``), one linearisation against two SQP iterations, and speed
planning on.

    .venv/bin/python benchmarks/bench_predictive.py [--json docs/figures/predictive/bench.json]
        [--quick]

The targets are printed next to the numbers. Wall times depend on the machine's load;
so the run's process CPU time is printed too, and every QP of the run is replayed on
the solver alone (update, warm start, solve; the fastest of 3 passes per QP).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from planar_sim.runner import build_closed_loop
from planar_sim.scenario import load_scenario, parse_scenario

CASES: dict[str, tuple[str, list[str]]] = {
    "paper-right-bend": ("paper-right-bend", []),
    "bend-3mps-r3": ("paper-right-bend", ["reference.cruise_speed=3.0",
                                          "reference.radius=3.0"]),
    "lane-change": ("lane-change", []),
}


def map_geometry(d: dict[str, Any]) -> None:
    """The stability map's duration rule (``analysis/stability_map.py``): the bend starts
    0.33 s after the ramp and the run lasts until 4 s after it ends."""
    from qprover.trajectory import RightBend

    ref = dict(d["reference"])
    v = float(ref["cruise_speed"])
    a = float(ref.get("accel", 1.0))
    ref["lead_in"] = v * v / (2.0 * a) + v * 0.33
    ref["run_out"] = v * 4.0 + 1.0
    bend = RightBend(**{k: x for k, x in ref.items() if k != "path"})
    d["reference"] = ref
    d["duration_s"] = round(bend.time_at(bend.length - ref["run_out"]) + 4.0, 6)

VARIANTS: dict[str, dict[str, Any]] = {
    "sparse QP": {"formulation": "sparse"},
    "merged allocation": {"merge_allocation": True},
    "2 SQP iterations": {"iterations": 2},
    "100 Hz MPC": {"mpc_rate_hz": 100.0},
    "speed planning": {"speed_planning": True},
}


def run(case: str, stack: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """One closed-loop run: its metrics and, for a predictive stack, the MPC's times."""
    name, ov = CASES[case]
    d = load_scenario(name, ov).model_dump()
    d["controller"]["options"].update(options or {})
    if case == "bend-3mps-r3":
        map_geometry(d)
    loop = build_closed_loop(parse_scenario(d, name), stack)
    if hasattr(loop.controller, "qp_log"):
        loop.controller.qp_log = []
    t0 = time.perf_counter()
    c0 = time.process_time()
    res = loop.run()
    wall = time.perf_counter() - t0
    res_cpu = time.process_time() - c0
    m = res.metrics
    out: dict[str, Any] = {
        "case": case, "stack": stack, "options": options or {}, "stable": m.stable,
        "failure": m.failure, "rms_cross_track_m": m.rms_cross_track_m,
        "max_cross_track_m": m.max_cross_track_m,
        "final_position_error_m": m.final_position_error_m,
        "rms_heading_error_rad": m.rms_heading_error_rad, "duration_s": m.duration_s,
        "wall_s": wall, "realtime_factor": m.duration_s / wall, "cpu_s": res_cpu,
        "realtime_factor_cpu": m.duration_s / res_cpu,
    }
    c = loop.controller
    if hasattr(c, "solve_times"):
        st = np.array(c.solve_times) * 1e3
        mt = np.array(c.mpc_times) * 1e3
        rep = replay_times(c) * 1e3
        out.update(replay_ms_median=float(np.median(rep)),
                   replay_ms_p99=float(np.percentile(rep, 99)))
        out.update(solves=c.mpc_solves, mpc_fallbacks=c.mpc_fallback_count,
                   solve_ms_median=float(np.median(st)), solve_ms_p99=float(np.percentile(st, 99)),
                   mpc_step_ms_median=float(np.median(mt)),
                   mpc_step_ms_p99=float(np.percentile(mt, 99)))
    return out


def replay_times(stack: Any, passes: int = 3) -> np.ndarray:
    """The solver alone, replayed: every QP of the run (``stack.qp_log``) updated and
    solved in order on a workspace like the stack's, ``passes`` times; per QP the fastest
    pass [s] (so preemption by other processes drops out)."""
    import osqp

    st = stack.structure
    log = stack.qp_log
    if st.form != "condensed":  # the sparse form's A changes too: not logged
        return np.full(1, np.nan)
    best = np.full(len(log), np.inf)
    for _ in range(passes):
        solver = None
        for i, (Px, q, lo, hi, fresh) in enumerate(log):
            t0 = time.perf_counter()
            if fresh or solver is None:
                P = st.P.copy()
                P.data = Px
                A = st.A.copy()
                A.data = np.ones(A.nnz)
                solver = osqp.OSQP()
                solver.setup(P, q, A, lo, hi, **stack.osqp_settings)
                t0 = time.perf_counter()  # the setup is not a solve
            else:
                solver.update(q=q, l=lo, u=hi, Px=Px)
            solver.warm_start(x=np.zeros(st.n))
            solver.solve(raise_error=False)
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def line(r: dict[str, Any]) -> str:
    """One printed row."""
    s = (f"{r['case']:18s} {r['stack']:15s} stable={r['stable']!s:5s} "
         f"max={r['max_cross_track_m']:.3f} rms={r['rms_cross_track_m']:.3f} "
         f"final={r['final_position_error_m']:.3f} x{r['realtime_factor']:.1f}"
         f" (cpu x{r['realtime_factor_cpu']:.1f})")
    if "solve_ms_median" in r:
        s += (f" solve {r['solve_ms_median']:.2f}/{r['solve_ms_p99']:.2f} ms"
              f" (replayed {r['replay_ms_median']:.2f}/{r['replay_ms_p99']:.2f})"
              f" step {r['mpc_step_ms_median']:.2f}/{r['mpc_step_ms_p99']:.2f} ms"
              f" fallbacks {r['mpc_fallbacks']}/{r['solves']}")
    return s


TARGETS = """targets (issue 16): paper's bend stable, max <= 0.35 m, rms <= 0.20 m, final no worse
than model-based/qp; bend-3mps-r3 stable, max <= 0.5 m; lane change max <= 0.03 m; solve
<= 1 ms median, <= 3 ms p99; closed loop >= 10x real time."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    ap.add_argument("--quick", action="store_true", help="skip the design comparisons")
    args = ap.parse_args(argv)
    rows = []
    for case in CASES:
        for stack in ("model-based/qp", "predictive/qp"):
            r = run(case, stack)
            rows.append(r)
            print(line(r), flush=True)
    print(TARGETS)
    if not args.quick:
        print("\ndesign comparisons on the paper's bend (predictive/qp):")
        for label, opts in VARIANTS.items():
            r = run("paper-right-bend", "predictive/qp", opts)
            r["variant"] = label
            rows.append(r)
            print(f"{label:20s} " + line(r), flush=True)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
