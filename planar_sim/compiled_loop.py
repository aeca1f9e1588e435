"""The closed loop's control periods in one compiled call: the runner's hot path.

:meth:`~planar_sim.runner.ClosedLoop.run` runs a control period as calls from Python:
the measurement, the stack's period (one compiled call for the model-based, adaptive
and baseline stacks, :mod:`qprover.control.period`), three log writes and the plant's
step (two compiled calls around pymunk's ``cpSpaceStep``, :mod:`planar_sim.substep`).
Each call is a kernel; the Python around them costs as much as the kernels do.
:func:`run_periods` runs many periods in one call: the same kernels, in the same order,
on the same arrays, so a run's log is the same to the last bit as the Python loop's
(``tests/test_compiled_loop.py``).

It covers the case that costs the most and varies the least, and hands everything
else back to the Python loop:

* the plant: the memory body with one sub-step per physics step, a uniform soil and
  no load transfer (:meth:`Simulator.plant_parts <planar_sim.simulator.Simulator.plant_parts>`),
  and ideal sensors;
* the stack: a :class:`~qprover.control.model_based.ModelBasedStack`, an
  :class:`~qprover.control.adaptive.AdaptiveStack` without excitation or the
  :class:`~qprover.control.baseline.BaselineStack` whose periods are fused
  (``loop_plan()``, :class:`~qprover.control.base.LoopPlan`; :func:`stack_step`,
  :func:`stack_tail` and :func:`stack_log_row` pick the stack's kernels by the type of
  its argument struct);
* a period stops the call, at a named point (:class:`Phase`), when the stack's
  allocation has no compiled answer (OSQP, the low-speed allocator, a request that is
  not finite), when the adaptive stack's estimator closes a window or is due a rebuild
  (the fit and the rebuild stay in Python), when the torques are not finite (the plant
  then refuses them), or when the plant's step would diverge (the Python step then
  raises the named error). The Python loop finishes that period from that point and
  the call resumes at the next.

``cpSpaceStep`` is bound by name (:func:`llvmlite.binding.add_symbol`, at import), so
the kernel caches on disk like the others.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import llvmlite.binding as llvm
import numba
import numpy as np
from numba.core import types
from numba.extending import overload
from numpy.typing import NDArray

from qprover.allocation.cells import FREE_CELL_ANSWERED, HOT_CELL_ANSWERED, NEEDS_SOLVER
from qprover.compiled import jit, put
from qprover.control.kernels import ServoRow
from qprover.control.period import (
    AdaptiveArgsType,
    BaselineArgsType,
    PeriodArgsType,
    adaptive_tail,
    baseline_period,
    period_log,
    stack_period,
)
from qprover.control.stack import StackBase

from .body import chipmunk_lib
from .substep import read_body_frame, wheels_and_drive
from .wheel_kernel import log_pose, plant_log

__all__ = ["COMPILED_LOOP", "CompiledLoop", "Count", "Phase", "State", "compiled_loop",
           "log_io", "run_periods", "stack_log_row", "stack_step", "stack_tail"]


class Phase(enum.IntEnum):
    """Where :func:`run_periods` stopped (``Count.PHASE``), for the period ``k`` it
    returns."""

    #: Every period of the call ran; ``k`` is the first not run.
    DONE = 0
    #: Period ``k`` ran the stack's first layer only (``stack_period``'s code is not
    #: positive, ``Count.CODE``): the stack finishes it, then the log and the plant.
    FRONT = 1
    #: Period ``k``'s controller ran, but its torques are not finite: neither logged
    #: nor stepped.
    TORQUES = 2
    #: Period ``k`` is logged and ``Count.STEPS_DONE`` of its physics steps ran; the
    #: next one would diverge (nothing of it was committed).
    PLANT = 3
    #: Period ``k`` has not begun (the stack cannot fuse its periods now): the Python
    #: loop runs it whole.
    PYTHON = 4
    #: Period ``k``'s stack ran its period, then its tail handed the rest back
    #: (``stack_tail``: the adaptive stack's estimator closed a window, met an input
    #: that is not finite, or is due a rebuild; ``Count.CODE``): the stack finishes it
    #: (``finish_tail``), then the log and the plant.
    TAIL = 5


class Count(enum.IntEnum):
    """The rows of :func:`run_periods`' int64 block (counts since the call began, then
    where it stopped)."""

    SUBSTEPS = 0  #: physics sub-steps committed
    SWAPPED = 1  #: 1 when the wheel state and its scratch end swapped
    SCANNED = 2  #: periods whose projection fell back to a scan
    FUSED = 3  #: periods the stack ran whole (its fused periods)
    HOT = 4  #: cell answers by the hot start's cell
    FREE = 5  #: cell answers by another cell
    ENUMERATED = 6  #: cell answers that needed the enumeration
    PHASE = 7  #: the :class:`Phase`
    CODE = 8  #: ``stack_period``'s code at :attr:`Phase.FRONT`, the tail's at :attr:`Phase.TAIL`
    STEPS_DONE = 9  #: physics steps of period k done at :attr:`Phase.PLANT`


class State(enum.IntEnum):
    """The rows of :func:`run_periods`' float64 block, read at the call's start and
    written as the periods run."""

    X = 0  #: position of G, world frame [m]
    Y = 1
    PSI = 2  #: heading [rad]
    U = 3  #: velocity of G in the body frame [m/s]
    W = 4
    R = 5  #: yaw rate [rad/s]
    COS = 6  #: cos psi
    SIN = 7  #: sin psi
    AX = 8  #: body-frame acceleration of G over the last sub-step [m/s^2]
    AY = 9
    S_PROJ = 10  #: the projector's arc position [m]
    SATURATED = 11  #: the last period's "saturated" flag (1.0 or 0.0)
    CAPPED = 12  #: the last period's "slip capped" flag
    ALLOC_TIME = 13  #: the last period's allocation time [s]


_TORQUE = ServoRow.TORQUE
#: The model-based stack's log fields (``StackBase.LOG_FIELDS``): the adaptive stack's
#: estimate follows them.
_N_STACK_LOG = len(StackBase.LOG_FIELDS)
# The layouts' rows as plain ints (a kernel's globals are compile-time constants).
_SUBSTEPS, _SWAPPED, _SCANNED, _FUSED, _HOT, _FREE, _ENUMERATED, _PHASE, _CODE, _STEPS = (
    int(m) for m in Count)
(_X, _Y, _PSI, _U, _W, _R, _COS, _SIN, _AX, _AY, _S_PROJ, _SAT, _CAPPED,
 _ALLOC_TIME) = (int(m) for m in State)
_FRONT = int(Phase.FRONT)
_TORQUES = int(Phase.TORQUES)
_PLANT = int(Phase.PLANT)
_TAIL = int(Phase.TAIL)
_DONE = int(Phase.DONE)


def _bind_space_step() -> bool:
    """Register ``cpSpaceStep``'s address under its name for the JIT (False when
    pymunk's cffi ``lib`` lacks it: no compiled loop)."""
    lib, ffi = chipmunk_lib()
    if lib is None:
        return False
    llvm.add_symbol("cpSpaceStep", int(ffi.cast("uintptr_t", ffi.addressof(lib, "cpSpaceStep"))))
    return True


#: Whether the runner takes the compiled loop where it applies: not under
#: ``NUMBA_DISABLE_JIT`` (its StructRef arguments need the compiler), and only with a
#: pymunk whose cffi ``lib`` has ``cpSpaceStep``.
COMPILED_LOOP = not getattr(numba.config, "DISABLE_JIT", False) and _bind_space_step()

#: Chipmunk's ``void cpSpaceStep(cpSpace *space, cpFloat dt)``, the pointer as an integer.
_space_step: Any = types.ExternalFunction("cpSpaceStep", types.void(types.intp, types.float64))


def stack_step(
    t: float, mx: float, my: float, mpsi: float, mvx: float, mvy: float, myaw: float,
    hold: bool, s_proj: float, pinv: bool, hot: bool, walk: int, exhaustive: bool,
    low_speed: float, wheel_speeds: NDArray[np.float64], pa: Any,
) -> tuple[float, bool, int, int, bool, bool, float]:
    """The stack's part of a period in :func:`run_periods`, by the type of ``pa``:
    :func:`~qprover.control.period.stack_period` for a ``PeriodArgs`` (a model-based
    stack), :func:`~qprover.control.period.baseline_period` for a ``BaselineArgs`` (the
    baseline, whose allocation always answers: code 1). Compiled only (a numba
    overload); it returns what ``stack_period`` returns."""
    raise NotImplementedError("stack_step runs inside compiled code only")


@overload(stack_step)
def _stack_step(t: Any, mx: Any, my: Any, mpsi: Any, mvx: Any, mvy: Any, myaw: Any,
                hold: Any, s_proj: Any, pinv: Any, hot: Any, walk: Any, exhaustive: Any,
                low_speed: Any, wheel_speeds: Any, pa: Any) -> Any:
    if isinstance(pa, PeriodArgsType):
        def model_based(t: Any, mx: Any, my: Any, mpsi: Any, mvx: Any, mvy: Any, myaw: Any,
                        hold: Any, s_proj: Any, pinv: Any, hot: Any, walk: Any,
                        exhaustive: Any, low_speed: Any, wheel_speeds: Any, pa: Any) -> Any:
            return stack_period(t, mx, my, mpsi, mvx, mvy, myaw, hold, s_proj, pinv, hot,
                                walk, exhaustive, low_speed, wheel_speeds, pa)
        return model_based
    if isinstance(pa, AdaptiveArgsType):
        def adaptive(t: Any, mx: Any, my: Any, mpsi: Any, mvx: Any, mvy: Any, myaw: Any,
                     hold: Any, s_proj: Any, pinv: Any, hot: Any, walk: Any,
                     exhaustive: Any, low_speed: Any, wheel_speeds: Any, pa: Any) -> Any:
            return stack_period(t, mx, my, mpsi, mvx, mvy, myaw, hold, s_proj, pinv, hot,
                                walk, exhaustive, low_speed, wheel_speeds, pa.period)
        return adaptive
    if isinstance(pa, BaselineArgsType):
        def baseline(t: Any, mx: Any, my: Any, mpsi: Any, mvx: Any, mvy: Any, myaw: Any,
                     hold: Any, s_proj: Any, pinv: Any, hot: Any, walk: Any,
                     exhaustive: Any, low_speed: Any, wheel_speeds: Any, pa: Any) -> Any:
            s_arc, scanned, sat, t_alloc = baseline_period(t, mx, my, mpsi, mvx, mvy, myaw,
                                                           hold, s_proj, wheel_speeds, pa)
            return s_arc, scanned, 1, 0, sat, False, t_alloc
        return baseline
    return None


def stack_tail(pa: Any, t: float, mvx: float, mvy: float, myaw: float,
               wheel_speeds: NDArray[np.float64]) -> tuple[bool, int]:
    """The stack's part after its period in :func:`run_periods`: for an
    ``AdaptiveArgs`` the estimator's sample (:func:`~qprover.control.period.
    adaptive_tail`, which may hand the period back), for the others nothing
    (``(False, 0)``). Compiled only (a numba overload)."""
    raise NotImplementedError("stack_tail runs inside compiled code only")


@overload(stack_tail)
def _stack_tail(pa: Any, t: Any, mvx: Any, mvy: Any, myaw: Any, wheel_speeds: Any) -> Any:
    if isinstance(pa, AdaptiveArgsType):
        def adaptive(pa: Any, t: Any, mvx: Any, mvy: Any, myaw: Any,
                     wheel_speeds: Any) -> Any:
            return adaptive_tail(pa, t, mvx, mvy, myaw, wheel_speeds)
        return adaptive

    def nothing(pa: Any, t: Any, mvx: Any, mvy: Any, myaw: Any, wheel_speeds: Any) -> Any:
        return False, 0
    return nothing


def stack_log_row(pa: Any, flags: tuple[float, float, float, float],
                  row: NDArray[np.float64], start: int) -> None:
    """The stack's log row in :func:`run_periods`: :func:`~qprover.control.period.
    period_log`, and for an ``AdaptiveArgs`` the estimate after it (``EST_FIELDS``).
    Compiled only (a numba overload)."""
    raise NotImplementedError("stack_log_row runs inside compiled code only")


@overload(stack_log_row)
def _stack_log_row(pa: Any, flags: Any, row: Any, start: Any) -> Any:
    if isinstance(pa, AdaptiveArgsType):
        def adaptive(pa: Any, flags: Any, row: Any, start: Any) -> Any:
            period_log(pa.period, flags, row, start)
            est = pa.est
            b = start + _N_STACK_LOG
            for i in range(est.shape[0]):
                row[b + i] = est[i]
        return adaptive

    def plain(pa: Any, flags: Any, row: Any, start: Any) -> Any:
        period_log(pa, flags, row, start)
    return plain


@jit
def log_io(
    row: NDArray[np.float64], start: int, x: float, y: float, psi: float, vx: float,
    vy: float, yaw_rate: float, wheel_speeds: NDArray[np.float64],
    torques: NDArray[np.float64], wheels: int,
) -> None:
    """The measurement's pose and velocities into ``row[start : start + 6]``, then its
    wheel speeds [rad/s] and the torques [N m] into ``row[wheels : wheels + 8]`` (the
    runner's own log columns). Both arrays must hold four values
    (``validation.four``): a kernel does not bounds-check."""
    log_pose(row, start, x, y, psi, vx, vy, yaw_rate)
    for i in range(4):
        row[wheels + i] = wheel_speeds[i]
        row[wheels + 4 + i] = torques[i]


@jit
def run_periods(
    k0: int, k1: int, Tc: float, nsub: int, h: float, torque_limit: float, sub: Any,
    st: NDArray[np.float64], st_n: NDArray[np.float64], space: int, pa: Any, pinv: bool,
    hot: bool, walk: int, exhaustive: bool, low_speed: float, hold: bool, fallbacks: float,
    buf: NDArray[np.float64], first: int, nsim: int, ws: NDArray[np.float64],
    f: NDArray[np.float64], c: NDArray[np.int64], tau_out: NDArray[np.float64],
) -> int:
    """Control periods ``k0 .. k1 - 1`` of the closed loop; returns the period it
    stopped at (``k1`` when all ran, :attr:`Phase.DONE`).

    Per period k, at t = k Tc [s], as the runner's Python loop does it: the ideal
    measurement (the body's state ``f`` and the wheel speeds ``st[WheelState.OMEGA]``,
    copied into ``ws``); :func:`~qprover.control.period.stack_period` on the stack's
    arguments ``pa``; the log row ``buf[k]`` (:func:`log_io`, the plant's
    :func:`~planar_sim.wheel_kernel.plant_log` at ``first + 6``, the stack's
    :func:`~qprover.control.period.period_log` at ``first + 14 + nsim``); the torques
    saturated at ``+-torque_limit`` [N m] and ``nsub`` physics steps of h [s]
    (:func:`~planar_sim.substep.wheels_and_drive`, ``cpSpaceStep`` on the space at
    address ``space``, :func:`~planar_sim.substep.read_body_frame`).

    ``pinv`` .. ``low_speed`` are ``stack_period``'s, ``hold`` the stack's
    ``integrator_hold``, ``fallbacks`` its fallback count (logged). ``f`` (:class:`State`)
    carries the body's state, the projector's arc position and the last period's flags
    in and out; ``c`` (:class:`Count`, zero at the call) receives the counts and where
    the call stopped. The wheel state ``st`` and its scratch ``st_n`` swap at each
    committed sub-step (``Count.SWAPPED`` says how they end). At :attr:`Phase.TORQUES`
    and :attr:`Phase.PLANT` the period's torques [N m], before saturation, are copied
    into ``tau_out``.
    """
    X, Y, psi, u, w, r, cs, sn = f[_X], f[_Y], f[_PSI], f[_U], f[_W], f[_R], f[_COS], f[_SIN]
    s_proj = f[_S_PROJ]
    saturated = f[_SAT] > 0.5
    cur = st
    nxt = st_n
    swapped = 0
    tau = pa.servo[_TORQUE]
    lim = torque_limit
    for k in range(k0, k1):
        t = k * Tc
        for i in range(4):
            ws[i] = cur[0, i]
        s_arc, scanned, code, visited, sat, capped, t_alloc = stack_step(
            t, X, Y, psi, u, w, r, hold and saturated, s_proj, pinv, hot, walk, exhaustive,
            low_speed, ws, pa)
        s_proj = s_arc
        f[_S_PROJ] = s_arc
        if scanned:
            c[_SCANNED] += 1
        if code <= NEEDS_SOLVER:
            c[_PHASE] = _FRONT
            c[_CODE] = code
            c[_SWAPPED] = swapped
            return k
        if not pinv:
            if code == HOT_CELL_ANSWERED:
                c[_HOT] += 1
            else:
                c[_FREE] += 1
            if visited < 0:
                c[_ENUMERATED] += 1
        c[_FUSED] += 1
        saturated = sat or capped
        f[_SAT] = 1.0 if saturated else 0.0
        f[_CAPPED] = 1.0 if capped else 0.0
        f[_ALLOC_TIME] = t_alloc
        hand_back, tail_code = stack_tail(pa, t, u, w, r, ws)
        if hand_back:
            c[_PHASE] = _TAIL
            c[_CODE] = tail_code
            c[_SWAPPED] = swapped
            return k
        g0 = tau[0]
        g1 = tau[1]
        g2 = tau[2]
        g3 = tau[3]
        if not math.isfinite(g0 + g1 + g2 + g3):
            tau_out[:] = tau
            c[_PHASE] = _TORQUES
            c[_SWAPPED] = swapped
            return k
        row = buf[k]
        log_io(row, first, X, Y, psi, u, w, r, ws, tau, first + 6 + nsim)
        plant_log(cur, sub.geo, sub.prm, X, Y, psi, u, w, r, row, first + 6)
        stack_log_row(pa, (f[_SAT], 0.0, fallbacks, t_alloc), row, first + 14 + nsim)
        gam = (lim if g0 > lim else (-lim if g0 < -lim else g0),
               lim if g1 > lim else (-lim if g1 < -lim else g1),
               lim if g2 > lim else (-lim if g2 < -lim else g2),
               lim if g3 > lim else (-lim if g3 < -lim else g3))
        for j in range(nsub):
            _, ax, ay, bad = wheels_and_drive(sub, u, w, r, cs, sn, gam, cur, nxt)
            if bad >= 0:
                tau_out[:] = tau
                c[_PHASE] = _PLANT
                c[_STEPS] = j
                c[_SWAPPED] = swapped
                return k
            _space_step(space, h)
            (X, Y, psi, u, w, r), (cs, sn) = read_body_frame(sub)
            tmp = cur
            cur = nxt
            nxt = tmp
            swapped ^= 1
            c[_SUBSTEPS] += 1
            put(f, _X, (X, Y, psi, u, w, r, cs, sn, ax, ay))  # State's order
    c[_PHASE] = _DONE
    c[_SWAPPED] = swapped
    return k1


@dataclass
class CompiledLoop:
    """:func:`run_periods` bound to one simulator and one stack (see
    :func:`compiled_loop`): it gathers their arguments before a call and hands the
    state back to them after it, so that between calls both are as the Python loop
    leaves them."""

    sim: Any
    ctrl: Any
    nsub: int
    Tc: float
    first: int
    nsim: int

    def __post_init__(self) -> None:
        self._f = np.zeros(len(State))
        self._c = np.zeros(len(Count), dtype=np.int64)
        self._ws = np.zeros(4)
        #: The torques [N m] of the last call's :attr:`Phase.TORQUES` or
        #: :attr:`Phase.PLANT` period, as the stack returned them (before saturation).
        self.torques = np.zeros(4)
        #: ``stack_period``'s code at the last call's :attr:`Phase.FRONT` period, or
        #: the stack tail's at :attr:`Phase.TAIL`.
        self.code = 0
        #: The physics steps of the last call's :attr:`Phase.PLANT` period that ran.
        self.steps_done = 0

    def run(self, k0: int, k1: int, buf: NDArray[np.float64]) -> tuple[int, Phase]:
        """Run periods ``k0 .. k1 - 1`` into the log ``buf``; return the period it
        stopped at and the :class:`Phase` of that period (``(k1, DONE)`` when all ran)."""
        plan = self.ctrl.loop_plan()
        parts = self.sim.plant_parts()
        if plan is None or parts is None:  # not now: this period in Python
            return k0, Phase.PYTHON
        f = self._f
        c = self._c
        c[:] = 0
        self.sim.read_state_into(f)
        f[State.S_PROJ] = plan.s_proj
        f[State.SATURATED] = 1.0 if plan.saturated else 0.0
        ws = parts.wheels
        k = run_periods(k0, k1, self.Tc, self.nsub, parts.h, parts.torque_limit, parts.sub,
                        ws.st, ws.st_n, parts.space, plan.args, plan.pinv, plan.hot, plan.walk,
                        plan.exhaustive, plan.low_speed, plan.hold, float(plan.fallbacks),
                        buf, self.first, self.nsim, self._ws, f, c, self.torques)
        self.sim.commit_state(f, int(c[Count.SUBSTEPS]), bool(c[Count.SWAPPED]))
        phase = Phase(int(c[Count.PHASE]))
        self.code = int(c[Count.CODE])
        self.steps_done = int(c[Count.STEPS_DONE])
        # the last period whose controller ran in the call (at FRONT the stack's own
        # finish of period k sets its time)
        last = k if phase in (Phase.TORQUES, Phase.PLANT, Phase.TAIL) else k - 1
        self.ctrl.record_loop(
            s_proj=float(f[State.S_PROJ]), scanned=int(c[Count.SCANNED]),
            periods=int(c[Count.FUSED]),
            answers={HOT_CELL_ANSWERED: int(c[Count.HOT]), FREE_CELL_ANSWERED: int(c[Count.FREE])},
            enumerated=int(c[Count.ENUMERATED]), t=last * self.Tc,
            saturated=bool(f[State.SATURATED] > 0.5), capped=bool(f[State.CAPPED] > 0.5),
            alloc_time=float(f[State.ALLOC_TIME]))
        return k, phase


def compiled_loop(sim: Any, ctrl: Any, nsub: int, Tc: float, first: int,
                  nsim: int) -> CompiledLoop | None:
    """A :class:`CompiledLoop` for this simulator and stack, or None where it does not
    apply (see the module docstring): the runner then runs every period in Python."""
    if not COMPILED_LOOP or sim.plant_parts() is None:
        return None
    loop_plan = getattr(ctrl, "loop_plan", None)
    if not callable(loop_plan) or loop_plan() is None:
        return None
    return CompiledLoop(sim, ctrl, nsub, Tc, first, nsim)
