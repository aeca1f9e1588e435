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
        "ctrl_M_psi": -np.arange(n, dtype=float) ** 3 / 10.0,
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
    # solves at 0, 2, 4, 6, 8; the plan acts at 0, 6 and 8: one pair, (6, 8)
    assert g["plan_F_X_change_rms_N"] == pytest.approx(64.0 - 36.0)
    assert g["plan_M_psi_change_rms_Nm"] == pytest.approx((512.0 - 216.0) / 10.0)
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


def test_guard_metrics_with_a_solve_every_period_and_a_plan_that_lapses() -> None:
    """every = 1 is a valid solve period; a period without a plan (the fallback) is not
    the plan's, even when unguarded."""
    log = _log()
    log["ctrl_mpc_guarded"][:] = 0.0
    log["ctrl_mpc_active"][3] = 0.0  # the MPC fell back at row 3
    g = sg.guard_metrics(log, every=1)
    # pairs (k, k+1) with the plan acting at both: all but (2, 3) and (3, 4)
    pairs = [k for k in range(9) if k not in (2, 3)]
    F = log["ctrl_F_X"]
    assert g["plan_F_X_change_rms_N"] == pytest.approx(
        math.sqrt(np.mean([(F[k + 1] - F[k]) ** 2 for k in pairs])))
    # rows 2 (wheel 4), 6 (wheel 1) and 8 (wheel 3) at a bound, out of 9 plan rows
    assert g["near_bound_share"] == pytest.approx(3.0 / 9.0)


def test_the_delivered_share_leaves_out_small_pulls() -> None:
    """Pulls of 1 N or less are left out of the delivered share (a ratio of two small
    numbers); a pull just above counts."""
    at = np.array([[True], [True]])
    fx, dp = np.array([[0.5], [1.0]]), np.array([[0.9], [1.2]])
    assert sg._delivered(fx, dp, at) == pytest.approx(1.0 / 1.2)
    assert sg._delivered(fx[:1], dp[:1], at[:1]) is None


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
    with pytest.raises(ParameterError, match="no stall guard"):
        sg.guard_row("paper-right-bend", "model-based/qp", release=0.45,
                     overrides=["duration_s=0.1"])
    with pytest.raises(ParameterError, match="model-based, adaptive or predictive"):
        sg.guard_row("paper-right-bend", "baseline", overrides=["duration_s=0.1"])
    with pytest.raises(ParameterError, match="--release"):
        sg.guard_row("paper-right-bend", "predictive/qp",
                     overrides=["controller.options.stall_guard_release=0.5"])
    with pytest.raises(ParameterError, match="release"):
        sg.guard_row("paper-right-bend", "predictive/qp", release=math.nan)
    with pytest.raises(QproverError, match="stall_guard_release"):  # a ScenarioError
        sg.guard_row("paper-right-bend", "predictive/qp", release=0.1,
                     overrides=["duration_s=0.1"])  # below stall_guard: the stack refuses


def test_the_study_finds_the_chatter_on_the_wong_reece_bend(tmp_path: Path) -> None:
    """Without hysteresis (a release at the guard's 0.4 m/s) the guard engages many times
    on the Wong-Reece bend; with the default release (0.45 m/s) far fewer, and the
    torques change less from period to period."""
    code = sg.cli(["--scenario", "paper-right-bend-wong-reece", "--stack", "predictive/qp",
                   "--release", "0.4", "--release", "none", "--set", "duration_s=4.5",
                   "--out", str(tmp_path)])
    assert code == 0
    rows = json.loads((tmp_path / "guard.json").read_text())["rows"]
    assert [r["release_mps"] for r in rows] == [0.4, None]
    assert [r["guard"]["release_in_effect_mps"] for r in rows] == [0.4, pytest.approx(0.45)]
    assert rows[0]["guard"]["stall_guard_mps"] == 0.4
    table = sg.format_table([sg.GuardRow(**r) for r in rows])
    assert " 0.40 " in table and " 0.45* " in table
    free, held = rows[0]["guard"], rows[1]["guard"]
    assert free["engagements"] > 5 * max(held["engagements"], 1)
    assert rows[1]["metrics"]["torque_change_rms_Nm"] < \
        0.8 * rows[0]["metrics"]["torque_change_rms_Nm"]
    assert 2.0 < free["first_engaged_s"] < 4.5
    # one solve per 20 periods (1 kHz, 50 Hz): the plan moves by some newtons per solve
    assert 1.0 < free["plan_F_X_change_rms_N"] < 100.0
    assert rows[0]["metrics"]["stable"] and rows[1]["metrics"]["stable"]


def test_the_cli_reports_a_bad_release(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = sg.cli(["--stack", "predictive/qp", "--release", "0.1", "--set", "duration_s=0.1",
                   "--out", str(tmp_path)])
    assert code == 2
    assert "stall_guard_release" in capsys.readouterr().err
    assert not (tmp_path / "guard.json").exists()


def test_the_documented_defaults() -> None:
    # the module docstring and docs/results.md give these
    assert sg.DEFAULT_RELEASES == (0.4, None, 0.6)
    assert sg.NEAR_BOUND == 0.05


def test_the_stall_recovery_switches_its_allocator_nearly_every_other_period() -> None:
    """docs/results.md, *Beyond the paper: stall recovery*: at 0.5 m/s in the 0.3 m bend
    the recovery rides low_speed, switched in again every few periods, and the torques
    jump; with no recovery they barely move (the rover stalls)."""
    sets = ["reference.cruise_speed=0.5", "reference.radius=0.3", "duration_s=8.0"]
    on = sg.guard_row("paper-right-bend", "model-based/qp", overrides=[
        *sets, "controller.options.low_speed=0.3",
        "controller.options.low_speed_allocator_options={weights=[3.0, 4.3478]}"])
    off = sg.guard_row("paper-right-bend", "model-based/qp", overrides=sets)
    assert on.guard is None and on.low_speed["low_speed_mps"] == 0.3
    assert on.low_speed["low_speed_switches"] > 0.3 * on.low_speed["low_speed_periods"] > 100
    assert off.low_speed == {"low_speed_mps": None, "blend_mps": None, "low_speed_periods": 0,
                             "low_speed_full_periods": 0, "low_speed_switches": 0,
                             "low_speed_mean_weight": None}
    assert on.metrics["torque_change_rms_Nm"] > 100 * off.metrics["torque_change_rms_Nm"]
