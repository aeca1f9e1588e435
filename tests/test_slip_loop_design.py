"""Loop-shaping design: the gains meet their targets wherever the routine says they do.

Every verdict is re-evaluated here with an independent computation: python-control's
c2d of the first-order plant, the discrete PI written out by hand, the loop's frequency
response evaluated with numpy on a dense grid, closed-loop poles from control.feedback.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qprover.errors import ParameterError
from qprover.slip_loop import (
    GainSchedule,
    LoopTargets,
    PIGains,
    SampleHold,
    loopshape,
    operating_point,
)
from qprover.terramechanics import Soil
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()


def independent_margins(v0, s0, kp, ki, sampling):
    """(wc, pm_deg, ms, stable) of the slip PI loop, computed without qprover.slip_loop's
    loop or margin code."""
    op = operating_point(VEH, SAND, v0, s0)
    G = control.tf([op.gain], [1.0, op.pole])
    if sampling is None:
        C = control.tf([kp, ki], [1.0, 0.0])
        L = C * G
        dt = 0.0
    else:
        T = sampling.period
        Gd = control.c2d(G, T, "zoh")
        if sampling.discretisation == "forward":
            C = control.tf([kp, ki * T - kp], [1.0, -1.0], T)
        else:  # implicit, linearised (docs/stability.md)
            kg = kp * T * op.ds_domega / op.J
            kq = kp - kg * op.R * op.slope
            C = control.tf([kq, ki * T - kq], [1.0 + kg, -(1.0 + kg)], T)
        L = C * Gd
        dt = T
    num, den = np.asarray(L.num[0][0], float), np.asarray(L.den[0][0], float)
    poles = control.feedback(L, 1).poles()
    stable = bool(np.all(np.abs(poles) < 1.0)) if dt else bool(np.all(poles.real < 0.0))
    w_hi = math.pi / dt if dt else 1e7
    w = np.geomspace(1e-5, w_hi, 200_000)
    x = np.exp(1j * w * dt) if dt else 1j * w
    Lw = np.polyval(num, x) / np.polyval(den, x)
    mag = np.abs(Lw)
    ms = float(np.max(1.0 / np.abs(1.0 + Lw)))
    if not dt:
        ms = max(ms, 1.0)
    idx = np.flatnonzero(np.diff(np.sign(np.log(mag))))
    pms, wcs = [], []
    for j in idx:
        t = math.log(mag[j]) / (math.log(mag[j]) - math.log(mag[j + 1]))
        wc = math.exp(math.log(w[j]) + t * (math.log(w[j + 1]) - math.log(w[j])))
        xc = np.exp(1j * wc * dt) if dt else 1j * wc
        pm = 180.0 + math.degrees(np.angle(np.polyval(num, xc) / np.polyval(den, xc)))
        pms.append(pm - 360.0 if pm > 180.0 else pm)
        wcs.append(wc)
    if not pms:
        return None, math.inf, ms, stable
    k = int(np.argmin(pms))
    return wcs[k], pms[k], ms, stable


def check_verdicts(res, sampling):
    """Every point the result calls met meets the targets; every miss is a real miss."""
    t = res.targets
    for row in res.rows:
        kp, ki = res.schedule.gains_at(row.v0)
        assert (row.kp, row.ki) == pytest.approx((kp, ki))
        wc, pm, ms, stable = independent_margins(row.v0, row.s0, kp, ki, sampling)
        kinds = {m.target for m in res.misses if (m.v0, m.s0) == (row.v0, row.s0)}
        if res.met_at(row.v0, row.s0):
            assert stable
            assert wc is not None and wc >= t.crossover * (1 - 1e-4)
            assert pm >= t.min_phase_margin_deg - 0.01
            assert ms <= t.max_sensitivity * (1 + 1e-4)
        else:
            assert kinds
            if "stability" in kinds:
                assert not stable
            if "crossover" in kinds:
                assert wc is None or wc < t.crossover * (1 + 1e-4)
            if "phase_margin" in kinds:
                assert pm < t.min_phase_margin_deg + 0.01
            if "sensitivity" in kinds:
                assert ms > t.max_sensitivity * (1 - 1e-4)
        for m in res.misses:
            assert m.shortfall > 0


def test_scheduled_design_meets_targets_at_1khz() -> None:
    hold = SampleHold(1e-3)
    targets = LoopTargets(crossover=5.0, min_phase_margin_deg=45.0, max_sensitivity=2.0)
    res = loopshape(VEH, SAND, targets, [0.5, 1.5, 3.0], [-0.6, 0.0, 0.5, 0.85],
                    sampling=hold)
    assert res.feasible, res.summary()
    assert res.schedule.scheduled and res.schedule.speeds == (0.5, 1.5, 3.0)
    # kp grows with speed (the plant's gain falls as 1 / v)
    assert res.schedule.kp[0] < res.schedule.kp[1] < res.schedule.kp[2]
    check_verdicts(res, hold)
    d = res.to_dict()
    assert d["feasible"] and d["misses"] == [] and d["points"] == 12


def test_single_pair_over_a_wide_envelope_reports_its_misses() -> None:
    hold = SampleHold(1e-3)
    targets = LoopTargets(crossover=5.0)
    res = loopshape(VEH, SAND, targets, [0.25, 1.0, 3.0], [-0.5, 0.3, 0.9], sampling=hold,
                    schedule=False)
    assert not res.feasible
    assert not res.schedule.scheduled
    # the misses are the slow, high-slip points; the fast braking ones are met
    assert all(m.target == "crossover" for m in res.misses)
    assert any(m.s0 == 0.9 for m in res.misses)
    assert res.met_at(0.25, -0.5)
    check_verdicts(res, hold)
    text = res.summary()
    assert "miss v0=" in text and "short by" in text


def test_impossible_crossover_is_reported_not_hidden() -> None:
    # 300 rad/s at every slip of one speed at 1 kHz: the high-gain points lose their margins
    hold = SampleHold(1e-3)
    res = loopshape(VEH, SAND, LoopTargets(300.0, 45.0, 2.0), [1.0], [-0.5, 0.0, 0.9],
                    sampling=hold)
    assert not res.feasible
    check_verdicts(res, hold)


@settings(max_examples=8, deadline=None)
@given(
    wt=st.floats(1.0, 40.0),
    pm=st.floats(30.0, 60.0),
    ms=st.floats(1.4, 2.5),
    v0=st.lists(st.sampled_from([0.2, 0.6, 1.5, 3.0]), min_size=1, max_size=2, unique=True),
    s0=st.lists(st.sampled_from([-0.8, -0.2, 0.0, 0.4, 0.9]), min_size=1, max_size=3,
                unique=True),
    disc=st.sampled_from(["forward", "implicit", None]),
    schedule=st.booleans(),
)
def test_gains_meet_targets_wherever_the_routine_says(wt, pm, ms, v0, s0, disc, schedule
                                                      ) -> None:
    sampling = None if disc is None else SampleHold(1e-3, discretisation=disc)
    res = loopshape(VEH, SAND, LoopTargets(wt, pm, ms), v0, s0, sampling=sampling,
                    schedule=schedule)
    check_verdicts(res, sampling)


def test_gain_schedule_interpolation_and_validation() -> None:
    gs = GainSchedule(speeds=(0.5, 1.0, 3.0), kp=(10.0, 20.0, 60.0), ki=(5.0, 10.0, 50.0))
    assert gs.gains_at(0.5) == (10.0, 5.0)
    assert gs.gains_at(0.75) == pytest.approx((15.0, 7.5))
    assert gs.gains_at(2.0) == pytest.approx((40.0, 30.0))
    assert gs.gains_at(0.1) == (10.0, 5.0)  # held below the first node
    assert gs.gains_at(9.0) == (60.0, 50.0)  # and above the last
    assert gs.gains_at(-2.0) == gs.gains_at(2.0)  # |v|
    assert gs.at(2.0) == PIGains(*gs.gains_at(2.0))
    assert GainSchedule.from_dict(gs.to_dict()) == gs
    c = GainSchedule.constant(PIGains(3.0, 4.0))
    assert not c.scheduled and c.gains_at(7.0) == (3.0, 4.0)
    with pytest.raises(ParameterError, match="increasing"):
        GainSchedule(speeds=(1.0, 1.0), kp=(1.0, 1.0), ki=(1.0, 1.0))
    with pytest.raises(ParameterError, match="length"):
        GainSchedule(speeds=(1.0,), kp=(1.0, 2.0), ki=(1.0,))
    with pytest.raises(ParameterError, match="ki"):
        GainSchedule(speeds=(1.0,), kp=(1.0,), ki=(0.0,))
    with pytest.raises(ParameterError, match="lacks"):
        GainSchedule.from_dict({"speeds": [1.0]})


def test_targets_validation() -> None:
    with pytest.raises(ParameterError, match="crossover"):
        LoopTargets(0.0)
    with pytest.raises(ParameterError, match="min_phase_margin_deg"):
        LoopTargets(5.0, 95.0)
    with pytest.raises(ParameterError, match="max_sensitivity"):
        LoopTargets(5.0, 45.0, 1.0)
    with pytest.raises(ParameterError, match="LoopTargets"):
        loopshape(VEH, SAND, 5.0, [1.0], [0.1])  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="v0"):
        loopshape(VEH, SAND, LoopTargets(5.0), [0.001], [0.1])
