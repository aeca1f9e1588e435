"""The predictive stack's reading of its plan between solves (``plan_hold``): the three
rules by hand, the ramp's bounds (hypothesis), and what the ramp does in closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_predictive import _run

from qprover import control
from qprover.control.predictive import PLAN_HOLDS

# A plan of 25 steps of 40 ms solved at t = 1 s: right pull 10, 30, 50, ..., left twice it.
ROWS = [[10.0 + 20.0 * k, 2.0 * (10.0 + 20.0 * k)] for k in range(25)]


def _stack(hold: str, pull_from: tuple[float, float] | None = (0.0, 0.0)):  # type: ignore[no-untyped-def]
    s = control.get("predictive/qp", plan_hold=hold)
    s._plan_rows = ROWS
    s._plan_t = 1.0
    s._pull_from = pull_from
    return s


def test_the_holds_are_the_documented_three_and_zero_is_the_default() -> None:
    assert PLAN_HOLDS == ("zero", "linear", "ramp")
    assert control.get("predictive/qp").plan_hold == "zero"


@pytest.mark.parametrize(("hold", "t", "expected"), [
    # 5 ms after the solve: step 0 of the plan (tau = 0.125)
    ("zero", 1.005, (10.0, 20.0)),
    ("linear", 1.005, (12.5, 25.0)),          # 10 + 0.125 (30 - 10)
    ("ramp", 1.005, (3.0, 6.0)),              # from 0: share (5 + 1) / 20 of the way
    ("linear", 1.001, (10.5, 21.0)),          # tau = 0.025: a small share of the step
    # exactly one step after the solve (tau = 1 + 9e-16 or 1 - 1e-16 in floating point)
    ("zero", 1.04, (30.0, 60.0)),
    # the solve period's last period (19 ms): the ramp has arrived
    ("ramp", 1.019, (10.0, 20.0)),
    # 60 ms after it (no solve in between): step 1, halfway to step 2
    ("zero", 1.06, (30.0, 60.0)),
    ("linear", 1.06, (40.0, 80.0)),
    ("ramp", 1.06, (30.0, 60.0)),
    # past the horizon: the last step, held
    ("zero", 2.5, (490.0, 980.0)),
    ("linear", 2.5, (490.0, 980.0)),
])
def test_each_hold_by_hand(hold: str, t: float, expected: tuple[float, float]) -> None:
    got = _stack(hold)._plan_pull(t)
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-9)


def test_the_ramp_without_a_start_is_the_zero_hold() -> None:
    """After a fallback or under the guard there is no pull to start from."""
    for t in (1.0, 1.005, 1.019, 1.06):
        assert _stack("ramp", None)._plan_pull(t) == _stack("zero")._plan_pull(t)


@settings(max_examples=200, deadline=None)
@given(r0=st.floats(-60.0, 60.0), l0=st.floats(-60.0, 60.0),
       periods=st.lists(st.integers(0, 19), min_size=2, max_size=2))
def test_the_ramp_goes_from_its_start_to_the_plan_monotonically(
        r0: float, l0: float, periods: list[int]) -> None:
    s = _stack("ramp", (r0, l0))
    a, b = sorted(periods)
    pa, pb = (s._plan_pull(1.0 + p / 1000.0) for p in (a, b))
    target = (10.0, 20.0)
    for got in (pa, pb):
        for v, v0, v1 in zip(got, (r0, l0), target, strict=True):
            assert min(v0, v1) - 1e-9 <= v <= max(v0, v1) + 1e-9
    # nearer the plan's pull the later it is read
    assert abs(pb[0] - target[0]) <= abs(pa[0] - target[0]) + 1e-9
    assert abs(pb[1] - target[1]) <= abs(pa[1] - target[1]) + 1e-9


@pytest.fixture(scope="module")
def runs():  # type: ignore[no-untyped-def]
    return {h: _run("predictive/qp", 2.5, plan_hold=h)[1] for h in ("zero", "ramp")}


def test_the_ramp_keeps_the_wrench_from_jumping_at_the_solves(runs) -> None:  # type: ignore[no-untyped-def]
    """At 2.5 s of the paper's bend, with the plan acting throughout: the force asked of
    the wheels steps by up to 13.6 N between periods with the zero hold (at the solves),
    by 1.2 N with the ramp; the torques' change per period falls from 0.64 to 0.15 N m,
    and the path is held as closely (rms 0.0168 against 0.0152 m)."""
    jumps = {}
    for h, res in runs.items():
        active = np.asarray(res["ctrl_mpc_active"]) == 1.0
        assert active.sum() > 2000
        both = active[1:] & active[:-1]
        jumps[h] = np.abs(np.diff(np.asarray(res["ctrl_F_X"])))[both].max()
    assert jumps["zero"] > 10.0 and jumps["ramp"] < 0.2 * jumps["zero"]
    tq = {h: r.metrics.torque_change_rms_Nm for h, r in runs.items()}
    assert tq["ramp"] < 0.4 * tq["zero"]
    ct = {h: r.metrics.rms_cross_track_m for h, r in runs.items()}
    assert ct["ramp"] < 1.05 * ct["zero"]


def test_the_ramp_is_deterministic_and_reset_clears_its_start() -> None:
    loop, first = _run("predictive/qp", 0.6, plan_hold="ramp")
    again = loop.run()
    assert np.array_equal(np.asarray(first["ctrl_F_X"]), np.asarray(again["ctrl_F_X"]))
    assert loop.controller._pull_from is not None  # type: ignore[attr-defined]
    loop.controller.reset()
    assert loop.controller._pull_from is None  # type: ignore[attr-defined]
