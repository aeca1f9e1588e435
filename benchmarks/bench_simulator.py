"""Speed of the planar plant alone (no controller): microseconds per physics step.

Run: ``.venv/bin/python benchmarks/bench_simulator.py``. Simulates 10 s at dt = 1 ms
(10,000 steps) of the four-wheel plant on the paper's sand under slowly varying
torques (a turn), times each ``Simulator.step`` call, and prints the median and p99 per
step, the wall time of the whole run and the real-time factor. The target of issue 3
is 10 s in under 0.3 s of wall time (under 30 us per step, 33x real time).

Variants: the default (uniform soil, Eq. 21 loads), a terrain with patches, load
transfer on, noisy sensors read every step, and the one-wheel model.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np

from planar_sim import (
    Noise,
    OneWheelSimulator,
    Polygon,
    Rectangle,
    SensorModel,
    Simulator,
    SoilPatch,
    Terrain,
)
from qprover.terramechanics import Soil, get_preset
from qprover.vehicle import VehicleParams

DT = 1e-3  # [s]
T_END = 10.0  # [s]


def _torques(n: int) -> list[tuple[float, float, float, float]]:
    """A gentle left turn with a slowly varying differential torque [N m]."""
    out = []
    for k in range(n):
        d = 0.4 * math.sin(2.0 * math.pi * 0.2 * k * DT)
        out.append((1.2 + d, 1.2 + d, 1.0 - d, 1.0 - d))
    return out


def _time_steps(step: Callable[[object], None], inputs: list[object]) -> tuple[float, float, float]:
    clock = time.perf_counter_ns
    samples = np.empty(len(inputs))
    t_start = time.perf_counter()
    for k, u in enumerate(inputs):
        t0 = clock()
        step(u)
        samples[k] = clock() - t0
    wall = time.perf_counter() - t_start
    samples /= 1e3
    return float(np.median(samples)), float(np.percentile(samples, 99)), wall


def main() -> None:
    n = round(T_END / DT)
    veh = VehicleParams.paper()
    sand = Soil.paper_dry_sand()
    patches = [
        SoilPatch(Rectangle(1.0, -5.0, 3.0, 5.0), get_preset("lete-sand")),
        SoilPatch(Polygon([(4.0, -2.0), (8.0, -2.0), (8.0, 6.0), (5.0, 6.0)]),
                  get_preset("sandy-loam-lll-15")),
    ]
    noisy = SensorModel(
        encoders=Noise(sigma=0.05, quantum=0.01),
        ground_velocity=Noise(sigma=0.02, bias=0.01),
        yaw_rate=Noise(sigma=0.005),
        position=Noise(sigma=0.01),
        heading=Noise(sigma=0.002),
    )
    tq = _torques(n)
    rows: list[tuple[str, float, float, float]] = []
    # Load (or, in a fresh checkout, compile) the plant's numba kernels before timing.
    warm = Simulator(veh, sand, DT)
    warm.step(tq[0])
    warm.log_values()

    def four_wheel(label: str, measure: bool = False, **kw: object) -> None:
        sim = Simulator(veh, kw.pop("terrain", sand), DT, **kw)  # type: ignore[arg-type]
        sim.reset(vx=1.0, wheel_speeds=(10.0, 10.0, 10.0, 10.0))
        if measure:
            def step(u: object) -> None:
                sim.step(u)  # type: ignore[arg-type]
                sim.measure()
        else:
            step = sim.step  # type: ignore[assignment]
        rows.append((label, *_time_steps(step, tq)))  # type: ignore[arg-type]

    four_wheel("four wheels, uniform sand (default)")
    four_wheel("four wheels, terrain with 2 patches", terrain=Terrain(sand, patches))
    four_wheel("four wheels, load transfer", load_transfer=True)
    four_wheel("four wheels, substeps=2", substeps=2)
    four_wheel("four wheels + noisy measure() each step", measure=True, sensors=noisy, seed=1)

    one = OneWheelSimulator(veh, sand, DT)
    rows.append(("one wheel", *_time_steps(one.step, [1.0] * n)))  # type: ignore[arg-type]

    print(f"python {sys.version.split()[0]}, {n} steps of dt = {DT * 1e3:g} ms ({T_END:g} s)")
    print(f"{'plant':42s} {'median [us]':>11s} {'p99 [us]':>9s} {'wall [s]':>9s} {'x real':>7s}")
    for label, med, p99, wall in rows:
        print(f"{label:42s} {med:11.2f} {p99:9.2f} {wall:9.3f} {T_END / wall:7.1f}")
    print("target (issue 3): 10 s of the default plant in < 0.3 s wall, < 30 us/step median")


if __name__ == "__main__":
    main()
