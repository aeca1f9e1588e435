"""Adaptive stacks ``adaptive/<allocator>``: the model-based stack on the estimated soil.

The stack is :class:`~qprover.control.model_based.ModelBasedStack` whose soil follows a
:class:`~qprover.estimation.SoilEstimator` online. It starts from its ``soil`` (a
scenario's ``[estimate]``) as the estimator's prior; after each control step it hands
the estimator the measurement and the torques it commanded, and, at most every
``1 / rebuild_hz`` seconds when the estimate has moved, rebuilds its contact from the
estimate in place:

* the drawbar-pull bounds (F_tmax, R_r) of the traction control;
* the force-to-slip inversion (the Hermite :class:`~qprover.control.traction.SlipTable`,
  refilled by a compiled kernel) and the R_r of Eq. 3;
* the lateral estimate (mu_ls F_n, d_ls, the relaxation length l);
* the slip PI's traction term (F_m, l/K).

Optional persistent excitation (``excitation`` > 0, off by default): cruising at one
slip excites only one direction of (F_m, l/K) (``docs/estimation.md``,
*Identifiability*). The stack can then shift a drawbar pull ``d`` from the rear wheel of
each side to the front one, ``d = excitation * F_cap * sign(sin(2 pi t / period))``
(F_cap the traction bound), clipped to the bounds. Front and rear wheels of a side have
the same y, so the wrench (F_X, M_psi) is unchanged; the wheels visit two slips and the
curve's shape becomes identifiable. Only while the rover moves (|vx| > 0.2 m/s) and the
estimator is not frozen.

It uses the estimate's mean, not a confidence bound: the bounds are the estimated
F_tmax (``docs/estimation.md`` says why). With ``estimator_options={"frozen": True}``
the estimate stays at the prior and the stack is the model-based stack, step for step
(tested).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import allocation
from ..allocation.base import make_result
from ..errors import ParameterError
from ..estimation import SoilEstimator
from ..estimation.kernels import slip_table_knots
from ..estimation.mapping import patch_from_contact
from ..measurement import Measurement
from ..terramechanics import Soil
from ..trajectory.base import Reference
from ..validation import check_range
from ..vehicle import VehicleParams
from . import kernels
from .model_based import ModelBasedStack

__all__ = ["EST_FIELDS", "AdaptiveStack", "adaptive_factory"]

#: The estimator's log columns (``ctrl_`` prefixed in a run's log).
EST_FIELDS = ("est_F_m", "est_l_over_K", "est_R_r", "est_F_tmax", "est_F_tmax_std")

_P = kernels.TractionPrm
_S = kernels.SlipPIPrm


class AdaptiveStack(ModelBasedStack):
    """The model-based stack whose contact model follows an online soil estimate.

    Parameters
    ----------
    vehicle, soil, reference
        As :class:`ModelBasedStack`; ``soil`` is the estimator's prior.
    estimator_options : dict, optional
        Keyword options of :class:`~qprover.estimation.SoilEstimator` (``window_s``,
        ``horizon_s``, ``frozen``, ...).
    rebuild_hz : float
        Largest rate [Hz] at which the contact model is rebuilt (default 5).
    rebuild_tol : float
        Least relative change of F_m, l/K or R_r that triggers a rebuild (default 0.005).
    excitation : float
        Amplitude of the front/rear drawbar-pull shift, as a fraction of the traction
        bound (default 0: none; module docstring).
    excitation_period : float
        Period [s] of the shift's square wave (default 0.4).
    **options
        Every other option of :class:`ModelBasedStack`.
    """

    LOG_FIELDS = (*ModelBasedStack.LOG_FIELDS, *EST_FIELDS)

    def __init__(
        self,
        vehicle: VehicleParams | None = None,
        soil: Soil | None = None,
        reference: Reference | None = None,
        *,
        estimator_options: dict[str, Any] | None = None,
        rebuild_hz: float = 5.0,
        rebuild_tol: float = 0.005,
        excitation: float = 0.0,
        excitation_period: float = 0.4,
        **options: Any,
    ) -> None:
        super().__init__(vehicle, soil, reference, **options)
        o = "AdaptiveStack"
        self.excitation = check_range(o, "excitation", excitation, ge=0.0, le=1.0, unit="-")
        self.excitation_period = check_range(o, "excitation_period", excitation_period,
                                             gt=0.0, unit="s")
        self._exc = 0.0  # the excitation's drawbar-pull shift of this step [N]
        if self.excitation > 0.0:
            self.allocator = _Excited(self.allocator, self)
            if self.low_speed_allocator is not None:
                self.low_speed_allocator = _Excited(self.low_speed_allocator, self)
        self.name = "adaptive/" + self.name.partition("/")[2]
        self.prior = self.soil
        opts = dict(estimator_options or {})
        if "rate_hz" in opts:
            raise ParameterError("estimator_options.rate_hz: the estimator runs at the "
                                 "stack's rate_hz")
        self.estimator = SoilEstimator(self.vehicle, self.prior, rate_hz=self.rate_hz, **opts)
        self.rebuild_hz = check_range("AdaptiveStack", "rebuild_hz", rebuild_hz, gt=0.0,
                                      unit="Hz")
        self.rebuild_tol = check_range("AdaptiveStack", "rebuild_tol", rebuild_tol, ge=0.0,
                                       unit="-")
        self._rebuild_every = max(1, round(self.rate_hz / self.rebuild_hz))
        tc = self.traction
        st = tc.slip_table
        # What the prior built, to put back on reset (bit for bit the model-based stack).
        self._initial = (tc._prm.copy(), st.knots_s.copy(), st.knots_ds.copy(),
                         st._f_max, st._inv_h, tc.patch, tc.force_cap,
                         self.slip_servo._prm.copy(), self.soil)
        self.rebuilds = 0
        self._since = 0
        self._pending = False
        self._applied = self.estimator.contact
        self._est = np.array(self.estimator.values)  # the log's EST_FIELDS

    def reset(self) -> None:
        """:meth:`StackBase.reset`, the estimator's reset and the prior's contact."""
        super().reset()
        prm, ks, kds, f_max, inv_h, patch, cap, servo_prm, soil = self._initial
        tc = self.traction
        st = tc.slip_table
        tc._prm[:] = prm
        st.knots_s[:] = ks
        st.knots_ds[:] = kds
        st._f_max, st._inv_h = f_max, inv_h
        tc.patch, tc.force_cap, tc.soil = patch, cap, soil
        self.slip_servo._prm[:] = servo_prm
        self.slip_servo.patch = patch
        self.soil = soil
        self._wheel_consts = (patch.R_r, tc.s_max, *st.kernel_args())
        self.estimator.reset()
        self.rebuilds = 0
        self._since = 0
        self._pending = False
        self._applied = self.estimator.contact
        self._est[:] = self.estimator.values

    def apply_soil_estimate(self) -> None:
        """Rebuild the contact model from the estimator's current estimate, in place."""
        est = self.estimator
        soil = est.soil
        contact = est.contact
        self._applied = contact
        p = patch_from_contact(soil, self.vehicle, contact)
        v = self.vehicle
        tc = self.traction
        st = tc.slip_table
        f_max = slip_table_knots(p.F_m, p.l_over_K, st.knots_s, st.knots_ds)
        pieces = st.knots_s.shape[0] - 1
        st._f_max = f_max
        st._inv_h = 1.0 / (f_max / pieces) if f_max > 0.0 else 0.0
        tc.patch = p
        tc.soil = soil
        tc.force_cap = min(p.F_tmax, v.torque_limit / v.radius)
        prm = tc._prm
        prm[_P.L] = p.l if p.l > 0.0 else math.inf
        prm[_P.FORCE_CAP] = tc.force_cap
        prm[_P.R_R] = p.R_r
        prm[_P.MU_FN] = p.mu_ls * p.Fn
        prm[_P.DL_MAX] = tc.lateral_cap * p.d_ls
        prm[_P.D_LS] = p.d_ls
        servo = self.slip_servo
        servo.patch = p
        servo._prm[_S.F_M] = p.F_m
        servo._prm[_S.L_OVER_K] = p.l_over_K
        self._wheel_consts = (p.R_r, tc.s_max, *st.kernel_args())
        self.soil = soil
        self.rebuilds += 1

    def step(self, t: float, measurement: Measurement) -> NDArray[np.float64]:
        """:meth:`ModelBasedStack.step`, then the estimator's update and, at most at
        ``rebuild_hz``, the rebuild of the contact from a moved estimate."""
        if self.excitation > 0.0:
            on = abs(measurement.vx) > 0.2 and not self.estimator.frozen
            sw = math.sin(2.0 * math.pi * t / self.excitation_period)
            self._exc = (self.excitation * self.traction.force_cap * (1.0 if sw >= 0.0 else -1.0)
                         if on else 0.0)
        torques = super().step(t, measurement)
        est = self.estimator
        if est.update(t, measurement, torques):  # a window closed: a new fit
            self._est[:] = est.values
            a, c = self._applied, est.contact
            tol = self.rebuild_tol
            if (abs(c.F_m / a.F_m - 1.0) > tol or abs(c.l_over_K / a.l_over_K - 1.0) > tol
                    or abs(c.R_r / a.R_r - 1.0) > tol):
                self._pending = True
        self._since += 1
        if self._pending and self._since >= self._rebuild_every:
            self.apply_soil_estimate()
            self._pending = False
            self._since = 0
        return torques

    def log_values(self) -> list[float]:
        """:meth:`ModelBasedStack.log_values` and the estimate (:data:`EST_FIELDS`)."""
        return [*super().log_values(), *self._est.tolist()]

    def log_into(self, row: NDArray[np.float64], start: int) -> None:
        """:meth:`ModelBasedStack.log_into` and the estimate (:data:`EST_FIELDS`)."""
        super().log_into(row, start)
        k = start + len(ModelBasedStack.LOG_FIELDS)
        row[k:k + len(EST_FIELDS)] = self._est

    @property
    def diagnostics(self) -> dict[str, Any]:
        """:attr:`ModelBasedStack.diagnostics` plus ``soil_estimate`` (the estimate's
        log values by name) and ``rebuilds``."""
        d = super().diagnostics
        d["soil_estimate"] = dict(zip(EST_FIELDS, self._est.tolist(), strict=True))
        d["rebuilds"] = self.rebuilds
        return d


class _Excited:
    """An allocator whose result gets the stack's front/rear excitation shift."""

    def __init__(self, inner: Any, stack: AdaptiveStack) -> None:
        self.inner = inner
        self.name = getattr(inner, "name", "excited")
        self._stack = stack

    def reset(self) -> None:
        r = getattr(self.inner, "reset", None)
        if callable(r):
            r()

    def allocate(self, wrench: Any, lateral: Any, lower: Any, upper: Any) -> Any:
        res = self.inner.allocate(wrench, lateral, lower, upper)
        d = self._stack._exc
        if d == 0.0 or res.fallback:
            return res
        f = np.array(res.forces, dtype=float)
        for rear, front in ((0, 1), (3, 2)):  # wheels 1-2 (right), 4-3 (left)
            if d > 0.0:
                room = min(upper[front] - f[front], f[rear] - lower[rear])
            else:
                room = min(f[front] - lower[front], upper[rear] - f[rear])
            dd = math.copysign(min(abs(d), max(room, 0.0)), d)
            f[front] += dd
            f[rear] -= dd
        return make_result(f, res.saturated, res.status, res.fallback, res.solve_time_s)


def adaptive_factory(
    vehicle: VehicleParams | None, soil: Soil | None, reference: Reference | None,
    allocator: str, **options: Any,
) -> AdaptiveStack:
    """The registry's factory of ``adaptive/<allocator>``."""
    if allocator not in allocation.available():
        raise ParameterError(
            f"stack 'adaptive/{allocator}': allocator {allocator!r} is unknown: expected "
            f"one of {allocation.available()}"
        )
    return AdaptiveStack(vehicle, soil, reference, allocator=allocator, **options)
