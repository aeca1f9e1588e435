"""CPU time of the closed loop per control step, for stacks named on the command line.

Run: ``.venv/bin/python benchmarks/bench_cpu_time.py [STACK ...] [--scenario NAME]
[--repeat N]`` (default: model-based/qp adaptive/qp predictive/qp on paper-right-bend).
Times ``ClosedLoop.run()`` with ``time.process_time`` (the process's CPU time, which the
other jobs of a shared machine disturb far less than the wall clock), best of N after a
warm-up, and prints µs per control step and the real-time factor that CPU time gives.
"""

from __future__ import annotations

import argparse
import time

from _timing import best_run

from planar_sim.runner import build_closed_loop
from planar_sim.scenario import load_scenario

DEFAULT = ("model-based/qp", "adaptive/qp", "predictive/qp")


def main(stacks: tuple[str, ...], scenario: str, repeat: int) -> None:
    sc = load_scenario(scenario)
    n = round(sc.duration_s * sc.controller.rate_hz)
    print(f"{scenario}: {n} control steps, CPU time, best of {repeat}")
    print(f"{'stack':26s} {'us/step':>9s} {'x real time (CPU)':>18s}")
    for stack in stacks:
        best, _ = best_run(lambda stack=stack: build_closed_loop(sc, stack), repeat,
                           clock=time.process_time)
        print(f"{stack:26s} {best / n * 1e6:9.1f} {sc.duration_s / best:18.1f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("stacks", nargs="*", default=list(DEFAULT))
    ap.add_argument("--scenario", default="paper-right-bend")
    ap.add_argument("--repeat", type=int, default=4)
    a = ap.parse_args()
    main(tuple(a.stacks), a.scenario, a.repeat)
