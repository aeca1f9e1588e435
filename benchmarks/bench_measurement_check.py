"""What the finiteness check of a stack's measurement costs per Python step.

Every stack's ``step`` starts with :func:`qprover.measurement.checked_wheel_speeds`,
which refuses a NaN or an infinity in any field. This script steps ``baseline`` and
``model-based/qp`` through the same synthetic measurement stream (1 m/s on the paper's
bend, 10 rad/s wheels) with the check and with it swapped for the bare ``four`` call it
replaced, alternating in one process (the machine is shared and noisy), and prints the
best time per step of each and their ratio.

A host's compiled loop (``planar_sim.compiled_loop``) runs its periods without calling
``step``, so the closed loop of those stacks does not pay it
(``benchmarks/bench_closed_loop.py``).

    .venv/bin/python benchmarks/bench_measurement_check.py [--rounds 7] [--steps 20000]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

import qprover.control.baseline as baseline_module
import qprover.control.model_based as model_based_module
from qprover import control
from qprover.measurement import Measurement, checked_wheel_speeds
from qprover.validation import four


def _unchecked(m: Measurement, owner: str) -> Any:
    return four(m.wheel_speeds, "wheel_speeds")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--steps", type=int, default=20000)
    a = ap.parse_args()
    w = np.full(4, 10.0)
    stream = [Measurement(t=i * 1e-3, x=1e-3 * i, y=0.0, psi=0.0, vx=1.0, vy=0.0,
                          yaw_rate=0.0, wheel_speeds=w) for i in range(a.steps)]
    print(f"{a.steps} steps, best of {a.rounds} rounds each, alternating")
    for name, module in (("baseline", baseline_module), ("model-based/qp", model_based_module)):
        stack = control.get(name)
        for m in stream[:3000]:  # compile and warm
            stack.step(m.t, m)
        best = {"checked": float("inf"), "unchecked": float("inf")}
        for _ in range(a.rounds):
            for label, fn in (("checked", checked_wheel_speeds), ("unchecked", _unchecked)):
                module.checked_wheel_speeds = fn  # type: ignore[attr-defined]
                stack.reset()
                t0 = time.perf_counter()
                for m in stream:
                    stack.step(m.t, m)
                best[label] = min(best[label], (time.perf_counter() - t0) / len(stream))
        module.checked_wheel_speeds = checked_wheel_speeds  # type: ignore[attr-defined]
        ratio = best["checked"] / best["unchecked"]
        print(f"{name:16s} checked {best['checked'] * 1e6:6.2f} us/step, unchecked "
              f"{best['unchecked'] * 1e6:6.2f} us/step, ratio {ratio:.3f}")


if __name__ == "__main__":
    main()
