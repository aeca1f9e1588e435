"""The stall-guard study (analysis/stall_guard.py): its arithmetic on a log written by
hand, its checks, and the finding of docs/results.md (*The stall guard's chatter*)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from analysis import stall_guard as sg
from qprover.errors import ParameterError, QproverError


def _log() -> dict[str, np.ndarray]:
    """Ten periods, a solve every two: guarded at rows 1, 2 and 4; the plan acts at
    rows 0, 3 and 5-9; wheel 1 at its lower bound at row 6, wheel 3 at its upper at 8."""
    n = 10
    log: dict[str, np.ndarray] = {
        "t": np.arange(n) * 1e-3,
        "ctrl_mpc_guarded": np.array([0, 1, 1, 0, 1, 0, 0, 0, 0, 0], float),
        "ctrl_mpc_active": np.ones(n),
        "ctrl_F_X": np.arange(n, dtype=float) ** 2,
        "ctrl_M_psi": -np.arange(n, dtype=float),
    }
    for i in (1, 2, 3, 4):
        log[f"torque_{i}"] = np.zeros(n)
        log[f"ctrl_DP_{i}"] = np.zeros(n)
        log[f"ctrl_lower_{i}"] = np.full(n, -20.0)
        log[f"ctrl_upper_{i}"] = np.full(n, 10.0)
        log[f"force_x_{i}"] = np.zeros(n)
    log["torque_2"][5] = 2.0  # one step up and one down: two changes of 2 N m
    log["ctrl_DP_1"][6], log["force_x_1"][6] = -19.5, -15.6  # within 5 % of -20
    log["ctrl_DP_3"][8], log["force_x_3"][8] = 9.8, 4.9  # within 5 % of 10
    log["ctrl_DP_4"][2] = -20.0  # at its bound, but under the guard: not counted
    return log


def test_guard_metrics_by_hand() -> None:
    g = sg.guard_metrics(_log(), every=2)
    assert g["guarded_periods"] == 3
    assert g["engagements"] == 2  # rows 1 and 4
    assert g["first_engaged_s"] == pytest.approx(1e-3)
    # torque: 9 differences x 4 wheels, two of them 2 N m
    assert g["torque_change_rms_Nm"] == pytest.approx(math.sqrt(8.0 / 36.0))
    # solves at 0, 2, 4, 6, 8; the plan acts at 0, 6 and 8: one pair, (6, 8)
    assert g["plan_F_X_change_rms_N"] == pytest.approx(64.0 - 36.0)
    assert g["plan_M_psi_change_rms_Nm"] == pytest.approx(2.0)
    # 7 periods with the plan acting, 2 of them with a pull at a bound
    assert g["near_bound_share"] == pytest.approx(2.0 / 7.0)
    assert g["delivered_share_at_lower"] == pytest.approx(0.8)
    assert g["delivered_share_at_upper"] == pytest.approx(0.5)


def test_guard_metrics_of_a_loop_the_guard_never_enters() -> None:
    log = _log()
    log["ctrl_mpc_guarded"][:] = 0.0
    for i in (1, 2, 3, 4):
        log[f"ctrl_DP_{i}"][:] = 0.0
    g = sg.guard_metrics(log, every=2)
    assert g["guarded_periods"] == 0 and g["engagements"] == 0
    assert g["first_engaged_s"] is None
    assert g["near_bound_share"] == 0.0
    assert g["delivered_share_at_lower"] is None and g["delivered_share_at_upper"] is None
    # all five solves act: four pairs of F = k^2 at k = 0, 2, 4, 6, 8
    steps = np.diff(np.arange(0, 10, 2) ** 2.0)
    assert g["plan_F_X_change_rms_N"] == pytest.approx(math.sqrt(np.mean(steps ** 2)))


@pytest.mark.parametrize("every", [0, -1, 1.5, True])
def test_guard_metrics_refuses_a_bad_solve_period(every: object) -> None:
    with pytest.raises(ParameterError, match="every"):
        sg.guard_metrics(_log(), every=every)  # type: ignore[arg-type]


def test_guard_metrics_names_a_missing_column() -> None:
    log = _log()
    del log["ctrl_mpc_guarded"]
    with pytest.raises(ParameterError, match="ctrl_mpc_guarded"):
        sg.guard_metrics(log, every=2)


def test_guard_row_refuses_what_it_cannot_measure() -> None:
    with pytest.raises(ParameterError, match="predictive stack"):
        sg.guard_row("paper-right-bend", "model-based/qp", overrides=["duration_s=0.1"])
    with pytest.raises(ParameterError, match="--release"):
        sg.guard_row("paper-right-bend", "predictive/qp",
                     overrides=["controller.options.stall_guard_release=0.5"])
    with pytest.raises(ParameterError, match="release"):
        sg.guard_row("paper-right-bend", "predictive/qp", release=math.nan)
    with pytest.raises(QproverError, match="stall_guard_release"):  # a ScenarioError
        sg.guard_row("paper-right-bend", "predictive/qp", release=0.1,
                     overrides=["duration_s=0.1"])  # below stall_guard: the stack refuses


def test_the_study_finds_the_chatter_on_the_wong_reece_bend(tmp_path: Path) -> None:
    """Without hysteresis the guard engages many times on the Wong-Reece bend; with a
    release at 0.45 m/s far fewer, and the torques change less from period to period."""
    code = sg.cli(["--scenario", "paper-right-bend-wong-reece", "--stack", "predictive/qp",
                   "--release", "none", "--release", "0.45", "--set", "duration_s=4.5",
                   "--out", str(tmp_path)])
    assert code == 0
    rows = json.loads((tmp_path / "guard.json").read_text())["rows"]
    assert [r["release_mps"] for r in rows] == [None, 0.45]
    free, held = rows[0]["guard"], rows[1]["guard"]
    assert free["engagements"] > 5 * max(held["engagements"], 1)
    assert held["torque_change_rms_Nm"] < 0.8 * free["torque_change_rms_Nm"]
    assert 2.0 < free["first_engaged_s"] < 4.5
    assert rows[0]["metrics"]["stable"] and rows[1]["metrics"]["stable"]


def test_the_cli_reports_a_bad_release(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = sg.cli(["--stack", "predictive/qp", "--release", "0.1", "--set", "duration_s=0.1",
                   "--out", str(tmp_path)])
    assert code == 2
    assert "stall_guard_release" in capsys.readouterr().err
    assert not (tmp_path / "guard.json").exists()


def test_the_documented_defaults() -> None:
    # the module docstring and docs/results.md give these
    assert sg.DEFAULT_RELEASES == (None, 0.45, 0.6)
    assert sg.NEAR_BOUND == 0.05
