"""The nudge study (analysis/predictive_spread.py): its arithmetic by hand, its checks,
and the finding docs/theory.md states (the model-based loop contracts a 1e-12 m nudge,
the predictive loop amplifies it through the bend)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from analysis import predictive_spread as ps
from planar_sim.regression import TOLERANCES
from qprover.errors import ParameterError

SHORT = ("duration_s=4.0",)  # the bend starts at about 2 s


def _metrics(**over: float) -> dict[str, float]:
    m = {k: 0.1 for k in TOLERANCES}
    m.update(over)
    return m


def test_tolerance_fraction_by_hand() -> None:
    # rms: |0.11 - 0.1| / (0.005 + 0.05 * 0.1) = 0.01 / 0.01 = 1
    # max: |0.085 - 0.1| / (0.01 + 0.05 * 0.1) = 0.015 / 0.015 = 1, either direction
    f = ps.tolerance_fraction(_metrics(), _metrics(rms_cross_track_m=0.11,
                                                   max_cross_track_m=0.085))
    assert set(f) == set(TOLERANCES)
    assert f["rms_cross_track_m"] == pytest.approx(1.0)
    assert f["max_cross_track_m"] == pytest.approx(1.0)
    assert f["final_position_error_m"] == 0.0


@pytest.mark.parametrize("bad", [None, float("nan"), float("inf")])
def test_tolerance_fraction_rejects_a_missing_or_non_finite_metric(bad: object) -> None:
    nudged: dict = _metrics()
    nudged["rms_cross_track_m"] = bad
    with pytest.raises(ParameterError, match="rms_cross_track_m"):
        ps.tolerance_fraction(_metrics(), nudged)
    del nudged["rms_cross_track_m"]
    with pytest.raises(ParameterError, match="rms_cross_track_m"):
        ps.tolerance_fraction(_metrics(), nudged)


def test_first_exceedance_by_hand() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0])
    d = np.array([1e-9, 1e-8, 1e-5, 1e-6])  # equal to a threshold is not above it
    assert ps.first_exceedance(t, d) == {"1e-09": 1.0, "1e-06": 2.0, "0.001": None}
    with pytest.raises(ParameterError, match="one length"):
        ps.first_exceedance(t, d[:3])


def test_the_documented_default_nudges() -> None:
    # the module docstring, the CLI's help and docs/results.md give these
    assert ps.DEFAULT_NUDGES == (1e-12, 1e-9)


@pytest.mark.parametrize("nudge", [0.0, 1.2e-3, -1.0, math.nan])
def test_a_nudge_out_of_range_is_refused(nudge: float) -> None:
    with pytest.raises(ParameterError, match="nudge"):
        ps.nudge_spread("straight", "model-based/qp", (nudge,))


def test_an_override_of_the_nudged_field_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"initial\.y"):
        ps.nudge_spread("straight", "model-based/qp", (1e-12,), ("initial.y=0.1",))


def test_the_model_based_loop_contracts_a_nudge() -> None:
    (row,) = ps.nudge_spread("paper-right-bend", "model-based/qp", (1e-12,), SHORT)
    assert row.worst_fraction < 1e-6
    assert row.parted_at_s == {"1e-09": None, "1e-06": None, "0.001": None}


def test_the_predictive_loop_amplifies_a_nudge_in_the_bend() -> None:
    # docs/theory.md, Known sensitivities: 1e-12 m at the start is 1e-6 m apart inside
    # the bend (3.26 s when measured), while the model-based loop stays within 1e-9 m.
    (row,) = ps.nudge_spread("paper-right-bend", "predictive/qp", (1e-12,), SHORT)
    assert row.parted_at_s["1e-06"] is not None
    assert 1.5 < row.parted_at_s["1e-06"] < 4.0


def test_the_command_line_writes_the_rows(tmp_path, capsys) -> None:
    code = ps.cli(["--scenario", "straight", "--stack", "model-based/qp", "--nudge", "1e-12",
                   "--set", "duration_s=1.0", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads((tmp_path / "spread.json").read_text())
    (row,) = data["rows"]
    assert (row["scenario"], row["stack"], row["nudge_m"]) == ("straight", "model-based/qp",
                                                              1e-12)
    assert set(row["tolerance_fraction"]) == set(TOLERANCES)
    assert data["part_thresholds_m"] == list(ps.PART_THRESHOLDS)
    assert "straight" in capsys.readouterr().out
    df = ps.SpreadStudy(tuple(ps.nudge_spread("straight", "model-based/qp", (1e-12,),
                                              ("duration_s=1.0",)))).to_pandas()
    assert len(df) == 1 and "frac_rms_cross_track_m" in df.columns


def test_the_command_line_names_a_bad_scenario(tmp_path, capsys) -> None:
    assert ps.cli(["--scenario", "no-such-scenario", "--out", str(tmp_path)]) == 2
    assert "no-such-scenario" in capsys.readouterr().err
    assert not (tmp_path / "spread.json").exists()
