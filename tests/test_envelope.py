"""The envelope study (analysis.envelope): its symbolic model against the compiled
physics, one optimal control solve, and the aggregation by hand.

A solve takes 4-430 s (docs/results.md); the paper's bend, about 8 s, is the one run
here. The study's CLI is checked in tests/test_cli_run.py.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.envelope import achievable_shares, planar_dynamics, solve_bend
from qprover import physics
from qprover.terramechanics import SLIP_SPEED_FLOOR, ContactModel, Soil
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
PATCH = ContactModel(Soil.paper_dry_sand(), VEH.wheel).patch(VEH.normal_load)
KAPPA = -1.0 / 0.54  # a right arc [1/m]
F, SLIP = planar_dynamics(VEH, PATCH, lambda s: KAPPA)


def _reference(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The same state derivative from the compiled kernels, unsmoothed (the plant's laws:
    Eq. 1 with its floor, Eq. 5, Eq. 3 with R_r against the travel, Eq. 6, the
    relaxation rate of relax_lateral as its step h -> 0)."""
    _s, d, e, vu, vw, r = x[:6]
    dl, W = x[6:10], x[10:12]
    a, b, R = VEH.a, VEH.b, VEH.radius
    vx_side = (vu + r * b, vu - r * b)  # right (y = -b), left (y = +b)
    dp, dW = [], []
    for j in range(2):
        sl = physics.slip(vx_side[j], W[j], SLIP_SPEED_FLOOR)
        ft = physics.janosi_traction(sl, PATCH.F_m, PATCH.l_over_K)[0]
        dW.append(R * (u[j] - R * ft) / VEH.J)
        dp.append(ft - math.copysign(PATCH.R_r, vx_side[j]))
    xs = (-a, a, a, -a)
    fy, mz, ddl = 0.0, 2.0 * b * (dp[0] - dp[1]), []
    for i, j in enumerate((0, 0, 1, 1)):
        vy = vw + r * xs[i]
        v_roll = physics.rolling_speed(physics.ROLL_MAX, W[j], vx_side[j], vy)
        h = 1e-7
        step = physics.relax_lateral(dl[i], h, vy, v_roll, PATCH.l, math.inf)
        ddl.append((step - dl[i]) / h)
        fl = physics.lateral_force(dl[i], PATCH.mu_ls * PATCH.Fn, PATCH.d_ls)
        fy += fl
        mz += xs[i] * fl
    sdot = (vu * math.cos(e) - vw * math.sin(e)) / (1.0 - KAPPA * d)
    return np.array([sdot, vu * math.sin(e) + vw * math.cos(e), r - KAPPA * sdot,
                     2.0 * (dp[0] + dp[1]) / VEH.total_mass + r * vw,
                     fy / VEH.total_mass - r * vu, mz / VEH.yaw_inertia, *ddl, *dW])


@settings(max_examples=60, deadline=None)
@given(st.floats(0.6, 2.0), st.floats(-0.2, 0.2), st.floats(-0.3, 0.3),
       st.floats(-0.1, 0.1), st.floats(-0.8, 0.8),
       st.lists(st.floats(0.5 * PATCH.d_ls, 4.0 * PATCH.d_ls), min_size=4, max_size=4),
       st.lists(st.booleans(), min_size=4, max_size=4),
       st.floats(0.06, 0.8), st.floats(0.06, 0.8), st.floats(-5.0, 5.0), st.floats(-5.0, 5.0))
def test_symbolic_model_is_the_compiled_physics(
    vu: float, d: float, e: float, vw: float, r: float, mags: list[float],
    signs: list[bool], sr: float, sl: float, u1: float, u2: float,
) -> None:
    """Where the smoothing is negligible the CasADi model equals the kernels: one set of
    equations, two forms. Speeds of 0.5 m/s and more, rim and ground speeds 3 cm/s and
    more apart, and |d_l| of half d_ls and more, against the smoothing's 1e-3 m/s and
    1e-6 m, keep its error within 1e-4 of each row, or 1e-4 absolute where a row is a
    small sum of large terms (the forward acceleration of two opposed drawbar pulls); a
    wrong sign, term or constant is off by 0.1 and more."""
    b = VEH.b
    vx = (vu + r * b, vu - r * b)
    W = (vx[0] * (1.0 + sr), vx[1] * (1.0 + sl))  # driving slips in [0.057, 0.44]
    dl = [m if sg else -m for m, sg in zip(mags, signs, strict=True)]
    x = np.array([0.3, d, e, vu, vw, r, *dl, *W])
    u = np.array([u1, u2])
    got = np.asarray(F(x, u)).ravel()
    want = _reference(x, u)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    slips = np.asarray(SLIP(x)).ravel()
    ref = [physics.slip(vx[j], W[j], SLIP_SPEED_FLOOR) for j in range(2)]
    np.testing.assert_allclose(slips, ref, rtol=1e-4)


@pytest.fixture(scope="module")
def paper_bend() -> dict[str, object]:
    return solve_bend(1.7, 0.54)


def test_paper_bend_optimum_respects_its_constraints(paper_bend: dict[str, object]) -> None:
    """The paper's bend is achievable (docs/results.md: largest |d| 0.009 m), and the
    optimum keeps the limits it was given: |slip| <= 1, |torque| <= the motors' 5 N m,
    the lag behind the reference's pace <= 1 m."""
    res = paper_bend
    assert res["solved"] and res["achievable"], res["status"]
    assert float(res["max_cross_track_m"]) == pytest.approx(0.0092, abs=0.003)
    assert float(res["max_cross_track_m"]) == pytest.approx(
        float(np.max(np.abs(res["d"]))), rel=1e-12)
    assert float(res["slip_max"]) <= 1.0 + 1e-6
    assert float(res["torque_max_Nm"]) <= VEH.torque_limit + 1e-6
    assert float(res["max_lag_m"]) <= 1.0 + 1e-6
    t = np.asarray(res["t"])
    assert t[0] == pytest.approx(res["window_s"][0]) and t[-1] == pytest.approx(
        res["window_s"][1])
    # the path's x, y follow from s and d: the first point is on the path's lead-in
    assert abs(res["y"][0]) <= 1e-9 and res["x"][0] == pytest.approx(res["s"][0], abs=1e-9)


def test_achievable_shares_by_hand() -> None:
    env = [
        {"cruise_speed_mps": 0.5, "radius_m": 1.0, "achievable": True},
        {"cruise_speed_mps": 1.0, "radius_m": 1.0, "achievable": False},
        {"cruise_speed_mps": 0.5, "radius_m": 2.0000000001, "achievable": True},  # rounding
    ]
    rows = [("a", 0.5, 1.0, True), ("a", 1.0, 1.0, True), ("a", 0.5, 2.0, False),
            ("b", 0.5, 1.0, False), ("b", 1.0, 1.0, False), ("b", 0.5, 2.0, False),
            ("c", 1.0, 1.0, True)]
    table = pd.DataFrame(rows, columns=["stack", "cruise_speed_mps", "radius_m", "stable"])
    out = achievable_shares(env, table)
    assert out["a"] == {"achievable_points": 2, "stable_on_achievable": 1, "share": 0.5,
                        "stable_points": 2, "points": 3}
    assert out["b"] == {"achievable_points": 2, "stable_on_achievable": 0, "share": 0.0,
                        "stable_points": 0, "points": 3}
    c = out["c"]  # no achievable point among its cells: no share
    assert c["achievable_points"] == 0 and math.isnan(c["share"]) and c["stable_points"] == 1
