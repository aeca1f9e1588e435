"""Per-call cost of the Wong-Reece plant kernel against the paper's patch-based traction.

Run: ``.venv/bin/python benchmarks/bench_wong_reece.py``. Times, in one run, on the
paper's sand and wheel at the Eq. 21 load (44.145 N):

* ``wr_wheel_forces`` (compiled, warm-started from the previous step's sinkage, the
  slip drifting as in a 1 kHz simulation; tolerance 1e-8 as the plant would use);
* the same from a cold start (no previous sinkage);
* ``ContactPatch.traction`` (the paper's model, load-dependent constants cached);

and prints the ratio. The plant target (issue 13: >= 30x real time at 1 kHz with 4
wheels) leaves roughly 8 us per wheel evaluation.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import per_call_us

from qprover.physics import wong_reece as k
from qprover.terramechanics import ContactModel, Soil, Wheel, WongReece

FN = 44.145  # [N]


def main(n: int = 20000) -> None:
    soil, wheel = Soil.paper_dry_sand(), Wheel.paper()
    wr = WongReece(soil, wheel)
    p = wr.params.copy()
    p[k.WR_TOL] = 1e-8
    # a slip trajectory as a 1 kHz plant sees it: slow drift plus small noise
    rng = np.random.default_rng(0)
    slips = np.clip(0.15 + 0.1 * np.sin(np.arange(n) * 2e-3) + 1e-4 * rng.standard_normal(n),
                    -1.0, 1.0)
    zs = np.empty(n)
    z = -1.0
    for i, s in enumerate(slips):  # the warm starts a plant would carry
        zs[i] = z
        z = k.wr_wheel_forces(float(s), FN, z, p)[0]
    zs[0] = z
    warm = [(float(s), FN, float(zz), p) for s, zz in zip(slips, zs, strict=True)]
    cold = [(float(s), FN, -1.0, p) for s in slips[:5000]]
    patch = ContactModel(soil, wheel).patch(FN)
    bj = [(float(s),) for s in slips]
    k.wr_wheel_forces(0.1, FN, -1.0, p)  # compile / load the cache
    rows = [
        ("wr_wheel_forces, warm start   [kernel]", k.wr_wheel_forces, warm),
        ("wr_wheel_forces, cold start   [kernel]", k.wr_wheel_forces, cold),
        ("ContactPatch.traction(s)      [kernel]", patch.traction, bj),
    ]
    res = {}
    print(f"{'call':40s} {'median [us]':>12s} {'p99 [us]':>10s}")
    for name, f, args in rows:
        med, p99 = per_call_us(f, args)
        res[name] = med
        print(f"{name:40s} {med:12.2f} {p99:10.2f}")
    w, b = res[rows[0][0]], res[rows[2][0]]
    print(f"ratio warm Wong-Reece / Bekker-Janosi patch: {w / max(b, 1e-3):.1f}x")
    budget = 1e6 / (30 * 1000 * 4)
    verdict = "within" if w <= budget else "over"
    print(f"budget for >= 30x real time at 1 kHz, 4 wheels: {budget:.1f} us per wheel "
          f"(all the plant's work): the warm kernel is {verdict} it ({w:.2f} us)")


if __name__ == "__main__":
    main()
