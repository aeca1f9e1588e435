"""The soil estimator on the Wong-Reece plant (``analysis.wong_reece_estimation``).

The Wong-Reece wheel's torque is not odd in slip, as the paper's Eq. 5 is: a towed
wheel (zero torque) skids, and the batch fit of the bend's exit puts F_m at its upper
bound. The golden values pin this commit's closed loop (tolerances stated with each)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.wong_reece_estimation import (
    SEGMENTS,
    shape_fits,
    torque_curve,
    wong_reece_estimation,
)
from qprover.estimation import SoilEstimator
from qprover.terramechanics import Soil, get_preset
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()


@pytest.mark.parametrize("soil", [Soil.paper_dry_sand(), get_preset("lete-sand")])
def test_a_towed_wong_reece_wheel_skids(soil):
    """At zero slip the Wong-Reece wheel needs a driving torque: the rim's arc through
    the soil, R (theta1 - theta), is longer than the ground it crosses,
    R (sin theta1 - sin theta), so the shear displacement j is positive over the whole
    patch. Its torque is zero at a negative slip. In the paper's model both are zero.
    On either model the torque, as a force, exceeds the drawbar pull (by the soil's
    resistance) at every slip."""
    c = torque_curve(soil, V)
    s = np.array(c["slip"])
    assert c["wong_reece_T_over_R_at_zero_slip_N"] > 0.0
    assert -0.2 < c["wong_reece_zero_torque_slip"] < 0.0
    assert c["paper_F_t_N"][list(s).index(0.0)] == 0.0
    assert np.all(np.array(c["wong_reece_T_over_R_N"]) > np.array(c["wong_reece_DP_N"]))
    np.testing.assert_allclose(np.array(c["paper_F_t_N"]) - np.array(c["paper_DP_N"]),
                               c["paper_R_r_N"], rtol=1e-12)
    # driving and braking differ: at |s| = 0.6 braking needs more torque than driving
    t = dict(zip(c["slip"], c["wong_reece_T_over_R_N"], strict=True))
    assert -t[-0.6] > 1.3 * t[0.6]


@pytest.mark.parametrize("soil", [Soil.paper_dry_sand(), get_preset("lete-sand")])
def test_eq5_about_the_towed_slip_takes_the_wong_reece_shape(soil):
    """Eq. 5 shifted to the towed wheel's slip takes the driving side of the Wong-Reece
    torque curve to 0.01 N rms; with a braking branch, s in [-0.6, 1] to 0.25 N. The
    odd Eq. 5 cannot: more than 2 N rms over the range (this commit: 3.6 N on the
    paper's sand, 2.4 N on LETE sand)."""
    fits = {(f["range"], f["curve"]): f for f in shape_fits(soil, V)}
    drive, full = "driving, s in [0, 1]", "s in [-0.6, 1]"
    assert fits[(drive, "shifted to s0")]["rms_N"] < 0.01
    assert fits[(drive, "shifted to s0")]["s0"] < 0.0  # the towed slip
    assert fits[(drive, "odd (Eq. 5)")]["rms_N"] > 10.0 * fits[(drive, "shifted to s0")][
        "rms_N"]
    assert fits[(full, "shifted, driving and braking branches")]["rms_N"] < 0.25
    assert fits[(full, "odd (Eq. 5)")]["rms_N"] > 2.0
    # the shifted curve's origin is the towed slip of torque_curve (to 1e-2 in slip)
    towed = torque_curve(soil, V)["wong_reece_zero_torque_slip"]
    assert fits[(drive, "shifted to s0")]["s0"] == pytest.approx(towed, abs=1e-2)


@pytest.fixture(scope="module")
def study():
    return wong_reece_estimation()


def test_the_bend_exit_puts_the_effective_contact_at_a_bound(study):
    """Golden, this commit: the batch fit of 4.5-6.5 s has F_m at its upper bound
    (5 F_n) and l/K near 0.24, a nearly linear curve; the whole run's fit does not.
    The online estimate sits at the bound for more than a second (1.65 s), from 4.40 s."""
    f_hi = SoilEstimator(V, Soil.paper_dry_sand()).bounds["F_m"][1]
    by = {(f["t0"], f["t1"]): f for f in study.fits}
    assert set(by) == set(SEGMENTS)
    exit_fit = by[(4.5, 6.5)]
    assert exit_fit["F_m_at_upper_bound"] and exit_fit["F_m_N"] == pytest.approx(f_hi)
    assert exit_fit["l_over_K"] == pytest.approx(0.240, abs=0.01)
    assert not by[(0.0, 8.0)]["F_m_at_upper_bound"]
    # R_r from the body equation: the plant's resistance, ~50 % above the paper's model
    assert by[(0.0, 8.0)]["R_r_N"] == pytest.approx(10.54, rel=0.01)
    assert study.prior.R_r == pytest.approx(6.951, rel=1e-3)
    assert study.at_bound_s == pytest.approx(1.65, abs=0.1)
    assert study.first_at_bound_s == pytest.approx(4.40, abs=0.01)  # docs/estimation.md


def test_the_adaptive_stack_leaves_the_corridor_earlier(study):
    """Golden, this commit (times to 5 ms, cross-track to 1 %): with the true soil as
    its prior, ``adaptive/qp`` leaves the 1 m corridor at 5.27 s, ``model-based/qp``
    (the same soil, fixed) at 6.57 s."""
    mb, ad = study.runs["model-based/qp"], study.runs["adaptive/qp"]
    assert not mb["stable"] and not ad["stable"]
    assert mb["fails_at_s"] == pytest.approx(6.57, abs=0.005)
    assert ad["fails_at_s"] == pytest.approx(5.266, abs=0.005)
    assert mb["rms_cross_track_m"] == pytest.approx(0.560, rel=0.01)
    assert ad["rms_cross_track_m"] == pytest.approx(0.712, rel=0.01)


def test_the_subcommand_writes_the_json_and_the_figure(tmp_path):
    """``qprover analyze wong-reece-estimation``: the summary and the figure; an unknown
    option is a usage error."""
    from typer.testing import CliRunner

    from analysis.cli import app

    runner = CliRunner()
    r = runner.invoke(app, ["analyze", "wong-reece-estimation", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "estimation.json").read_text())
    assert set(data) >= {"curve", "prior", "batch_fits", "runs"}
    assert len(data["batch_fits"]) == len(SEGMENTS)
    assert (tmp_path / "estimation.png").stat().st_size > 10_000
    assert runner.invoke(app, ["analyze", "wong-reece-estimation", "--bogus"]).exit_code == 2


def test_the_shipped_record_is_what_the_study_gives(study) -> None:  # type: ignore[no-untyped-def]
    """``docs/figures/wong_reece/estimation/estimation.json``, which
    ``docs/estimation.md`` and ``docs/results.md`` quote, is today's study: the same
    keys and verdicts, numbers at relative 1e-3 (two closed loops and batch fits, whose
    last digits may move; the docs quote three digits at most)."""
    from pathlib import Path

    from test_study_outputs import _as_json, _differences

    path = (Path(__file__).resolve().parents[1] / "docs" / "figures" / "wong_reece"
            / "estimation" / "estimation.json")
    shipped = json.loads(path.read_text(encoding="utf-8"))
    now = _as_json(study.to_dict())
    assert sorted(now) == sorted(shipped)
    diffs = _differences(shipped, now, 1e-3, 1e-9)
    assert diffs == [], diffs[:10]
