"""The predictive stacks ``predictive/<allocator>``: a receding-horizon LTV-MPC in place
of the trajectory law of Eqs. 8-12, with the layers below it kept.

One control period (1 kHz by default)::

    tracking (Eqs. 8-12) and traction update   as in the model-based stack: d, s_arc,
                                               F_l_hat, lower, upper (and the fallback F*)
    every 1 / mpc_rate_hz:                      the MPC (qprover.predictive.mpc) from the
                                               measured state and the lateral estimate:
                                               a plan of drawbar pulls DP_0 .. DP_{N-1}
    F* = (sum DP_0, -sum y_i DP_0,i + (A_l F_l_hat)_psi)
                                               the plan's traction wrench, re-allocated
    DP* = allocate(F*, F_l_hat, lower, upper)   every period with the current bounds
    s* = F_t^-1(DP* + sigma R_r), SlipPI       unchanged (Eqs. 3, 5, Fig. 9)

With ``merge_allocation=True`` the plan's DP_0 (clipped to the current bounds) is DP*
itself and the allocator is not called. A solver failure (OSQP not solved, a non-finite
answer or an exception) falls back to the paper's law (the trajectory controller's F*,
which runs every period) until the next solve, and is counted
(:attr:`PredictiveStack.mpc_fallback_count`).

The log and the diagnostics give, as ``F_X`` and ``M_psi``, the wrench the wheels were
asked for this period: the plan's F* while the plan acts, the paper's law otherwise.
The paper's law's own F* is always in ``law_F_X`` and ``law_M_psi``.

Options (keywords of :func:`qprover.control.get`; every bad value raises
:class:`~qprover.errors.ParameterError` naming the option): ``horizon_s`` (default
1.0 s), ``model_dt`` (0.04 s), ``substeps`` (2), ``mpc_rate_hz`` (50 Hz, a divisor of
``rate_hz``), ``weights`` (a dict of ``cross_track`` [1/m^2], ``heading`` [1/rad^2],
``speed`` [s^2/m^2], ``along_track`` [1/m^2], ``force`` [1/N^2], ``rate`` [1/N^2],
``terminal`` [-]), ``stall_guard`` (0.4 m/s: below it, while the reference moves
faster, the paper's law acts), ``stall_guard_release`` (m/s, default ``stall_guard``
+ 0.05 m/s: the speed above which the plan acts again), ``speed_planning`` (False),
``lateral_accel_limit`` (m/s^2, default 0.9 of the soil's 4 mu_ls F_n / m),
``merge_allocation`` (False), ``formulation`` (``"condensed"``), ``servo_tau``
(0.005 s), ``osqp_settings`` (a dict merged into
:data:`~qprover.predictive.mpc.DEFAULT_OSQP`), plus every option of
:class:`~qprover.control.model_based.ModelBasedStack`.
"""

from __future__ import annotations

import contextlib
import sys
import time
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from .._osqp import describe as _describe
from .._osqp import refused_settings
from .._quiet import NULL_STREAM
from ..errors import ParameterError
from ..measurement import Measurement, checked_wheel_speeds
from ..physics import lateral_moment
from ..predictive import mpc
from ..predictive.model import IX_Q, IX_WL, IX_WR, NU, NX, pack_prm
from ..registry import passes_options_to_base
from ..terramechanics import SLIP_SPEED_FLOOR, Soil
from ..trajectory.base import Reference
from ..validation import check_choice, check_range
from ..vehicle import VehicleParams
from . import kernels
from .model_based import ModelBasedStack

__all__ = ["DEFAULT_WEIGHTS", "PLAN_HOLDS", "STALL_GUARD_BAND", "PredictiveStack"]

_F_X = int(kernels.TrackingOut.F_X)
#: Where F_X and M_psi stand in the stacks' log row.
_LOG_F_X = ModelBasedStack.LOG_FIELDS.index("F_X")
_LOG_M_PSI = ModelBasedStack.LOG_FIELDS.index("M_psi")
_M_PSI = int(kernels.TrackingOut.M_PSI)

#: Default cost weights of the MPC (see the module docstring for their units).
DEFAULT_WEIGHTS: dict[str, float] = {
    "cross_track": 800.0,
    "heading": 50.0,
    "speed": 40.0,
    "along_track": 5.0,
    "force": 1e-4,
    "rate": 0.03,
    "terminal": 20.0,
}

_SOLVED = (1, 2)  # OSQP_SOLVED, OSQP_SOLVED_INACCURATE

#: Allocators with priority weights: for them the stall guard's recovery is on by default.
_WEIGHTED = ("qp", "qp-exact")
#: The stall guard's default hysteresis [m/s]: an engaged guard lets go only above
#: ``stall_guard + STALL_GUARD_BAND`` (``docs/results.md``, *The stall guard's chatter*).
STALL_GUARD_BAND = 0.05

#: The ways of reading the plan between solves (:class:`PredictiveStack`'s ``plan_hold``).
PLAN_HOLDS = ("zero", "linear", "ramp")


def _check_osqp_settings(owner: str, given: dict[str, Any], merged: dict[str, Any]) -> None:
    """Set up OSQP once on a one-variable QP with ``merged``, so that a misspelt or
    refused setting is a :class:`ParameterError` at construction, not a failure of every
    solve of the run (each of which would fall back to the paper's law)."""
    one = sp.csc_matrix(np.ones((1, 1)))
    try:
        with contextlib.redirect_stdout(NULL_STREAM):  # type: ignore[type-var]  # OSQP prints its refusal
            osqp.OSQP().setup(one, np.zeros(1), one, -np.ones(1), np.ones(1), **merged)
    except (ValueError, TypeError, AssertionError, osqp.OSQPException) as exc:
        raise ParameterError(refused_settings(f"{owner}.osqp_settings", given, exc)) from None


@passes_options_to_base  # its **options are the model-based stack's
class PredictiveStack(ModelBasedStack):
    """LTV-MPC on OSQP above the allocation, traction control and slip servo.

    Parameters
    ----------
    vehicle, soil, reference
        As for :class:`ModelBasedStack`; the reference must be a compiled path
        (every built-in reference is).
    horizon_s : float
        Prediction horizon [s] (a whole number of ``model_dt``).
    model_dt : float
        Step of the prediction model [s].
    substeps : int
        Sub-steps of the model per step (the plant's scheme).
    mpc_rate_hz : float
        Rate of the MPC [Hz]; ``rate_hz / mpc_rate_hz`` must be a whole number.
    weights : dict, optional
        Cost weights, merged into :data:`DEFAULT_WEIGHTS`.
    speed_planning : bool
        Cap the speed reference over the horizon at ``sqrt(a_lat / |kappa|)`` (default
        False: the reference's own speed, as the paper's stacks).
    lateral_accel_limit : float, optional
        a_lat [m/s^2] of the speed planning (default 0.9 * 4 mu_ls F_n / m).
    merge_allocation : bool
        Use the plan's DP_0 as DP* (clipped) instead of re-allocating its wrench.
    formulation : str
        ``"condensed"`` (default) or ``"sparse"`` (:mod:`qprover.predictive.mpc`).
    servo_tau : float
        Time constant [s] of the model's ideal slip servo (below the torque limit). Keep
        it at 10 ms or below: the model's body step is explicit, and from 20 ms on the
        first solves of a start from rest are ill-posed (``docs/results.md``, *The
        prediction model's servo lag*).
    stall_guard : float
        Speed [m/s] below which, while the reference moves faster, the paper's law acts
        instead of the plan (default 0.4 m/s; 0: off), like the model-based stack's
        ``low_speed``: a guard against the stall at low speed in tight bends, where the
        rover cannot pivot (``docs/control.md``). Periods under the guard are counted
        (:attr:`guard_steps`), and so are its engagements (:attr:`guard_engagements`).
    stall_guard_release : float, optional
        Speed [m/s] above which an engaged guard lets the plan act again, at least
        ``stall_guard`` (default: ``stall_guard`` + :data:`STALL_GUARD_BAND`, 0.45 m/s;
        ``stall_guard`` itself: no hysteresis). Without hysteresis a rover that the plan
        slows and the paper's law speeds up rides the guard's speed, and the guard
        switches every few periods (``docs/results.md``, *The stall guard's chatter*).
    iterations : int
        Linearisations per solve (1: LTV-MPC about the shifted plan; more: SQP
        iterations, each about the previous iterate).
    osqp_settings : dict, optional
        OSQP settings merged into :data:`~qprover.predictive.mpc.DEFAULT_OSQP`.
    plan_hold : str
        How the plan's pulls are read between solves (:data:`PLAN_HOLDS`): ``"zero"``
        (default) holds the plan's step the period lies in, as the prediction model
        does; ``"linear"`` interpolates between the plan's steps (a first-order hold);
        ``"ramp"`` goes from the pull applied before the solve to the plan's over one
        solve period, so the pull asked of the wheels does not jump at a solve.
    **options
        The options of :class:`ModelBasedStack` (``allocator`` included). With the
        ``qp`` and ``qp-exact`` allocators, ``low_speed_allocator_options`` defaults to
        the forward-force priority ``{"weights": (3, 1 / b)}`` below ``low_speed`` = 0.3
        m/s (the model-based stack's stall recovery; pass None, or False from a scenario
        file, to turn it off).
    """

    def __init__(
        self,
        vehicle: VehicleParams | None = None,
        soil: Soil | None = None,
        reference: Reference | None = None,
        *,
        horizon_s: float = 1.0,
        model_dt: float = 0.04,
        substeps: int = 2,
        mpc_rate_hz: float = 50.0,
        weights: dict[str, float] | None = None,
        speed_planning: bool = False,
        lateral_accel_limit: float | None = None,
        merge_allocation: bool = False,
        formulation: str = "condensed",
        servo_tau: float = 0.005,
        iterations: int = 1,
        stall_guard: float = 0.4,
        stall_guard_release: float | None = None,
        osqp_settings: dict[str, Any] | None = None,
        plan_hold: str = "zero",
        **options: Any,
    ) -> None:
        if options.get("allocator", "pinv") in _WEIGHTED and "low_speed_allocator_options" \
                not in options:
            # The guard's recovery: a forward-force priority below low_speed (the
            # model-based stack's opt-in stall recovery, on by default here).
            b = (vehicle or VehicleParams.paper()).b
            options["low_speed_allocator_options"] = {"weights": (3.0, 1.0 / b)}
            options.setdefault("low_speed", 0.3)
        super().__init__(vehicle, soil, reference, **options)
        owner = "PredictiveStack"
        self.name = self.name.replace("model-based/", "predictive/")
        self.model_dt = check_range(owner, "model_dt", model_dt, gt=0.0, le=0.2, unit="s")
        self.horizon_s = check_range(owner, "horizon_s", horizon_s, gt=0.0, le=5.0, unit="s")
        n = self.horizon_s / self.model_dt
        N = round(n)
        if N < 2 or abs(n - N) > 1e-9 * n:
            raise ParameterError(
                f"{owner}.horizon_s = {horizon_s!r}: expected a whole number (>= 2) of "
                f"model_dt = {self.model_dt:g} s")
        self.N = N
        if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= 50:
            raise ParameterError(f"{owner}.substeps = {substeps!r}: expected an int in [1, 50]")
        self.substeps = substeps
        self.mpc_rate_hz = check_range(owner, "mpc_rate_hz", mpc_rate_hz, gt=0.0,
                                       le=self.rate_hz, unit="Hz")
        ratio = self.rate_hz / self.mpc_rate_hz
        self._every = round(ratio)
        if abs(ratio - self._every) > 1e-9 * ratio:
            raise ParameterError(
                f"{owner}.mpc_rate_hz = {mpc_rate_hz!r}: expected a divisor of rate_hz = "
                f"{self.rate_hz:g} Hz")
        if weights is not None and not isinstance(weights, dict):
            raise ParameterError(f"{owner}.weights = {weights!r}: expected a dict")
        wts = dict(DEFAULT_WEIGHTS)
        for key, val in (weights or {}).items():
            if key not in DEFAULT_WEIGHTS:
                raise ParameterError(
                    f"{owner}.weights.{key} is not a weight: expected one of "
                    f"{sorted(DEFAULT_WEIGHTS)}")
            wts[key] = check_range(owner, f"weights.{key}", val, ge=0.0)
        if wts["cross_track"] <= 0.0:
            raise ParameterError(f"{owner}.weights.cross_track = {wts['cross_track']!r}: "
                                 "expected > 0")
        if wts["terminal"] <= 0.0:
            raise ParameterError(f"{owner}.weights.terminal = {wts['terminal']!r}: "
                                 "expected > 0")
        self.weights = wts
        for flag, val in (("speed_planning", speed_planning),
                          ("merge_allocation", merge_allocation)):
            if not isinstance(val, bool):
                raise ParameterError(f"{owner}.{flag} = {val!r}: expected a bool")
        self.speed_planning = speed_planning
        self.merge_allocation = merge_allocation
        v = self.vehicle
        p = self.traction.patch
        a_max = 4.0 * p.mu_ls * p.Fn / v.total_mass
        self.lateral_accel_limit = (
            0.9 * a_max if lateral_accel_limit is None
            else check_range(owner, "lateral_accel_limit", lateral_accel_limit, gt=0.0,
                             unit="m/s^2"))
        if osqp_settings is not None and not isinstance(osqp_settings, dict):
            raise ParameterError(f"{owner}.osqp_settings = {osqp_settings!r}: expected a dict")
        self.osqp_settings = {**mpc.DEFAULT_OSQP, **(osqp_settings or {})}
        _check_osqp_settings(owner, osqp_settings or {}, self.osqp_settings)
        self.formulation = check_choice(owner, "formulation", formulation, mpc.FORMULATIONS)
        if isinstance(iterations, bool) or not isinstance(iterations, int) or not (
                1 <= iterations <= 10):
            raise ParameterError(f"{owner}.iterations = {iterations!r}: expected an int in "
                                 "[1, 10]")
        self.iterations = iterations
        self.stall_guard = check_range(owner, "stall_guard", stall_guard, ge=0.0, le=5.0,
                                       unit="m/s")
        release = (self.stall_guard + STALL_GUARD_BAND if stall_guard_release is None
                   else stall_guard_release)
        self.stall_guard_release = check_range(owner, "stall_guard_release", release,
                                               ge=self.stall_guard, le=10.0, unit="m/s")
        self.servo_tau = check_range(owner, "servo_tau", servo_tau, gt=0.0, le=1.0, unit="s")
        self.plan_hold = check_choice(owner, "plan_hold", plan_hold, PLAN_HOLDS)
        c = getattr(self.reference, "compiled", None)
        if c is None:
            raise ParameterError(
                f"{owner}: reference {self.reference!r} has no compiled path (the MPC "
                "projects its prediction with the compiled kernels)")
        self._ref = c
        tc = self.traction
        self.prm = pack_prm(
            m=v.total_mass, iz=v.yaw_inertia, r_r=p.R_r, f_m=p.F_m, l_over_k=p.l_over_K,
            L=p.l, mu_fn=p.mu_ls * p.Fn, d_ls=p.d_ls, d_max=tc.lateral_cap * p.d_ls,
            s_max=tc.s_max, floor=SLIP_SPEED_FLOOR, radius=v.radius, J=v.J,
            t_max=v.torque_limit, tau=self.servo_tau, b=v.b)
        #: The largest traction the slip cap gives [N] (the plan's bound, with R_r).
        self.traction_cap = min(p.traction(tc.s_max), v.torque_limit / v.radius)
        self.geo = np.array(v.wheel_positions, dtype=float).T.copy()
        self._y4 = self.geo[1].copy()
        self.structure: mpc.SparseStructure | mpc.CondensedStructure = (
            mpc.SparseStructure(N) if formulation == "sparse" else mpc.CondensedStructure(N))
        st = self.structure
        self._w = np.array([wts["cross_track"], wts["heading"], wts["speed"],
                            wts["along_track"], wts["force"],
                            wts["rate"], wts["terminal"], float(speed_planning),
                            self.lateral_accel_limit])
        self._xs = np.zeros((N + 1, NX))
        self._As = np.zeros((N, NX, NX))
        self._Bs = np.zeros((N, NX, NU))
        self._Pv = np.zeros(st.nP)
        self._Av = np.ones(st.nA)
        self._q = np.zeros(st.n)
        self._lo = np.zeros(st.m)
        self._hi = np.zeros(st.m)
        self._S = np.zeros((NX, N * NU))
        self._G = np.zeros((4, N * NU))
        self._H = np.zeros((N * NU, N * NU))
        self.nodes = np.zeros((N + 1, 9))
        self._x0 = np.zeros(NX)
        self._sig2 = np.zeros(NU)
        self._lo2 = np.zeros(NU)
        self._hi2 = np.zeros(NU)
        self.solve_times: list[float] = []
        self.mpc_times: list[float] = []
        #: Set to a list to record every QP solved, ``(P data, q, l, u, fresh)`` with
        #: ``fresh`` True on a new workspace (a replay that times the solver alone:
        #: ``benchmarks/bench_predictive.py``); cleared by :meth:`reset`.
        self.qp_log: list[tuple[Any, ...]] | None = None
        self._reset_mpc()

    # -- state ---------------------------------------------------------------------

    def _reset_mpc(self) -> None:
        self._solver: Any = None  # rebuilt at the first solve: each run starts afresh
        self._plan: NDArray[np.float64] | None = None  # (N, 4) [N]
        self._plan_t = 0.0
        self._dp_applied = np.zeros(NU)
        self._pull_from: tuple[float, float] | None = None  # "ramp": its start [N]
        self._use_plan = False
        self._count = 0
        self._guarded = False
        self.guard_steps = 0
        self.guard_engagements = 0
        self.mpc_fallback_count = 0
        self.mpc_solves = 0
        self._mpc_status = ""
        self._mpc_iter = 0
        self._mpc_time = 0.0
        self._wrench = (0.0, 0.0)  # F* asked of the wheels this period [N, N m]
        self._law = (0.0, 0.0)  # the paper's law's F* this period [N, N m]
        self.solve_times = []
        self.mpc_times = []
        if self.qp_log is not None:
            self.qp_log.clear()

    def _reset_layer(self) -> None:
        super()._reset_layer()
        if hasattr(self, "structure"):
            self._reset_mpc()

    # -- the MPC ---------------------------------------------------------------------

    def _nominal(self, t: float) -> NDArray[np.float64]:
        """The nominal inputs (N, 4): the last plan shifted to t, held at its end."""
        N = self.N
        plan = self._plan
        assert plan is not None
        shift = (t - self._plan_t) / self.model_dt
        idx = np.minimum(np.floor(shift + np.arange(N) + 1e-9).astype(np.int64), N - 1)
        return plan[idx]

    def _setup(self) -> None:
        st = self.structure
        P = st.P.copy()
        P.data = self._Pv[st.P_perm]
        A = st.A.copy()
        A.data = self._Av[st.A_perm]
        solver = osqp.OSQP()
        solver.setup(P, self._q, A, self._lo, self._hi, **self.osqp_settings)
        self._solver = solver

    def _solve_once(self, t: float, x0: NDArray[np.float64], ubar: NDArray[np.float64],
                    sig: NDArray[np.float64], lo2: NDArray[np.float64],
                    hi2: NDArray[np.float64]) -> tuple[bool, NDArray[np.float64] | None]:
        """Linearise about ``ubar`` (N, 2), fill the QP, solve it: ``(ok, plan)``."""
        c = self._ref
        mpc.linearise(self.prm, self.geo, self.model_dt, self.substeps, x0, ubar, sig, self._w, t,
                  self.reference.projector.arc_position,  # type: ignore[attr-defined]
                  c.segs, c.knots, c.ends, c.gl, c.profile, self._xs, self._As, self._Bs,
                  self.nodes)
        st = self.structure
        if isinstance(st, mpc.SparseStructure):
            mpc.fill_sparse(self._As, self._Bs, self.nodes, ubar, lo2, hi2, self._dp_applied,
                        self._w, st.pi, st.pj, self._Pv, self._q, self._Av, self._lo,
                        self._hi)
        else:
            mpc.fill_condensed(self._As, self._Bs, self.nodes, ubar, lo2, hi2, self._dp_applied,
                           self._w, self._S, self._G, self._H, self._Pv, self._q, self._lo,
                           self._hi)
        fresh = self._solver is None
        if self.qp_log is not None:
            self.qp_log.append((self._Pv[st.P_perm].copy(), self._q.copy(), self._lo.copy(),
                                self._hi.copy(), fresh))
        # OSQP prints what it has to say ("non-convex" at a failed set-up, "Polishing not
        # needed"): the failure is counted and its status kept, so the caller's stdout
        # stays clean, as with the allocators' back ends.
        old = sys.stdout
        sys.stdout = NULL_STREAM  # type: ignore[assignment]
        try:
            if fresh:
                self._setup()
            else:
                self._solver.update(q=self._q, l=self._lo, u=self._hi,
                                    Px=self._Pv[st.P_perm], Ax=self._Av[st.A_perm])
            self._solver.warm_start(x=np.zeros(st.n))
            res = self._solver.solve(raise_error=False)
        finally:
            sys.stdout = old
        info = res.info
        self._mpc_status = str(info.status)
        self._mpc_iter = int(info.iter)
        self.solve_times.append(float(info.solve_time) + float(info.update_time))
        self.mpc_solves += 1
        ok = int(info.status_val) in _SOLVED and res.x is not None
        plan = None
        if ok:
            du = np.asarray(res.x[st.off_u:]).reshape(self.N, NU)
            plan = ubar + du
            if not np.all(np.isfinite(plan)):
                ok = False
                plan = None
                self._mpc_status = f"non-finite plan ({self._mpc_status})"
        return ok, plan

    def solve_mpc(self, t: float, m: Measurement,
                  fallback_dp: NDArray[np.float64]) -> tuple[bool, NDArray[np.float64] | None]:
        """One MPC solve at time t from the measurement: ``(ok, plan (N, 2) [N])``, the
        pull of each right and each left wheel per step.

        ``fallback_dp`` (4,) seeds the nominal inputs when there is no previous plan.
        """
        t_start = time.perf_counter()
        tc = self.traction
        sig = self._sig2
        sig[0] = 0.5 * (tc.sigma[0] + tc.sigma[1])
        sig[1] = 0.5 * (tc.sigma[2] + tc.sigma[3])
        rr = tc.patch.R_r
        cap = self.traction_cap
        lo2, hi2 = self._lo2, self._hi2
        lo2[0] = max(tc.lower[0], tc.lower[1], -cap - sig[0] * rr)
        lo2[1] = max(tc.lower[2], tc.lower[3], -cap - sig[1] * rr)
        hi2[0] = max(lo2[0], min(tc.upper[0], tc.upper[1], cap - sig[0] * rr))
        hi2[1] = max(lo2[1], min(tc.upper[2], tc.upper[3], cap - sig[1] * rr))
        if self._plan is None:
            seed = np.array([0.5 * (fallback_dp[0] + fallback_dp[1]),
                             0.5 * (fallback_dp[2] + fallback_dp[3])])
            ubar = np.repeat(np.clip(seed, lo2, hi2)[None, :], self.N, axis=0)
        else:
            ubar = np.clip(self._nominal(t), lo2, hi2)
        x0 = self._x0
        x0[:6] = (m.x, m.y, m.psi, m.vx, m.vy, m.yaw_rate)
        x0[IX_Q:IX_Q + 4] = tc.d_l / tc.patch.d_ls
        ws = m.wheel_speeds
        R = self.vehicle.radius
        x0[IX_WR] = 0.5 * R * (ws[0] + ws[1])
        x0[IX_WL] = 0.5 * R * (ws[2] + ws[3])
        ok = False
        plan = None
        for _ in range(self.iterations):
            ok, plan = self._solve_once(t, x0, ubar, sig, lo2, hi2)
            if not ok or plan is None:
                break
            ubar = np.clip(plan, lo2, hi2)
        self._mpc_time = time.perf_counter() - t_start
        self.mpc_times.append(self._mpc_time)
        return ok, plan

    def _plan_pull(self, t: float) -> tuple[float, float]:
        """The plan's (right, left) pull [N] at time t, read as :attr:`plan_hold` says."""
        tau = (t - self._plan_t) / self.model_dt  # steps of the plan since its solve
        k = min(int(tau + 1e-9), self.N - 1)
        right, left = self._plan_rows[k]
        hold = self.plan_hold
        if hold == "linear" and k < self.N - 1:
            f = max(0.0, tau - k)
            r1, l1 = self._plan_rows[k + 1]
            right, left = right + f * (r1 - right), left + f * (l1 - left)
        elif hold == "ramp" and self._pull_from is not None:
            # a share 1 / every more each period: the plan's pull in the solve's last
            since = round((t - self._plan_t) * self.rate_hz)  # periods since the solve
            f = min(1.0, (since + 1) / self._every)
            r0, l0 = self._pull_from
            right, left = r0 + f * (right - r0), l0 + f * (left - l0)
        return right, left

    # -- one period -----------------------------------------------------------------

    def step(self, t: float, measurement: Measurement) -> NDArray[np.float64]:
        """Return the four motor torques [N m] for this control period."""
        m = measurement
        w = checked_wheel_speeds(m, self.name)
        F_X, M = self._front(t, m, w)  # Eqs. 8-12: the fallback, and the first seed
        tc = self.traction
        tr = self.tracking

        if self._count % self._every == 0:
            ok = False
            plan = None
            try:
                self._clipped_pinv(F_X, M)  # the paper's law, allocated: the first seed
                ok, plan = self.solve_mpc(t, m, self._dp_a.copy())
            except Exception as exc:  # the loop must never stop on a solver failure
                self._mpc_status = f"exception: {_describe(exc)}"
            if ok and plan is not None:
                # "ramp" starts from the pull read last period (the previous plan, read
                # again), if the plan acted then
                self._pull_from = (
                    self._plan_pull(t - 1.0 / self.rate_hz)
                    if self.plan_hold == "ramp" and self._use_plan and not self._guarded
                    else None)
                self._plan = plan
                self._plan_rows = plan.tolist()
                self._plan_t = t
                self._use_plan = True
            else:
                self.mpc_fallback_count += 1
                self._use_plan = False
                self._plan = None  # the next solve starts from the paper's law again
                self._solver = None  # and from a fresh workspace
        self._count += 1

        guard = self.stall_guard
        if guard > 0.0 and guard < tr.v_ref:
            # hysteresis: engage below stall_guard, let go only above stall_guard_release
            below = abs(m.vx) < (self.stall_guard_release if self._guarded else guard)
            if below and not self._guarded:
                self.guard_engagements += 1
            self._guarded = below
        else:
            self._guarded = False
        if self._guarded:
            self.guard_steps += 1
        law = (F_X, M)
        if self._use_plan and self._plan is not None and not self._guarded:
            right, left = self._plan_pull(t)
            f1, f2, f3, f4 = tc.F_l.tolist()
            F_X = 2.0 * (right + left)
            # -sum y_i DP_i with y = (-b, -b, +b, +b), plus the lateral moment (Eq. 19)
            M = 2.0 * self._b * (right - left) + lateral_moment(self._a, f1, f2, f3, f4)
            if self.merge_allocation:
                lo = tc.lower.tolist()
                hi = tc.upper.tolist()
                dp0 = (right, right, left, left)
                sat = False
                for i in range(4):
                    v = min(max(dp0[i], lo[i]), hi[i])
                    sat = sat or v != dp0[i]
                    self._dp_a[i] = v
                self._saturated = sat
                self._status = "mpc"
                self._alloc_time = 0.0
        self._law = law
        self._wrench = (F_X, M)
        if not (self._use_plan and self.merge_allocation) or self._guarded:
            self._allocate_request(F_X, M, m.vx)  # with ModelBasedStack's stall recovery
        else:
            self._fallback = False
        self._dp_applied[0] = 0.5 * (self._dp_a[0] + self._dp_a[1])
        self._dp_applied[1] = 0.5 * (self._dp_a[2] + self._dp_a[3])
        return self._wheel_layer(t, m, w)

    # -- logging --------------------------------------------------------------------

    LOG_FIELDS: tuple[str, ...] = (
        *ModelBasedStack.LOG_FIELDS, "mpc_active", "mpc_fallback_count", "mpc_iter",
        "mpc_time_s", "law_F_X", "law_M_psi", "mpc_guarded",
    )

    def log_into(self, row: NDArray[np.float64], start: int) -> None:
        """:meth:`ModelBasedStack.log_into` with ``F_X``, ``M_psi`` the wrench asked of
        the wheels (module docstring), then the MPC's fields and the paper's law's F*."""
        super().log_into(row, start)
        row[start + _LOG_F_X], row[start + _LOG_M_PSI] = self._wrench
        j = start + len(ModelBasedStack.LOG_FIELDS)
        row[j] = float(self._use_plan)
        row[j + 1] = float(self.mpc_fallback_count)
        row[j + 2] = float(self._mpc_iter)
        row[j + 3] = self._mpc_time
        row[j + 4], row[j + 5] = self._law
        row[j + 6] = float(self._guarded)

    @property
    def diagnostics(self) -> dict[str, Any]:
        """The model-based stack's diagnostics and the MPC's (``mpc_*`` keys)."""
        d = super().diagnostics
        d["law_F_X"], d["law_M_psi"] = self._law
        d["F_X"], d["M_psi"] = self._wrench
        d.update(mpc_active=self._use_plan, mpc_fallback_count=self.mpc_fallback_count,
                 mpc_status=self._mpc_status, mpc_iter=self._mpc_iter,
                 mpc_time_s=self._mpc_time, mpc_solves=self.mpc_solves,
                 mpc_guarded=self._guarded, mpc_guard_steps=self.guard_steps,
                 mpc_guard_engagements=self.guard_engagements)
        return d
