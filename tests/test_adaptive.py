"""Adaptive stacks: registry, equality with the model-based stack when frozen, the
rebuild of the contact, scenario options, log columns and metrics."""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np
import pytest

from planar_sim.runner import run_scenario
from planar_sim.scenario import ScenarioError, load_scenario
from qprover import allocation, control
from qprover.control import AdaptiveStack, ModelBasedStack
from qprover.control.adaptive import EST_FIELDS
from qprover.errors import ParameterError
from qprover.estimation.kernels import EstAcc
from qprover.measurement import Measurement
from qprover.terramechanics import Soil, get_preset
from qprover.trajectory import RightBend
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()
NOISE = ["sensors.encoders.sigma=0.05", "sensors.encoders.quantum=0.01",
         "sensors.ground_velocity.sigma=0.02", "sensors.yaw_rate.sigma=0.005"]


def test_one_adaptive_stack_per_allocator():
    names = control.available()
    assert {f"adaptive/{a}" for a in allocation.available()} <= set(names)
    c = control.get("adaptive/pinv", V, Soil.paper_dry_sand())
    assert isinstance(c, AdaptiveStack) and c.name == "adaptive/pinv"
    with pytest.raises(ParameterError, match="allocator 'nope' is unknown"):
        control.get("adaptive/nope")
    # a misspelt estimator option is named, with the estimator's options (the generic
    # message once listed every option of the stack instead)
    with pytest.raises(ParameterError, match=r"estimator_options\.windoww_s = 0\.1 is not a "
                       r"SoilEstimator option: expected one of \['window_s'"):
        control.get("adaptive/qp", estimator_options={"windoww_s": 0.1})


def test_frozen_at_the_truth_equals_the_model_based_stack_step_for_step():
    over = ["duration_s=2.5", 'estimate.preset="lete-sand"', 'terrain.soil.preset="lete-sand"',
            "seed=3", *NOISE]
    mb = run_scenario(load_scenario("paper-right-bend", over), "model-based/qp")
    ad = run_scenario(load_scenario("paper-right-bend",
                                    [*over, "controller.estimator.frozen=true"]), "adaptive/qp")
    for col in ("torque_1", "torque_2", "torque_3", "torque_4", "x", "y", "psi"):
        assert np.array_equal(mb[col], ad[col]), col


def test_a_rebuild_at_the_truth_is_the_model_based_stack():
    soil = get_preset("grenville-loam")
    ad = AdaptiveStack(V, soil, RightBend.paper(), allocator="qp",
                       estimator_options={"frozen": True})
    mb = ModelBasedStack(V, soil, RightBend.paper(), allocator="qp")
    ad.apply_soil_estimate()  # the estimate is the prior: the same contact, rebuilt
    a, b = ad.traction, mb.traction
    assert np.allclose(a._prm, b._prm, rtol=1e-12, atol=0)
    assert np.allclose(ad.slip_servo._prm, mb.slip_servo._prm, rtol=1e-12, atol=0)
    assert a.slip_table.knots_s.size == ad.table_pieces + 1
    for f in np.linspace(-1.2, 1.2, 97) * b.patch.F_tmax:
        assert a.slip_table(f) == pytest.approx(b.slip_table(f), abs=1e-6)
    rng = np.random.default_rng(0)
    for k in range(300):
        m = Measurement(t=k * 1e-3, x=0.01 * k * 1e-3, y=0.0, psi=0.0,
                        vx=0.5 + rng.normal(0, 0.02), vy=0.0, yaw_rate=0.0,
                        wheel_speeds=np.full(4, 5.5) + rng.normal(0, 0.05, 4))
        ta = ad.step(k * 1e-3, m)
        tb = mb.step(k * 1e-3, m)
        assert ta == pytest.approx(tb, rel=1e-5, abs=1e-5)


def test_reset_puts_the_prior_back():
    ad = AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(), allocator="pinv")
    mb = ModelBasedStack(V, Soil.paper_dry_sand(), RightBend.paper(), allocator="pinv")
    ad.estimator._acc[EstAcc.LNFM] += 0.3  # another contact, rebuilt, then reset
    ad.apply_soil_estimate()
    assert not np.allclose(ad.traction._prm, mb.traction._prm)
    ad.reset()
    assert np.array_equal(ad.traction._prm, mb.traction._prm)
    assert np.array_equal(ad.traction.slip_table.knots_s, mb.traction.slip_table.knots_s)
    assert ad.soil == mb.soil and ad.rebuilds == 0


def test_scenario_options_log_columns_and_metrics(tmp_path):
    sc = load_scenario("straight-soil-mismatch",
                       ["duration_s=1.5", "controller.estimator.window_s=0.04"])
    r = run_scenario(sc, "adaptive/qp")
    assert r.stack == "adaptive/qp"
    for f in EST_FIELDS:
        assert np.all(np.isfinite(r[f"ctrl_{f}"]))
    r.save(tmp_path)
    meta = json.loads((tmp_path / "metrics.json").read_text())
    assert set(meta["soil_estimate"]) == {f.name for f in fields(Soil)}
    assert set(meta["soil_estimate_error"]) == {"F_tmax", "R_r", "F_t_s0.2", "F_t_s0.6"}
    mb = run_scenario(sc, "model-based/qp")  # the table is ignored by other stacks
    assert mb.estimation is None
    with pytest.raises(ScenarioError, match="controller"):
        run_scenario(load_scenario("straight-soil-mismatch",
                                   ["duration_s=0.5", "controller.estimator.window_s=-1.0"]),
                     "adaptive/qp")


def test_the_adaptive_stack_fixes_the_soil_mismatch():
    sc = load_scenario("straight-soil-mismatch", ["duration_s=6.0"])
    ad = run_scenario(sc, "adaptive/qp")
    mb = run_scenario(sc, "model-based/qp")
    assert ad.status == "stable"
    assert ad.metrics.final_position_error_m < 0.1 < mb.metrics.final_position_error_m


def test_the_excitation_shifts_drawbar_pull_front_to_rear_and_keeps_the_wrench():
    ad = AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(), allocator="qp",
                       excitation=0.2)
    mb = ModelBasedStack(V, Soil.paper_dry_sand(), RightBend.paper(), allocator="qp")
    m = Measurement(t=1.0, x=0.5, y=0.0, psi=0.0, vx=0.8, vy=0.0, yaw_rate=0.0,
                    wheel_speeds=np.full(4, 8.5))
    ad.step(1.1, m)
    mb.step(1.1, m)
    da, db = ad.diagnostics["DP"], mb.diagnostics["DP"]
    assert not np.allclose(da, db)
    assert V.A_t @ da == pytest.approx(V.A_t @ db, abs=1e-9)  # the same (F_X, M_psi)
    assert np.all(da <= ad.traction.upper + 1e-9) and np.all(da >= ad.traction.lower - 1e-9)


def test_the_default_six_iterations_track_the_converged_fit():
    """The online fit takes 6 Levenberg-Marquardt iterations per window, warm-started
    (``docs/estimation.md``). On the bend on Lete sand from the paper's sand as prior,
    its estimate stays within 2e-3 of the fit with 60 iterations at every sample
    (2.2e-4 measured; 1 and 2 iterations are 0.14 and 0.099 off), and the run's tracking
    with it (the damping constants change the path to the fit, not where it ends)."""
    runs = {}
    for it in (6, 60):
        sc = load_scenario("paper-right-bend-lete-sand",
                           ["duration_s=4.0", f"controller.estimator.iterations={it}"])
        runs[it] = run_scenario(sc, "adaptive/qp")
    a, b = runs[6], runs[60]
    for f in ("est_F_m", "est_l_over_K", "est_F_tmax"):
        x, y = np.asarray(a[f"ctrl_{f}"]), np.asarray(b[f"ctrl_{f}"])
        assert np.max(np.abs(x / y - 1.0)) < 2e-3, f
    moved = np.asarray(a["ctrl_est_F_m"])
    assert np.ptp(moved) > 0.05 * moved[0]  # the estimate did move from the prior
    assert a.metrics.rms_cross_track_m == pytest.approx(b.metrics.rms_cross_track_m,
                                                        rel=1e-4)
