"""Per-call cost of the wheel-soil hot path (traction, slip_ratio, slip_for_traction).

Run: ``.venv/bin/python benchmarks/bench_terramechanics.py``. Prints median and p99 in
microseconds for the float kernels (what the simulator and controller call, four times a
step) and for the validated, vectorised public API on scalars.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import per_call_us

from qprover.terramechanics import ContactModel, Soil, Wheel, slip_ratio, slip_scalar
from qprover.vehicle import VehicleParams


def main(n: int = 20000) -> None:
    rng = np.random.default_rng(0)
    fn = VehicleParams.paper().normal_load
    cm = ContactModel(Soil.paper_dry_sand(), Wheel.paper())
    p = cm.patch(fn)
    slips = [(float(s),) for s in rng.uniform(-1, 1, n)]
    forces = [(float(f),) for f in rng.uniform(-p.F_tmax, p.F_tmax, n)]
    speeds = [(float(v), float(w)) for v, w in rng.uniform(-3, 3, (n, 2))]
    rows = [
        ("ContactPatch.traction(s)          [kernel]", p.traction, slips),
        ("ContactPatch.slip_for_traction(F) [kernel]", p.slip_for_traction, forces),
        ("slip_scalar(v, Rw)                [kernel]", slip_scalar, speeds),
        ("slip_ratio(v, Rw)                 [public]", slip_ratio, speeds),
        ("ContactModel.traction(s, Fn)      [public]", lambda s: cm.traction(s, fn), slips[:5000]),
        ("ContactModel.slip_for_traction    [public]",
         lambda f: cm.slip_for_traction(f, fn), forces[:5000]),
    ]
    print(f"{'call':44s} {'median [us]':>12s} {'p99 [us]':>10s}")
    for name, f, args in rows:
        med, p99 = per_call_us(f, args)
        print(f"{name:44s} {med:12.2f} {p99:10.2f}")


if __name__ == "__main__":
    main()
