"""Slip-loop margin maps, Bode and Nyquist figures, margins.json and loop-shaped gains.

A thin wrapper over :func:`qprover.slip_loop.slip_loop_study` (the same function as
``qprover analyze slip-loop``); it reproduces the figures of ``docs/stability.md``::

    .venv/bin/python analysis/slip_loop_study.py --out out/slip_loop [--soil NAME]
"""

from __future__ import annotations

import argparse
import time

import matplotlib

matplotlib.use("Agg")

from qprover.slip_loop import slip_loop_study
from qprover.terramechanics import preset_names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--soil", default="paper-dry-sand", choices=preset_names())
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    ap.add_argument("--no-figures", action="store_true", help="write the JSON files only")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    study = slip_loop_study(args.out, soil=args.soil, rate_hz=args.rate,
                            figures=not args.no_figures)
    print(study.summary())
    print(f"wrote {len(study.files)} files to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
