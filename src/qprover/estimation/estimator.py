"""The online soil estimator: a moving-horizon fit of the contact the controller uses.

Inputs at every control step (``docs/estimation.md``):

* the four commanded torques Gamma_i [N m] (for the coming period);
* the encoders omega_i [rad/s], the Doppler ground velocity (vx, vy) [m/s] and the
  gyro r [rad/s], all as a :class:`~qprover.measurement.Measurement`.

The loads are the vehicle model's static load (Eq. 21); no sinkage is measured.

Over windows of ``window_s`` (50 ms by default) it integrates

* each wheel's spin equation, ``int F_t dt = (int Gamma dt - J (omega_end -
  omega_start)) / R``, against the window's mean measured slip, so the encoders are
  never differentiated;
* the body's forward equation, ``M (u_end - u_start - int r vy dt) = int sum F_t dt -
  4 R_r int sigma dt`` (sigma the travel side of R_r), whose Doppler noise telescopes
  over consecutive windows.

At each window's close it refits, over the last ``horizon_s`` of stored windows, the
three quantities the data identify: F_m and l/K of Eq. 5 (damped Gauss-Newton in their
logarithms, warm-started, prior as a regulariser) and R_r (linear least squares with the
prior). A window without excitation (every wheel slower than ``v_min`` or below
``s_min`` of slip, and the rover at rest) is not stored, so the estimate freezes rather
than drifts; the finite horizon forgets an old soil after a patch boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..measurement import Measurement
from ..terramechanics import SLIP_SPEED_FLOOR, ContactPatch, Soil
from ..validation import check_range
from ..vehicle import VehicleParams
from . import kernels
from .kernels import EstAcc, EstPrm
from .mapping import Contact, contact_of, patch_from_contact, rr_bounds, soil_from_contact

__all__ = ["SoilEstimator", "SoilUncertainty"]

_F64 = np.dtype(np.float64)


@dataclass(frozen=True)
class SoilUncertainty:
    """The estimate's uncertainty (one standard deviation).

    Attributes
    ----------
    F_m_rel, l_over_K_rel : float
        Relative standard deviations of F_m and l/K (those of their logarithms).
    corr : float
        Correlation of ln F_m and ln l/K.
    R_r : float
        Standard deviation of R_r [N].
    F_tmax : float
        Standard deviation of F_tmax [N] (delta method).
    held : dict
        The quantities held at the prior and the prior's relative standard deviation
        (``n``, ``k_c/k_phi``, ``c/tan(phi)``).
    """

    F_m_rel: float
    l_over_K_rel: float
    corr: float
    R_r: float
    F_tmax: float
    held: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"F_m_rel": self.F_m_rel, "l_over_K_rel": self.l_over_K_rel,
                "corr": self.corr, "R_r": self.R_r, "F_tmax": self.F_tmax,
                "held": dict(self.held)}


class SoilEstimator:
    """Online estimate of the soil under the rover (``docs/estimation.md``).

    Parameters
    ----------
    vehicle : VehicleParams
        The rover: wheel radius and inertia, total mass, wheel positions, Eq. 21 load.
    prior : Soil
        The prior (a scenario's ``[estimate]``): the starting estimate, the regulariser,
        and the values of what the data cannot identify.
    rate_hz : float
        Rate of :meth:`update` [Hz] (the control rate, default 1 kHz).
    window_s : float
        Length of an integration window [s] (default 0.05).
    horizon_s : float
        Data kept for the fit [s] (default 1.5): the forgetting of a moving horizon.
    v_min : float
        Least wheel speed [m/s] for a window's traction sample (default 0.1).
    s_min : float
        Least |mean slip| [-] for a traction sample (default 0.01).
    encoder_sigma, doppler_sigma : float
        Noise levels [rad/s], [m/s] that weight the samples (defaults 0.05, 0.02).
    model_sigma : float
        Model noise of a window's mean traction [N] (default 0.2).
    prior_sigma : float
        Standard deviation of the prior's ln F_m and ln l/K (default 2: a weak
        regulariser; a tighter prior pulls the unexcited direction back to it).
    rr_prior_sigma : float
        Relative standard deviation of the prior's R_r (default 0.5).
    held_sigma : float
        Relative standard deviation reported for what is held at the prior (default 0.5).
    iterations : int
        Gauss-Newton iterations per fit (default 6).
    change_chi : float
        Change detection: when the fit's chi^2 per degree of freedom exceeds this
        (default 4), the horizon contradicts the arrival cost (a soil boundary), which is
        then forgotten and the horizon refitted alone.
    forget_s : float
        Time constant [s] of the directional forgetting of the arrival cost (the
        windows that left the horizon), default 2: information is forgotten only along
        the direction the current data excite.
    frozen : bool
        Never update: the estimate stays at the prior (default False).

    Raises
    ------
    ParameterError
        For an invalid option, and from :meth:`update` for a non-finite measurement or
        torque, or torques that are not four numbers.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        prior: Soil,
        *,
        rate_hz: float = 1000.0,
        window_s: float = 0.05,
        horizon_s: float = 1.5,
        v_min: float = 0.1,
        s_min: float = 0.01,
        encoder_sigma: float = 0.05,
        doppler_sigma: float = 0.02,
        model_sigma: float = 0.2,
        prior_sigma: float = 2.0,
        rr_prior_sigma: float = 0.5,
        held_sigma: float = 0.5,
        iterations: int = 6,
        forget_s: float = 2.0,
        change_chi: float = 4.0,
        frozen: bool = False,
    ) -> None:
        o = "SoilEstimator"
        if not isinstance(vehicle, VehicleParams):
            raise ParameterError(f"vehicle = {vehicle!r}: expected a VehicleParams")
        if not isinstance(prior, Soil):
            raise ParameterError(f"prior = {prior!r}: expected a qprover.terramechanics.Soil")
        self.vehicle = vehicle
        self.prior = prior
        self.rate_hz = check_range(o, "rate_hz", rate_hz, gt=0.0, le=1e6, unit="Hz")
        Tc = 1.0 / self.rate_hz
        self.window_s = check_range(o, "window_s", window_s, ge=Tc, le=10.0, unit="s")
        self.horizon_s = check_range(o, "horizon_s", horizon_s, ge=self.window_s, le=600.0,
                                     unit="s")
        self.v_min = check_range(o, "v_min", v_min, ge=0.0, unit="m/s")
        self.s_min = check_range(o, "s_min", s_min, ge=0.0, lt=1.0, unit="-")
        self.encoder_sigma = check_range(o, "encoder_sigma", encoder_sigma, ge=0.0,
                                         unit="rad/s")
        self.doppler_sigma = check_range(o, "doppler_sigma", doppler_sigma, ge=0.0, unit="m/s")
        self.model_sigma = check_range(o, "model_sigma", model_sigma, gt=0.0, unit="N")
        self.prior_sigma = check_range(o, "prior_sigma", prior_sigma, gt=0.0, unit="-")
        self.rr_prior_sigma = check_range(o, "rr_prior_sigma", rr_prior_sigma, gt=0.0, unit="-")
        self.held_sigma = check_range(o, "held_sigma", held_sigma, ge=0.0, unit="-")
        self.forget_s = check_range(o, "forget_s", forget_s, gt=0.0, unit="s")
        self.change_chi = check_range(o, "change_chi", change_chi, gt=0.0, unit="-")
        if not isinstance(iterations, int) or isinstance(iterations, bool) or iterations < 1:
            raise ParameterError(f"{o}.iterations = {iterations!r}: expected an integer >= 1")
        self.iterations = iterations
        if not isinstance(frozen, bool):
            raise ParameterError(f"{o}.frozen = {frozen!r}: expected a bool")
        self.frozen = frozen
        c0 = contact_of(prior, vehicle)
        self.prior_contact = c0
        Fn = vehicle.normal_load
        lo, hi = rr_bounds(prior, vehicle)
        self.bounds = {"F_m": (0.02 * Fn, 5.0 * Fn), "l_over_K": (0.05, 200.0), "R_r": (lo, hi)}
        ys = [float(vehicle.wheel_positions[i, 1]) for i in range(4)]
        self._prm = EstPrm.pack(
            tc=Tc, win_n=float(max(1, round(self.window_s / Tc))), r=vehicle.radius,
            j=vehicle.J, m=vehicle.total_mass, floor=SLIP_SPEED_FLOOR, y1=ys[0], y2=ys[1],
            y3=ys[2], y4=ys[3], sign_speed=SLIP_SPEED_FLOOR, v_min=self.v_min,
            s_min=self.s_min, sigma_w=self.encoder_sigma, sigma_v=self.doppler_sigma,
            sigma_model=self.model_sigma, fn=Fn,
            lnfm_lo=math.log(self.bounds["F_m"][0]), lnfm_hi=math.log(self.bounds["F_m"][1]),
            lnlam_lo=math.log(self.bounds["l_over_K"][0]),
            lnlam_hi=math.log(self.bounds["l_over_K"][1]), rr_lo=lo, rr_hi=hi,
            lnfm0=math.log(c0.F_m), lnlam0=math.log(c0.l_over_K), rr0=min(max(c0.R_r, lo), hi),
            sig_lnfm0=self.prior_sigma, sig_lnlam0=self.prior_sigma,
            sig_rr0=max(self.rr_prior_sigma * c0.R_r, 1e-6), lm_iters=float(iterations),
            forget=math.exp(-self.window_s / self.forget_s), change_chi=self.change_chi,
            frozen=1.0 if frozen else 0.0)
        rows = max(1, round(self.horizon_s / self.window_s))
        self._ring = np.zeros((rows, kernels.RING_COLS))
        self._acc = np.zeros(len(EstAcc))
        self._soil_cache: tuple[tuple[float, float, float], Soil] | None = None
        self.reset()

    # -- state ----------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget every window; the estimate returns to the prior."""
        acc = self._acc
        acc[:] = 0.0
        acc[EstAcc.T_PREV] = math.nan
        p = self._prm
        acc[EstAcc.LNFM] = p[EstPrm.LNFM0]
        acc[EstAcc.LNLAM] = p[EstPrm.LNLAM0]
        acc[EstAcc.RR] = p[EstPrm.RR0]
        acc[EstAcc.P11] = p[EstPrm.SIG_LNFM0] ** 2
        acc[EstAcc.P22] = p[EstPrm.SIG_LNLAM0] ** 2
        acc[EstAcc.VRR] = p[EstPrm.SIG_RR0] ** 2
        self._ring[:] = 0.0

    def update(self, t: float, measurement: Measurement, torques: Any) -> bool:
        """Take one control step's measurement and the torques commanded for it.

        Parameters
        ----------
        t : float
            Time [s]; a step that does not follow the previous one by one period starts
            a fresh window.
        measurement : Measurement
            The sensors (encoders, Doppler vx and vy, gyro).
        torques : array of shape (4,)
            The commanded motor torques [N m], wheels 1-4.

        Returns
        -------
        bool
            True when a window closed and the estimate was refitted.

        Raises
        ------
        ParameterError
            For a non-finite value, or torques / wheel speeds that are not four numbers.
        """
        tq = torques
        if type(tq) is not np.ndarray or tq.dtype is not _F64 or tq.shape != (4,):
            tq = _four(tq, "torques")
        w = measurement.wheel_speeds
        if type(w) is not np.ndarray or w.dtype is not _F64 or w.shape != (4,):
            w = _four(w, "measurement.wheel_speeds")
        code = kernels.accumulate(self._prm, self._acc, self._ring, t, measurement.vx,
                                  measurement.vy, measurement.yaw_rate, w, tq)
        if code < 0:
            raise ParameterError(
                f"SoilEstimator.update: non-finite input at t = {t!r}: vx = "
                f"{measurement.vx!r}, vy = {measurement.vy!r}, yaw_rate = "
                f"{measurement.yaw_rate!r}, wheel_speeds = {list(w)!r}, torques = "
                f"{list(tq)!r}: expected finite numbers")
        return code == 1

    def take_new(self) -> bool:
        """True once after each change of the estimate (and clears the flag)."""
        acc = self._acc
        if acc[EstAcc.NEW] != 0.0:
            acc[EstAcc.NEW] = 0.0
            return True
        return False

    # -- the estimate ---------------------------------------------------------------------

    @property
    def contact(self) -> Contact:
        """The estimated contact (F_m, l/K, R_r) at the static load."""
        a = self._acc
        return Contact(F_m=math.exp(a[EstAcc.LNFM]), l_over_K=math.exp(a[EstAcc.LNLAM]),
                       R_r=float(a[EstAcc.RR]))

    @property
    def values(self) -> tuple[float, float, float, float, float]:
        """``(F_m [N], l/K, R_r [N], F_tmax [N], std F_tmax [N])``: the log's columns."""
        c = self.contact
        u = self.uncertainty
        return c.F_m, c.l_over_K, c.R_r, c.F_tmax, u.F_tmax

    @property
    def soil(self) -> Soil:
        """The current estimate as a valid :class:`Soil` (``mapping.soil_from_contact``)."""
        c = self.contact
        key = (c.F_m, c.l_over_K, c.R_r)
        cached = self._soil_cache
        if cached is not None and cached[0] == key:
            return cached[1]
        soil = soil_from_contact(self.prior, self.vehicle, c)
        self._soil_cache = (key, soil)
        return soil

    def patch(self) -> ContactPatch:
        """The estimated :class:`ContactPatch` at the static load."""
        return patch_from_contact(self.soil, self.vehicle, self.contact)

    @property
    def uncertainty(self) -> SoilUncertainty:
        """One standard deviation of the estimate (see :class:`SoilUncertainty`)."""
        a = self._acc
        p11, p12, p22 = float(a[EstAcc.P11]), float(a[EstAcc.P12]), float(a[EstAcc.P22])
        c = self.contact
        from ..physics import janosi_traction

        # F_tmax = F_m g(l/K): janosi_traction(1, 1, l/K) returns g and dF_t/ds at s = 1,
        # which is (l/K) g'(l/K), so their ratio is d ln F_tmax / d ln(l/K).
        g, gd = janosi_traction(1.0, 1.0, c.l_over_K)
        e = gd / g if g > 0.0 else 0.0
        var_ln = max(p11 + 2.0 * e * p12 + e * e * p22, 0.0)
        h = self.held_sigma
        return SoilUncertainty(
            F_m_rel=math.sqrt(max(p11, 0.0)), l_over_K_rel=math.sqrt(max(p22, 0.0)),
            corr=p12 / math.sqrt(p11 * p22) if p11 > 0.0 and p22 > 0.0 else 0.0,
            R_r=math.sqrt(max(float(a[EstAcc.VRR]), 0.0)),
            F_tmax=c.F_tmax * math.sqrt(var_ln),
            held={"n": h, "k_c/k_phi": h, "c/tan(phi)": h})

    @property
    def solves(self) -> int:
        """Fits done since the last reset."""
        return int(self._acc[EstAcc.SOLVES])

    @property
    def changes(self) -> int:
        """Soil changes detected since the last reset."""
        return int(self._acc[EstAcc.CHANGES])

    @property
    def windows(self) -> int:
        """Windows in the horizon."""
        return int(self._acc[EstAcc.COUNT])

    def kernel_args(self) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64]]:
        """``(prm, acc, ring)`` of :func:`~qprover.estimation.kernels.accumulate`: the
        constants (:class:`~qprover.estimation.kernels.EstPrm`), the state
        (:class:`~qprover.estimation.kernels.EstAcc`) and the windows
        (:class:`~qprover.estimation.kernels.RingCol`), updated in place by a caller
        that samples through the kernel (a stack's fused period)."""
        return self._prm, self._acc, self._ring

    def body_fit(self) -> tuple[float, float] | None:
        """R_r from the body equation of the windows in the horizon alone (no prior):
        ``(R_r [N], its variance [N^2])``, or None when no window moved.

        The same least squares as the online fit's data term
        (:func:`~qprover.estimation.kernels.body_fit`)."""
        moving, r_r, var = kernels.body_fit(self._prm, self._ring, self.windows)
        return (r_r, var) if moving else None

    def traction_samples(
        self, F_m: float, l_over_K: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """The traction samples of the windows in the horizon, as the online fit uses
        them: ``(traction [N], slip [-], weight [1/N^2])``, one per excited
        (window, wheel), the slip noise weighted through the slope of Eq. 5 at
        (``F_m`` [N], ``l_over_K``) (:func:`~qprover.estimation.kernels.traction_samples`)."""
        n = 4 * self.windows
        y, s, w = np.empty(n), np.empty(n), np.empty(n)
        nd = kernels.traction_samples(self._prm, self._ring, self.windows, float(F_m),
                                      float(l_over_K), y, s, w)
        return y[:nd], s[:nd], w[:nd]

    def __repr__(self) -> str:
        c = self.contact
        return (f"SoilEstimator(F_m={c.F_m:.4g} N, l_over_K={c.l_over_K:.4g}, "
                f"R_r={c.R_r:.4g} N, windows={self.windows})")


def _four(x: Any, what: str) -> NDArray[np.float64]:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"SoilEstimator.update: {what} = {x!r}: expected four "
                             "numbers") from None
    if a.shape != (4,):
        raise ParameterError(f"SoilEstimator.update: {what} has shape {a.shape}: expected "
                             "(4,), wheels 1-4")
    return np.ascontiguousarray(a)
