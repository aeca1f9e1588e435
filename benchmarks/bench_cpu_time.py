"""CPU time of the closed loop per control step, for stacks named on the command line.

Run: ``.venv/bin/python benchmarks/bench_cpu_time.py [STACK ...] [--scenario NAME]
[--repeat N] [--layered] [--python-loop]`` (default: model-based/qp adaptive/qp predictive/qp on
paper-right-bend). Times ``ClosedLoop.run()`` with ``time.process_time`` (the process's
CPU time, which the other jobs of a shared machine disturb far less than the wall
clock), best of N after a warm-up, and prints µs per control step and the real-time
factor that CPU time gives. With ``--layered``, each stack is also timed with its fused
period off (``fused_period = False``, ``docs/control.md``), the two alternating in this
process, and the ratio is printed. With ``--python-loop``, each stack is also timed
with the runner's compiled loop off (``ClosedLoop.compiled_loop = False``,
``planar_sim.compiled_loop``: every period from Python, the fused period still on),
alternating in the same way.
"""

from __future__ import annotations

import argparse
import time

from _timing import best_run

from planar_sim.runner import build_closed_loop
from planar_sim.scenario import load_scenario

DEFAULT = ("model-based/qp", "adaptive/qp", "predictive/qp")


def _loop(sc: object, stack: str, fused: bool, compiled: bool = True) -> object:
    loop = build_closed_loop(sc, stack)  # type: ignore[arg-type]
    if hasattr(loop.controller, "fused_period"):
        loop.controller.fused_period = fused
    loop.compiled_loop = compiled
    return loop


def main(stacks: tuple[str, ...], scenario: str, repeat: int, layered: bool = False,
         python_loop: bool = False) -> None:
    sc = load_scenario(scenario)
    n = round(sc.duration_s * sc.controller.rate_hz)
    print(f"{scenario}: {n} control steps, CPU time, best of {repeat}")
    other = "python loop" if python_loop else "layered"
    ratio = "compiled/python" if python_loop else "fused/layered"
    print(f"{'stack':26s} {'us/step':>9s} {'x real time (CPU)':>18s}"
          + (f" {other + ' us/step':>20s} {ratio:>16s}" if layered or python_loop else ""))
    for stack in stacks:
        if not (layered or python_loop):
            best, _ = best_run(lambda stack=stack: build_closed_loop(sc, stack), repeat,
                               clock=time.process_time)
            print(f"{stack:26s} {best / n * 1e6:9.1f} {sc.duration_s / best:18.1f}")
            continue
        fused_best = layered_best = float("inf")
        for _ in range(repeat):  # alternate: the host's drift hits both alike
            f, _ = best_run(lambda stack=stack: _loop(sc, stack, True), 1,
                            clock=time.process_time)
            g, _ = best_run(lambda stack=stack: _loop(sc, stack, python_loop, not python_loop),
                            1, clock=time.process_time)
            fused_best, layered_best = min(fused_best, f), min(layered_best, g)
        print(f"{stack:26s} {fused_best / n * 1e6:9.1f} {sc.duration_s / fused_best:18.1f} "
              f"{layered_best / n * 1e6:20.1f} {fused_best / layered_best:16.2f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("stacks", nargs="*", default=list(DEFAULT))
    ap.add_argument("--scenario", default="paper-right-bend")
    ap.add_argument("--repeat", type=int, default=4)
    ap.add_argument("--layered", action="store_true",
                    help="also time each stack with its fused period off, alternating")
    ap.add_argument("--python-loop", action="store_true",
                    help="also time each stack with the runner's compiled loop off, alternating")
    a = ap.parse_args()
    main(tuple(a.stacks), a.scenario, a.repeat, a.layered, a.python_loop)
