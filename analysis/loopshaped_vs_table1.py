"""Closed-loop comparison of the loop-shaped slip PI against Table I's gains.

Runs the paper's bend with each model-based stack twice: the slip PI at Table I's gains
(Kp = 300, Ki = 1000) and at the loop-shaped, speed-scheduled gains of
``qprover.slip_loop.loopshape`` (targets: crossover >= 5 rad/s, PM >= 45 deg, Ms <= 2).
Prints the main job's metrics side by side and writes ``comparison.json``::

    .venv/bin/python -m analysis.loopshaped_vs_table1 --out results/loopshaped
"""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console

from planar_sim.jobs import metrics_table
from planar_sim.runner import run_scenario, write_text_atomic
from planar_sim.scenario import load_scenario

STACKS = ("model-based/pinv", "model-based/qp")


def main(out: Path) -> None:
    rows: dict[str, dict] = {}
    for label, overrides in (("Table I", []),
                             ("loop-shaped", ["controller.slip_gains='loopshaped'"])):
        sc = load_scenario("paper-right-bend", overrides)
        for stack in STACKS:
            rows[f"{stack} ({label})"] = run_scenario(sc, stack).metrics.to_dict()
    Console().print(metrics_table("paper-right-bend: slip PI gains", rows))
    write_text_atomic(out / "comparison.json", json.dumps(rows, indent=2))


def cli(argv: list[str] | None = None) -> int:
    """The study's command line (``--out``)."""
    from .study_cli import study_parser

    ap = study_parser(__doc__, whole=True)
    ap.add_argument("--out", type=Path, default=Path("results/loopshaped"))
    main(ap.parse_args(argv).out)
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
