"""Real-time factor of the closed loop (controller + plant + log) on paper-right-bend.

Run: ``.venv/bin/python benchmarks/bench_closed_loop.py [--repeat N]``. Control and physics
at 1 kHz, 7.2 s simulated. Prints, per stack, the best-of-N wall time of
``ClosedLoop.run()`` (the whole run: the loop, the log and the reference columns
computed after it), the real-time factor against the issue-5 target of 20x for
``model-based/qp``, and the microseconds per control step. Then it splits one
``model-based/qp`` run into its parts by timing each call inside the runner's Python
loop (the timers wrap the instances' methods, which turns the compiled loop of
``planar_sim.compiled_loop`` off, as any such wrapper does; the timers add a little to
each part; the controller's periods are fused, one compiled call each, except those
whose allocation reaches OSQP: ``docs/control.md``), prints the same run in the compiled
loop and the Python loop untimed, best of N each, and counts how often the allocation
reached OSQP.

The first run of a fresh checkout also compiles the numba kernels (``docs/results.md``);
the cache makes later runs start in well under a second. Best-of-N excludes it.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from _timing import best_run

from planar_sim.runner import build_closed_loop
from planar_sim.scenario import load_scenario
from qprover import control

TARGET = 20.0  # issue 5: model-based/qp at least 20x faster than real time


def _timed(acc: dict[str, float], label: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    clock = time.perf_counter

    def wrapper(*args: Any, **kw: Any) -> Any:
        t0 = clock()
        out = fn(*args, **kw)
        acc[label] += clock() - t0
        return out

    return wrapper


def main(repeat: int = 3) -> None:
    sc = load_scenario("paper-right-bend")
    n = round(sc.duration_s * sc.controller.rate_hz)
    print(f"paper-right-bend, {sc.duration_s} s simulated, {n} control steps, best of {repeat}")
    print(f"{'stack':26s} {'wall [s]':>9s} {'x real time':>12s} {'us/step':>9s}")
    for stack in control.available():
        best, _ = best_run(lambda stack=stack: build_closed_loop(sc, stack), repeat)
        note = ""
        if stack == "model-based/qp":
            rtf = sc.duration_s / best
            note = f"   target {TARGET:g}x: {'met' if rtf >= TARGET else 'MISSED'}"
        print(f"{stack:26s} {best:9.3f} {sc.duration_s / best:12.1f} {best / n * 1e6:9.1f}{note}")

    # Where the time of one model-based/qp run goes, timed inside the real loop.
    loop = build_closed_loop(sc, "model-based/qp")
    sim, ctrl = loop.simulator, loop.controller
    acc: dict[str, float] = defaultdict(float)
    parts = [
        (sim, "measure", "plant: measure()"),
        (sim, "step", "plant: step()"),
        (sim, "log_into", "log: plant log_into()"),
        (ctrl, "step", "controller: step() in all"),
        (ctrl, "log_into", "log: controller log_into()"),
        (ctrl, "_fused_step", "  fused periods (stack_period)"),
        (ctrl, "_allocate", "  layered allocations (cells, OSQP)"),
        (ctrl.allocator.backend, "solve", "    of which OSQP back end"),
    ]
    for obj, name, label in parts:
        setattr(obj, name, _timed(acc, label, getattr(obj, name)))
    t0 = time.perf_counter()
    loop.run()
    wall = time.perf_counter() - t0
    alloc = ctrl.allocator
    print(f"\nmodel-based/qp, one run of the Python loop timed by part ({wall / n * 1e6:.1f} us "
          "per step with the timers), mean us per control step:")
    for _, _, label in parts:
        print(f"  {label:32s} {acc[label] / n * 1e6:7.1f}")
    rest = wall - sum(acc[label] for _, _, label in parts[:5])
    print(f"  {'runner (row, loop, post-pass)':32s} {rest / n * 1e6:7.1f}")
    print(f"  ({ctrl.fused_periods} of {n} periods fused: control.period)")  # type: ignore[attr-defined]
    for compiled in (True, False):
        def make(compiled: bool = compiled) -> object:
            loop = build_closed_loop(sc, "model-based/qp")
            loop.compiled_loop = compiled
            return loop

        best, _ = best_run(make, repeat)
        what = "compiled loop (planar_sim.compiled_loop)" if compiled else "Python loop, untimed"
        print(f"  {what:42s} {best / n * 1e6:6.1f} us per step")
    be = alloc.backend
    print(f"\nallocation calls {alloc.calls}: hot start {alloc.hot_starts}, interior shortcut "
          f"{alloc.interior}, OSQP {getattr(be, 'calls', '?')} (certificate re-solves "
          f"{getattr(be, 'refines', '?')}), fallbacks {alloc.fallbacks}")

    # The same stack with OSQP on every request that meets a bound (hot start off), and
    # on every request (both certified guesses off).
    print("\nmodel-based/qp with its certified guesses turned off:")
    for label, opts in (("hot_start = false", ["hot_start=false"]),
                        ("hot_start = interior_shortcut = false",
                         ["hot_start=false", "interior_shortcut=false"])):
        sc_off = load_scenario("paper-right-bend",
                               [f"controller.allocator.{o}" for o in opts])
        best, loop = best_run(lambda sc_off=sc_off: build_closed_loop(sc_off, "model-based/qp"),
                              repeat)
        a = loop.controller.allocator  # type: ignore[attr-defined]
        print(f"  {label:38s} {sc.duration_s / best:6.1f}x real time, {best / n * 1e6:6.1f} "
              f"us/step, OSQP on {a.backend.calls} of {a.calls} steps")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    main(ap.parse_args().repeat)
