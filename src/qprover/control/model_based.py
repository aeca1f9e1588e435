"""The model-based stack of Section III (Figs. 7 and 9), with any registered allocator.

One control period::

    F* = (F_X*, M_psi*)        trajectory controller, Eqs. 8-12 (shared with the baseline)
    F_l_hat, lower, upper      traction control: lateral estimate and DP bounds (III-D)
    DP* = allocate(F*, F_l_hat, lower, upper)
                               Eq. 19 (pinv, closed-form) or the saturated QP (qp, ...)
    s* = slip_for_traction(DP* + sigma R_r_hat), |s*| <= s_max      Eq. 3, Eq. 5 inverted
    Gamma = SlipPI(s* - s)     one PI per wheel, Table I gains (III-E, Fig. 9)

The allocator is looked up by name in :mod:`qprover.allocation`, so every allocator
registered there gives a stack ``model-based/<name>``. If the allocator fails (a
result with ``fallback`` set, or an exception), the stack uses the pseudo-inverse
clipped to the bounds (also when a result reports success with non-finite forces),
counts it in :attr:`StackBase.fallback_count` and flags
``diagnostics["fallback"]``: the control loop never stops on a solver failure.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from .. import allocation
from ..allocation.cells import NEEDS_SOLVER
from ..allocation.pseudo_inverse import clipped_pseudo_inverse
from ..compiled import entry_point
from ..errors import ParameterError
from ..measurement import Measurement, checked_wheel_speeds
from ..physics import lateral_moment
from ..terramechanics import SLIP_SPEED_FLOOR, Soil
from ..trajectory.base import Reference
from ..validation import check_range, options_table
from ..vehicle import VehicleParams
from . import kernels
from .base import LoopPlan
from .period import (
    FUSED_PERIOD,
    LOW_SPEED,
    NO_LOW_SPEED,
    period_args,
    period_log,
    stack_period,
)
from .slip_servo import SlipPI
from .stack import StackBase
from .stall_recovery import StallRecovery
from .tracking import TrackingGains
from .traction import DEFAULT_SLIP_CAP, TractionControl

__all__ = ["ModelBasedStack"]

_F_X = int(kernels.TrackingOut.F_X)
_M_PSI = int(kernels.TrackingOut.M_PSI)
#: The allocators whose answer the stack takes through ``allocate_into`` (the forces
#: written into DP*, no result object): the exact types only, not subclasses.
_CELL_ALLOCATORS = frozenset({allocation.SaturatedQP, allocation.SaturatedQPExact})
#: The allocator types the fused period covers (exact types only), and whether each
#: allocates by the fixed pseudo-inverse (True) or the cells (False).
_PERIOD_PINV: dict[type, bool] = {
    allocation.SaturatedQP: False,
    allocation.SaturatedQPExact: False,
    allocation.PseudoInverseAllocator: True,
    allocation.ClosedFormAllocator: True,
}
#: Placeholders for the fields of the other allocator kind in PeriodArgs.
_NO_CONSTS = np.zeros(6)
_NO_CELL = np.zeros(4, dtype=np.int64)
_NO_ROWS = np.zeros((4, 2))
_NO_WALK = (False, 0, False)


class ModelBasedStack(StackBase):
    """Trajectory controller, allocator, traction control and slip servo.

    Parameters
    ----------
    vehicle, reference
        As for :class:`StackBase` (default the paper's rover and right bend).
    soil : Soil, optional
        The controller's estimate of the soil (default the paper's dry sand).
    allocator : str
        A name from :func:`qprover.allocation.available` (default ``"pinv"``).
    allocator_options : dict, optional
        Options of the allocator (e.g. ``{"weights": (1.0, 4.0)}`` for ``qp``).
    gains, heading, rate_hz, integrator_hold
        As for :class:`StackBase`; here the output counts as saturated while the
        allocation was.
    s_max : float
        Cap on the desired slip (default 0.9, see :mod:`qprover.control.traction`).
    slip_kp, slip_ki : float
        Slip PI gains (Table I: 300 and 1000).
    low_speed_allocator_options : dict, optional
        Options of a second allocator of the same kind, used instead of the first while
        the rover is nearly stopped (``|vx| < low_speed`` [m/s]) although its reference
        moves faster than that: e.g. ``{"weights": (10.0, 1.0 / b)}`` gives the forward
        force priority when the rover has stalled in a bend (``docs/control.md``).
        Default None: one allocator throughout. ``False`` means the same as None, so
        that a scenario file (TOML has no None) can switch off a stack's default.
    low_speed : float
        Speed [m/s] below which ``low_speed_allocator_options`` applies (default 0.15).
    low_speed_blend : float
        Width [m/s] of a band below ``low_speed`` over which the two allocations are
        mixed, the low-speed one's weight falling from 1 to 0 as the speed rises to
        ``low_speed`` (:class:`~qprover.control.stall_recovery.StallRecovery`); default 0:
        the stack switches allocator at ``low_speed``. At most ``low_speed``.
    slip_schedule : object, optional
        Gains scheduled on speed: any object with ``gains_at(v) -> (kp, ki)`` (e.g. the
        :class:`~qprover.slip_loop.GainSchedule` of a loop-shaping design). When given,
        the slip PI's gains follow the measured forward speed |vx| at every step and
        ``slip_kp`` / ``slip_ki`` are only the initial values.
    slip_discretisation : str
        ``"implicit"`` (default) or ``"forward"`` (see :class:`SlipPI`).
    sign_speed : float
        Speed [m/s] over which the rolling resistance changes side (traction control).
    lateral_cap : float
        Plastic limit of the lateral-displacement estimate, in units of d_ls.
    static_band : float
        Drawbar pull [N] over which the static rolling resistance at rest changes side.

    Attributes
    ----------
    fused_period : bool
        Run a period as one compiled call (:func:`~qprover.control.period.
        stack_period`) when it can: a ``qp`` or ``qp-exact``
        allocator whose cells answer, or ``pinv`` or ``closed-form`` on a finite
        request; a compiled reference; no slip schedule. The same kernels and the same
        numbers as the layered path (checked bit for bit by the tests); the allocation
        time is then the allocation's own time, read inside the kernel, rather than that of
        the Python call. Default True (False under ``NUMBA_DISABLE_JIT`` and off
        Linux, where the kernels' clock is not bound). Set it False to take the layered
        path at every period.
    fused_periods : int
        Periods since the last reset that ran as one compiled call.
    """

    #: The options that hold an allocator's options (of the stack's own allocator kind),
    #: beside ``allocator_options``: what a tool checks against
    #: :func:`qprover.allocation.options_of` before it builds the stack.
    ALLOCATOR_OPTION_TABLES: ClassVar[tuple[str, ...]] = ("low_speed_allocator_options",)

    def __init__(
        self,
        vehicle: VehicleParams | None = None,
        soil: Soil | None = None,
        reference: Reference | None = None,
        *,
        allocator: str = "pinv",
        allocator_options: dict[str, Any] | None = None,
        gains: TrackingGains | None = None,
        heading: str = "path",
        rate_hz: float = 1000.0,
        integrator_hold: bool = False,
        s_max: float = DEFAULT_SLIP_CAP,
        slip_kp: float = 300.0,
        slip_ki: float = 1000.0,
        slip_discretisation: str = "implicit",
        sign_speed: float = SLIP_SPEED_FLOOR,
        lateral_cap: float = 5.0,
        slip_schedule: Any = None,
        low_speed_allocator_options: dict[str, Any] | Literal[False] | None = None,
        low_speed: float = 0.15,
        low_speed_blend: float = 0.0,
        static_band: float = 1.0,
    ) -> None:
        super().__init__(vehicle, reference, gains=gains, heading=heading, rate_hz=rate_hz,
                         integrator_hold=integrator_hold)
        v = self.vehicle
        self.soil = soil if soil is not None else Soil.paper_dry_sand()
        self.allocator = allocation.get(
            allocator, v, **options_table("ModelBasedStack", "allocator_options",
                                          allocator_options))
        slow_options = None if low_speed_allocator_options is False \
            else low_speed_allocator_options
        if slow_options is not None and not isinstance(slow_options, dict):
            raise ParameterError(
                f"ModelBasedStack.low_speed_allocator_options = {slow_options!r}: expected a "
                "dict of allocator options, or None / False for no low-speed allocator")
        self.low_speed_allocator = (
            None if slow_options is None else allocation.get(allocator, v, **slow_options))
        self.low_speed = check_range("ModelBasedStack", "low_speed", low_speed, gt=0.0,
                                     unit="m/s")
        self.stall_recovery = StallRecovery(
            self.low_speed,
            check_range("ModelBasedStack", "low_speed_blend", low_speed_blend, ge=0.0,
                        unit="m/s"))
        self.name = f"model-based/{allocator}"
        self.traction = TractionControl(
            v,
            self.soil,
            s_max=s_max,
            rate_hz=self.rate_hz,
            sign_speed=sign_speed,
            lateral_cap=lateral_cap,
            static_band=static_band,
        )
        self.slip_servo = SlipPI(
            slip_kp,
            slip_ki,
            v.torque_limit,
            rate_hz=self.rate_hz,
            discretisation=slip_discretisation,
            radius=v.radius,
            inertia=v.J,
            patch=self.traction.patch,
        )
        if slip_schedule is not None and not callable(getattr(slip_schedule, "gains_at", None)):
            raise ParameterError(
                f"slip_schedule = {slip_schedule!r}: expected an object with gains_at(v)"
            )
        self.slip_schedule = slip_schedule
        tc = self.traction
        # The arguments of the fused kernels that are fixed at construction (arrays are
        # updated in place by their owners): kernels.stack_front and wheel_torques.
        self._tracking_args = self.tracking.kernel_args()
        self._traction_args = tc.kernel_args()
        self._wheel_consts = (tc.patch.R_r, tc.s_max, *tc.slip_table.kernel_args())
        self._a = v.a
        self._b = v.b
        self._dp_a = np.zeros(4)  # DP* [N], refreshed in place
        self._dp_main = np.zeros(4)  # the main allocation [N] while the recovery mixes
        self._dp = self._dp_a
        # The fused kernels' compiled entries for these argument types (compiled.
        # entry_point: no dispatch per call). The arrays are the stack's own; the wheel
        # speeds come through validation.four (C-contiguous float64); stack_log checks
        # its row. stack_front's is made at its first call, on the reference's arrays.
        z4 = np.zeros(4)
        self._wheel_torques = entry_point(
            kernels.wheel_torques, self._dp_a, tc.state, *self._wheel_consts, z4,
            self.slip_servo.kernel_constants(), self.slip_servo.state)
        self._stack_log = entry_point(
            kernels.stack_log, self.tracking.values, self._dp_a, tc.state,
            self.slip_servo.state, (0.0, 0.0, 0.0, 0.0), z4, 0)
        self._stack_front: Any = None
        self._front_ref: Any = None
        self.fused_period = FUSED_PERIOD
        self._period: Any = None  # (allocator, reference, wheel consts, (entry, args, log))
        self._reset_layer()

    def _reset_layer(self) -> None:
        # The allocators start each run afresh: counters, and qp's hot-start guess.
        for alloc in (self.allocator, self.low_speed_allocator):
            reset = getattr(alloc, "reset", None)
            if callable(reset):
                reset()
        self.traction.reset()
        self.slip_servo.reset()
        self._s_ref = self.traction.s_ref
        self._F_l = self.traction.F_l
        self._lower = self.traction.lower
        self._upper = self.traction.upper
        self._torques = self.slip_servo.torque
        self._s = self.slip_servo.s

    def log_into(self, row: NDArray[np.float64], start: int) -> None:
        """:meth:`StackBase.log_into`, in one compiled call (the blocks are arrays)."""
        flags = (float(self._saturated), float(self._fallback), float(self.fallback_count),
                 float(self._alloc_time))
        period = self._period
        if period is not None and row.flags.c_contiguous:  # the fused period's arrays
            period[3][2](period[3][1], flags, row, start)
            return
        log = self._stack_log if row.flags.c_contiguous else kernels.stack_log
        log(self.tracking.values, self._dp_a, self.traction.state, self.slip_servo.state,
            flags, row, start)

    def _clipped_pinv(self, F_X: float, M: float) -> None:
        """The fallback: Eq. 19 clipped to the bounds, into ``self._dp``."""
        f1, f2, f3, f4 = self.traction.F_l.tolist()
        t_psi = M - lateral_moment(self._a, f1, f2, f3, f4)  # Eq. 19: M* - (A_l F_l)_psi
        self._dp_a[:] = clipped_pseudo_inverse(self._b, F_X, t_psi, self.traction.lower.tolist(),
                                               self.traction.upper.tolist())

    def step(self, t: float, measurement: Measurement) -> NDArray[np.float64]:
        """Return the four motor torques [N m] for this control period (Figs. 7, 9)."""
        m = measurement
        w = checked_wheel_speeds(m, self.name)
        alloc = self.allocator
        if self.fused_period and self.slip_schedule is None and type(alloc) in _PERIOD_PINV:
            period = self._period_for(alloc)
            if period is not None:
                return self._fused_step(t, m, w, alloc, period)
        F_X, M = self._front(t, m, w)
        self._allocate_request(F_X, M, m.vx)
        return self._wheel_layer(t, m, w)

    def _allocate_request(self, F_X: float, M: float, vx: float) -> None:
        """DP* for the request (F_X [N], M [N m]) at forward speed ``vx`` [m/s]: the
        allocator's, or while the rover stalls with the reference moving, the low-speed
        allocator's or the mix of the two (:class:`~qprover.control.stall_recovery.
        StallRecovery`)."""
        slow = self.low_speed_allocator
        w = 0.0 if slow is None else self.stall_recovery.weight(vx, self.tracking.v_ref)
        if w == 0.0:
            self._allocate(self.allocator, F_X, M)
            return
        if w == 1.0:
            self._allocate(slow, F_X, M)  # stalled while the reference moves
            return
        self._allocate(self.allocator, F_X, M)
        main = self._dp_main
        main[:] = self._dp_a
        sat, fallback, t_alloc = self._saturated, self._fallback, self._alloc_time
        self._allocate(slow, F_X, M)
        dp = self._dp_a
        dp *= w
        dp += (1.0 - w) * main  # in the box: a mix of two points of it
        self._saturated = self._saturated or sat
        self._fallback = self._fallback or fallback
        self._alloc_time += t_alloc

    def _period_for(self, alloc: Any) -> Any:
        """The fused period's (entry, arguments, log entry) for ``alloc`` on this
        reference, made on first use; None when the reference has no compiled form or the
        tracking controller runs interpreted."""
        c = getattr(self.reference, "compiled", None) if self.tracking.compiled else None
        period = self._period
        consts_now = self._wheel_consts  # a new tuple when a stack rebuilds its contact
        if (period is not None and period[0] is alloc and period[1] is c
                and period[2] is consts_now):
            return period[3]
        if c is None or not FUSED_PERIOD:  # (no StructRef without the compiler)
            return None
        gains, out = self._tracking_args
        geo, prm, state = self._traction_args
        cells = not _PERIOD_PINV[type(alloc)]
        if cells:
            consts, cell, x = alloc.cell_workspace()
            rows, a_half = _NO_ROWS, self._a
        else:
            rows, x, a_half = alloc.kernel_workspace()
            consts, cell = _NO_CONSTS, _NO_CELL
        r_r, s_max, f_max, inv_h, knots_s, knots_ds = consts_now
        args = period_args(
            gains=gains, out=out, profile=c.profile, segs=c.segs, knots=c.knots,
            ends=c.ends, gl=c.gl, geo=geo, prm=prm, traction=state, consts=consts,
            cell=cell, rows=rows, a=a_half, x=x, dp=self._dp_a, r_r=r_r, s_max=s_max,
            f_max=f_max,
            inv_h=inv_h, knots_s=knots_s, knots_ds=knots_ds,
            pi_prm=self.slip_servo.kernel_constants(), servo=self.slip_servo.state,
            clock=np.zeros(2, dtype=np.int64))
        entry = entry_point(stack_period, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0,
                            False, False, 1, False, 0.0, self._dp_a, args)
        log = entry_point(period_log, args, (0.0, 0.0, 0.0, 0.0), self._dp_a, 0)
        self._period = (alloc, c, consts_now, (entry, args, log, cells))
        return self._period[3]

    def _fused_step(self, t: float, m: Measurement, w: NDArray[np.float64], alloc: Any,
                    period: Any) -> NDArray[np.float64]:
        """:meth:`step` as one compiled call (:func:`~qprover.control.period.
        stack_period`); the layered path from the allocation on when the cells give no
        answer or the low-speed allocator takes over."""
        entry, args, _, cells = period
        proj = self.reference.projector  # type: ignore[attr-defined]
        slow = self.low_speed_allocator
        hot, walk, exhaustive = alloc.cell_walk() if cells else _NO_WALK
        servo = self.slip_servo
        servo.kernel_constants()  # the gains, as the layered path refreshes them
        s_arc, scanned, code, visited, sat, capped, t_alloc = entry(
            t, m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate,
            bool(self.integrator_hold and self._saturated), proj.arc_position,
            not cells, hot, walk, exhaustive,
            NO_LOW_SPEED if slow is None else self.low_speed, w, args)
        proj.arc_position = s_arc
        if scanned:
            proj.fallbacks += 1
        if code > NEEDS_SOLVER:  # the allocation answered: the period is done
            if cells:
                alloc.count_cell_answer(code, visited)
            self.fused_periods += 1
            self._fused_flags(t, sat or capped, capped, t_alloc)
            return servo.torque.copy()
        return self._finish_layered(t, m, w, code)

    def _fused_flags(self, t: float, saturated: bool, capped: bool, alloc_time: float) -> None:
        """:meth:`StackBase._fused_flags`, and the traction layer's "capped"."""
        super()._fused_flags(t, saturated, capped, alloc_time)
        self.traction.capped = capped

    def _finish_layered(self, t: float, m: Measurement, w: NDArray[np.float64], code: int
                        ) -> NDArray[np.float64]:
        """A fused period that stopped after its first layer (``code``, not positive),
        finished in the Python layers: the allocation, then the wheel layer."""
        out = self._tracking_args[1]
        if code == LOW_SPEED:
            self._allocate_request(float(out[_F_X]), float(out[_M_PSI]), m.vx)
        else:
            self._allocate(self.allocator, float(out[_F_X]), float(out[_M_PSI]))
        return self._wheel_layer(t, m, w)

    # A host's own compiled loop over many periods (planar_sim.compiled_loop).

    def loop_plan(self) -> LoopPlan | None:
        """The arguments with which a host's compiled loop can run this stack's periods
        itself (:func:`~qprover.control.period.stack_period` per period), or None when
        it cannot: a subclass that changes :meth:`step`, a :meth:`step` or
        :meth:`log_into` replaced on the instance (a wrapper that must see each period),
        a fused period turned off or not available (see :attr:`fused_period`), or a slip
        schedule.

        Between its calls the loop hands back what the periods changed with
        :meth:`record_loop`, and finishes a period that stopped after the first layer
        with :meth:`finish_period`.
        """
        if not self._own_loop(ModelBasedStack):
            return None
        return self._model_based_plan()

    def _model_based_plan(self) -> LoopPlan | None:
        """:meth:`loop_plan` without the check of :meth:`step`'s owner (the adaptive
        stack's plan is built on it)."""
        if not self.fused_period or self.slip_schedule is not None:
            return None
        alloc: Any = self.allocator
        if type(alloc) not in _PERIOD_PINV:
            return None
        period = self._period_for(alloc)
        if period is None:
            return None
        _, args, _, cells = period
        hot, walk, exhaustive = alloc.cell_walk() if cells else _NO_WALK
        self.slip_servo.kernel_constants()  # the gains, as each period refreshes them
        slow = self.low_speed_allocator
        return self._plan_of(args, not cells, hot, walk, exhaustive,
                          NO_LOW_SPEED if slow is None else self.low_speed)

    def _record_layer(self, answers: dict[int, int], enumerated: int) -> None:
        """:meth:`StackBase.record_loop`'s hook: the allocator's counters."""
        alloc: Any = self.allocator
        if not _PERIOD_PINV[type(alloc)]:
            alloc.count_cell_answers(answers, enumerated)

    def finish_period(self, t: float, measurement: Measurement, code: int
                      ) -> NDArray[np.float64]:
        """Finish in the Python layers the period at time t [s] that a host's compiled
        loop stopped after its first layer (``stack_period``'s ``code``, not positive);
        return its torques [N m], as :meth:`step` would."""
        return self._finish_layered(t, measurement,
                                    checked_wheel_speeds(measurement, self.name), code)

    # The three layers of a control period, shared with the stacks built on this one
    # (control.predictive).

    def _front(self, t: float, m: Measurement, w: NDArray[np.float64]) -> tuple[float, float]:
        """The trajectory controller (Eqs. 8-12) and the traction layer's estimates;
        return F* = (F_X [N], M_psi [N m])."""
        hold = self.integrator_hold and self._saturated  # the previous period's
        tc = self.traction
        tr = self.tracking
        ref = self.reference
        c = getattr(ref, "compiled", None) if tr.compiled else None
        if c is not None:  # tr.step then tc.update, in one compiled call
            proj = ref.projector  # type: ignore[attr-defined]
            gains, out = self._tracking_args
            geo, prm, state = self._traction_args
            if self._front_ref is not c:  # the entry for this reference's arrays
                self._stack_front = entry_point(
                    kernels.stack_front, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0, gains,
                    c.profile, c.segs, c.knots, c.ends, c.gl, out, w, geo, prm, state)
                self._front_ref = c
            s_arc, scanned = self._stack_front(
                t, m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate, bool(hold), proj.arc_position,
                gains, c.profile, c.segs, c.knots, c.ends, c.gl, out, w, geo, prm, state,
            )
            proj.arc_position = s_arc
            if scanned:
                proj.fallbacks += 1
            return float(out[_F_X]), float(out[_M_PSI])
        F_X, M = tr.step(t, m, ref, hold)
        tc.update(m.vx, m.vy, m.yaw_rate, w)  # also the wheel-centre speeds tc.v_x
        return F_X, M

    def _allocate(self, alloc: Any, F_X: float, M: float) -> None:
        """DP* into ``self._dp_a`` from ``alloc`` (Eq. 19 or the QP); on any failure the
        clipped pseudo-inverse, flagged and counted (the loop never stops on it)."""
        tc = self.traction
        fallback = False
        try:
            if type(alloc) in _CELL_ALLOCATORS:  # the forces straight into DP* (no result)
                self._saturated, self._status, fallback, self._alloc_time = (
                    alloc.allocate_into(F_X, M, tc.F_l, tc.lower, tc.upper, self._dp_a))
            else:
                forces, self._saturated, self._status, fallback, self._alloc_time = (
                    alloc.allocate((F_X, M), tc.F_l, tc.lower, tc.upper))
                if not fallback:
                    f1, f2, f3, f4 = forces.tolist()
                    if math.isfinite(f1 + f2 + f3 + f4):
                        self._dp_a[:] = forces
                    else:  # a back end that reports success with NaN forces
                        fallback = True
                        self._status = f"non-finite forces ({self._status})"
        except Exception as exc:  # the loop must never stop on a solver failure
            fallback = True
            self._status = f"exception: {type(exc).__name__}: {exc}"
            self._alloc_time = 0.0
        if fallback:
            self._clipped_pinv(F_X, M)
            self._saturated = True
            self.fallback_count += 1
        self._fallback = fallback

    def _wheel_layer(self, t: float, m: Measurement, w: NDArray[np.float64]
                     ) -> NDArray[np.float64]:
        """DP* to desired slips (Eq. 3, Eq. 5 inverted) and the slip PIs: the torques."""
        tc = self.traction
        servo = self.slip_servo
        sched = self.slip_schedule
        if sched is not None:
            servo.kp, servo.ki = sched.gains_at(m.vx)
        # TractionControl.slip_targets then SlipPI.step (which measures the slips too),
        # in one compiled call on their state.
        Rr, s_max, f_max, inv_h, k_s, k_ds = self._wheel_consts
        capped = self._wheel_torques(
            self._dp_a, tc.state, Rr, s_max, f_max, inv_h, k_s, k_ds, w,
            servo.kernel_constants(), servo.state,
        )
        tc.capped = capped
        if capped:
            self._saturated = True  # the soil model cannot give this DP* below s_max
        self._t = t
        return servo.torque.copy()
