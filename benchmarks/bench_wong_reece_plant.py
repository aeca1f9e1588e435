"""The Wong-Reece plant against the paper's (Bekker-Janosi) plant, in one run.

Run: ``.venv/bin/python benchmarks/bench_wong_reece_plant.py [--repeat N]``. Prints, best
of N after a warm-up, (1) the plant alone (``Simulator.step`` at 1 kHz under a fixed
torque pattern that accelerates and turns, 5 s simulated) and (2) the ``model-based/qp``
closed loop on ``paper-right-bend`` (control and physics at 1 kHz, 7.2 s), on each wheel
model: the real-time factors and their ratio. Issue 13's targets: the plant alone on
``wong-reece`` >= 30x real time, the closed loop on it >= 15x.
"""

from __future__ import annotations

import argparse
import time

from _timing import best_run

from planar_sim import Simulator
from planar_sim.runner import build_closed_loop
from planar_sim.scenario import load_scenario
from qprover.terramechanics import Soil
from qprover.vehicle import VehicleParams

MODELS = ("bekker-janosi", "wong-reece")
PLANT_TARGET = 30.0
LOOP_TARGET = 15.0


def plant_rtf(model: str, repeat: int) -> float:
    v = VehicleParams.paper()
    best = float("inf")
    for _ in range(repeat + 1):  # the first pass loads (or compiles) the kernels
        sim = Simulator(v, Soil.paper_dry_sand(), wheel_model=model)
        t0 = time.perf_counter()
        for k in range(5000):
            sim.step((1.5, 1.5, 1.5, 1.5) if k < 2500 else (2.0, 2.0, 0.8, 0.8))
        best = min(best, time.perf_counter() - t0)
    return 5.0 / best


def loop_rtf(model: str, repeat: int) -> float:
    sc = load_scenario("paper-right-bend", [f"terrain.model='{model}'"])
    best, _ = best_run(lambda: build_closed_loop(sc, "model-based/qp"), repeat)
    return sc.duration_s / best


def main(repeat: int = 3) -> None:
    print(f"best of {repeat}; x real time at 1 kHz")
    print(f"{'':28s} {'bekker-janosi':>14s} {'wong-reece':>11s} {'ratio':>7s}  target")
    for label, fn, target in (("plant alone", plant_rtf, PLANT_TARGET),
                              ("model-based/qp closed loop", loop_rtf, LOOP_TARGET)):
        bj, wr = (fn(m, repeat) for m in MODELS)
        verdict = "met" if wr >= target else "MISSED"
        print(f"{label:28s} {bj:14.1f} {wr:11.1f} {wr / bj:7.2f}  {target:g}x: {verdict}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    main(ap.parse_args().repeat)
