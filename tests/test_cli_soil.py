"""``qprover soil``: the printed quantities, the figures, the errors."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from analysis.cli import app

runner = CliRunner()


def test_soil_prints_paper_quantities() -> None:
    res = runner.invoke(app, ["soil"])
    assert res.exit_code == 0, res.output
    for text in ("44.15", "8.437", "40.2", "6.951", "29.83", "21.55", "14.6"):
        assert text in res.output


def test_soil_writes_figures(tmp_path: Path) -> None:
    res = runner.invoke(app, ["soil", "--preset", "lete-sand", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["drawbar_pull.png", "fig3_slip_map.png", "fig4_traction.png",
                     "force_to_slip.png"]
    for p in tmp_path.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_soil_list_and_unknown_preset(tmp_path: Path) -> None:
    res = runner.invoke(app, ["soil", "--list"])
    assert res.exit_code == 0 and "lete-sand" in res.output
    res = runner.invoke(app, ["soil", "--preset", "moon-dust", "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "moon-dust" in res.output
    assert not any(tmp_path.iterdir())  # nothing written on error
