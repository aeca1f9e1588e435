"""The predictive stacks' prediction model (``qprover.predictive.model``) on its own.

Its closed-loop tests (``test_predictive.py``) check it against the plant over a horizon
within 0.1 m; these check its arithmetic: against a scipy ODE of the continuous-time
equations that ``docs/control.md`` states, against its own mirror image, and the
round trips of its two inversions (pull -> slip -> rim speed).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from qprover.control.predictive import PredictiveStack
from qprover.physics import janosi_traction, lateral_force, slip
from qprover.predictive.model import (
    EPS_U,
    EPS_X,
    IX_Q,
    IX_R,
    IX_U,
    IX_W,
    IX_WL,
    IX_WR,
    NU,
    NX,
    ModelPrm,
    model_step,
    rim_for_slip,
    rollout,
    step_jacobians,
    target_slip,
    wheel_slips,
)

STACK = PredictiveStack()
PRM = STACK.prm
GEO = STACK.geo
P = {name: float(PRM[getattr(ModelPrm, name)]) for name in (
    "M", "IZ", "R_R", "F_M", "L_OVER_K", "L", "MU_FN", "D_LS", "D_MAX", "S_MAX", "FLOOR",
    "RADIUS", "J", "T_MAX", "TAU", "B")}



def _step(x: np.ndarray, dp: np.ndarray) -> np.ndarray:
    """One model step of the stack's length from state x under the side pulls dp [N]
    (sigma = 1: rolling forward), as the MPC takes it: target slips, then the step."""
    sigma = np.ones(2)
    s = np.empty(2)
    wheel_slips(PRM, np.ascontiguousarray(dp, dtype=float), sigma, s)
    out = np.empty(NX)
    model_step(PRM, GEO, STACK.model_dt, STACK.substeps, x, s, sigma, out)
    return out

# ---------------------------------------------------------------------------------------
# Against an ODE of the continuous-time model
# ---------------------------------------------------------------------------------------


def _rhs(s_tgt: np.ndarray, sigma: np.ndarray):  # type: ignore[no-untyped-def]
    """The model's equations in continuous time, written out again from
    ``docs/control.md`` (state: X, Y, psi, u, w, r, d_1..d_4 [m], W_R, W_L).

    The ideal servo is the lag ``W' = (W* - W) / tau`` while the torque it needs,
    ``R F_t + J (W* - W) / (R tau)``, is within the motor limit, and the wheel spins at
    the limit, ``J W' / R = +-T_max - R F_t``, beyond it (the limit of the model's
    sub-step as it goes to 0)."""
    m, iz, b, R, J = P["M"], P["IZ"], P["B"], P["RADIUS"], P["J"]
    f_m, lk, fl = P["F_M"], P["L_OVER_K"], P["FLOOR"]

    def f(_t: float, y: np.ndarray) -> np.ndarray:
        _, _, psi, u, w, r = y[:6]
        d = y[6:10]
        W = y[10:12]
        dy = np.zeros(12)
        dp = np.zeros(2)
        for j in range(2):  # right (y = -b), left (y = +b)
            vx = u + r * b if j == 0 else u - r * b
            ft, _ = janosi_traction(slip(vx, W[j], fl), f_m, lk)
            w_tgt = rim_for_slip(vx, s_tgt[j], fl)
            g = R * ft + J * (w_tgt - W[j]) / (R * P["TAU"])
            if abs(g) <= P["T_MAX"]:
                dy[10 + j] = (w_tgt - W[j]) / P["TAU"]
            else:
                dy[10 + j] = R * (math.copysign(P["T_MAX"], g) - R * ft) / J
            dp[j] = ft - sigma[j] * P["R_R"]
        fy = 0.0
        mz = 2.0 * b * (dp[0] - dp[1])
        for i in range(4):
            xi = GEO[0, i]
            j = 0 if GEO[1, i] < 0.0 else 1
            vxi = u + r * b if j == 0 else u - r * b
            v_roll = max(abs(W[j]), abs(vxi))
            dy[6 + i] = w + r * xi - v_roll * d[i] / P["L"]
            fl_i = lateral_force(d[i], P["MU_FN"], P["D_LS"])
            fy += fl_i
            mz += xi * fl_i
        dy[0] = u * math.cos(psi) - w * math.sin(psi)
        dy[1] = u * math.sin(psi) + w * math.cos(psi)
        dy[2] = r
        dy[3] = 2.0 * (dp[0] + dp[1]) / m + r * w
        dy[4] = fy / m - r * u
        dy[5] = mz / iz
        return dy

    return f


def _to_ode(x: np.ndarray) -> np.ndarray:
    y = x.copy()
    y[IX_Q:IX_Q + 4] *= P["D_LS"]
    return y


#: (state, target slips): the servo within its torque on a turning rover; a wheel pair
#: asked for a high slip from rolling, so that it spins at the torque limit; braking.
CASES = {
    "turning": (np.array([0.0, 0.0, 0.4, 1.0, 0.05, 0.3, 0.2, -0.3, 0.1, 0.4, 1.15, 0.95]),
                np.array([0.15, 0.05])),
    "spin-up": (np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.02, 1.02]),
                np.array([0.8, 0.1])),
    "braking": (np.array([1.0, -2.0, -1.0, 1.2, -0.04, -0.2, -0.1, 0.2, 0.0, -0.2, 1.1,
                          1.3]),
                np.array([-0.1, 0.05])),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_model_step_converges_to_the_continuous_model(case: str) -> None:
    """Over 0.2 s, the model step with ever finer sub-steps approaches a tight scipy
    solution of the continuous equations, at first order (the error a quarter as the
    sub-step is a quarter) and to within 1.5e-4 in every state at 4,000 sub-steps."""
    x0, s_tgt = CASES[case]
    sigma = np.ones(2)
    T = 0.2
    ref = solve_ivp(_rhs(s_tgt, sigma), (0.0, T), _to_ode(x0), method="RK45",
                    rtol=1e-10, atol=1e-12).y[:, -1]
    errors = []
    for n_sub in (1000, 4000):
        out = np.empty(NX)
        model_step(PRM, GEO, T, n_sub, x0, s_tgt, sigma, out)
        errors.append(float(np.max(np.abs(_to_ode(out) - ref))))
    assert np.max(np.abs(ref[6:10])) < P["D_MAX"]  # the plastic clip never acted
    assert errors[1] < 1.5e-4  # measured 4e-5 to 8e-5 (the rim speeds)
    assert errors[1] < 0.35 * errors[0]  # first order: a quarter


def test_the_spin_up_case_reaches_the_torque_limit() -> None:
    """The spin-up case is the torque-limited branch: over its first sub-steps the rim
    speed of the right wheels grows at the limit's rate, R (T_max - R F_t) / J, not at
    the servo's lag."""
    x0, s_tgt = CASES["spin-up"]
    out = np.empty(NX)
    hs = 1e-5
    model_step(PRM, GEO, hs, 1, x0, s_tgt, np.ones(2), out)
    ft, _ = janosi_traction(slip(x0[IX_U], x0[IX_WR], P["FLOOR"]), P["F_M"], P["L_OVER_K"])
    rate = P["RADIUS"] * (P["T_MAX"] - P["RADIUS"] * ft) / P["J"]
    assert (out[IX_WR] - x0[IX_WR]) / hs == pytest.approx(rate, rel=1e-3)
    lag = (rim_for_slip(x0[IX_U], s_tgt[0], P["FLOOR"]) - x0[IX_WR]) / P["TAU"]
    assert lag > 2.0 * rate


# ---------------------------------------------------------------------------------------
# Mirror symmetry
# ---------------------------------------------------------------------------------------

#: The wheel at the same x on the other side (wheel numbering of docs/theory.md).
MIRROR = [int(np.flatnonzero((GEO[0] == GEO[0, i]) & (GEO[1] == -GEO[1, i]))[0])
          for i in range(4)]


def _mirror(x: np.ndarray) -> np.ndarray:
    """The state seen in a mirror along the x axis: Y, psi, w, r and the lateral
    displacements change sign, the sides swap."""
    y = x.copy()
    for k in (1, 2, IX_W, IX_R):
        y[k] = -x[k]
    for i in range(4):
        y[IX_Q + MIRROR[i]] = -x[IX_Q + i]
    y[IX_WR], y[IX_WL] = x[IX_WL], x[IX_WR]
    return y




@settings(max_examples=60, deadline=None)
@given(pose=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3, 3)),
       vel=st.tuples(st.floats(-0.5, 2.0), st.floats(-0.3, 0.3), st.floats(-1.5, 1.5)),
       q=st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4),
       rims=st.tuples(st.floats(-0.5, 2.5), st.floats(-0.5, 2.5)),
       pulls=st.tuples(st.floats(-40.0, 40.0), st.floats(-40.0, 40.0)))
def test_the_model_is_mirror_symmetric(pose, vel, q, rims, pulls) -> None:  # type: ignore[no-untyped-def]
    """A rover mirrored along x, with its sides' pulls swapped, does the mirrored thing
    (to rounding) over one model step of the stack's length."""
    x = np.array([*pose, *vel, *q, *rims])
    dp = np.array(pulls)
    np.testing.assert_allclose(_step(_mirror(x), dp[::-1]), _mirror(_step(x, dp)),
                               rtol=1e-9, atol=1e-9)


def test_a_rover_going_straight_stays_straight() -> None:
    """Equal pulls on a rover going straight: no lateral state appears, the pose moves
    along the heading, and the forward speed grows by the sides' net pull over m."""
    psi = 0.7
    x = np.zeros(NX)
    x[2] = psi
    x[IX_U] = 1.0
    s = np.empty(2)
    wheel_slips(PRM, np.array([5.0, 5.0]), np.ones(2), s)
    W = rim_for_slip(1.0, s[0], P["FLOOR"])
    x[IX_WR] = x[IX_WL] = W
    out = np.empty(NX)
    h = 1e-4
    model_step(PRM, GEO, h, 1, x, s, np.ones(2), out)
    assert np.all(out[[IX_W, IX_R, *range(IX_Q, IX_Q + 4)]] == 0.0)
    assert out[2] == psi
    assert math.atan2(out[1], out[0]) == pytest.approx(psi, abs=1e-12)
    ft, _ = janosi_traction(s[0], P["F_M"], P["L_OVER_K"])
    assert ft - P["R_R"] == pytest.approx(5.0, abs=1e-6)  # the rim is at the target
    assert (out[IX_U] - 1.0) / h == pytest.approx(4.0 * 5.0 / P["M"], rel=1e-6)


# ---------------------------------------------------------------------------------------
# The inversions: pull -> slip -> rim speed
# ---------------------------------------------------------------------------------------


@settings(deadline=None)  # the first example may compile the kernels
@given(dp=st.floats(-60.0, 60.0), sigma=st.sampled_from([-1.0, 0.0, 1.0]))
def test_target_slip_inverts_the_traction(dp: float, sigma: float) -> None:
    """Where the pull is reachable below the slip cap, the target slip gives it back
    (Eq. 5); beyond, the slip is the cap with the pull's sign."""
    s = target_slip(PRM, dp, sigma)
    ft = dp + sigma * P["R_R"]
    assert abs(s) <= P["S_MAX"]
    assert math.copysign(1.0, s) == (1.0 if ft >= 0.0 else -1.0)
    cap, _ = janosi_traction(P["S_MAX"], P["F_M"], P["L_OVER_K"])
    got, _ = janosi_traction(s, P["F_M"], P["L_OVER_K"])
    if abs(ft) < 0.999 * cap:
        assert got - sigma * P["R_R"] == pytest.approx(dp, abs=1e-7)
    else:
        assert abs(s) == P["S_MAX"]


@settings(deadline=None)
@given(v=st.floats(-3.0, 3.0), s=st.floats(-0.99, 0.99))
def test_rim_for_slip_inverts_the_slip(v: float, s: float) -> None:
    """The rim speed for slip s at ground speed v has slip s (corrected Eq. 1), on every
    branch of its denominator, and is odd in (v, s)."""
    W = rim_for_slip(v, s, P["FLOOR"])
    assert slip(v, W, P["FLOOR"]) == pytest.approx(s, abs=1e-9)
    assert rim_for_slip(-v, -s, P["FLOOR"]) == -W


@pytest.mark.parametrize("v", [0.01, 1.0, 3.0])
def test_rim_for_slip_at_full_slip_is_unbounded(v: float) -> None:
    """A wheel moving forward reaches s = 1 only as its rim speed grows without bound
    (s = 1 - v / W over the rim branch; the floor's branch stays below 1), so the
    inversion answers inf, with the sign of v; s just below 1 below the floor speed is
    the floor's branch, v + s floor."""
    assert rim_for_slip(v, 1.0, P["FLOOR"]) == math.inf
    assert rim_for_slip(-v, -1.0, P["FLOOR"]) == -math.inf
    assert rim_for_slip(0.004, 0.9, P["FLOOR"]) == pytest.approx(0.004 + 0.9 * P["FLOOR"])


# ---------------------------------------------------------------------------------------
# Rollout and Jacobians
# ---------------------------------------------------------------------------------------


def test_rollout_is_the_chain_of_steps() -> None:
    """``rollout`` is step after step, each from the pulls of its period."""
    x0 = CASES["turning"][0]
    dps = np.array([[5.0, -3.0], [12.0, 4.0], [-6.0, 8.0]])
    sigma = np.ones(2)
    xs = np.zeros((4, NX))
    rollout(PRM, GEO, STACK.model_dt, STACK.substeps, x0, dps, sigma, xs)
    x = x0.copy()
    assert np.array_equal(xs[0], x0)
    for k in range(3):
        x = _step(x, dps[k])
        assert np.array_equal(xs[k + 1], x)


def test_step_jacobians_against_central_differences() -> None:
    """The forward-difference Jacobians of a step agree with central differences of
    other increments (1e-3 relative to each column's size), and the position columns are
    the identity."""
    x = CASES["turning"][0]
    dp = np.array([8.0, 3.0])
    sigma = np.ones(2)
    h, n = STACK.model_dt, STACK.substeps
    fx, A, B = np.empty(NX), np.empty((NX, NX)), np.empty((NX, NU))
    step_jacobians(PRM, GEO, h, n, x, dp, sigma, EPS_X, EPS_U, fx, A, B)
    assert np.array_equal(fx, _step(x, dp))
    assert np.array_equal(A[:, :2], np.eye(NX)[:, :2])
    for j in range(2, NX):
        e = np.zeros(NX)
        e[j] = 1e-5
        col = (_step(x + e, dp) - _step(x - e, dp)) / 2e-5
        np.testing.assert_allclose(A[:, j], col, atol=1e-3 * max(1.0, np.abs(col).max()))
    for j in range(NU):
        e = np.zeros(NU)
        e[j] = 1e-3
        col = (_step(x, dp + e) - _step(x, dp - e)) / 2e-3
        np.testing.assert_allclose(B[:, j], col, atol=1e-3 * max(1e-3, np.abs(col).max()))
