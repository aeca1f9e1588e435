"""Per-step cost of every controller stack, and of the layers of the model-based one.

The measurement stream is recorded once from a closed-loop run of the paper's bend
(model-based/pinv on planar_sim, 9 s at 1 kHz: acceleration, the saturated bend and
the run-out), so that every stack sees realistic, partly saturating inputs. Without
planar_sim a synthetic stream is used. Each stack is reset, then stepped through the
whole stream; every call is timed with ``perf_counter_ns``.

Prints median and p99 per step [us], the ratio to the baseline, the median time inside
the allocator's ``allocate`` call and the rest of the step ("fused" for a stack whose
periods are one compiled call, ``docs/control.md``), and a per-layer breakdown
of model-based/pinv. Target (issue 4): a model-based/pinv step of at most 20 us, so that
controller plus plant can run 20x faster than real time at 1 kHz.

    .venv/bin/python benchmarks/bench_controller.py [--seconds 9] [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from qprover import control, trajectory
from qprover.control import kernels
from qprover.measurement import Measurement
from qprover.terramechanics import Soil
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()
SOIL = Soil.paper_dry_sand()


def recorded_stream(seconds: float) -> tuple[list[Measurement], str]:
    """Measurements of a closed-loop run of the paper's bend (or a synthetic stream)."""
    n = round(seconds * 1000)
    try:
        from planar_sim.simulator import Simulator
    except ImportError:
        out = []
        for k in range(n):
            t = k * 1e-3
            v = min(t, 1.7)
            out.append(Measurement(t=t, x=v * t, y=0.05 * math.sin(t), psi=0.3 * math.sin(t),
                                   vx=v, vy=0.05 * math.cos(3 * t), yaw_rate=0.5 * math.cos(t),
                                   wheel_speeds=np.full(4, 1.2 * v / V.radius)))
        return out, "synthetic"
    sim = Simulator(V, SOIL, dt=1e-3)
    sim.reset()
    c = control.get("model-based/pinv", V, SOIL, trajectory.RightBend.paper())
    out = []
    for k in range(n):
        m = sim.measure()
        out.append(m)
        sim.step(c.step(k * 1e-3, m))
    return out, "closed loop, paper bend, model-based/pinv"


def time_stack(name: str, stream: list[Measurement], repeat: int
               ) -> tuple[np.ndarray, float, bool]:
    """Per-step times [us] (best of ``repeat`` passes per step), the median time [us]
    spent inside the allocator's ``allocate`` call (0 for the baseline, which has none)
    and whether the stack's periods ran fused (``control.period``: one compiled call,
    with no ``allocate`` call to time)."""
    c = control.get(name, V, SOIL, trajectory.RightBend.paper())
    clock = time.perf_counter_ns
    inside = [0]
    alloc = getattr(c, "allocator", None)
    if alloc is not None:
        original = alloc.allocate

        def timed(*args: object) -> object:
            t0 = clock()
            out = original(*args)
            inside[0] = clock() - t0
            return out

        alloc.allocate = timed  # type: ignore[method-assign]
    best = np.full(len(stream), np.inf)
    best_alloc = np.full(len(stream), np.inf)
    for _ in range(repeat):
        c.reset()
        times = np.empty(len(stream))
        a = np.empty(len(stream))
        for k, m in enumerate(stream):
            t0 = clock()
            c.step(m.t, m)
            times[k] = clock() - t0
            a[k] = inside[0]
        best = np.minimum(best, times)
        best_alloc = np.minimum(best_alloc, a)
    fused = getattr(c, "fused_periods", 0) > len(stream) // 2
    return best / 1e3, float(np.median(best_alloc)) / 1e3, fused


def layer_breakdown(stream: list[Measurement]) -> dict[str, float]:
    """Median cost [us] of each layer of model-based/pinv, timed on the same stream, as
    ``ModelBasedStack.step`` calls them (the wheel layer, force to slip plus slip PI, is
    one compiled call)."""
    c = control.get("model-based/pinv", V, SOIL, trajectory.RightBend.paper())
    c.reset()
    clock = time.perf_counter_ns
    names = ["trajectory controller", "traction update", "allocation (pinv)",
             "force to slip + slip PI", "whole step"]
    acc: dict[str, list[float]] = {k: [] for k in names}
    tc, ref, alloc, servo = c.traction, c.reference, c.allocator, c.slip_servo
    Rr, s_max, f_max, inv_h, k_s, k_ds = c._wheel_consts
    dp = np.zeros(4)
    for m in stream:
        w = m.wheel_speeds
        t0 = clock()
        F_X, M = c.tracking.step(m.t, m, ref)
        t1 = clock()
        tc.update(m.vx, m.vy, m.yaw_rate, w)
        t2 = clock()
        res = alloc.allocate((F_X, M), tc.F_l, tc.lower, tc.upper)
        dp[:] = res.forces
        t3 = clock()
        kernels.wheel_torques(dp, tc.state, Rr, s_max, f_max, inv_h, k_s, k_ds, w,
                              servo.kernel_constants(), servo.state)
        t4 = clock()
        for k, dt in zip(names, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0), strict=True):
            acc[k].append(dt / 1e3)
    return {k: float(np.median(v)) for k, v in acc.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=9.0, help="length of the stream [s]")
    ap.add_argument("--repeat", type=int, default=3, help="passes per stack (best kept)")
    args = ap.parse_args()
    stream, kind = recorded_stream(args.seconds)
    print(f"stream: {len(stream)} measurements ({kind}); best of {args.repeat} passes")
    print(f"{'stack':28s} {'median us':>10s} {'p99 us':>9s} {'x baseline':>11s} "
          f"{'allocate us':>12s} {'rest us':>8s}")
    base = None
    for name in control.available():
        us, alloc, fused = time_stack(name, stream, args.repeat)
        med = float(np.median(us))
        p99 = float(np.percentile(us, 99))
        base = med if base is None else base
        split = (f"{'fused':>12s} {'':>8s}" if fused
                 else f"{alloc:12.1f} {med - alloc:8.1f}")
        print(f"{name:28s} {med:10.1f} {p99:9.1f} {med / base:11.2f} {split}")
    print("\nmodel-based/pinv, per layer (median us):")
    for k, v in layer_breakdown(stream).items():
        print(f"  {k:24s} {v:7.1f}")
    print("\ntarget: model-based/pinv step <= 20 us (issue 4)")


if __name__ == "__main__":
    main()
