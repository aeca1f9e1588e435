"""The soil estimator's compiled kernels against references written from
``docs/estimation.md`` alone: the windowed integrals of a log (numpy), the fit of
(ln F_m, ln l/K) (:func:`scipy.optimize.least_squares` on the documented cost), the
R_r of the body equation, and the arrival cost with directional forgetting (numpy's
eigenvectors).

The closed-loop tests of ``test_estimation.py`` check that the estimate recovers the
soil to a tolerance; these check the fit's internals, which a tolerance on the result
does not pin (the mutation check of ``docs/results.md``, *Test strength*)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

from qprover.estimation import SoilEstimator, kernels
from qprover.estimation.kernels import EstAcc, EstPrm, RingCol
from qprover.measurement import Measurement
from qprover.terramechanics import SLIP_SPEED_FLOOR, Soil
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()
PRIOR = Soil.paper_dry_sand()
TC = 1e-3  # control period [s]
Y = V.wheel_positions[:, 1]  # lateral positions of the wheels [m]


# ---------------------------------------------------------------------------------------
# References, written from docs/estimation.md
# ---------------------------------------------------------------------------------------


def eq1_slip(v: np.ndarray, rw: np.ndarray) -> np.ndarray:
    """Eq. 1 as corrected: (R omega - v) / max(|R omega|, |v|, floor), clipped to [-1, 1]."""
    den = np.maximum(np.maximum(np.abs(rw), np.abs(v)), SLIP_SPEED_FLOOR)
    return np.clip((rw - v) / den, -1.0, 1.0)


def eq5(s: np.ndarray, F_m: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 5 in closed form, odd in s (|s| l/K well above the series branch here):
    traction F_t [N] and its slope dF_t/ds [N]."""
    x = np.abs(s) * lam
    e = np.exp(-x)
    g = 1.0 - (1.0 - e) / x
    gd = (1.0 - e) / x**2 - e / x
    return np.sign(s) * F_m * g, F_m * lam * gd


def reference_windows(t, vx, vy, r, w, tau, n_win, J, R, M):
    """Every window of the log, as ``docs/estimation.md`` defines it.

    A run of samples one period apart is cut into windows of ``n_win`` samples from its
    first sample; a window closes at the first sample of the next one (a gap in time
    drops the open window). Returns one row per closed window, in the ring's columns,
    and whether each carries excitation."""
    breaks = np.flatnonzero(np.abs(np.diff(t) - TC) > 0.5 * TC) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [t.size]])
    v = vx[:, None] - r[:, None] * Y[None, :]  # wheel-centre forward speeds [m/s]
    rw = R * w
    s = eq1_slip(v, rw)
    spd = np.maximum(np.abs(v), np.abs(rw))
    sigma = np.clip(v / SLIP_SPEED_FLOOR, -1.0, 1.0).mean(axis=1)  # the side of R_r
    rows, useful = [], []
    for g0, g1 in zip(starts, ends, strict=True):
        for k0 in range(g0, g1 - n_win, n_win):
            k1 = k0 + n_win  # the closing sample
            sl = slice(k0, k1)
            T = n_win * TC
            int_ft = (tau[sl].sum(axis=0) * TC - J * (w[k1] - w[k0])) / R  # [N s]
            row = np.empty(kernels.RING_COLS)
            row[RingCol.Y1:RingCol.Y1 + 4] = int_ft / T
            row[RingCol.S1:RingCol.S1 + 4] = s[sl].mean(axis=0)
            row[RingCol.V1:RingCol.V1 + 4] = spd[sl].mean(axis=0)
            row[RingCol.T] = T
            # M (u_end - u_start - int r vy dt) = int sum F_t dt - 4 R_r int sigma dt
            row[RingCol.YB] = int_ft.sum() - M * (vx[k1] - vx[k0] - (r[sl] * vy[sl]).sum() * TC)
            row[RingCol.SB] = sigma[sl].sum() * TC
            traction_sample = (row[RingCol.V1:RingCol.V1 + 4] >= 0.1) & (
                np.abs(row[RingCol.S1:RingCol.S1 + 4]) >= 0.01)
            rows.append(row)
            useful.append(bool(traction_sample.any() or abs(row[RingCol.SB]) > 0.95 * T))
    return np.array(rows), np.array(useful)


TAILS = ("drive", "slow", "spin", "roll", "pivot")


def synthetic_log(seed: int, n: int, *, tail: str = "drive",
                  gap: tuple[int, float] | None = None):
    """A log of the rover's sensors and torques: speeds that vary, slips of both signs
    and a yaw rate; then, over the second half, ``tail``:

    - ``"drive"``: more of the same;
    - ``"slow"``: near rest, wheels turning back and forth (no excitation);
    - ``"spin"``: at rest with the wheels spinning (slip 1: excitation by traction only);
    - ``"roll"``: straight at 1 m/s without slip (excitation by the body equation only);
    - ``"pivot"``: turning on the spot at slips of 0.005 (no excitation: the wheels move
      but below ``s_min``, and the sides' travel signs cancel).

    ``gap = (k, extra)``: from sample k on, time is shifted by ``extra`` periods."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * TC
    if gap is not None:
        t[gap[0]:] += gap[1] * TC
    ph = rng.uniform(0, 2 * np.pi, 6)
    late = np.arange(n) >= n // 2
    vx = 0.8 + 0.5 * np.sin(3.0 * t + ph[0])
    vy = 0.05 * np.sin(5.0 * t + ph[2])
    r = 0.4 * np.sin(2.0 * t + ph[3])
    slips = 0.3 * np.sin(7.0 * t[:, None] + ph[4] + np.arange(4)[None, :]) + 0.02 * \
        rng.standard_normal((n, 4))
    noise = 0.01 * rng.standard_normal((n, 4))
    if tail == "slow":
        vx = np.where(late, 0.06 * np.sin(40.0 * t + ph[1]), vx)
    elif tail in ("roll", "pivot", "spin"):
        vx = np.where(late, {"roll": 1.0, "pivot": 0.0, "spin": 0.0}[tail], vx)
        vy = np.where(late, 0.0, vy)
        r = np.where(late, 1.0 if tail == "pivot" else 0.0, r)
        slips[late] = {"roll": 0.0, "pivot": 0.005, "spin": 0.0}[tail]
        noise[late] = 0.0
    v = vx[:, None] - r[:, None] * Y[None, :]
    w = v * (1.0 + slips) / V.radius + noise
    if tail == "spin":
        w[late] = 3.0  # [rad/s]
    tau = 2.0 + 1.5 * np.sin(11.0 * t[:, None] + ph[5]) + 0.3 * rng.standard_normal((n, 4))
    return t, vx, vy, r, w, tau


def fed(est: SoilEstimator, log) -> SoilEstimator:
    t, vx, vy, r, w, tau = log
    for k in range(t.size):
        m = Measurement(t=float(t[k]), x=0.0, y=0.0, psi=0.0, vx=float(vx[k]),
                        vy=float(vy[k]), yaw_rate=float(r[k]), wheel_speeds=w[k].copy())
        est.update(float(t[k]), m, tau[k].copy())
    return est


# ---------------------------------------------------------------------------------------
# The windows
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("tail", TAILS)
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**16), n_win=st.integers(1, 23),
       gap=st.one_of(st.none(), st.tuples(st.integers(3, 600), st.sampled_from([0.6, 7.3]))))
def test_windows_are_the_integrals_of_the_log(tail, seed, n_win, gap):
    """The ring holds, for each closed window with excitation and in order, the mean
    traction of the wheel-spin equation, the mean slip and speed of each wheel, and the
    body equation's two integrals; windows without excitation are not stored, and a
    step in time more than half a period off (here 0.6 or 7.3 periods late) drops the
    open window."""
    log = synthetic_log(seed, 700, tail=tail, gap=gap)
    est = fed(SoilEstimator(V, PRIOR, window_s=n_win * TC, horizon_s=5.0, frozen=True), log)
    want, useful = reference_windows(*log, n_win, V.J, V.radius, V.total_mass)
    want = want[useful]
    assert est.windows == len(want)
    got = est._ring[: est.windows]
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
    assert est.solves == 0  # frozen: the estimate never moves


def test_a_window_without_excitation_is_not_stored_and_the_ring_wraps():
    """At rest nothing is stored; in motion, once the horizon is full, each new window
    replaces the oldest (the ring keeps the last ``horizon_s / window_s`` windows)."""
    est = SoilEstimator(V, PRIOR, window_s=0.01, horizon_s=0.05, frozen=True)
    log = synthetic_log(3, 300)
    fed(est, log)
    want, useful = reference_windows(*log, 10, V.J, V.radius, V.total_mass)
    want = want[useful][-5:]
    assert est.windows == 5
    head = int(est._acc[EstAcc.HEAD])
    got = np.roll(est._ring, -head, axis=0)  # oldest first
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
    # Every window that left the horizon is in the arrival cost: frozen, the estimate is
    # the prior and the data's information is zero (nothing to forget), so the arrival
    # cost is the sum of the dropped windows' information at the prior.
    prm, acc = est._prm, est._acc
    a, b = prm[EstPrm.LNFM0], prm[EstPrm.LNLAM0]
    dropped = np.concatenate([_samples(prm, row[None, :], a, b)[::2] for row in
                              reference_windows(*log, 10, V.J, V.radius, V.total_mass)[0][
                                  useful][:-5]], axis=1)
    Ha = _information(dropped[0], dropped[1], a, b)
    assert Ha[0, 0] > 0.0
    np.testing.assert_allclose(acc[[EstAcc.HA11, EstAcc.HA12, EstAcc.HA22]],
                               [Ha[0, 0], Ha[0, 1], Ha[1, 1]], rtol=1e-10)
    rest = SoilEstimator(V, PRIOR, window_s=0.01, frozen=True)
    z = np.zeros(4)
    for k in range(200):
        rest.update(k * TC, Measurement(t=k * TC, x=0.0, y=0.0, psi=0.0, vx=0.0, vy=0.0,
                                        yaw_rate=0.0, wheel_speeds=z.copy()), z + 0.1)
    assert rest.windows == 0


# ---------------------------------------------------------------------------------------
# The fit of one solve
# ---------------------------------------------------------------------------------------


def _ring_on_a_curve(rng, rows: int, F_m: float, lam: float, R_r: float, noise: float):
    """Windows whose mean tractions lie on Eq. 5 at (F_m, lam) plus noise [N], and
    whose body equation holds at R_r plus noise; one window in five not moving."""
    ring = np.zeros((rows, kernels.RING_COLS))
    s = rng.uniform(0.04, 0.9, (rows, 4)) * rng.choice([-1.0, 1.0], (rows, 4))
    s[:, 3] = 0.005  # below s_min: never a traction sample
    ring[:, RingCol.S1:RingCol.S1 + 4] = s
    ring[:, RingCol.V1:RingCol.V1 + 4] = rng.uniform(0.3, 1.7, (rows, 4))
    ring[::7, RingCol.V1] = 0.05  # below v_min: not a traction sample
    ring[:, RingCol.Y1:RingCol.Y1 + 4] = eq5(s, F_m, lam)[0] + noise * rng.standard_normal(
        (rows, 4))
    T = rng.choice([0.02, 0.05], rows)
    ring[:, RingCol.T] = T
    sb = T * rng.uniform(0.96, 1.0, rows) * rng.choice([-1.0, 1.0], rows)
    sb[::5] = 0.5 * T[::5]  # not every wheel clearly moving: not in the body equation
    ring[:, RingCol.SB] = sb
    ring[:, RingCol.YB] = 4.0 * R_r * sb + 0.05 * rng.standard_normal(rows)
    return ring


def _estimator(iterations: int = 60, prior_sigma: float = 0.7, **kw) -> SoilEstimator:
    # prior_sigma not 2, where sigma^2 = 2 sigma would hide a wrong power
    return SoilEstimator(V, PRIOR, iterations=iterations, prior_sigma=prior_sigma, **kw)


def _samples(prm, rows, a, b):
    """The traction samples of the windows ``rows``: every wheel that moves
    (``v_min``) at a slip (``s_min``), with its mean slip, mean traction and weight,
    the inverse of its noise variance: the encoder end points, the model noise and the
    slip noise (Doppler and encoders) through the slope of the curve at (a, b)."""
    R, J = prm[EstPrm.R], prm[EstPrm.J]
    sw, sv, sm = prm[EstPrm.SIGMA_W], prm[EstPrm.SIGMA_V], prm[EstPrm.SIGMA_MODEL]
    s = rows[:, RingCol.S1:RingCol.S1 + 4]
    v = rows[:, RingCol.V1:RingCol.V1 + 4]
    y = rows[:, RingCol.Y1:RingCol.Y1 + 4]
    T = np.repeat(rows[:, RingCol.T][:, None], 4, axis=1)
    ok = (v >= prm[EstPrm.V_MIN]) & (np.abs(s) >= prm[EstPrm.S_MIN])
    s, v, y, T = s[ok], v[ok], y[ok], T[ok]
    var_y = 2.0 * (J * sw / (R * T)) ** 2 + sm**2
    slip_sd = math.hypot(sv, R * sw) / np.maximum(v, SLIP_SPEED_FLOOR) / np.sqrt(T / TC)
    slope = eq5(s, math.exp(a), math.exp(b))[1]
    return s, y, 1.0 / (var_y + (slope * slip_sd) ** 2)


def _information(s, wt, a, b):
    """Gauss-Newton information of the samples in (ln F_m, ln l/K) at (a, b)."""
    f, d = eq5(s, math.exp(a), math.exp(b))
    jac = np.stack([f, d * s])  # dF/d ln F_m = F; dF/d ln(l/K) = s dF/ds (F of |s| l/K)
    return (jac * wt) @ jac.T


def _documented_fit(prm, acc0, ring, count, prior_mean, arrival):
    """(a, b) = (ln F_m, ln l/K) minimising the documented cost: the window residuals
    weighted by their noise (encoder end points, model noise, the slip noise through
    the slope of the curve at the warm start), the prior, and the arrival cost
    ``(p - c)^T H_a (p - c)``; bounded. Returns the solution, the data's chi^2 and
    number of samples, and the Gauss-Newton information of the data at the solution."""
    s, y, wt = _samples(prm, ring[:count], acc0[EstAcc.LNFM], acc0[EstAcc.LNLAM])
    sig0 = np.array([prm[EstPrm.SIG_LNFM0], prm[EstPrm.SIG_LNLAM0]])
    Ha, ca = arrival
    L = np.linalg.cholesky(Ha) if np.any(Ha) else np.zeros((2, 2))

    def resid(p):
        f = eq5(s, math.exp(p[0]), math.exp(p[1]))[0]
        return np.concatenate([np.sqrt(wt) * (y - f), (p - prior_mean) / sig0,
                               L.T @ (p - ca)])

    lb = [prm[EstPrm.LNFM_LO], prm[EstPrm.LNLAM_LO]]
    ub = [prm[EstPrm.LNFM_HI], prm[EstPrm.LNLAM_HI]]
    start = np.clip([acc0[EstAcc.LNFM], acc0[EstAcc.LNLAM]], lb, ub)
    sol = least_squares(resid, start, bounds=(lb, ub), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    f = eq5(s, math.exp(sol.x[0]), math.exp(sol.x[1]))[0]
    chi = float(np.sum(wt * (y - f) ** 2))
    return sol.x, chi, int(s.size), _information(s, wt, *sol.x)


def _documented_rr(prm, ring, count):
    """R_r: the body equation's least squares over the moving windows, with the prior
    as a regulariser, and its variance (``docs/estimation.md``, *The method*)."""
    T = ring[:count, RingCol.T]
    sb = ring[:count, RingCol.SB]
    yb = ring[:count, RingCol.YB]
    mv = np.abs(sb) > 0.95 * T
    num, den = np.sum(yb[mv] * sb[mv] / T[mv]), np.sum(sb[mv] ** 2 / T[mv])
    M, J, R = prm[EstPrm.M], prm[EstPrm.J], prm[EstPrm.R]
    var_yb = (2.0 * (M * prm[EstPrm.SIGMA_V]) ** 2 + 8.0 * (J * prm[EstPrm.SIGMA_W] / R) ** 2
              + 4.0 * prm[EstPrm.SIGMA_MODEL] ** 2 * np.sum(T[mv] ** 2))
    prec_d = (16.0 * den * den) / var_yb
    prec_0 = 1.0 / prm[EstPrm.SIG_RR0] ** 2
    rr = (num / (4.0 * den) * prec_d + prm[EstPrm.RR0] * prec_0) / (prec_d + prec_0)
    return float(np.clip(rr, prm[EstPrm.RR_LO], prm[EstPrm.RR_HI])), 1.0 / (prec_d + prec_0)


@pytest.mark.parametrize(("seed", "truth", "noise", "arrival"), [
    (1, (60.0, 12.0, 3.0), 0.0, False),
    (2, (90.0, 5.0, 4.0), 0.4, False),
    (3, (40.0, 30.0, 2.0), 0.2, True),
    (4, (120.0, 2.0, 6.0), 1.0, True),
])
def test_a_solve_is_the_documented_weighted_least_squares(seed, truth, noise, arrival):
    """One solve from a warm start against SciPy on the cost of ``docs/estimation.md``:
    the estimate to 1e-7 in the logarithms, R_r and its variance, the covariance as the
    scaled inverse Gauss-Newton Hessian, the data's information, chi^2 per degree of
    freedom and the number of samples."""
    rng = np.random.default_rng(seed)
    rows = 40
    est = _estimator(change_chi=1e9, horizon_s=rows * 0.05)
    prm, acc, ring = est._prm, est._acc, est._ring  # the estimator's own arrays
    ring[:] = _ring_on_a_curve(rng, rows, *truth, noise)
    acc[EstAcc.COUNT] = rows
    acc[EstAcc.LNFM] += 0.3  # a warm start away from the prior
    acc[EstAcc.LNLAM] -= 0.2
    Ha, ca = np.zeros((2, 2)), np.zeros(2)
    if arrival:
        A = rng.standard_normal((2, 2))
        Ha = 5.0 * A @ A.T + np.eye(2)
        ca = np.array([math.log(truth[0]) + 0.1, math.log(truth[1]) - 0.1])
        acc[[EstAcc.HA11, EstAcc.HA12, EstAcc.HA22]] = Ha[0, 0], Ha[0, 1], Ha[1, 1]
        acc[[EstAcc.CA_A, EstAcc.CA_B]] = ca
    acc0 = acc.copy()
    assert kernels.solve(prm, acc, ring)
    prior_mean = np.array([prm[EstPrm.LNFM0], prm[EstPrm.LNLAM0]])
    p, chi, nd, Hd = _documented_fit(prm, acc0, ring, rows, prior_mean, (Ha, ca))
    assert acc[EstAcc.NDATA] == nd
    np.testing.assert_allclose([acc[EstAcc.LNFM], acc[EstAcc.LNLAM]], p, rtol=0, atol=1e-7)
    if noise == 0.0:  # exact data, weak prior: the truth
        assert math.exp(acc[EstAcc.LNFM]) == pytest.approx(truth[0], rel=1e-3)
        assert math.exp(acc[EstAcc.LNLAM]) == pytest.approx(truth[1], rel=1e-3)
    # (the kernel's chi^2 is the cost less the quadratic terms: rounding of 1e-11 absolute)
    assert acc[EstAcc.CHI] == pytest.approx(chi / (nd - 2), rel=1e-6, abs=1e-9)
    Q = np.diag([1.0 / prm[EstPrm.SIG_LNFM0] ** 2, 1.0 / prm[EstPrm.SIG_LNLAM0] ** 2]) + Ha
    P = max(1.0, chi / (nd - 2)) * np.linalg.inv(Hd + Q)
    np.testing.assert_allclose(acc[[EstAcc.P11, EstAcc.P12, EstAcc.P22]],
                               [P[0, 0], P[0, 1], P[1, 1]], rtol=1e-5)
    np.testing.assert_allclose(acc[[EstAcc.HD11, EstAcc.HD12, EstAcc.HD22]],
                               [Hd[0, 0], Hd[0, 1], Hd[1, 1]], rtol=1e-5)
    rr, vrr = _documented_rr(prm, ring, rows)
    assert acc[EstAcc.RR] == pytest.approx(rr, rel=1e-12)
    assert acc[EstAcc.VRR] == pytest.approx(vrr, rel=1e-12)
    assert (acc[EstAcc.SOLVES], acc[EstAcc.NEW], acc[EstAcc.CHANGES]) == (1.0, 1.0, 0.0)
    # the arrival cost is untouched by a solve that finds no change
    np.testing.assert_array_equal(acc[EstAcc.HA11:EstAcc.CA_B + 1],
                                  acc0[EstAcc.HA11:EstAcc.CA_B + 1])
    # what the estimator reports is that fit
    c, u = est.contact, est.uncertainty
    assert (math.log(c.F_m), math.log(c.l_over_K)) == pytest.approx(tuple(p), abs=1e-7)
    assert c.R_r == pytest.approx(rr, rel=1e-12)
    assert u.R_r == pytest.approx(math.sqrt(vrr), rel=1e-12)
    assert (u.F_m_rel, u.l_over_K_rel) == pytest.approx(
        (math.sqrt(P[0, 0]), math.sqrt(P[1, 1])), rel=1e-5)
    assert u.corr == pytest.approx(P[0, 1] / math.sqrt(P[0, 0] * P[1, 1]), rel=1e-5)
    assert est.solves == 1 and est.take_new() is True


def test_a_change_forgets_the_arrival_cost_and_refits_the_horizon_alone():
    """An arrival cost centred far from what the horizon shows, and confident: chi^2
    per degree of freedom beyond ``change_chi``. The solve counts a change, zeroes the
    arrival cost's information and returns the fit of the horizon with the prior
    alone."""
    rng = np.random.default_rng(7)
    est = _estimator(change_chi=4.0)
    prm, acc = est._prm.copy(), est._acc.copy()
    ring = _ring_on_a_curve(rng, 30, 60.0, 12.0, 3.0, 0.2)
    acc[EstAcc.COUNT] = 30
    acc[[EstAcc.HA11, EstAcc.HA12, EstAcc.HA22]] = 1e4, 0.0, 1e4
    acc[[EstAcc.CA_A, EstAcc.CA_B]] = math.log(20.0), math.log(60.0)
    acc0 = acc.copy()
    assert kernels.solve(prm, acc, ring)
    assert acc[EstAcc.CHANGES] == 1.0
    np.testing.assert_array_equal(acc[[EstAcc.HA11, EstAcc.HA12, EstAcc.HA22]], 0.0)
    prior_mean = np.array([prm[EstPrm.LNFM0], prm[EstPrm.LNLAM0]])
    p, chi, nd, _ = _documented_fit(prm, acc0, ring, 30, prior_mean,
                                    (np.zeros((2, 2)), np.zeros(2)))
    np.testing.assert_allclose([acc[EstAcc.LNFM], acc[EstAcc.LNLAM]], p, atol=1e-7)
    assert chi / (nd - 2) < 4.0  # the horizon alone agrees with itself
    # The same arrival cost, now agreeing with the horizon: no change
    acc2 = acc0.copy()
    acc2[[EstAcc.CA_A, EstAcc.CA_B]] = math.log(60.0), math.log(12.0)
    assert kernels.solve(prm, acc2, ring)
    assert acc2[EstAcc.CHANGES] == 0.0 and acc2[EstAcc.HA11] == 1e4


@pytest.mark.parametrize("samples", [2, 3, 4])
def test_three_traction_samples_make_a_fit(samples):
    """Two parameters: the traction fit needs at least three samples (below that the
    estimate of ln F_m, ln l/K holds and only R_r is refitted)."""
    rng = np.random.default_rng(9)
    est = _estimator()
    prm, acc = est._prm, est._acc.copy()
    ring = _ring_on_a_curve(rng, 4, 60.0, 12.0, 3.0, 0.1)
    ring[:, RingCol.S1 + 1:RingCol.S1 + 4] = 0.0  # one wheel a window at a slip
    ring[:, RingCol.S1] = [0.1, 0.3, 0.6, 0.9]
    ring[:, RingCol.V1] = 1.0
    ring[:, RingCol.Y1] = eq5(ring[:, RingCol.S1], 60.0, 12.0)[0] + 0.1
    acc[EstAcc.COUNT] = samples
    assert kernels.solve(prm, acc, ring)
    assert acc[EstAcc.NDATA] == samples
    moved = acc[EstAcc.LNFM] != est._acc[EstAcc.LNFM]
    assert moved == (samples >= 3)
    assert acc[EstAcc.RR] != est._acc[EstAcc.RR]  # R_r is refitted either way


@pytest.mark.parametrize(("ha", "change"), [(0.0, False), (1e-3, True)])
def test_a_change_needs_an_arrival_cost_to_contradict(ha, change):
    """A horizon that no Eq. 5 curve fits (chi^2 per degree of freedom far above
    ``change_chi``): with no arrival cost there is nothing to forget and no change is
    counted; with any arrival cost, however weak, the change is counted."""
    rng = np.random.default_rng(13)
    est = _estimator(change_chi=0.5)
    prm, acc = est._prm, est._acc.copy()
    ring = _ring_on_a_curve(rng, 30, 60.0, 12.0, 3.0, 5.0)  # 5 N of noise: chi^2 >> 1
    acc[EstAcc.COUNT] = 30
    acc[[EstAcc.HA11, EstAcc.HA22]] = ha
    acc[[EstAcc.CA_A, EstAcc.CA_B]] = prm[EstPrm.LNFM0], prm[EstPrm.LNLAM0]
    assert kernels.solve(prm, acc, ring)
    assert acc[EstAcc.CHI] > 0.5
    assert acc[EstAcc.CHANGES] == (1.0 if change else 0.0)


def test_an_estimator_that_is_not_frozen_refits_at_every_stored_window():
    """Each window that closes with excitation is stored and refitted at once (one
    solve per stored window), and the windows are those a frozen estimator stores."""
    est = SoilEstimator(V, PRIOR, window_s=0.01, horizon_s=5.0)
    log = synthetic_log(21, 400)
    fed(est, log)
    assert est.windows > 10
    assert est.solves == est.windows
    frozen = fed(SoilEstimator(V, PRIOR, window_s=0.01, horizon_s=5.0, frozen=True), log)
    np.testing.assert_array_equal(est._ring, frozen._ring)  # the same windows
    assert frozen.solves == 0


def test_the_r_r_estimate_is_clipped_to_its_bounds_and_needs_a_moving_window():
    rng = np.random.default_rng(5)
    est = _estimator(rr_prior_sigma=1e3)
    prm = est._prm
    lo, hi = est.bounds["R_r"]
    for R_r, want in ((2.0 * hi, hi), (0.5 * lo, lo)):
        acc = est._acc.copy()
        ring = _ring_on_a_curve(rng, 20, 60.0, 12.0, R_r, 0.0)
        acc[EstAcc.COUNT] = 20
        kernels.solve(prm, acc, ring)
        assert acc[EstAcc.RR] == want
    # one window in which every wheel clearly moves is enough
    acc = est._acc.copy()
    ring = _ring_on_a_curve(rng, 20, 60.0, 12.0, 3.0, 0.0)
    ring[:, RingCol.SB] = 0.9 * ring[:, RingCol.T]
    ring[1, RingCol.SB] = ring[1, RingCol.T]
    acc[EstAcc.COUNT] = 20
    kernels.solve(prm, acc, ring)
    assert acc[EstAcc.RR] == pytest.approx(_documented_rr(prm, ring, 20)[0], rel=1e-12)
    assert acc[EstAcc.RR] != est._acc[EstAcc.RR]
    # no window in which every wheel clearly moves: R_r and its variance stay
    acc = est._acc.copy()
    ring = _ring_on_a_curve(rng, 20, 60.0, 12.0, 3.0, 0.0)
    ring[:, RingCol.SB] = 0.9 * ring[:, RingCol.T]
    acc[EstAcc.COUNT] = 20
    kernels.solve(prm, acc, ring)
    assert (acc[EstAcc.RR], acc[EstAcc.VRR]) == (est._acc[EstAcc.RR], est._acc[EstAcc.VRR])
    assert acc[EstAcc.SOLVES] == 1.0  # the traction fit still ran


# ---------------------------------------------------------------------------------------
# The arrival cost
# ---------------------------------------------------------------------------------------


def _directional_forgetting(Ha, Hd, lam):
    """Kulhavy's directional forgetting of Ha along the dominant eigenvector u of Hd:
    ``Ha - (1 - lam) Ha u u^T Ha / (u^T Ha u)``."""
    vals, vecs = np.linalg.eigh(Hd)
    if vals[-1] <= 0.0:
        return Ha
    u = vecs[:, -1]
    hu = Ha @ u
    uhu = u @ hu
    return Ha if uhu <= 0.0 else Ha - (1.0 - lam) * np.outer(hu, hu) / uhu


@pytest.mark.parametrize(("hd", "ha_scale"), [
    ((5.0, 2.0, 1.0), 1.0), ((1.0, -3.0, 20.0), 1.0), ((7.0, 0.0, 2.0), 1.0),
    ((2.0, 0.0, 9.0), 1.0), ((0.0, 0.0, 0.0), 1.0),
    ((0.05, 0.01, 0.02), 1.0),  # weak data: the dominant eigenvalue below 0.1
    ((5.0, 2.0, 1.0), 0.01),  # a weak arrival cost: u^T Ha u below 0.1
])
def test_a_window_leaving_the_horizon_joins_the_arrival_cost(hd, ha_scale):
    """A dropped window: the arrival cost is first forgotten along the data's dominant
    direction (by the factor exp(-window_s / forget_s)), then gains the window's
    Gauss-Newton information at the current estimate, and is re-centred there."""
    rng = np.random.default_rng(11)
    est = _estimator(forget_s=0.1, window_s=0.05)
    prm, acc = est._prm.copy(), est._acc.copy()
    ring = _ring_on_a_curve(rng, 6, 60.0, 12.0, 3.0, 0.2)
    A = rng.standard_normal((2, 2))
    Ha = ha_scale * (A @ A.T + 0.5 * np.eye(2))
    acc[[EstAcc.HA11, EstAcc.HA12, EstAcc.HA22]] = Ha[0, 0], Ha[0, 1], Ha[1, 1]
    acc[[EstAcc.HD11, EstAcc.HD12, EstAcc.HD22]] = hd
    a, b = math.log(50.0), math.log(9.0)
    acc[EstAcc.LNFM], acc[EstAcc.LNLAM] = a, b
    row = 2
    kernels._drop(prm, acc, ring, row)
    Hd = np.array([[hd[0], hd[1]], [hd[1], hd[2]]])
    want = _directional_forgetting(Ha, Hd, math.exp(-0.05 / 0.1))
    # the window's information at the current estimate, its samples weighted as the
    # fit weights them
    s_, _, wt = _samples(prm, ring[row:row + 1], a, b)
    want = want + _information(s_, wt, a, b)
    np.testing.assert_allclose(acc[[EstAcc.HA11, EstAcc.HA12, EstAcc.HA22]],
                               [want[0, 0], want[0, 1], want[1, 1]], rtol=1e-10)
    assert (acc[EstAcc.CA_A], acc[EstAcc.CA_B]) == (a, b)


def test_isotropic_data_information_still_forgets_along_one_of_its_eigenvectors():
    """Data information d I (d11 = d22, d12 = 0, a tie of measure zero): every direction
    is an eigenvector of the largest eigenvalue, and the arrival cost is forgotten along
    one of them (here x, ln F_m), not along none."""
    rng = np.random.default_rng(12)
    est = _estimator(forget_s=0.1, window_s=0.05)
    prm, acc = est._prm.copy(), est._acc.copy()
    ring = _ring_on_a_curve(rng, 6, 60.0, 12.0, 3.0, 0.2)
    A = rng.standard_normal((2, 2))
    Ha = A @ A.T + 0.5 * np.eye(2)
    acc[[EstAcc.HA11, EstAcc.HA12, EstAcc.HA22]] = Ha[0, 0], Ha[0, 1], Ha[1, 1]
    acc[[EstAcc.HD11, EstAcc.HD12, EstAcc.HD22]] = 3.0, 0.0, 3.0
    a, b = math.log(50.0), math.log(9.0)
    acc[EstAcc.LNFM], acc[EstAcc.LNLAM] = a, b
    kernels._drop(prm, acc, ring, 2)
    s_, _, wt = _samples(prm, ring[2:3], a, b)
    got = np.array([[acc[EstAcc.HA11], acc[EstAcc.HA12]],
                    [acc[EstAcc.HA12], acc[EstAcc.HA22]]]) - _information(s_, wt, a, b)
    lam = math.exp(-0.05 / 0.1)
    for u in (np.array([1.0, 0.0]), np.array([0.0, 1.0])):
        hu = Ha @ u
        if np.allclose(got, Ha - (1.0 - lam) * np.outer(hu, hu) / (u @ hu), rtol=1e-10):
            break
    else:
        raise AssertionError(f"not forgotten along an eigenvector: {got} from {Ha}")
    assert not np.allclose(got, Ha, rtol=1e-6)  # forgotten
