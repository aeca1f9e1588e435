"""qprover.estimation: the contact mapping, the online estimator and the offline oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planar_sim.runner import run_scenario
from planar_sim.scenario import load_scenario
from qprover.control.traction import SlipTable
from qprover.errors import ParameterError
from qprover.estimation import (
    Contact,
    SoilEstimator,
    contact_errors,
    contact_of,
    fit_log,
    patch_from_contact,
    rank_report,
    sensitivity,
    soil_from_contact,
)
from qprover.measurement import Measurement
from qprover.physics import janosi_traction
from qprover.terramechanics import ContactModel, Soil, get_preset, preset_names
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()
PRIOR = Soil.paper_dry_sand()
TRUTH = "rubicon-sandy-loam"  # the tuning soil (the benchmark uses others)
NOISE = ["sensors.encoders.sigma=0.05", "sensors.encoders.quantum=0.01",
         "sensors.ground_velocity.sigma=0.02", "sensors.yaw_rate.sigma=0.005"]
CARRYING = [n for n in preset_names() if not n.startswith("snow")]


def meas(vx=1.0, vy=0.0, r=0.0, w=(10.5, 10.5, 10.5, 10.5), t=0.0):
    return Measurement(t=t, x=0.0, y=0.0, psi=0.0, vx=vx, vy=vy, yaw_rate=r,
                       wheel_speeds=np.array(w, dtype=float))


# ---------------------------------------------------------------------------------------
# The contact and the soil it stands for
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CARRYING)
def test_soil_from_contact_reproduces_the_contact_exactly(name):
    truth = contact_of(get_preset(name), V)
    soil = soil_from_contact(PRIOR, V, truth)
    back = contact_of(soil, V)
    for f in ("F_m", "l_over_K", "R_r"):
        assert getattr(back, f) == pytest.approx(getattr(truth, f), rel=1e-10)
    assert soil.n == PRIOR.n
    assert soil.k_c / soil.k_phi == pytest.approx(PRIOR.k_c / PRIOR.k_phi, rel=1e-12)
    assert soil.c / math.tan(soil.phi) == pytest.approx(PRIOR.c / math.tan(PRIOR.phi), rel=1e-9)
    p = patch_from_contact(soil, V, back)
    q = ContactModel(soil, V.wheel).patch(V.normal_load)
    for f in ("z", "l", "r", "R_r", "F_m", "F_tmax", "l_over_K", "mu_ls", "d_ls"):
        assert getattr(p, f) == pytest.approx(getattr(q, f), rel=1e-10), f



@pytest.mark.parametrize("name", ["paper-dry-sand", "lete-sand", "heavy-clay-wes-25"])
def test_rr_bounds_are_the_resistance_at_the_sinkage_bounds(name):
    """The bounds of an estimated R_r are Eq. 4 over Eq. 2 (the kernels, any k_c, k_phi)
    at sinkages of Z_MIN_FRACTION and Z_MAX_FRACTION of the radius, times the load."""
    from qprover.estimation.mapping import Z_MAX_FRACTION, Z_MIN_FRACTION, rr_bounds
    from qprover.physics import bekker_normal_force, compaction_resistance

    prior = get_preset(name)
    R, D, w, Fn = V.radius, 2.0 * V.radius, V.width, V.normal_load
    for k_c, k_phi in [(prior.k_c, prior.k_phi), (0.0, 1e6), (5e4, 2e5)]:
        ratio = [compaction_resistance(z, D, w, prior.n, k_c, k_phi)
                 / bekker_normal_force(z, D, w, prior.n, k_c, k_phi)
                 for z in (Z_MIN_FRACTION * R, Z_MAX_FRACTION * R)]
        lo, hi = rr_bounds(prior, V)
        assert lo == pytest.approx(ratio[0] * Fn, rel=1e-9)
        assert hi == pytest.approx(ratio[1] * Fn, rel=1e-9)


@pytest.mark.parametrize("name", CARRYING)
def test_soil_from_contact_keeps_the_priors_lateral_ratios(name):
    """mu_ls / tan(phi) and d_ls / K of the prior, also off the rule mu_ls = tan(phi),
    d_ls = K (the prior here has ratios 0.5 and 1.7)."""
    prior = PRIOR.replace(mu_ls=0.5 * math.tan(PRIOR.phi), d_ls=1.7 * PRIOR.K)
    soil = soil_from_contact(prior, V, contact_of(get_preset(name), V))
    assert soil.mu_ls / math.tan(soil.phi) == pytest.approx(0.5, rel=1e-12)
    assert soil.d_ls / soil.K == pytest.approx(1.7, rel=1e-12)
    assert soil == prior.override(k_c=soil.k_c, k_phi=soil.k_phi, c=soil.c, phi=soil.phi,
                                  K=soil.K)


def test_a_retabulated_slip_table_is_a_new_table_bit_for_bit():
    """The adaptive stack's rebuild (SlipTable.retabulate into arrays of its own piece
    count) gives the table a SlipTable of that patch and piece count has, and
    retabulating the first patch into the first arrays gives the first table back."""
    p0 = ContactModel(PRIOR, V.wheel).patch(V.normal_load)
    p1 = ContactModel(get_preset(TRUTH), V.wheel).patch(V.normal_load)
    table = SlipTable(p0)
    first = table.kernel_args()
    saved = [a.copy() for a in first[2:]]
    ks, kds = np.empty(257), np.empty(257)
    table.retabulate(p1, ks, kds)
    got, ref = table.kernel_args(), SlipTable(p1, pieces=256).kernel_args()
    assert got[:2] == ref[:2] and got[2] is ks and got[3] is kds
    for a, b in zip(got[2:], ref[2:], strict=True):
        np.testing.assert_array_equal(a, b)
    assert table(0.5 * p1.F_tmax) == SlipTable(p1, pieces=256)(0.5 * p1.F_tmax)
    table.retabulate(p0, first[2], first[3])
    back = table.kernel_args()
    assert back[:2] == first[:2]
    for a, b in zip(back[2:], saved, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ParameterError, match="retabulate"):
        table.retabulate(p1, np.empty(9), np.empty(8))


def test_contact_errors_are_zero_at_the_truth():
    c = contact_of(get_preset(TRUTH), V)
    assert all(abs(v) < 1e-15 for v in contact_errors(c, c).values())
    assert set(contact_errors(c, c)) == {"F_tmax", "R_r", "F_t_s0.2", "F_t_s0.6"}


def test_identifiability_one_load_rank_three_small_slips_rank_two():
    wide = sensitivity(PRIOR, V.wheel, np.linspace(0.05, 0.9, 12), [V.normal_load])
    assert rank_report(wide)[1] == 3  # F_m, l/K and R_r: the three the estimator fits
    tiny = sensitivity(PRIOR, V.wheel, np.linspace(0.002, 0.01, 6), [V.normal_load])
    sv, _ = rank_report(tiny)
    assert sv[2] / sv[0] < 1e-3  # linear regime: only F_m l/K (and R_r) remain
    loads = V.normal_load * np.array([0.6, 0.8, 1.0, 1.2, 1.4])
    assert rank_report(sensitivity(PRIOR, V.wheel, np.linspace(0.05, 0.9, 12), loads))[1] > 3


# ---------------------------------------------------------------------------------------
# The online estimator
# ---------------------------------------------------------------------------------------


def test_bad_input_raises_a_parameter_error_and_changes_nothing():
    e = SoilEstimator(V, PRIOR)
    tq = np.ones(4)
    for k in range(120):
        e.update(k * 1e-3, meas(t=k * 1e-3), tq)
    before = e._acc.copy()
    with pytest.raises(ParameterError, match="non-finite"):
        e.update(0.12, meas(vx=math.nan), tq)
    with pytest.raises(ParameterError, match="non-finite"):
        e.update(0.12, meas(w=(1.0, math.inf, 1.0, 1.0)), tq)
    with pytest.raises(ParameterError, match="non-finite"):
        e.update(0.12, meas(), np.array([1.0, 1.0, math.nan, 1.0]))
    with pytest.raises(ParameterError, match="non-finite"):
        e.update(math.nan, meas(), tq)
    with pytest.raises(ParameterError, match="shape"):
        e.update(0.12, meas(), np.ones(3))
    with pytest.raises(ParameterError, match="shape"):
        e.update(0.12, meas(), np.ones((4, 1)))
    with pytest.raises(ParameterError, match="four numbers"):
        e.update(0.12, meas(), "abcd")
    with pytest.raises(ParameterError, match="shape"):
        e.update(0.12, meas(w=(1.0, 2.0)), tq)
    assert np.array_equal(e._acc, before, equal_nan=True)
    with pytest.raises(ParameterError, match="window_s"):
        SoilEstimator(V, PRIOR, window_s=-1.0)
    with pytest.raises(ParameterError, match="prior"):
        SoilEstimator(V, "sand")  # type: ignore[arg-type]


def test_no_excitation_freezes_the_estimate():
    e = SoilEstimator(V, PRIOR, window_s=0.01)
    for k in range(3000):  # at rest, torques below breakaway
        e.update(k * 1e-3, meas(vx=0.0, w=(0, 0, 0, 0), t=k * 1e-3), np.full(4, 0.3))
    assert e.solves == 0 and e.windows == 0
    assert e.soil == soil_from_contact(PRIOR, V, e.contact)
    c = e.contact
    assert c.F_m == pytest.approx(e.prior_contact.F_m)
    assert c.R_r == pytest.approx(e.prior_contact.R_r)


def test_reset_returns_to_the_prior():
    e = SoilEstimator(V, PRIOR, window_s=0.01)
    for k in range(500):
        e.update(k * 1e-3, meas(w=(12.0, 12.0, 12.0, 12.0), t=k * 1e-3), np.full(4, 2.0))
    assert e.solves > 0
    e.reset()
    assert e.solves == 0 and e.windows == 0
    assert e.contact.F_m == pytest.approx(e.prior_contact.F_m, rel=1e-12)



def _log_slope_in_l_over_K(c: Contact, h: float = 1e-6) -> float:
    """d ln F_tmax / d ln(l/K) at the contact c, by a central difference."""
    up = Contact(c.F_m, c.l_over_K * math.exp(h), c.R_r).F_tmax
    down = Contact(c.F_m, c.l_over_K * math.exp(-h), c.R_r).F_tmax
    return (math.log(up) - math.log(down)) / (2 * h)


@pytest.mark.parametrize(("prior_sigma", "rr_prior_sigma"), [(1.5, 0.3), (0.7, 0.8), (0.2, 0.1)])
def test_before_any_window_the_estimate_is_the_prior_with_its_spread(prior_sigma,
                                                                     rr_prior_sigma):
    """A fresh (or reset) estimator: the prior's contact, the prior's standard deviations
    (ln F_m and ln l/K at ``prior_sigma``, uncorrelated; R_r at ``rr_prior_sigma`` of
    the prior's), F_tmax's by the delta method (its log-slope in l/K by a central
    difference here), no fit, no change, no new estimate to take."""
    e = SoilEstimator(V, PRIOR, prior_sigma=prior_sigma, rr_prior_sigma=rr_prior_sigma,
                      window_s=0.01)
    c0 = contact_of(PRIOR, V)

    def check() -> None:
        c, u = e.contact, e.uncertainty
        assert (c.F_m, c.l_over_K, c.R_r) == pytest.approx((c0.F_m, c0.l_over_K, c0.R_r),
                                                           rel=1e-12)
        assert u.F_m_rel == pytest.approx(prior_sigma, rel=1e-12)
        assert u.l_over_K_rel == pytest.approx(prior_sigma, rel=1e-12)
        assert u.corr == 0.0
        assert u.R_r == pytest.approx(rr_prior_sigma * c0.R_r, rel=1e-12)
        slope = _log_slope_in_l_over_K(c0)
        want = c0.F_tmax * prior_sigma * math.sqrt(1.0 + slope * slope)
        assert u.F_tmax == pytest.approx(want, rel=1e-6)
        assert (e.solves, e.changes, e.windows) == (0, 0, 0)
        assert e.take_new() is False

    check()
    # The forgetting per window, exp(-window_s / forget_s) in (0, 1): the arrival cost's
    # information decays with the documented time constant (a factor above 1 would add
    # information instead).
    from qprover.estimation.kernels import EstPrm

    assert e._prm[EstPrm.FORGET] == pytest.approx(math.exp(-0.01 / 2.0), rel=1e-15)
    # docs/estimation.md, Validity: the clip of every estimate
    Fn = V.normal_load
    assert e.bounds["F_m"] == pytest.approx((0.02 * Fn, 5.0 * Fn), rel=1e-15)
    assert e.bounds["l_over_K"] == (0.05, 200.0)
    for k in range(100):  # ten windows of driving at a slip: refits
        w = 12.0 + 2.0 * math.sin(60.0 * k * 1e-3)  # slips that vary: a correlated fit
        e.update(k * 1e-3, meas(w=(w, w, w, w), t=k * 1e-3), np.full(4, 2.0))
    assert e.solves > 0
    assert e.take_new() is True and e.take_new() is False  # once per change
    # After the fit: F_tmax's spread is the delta method over the reported spreads and
    # correlation of (ln F_m, ln l/K), whatever their values now.
    c, u = e.contact, e.uncertainty
    assert u.corr != 0.0
    slope = _log_slope_in_l_over_K(c)
    sa, sb, rho = u.F_m_rel, u.l_over_K_rel, u.corr
    var = sa * sa + 2.0 * slope * rho * sa * sb + slope * slope * sb * sb
    assert u.F_tmax == pytest.approx(c.F_tmax * math.sqrt(var), rel=1e-6)
    e.reset()
    check()


_finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(_finite, _finite, _finite, st.lists(_finite, min_size=8, max_size=8)),
                min_size=20, max_size=80),
       st.integers(1, 4))
def test_never_an_invalid_soil_under_bad_measurements(samples, window_steps):
    e = SoilEstimator(V, PRIOR, window_s=window_steps * 1e-3, horizon_s=0.02)
    for k, (vx, vy, r, wt) in enumerate(samples):
        e.update(k * 1e-3, meas(vx=vx, vy=vy, r=r, w=wt[:4], t=k * 1e-3), np.array(wt[4:]))
        c = e.contact
        lo, hi = e.bounds["F_m"]
        assert lo * (1 - 1e-12) <= c.F_m <= hi * (1 + 1e-12)
        assert e.bounds["R_r"][0] * (1 - 1e-12) <= c.R_r <= e.bounds["R_r"][1] * (1 + 1e-12)
    soil = e.soil
    assert isinstance(soil, Soil)
    p = ContactModel(soil, V.wheel).patch(V.normal_load)  # the soil carries the wheel
    assert 0.0 < p.z < V.radius and p.F_tmax > 0.0 and math.isfinite(p.R_r)
    u = e.uncertainty
    assert all(math.isfinite(x) and x >= 0.0 for x in (u.F_m_rel, u.l_over_K_rel, u.R_r,
                                                       u.F_tmax))


# ---------------------------------------------------------------------------------------
# Recovery in closed loop: without noise (tight), with noise (over seeds), the oracle
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def clean_run():
    sc = load_scenario("straight-soil-mismatch", ["duration_s=4.0"])
    return run_scenario(sc, "adaptive/qp")



def test_recovers_the_contact_in_a_turn_without_noise():
    """On a 1 m circle at 1 m/s the body equation's r v_y term (the centripetal part of
    the forward equation) is not small: the estimate must still be exact to 0.5 %
    (measured: about 1e-4)."""
    sc = load_scenario("circle", ["duration_s=5.0", 'terrain.soil.preset="rubicon-sandy-loam"',
                                  'estimate.preset="paper-dry-sand"', "reference.radius=1.0"])
    err = run_scenario(sc, "adaptive/qp").estimation["soil_estimate_error"]
    assert max(abs(v) for v in err.values()) < 0.005, err


def test_recovers_the_contact_without_noise(clean_run):
    truth = contact_of(get_preset(TRUTH), V)
    err = clean_run.estimation["soil_estimate_error"]
    assert max(abs(v) for v in err.values()) < 0.01, err
    est = Contact(clean_run["ctrl_est_F_m"][-1], clean_run["ctrl_est_l_over_K"][-1],
                  clean_run["ctrl_est_R_r"][-1])
    assert est.F_m == pytest.approx(truth.F_m, rel=0.02)
    assert est.l_over_K == pytest.approx(truth.l_over_K, rel=0.02)
    assert est.R_r == pytest.approx(truth.R_r, rel=0.005)


def test_the_offline_fit_is_an_oracle_without_noise(clean_run):
    truth = contact_of(get_preset(TRUTH), V)
    fit = fit_log(clean_run, V, PRIOR)
    assert fit.samples > 100
    assert fit.contact.R_r == pytest.approx(truth.R_r, rel=0.005)
    for s in (0.1, 0.2, 0.4, 0.6, 0.8):
        assert fit.contact.traction(s) == pytest.approx(truth.traction(s), rel=0.01)
    assert np.all(np.isfinite(fit.covariance))
    assert fit.soil == soil_from_contact(PRIOR, V, fit.contact)


def _resting_log(n: int = 200) -> dict[str, np.ndarray]:
    """A log of a rover at rest: every column the fit reads, all zero but the time."""
    log = {"t": np.arange(n) * 1e-3}
    for c in ("meas_vx", "meas_vy", "meas_yaw_rate", *(f"meas_omega_{i}" for i in range(1, 5)),
              *(f"torque_{i}" for i in range(1, 5))):
        log[c] = np.zeros(n)
    return log


def test_the_offline_fit_of_a_log_without_excitation_returns_the_prior() -> None:
    """No window is excited: no fit (``cost`` NaN, as documented), the prior's F_m and
    l/K, and the prior's R_r with the prior's spread."""
    fit = fit_log(_resting_log(), V, PRIOR)
    c0 = contact_of(PRIOR, V)
    assert fit.samples == 0 and math.isnan(fit.cost)
    assert (fit.contact.F_m, fit.contact.l_over_K) == (c0.F_m, c0.l_over_K)
    assert fit.contact.R_r == pytest.approx(c0.R_r, rel=1e-12)
    sigma = SoilEstimator(V, PRIOR).prior_sigma
    assert fit.R_r_std == pytest.approx(sigma * c0.R_r, rel=1e-12)
    assert np.array_equal(fit.covariance, np.diag([sigma**2, sigma**2]))
    # at another prior spread than the default 2 (where sigma^2 = 2 sigma)
    other = fit_log(_resting_log(), V, PRIOR, prior_sigma=0.5)
    assert np.array_equal(other.covariance, np.diag([0.25, 0.25]))
    assert other.R_r_std == pytest.approx(0.5 * c0.R_r, rel=1e-12)
    assert fit.soil == soil_from_contact(PRIOR, V, fit.contact)


@pytest.mark.parametrize(("column", "row", "value", "message"), [
    ("torque_3", 5, math.nan, r"'torque_3' is nan at row 5: expected finite"),
    ("meas_vx", 17, math.inf, r"'meas_vx' is inf at row 17"),
    ("t", 9, 0.008, r"'t' goes from 0.008 to 0.008 s at row 9: expected strictly increasing"),
])
def test_the_offline_fit_names_a_bad_value(column: str, row: int, value: float,
                                           message: str) -> None:
    log = _resting_log()
    log[column][row] = value
    with pytest.raises(ParameterError, match=message):
        fit_log(log, V, PRIOR)


def test_the_offline_fit_names_a_missing_or_misshapen_column() -> None:
    log = _resting_log()
    del log["meas_omega_2"]
    with pytest.raises(ParameterError, match="no column 'meas_omega_2'"):
        fit_log(log, V, PRIOR)
    log = _resting_log()
    log["torque_1"] = np.zeros(150)
    with pytest.raises(ParameterError, match=r"'torque_1' has shape \(150,\): expected \(200,\)"):
        fit_log(log, V, PRIOR)
    log = _resting_log()
    log["meas_vy"] = ["a"] * 200
    with pytest.raises(ParameterError, match="'meas_vy' is not numeric"):
        fit_log(log, V, PRIOR)
    with pytest.raises(ParameterError, match="fewer than two rows"):
        fit_log(_resting_log(1), V, PRIOR)


_STEADY_SLIPS = np.array([0.05, 0.12, 0.25, 0.45])


def _steady_log(slips: np.ndarray, n: int = 1001, error: np.ndarray | None = None,
                u: float = 1.0, rate: float = 1000.0) -> tuple[dict[str, np.ndarray],
                                                              np.ndarray]:
    """A rover at a steady ``u`` [m/s] with its wheels at fixed slips and torques
    R (F_t(s_i) + error_i) of the TRUTH contact: each window's traction is
    F_t(s_i) + error_i exactly, whatever the windows' alignment. Returns the log and
    the tractions F_t(s_i) + error_i [N]."""
    truth = contact_of(get_preset(TRUTH), V)
    F = np.array([janosi_traction(float(s), truth.F_m, truth.l_over_K)[0] for s in slips])
    if error is not None:
        F = F + error
    R = V.radius
    omega = u / (R * (1.0 - slips))  # Eq. 1, driving: s = 1 - v / (R omega)
    log = {"t": np.arange(n) / rate, "meas_vx": np.full(n, u), "meas_vy": np.zeros(n),
           "meas_yaw_rate": np.zeros(n)}
    for i in range(4):
        log[f"meas_omega_{i + 1}"] = np.full(n, omega[i])
        log[f"torque_{i + 1}"] = np.full(n, R * F[i])
    return log, F


def _hand_weights(slips: np.ndarray, u: float = 1.0, rate: float = 1000.0) -> np.ndarray:
    """docs/estimation.md's sample weights, 1 / (var_y + (slope sigma_s)^2), with the
    slope of Eq. 5 at the prior, for 50 ms windows."""
    est = SoilEstimator(V, PRIOR)
    R, J, T = V.radius, V.J, 0.05
    sv, sw, sm = est.doppler_sigma, est.encoder_sigma, est.model_sigma
    c0 = est.prior_contact
    slope0 = np.array([janosi_traction(float(s), c0.F_m, c0.l_over_K)[1] for s in slips])
    sig_s = math.hypot(sv, R * sw) / (u / (1.0 - slips)) / math.sqrt(T * rate)
    return 1.0 / (2 * (J * sw / (R * T)) ** 2 + sm**2 + (slope0 * sig_s) ** 2)


def _traction_jacobian(slips: np.ndarray, F_m: float, l_over_K: float) -> np.ndarray:
    """dF_t(s_i) / d(ln F_m, ln l/K), by central differences of Eq. 5."""
    def f(a: float, b: float) -> np.ndarray:
        return np.array([janosi_traction(float(s), math.exp(a), math.exp(b))[0]
                         for s in slips])
    a, b, h = math.log(F_m), math.log(l_over_K), 1e-6
    return np.column_stack([(f(a + h, b) - f(a - h, b)) / (2 * h),
                            (f(a, b + h) - f(a, b - h)) / (2 * h)])


def test_the_offline_fit_of_a_steady_log_by_hand() -> None:
    """Exact tractions: the fit returns the contact, R_r = mean F_t (the body equation
    with du = 0), and the covariances of the hand derivation: R_r's from the telescoped
    Doppler end points, the encoders and the model noise (docs/estimation.md);
    (ln F_m, ln l/K)'s as inv(J^T W J) with the weights at the prior's slope."""
    truth = contact_of(get_preset(TRUTH), V)
    log, F = _steady_log(_STEADY_SLIPS)
    fit = fit_log(log, V, PRIOR)
    windows = fit.samples // 4
    assert fit.samples == 4 * windows and windows >= 19
    assert fit.contact.F_m == pytest.approx(truth.F_m, rel=1e-7)
    assert fit.contact.l_over_K == pytest.approx(truth.l_over_K, rel=1e-7)
    assert fit.contact.R_r == pytest.approx(F.mean(), rel=1e-9)
    assert fit.cost == pytest.approx(0.0, abs=1e-12)
    est = SoilEstimator(V, PRIOR)
    T, M, J, R = 0.05, V.total_mass, V.J, V.radius
    sv, sw, sm = est.doppler_sigma, est.encoder_sigma, est.model_sigma
    var_yb = 2 * (M * sv) ** 2 + 8 * (J * sw / R) ** 2 + 4 * sm**2 * windows * T**2
    den = windows * T  # sum of sb^2 / T with sb = T (moving forward throughout)
    assert fit.R_r_std == pytest.approx(math.sqrt(var_yb / (16 * den**2)), rel=1e-6)
    jac = _traction_jacobian(_STEADY_SLIPS, truth.F_m, truth.l_over_K)
    info = windows * jac.T @ (_hand_weights(_STEADY_SLIPS)[:, None] * jac)
    assert fit.covariance == pytest.approx(np.linalg.inv(info), rel=1e-4)


def test_the_offline_fit_scales_its_covariance_by_the_misfit() -> None:
    """Tractions off Eq. 5 by a fixed error per wheel: the fit is the weighted least
    squares optimum (zero gradient), its cost half the weighted sum of squares, and its
    covariance inv(J^T W J) times chi^2 per degree of freedom (2 cost / (N - 2) > 1)."""
    error = np.array([0.8, -0.6, 0.5, -0.7])
    log, y = _steady_log(_STEADY_SLIPS, error=error)
    fit = fit_log(log, V, PRIOR)
    windows = fit.samples // 4
    w = _hand_weights(_STEADY_SLIPS)
    c = fit.contact
    r = y - np.array([janosi_traction(float(s), c.F_m, c.l_over_K)[0] for s in _STEADY_SLIPS])
    assert fit.cost == pytest.approx(0.5 * windows * float(np.sum(w * r**2)), rel=1e-6)
    jac = _traction_jacobian(_STEADY_SLIPS, c.F_m, c.l_over_K)
    size = np.abs(jac).T @ np.abs(w * r)  # the gradient's terms, added without sign
    assert np.all(np.abs(jac.T @ (w * r)) <= 1e-7 * size)  # the optimum
    scale = 2 * fit.cost / (fit.samples - 2)
    assert scale > 1.5
    info = windows * jac.T @ (w[:, None] * jac)
    assert fit.covariance == pytest.approx(np.linalg.inv(info) * scale, rel=1e-4)
    assert fit.contact.R_r == pytest.approx(y.mean(), rel=1e-9)


@pytest.mark.parametrize("pw", [100.0, 1e-4])
def test_the_offline_fit_with_a_prior_minimises_the_documented_cost(pw: float) -> None:
    """``prior_weight`` w adds w / prior_sigma^2 |p - p0|^2 to the weighted squares
    (p = (ln F_m, ln l/K), p0 the prior's): the fit moves from the data's optimum
    towards the prior and is the minimum of that cost (scipy's Nelder-Mead from the
    truth, an independent minimiser)."""
    from scipy.optimize import minimize

    log, y = _steady_log(_STEADY_SLIPS)
    est = SoilEstimator(V, PRIOR)
    c0 = est.prior_contact
    p0 = np.array([math.log(c0.F_m), math.log(c0.l_over_K)])
    fit = fit_log(log, V, PRIOR, prior_weight=pw)
    windows = fit.samples // 4
    w = _hand_weights(_STEADY_SLIPS)

    def cost(p: np.ndarray) -> float:
        f = np.array([janosi_traction(float(s), math.exp(p[0]), math.exp(p[1]))[0]
                      for s in _STEADY_SLIPS])
        prior = pw / est.prior_sigma**2 * float(np.sum((p - p0) ** 2))
        return 0.5 * (windows * float(np.sum(w * (y - f) ** 2)) + prior)

    truth = contact_of(get_preset(TRUTH), V)
    ref = minimize(cost, [math.log(truth.F_m), math.log(truth.l_over_K)],
                   method="Nelder-Mead", options=dict(xatol=1e-10, fatol=1e-14,
                                                      maxiter=20000))
    got = np.array([math.log(fit.contact.F_m), math.log(fit.contact.l_over_K)])
    assert got == pytest.approx(ref.x, abs=1e-6)
    assert fit.cost == pytest.approx(ref.fun, rel=1e-6)
    assert fit.cost > 1e-6  # the prior's term: the data alone are fitted exactly
    if pw > 1.0:  # the prior moved it: off the truth by more than the tolerance above
        assert abs(got[0] - math.log(truth.F_m)) + abs(got[1] - math.log(truth.l_over_K)) > 1e-3


def test_the_offline_fit_fits_three_samples_and_a_two_row_log() -> None:
    """Three excited (window, wheel) samples are enough for the two parameters; a
    two-row log is accepted (no window closes: the prior, with its spread)."""
    slips = np.array([0.05, 0.12, 0.25, 0.0])  # the fourth wheel is not excited
    fit = fit_log(_steady_log(slips, n=51)[0], V, PRIOR)
    assert fit.samples == 3 and math.isfinite(fit.cost)
    truth = contact_of(get_preset(TRUTH), V)
    assert fit.contact.F_m == pytest.approx(truth.F_m, rel=1e-6)
    few = fit_log(_steady_log(_STEADY_SLIPS, n=2)[0], V, PRIOR)
    assert few.samples == 0 and math.isnan(few.cost)


def test_recovers_the_contact_with_noise_over_seeds():
    errs = []
    for seed in (11, 12, 13):
        sc = load_scenario("straight-soil-mismatch",
                           ["duration_s=4.0", f"seed={seed}", *NOISE])
        r = run_scenario(sc, "adaptive/qp")
        errs.append([abs(v) for v in r.estimation["soil_estimate_error"].values()])
    errs = np.array(errs)
    assert np.all(errs < 0.10), errs
    assert errs.mean() < 0.04, errs
