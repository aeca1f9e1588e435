"""Controller stacks: registry, protocol, the baseline's Eqs. 22-23, the model-based
pipeline (Eq. 19 with lateral forces, R_r, inverse Eq. 5, slip PI), failure injection,
reset and rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qprover import allocation, control, trajectory
from qprover.allocation import AllocationResult
from qprover.control import BaselineStack, Controller, ModelBasedStack, TrackingGains
from qprover.errors import ParameterError
from qprover.measurement import Measurement
from qprover.terramechanics import Soil, slip_scalar
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()
SOIL = Soil.paper_dry_sand()


def meas(t=0.0, x=0.0, y=0.0, psi=0.0, vx=1.0, vy=0.0, r=0.0, w=(10.5, 10.4, 10.6, 10.3)):
    return Measurement(t=t, x=x, y=y, psi=psi, vx=vx, vy=vy, yaw_rate=r,
                       wheel_speeds=np.array(w, dtype=float))


def straight():
    return trajectory.get("straight", cruise_speed=1.0)


# ---------------------------------------------------------------------------------------
# Registry and protocol
# ---------------------------------------------------------------------------------------


def test_available_lists_the_baseline_and_one_stack_per_allocator():
    names = control.available()
    assert names[0] == "baseline"
    assert {f"model-based/{a}" for a in allocation.available()} <= set(names)
    assert "model-based/pinv" in names and "model-based/closed-form" in names


@pytest.mark.parametrize("name", control.available())
def test_every_stack_satisfies_the_controller_protocol(name):
    c = control.get(name, V, SOIL, straight())
    assert isinstance(c, Controller)
    assert c.name == name
    assert c.rate_hz == 1000.0
    tq = c.step(0.5, meas())
    assert tq.shape == (4,) and np.all(np.isfinite(tq))
    assert np.all(np.abs(tq) <= V.torque_limit)
    d = c.diagnostics
    for key in ("F_X", "M_psi", "DP", "F_l", "lower", "upper", "s_ref", "s", "torques",
                "e_v", "e_psi", "d", "psi_tilde", "alloc_time_s", "saturated", "fallback",
                "fallback_count", "alloc_status"):
        assert key in d, key
    assert np.array_equal(d["torques"], tq)


def test_unknown_stacks_and_options_raise():
    with pytest.raises(ParameterError, match="expected one of"):
        control.get("fuzzy")
    with pytest.raises(ParameterError, match="allocator 'nope' is unknown"):
        control.get("model-based/nope")
    with pytest.raises(ParameterError, match="expected one of"):
        control.get("model-based")
    with pytest.raises(ParameterError, match="no allocator"):
        control.get("baseline/qp")
    with pytest.raises(ParameterError, match="stack 'baseline' takes no option 's_maxx'"):
        control.get("baseline", s_maxx=0.9)
    with pytest.raises(ParameterError, match="s_max"):
        control.get("model-based/pinv", s_max=1.5)


def test_both_stacks_share_one_trajectory_controller_with_the_same_gains():
    g = TrackingGains(k_ppsi=12.0)
    a = control.get("baseline", V, SOIL, straight(), gains=g)
    b = control.get("model-based/pinv", V, SOIL, straight(), gains=g)
    assert a.gains == b.gains == g
    m = meas(y=0.1, psi=0.05)
    a.step(0.7, m)
    b.step(0.7, m)
    da, db = a.diagnostics, b.diagnostics
    assert (da["F_X"], da["M_psi"]) == (db["F_X"], db["M_psi"])


# ---------------------------------------------------------------------------------------
# Baseline: Eqs. 22-23
# ---------------------------------------------------------------------------------------


def test_baseline_torque_is_R_times_the_pseudo_inverse_of_F():
    c = BaselineStack(V, straight())
    m = meas(y=0.05, psi=0.02, vx=0.4)
    tq = c.step(0.8, m)
    d = c.diagnostics
    F = np.array([d["F_X"], d["M_psi"]])
    dp = np.linalg.pinv(V.A_t) @ F  # Eq. 22
    assert d["DP"] == pytest.approx(dp, abs=1e-12)
    assert tq == pytest.approx(np.clip(V.radius * dp, -5.0, 5.0), abs=1e-12)  # Eq. 23
    assert np.all(np.isnan(d["s_ref"]))  # no slip targets
    assert d["F_l"] == pytest.approx(np.zeros(4))  # lateral forces ignored


def test_baseline_saturates_at_the_torque_limit_only():
    c = BaselineStack(V, straight(), gains=TrackingGains(k_pX=1000.0))
    tq = c.step(1.0, meas(vx=0.0, w=(0, 0, 0, 0)))  # 1 m/s of speed error: 1000 N
    assert tq == pytest.approx([5.0] * 4)
    assert c.diagnostics["saturated"]
    # and at the other limit: 2 m/s too fast, -2000 N, every torque at -5 N m
    c.reset()
    tq = c.step(1.0, meas(vx=3.0, w=(30, 30, 30, 30)))
    assert tq == pytest.approx([-5.0] * 4)
    assert c.diagnostics["saturated"]


@pytest.mark.parametrize("fused", [False, True])
def test_the_baseline_logs_its_motor_bounds_and_no_fallback(fused: bool) -> None:
    """The log row of the baseline: its bounds are what a saturated motor pulls,
    -+tau_max / R = -+5 / 0.1 = -+50 N (it knows no soil), no lateral estimate, no
    desired slip, never a fallback, and the torque law's own time (0 <= t < 1 s). The
    fused period (numba on) and the interpreted layer log the same."""
    c = BaselineStack(V, straight())
    c.fused_period = fused
    c.step(0.8, meas(y=0.05, psi=0.02, vx=0.4))
    n = len(c.LOG_FIELDS)
    row = np.full(3 + n + 2, np.nan)
    c.log_into(row, 3)
    got = dict(zip(c.LOG_FIELDS, row[3:3 + n].tolist(), strict=True))
    for i in range(1, 5):
        assert (got[f"lower_{i}"], got[f"upper_{i}"], got[f"F_l_{i}"]) == (-50.0, 50.0, 0.0)
        assert math.isnan(got[f"s_ref_{i}"])
    assert (got["fallback"], got["fallback_count"], got["saturated"]) == (0.0, 0.0, 0.0)
    assert 0.0 <= got["alloc_time_s"] < 1.0
    assert np.all(np.isnan(row[:3])) and np.all(np.isnan(row[-2:]))
    d = c.diagnostics
    assert d["lower"] == pytest.approx([-50.0] * 4) and d["upper"] == pytest.approx([50.0] * 4)


# ---------------------------------------------------------------------------------------
# Model-based: the pipeline of Fig. 7
# ---------------------------------------------------------------------------------------


def test_model_based_pipeline_with_the_pseudo_inverse():
    c = ModelBasedStack(V, SOIL, straight(), allocator="pinv")
    m = meas(y=0.03, psi=0.02, vx=0.9, vy=0.02, r=0.1)
    # let the lateral estimates build up
    for k in range(50):
        c.step(0.9 + k * 1e-3, m)
    d = c.diagnostics
    F = np.array([d["F_X"], d["M_psi"]])
    F_l = d["F_l"]
    assert np.all(np.abs(F_l) > 0.0)
    dp = np.linalg.pinv(V.A_t) @ (F - V.A_l @ F_l)  # Eq. 19, corrected
    assert d["DP"] == pytest.approx(dp, abs=1e-9)
    tr = c.traction
    for i in range(4):
        s = tr.patch.slip_for_traction(dp[i] + tr.sigma[i] * tr.patch.R_r)
        assert d["s_ref"][i] == pytest.approx(max(-0.9, min(0.9, s)), abs=1e-8)
        v_i = m.vx - m.yaw_rate * V.wheel_positions[i, 1]  # wheel-centre speed
        assert d["s"][i] == pytest.approx(slip_scalar(v_i, V.radius * m.wheel_speeds[i]))
    assert d["lower"] == pytest.approx(np.array(tr.lower))
    assert not d["fallback"] and d["alloc_status"] == "solved"


# The predictive stacks' F_X, M_psi are the wrench their plan asked of the wheels (the
# paper's law's is law_F_X, law_M_psi), so they take the same check.
@pytest.mark.parametrize("name", [n for n in control.available() if n != "baseline"])
def test_unsaturated_requests_give_the_same_allocation_everywhere(name):
    """Inside the bounds every allocator delivers the wrench the stack asked for."""
    c = control.get(name, V, SOIL, straight())
    m = meas(y=0.01, vx=0.95)
    c.step(0.95, m)
    d = c.diagnostics
    F = np.array([d["F_X"], d["M_psi"]])
    delivered = V.A_t @ d["DP"] + V.A_l @ d["F_l"]
    assert not d["saturated"]
    # the QP's regularisation eps moves its optimum by O(eps |F|): 2.5e-3 N at the
    # predictive stacks' 10 N (their plan asks for more than the paper's law's 0.3 N m)
    assert delivered == pytest.approx(F, rel=1e-3, abs=1e-3)


# ---------------------------------------------------------------------------------------
# Failure injection
# ---------------------------------------------------------------------------------------


class RaisingAllocator:
    name = "raising"

    def __init__(self, vehicle=None):
        pass

    def allocate(self, wrench, lateral, lower, upper):
        raise RuntimeError("injected failure")


class FailedStatusAllocator(RaisingAllocator):
    name = "failed-status"

    def allocate(self, wrench, lateral, lower, upper):
        return AllocationResult(
            forces=np.full(4, np.nan), saturated=False, status="primal infeasible",
            fallback=True, solve_time_s=0.0,
        )


class NaNAllocator(RaisingAllocator):
    name = "nan-forces"

    def allocate(self, wrench, lateral, lower, upper):
        return AllocationResult(
            forces=np.array([np.nan, 0.0, 0.0, 0.0]), saturated=False, status="solved",
            fallback=False, solve_time_s=0.0,
        )


def _eq19_clipped(d: dict, moment_sign: float = -1.0) -> np.ndarray:  # type: ignore[type-arg]
    """The fallback's pulls by hand from a stack's diagnostics: the pseudo-inverse of
    (F_X, M*) with the lateral forces' wrench added with ``moment_sign`` (Eq. 19: -1),
    clipped to the bounds."""
    F = np.array([d["F_X"], d["M_psi"]])
    return np.clip(np.linalg.pinv(V.A_t) @ (F + moment_sign * (V.A_l @ d["F_l"])),
                   d["lower"], d["upper"])


@pytest.mark.parametrize("factory", [RaisingAllocator, FailedStatusAllocator, NaNAllocator])
def test_an_allocator_failure_falls_back_to_the_clipped_pseudo_inverse(monkeypatch, factory):
    monkeypatch.setitem(allocation.REGISTRY, factory.name, factory)
    c = control.get(f"model-based/{factory.name}", V, SOIL, straight(),
                    gains=TrackingGains(k_pX=400.0))
    for k in range(5):
        tq = c.step(1.0 + k * 1e-3, meas(vx=0.2))  # a large F_X: the clip is active
    assert np.all(np.isfinite(tq))
    d = c.diagnostics
    assert d["fallback"] and c.fallback_count == 5 and d["fallback_count"] == 5
    assert d["saturated"]
    ref = _eq19_clipped(d)
    assert d["DP"] == pytest.approx(ref, abs=1e-12)
    assert d["DP"] == pytest.approx(d["upper"])
    c.reset()
    assert c.fallback_count == 0


def test_the_fallback_subtracts_the_lateral_forces_moment(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Eq. 19 in the fallback: with the lateral forces of a turning rover (not zero) and
    the clip inactive on some wheel, the fallback's pulls are the clipped pseudo-inverse
    of (F_X, M* - (A_l F_l)_psi), not of M* + (A_l F_l)_psi."""
    monkeypatch.setitem(allocation.REGISTRY, RaisingAllocator.name, RaisingAllocator)
    c = control.get(f"model-based/{RaisingAllocator.name}", V, SOIL, straight())
    for k in range(30):
        c.step(1.0 + k * 1e-3, meas(y=0.05, psi=0.05, vx=1.0, vy=0.05, r=0.3))
    d = c.diagnostics
    assert d["fallback"] and np.all(np.abs(d["F_l"]) > 0.1)
    moment = (V.A_l @ d["F_l"])[1]
    assert abs(moment) > 0.1
    ref = _eq19_clipped(d)
    assert d["DP"] == pytest.approx(ref, abs=1e-12)
    wrong = _eq19_clipped(d, moment_sign=1.0)
    assert not np.allclose(ref, wrong, atol=1e-6)
    assert d["alloc_time_s"] == 0.0  # an allocator that raised took no time to count


def test_the_model_based_defaults_are_the_documented_ones() -> None:
    """The slip PI's gains are Table I's (300, 1000), its torque limit the rover's, the
    lateral cap 5, the static band 1 N, the low-speed threshold 0.15 m/s with no blend,
    and a threshold below it (0.05 m/s) is accepted."""
    from qprover.control.traction import DEFAULT_SLIP_CAP

    c = control.get("model-based/qp")
    assert (c.slip_servo.kp, c.slip_servo.ki, c.slip_servo.torque_limit) == (300.0, 1000.0,
                                                                             5.0)
    tc = c.traction
    assert (tc.lateral_cap, tc.static_band, tc.s_max) == (5.0, 1.0, DEFAULT_SLIP_CAP)
    assert c.low_speed == 0.15 and c.low_speed_allocator is None
    assert control.get("model-based/qp", low_speed=0.05).low_speed == 0.05


# ---------------------------------------------------------------------------------------
# Reset, rate, determinism
# ---------------------------------------------------------------------------------------


def _run(c, n=300):
    out = []
    for k in range(n):
        t = 0.5 + k * 1e-3
        out.append(c.step(t, meas(t=t, x=0.5 * t, y=0.02 * math.sin(t), psi=0.01, vx=0.7,
                                  r=0.05)))
    return np.array(out)


@pytest.mark.parametrize("name", ["baseline", "model-based/pinv", "model-based/qp"])
def test_reset_restores_the_initial_state(name):
    """Bit for bit, the allocator included (qp's counters and hot-start guess)."""
    ref = trajectory.get("figure-eight")
    c = control.get(name, V, SOIL, ref)
    a = _run(c)
    calls = getattr(getattr(c, "allocator", None), "calls", None)
    c.reset()
    if calls is not None:
        assert c.allocator.calls == 0 and calls == 300
    b = _run(c)
    assert np.array_equal(a, b)


def test_rate_sets_the_integration_step():
    fast = control.get("model-based/pinv", V, SOIL, straight(), rate_hz=1000.0)
    slow = control.get("model-based/pinv", V, SOIL, straight(), rate_hz=100.0)
    for c in (fast, slow):
        c.step(1.0, meas(vx=0.5))
    assert fast.tracking.int_e_v == pytest.approx(0.5e-3)
    assert slow.tracking.int_e_v == pytest.approx(0.5e-2)
    assert slow.traction.rate_hz == slow.slip_servo.rate_hz == 100.0


def test_diagnostics_are_copies():
    c = control.get("model-based/pinv", V, SOIL, straight())
    c.step(0.5, meas())
    d1 = c.diagnostics
    c.step(0.6, meas(vx=0.2))
    assert not np.array_equal(d1["torques"], c.diagnostics["torques"])


def test_integrator_hold_option():
    g = TrackingGains(k_pX=400.0)  # saturating
    c = control.get("model-based/pinv", V, SOIL, straight(), gains=g, integrator_hold=True)
    for k in range(10):
        c.step(1.0 + k * 1e-3, meas(vx=0.2))
    assert c.tracking.int_e_v == pytest.approx(0.8e-3)  # only the first step integrated
    with pytest.raises(ParameterError, match="integrator_hold"):
        control.get("baseline", integrator_hold="yes")


# -- a non-finite measurement is refused, not turned into torques ---------------------


@pytest.mark.parametrize("name", ["baseline", "model-based/qp", "adaptive/qp", "predictive/qp"])
@pytest.mark.parametrize(("field", "value"), [("x", math.nan), ("vx", math.inf),
                                               ("yaw_rate", -math.inf), ("t", math.nan),
                                               ("wheel_speeds", math.nan)])
def test_a_non_finite_measurement_is_refused(name: str, field: str, value: float) -> None:
    """A sensor's NaN or infinity is a ParameterError naming the stack and the field: it
    once came out as four NaN torques."""
    stack = control.get(name)
    good = Measurement(t=0.0, x=0.0, y=0.0, psi=0.0, vx=0.5, vy=0.0, yaw_rate=0.0,
                       wheel_speeds=np.full(4, 5.0))
    assert np.all(np.isfinite(stack.step(0.0, good)))
    if field == "wheel_speeds":
        bad = good._replace(wheel_speeds=np.array([5.0, value, 5.0, 5.0]))
        named = r"wheel_speeds = \[5\.0, nan, 5\.0, 5\.0\]"
    else:
        bad = good._replace(**{field: value})
        named = rf"{field} = {value!r}"
    with pytest.raises(ParameterError, match=rf"^{name}: measurement at t = .* has {named}"):
        stack.step(0.001, bad)


@pytest.mark.parametrize("value", ["weights", 1.0, [1.0, 4.0], True])
@pytest.mark.parametrize(("stack", "option", "owner"), [
    ("model-based/qp", "allocator_options", "ModelBasedStack"),
    ("predictive/pinv", "allocator_options", "ModelBasedStack"),
    ("adaptive/qp", "estimator_options", "AdaptiveStack"),
])
def test_an_options_table_that_is_not_a_dict_is_named(stack, option, owner, value):
    """A table of options that is not one (a string, a number, a list) is refused by name;
    it used to escape as a TypeError from ``**`` or ``dict()``."""
    with pytest.raises(ParameterError, match=rf"^{owner}\.{option} = .*: expected a dict of "
                                             r"options \(or None\)$"):
        control.get(stack, **{option: value})
