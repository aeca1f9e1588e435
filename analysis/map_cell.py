r"""One grid point of a stability map as a scenario file, to run, nudge or study alone.

A stability map (:mod:`analysis.stability_map`) resolves each (soil, stack, cruise speed,
radius) point of its SPEC into a scenario with the duration rule's lead-in, run-out and
duration. This command prints that scenario as TOML (the format of ``qprover scenario
show``), so that a cell seen on a heat map can be run again, with its log and figures,
or handed to a per-case study::

    qprover analyze map-cell analysis/stability_map_small.toml --speed 3 --radius 0.3 \
        --stack model-based/qp > cell.toml
    qprover run cell.toml --out results/cell
    qprover analyze plan-hold --scenario cell.toml --nudge 1e-12 --nudge=-1e-12

``--soil`` picks one of the SPEC's soils (default: the first) and ``--stack`` one of its
stacks (default: the first), which becomes the scenario's ``controller.stack``. The
description says which point of which SPEC it is (the base's own description speaks of
the base's speed and radius). The printed scenario, run with that stack, is the map's
run of that point, to the bit (``tests/test_map_cell.py``).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from planar_sim.scenario import parse_scenario, scenario_to_toml
from qprover.errors import ParameterError, QproverError

from .stability_map import MapTask, build_tasks, load_spec

__all__ = ["cell_scenario", "cell_task", "cli"]


def _pick(value: str | None, choices: list[str], name: str, source: str) -> str:
    if value is None:
        return choices[0]
    if value not in choices:
        raise ParameterError(f"--{name} = {value!r}: expected one of {source}'s {name}s "
                             f"{choices}")
    return value


def cell_task(spec_path: str | Path, cruise_speed: float, radius: float,
              soil: str | None = None, stack: str | None = None) -> MapTask:
    """The map's task at one grid point of the SPEC.

    Parameters
    ----------
    spec_path : path
        A stability-map SPEC TOML.
    cruise_speed, radius : float
        The grid point [m/s], [m]: values of the SPEC's grid (compared to 1e-9 relative).
    soil, stack : str, optional
        One of the SPEC's soils and stacks (default: the first of each).

    Raises
    ------
    ScenarioError
        For a bad SPEC.
    ParameterError
        When the soil, the stack or the point is not in the SPEC (naming what it has).
    """
    spec, base, source = load_spec(spec_path)
    soil = _pick(soil, list(spec.soils), "soil", source)
    stack = _pick(stack, list(spec.stacks), "stack", source)
    speeds, radii = spec.grid.axis("cruise_speed"), spec.grid.axis("radius")
    for name, value, axis in (("speed", cruise_speed, speeds), ("radius", radius, radii)):
        if not any(math.isclose(value, a, rel_tol=1e-9) for a in axis):
            raise ParameterError(f"--{name} = {value!r}: expected a value of {source}'s "
                                 f"grid {list(axis)}")
    for task in build_tasks(spec, base, source):
        if (task.soil == soil and task.stack == stack
                and math.isclose(task.cruise_speed, cruise_speed, rel_tol=1e-9)
                and math.isclose(task.radius, radius, rel_tol=1e-9)):
            return task
    raise AssertionError("a grid point of the SPEC has no task")  # pragma: no cover


def cell_scenario(spec_path: str | Path, cruise_speed: float, radius: float,
                  soil: str | None = None, stack: str | None = None) -> str:
    """The scenario TOML of one grid point (:func:`cell_task`), its stack as
    ``controller.stack``.

    Raises
    ------
    ScenarioError, ParameterError
        As :func:`cell_task`.
    """
    task = cell_task(spec_path, cruise_speed, radius, soil, stack)
    data = dict(task.scenario)
    data["description"] = (f"grid point of the stability map {str(spec_path)!r}: "
                           f"{task.soil}, {task.stack}, cruise speed {task.cruise_speed:g} "
                           f"m/s, minimum radius {task.radius:g} m")
    return scenario_to_toml(parse_scenario(data, data["name"]))


def cli(argv: list[str] | None = None) -> int:
    """``qprover analyze map-cell SPEC --speed V --radius R [--soil S] [--stack S]``: print
    the scenario; the exit code 0, or 2 (nothing printed on stdout) for a refused input."""
    from .study_cli import study_parser

    ap = study_parser(__doc__, whole=True)
    ap.add_argument("spec", type=Path, help="a stability-map SPEC TOML")
    ap.add_argument("--speed", type=float, required=True, help="the cruise speed [m/s]")
    ap.add_argument("--radius", type=float, required=True, help="the minimum radius [m]")
    ap.add_argument("--soil", help="one of the SPEC's soils (default: the first)")
    ap.add_argument("--stack", help="one of the SPEC's stacks (default: the first)")
    args = ap.parse_args(argv)
    try:
        text = cell_scenario(args.spec, args.speed, args.radius, args.soil, args.stack)
    except QproverError as exc:  # a bad SPEC, or a point, soil or stack not in it
        print(f"error: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
