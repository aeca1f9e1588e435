"""The MPC's linearisation (``qprover.predictive.mpc.linearise``) against closed forms.

``test_predictive.py`` checks the QP that the fill kernels build against cvxpy; these
check what goes into it: the nominal trajectory and its Jacobians, and the nominal
errors at each node, on a straight line and on a circle, where the foot point, the
signed distance, the path heading and the curvature have closed forms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from qprover import trajectory
from qprover.control.predictive import PredictiveStack
from qprover.predictive.model import (
    EPS_U,
    EPS_X,
    IX_PSI,
    IX_U,
    IX_WL,
    IX_WR,
    IX_Y,
    NU,
    NX,
    rollout,
    step_jacobians,
)
from qprover.predictive.mpc import W_ALAT, W_PLAN, linearise, state_pattern


def _linearise(stack: PredictiveStack, x0: np.ndarray, ubar: np.ndarray, t0: float,
               s0: float, wts: np.ndarray | None = None) -> dict[str, np.ndarray]:
    c = stack.reference.compiled
    assert c is not None
    N = ubar.shape[0]
    xs = np.zeros((N + 1, NX))
    As = np.zeros((N, NX, NX))
    Bs = np.zeros((N, NX, NU))
    nodes = np.zeros((N + 1, 9))
    w = stack._w.copy() if wts is None else wts
    scans = linearise(stack.prm, stack.geo, stack.model_dt, stack.substeps, x0, ubar,
                      np.ones(2), w, t0, s0, c.segs, c.knots, c.ends, c.gl, c.profile,
                      xs, As, Bs, nodes)
    return dict(xs=xs, As=As, Bs=Bs, nodes=nodes, scans=np.array(scans))


def _state(y: float, psi: float, u: float) -> np.ndarray:
    x0 = np.zeros(NX)
    x0[IX_Y], x0[IX_PSI], x0[IX_U] = y, psi, u
    x0[IX_WR] = x0[IX_WL] = 1.05 * u
    return x0


def test_the_nominal_is_the_rollout_and_its_jacobians() -> None:
    """``xs`` is the model's rollout of ``ubar`` and each (A_k, B_k) the step's
    Jacobians about it; A_k has no entry outside :func:`state_pattern`."""
    stack = PredictiveStack(reference=trajectory.get("straight", length=30.0))
    x0 = _state(0.2, 0.1, 1.0)
    N = stack.N
    ubar = np.column_stack([np.linspace(2.0, 12.0, N), np.linspace(8.0, -4.0, N)])
    lin = _linearise(stack, x0, ubar, 2.0, 1.0)
    xs = np.zeros((N + 1, NX))
    rollout(stack.prm, stack.geo, stack.model_dt, stack.substeps, x0, ubar, np.ones(2), xs)
    np.testing.assert_array_equal(lin["xs"], xs)
    mask = np.zeros((NX, NX), dtype=bool)
    mask[state_pattern()] = True
    fx, A, B = np.empty(NX), np.empty((NX, NX)), np.empty((NX, NU))
    for k in (0, N // 2, N - 1):
        step_jacobians(stack.prm, stack.geo, stack.model_dt, stack.substeps, xs[k], ubar[k],
                       np.ones(2), EPS_X, EPS_U, fx, A, B)
        np.testing.assert_array_equal(lin["As"][k], A)
        np.testing.assert_array_equal(lin["Bs"][k], B)
    assert np.all(lin["As"][:, ~mask] == 0.0)


def test_nominal_errors_on_a_straight_line() -> None:
    """On the x axis: the foot point is at X, the signed distance is Y (left of the
    path positive), the heading error psi, the speed error u - v*(t_k), the lag X -
    s*(t_k); v* and s* are the reference's time law (``sample``)."""
    stack = PredictiveStack(reference=trajectory.get("straight", length=30.0,
                                                     cruise_speed=1.5, accel=1.0))
    x0 = _state(-0.15, 0.08, 0.9)
    x0[0] = 2.0
    N = stack.N
    t0 = 1.2  # in the acceleration: v* changes along the horizon
    lin = _linearise(stack, x0, np.full((N, 2), 6.0), t0, 2.0)
    xs, nodes = lin["xs"], lin["nodes"]
    for k in range(N + 1):
        ref = stack.reference.sample(t0 + k * stack.model_dt)
        s, d, psi_p, kap, v_ref, e_d, e_psi, e_v, e_s = nodes[k]
        assert s == pytest.approx(xs[k, 0], abs=1e-9)
        assert d == pytest.approx(xs[k, 1], abs=1e-9)
        assert (psi_p, kap) == (0.0, 0.0)
        assert v_ref == pytest.approx(ref.v, abs=1e-12)
        assert e_d == d
        assert e_psi == pytest.approx(xs[k, IX_PSI], abs=1e-12)
        assert e_v == pytest.approx(xs[k, IX_U] - ref.v, abs=1e-12)
        assert e_s == pytest.approx(xs[k, 0] - ref.s_arc, abs=1e-9)
    assert lin["scans"] == 0  # every foot point within the projector's window


def test_the_speed_plan_leaves_a_straight_alone() -> None:
    """With speed planning on, a straight (curvature 0) keeps the reference's speed."""
    stack = PredictiveStack(reference=trajectory.get("straight", length=30.0))
    w = stack._w.copy()
    w[W_PLAN], w[W_ALAT] = 1.0, 0.1
    lin = _linearise(stack, _state(0.0, 0.0, 1.0), np.full((stack.N, 2), 6.0), 5.0, 3.0,
                     w)
    v = [stack.reference.sample(5.0 + k * stack.model_dt).v for k in range(stack.N + 1)]
    np.testing.assert_array_equal(lin["nodes"][:, 4], v)


@pytest.mark.parametrize("ahead", [-0.3, 0.3])
def test_the_foot_point_is_found_either_side_of_the_last_arc_position(ahead: float) -> None:
    """The first node's projection starts from the stack's last arc position ``s0``;
    where that is 0.3 m ahead of or behind the rover, the foot point is still the
    rover's own (the window reaches both ways) and no grid scan is needed."""
    stack = PredictiveStack(reference=trajectory.get("straight", length=30.0))
    x0 = _state(0.1, 0.0, 1.0)
    x0[0] = 4.0
    lin = _linearise(stack, x0, np.full((stack.N, 2), 6.0), 5.0, 4.0 + ahead)
    np.testing.assert_allclose(lin["nodes"][:, 0], lin["xs"][:, 0], atol=1e-9)
    assert lin["scans"] == 0


def _circle(radius: float) -> trajectory.PathReference:
    return trajectory.get("circle", radius=radius, laps=1.0, direction="left",
                          cruise_speed=1.7, accel=1.0)


@pytest.mark.parametrize("plan", [False, True])
def test_nominal_errors_on_a_circle_and_the_speed_plan(plan: bool) -> None:
    """On a left circle of radius R about (0, R): the foot point's arc is R times the
    angle swept, the distance R - |P - C| (positive inside, to the left), the path
    heading the angle swept (wrapped into the heading error), the curvature 1 / R. With
    speed planning the speed reference is capped at sqrt(a_lat R)."""
    R = 2.0  # not 1: sqrt(a_lat R) and sqrt(a_lat / R) must differ
    stack = PredictiveStack(reference=_circle(R))
    w = stack._w.copy()
    w[W_PLAN] = 1.0 if plan else 0.0
    w[W_ALAT] = 0.8  # sqrt(0.8 R) = 1.26 m/s: below the cruise speed
    a = 0.6  # angle swept at the start [rad]
    x0 = _state(0.0, a + 0.05, 1.2)
    x0[0], x0[1] = 0.95 * R * math.sin(a), R - 0.95 * R * math.cos(a)  # 0.05 R inside
    t0 = 5.0  # cruising
    lin = _linearise(stack, x0, np.column_stack([np.full(stack.N, 4.0),
                                                 np.full(stack.N, 9.0)]),
                     t0, R * a, w)
    xs, nodes = lin["xs"], lin["nodes"]
    for k in range(stack.N + 1):
        px, py = xs[k, 0], xs[k, 1] - R
        ang = math.atan2(px, -py)  # swept from the start (0, 0), counter-clockwise
        s, d, psi_p, kap, v_ref, e_d, e_psi, e_v, e_s = nodes[k]
        assert s == pytest.approx(R * ang, abs=1e-7)
        assert d == pytest.approx(R - math.hypot(px, py), abs=1e-7)
        assert kap == pytest.approx(1.0 / R)
        assert math.remainder(psi_p - ang, 2 * math.pi) == pytest.approx(0.0, abs=1e-7)
        ref = stack.reference.sample(t0 + k * stack.model_dt)
        v_exp = min(ref.v, math.sqrt(0.8 * R)) if plan else ref.v
        assert v_ref == pytest.approx(v_exp, abs=1e-12)
        assert e_v == pytest.approx(xs[k, IX_U] - v_exp, abs=1e-12)
        assert e_s == pytest.approx(s - ref.s_arc, abs=1e-9)
        assert e_psi == pytest.approx(math.remainder(xs[k, IX_PSI] - psi_p, 2 * math.pi),
                                      abs=1e-12)
        assert e_d == d
