"""Accuracy of the Wong-Reece solver against its quadrature reference, random cases.

Run: ``.venv/bin/python benchmarks/wong_reece_accuracy.py [--cases 600] [--seed 1]``.
Draws soils, wheels, loads, slips and rear ratios from the space of
``tests/test_wong_reece.py::test_against_quad_reference`` (with a fine shear modulus
K = 5 mm and no cohesion or k_c drawn more often), solves each with
``WongReece.solve`` and ``WongReece.reference`` (scipy ``quad`` at 1e-12), and prints
the six worst cases and how many miss the test's 1e-4 (the errors as the test forms
them: sinkage relative, DP and T relative to the larger of the value and the shear
force scale). About 0.1 s per case.
"""

from __future__ import annotations

import argparse
import math
import random
import warnings

from qprover.terramechanics import Soil, Wheel, WongReece


def shear_scale(m: WongReece, fn: float, entry_angle: float) -> float:
    """``c A + F_n tan(phi)`` [N], as the test forms it."""
    so, w = m.soil, m.wheel
    area = w.width * w.radius * entry_angle * (1.0 + m.rear_ratio)
    return so.c * area + fn * math.tan(so.phi)


def main(cases: int, seed: int) -> None:
    rng = random.Random(seed)
    rows = []
    for _ in range(cases):
        soil = Soil.from_bekker(
            n=rng.uniform(0.3, 1.5), k_c=rng.choice([0.0, rng.uniform(0.0, 1e5)]),
            k_phi=rng.uniform(2e5, 6e6), c=rng.choice([0.0, rng.uniform(0.0, 5e3)]),
            phi=math.radians(rng.uniform(15.0, 40.0)),
            K=rng.choice([0.005, rng.uniform(0.005, 0.04)]))
        wheel = Wheel(radius=rng.uniform(0.05, 0.5), width=rng.uniform(0.04, 0.3))
        lam = rng.choice([0.0, 0.0, 0.3])
        s = rng.choice([rng.uniform(0.0, 0.99), rng.uniform(-1.0, 0.0), -1.0, 0.0])
        load = rng.uniform(0.02, 0.6)
        m = WongReece(soil, wheel, rear_ratio=lam)
        fn = load * m.max_load(s)
        sol = m.solve(s, fn)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # quad's roundoff notes
            ref = m.reference(s, fn)
        sc = shear_scale(m, sol.normal_force, sol.entry_angle)
        ez = abs(sol.sinkage / ref["sinkage"] - 1.0)
        edp = abs(sol.drawbar_pull - ref["drawbar_pull"]) / max(abs(ref["drawbar_pull"]), sc)
        et = abs(sol.torque - ref["torque"]) / max(abs(ref["torque"]), sc * wheel.radius)
        rows.append((max(ez, edp, et), s, sol.sinkage / wheel.radius, soil.K, wheel.radius,
                     ez, edp, et))
    rows.sort(reverse=True)
    print(f"{cases} cases, seed {seed}; the worst:")
    print(f"{'error':>9s} {'slip':>7s} {'z/R':>6s} {'K [m]':>8s} {'R [m]':>6s} "
          f"{'sinkage':>9s} {'DP':>9s} {'T':>9s}")
    for r in rows[:6]:
        print(f"{r[0]:9.2e} {r[1]:7.3f} {r[2]:6.2f} {r[3]:8.4f} {r[4]:6.3f} "
              f"{r[5]:9.2e} {r[6]:9.2e} {r[7]:9.2e}")
    print(f"over 1e-4: {sum(1 for r in rows if r[0] > 1e-4)} of {cases}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=600)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    main(a.cases, a.seed)
