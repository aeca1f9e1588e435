"""The paper's baseline stack (Section IV-A, Fig. 11): no contact model.

``F_t* = A_t^+ F*`` (Eq. 22, with Eq. 20's closed form ``A_t^+ = 1/(4b) [[b, 1], [b, 1],
[b, -1], [b, -1]]``) and ``Gamma = R F_t*`` (Eq. 23), clipped at the motor torque limit
(the paper: "the input desired torques are saturated"). Lateral forces and rolling
resistance are ignored (treated as perturbations), the wheel's inertia too; the soil's
limits are not known to it. The trajectory controller is the shared one (Eqs. 8-12).

With a compiled reference the whole period is one compiled call
(:func:`~qprover.control.period.baseline_period`), the fused period of the model-based
stacks; else the trajectory controller runs interpreted and the layer below it is
:func:`~qprover.control.kernels.baseline_torques`. Both give the same numbers.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..compiled import entry_point
from ..measurement import Measurement, checked_wheel_speeds
from . import kernels
from .base import LoopPlan
from .period import FUSED_PERIOD, baseline_args, baseline_period, period_log
from .stack import StackBase

__all__ = ["BaselineStack"]

_ROW = kernels.TractionRow
_SERVO = kernels.ServoRow


class BaselineStack(StackBase):
    """Eqs. 22-23 below the shared trajectory controller.

    Parameters
    ----------
    vehicle, reference, gains, heading, rate_hz, integrator_hold
        Those of :class:`StackBase` (this stack adds none); here the output counts as
        saturated while a torque was clipped.

    Attributes
    ----------
    fused_period : bool
        Run a period as one compiled call when the reference has a compiled form and
        the trajectory controller is compiled (default True; False under
        ``NUMBA_DISABLE_JIT`` and off Linux, as for the model-based stacks).
    fused_periods : int
        Periods since the last reset that ran as one compiled call.
    """

    name = "baseline"

    def _setup_layer(self) -> None:
        """The constants and blocks of Eqs. 22-23 (called by :class:`StackBase`'s
        constructor)."""
        v = self.vehicle
        self._b = v.b
        self._tmax = v.torque_limit
        f = v.torque_limit / v.radius  # the DP a saturated motor gives [N]
        # The logged blocks in the model-based stack's layouts (kernels.TractionRow and
        # ServoRow), so that one log kernel writes both: no lateral estimate (0), the
        # motor's bounds +-f, no desired slip (NaN); the measured slips and the torques.
        blocks = np.zeros((len(_ROW), 4))
        blocks[_ROW.LOWER] = -f
        blocks[_ROW.UPPER] = f
        blocks[_ROW.S_REF] = math.nan
        self._blocks = blocks
        self._F_l = blocks[_ROW.F_L]
        self._lower = blocks[_ROW.LOWER]
        self._upper = blocks[_ROW.UPPER]
        self._s_ref = blocks[_ROW.S_REF]
        self._servo = np.zeros((len(_SERVO), 4))
        self._s = self._servo[_SERVO.S]
        self._tq: NDArray[np.float64] = self._servo[_SERVO.TORQUE]
        self._torques = self._tq
        self._v_x = np.zeros(4)
        self._dp_a = np.zeros(4)  # DP* [N]
        self._dp = self._dp_a
        self._status = "solved"
        self.fused_period = FUSED_PERIOD
        self._period: Any = None  # (compiled reference, (entry, arguments, log entry))
        z4 = np.zeros(4)
        self._torque_law = entry_point(kernels.baseline_torques, 0.0, 0.0, 1.0, 1.0, 1.0, z4,
                                       self._tq)
        self._stack_log = entry_point(kernels.stack_log, self.tracking.values, self._dp_a,
                                      blocks, self._servo, (0.0, 0.0, 0.0, 0.0), z4, 0)

    def _period_for(self) -> Any:
        """The fused period's (entry, arguments, log entry) on this reference, made on
        first use; None when the reference has no compiled form or the trajectory
        controller runs interpreted."""
        c = getattr(self.reference, "compiled", None) if self.tracking.compiled else None
        period = self._period
        if period is not None and period[0] is c:
            return period[1]
        if c is None or not FUSED_PERIOD:
            return None
        gains, out = self.tracking.kernel_args()
        args = baseline_args(
            gains=gains, out=out, profile=c.profile, segs=c.segs, knots=c.knots, ends=c.ends,
            gl=c.gl, ys=self._y_a, v_x=self._v_x, dp=self._dp_a, traction=self._blocks,
            servo=self._servo, clock=np.zeros(2, dtype=np.int64), R=self._R, b=self._b,
            limit=self._tmax, floor=self._slip_floor)
        entry = entry_point(baseline_period, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, 0.0,
                            self._dp_a, args)
        log = entry_point(period_log, args, (0.0, 0.0, 0.0, 0.0), self._dp_a, 0)
        self._period = (c, (entry, args, log))
        return self._period[1]

    def step(self, t: float, measurement: Measurement) -> NDArray[np.float64]:
        """Return the four motor torques [N m] (Eqs. 8-12, 22, 23)."""
        m = measurement
        w = checked_wheel_speeds(m, self.name)
        hold = bool(self.integrator_hold and self._saturated)  # the previous period's
        period = self._period_for() if self.fused_period else None
        if period is not None:
            proj = self.reference.projector  # type: ignore[attr-defined]
            s_arc, scanned, sat, t_alloc = period[0](
                t, m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate, hold, proj.arc_position, w,
                period[1])
            proj.arc_position = s_arc
            if scanned:
                proj.fallbacks += 1
            self.fused_periods += 1
        else:
            F_X, M = self.tracking.step(t, m, self.reference, hold)
            self._wheel_kinematics(m.vx, m.yaw_rate, w)
            t1 = time.perf_counter()
            sat = self._torque_law(F_X, M, self._b, self._R, self._tmax, self._dp_a,
                                   self._tq)  # Eqs. 20, 22, 23
            t_alloc = time.perf_counter() - t1
        self._fused_flags(t, sat, False, t_alloc)
        return self._tq.copy()

    def log_into(self, row: NDArray[np.float64], start: int) -> None:
        """:meth:`StackBase.log_into`, in one compiled call (the blocks are arrays)."""
        flags = (float(self._saturated), 0.0, float(self.fallback_count),
                 float(self._alloc_time))
        log = self._stack_log if row.flags.c_contiguous else kernels.stack_log
        log(self.tracking.values, self._dp_a, self._blocks, self._servo, flags, row, start)

    def loop_plan(self) -> LoopPlan | None:
        """:meth:`StackBase.loop_plan`: the fused period's arguments, when it runs fused
        and its :meth:`step` is this class's own."""
        if not self._own_loop(BaselineStack) or not self.fused_period:
            return None
        period = self._period_for()
        if period is None:
            return None
        return self._plan_of(period[1])
