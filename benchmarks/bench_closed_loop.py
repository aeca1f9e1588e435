"""Real-time factor of the closed loop (controller + plant + log) on paper-right-bend.

Run: ``.venv/bin/python benchmarks/bench_closed_loop.py [--repeat N]``. Control and physics
at 1 kHz, 7.2 s simulated. Prints, per stack, the best-of-N wall time, the real-time
factor and the microseconds per control step, and splits one model-based/qp step into
its parts (plant step, controller step, measurement, log row).
"""

from __future__ import annotations

import argparse
import time

from planar_sim.runner import build_closed_loop
from planar_sim.scenario import load_scenario
from qprover import control


def main(repeat: int = 3) -> None:
    sc = load_scenario("paper-right-bend")
    n = round(sc.duration_s * sc.controller.rate_hz)
    print(f"paper-right-bend, {sc.duration_s} s simulated, {n} control steps, best of {repeat}")
    print(f"{'stack':26s} {'wall [s]':>9s} {'x real time':>12s} {'us/step':>9s}")
    for stack in control.available():
        best = float("inf")
        for _ in range(repeat):
            loop = build_closed_loop(sc, stack)
            t0 = time.perf_counter()
            loop.run()
            best = min(best, time.perf_counter() - t0)
        print(f"{stack:26s} {best:9.3f} {sc.duration_s / best:12.1f} {best / n * 1e6:9.1f}")

    # Where the time of one model-based/qp step goes.
    loop = build_closed_loop(sc, "model-based/qp")
    sim, ctrl, ref = loop.simulator, loop.controller, loop.reference
    sim.reset()
    ctrl.reset()
    ref.reset()
    parts = {"measure": 0.0, "controller.step": 0.0, "diagnostics": 0.0, "plant.step": 0.0,
             "log_values + reference": 0.0}
    clock = time.perf_counter
    for k in range(n):
        t = k * 1e-3
        t0 = clock()
        m = sim.measure()
        t1 = clock()
        tau = ctrl.step(t, m)
        t2 = clock()
        ctrl.diagnostics  # noqa: B018
        t3 = clock()
        sv = sim.log_values()
        ref.sample(t)
        ref.project(sv[0], sv[1])
        t4 = clock()
        sim.step(tau)
        t5 = clock()
        parts["measure"] += t1 - t0
        parts["controller.step"] += t2 - t1
        parts["diagnostics"] += t3 - t2
        parts["log_values + reference"] += t4 - t3
        parts["plant.step"] += t5 - t4
    print("\nmodel-based/qp, mean us per control step by part:")
    for name, total in parts.items():
        print(f"  {name:26s} {total / n * 1e6:7.1f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    main(ap.parse_args().repeat)
