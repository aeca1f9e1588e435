"""``qprover analyze map-cell``: a stability map's grid point as a scenario file, which runs
to the map's own row, and its refusals."""

from __future__ import annotations

from pathlib import Path

import pytest

from analysis import map_cell
from analysis.stability_map import run_task
from planar_sim.runner import run_scenario
from planar_sim.scenario import load_scenario
from qprover.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "analysis" / "stability_map_small.toml"
TIMING = {"wall_time_s", "realtime_factor", "allocation_time_us_median",
          "allocation_time_us_p99", "compile_time_s"}


def test_the_printed_cell_runs_to_the_maps_row(tmp_path: Path) -> None:
    """The fastest, widest cell (3 m/s, R = 3 m) on the second soil with the second stack:
    the scenario file, run with its own stack, gives the map's row to the bit."""
    task = map_cell.cell_task(SPEC, 3.0, 3.0, soil="dry-sand-lll", stack="model-based/qp")
    assert (task.soil, task.stack, task.cruise_speed, task.radius) == (
        "dry-sand-lll", "model-based/qp", 3.0, 3.0)
    path = tmp_path / "cell.toml"
    path.write_text(map_cell.cell_scenario(SPEC, 3.0, 3.0, "dry-sand-lll", "model-based/qp"))
    sc = load_scenario(str(path))
    assert sc.controller.stack == "model-based/qp"
    assert "dry-sand-lll, model-based/qp, cruise speed 3 m/s, minimum radius 3 m" in (
        sc.description)
    assert sc.terrain.soil.preset == "dry-sand-lll"
    assert sc.duration_s == task.duration
    ref = sc.reference.model_dump()
    assert (ref["run_out"], ref["lead_in"]) == (task.run_out, task.lead_in)
    mine = run_scenario(sc, sc.controller.stack).metrics.to_dict()
    row = run_task(task)
    assert row["status"] == "ok"
    compared = [k for k in mine if k not in TIMING and k in row]
    assert len(compared) > 10
    assert {k: mine[k] for k in compared} == {k: row[k] for k in compared}


def test_defaults_are_the_first_soil_and_stack() -> None:
    task = map_cell.cell_task(SPEC, 0.5, 0.3)
    assert (task.soil, task.stack) == ("paper-dry-sand", "baseline")


@pytest.mark.parametrize(("kw", "message"), [
    ({"cruise_speed": 1.5, "radius": 0.3}, r"--speed = 1\.5: expected a value of .*grid"),
    ({"cruise_speed": 1.0, "radius": 2.0}, r"--radius = 2\.0: expected a value of .*grid"),
    ({"cruise_speed": 1.0, "radius": 1.0, "soil": "lete-sand"},
     r"--soil = 'lete-sand': expected one of .*soils \['paper-dry-sand', 'dry-sand-lll'\]"),
    ({"cruise_speed": 1.0, "radius": 1.0, "stack": "predictive/qp"},
     r"--stack = 'predictive/qp': expected one of .*stacks"),
])
def test_refusals_name_the_value_and_what_the_spec_has(kw: dict, message: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ParameterError, match=message):
        map_cell.cell_task(SPEC, **kw)


def test_cli_prints_the_toml_or_refuses_with_2(capsys) -> None:  # type: ignore[no-untyped-def]
    assert map_cell.cli([str(SPEC), "--speed", "2", "--radius", "0.54"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("name = ") and "[reference]" in out and "cruise_speed = 2.0" in out
    assert map_cell.cli([str(SPEC), "--speed", "2.5", "--radius", "0.54"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "error: --speed = 2.5" in captured.err
    assert map_cell.cli([str(ROOT / "no-such-spec.toml"), "--speed", "2",
                         "--radius", "1"]) == 2
    assert capsys.readouterr().out == ""


def test_is_a_subcommand() -> None:
    from analysis.cli import _ARGV_STUDIES

    assert _ARGV_STUDIES["map-cell"][:2] == ("map_cell", "cli")
