"""The slip-loop study (data from qprover, files from analysis) and its plots."""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")

import pytest
from matplotlib.figure import Figure

from analysis.slip_loop_study import write_slip_loop_study
from qprover.errors import ParameterError
from qprover.slip_loop import (
    PIGains,
    SampleHold,
    loop_response,
    margin_map,
    slip_loop_study,
)
from qprover.slip_loop.plots import bode_plot, margin_map_plot, nyquist_plot
from qprover.terramechanics import Soil
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()


def _strict(text: str):
    def no_constant(name: str):
        raise AssertionError(f"non-JSON constant {name} in output")

    return json.loads(text, parse_constant=no_constant)


@pytest.mark.slow
def test_study_writes_figures(tmp_path) -> None:
    _, files = write_slip_loop_study(tmp_path, v0=(0.5, 2.0), s0=(-0.5, 0.5))
    names = {p.name for p in files}
    assert len(names) == 4 + 2 * 4 + 2 * 2  # JSON, maps, Bode and Nyquist per gain set
    assert "margin_map_table-i_c2d-forward-1000-hz.png" in names
    assert {"bode_table-i.png", "nyquist_fig10.png"} <= names
    for p in files:
        assert p.exists() and p.stat().st_size > 0
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_study_writes_margins_and_loopshaped(tmp_path) -> None:
    v0, s0 = (0.5, 2.0), (-0.5, 0.5)
    study, files = write_slip_loop_study(tmp_path, v0=v0, s0=s0, figures=False)
    assert {p.name for p in files} == {"margins.json", "loopshaped.json", "critical_speeds.json",
                                      "point_margins.json"}
    m = _strict((tmp_path / "margins.json").read_text())
    rows = m["rows"]
    # 2 gain sets x 4 samplings x 4 points + 2 loop-shaped designs x 4 points
    assert len(rows) == 2 * 4 * 4 + 2 * 4
    keys = {"v0", "s0", "kp", "ki", "gm", "pm_deg", "wc", "ms", "bandwidth", "stable",
            "gain_set", "sampling"}
    assert all(keys <= set(r) for r in rows)
    sets = {(r["gain_set"], r["sampling"]) for r in rows}
    assert ("table-i", "c2d-forward 1000 Hz") in sets and ("fig10", "continuous") in sets
    # Table I at 0.5 m/s, s0 = -0.5, 1 kHz forward: unstable, so Ms is null
    bad = [r for r in rows if r["gain_set"] == "table-i" and r["sampling"] ==
           "c2d-forward 1000 Hz" and r["v0"] == 0.5 and r["s0"] == -0.5]
    assert len(bad) == 1 and bad[0]["stable"] is False and bad[0]["ms"] is None
    ls = _strict((tmp_path / "loopshaped.json").read_text())
    assert set(ls) >= {"scheduled-forward", "single-forward", "scheduled-implicit"}
    assert ls["scheduled-forward"]["schedule"]["speeds"] == list(v0)
    assert "summary" not in ls
    assert "stable" in study.summary()


def test_study_rejects_unknown_soil(tmp_path) -> None:
    with pytest.raises(ParameterError, match="preset"):
        slip_loop_study(soil="moon-dust")
    with pytest.raises(ParameterError, match="preset"):
        write_slip_loop_study(tmp_path, soil="moon-dust", figures=False)
    assert not any(tmp_path.iterdir())


def test_library_study_writes_no_files(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    steps: list[tuple[str, int, int]] = []
    study = slip_loop_study(v0=(0.5,), s0=(0.2,), progress=lambda *a: steps.append(a))
    assert not any(tmp_path.iterdir())
    assert steps[-1][1] == steps[-1][2] == 2 * 4 + 3
    assert study.margins_record()["rows"] and "scheduled-forward" in study.loopshaped_record()
    assert len(study.figure_names()) == 2 * 4 + 2 * 2


def test_plots_return_figures() -> None:
    g = PIGains.table_i()
    rs = [loop_response(VEH, SAND, 1.5, 0.2, g, SampleHold(1e-3)),
          loop_response(VEH, SAND, 1.5, 0.2, g)]
    assert rs[0].dt == 1e-3 and rs[1].dt == 0.0
    assert rs[0].omega[-1] == pytest.approx(3141.592653589793)
    fig = bode_plot(rs, title="t")
    assert isinstance(fig, Figure) and len(fig.axes) == 3
    fig = nyquist_plot(rs[0])
    assert isinstance(fig, Figure) and len(fig.axes) == 1
    mm = margin_map(VEH, SAND, [0.5, 2.0], [-0.3, 0.4], g, SampleHold(1e-3))
    fig = margin_map_plot(mm, fields=("pm_deg", "ms"))
    assert isinstance(fig, Figure)
    with pytest.raises(ParameterError, match="fields"):
        margin_map_plot(mm, fields=("nope",))
    with pytest.raises(ParameterError, match="LoopResponse"):
        bode_plot([])
    with pytest.raises(ParameterError, match="extent"):
        nyquist_plot(rs, extent=-1.0)
