"""Adaptive stacks: registry, equality with the model-based stack when frozen, the
rebuild of the contact, scenario options, log columns and metrics."""

from __future__ import annotations

import json
from dataclasses import fields, replace

import numpy as np
import pytest

from planar_sim.runner import build_closed_loop, run_scenario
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


def _excited_step(excitation: float, t: float, vx: float = 0.8, *, y: float = 0.0,
                  psi: float = 0.0, **options):
    """One step of an excited adaptive stack and of the model-based stack beside it, at
    (0.5 m, y) heading psi: (the adaptive stack, its drawbar pulls, the model-based
    stack's)."""
    ad = AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(), allocator="qp",
                       excitation=excitation, **options)
    mb = ModelBasedStack(V, Soil.paper_dry_sand(), RightBend.paper(), allocator="qp")
    m = Measurement(t=t, x=0.5, y=y, psi=psi, vx=vx, vy=0.0, yaw_rate=0.0,
                    wheel_speeds=np.full(4, 8.5 * np.sign(vx)))
    ad.step(t, m)
    mb.step(t, m)
    return ad, ad.diagnostics["DP"], mb.diagnostics["DP"]


@pytest.mark.parametrize("excitation, t, sign", [(0.05, 0.9, 1.0), (0.2, 1.1, -1.0),
                                                 (0.2, 0.0, 1.0), (1.0, 0.9, 1.0),
                                                 (1.0, 1.1, -1.0)])
def test_the_excitation_shift_by_hand(excitation, t, sign):
    """Each side's front wheel gets d = excitation * F_cap * sign(sin(2 pi t / 0.4)) more
    drawbar pull and its rear wheel d less (sin = 0 counts as +), unless a bound binds
    first: then the shift stops at that bound (module docstring)."""
    ad, da, db = _excited_step(excitation, t)
    lo, hi = ad.traction.lower, ad.traction.upper
    d = excitation * ad.traction.force_cap * sign
    for rear, front in ((0, 1), (3, 2)):  # wheels 1-2 (right side), 4-3 (left side)
        dd = da[front] - db[front]
        assert db[rear] - da[rear] == pytest.approx(dd, abs=1e-9)
        assert dd * d > 0.0 and abs(dd) <= abs(d) + 1e-9
        if d > 0.0:
            bound = min(hi[front] - da[front], da[rear] - lo[rear])
        else:
            bound = min(da[front] - lo[front], hi[rear] - da[rear])
        if excitation < 0.5:  # room to spare: the whole shift
            assert dd == pytest.approx(d, abs=1e-9) and bound > 1e-6
        else:  # the whole shift does not fit: it ends on a bound
            assert abs(dd) < abs(d) - 1e-6 and bound == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("vx, options, shifted", [
    (0.21, {}, True), (-0.8, {}, True), (0.2, {}, False), (-0.19, {}, False),
    (0.8, {"estimator_options": {"frozen": True}}, False)])
def test_the_excitation_acts_only_while_moving_and_learning(vx, options, shifted):
    """|vx| > 0.2 m/s and an estimator that is not frozen, or no shift at all."""
    _, da, db = _excited_step(0.2, 0.9, vx, **options)
    assert (not np.array_equal(da, db)) is shifted


def test_a_second_run_of_one_closed_loop_is_the_first_bit_for_bit():
    """A closed loop resets its stack before a run: after the first run's estimates and
    rebuilds (and the rebuild clock they leave part-way), nothing of them may be left.
    Every logged column but the wall clock is the first run's to the last bit."""
    sc = load_scenario("straight-soil-mismatch",
                       ["duration_s=1.5", "controller.options.rebuild_hz=7.0"])
    loop = build_closed_loop(sc, "adaptive/qp")
    first = loop.run()
    assert loop.controller.rebuilds >= 2
    second = loop.run()
    a, b = first.to_pandas(), second.to_pandas()
    assert list(a.columns) == list(b.columns)
    for col in a.columns:
        if col != "ctrl_alloc_time_s":
            assert np.array_equal(a[col].to_numpy(), b[col].to_numpy()), col


@pytest.mark.parametrize("option, value, match", [
    ("excitation", -0.01, r"excitation = -0\.01"), ("excitation", 1.01, r"excitation = 1\.01"),
    ("excitation_period", 0.0, r"excitation_period = 0"),
    ("rebuild_hz", 0.0, r"rebuild_hz = 0"), ("rebuild_tol", -1e-3, r"rebuild_tol = -0\.001"),
    ("table_pieces", 7, r"table_pieces = 7: expected an integer >= 8"),
    ("table_pieces", 8.0, r"table_pieces = 8\.0"), ("table_pieces", True, r"table_pieces = True"),
    ("estimator_options", {"rate_hz": 500.0}, r"estimator_options\.rate_hz: the estimator "
                                              r"runs at the stack's rate_hz")])
def test_the_adaptive_options_are_checked_by_name(option, value, match):
    with pytest.raises(ParameterError, match=match):
        AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(), **{option: value})


def test_the_adaptive_options_at_their_bounds_and_the_rebuild_period():
    for kw in ({"excitation": 0.0}, {"excitation": 1.0}, {"rebuild_tol": 0.0},
               {"table_pieces": 8}, {"excitation_period": 1e-3}, {"rebuild_hz": 1e-3}):
        AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(), **kw)  # accepted
    ad = AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(), table_pieces=8)
    ad.apply_soil_estimate()
    assert ad.traction.slip_table.knots_s.size == 9
    # a rebuild at most every round(rate_hz / rebuild_hz) periods, and at least one
    for hz, every in ((7.0, 143), (5.0, 200), (1000.0, 1), (5000.0, 1), (1.0, 1000)):
        assert AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(),
                             rebuild_hz=hz)._rebuild_every == every, hz


@pytest.mark.parametrize("field, factor, tol, flagged", [
    ("R_r", 1.0, 0.0, False),  # no move flags nothing, even at a tolerance of 0
    ("R_r", 1.02, 0.01, True), ("R_r", 1.005, 0.01, False), ("R_r", 0.98, 0.01, True),
    ("F_m", 1.02, 0.01, True), ("F_m", 1.005, 0.01, False), ("F_m", 0.98, 0.01, True)])
def test_a_rebuild_is_flagged_when_the_estimate_moves_by_more_than_rebuild_tol(
        field, factor, tol, flagged):
    """The estimate is compared with the contact in use: R_r, and F_t at s = 0.1, 0.3
    and 1 (each proportional to F_m), by relative change against ``rebuild_tol``."""
    ad = AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(), rebuild_tol=tol)
    a = ad._applied
    ad._applied = replace(a, **{field: getattr(a, field) / factor})
    ad._new_estimate()
    assert ad._pending is flagged


def test_a_flagged_rebuild_comes_as_soon_as_the_rebuild_period_allows():
    """``_since`` counts the periods since the last rebuild: a rebuild comes at the
    first period that brings it to round(rate_hz / rebuild_hz) with a rebuild flagged,
    not a period later, and never sooner."""
    ad = AdaptiveStack(V, Soil.paper_dry_sand(), RightBend.paper(), allocator="qp",
                       rebuild_hz=7.0)
    every = ad._rebuild_every
    rng = np.random.default_rng(7)
    last, rebuilds = -1, []  # the period of the last rebuild (-1: the start)
    pending_at = []  # whether a rebuild was flagged after each period
    for k in range(1300):
        t = k * 1e-3
        m = Measurement(t=t, x=0.6 * t, y=0.0, psi=0.0, vx=0.6 + rng.normal(0, 0.01),
                        vy=0.0, yaw_rate=rng.normal(0, 0.01),
                        wheel_speeds=np.full(4, 6.0 + 2.0 * np.sin(2.0 * np.pi * t / 0.35))
                        + rng.normal(0, 0.3, 4))
        before = ad.rebuilds
        ad.step(t, m)
        if ad.rebuilds > before:
            assert k - last >= every, (k, last)
            # the period before it had either no flag or not yet the period's room
            assert not pending_at[-1] or k - 1 - last < every, (k, last)
            rebuilds.append(k)
            last = k
        pending_at.append(ad._pending)
    # both cases happen: a rebuild held back by the clock (it comes when the clock
    # allows) and one flagged after the clock ran out (it comes with the flag)
    gaps = np.diff([-1, *rebuilds])
    assert np.any(gaps == every) and np.any(gaps > every), rebuilds


def test_an_excited_stack_runs_its_periods_in_python():
    """The excitation's shift is applied in Python: an excited stack has no loop plan
    (however small its amplitude), an unexcited one has the model-based stack's."""
    soil = Soil.paper_dry_sand()
    plain = AdaptiveStack(V, soil, RightBend.paper(), allocator="pinv")
    base = ModelBasedStack(V, soil, RightBend.paper(), allocator="pinv")
    assert (plain.loop_plan() is None) == (base.loop_plan() is None)
    for e in (0.05, 1e-3):
        assert AdaptiveStack(V, soil, RightBend.paper(), allocator="pinv",
                             excitation=e).loop_plan() is None


@pytest.mark.parametrize("t", [0.9, 1.1])
def test_a_side_on_its_bound_gets_no_excitation_shift(t):
    """Turning hard (heading error 0.5 rad), the allocation puts both left wheels on
    their upper bound: that side has no room and keeps its drawbar pulls exactly, in
    either phase of the square wave; the right side gets the whole shift."""
    ad, da, db = _excited_step(0.2, t, y=0.3, psi=0.5)
    hi = ad.traction.upper
    assert db[2] == pytest.approx(hi[2], abs=1e-9) and db[3] == pytest.approx(hi[3], abs=1e-9)
    assert da[2] == db[2] and da[3] == db[3]  # no room: no shift, not even a small one
    d = 0.2 * ad.traction.force_cap * (1.0 if t < 1.0 else -1.0)
    assert da[1] - db[1] == pytest.approx(d, abs=1e-9)
    assert db[0] - da[0] == pytest.approx(d, abs=1e-9)
