"""Fig. 10 reproduced: the slip step response of one wheel from rest (s* = 0.8, Kp = Ki = 100).

A thin wrapper over :func:`planar_sim.studies.fig10.main` (the function behind
``qprover analyze fig10``); it reproduces the Fig. 10 figure of ``docs/stability.md``::

    .venv/bin/python analysis/fig10.py --out docs/figures/fig10 [--soil NAME]
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")

from planar_sim.studies.fig10 import main as fig10_main
from qprover.terramechanics import preset_names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--soil", default="paper-dry-sand", choices=preset_names())
    ap.add_argument("--no-figures", action="store_true", help="write the data files only")
    args = ap.parse_args(argv)
    return fig10_main(args.out, soil=args.soil, figures=not args.no_figures)


if __name__ == "__main__":
    raise SystemExit(main())
