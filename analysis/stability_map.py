"""Stability map of the closed loop on dask.distributed: heat maps and a Parquet table.

A thin wrapper over :func:`planar_sim.studies.stability_map.main` (the function behind
``qprover analyze stability-map``); it reproduces the maps of ``docs/stability.md``::

    .venv/bin/python analysis/stability_map.py analysis/stability_map_small.toml --out out/map
    .venv/bin/python analysis/stability_map.py planar_sim/studies/specs/bend-map.toml \\
        --out docs/figures/stability_map
    .venv/bin/python analysis/stability_map.py SPEC.toml --out DIR --scheduler tcp://HOST:PORT

Re-running with the same SPEC and DIR completes an interrupted map.
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")

from planar_sim.studies.stability_map import cli_main

if __name__ == "__main__":
    raise SystemExit(cli_main(sys.argv[1:]))
