"""The model-based stack's control period in one compiled call (the hot path).

:class:`~qprover.control.model_based.ModelBasedStack` runs a period as three layers:
the trajectory controller and the traction estimates
(:func:`~qprover.control.kernels.stack_front`), the allocation (for ``qp`` and
``qp-exact``, :func:`~qprover.allocation.cells.solve_on_cells` first) and the wheel
layer (:func:`~qprover.control.kernels.wheel_torques`). Each is one compiled kernel;
the Python between them (the calls, the arguments, the flags) cost more than the
kernels themselves. :func:`stack_period` calls the same three kernels in one call, so
the arithmetic has one implementation and the fused form cannot drift from the
layered one (``tests/test_stack_period.py`` checks the two paths bit for bit). With
``pinv`` and ``closed-form`` the allocation is the compiled Eq. 19
(:func:`~qprover.allocation.cells.pinv_on_request`) in place of the cells.

The arguments that stay fixed for a run travel in one :class:`PeriodArgs` (a numba
StructRef): passing an array to a compiled function costs about as much as a small
kernel, and a StructRef of twenty arrays passes as one. Its fields are references to
the stack's own arrays, so the layered path and the fused one work on the same state
and a stack can take either path at any period.

When the allocation gives no answer (:data:`~qprover.allocation.cells.NEEDS_SOLVER`:
the cells, or a request or answer that is not finite), or when the low-speed allocator
takes over (:data:`LOW_SPEED`), the kernel stops after the first layer and the stack
finishes the period with its Python layers.

The baseline's period (:class:`~qprover.control.baseline.BaselineStack`) is one
compiled call the same way: :func:`baseline_period` runs
:func:`~qprover.control.kernels.tracking_step`, the measured slips and
:func:`~qprover.control.kernels.baseline_torques` on the fields of a
:class:`BaselineArgs`. Its fields ``out``, ``dp``, ``traction`` and ``servo`` have the
names and layouts of :class:`PeriodArgs`', so :func:`period_log` writes either stack's
log row.

The adaptive stack's period is the model-based one (its :class:`PeriodArgs`) followed by
the estimator's sample and the rebuild clock, :func:`adaptive_tail`, on the fields of an
:class:`AdaptiveArgs`; a window that closes, or a rebuild that is due, hands the rest
of the period back to Python (the fit and the rebuild stay there).
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref
from numpy.typing import NDArray

from ..allocation.cells import BAD_REQUEST, NEEDS_SOLVER, pinv_on_request, solve_on_cells
from ..compiled import Layout, jit, monotonic_s
from ..estimation.kernels import accumulate
from .kernels import (
    ServoRow,
    TrackingOut,
    baseline_torques,
    stack_front,
    stack_log,
    tracking_step,
    wheel_slips,
    wheel_torques,
)

__all__ = ["ADAPTIVE_FIELDS", "BASELINE_FIELDS", "FUSED_PERIOD", "LOW_SPEED", "NO_LOW_SPEED",
           "PERIOD_FIELDS", "AdaptiveArgs", "BaselineArgs", "PeriodArgs", "RebuildClock",
           "adaptive_args", "adaptive_tail", "baseline_args", "baseline_period",
           "period_args", "period_log", "stack_period"]

#: :func:`stack_period`'s code when the low-speed allocator's condition holds: the
#: stack allocates with that allocator in Python (no cell code is negative but
#: :data:`~qprover.allocation.cells.BAD_REQUEST`).
LOW_SPEED = -2

#: The fields of :class:`PeriodArgs`, in order: the trajectory controller's gains and
#: in/out block (``TrajectoryController.kernel_args``), the compiled reference's arrays
#: (``CompiledReference``), the traction layer's geometry, constants and state block
#: (``TractionControl.kernel_args``), the QP's cell workspace
#: (``CellAllocator.cell_workspace``: ``consts``, ``cell``, ``x``) or the pseudo-inverse's
#: (``PseudoInverseAllocator.kernel_workspace``: ``rows``, the half wheelbase ``a`` [m],
#: ``x``; the other kind's fields hold placeholders), DP* [N], the wheel layer's constants (rolling
#: resistance R_r [N], the slip cap, the Hermite table of ``SlipTable.kernel_args``),
#: the slip PI's constants and state block, and the clock's scratch array.
PERIOD_FIELDS = (
    "gains", "out", "profile", "segs", "knots", "ends", "gl",
    "geo", "prm", "traction",
    "consts", "cell", "rows", "a", "x", "dp",
    "r_r", "s_max", "f_max", "inv_h", "knots_s", "knots_ds",
    "pi_prm", "servo", "clock",
)


class _ArgsType(types.StructRef):
    """The numba types of the argument structs: fields typed as passed, not as literals."""

    def preprocess_fields(self, fields: Any) -> tuple[tuple[str, Any], ...]:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


@structref.register
class PeriodArgsType(_ArgsType):
    """numba's type of :class:`PeriodArgs`."""


class PeriodArgs(structref.StructRefProxy):
    """The fixed arguments of :func:`stack_period`, by name (:data:`PERIOD_FIELDS`).

    Build it with :func:`period_args`; from Python its fields read back through
    numba (slowly): it is meant to be passed, not read.
    """


structref.define_proxy(PeriodArgs, PeriodArgsType, list(PERIOD_FIELDS))


def period_args(**fields: Any) -> PeriodArgs:
    """A :class:`PeriodArgs` from one keyword per field of :data:`PERIOD_FIELDS`.

    The arrays must be C-contiguous: the struct holds them, not copies, so the kernel
    works on the caller's arrays in place.

    Raises
    ------
    TypeError
        When a field is missing or a keyword names no field.
    ValueError
        When an array is not C-contiguous.
    """
    values = _checked_fields("period_args", PERIOD_FIELDS, fields)
    return _new_period_args(*values)  # type: ignore[no-any-return]


@jit
def _new_period_args(gains: Any, out: Any, profile: Any, segs: Any, knots: Any, ends: Any,
                     gl: Any, geo: Any, prm: Any, traction: Any, consts: Any, cell: Any,
                     rows: Any, a: Any, x: Any, dp: Any, r_r: Any, s_max: Any, f_max: Any,
                     inv_h: Any, knots_s: Any, knots_ds: Any, pi_prm: Any, servo: Any,
                     clock: Any) -> Any:
    """:class:`PeriodArgs` made in a cached kernel (the proxy's own constructor is
    compiled anew in every process, about half a second)."""
    return PeriodArgs(gains, out, profile, segs, knots, ends, gl, geo, prm, traction,
                      consts, cell, rows, a, x, dp, r_r, s_max, f_max, inv_h, knots_s,
                      knots_ds, pi_prm, servo, clock)


_F_X = TrackingOut.F_X
_M_PSI = TrackingOut.M_PSI
_V_REF = TrackingOut.V_REF

#: The fields of :class:`BaselineArgs`: the trajectory controller's gains and in/out
#: block and the compiled reference's arrays (as :data:`PERIOD_FIELDS`), the wheels'
#: lateral positions y_i [m], the wheel-centre speeds [m/s] (written), DP* [N] (written),
#: a (8, 4) block in the rows of ``kernels.TractionRow`` holding what the baseline
#: logs as its lateral estimates (0), bounds (the motor's +-DP) and desired slips (NaN),
#: a (4, 4) block in the rows of ``kernels.ServoRow`` whose ``s`` and ``torque`` rows
#: are the measured slips and the torques [N m] (written), the clock's scratch array,
#: the wheel radius R [m], the half track b [m], the torque limit [N m] and the slip
#: speed floor [m/s].
BASELINE_FIELDS = ("gains", "out", "profile", "segs", "knots", "ends", "gl", "ys", "v_x",
                   "dp", "traction", "servo", "clock", "R", "b", "limit", "floor")


@structref.register
class BaselineArgsType(_ArgsType):
    """numba's type of :class:`BaselineArgs`."""


class BaselineArgs(structref.StructRefProxy):
    """The fixed arguments of :func:`baseline_period`, by name (:data:`BASELINE_FIELDS`);
    build it with :func:`baseline_args`."""


structref.define_proxy(BaselineArgs, BaselineArgsType, list(BASELINE_FIELDS))


def baseline_args(**fields: Any) -> BaselineArgs:
    """A :class:`BaselineArgs` from one keyword per field of :data:`BASELINE_FIELDS`
    (the arrays held, not copied); it refuses what :func:`period_args` refuses, with the
    same errors."""
    values = _checked_fields("baseline_args", BASELINE_FIELDS, fields)
    return _new_baseline_args(*values)  # type: ignore[no-any-return]


def _checked_fields(what: str, names: tuple[str, ...], fields: dict[str, Any]) -> list[Any]:
    """The values of ``fields`` in the order of ``names`` (arrays as they are, numbers as
    floats, argument structs as they are), checked: every name given once, every array
    C-contiguous."""
    missing = [f for f in names if f not in fields]
    unknown = sorted(set(fields) - set(names))
    if missing or unknown:
        raise TypeError(f"{what}: missing fields {missing}, unknown fields {unknown}")
    for name, value in fields.items():
        if isinstance(value, np.ndarray) and not value.flags.c_contiguous:
            raise ValueError(f"{what}: {name} is not C-contiguous: expected the "
                             "stack's own array")
    return [fields[f] if isinstance(fields[f], np.ndarray | structref.StructRefProxy)
            else float(fields[f]) for f in names]


@jit
def _new_baseline_args(gains: Any, out: Any, profile: Any, segs: Any, knots: Any, ends: Any,
                       gl: Any, ys: Any, v_x: Any, dp: Any, traction: Any, servo: Any,
                       clock: Any, R: Any, b: Any, limit: Any, floor: Any) -> Any:
    """:class:`BaselineArgs` made in a cached kernel (as :func:`_new_period_args`)."""
    return BaselineArgs(gains, out, profile, segs, knots, ends, gl, ys, v_x, dp, traction,
                        servo, clock, R, b, limit, floor)


#: The fields of :class:`AdaptiveArgs`: the model-based period's :class:`PeriodArgs`, its
#: slip servo's block (the same array as the period's ``servo``: the torques), the
#: estimator's parameters, accumulators and ring (``SoilEstimator``'s arrays, updated in
#: place), the logged estimate (``EST_FIELDS``), and the rebuild clock, an int64 (3,)
#: array (:class:`RebuildClock`).
ADAPTIVE_FIELDS = ("period", "servo", "e_prm", "e_acc", "e_ring", "est", "clock")


class RebuildClock(Layout):
    """The entries of :class:`AdaptiveArgs`' ``clock``, an int64 (3,) array."""

    SINCE = 0  # periods since the last rebuild
    PENDING = 1  # 1 when a rebuild is pending
    EVERY = 2  # periods between rebuilds


@structref.register
class AdaptiveArgsType(_ArgsType):
    """numba's type of :class:`AdaptiveArgs`."""


class AdaptiveArgs(structref.StructRefProxy):
    """The fixed arguments of the adaptive stack's period (:data:`ADAPTIVE_FIELDS`);
    build it with :func:`adaptive_args`."""


structref.define_proxy(AdaptiveArgs, AdaptiveArgsType, list(ADAPTIVE_FIELDS))


def adaptive_args(**fields: Any) -> AdaptiveArgs:
    """An :class:`AdaptiveArgs` from one keyword per field of :data:`ADAPTIVE_FIELDS`;
    it refuses what :func:`period_args` refuses, with the same errors."""
    values = _checked_fields("adaptive_args", ADAPTIVE_FIELDS, fields)
    return _new_adaptive_args(*values)  # type: ignore[no-any-return]


@jit
def _new_adaptive_args(period: Any, servo: Any, e_prm: Any, e_acc: Any, e_ring: Any,
                       est: Any, clock: Any) -> Any:
    """:class:`AdaptiveArgs` made in a cached kernel (as :func:`_new_period_args`)."""
    return AdaptiveArgs(period, servo, e_prm, e_acc, e_ring, est, clock)


@jit
def adaptive_tail(a: Any, t: float, mvx: float, mvy: float, myaw: float,
                  wheel_speeds: NDArray[np.float64]) -> tuple[bool, int]:
    """The adaptive stack's part after the model-based period at time t [s]: the
    estimator's sample of the measurement (forward and lateral speed [m/s], yaw rate
    [rad/s], wheel speeds [rad/s]) and the torques just commanded
    (:func:`~qprover.estimation.kernels.accumulate`), then the rebuild clock.

    Returns ``(hand_back, code)``: ``(False, 0)`` when the period is done (the clock
    advanced); else ``accumulate``'s code, with the clock untouched, when a window closed
    (1), an input was not finite (-1) or a rebuild is due: the stack finishes the
    period in Python (``AdaptiveStack.finish_tail``).
    """
    clock = a.clock
    code = accumulate(a.e_prm, a.e_acc, a.e_ring, t, mvx, mvy, myaw, wheel_speeds,
                      a.servo[_TORQUE])
    C = RebuildClock
    if code != 0 or (clock[C.PENDING] != 0 and clock[C.SINCE] + 1 >= clock[C.EVERY]):
        return True, code
    clock[C.SINCE] += 1
    return False, 0


_S = ServoRow.S  # the measured slips' row of a servo block
_TORQUE = ServoRow.TORQUE  # the torques' row


@jit
def baseline_period(
    t: float, mx: float, my: float, mpsi: float, mvx: float, mvy: float, myaw: float,
    hold: bool, s_proj: float, wheel_speeds: NDArray[np.float64], a: Any,
) -> tuple[float, bool, bool, float]:
    """One control period of the baseline stack (Eqs. 8-12, 22, 23).

    The arguments are :func:`stack_period`'s (the measurement, the integrator hold, the
    projector's arc position [m], the wheel speeds [rad/s]) and a :class:`BaselineArgs`.
    Returns the projector's new arc position [m] and whether it scanned
    (:func:`~qprover.control.kernels.tracking_step`), whether a torque was clipped, and
    the time of the allocation (Eq. 22 and the clip) [s].
    """
    s_arc, scanned = tracking_step(t, mx, my, mpsi, mvx, mvy, myaw, hold, s_proj, a.gains,
                                   a.profile, a.segs, a.knots, a.ends, a.gl, a.out)
    servo = a.servo
    wheel_slips(mvx, myaw, wheel_speeds, a.R, a.ys, a.floor, a.v_x, servo[_S])
    t0 = monotonic_s(a.clock)
    out = a.out
    sat = baseline_torques(out[_F_X] + 0.0, out[_M_PSI] + 0.0, a.b, a.R, a.limit, a.dp,
                           servo[_TORQUE])
    return s_arc, scanned, sat, monotonic_s(a.clock) - t0




@jit
def stack_period(
    t: float, mx: float, my: float, mpsi: float, mvx: float, mvy: float, myaw: float,
    hold: bool, s_proj: float, pinv: bool, hot: bool, walk: int, exhaustive: bool,
    low_speed: float, wheel_speeds: NDArray[np.float64], a: Any,
) -> tuple[float, bool, int, int, bool, bool, float]:
    """One control period of the model-based stack.

    Parameters
    ----------
    t : float
        Time [s].
    mx, my, mpsi, mvx, mvy, myaw : float
        The measurement: position [m], heading [rad], body velocity [m/s], yaw rate
        [rad/s].
    hold : bool
        Hold the trajectory controller's integrators (the previous period saturated).
    s_proj : float
        The projector's arc position [m] before the period.
    pinv : bool
        The allocator is ``pinv`` or ``closed-form``: the compiled Eq. 19
        (:func:`~qprover.allocation.cells.pinv_on_request` on ``a.rows``); else ``qp``
        or ``qp-exact``: the cells (:func:`~qprover.allocation.cells.solve_on_cells`).
    hot, walk, exhaustive : bool, int, bool
        How the allocator asks its cells (``CellAllocator.cell_walk``; not read with
        ``pinv``).
    low_speed : float
        The low-speed allocator's speed [m/s] (``-inf``: the stack has none).
    wheel_speeds : (4,) float64 array
        Measured wheel spin rates [rad/s].
    a : PeriodArgs
        The fixed arguments.

    Returns
    -------
    (float, bool, int, int, bool, bool, float)
        The projector's new arc position [m] and whether it scanned (as
        :func:`~qprover.control.kernels.stack_front`); the code and the cells visited
        (:func:`_allocation`), or :data:`LOW_SPEED`; whether the allocation is
        saturated; whether the wheel layer capped a slip; the allocation's time [s]
        (``0`` unless it answered). When the code is not positive, only the first
        layer ran.
    """
    s_arc, scanned = stack_front(t, mx, my, mpsi, mvx, mvy, myaw, hold, s_proj, a.gains,
                                 a.profile, a.segs, a.knots, a.ends, a.gl, a.out,
                                 wheel_speeds, a.geo, a.prm, a.traction)
    if abs(mvx) < low_speed < a.out[_V_REF]:  # stalled while the reference moves
        return s_arc, scanned, LOW_SPEED, 0, False, False, 0.0
    t0 = monotonic_s(a.clock)
    code, visited, sat = _allocation(pinv, hot, walk, exhaustive, a)
    if code <= NEEDS_SOLVER:
        return s_arc, scanned, code, visited, sat, False, 0.0
    t_alloc = monotonic_s(a.clock) - t0
    return s_arc, scanned, code, visited, sat, _wheel_layer(a, wheel_speeds), t_alloc


@jit
def _allocation(pinv: bool, hot: bool, walk: int, exhaustive: bool, a: Any
                ) -> tuple[int, int, bool]:
    """DP* of the request ``a.out`` into ``a.x``: ``(code, cells visited, saturated)``.

    With ``pinv`` the code is 1 (answered) or 2 (answered, a wheel on or beyond a bound:
    saturated), or :data:`~qprover.allocation.cells.NEEDS_SOLVER` when the request or its
    answer is not finite (the stack then allocates layered, and falls back as that path
    does); else the cells' code.
    """
    out = a.out
    tr = a.traction
    if pinv:
        x = a.x
        code = pinv_on_request(out[_F_X] + 0.0, out[_M_PSI] + 0.0, tr[1], tr[3], tr[4],
                               a.a, a.rows, x)
        if code == BAD_REQUEST or not math.isfinite(x[0] + x[1] + x[2] + x[3]):
            return NEEDS_SOLVER, 0, False
        return code, 0, code == 2
    return solve_on_cells(out[_F_X] + 0.0, out[_M_PSI] + 0.0, tr[1], tr[3], tr[4],
                          a.consts, hot, walk, exhaustive, a.cell, a.x)


@jit
def _wheel_layer(a: Any, wheel_speeds: NDArray[np.float64]) -> bool:
    """DP* = the allocator's answer ``a.x``, then
    :func:`~qprover.control.kernels.wheel_torques`; returns "capped"."""
    dp = a.dp
    x = a.x
    for i in range(4):
        dp[i] = x[i]
    return wheel_torques(dp, a.traction, a.r_r, a.s_max, a.f_max, a.inv_h, a.knots_s,
                         a.knots_ds, wheel_speeds, a.pi_prm, a.servo)


@jit
def period_log(a: Any, flags: tuple[float, float, float, float], row: NDArray[np.float64],
               start: int) -> None:
    """:func:`~qprover.control.kernels.stack_log` on the arrays of ``a`` (a
    :class:`PeriodArgs`): the stack's log row, one argument for its four blocks."""
    stack_log(a.out, a.dp, a.traction, a.servo, flags, row, start)


#: ``low_speed`` for a stack without a low-speed allocator.
NO_LOW_SPEED = -math.inf

#: Whether stacks take the fused period by default: not under ``NUMBA_DISABLE_JIT``,
#: and only on Linux, where :func:`~qprover.compiled.monotonic_s` is bound.
FUSED_PERIOD = sys.platform.startswith("linux") and not getattr(numba.config, "DISABLE_JIT",
                                                                 False)
