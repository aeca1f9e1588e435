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

import inspect
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..allocation.base import make_result
from ..errors import ParameterError
from ..estimation import SoilEstimator
from ..estimation.kernels import accumulate as _accumulate
from ..estimation.mapping import patch_from_contact
from ..measurement import Measurement
from ..registry import passes_options_to_base
from ..terramechanics import ContactPatch, Soil
from ..trajectory.base import Reference
from ..validation import check_range, four, options_table
from ..vehicle import VehicleParams
from .base import LoopPlan
from .model_based import ModelBasedStack
from .period import RebuildClock, adaptive_args

__all__ = ["EST_FIELDS", "AdaptiveStack"]

#: The estimator's log columns (``ctrl_`` prefixed in a run's log).
EST_FIELDS = ("est_F_m", "est_l_over_K", "est_R_r", "est_F_tmax", "est_F_tmax_std")

_N_BASE = len(ModelBasedStack.LOG_FIELDS)
_N_EST = len(EST_FIELDS)
_F64 = np.dtype(np.float64)


#: The options ``estimator_options`` may give: SoilEstimator's keywords but the three the
#: stack sets itself.
_ESTIMATOR_OPTIONS = tuple(p for p in inspect.signature(SoilEstimator).parameters
                           if p not in ("vehicle", "prior", "rate_hz"))


@passes_options_to_base  # its **options are the model-based stack's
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
        Least relative change of F_t at s = 0.1, 0.3 and 1, or of R_r, that triggers a
        rebuild (default 0.01).
    table_pieces : int
        Hermite pieces of a rebuilt force-to-slip table (default 256: within about 1e-7
        of the exact inversion, a quarter of the rebuild cost of the prior's 1024).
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
        rebuild_tol: float = 0.01,
        table_pieces: int = 256,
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
        opts = options_table("AdaptiveStack", "estimator_options", estimator_options)
        if "rate_hz" in opts:
            raise ParameterError("estimator_options.rate_hz: the estimator runs at the "
                                 "stack's rate_hz")
        for key in opts:
            if key not in _ESTIMATOR_OPTIONS:
                raise ParameterError(f"AdaptiveStack.estimator_options.{key} = {opts[key]!r} "
                                     "is not a SoilEstimator option: expected one of "
                                     f"{list(_ESTIMATOR_OPTIONS)}")
        self.estimator = SoilEstimator(self.vehicle, self.prior, rate_hz=self.rate_hz, **opts)
        self._e_prm, self._e_acc, self._e_ring = self.estimator.kernel_args()
        self.rebuild_hz = check_range("AdaptiveStack", "rebuild_hz", rebuild_hz, gt=0.0,
                                      unit="Hz")
        self.rebuild_tol = check_range("AdaptiveStack", "rebuild_tol", rebuild_tol, ge=0.0,
                                       unit="-")
        self._rebuild_every = max(1, round(self.rate_hz / self.rebuild_hz))
        if not isinstance(table_pieces, int) or isinstance(table_pieces, bool) or table_pieces < 8:
            raise ParameterError(f"AdaptiveStack.table_pieces = {table_pieces!r}: expected an "
                                 "integer >= 8")
        self.table_pieces = table_pieces
        self._knots = (np.zeros(table_pieces + 1), np.zeros(table_pieces + 1))
        st = self.traction.slip_table
        # What the prior built, to put back on reset (bit for bit the model-based stack):
        # its patch and soil, and the model-based table's own knot arrays.
        self._initial = (self.traction.patch, self.soil, st.knots_s, st.knots_ds)
        self.rebuilds = 0
        self._since = 0
        self._pending = False
        self._applied = self.estimator.contact
        self._est = np.array(self.estimator.values)  # the log's EST_FIELDS
        # The rebuild clock as a compiled loop reads it (period.ADAPTIVE_FIELDS), and its
        # argument struct for the current PeriodArgs.
        self._loop_clock = np.zeros(len(RebuildClock), dtype=np.int64)
        self._loop_args: Any = None

    def reset(self) -> None:
        """:meth:`StackBase.reset`, the estimator's reset and the prior's contact."""
        super().reset()
        patch, soil, ks, kds = self._initial
        self._use_contact(patch, soil, ks, kds)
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
        self._use_contact(p, soil, *self._knots)
        self.rebuilds += 1

    def _use_contact(self, patch: ContactPatch, soil: Soil, knots_s: NDArray[np.float64],
                     knots_ds: NDArray[np.float64]) -> None:
        """Put ``patch`` (of ``soil``) in the traction control, its slip table (into the
        given knot arrays) and the slip servo, in place."""
        tc = self.traction
        tc.use_patch(patch, soil, retabulate=False)
        tc.slip_table.retabulate(patch, knots_s, knots_ds)
        self.slip_servo.use_patch(patch)
        self.soil = soil
        self._wheel_consts = (patch.R_r, tc.s_max, *tc.slip_table.kernel_args())

    def step(self, t: float, measurement: Measurement) -> NDArray[np.float64]:
        """:meth:`ModelBasedStack.step`, then the estimator's update and, at most at
        ``rebuild_hz``, the rebuild of the contact from a moved estimate."""
        if self.excitation > 0.0:
            on = abs(measurement.vx) > 0.2 and not self.estimator.frozen
            sw = math.sin(2.0 * math.pi * t / self.excitation_period)
            self._exc = (self.excitation * self.traction.force_cap * (1.0 if sw >= 0.0 else -1.0)
                         if on else 0.0)
        torques = ModelBasedStack.step(self, t, measurement)
        self._sample(t, measurement, torques)
        return torques

    def _sample(self, t: float, m: Measurement, torques: NDArray[np.float64]) -> None:
        """The estimator's sample of this period (``torques``: the ones commanded), then
        the rebuild clock."""
        w = m.wheel_speeds  # checked by the step
        if type(w) is not np.ndarray or w.dtype is not _F64 or w.shape != (4,):
            w = four(w, "wheel_speeds")
        # SoilEstimator.update without its Python wrapper (torques are the servo's own
        # (4,) float64 array); a rejected input goes through update() for its error.
        code = _accumulate(self._e_prm, self._e_acc, self._e_ring, t, m.vx, m.vy,
                           m.yaw_rate, w, torques)
        self._after_sample(t, m, torques, code)

    def _after_sample(self, t: float, m: Measurement, torques: NDArray[np.float64],
                      code: int) -> None:
        """The estimator's sample answered ``code`` (``accumulate``'s): a new estimate
        (1), a rejected input (-1: its named error), then the rebuild clock."""
        if code != 0:
            if code < 0:
                self.estimator.update(t, m, torques)  # raises the named ParameterError
            self._new_estimate()
        self._since += 1
        if self._pending and self._since >= self._rebuild_every:
            self.apply_soil_estimate()
            self._pending = False
            self._since = 0

    # A host's own compiled loop (control.base.LoopPlan): the model-based period, then
    # the estimator's sample in the same call (period.adaptive_tail).

    def loop_plan(self) -> LoopPlan | None:
        """:meth:`ModelBasedStack.loop_plan` for this stack's period (the model-based
        one and :func:`~qprover.control.period.adaptive_tail`), or None: as the
        model-based stack's, and also with an excitation (its shift is applied in
        Python)."""
        if not self._own_loop(AdaptiveStack) or self.excitation > 0.0:
            return None
        plan = self._model_based_plan()
        if plan is None:
            return None
        clock = self._loop_clock
        clock[RebuildClock.SINCE] = self._since
        clock[RebuildClock.PENDING] = int(self._pending)
        clock[RebuildClock.EVERY] = self._rebuild_every
        cached = self._loop_args
        if cached is None or cached[0] is not plan.args:
            args = adaptive_args(period=plan.args, servo=self.slip_servo.state,
                                 e_prm=self._e_prm, e_acc=self._e_acc, e_ring=self._e_ring,
                                 est=self._est, clock=clock)
            cached = self._loop_args = (plan.args, args)
        return plan._replace(args=cached[1])

    def record_loop(self, **report: Any) -> None:
        """:meth:`StackBase.record_loop`, and the rebuild clock the loop advanced."""
        super().record_loop(**report)
        self._since = int(self._loop_clock[RebuildClock.SINCE])

    def finish_period(self, t: float, measurement: Measurement, code: int
                      ) -> NDArray[np.float64]:
        """:meth:`ModelBasedStack.finish_period`, then the estimator's sample."""
        torques = ModelBasedStack.finish_period(self, t, measurement, code)
        self._sample(t, measurement, torques)
        return torques

    def finish_tail(self, t: float, measurement: Measurement, code: int
                    ) -> NDArray[np.float64]:
        """Finish the period at time t [s] whose estimator sample a host's compiled loop
        took (``adaptive_tail``'s ``code``) and handed back; return its torques [N m]."""
        torques = self.slip_servo.torque.copy()
        self._after_sample(t, measurement, torques, code)
        return torques

    def _new_estimate(self) -> None:
        """A window closed and the estimator refitted: log it, flag a rebuild if moved."""
        est = self.estimator
        self._est[:] = est.values
        a, c = self._applied, est.contact
        tol = self.rebuild_tol
        if abs(c.R_r / a.R_r - 1.0) > tol or any(
                abs(c.traction(s) / a.traction(s) - 1.0) > tol for s in (0.1, 0.3, 1.0)):
            self._pending = True

    def log_values(self) -> list[float]:
        """:meth:`ModelBasedStack.log_values` and the estimate (:data:`EST_FIELDS`)."""
        return [*super().log_values(), *self._est.tolist()]

    def log_into(self, row: NDArray[np.float64], start: int) -> None:
        """:meth:`ModelBasedStack.log_into` and the estimate (:data:`EST_FIELDS`)."""
        ModelBasedStack.log_into(self, row, start)
        k = start + _N_BASE
        row[k:k + _N_EST] = self._est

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
