"""Offline batch fit of a whole log: the estimator's oracle, and a tool for logs.

:func:`fit_log` integrates the log into the same windows as the online
:class:`~qprover.estimation.SoilEstimator` (one horizon covering the whole log), then
fits (ln F_m, ln l/K) with :func:`scipy.optimize.least_squares` (trust-region
reflective, bounded, no prior unless ``prior_weight`` > 0) and R_r by linear least squares
on the body equation. The samples, their weights and the body equation's least squares
are the online estimator's own (:meth:`SoilEstimator.traction_samples`,
:meth:`SoilEstimator.body_fit`): only the solver and the prior differ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from ..errors import ParameterError
from ..measurement import Measurement
from ..physics import janosi_traction
from ..terramechanics import Soil
from ..vehicle import VehicleParams
from .estimator import SoilEstimator
from .mapping import Contact, soil_from_contact

__all__ = ["FitResult", "fit_log"]


@dataclass(frozen=True)
class FitResult:
    """The batch fit of a log.

    Attributes
    ----------
    contact : Contact
        F_m [N], l/K and R_r [N] at the static load.
    soil : Soil
        The soil that has that contact, the rest held at the prior.
    covariance : ndarray (2, 2)
        Covariance of (ln F_m, ln l/K).
    R_r_std : float
        Standard deviation of R_r [N] from the data alone: the Doppler end points,
        the encoders and the model noise, as in the online fit (the prior's, when no
        window moved).
    samples : int
        Traction samples (wheel-windows) fitted.
    cost : float
        Final weighted cost (half the sum of squares); NaN when no fit was made (fewer
        than 3 traction samples: F_m and l/K are then the prior's, ``samples`` says
        how many there were).
    """

    contact: Contact
    soil: Soil
    covariance: NDArray[np.float64]
    R_r_std: float
    samples: int
    cost: float


def _column(log: Any, name: str, n: int | None = None) -> NDArray[np.float64]:
    """The column ``name`` as floats: finite, one-dimensional, of ``n`` rows if given."""
    try:
        col = np.asarray(log[name], dtype=float)
    except (KeyError, IndexError):
        raise ParameterError(f"fit_log: the log has no column {name!r}") from None
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"fit_log: column {name!r} is not numeric ({exc})") from None
    if col.ndim != 1 or (n is not None and col.size != n):
        raise ParameterError(f"fit_log: column {name!r} has shape {col.shape}: expected "
                             f"({n if n is not None else 'n'},), one value per row")
    bad = np.flatnonzero(~np.isfinite(col))
    if bad.size:
        raise ParameterError(f"fit_log: column {name!r} is {col[bad[0]]} at row "
                             f"{int(bad[0])}: expected finite values")
    return col


def fit_log(
    log: Any,
    vehicle: VehicleParams,
    prior: Soil,
    *,
    prior_weight: float = 0.0,
    **options: Any,
) -> FitResult:
    """Fit the contact to a whole closed-loop log.

    Parameters
    ----------
    log : RunResult, pandas.DataFrame or mapping of columns
        With the columns ``t``, ``meas_vx``, ``meas_vy``, ``meas_yaw_rate``,
        ``meas_omega_1..4`` and ``torque_1..4`` (a ``planar_sim`` log).
    vehicle : VehicleParams
        The rover.
    prior : Soil
        The starting point and what is held (n, ratios).
    prior_weight : float
        Weight of the prior's regulariser relative to the online estimator's (0: none).
    **options
        Options of :class:`SoilEstimator` for the windowing and the weights
        (``window_s``, ``v_min``, ``s_min``, noise levels).

    Returns
    -------
    FitResult
    """
    t = _column(log, "t")
    n = t.size
    if n < 2:
        raise ParameterError("fit_log: the log has fewer than two rows")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0])
        raise ParameterError(f"fit_log: column 't' goes from {t[k]} to {t[k + 1]} s at row "
                             f"{k + 1}: expected strictly increasing times")
    vx, vy, r = (_column(log, c, n) for c in ("meas_vx", "meas_vy", "meas_yaw_rate"))
    w = np.column_stack([_column(log, f"meas_omega_{i}", n) for i in range(1, 5)])
    tq = np.column_stack([_column(log, f"torque_{i}", n) for i in range(1, 5)])
    rate = 1.0 / float(np.median(steps))
    window = float(options.get("window_s", 0.05))
    horizon = (t[-1] - t[0]) + 2.0 * window
    est = SoilEstimator(vehicle, prior, rate_hz=rate, horizon_s=max(horizon, window),
                        frozen=True, **options)
    for k in range(n):
        m = Measurement(t=float(t[k]), x=0.0, y=0.0, psi=0.0, vx=float(vx[k]),
                        vy=float(vy[k]), yaw_rate=float(r[k]), wheel_speeds=w[k])
        est.update(float(t[k]), m, np.ascontiguousarray(tq[k]))
    c0 = est.prior_contact
    body = est.body_fit()  # R_r: linear least squares on the body equation
    if body is not None:
        R_r, R_r_std = body[0], math.sqrt(body[1])
    else:
        R_r, R_r_std = c0.R_r, est.prior_sigma * c0.R_r
    lo, hi = est.bounds["R_r"]
    R_r = min(max(R_r, lo), hi)
    # traction: every excited (window, wheel), weighted through the slope at the prior
    y, s, weight = est.traction_samples(c0.F_m, c0.l_over_K)
    sw = np.sqrt(weight)
    if s.size < 3:
        soil = soil_from_contact(prior, vehicle, Contact(c0.F_m, c0.l_over_K, R_r))
        return FitResult(Contact(c0.F_m, c0.l_over_K, R_r), soil,
                         np.diag([est.prior_sigma ** 2] * 2), R_r_std, int(s.size), math.nan)
    p0 = np.array([math.log(c0.F_m), math.log(c0.l_over_K)])
    pw = math.sqrt(prior_weight) / est.prior_sigma

    def model(p: NDArray[np.float64]) -> NDArray[np.float64]:
        fm, lam = math.exp(p[0]), math.exp(p[1])
        return np.array([janosi_traction(float(si), fm, lam)[0] for si in s])  # Eq. 5

    def resid(p: NDArray[np.float64]) -> NDArray[np.float64]:
        out = (y - model(p)) * sw
        if pw > 0.0:
            out = np.concatenate([out, pw * (p - p0)])
        return out

    lb = [math.log(est.bounds["F_m"][0]), math.log(est.bounds["l_over_K"][0])]
    ub = [math.log(est.bounds["F_m"][1]), math.log(est.bounds["l_over_K"][1])]
    sol = least_squares(resid, np.clip(p0, lb, ub), bounds=(lb, ub), method="trf",
                        x_scale=1.0, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    Jm = sol.jac
    dof = max(s.size - 2, 1)
    scale = max(1.0, 2.0 * sol.cost / dof)
    try:
        cov = np.linalg.inv(Jm.T @ Jm) * scale
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), math.inf)
    contact = Contact(F_m=math.exp(sol.x[0]), l_over_K=math.exp(sol.x[1]), R_r=R_r)
    return FitResult(contact=contact, soil=soil_from_contact(prior, vehicle, contact),
                     covariance=cov, R_r_std=R_r_std, samples=int(s.size),
                     cost=float(sol.cost))
