"""The stall recovery's rule (qprover.control.stall_recovery), the model-based stack's mix
of its two allocations, and the stall-recovery study (analysis/stall_recovery.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from analysis import stall_recovery as sr
from qprover import allocation, control
from qprover.control.stall_recovery import StallRecovery
from qprover.errors import ParameterError, QproverError
from qprover.measurement import Measurement
from qprover.terramechanics import Soil
from qprover.trajectory import RightBend
from qprover.vehicle import VehicleParams

# -- the rule ------------------------------------------------------------------------


def test_the_weight_by_hand() -> None:
    """low_speed 0.3, band 0.1: full below 0.2, linear to 0 at 0.3; nothing while the
    reference is no faster than low_speed; the sign of vx does not matter."""
    r = StallRecovery(0.3, 0.1)
    assert r.weight(0.0, 1.0) == 1.0
    assert r.weight(0.2, 1.0) == pytest.approx(1.0)
    assert r.weight(0.25, 1.0) == pytest.approx(0.5)
    assert r.weight(-0.25, 1.0) == pytest.approx(0.5)
    assert r.weight(0.28, 1.0) == pytest.approx(0.2)
    assert r.weight(0.3, 1.0) == 0.0  # at low_speed: not below it
    assert r.weight(0.1, 0.3) == 0.0  # the reference does not move faster than that
    assert r.weight(0.1, 0.31) == 1.0


def test_the_widest_band_reaches_full_weight_only_at_rest() -> None:
    """blend = low_speed is allowed (at most low_speed): full weight only at vx = 0."""
    r = StallRecovery(0.3, 0.3)
    assert r.weight(0.0, 1.0) == 1.0
    assert r.weight(0.15, 1.0) == pytest.approx(0.5)


def test_no_band_is_the_switch() -> None:
    """blend 0: the rule of the earlier releases, |vx| < low_speed < v_ref."""
    r = StallRecovery(0.3)
    assert [r.weight(v, 1.0) for v in (0.0, 0.29999, 0.3, 0.5, -0.1)] == [1, 1, 0, 0, 1]
    assert r.weight(0.1, 0.3) == 0.0


@pytest.mark.parametrize(("low_speed", "blend", "match"), [
    (0.0, 0.0, "low_speed"), (-0.1, 0.0, "low_speed"), (math.nan, 0.0, "low_speed"),
    (0.3, -0.01, "blend"), (0.3, math.inf, "blend"), (0.3, 0.31, "at most low_speed"),
])
def test_bad_rules_are_refused(low_speed: float, blend: float, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        StallRecovery(low_speed, blend)


speeds = st.floats(-3.0, 3.0, allow_nan=False)


@given(low=st.floats(0.01, 1.0), share=st.floats(0.0, 1.0), v1=speeds, v2=speeds,
       v_ref=st.floats(0.0, 3.0))
def test_the_weight_is_a_share_that_falls_with_the_speed(low: float, share: float,
                                                          v1: float, v2: float,
                                                          v_ref: float) -> None:
    r = StallRecovery(low, share * low)
    w1, w2 = r.weight(v1, v_ref), r.weight(v2, v_ref)
    assert 0.0 <= w1 <= 1.0
    assert r.weight(-v1, v_ref) == w1
    if abs(v1) <= abs(v2):
        assert w1 >= w2
    if v_ref <= low or abs(v1) >= low:
        assert w1 == 0.0


def test_weights_is_weight_row_by_row() -> None:
    r = StallRecovery(0.3, 0.2)
    vx = np.linspace(-0.5, 0.5, 41)
    v_ref = np.where(np.arange(41) % 3 == 0, 0.2, 1.0)
    assert r.weights(vx, v_ref).tolist() == [r.weight(a, b) for a, b in zip(vx, v_ref, strict=True)]


# -- the stack's mix -----------------------------------------------------------------


def _stack(blend: float) -> control.ModelBasedStack:
    v = VehicleParams.paper()
    return control.get("model-based/qp", v, Soil.paper_dry_sand(), RightBend.paper(),
                       low_speed_allocator_options={"weights": (3.0, 1.0 / v.b)},
                       low_speed=0.3, low_speed_blend=blend)


@pytest.mark.parametrize("vx", [0.05, 0.22, 0.26, 0.29, 0.4])
def test_the_stack_mixes_the_two_allocations(vx: float) -> None:
    """DP* = (1 - w) DP*_main + w DP*_slow, each allocated afresh from the stack's request
    and bounds (a hand reference built from the public allocators)."""
    v = VehicleParams.paper()
    c = _stack(0.1)
    m = Measurement(t=2.0, x=0.0, y=0.05, psi=0.1, vx=vx, vy=0.0, yaw_rate=0.0,
                    wheel_speeds=np.full(4, vx / v.radius))
    c.step(2.0, m)
    d = c.diagnostics
    assert d["v_ref"] > 0.3
    w = c.stall_recovery.weight(vx, d["v_ref"])
    args = ((d["F_X"], d["M_psi"]), np.asarray(d["F_l"]), np.asarray(d["lower"]),
            np.asarray(d["upper"]))
    main = allocation.get("qp", v).allocate(*args)[0]
    slow = allocation.get("qp", v, weights=(3.0, 1.0 / v.b)).allocate(*args)[0]
    np.testing.assert_allclose(d["DP"], (1.0 - w) * main + w * slow, atol=1e-6)
    lo, hi = args[2], args[3]
    assert np.all(np.asarray(d["DP"]) >= lo - 1e-9) and np.all(np.asarray(d["DP"]) <= hi + 1e-9)
    if 0.0 < w < 1.0:  # a true mix: neither allocation alone
        assert not np.allclose(main, slow, atol=1e-3)
    # each allocator is asked only when its weight is not 0
    assert (c.allocator.calls, c.low_speed_allocator.calls) == (int(w < 1.0), int(w > 0.0))


def test_the_stack_refuses_a_band_wider_than_low_speed() -> None:
    with pytest.raises(ParameterError, match="blend"):
        _stack(0.31)
    with pytest.raises(ParameterError, match="low_speed_blend"):
        _stack(-0.1)


def test_a_scenario_refuses_a_bad_band() -> None:
    with pytest.raises(QproverError, match="blend"):
        sr.recovery_row("paper-right-bend-stall-recovery", "model-based/qp-exact", 0.5)


# -- the study and the finding of docs/results.md ------------------------------------


def test_low_speed_metrics_by_hand() -> None:
    """The recovery acts where |vx| < low_speed < v_ref: rows 1-2, 5 and 7 (row 4 is
    too fast, row 6 has a reference no faster than low_speed, row 8 sits at low_speed);
    with the band 0.1 their weights are 1, 1, 0.1 and 1."""
    log = {"meas_vx": np.array([0.5, 0.15, -0.1, 0.5, 0.31, 0.29, 0.1, -0.15, 0.3]),
           "ctrl_v_ref": np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.3, 1.0, 1.0])}
    assert sr.low_speed_metrics(log, StallRecovery(0.3)) == {
        "low_speed_periods": 4, "low_speed_full_periods": 4, "low_speed_switches": 3,
        "low_speed_mean_weight": 1.0}
    mixed = sr.low_speed_metrics(log, StallRecovery(0.3, 0.1))
    assert mixed["low_speed_full_periods"] == 3
    assert mixed["low_speed_mean_weight"] == pytest.approx(3.1 / 4.0)
    assert sr.low_speed_metrics(log, None) == {
        "low_speed_periods": 0, "low_speed_full_periods": 0, "low_speed_switches": 0,
        "low_speed_mean_weight": None}
    del log["ctrl_v_ref"]
    with pytest.raises(ParameterError, match="ctrl_v_ref"):
        sr.low_speed_metrics(log, StallRecovery(0.3))


def test_rising_edges() -> None:
    flag = np.array([1, 1, 0, 1, 0, 0, 1, 1], bool)
    assert sr.rising_edges(flag).tolist() == [0, 3, 6]
    assert sr.rising_edges(np.zeros(3, bool)).size == 0


def test_the_band_stops_the_switching_on_the_tight_bend() -> None:
    """docs/results.md, *Beyond the paper: stall recovery*: at 0.5 m/s in the 0.3 m bend
    the switch is thrown again every few periods and the torques jump by about 3 N m per
    period; mixed over 0.1 m/s the recovery enters a couple of times and the torques
    change a hundred times less."""
    sets = ["duration_s=8.0"]
    switch = sr.recovery_row(sr.TIGHT_BEND, "model-based/qp", 0.0, sets)
    mixed = sr.recovery_row(sr.TIGHT_BEND, "model-based/qp", 0.1, sets)
    assert switch.low_speed["low_speed_switches"] > 500
    assert switch.low_speed["low_speed_full_periods"] == switch.low_speed["low_speed_periods"]
    assert mixed.low_speed["low_speed_switches"] <= 5
    assert 0.3 < mixed.low_speed["low_speed_mean_weight"] < 0.9
    assert switch.metrics["torque_change_rms_Nm"] > 1.0
    assert mixed.metrics["torque_change_rms_Nm"] < 0.01 * switch.metrics["torque_change_rms_Nm"]
    assert mixed.low_speed["blend_mps"] == 0.1 and mixed.low_speed["low_speed_mps"] == 0.3


def test_the_study_refuses_what_it_owns_and_bad_blends() -> None:
    with pytest.raises(ParameterError, match="low_speed_blend is the study's --blend"):
        sr.recovery_row(sr.TIGHT_BEND, "model-based/qp", None,
                        ["controller.options.low_speed_blend=0.1"])
    with pytest.raises(ParameterError, match="blend = nan: expected a finite speed"):
        sr.recovery_row(sr.TIGHT_BEND, "model-based/qp", math.nan)
    with pytest.raises(ParameterError, match="expected a model-based"):
        sr.recovery_row("paper-right-bend", "baseline", None, ["duration_s=0.2"])


def test_the_study_cli_writes_its_table(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    code = sr.cli(["--scenario", "paper-right-bend-stall-recovery", "--stack",
                   "model-based/qp-exact", "--blend", "0.1", "--blend", "none",
                   "--set", "duration_s=1.0", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "0.10" in out and "0.00*" in out  # the default band, marked
    rows = json.loads((tmp_path / "recovery.json").read_text())["rows"]
    assert [r["blend_mps"] for r in rows] == [0.1, None]
    assert rows[1]["low_speed"]["blend_mps"] == 0.0
    assert sr.cli(["--blend", "0.4", "--scenario", "paper-right-bend-stall-recovery",
                   "--set", "duration_s=0.1", "--out", str(tmp_path / "x")]) == 2
    assert "error:" in capsys.readouterr().err


def test_the_study_is_an_analyze_subcommand() -> None:
    from analysis.cli import _ARGV_STUDIES

    assert _ARGV_STUDIES["stall-recovery"][:2] == ("stall_recovery", "cli")


def test_the_documented_defaults() -> None:
    # the module docstring and docs/results.md give these
    assert sr.DEFAULT_BLENDS == (0.0, 0.1, 0.2)
    assert sr.DEFAULT_SCENARIOS == ("paper-right-bend-stall-recovery", "tight-bend")
