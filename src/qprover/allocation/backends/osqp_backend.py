"""The default QP back end: one persistent OSQP workspace.

Set up once per allocator with ``P = 2 (A_t' W^2 A_t + eps I)`` (upper triangle, CSC)
and ``A = I``; each call updates ``q`` (and ``l``, ``u`` when the bounds changed since
the last call) and solves.

Accuracy. The split between the two wheels of a side is pinned only by the
``eps ||x||^2`` term (curvature ``2 eps``), a direction in which OSQP's ADMM converges
at a rate of about ``1 - 2 eps / rho`` per iteration. Three settings matter, measured
in docs/allocation.md:

- tolerances: OSQP's default ``eps_abs = eps_rel = 1e-3`` (no polishing) leaves that
  split off by up to 7 N; the back end uses 1e-9 (1e-7 misidentified a weakly active
  bound under a strong moment priority, leaving 4e-3 N);
- polishing: once ADMM has found the active bounds, OSQP's polish solves the reduced
  KKT system exactly, which fixes the split;
- but OSQP skips its polish when *no* bound is active ("Polishing not needed",
  ``status_polish == 2``), and then returns the ADMM iterate, whose split can still be
  off by ~0.1 N after bounds were touched during the iterations (seen with
  per-wheel bounds and non-neutral weights). The back end completes that step
  (``polish_unconstrained=True``, default): with an empty active set the reduced KKT
  system is ``P x = -q``, whose solution ``x = K t`` (``K`` computed once) is used
  when it lies in the box (it then is the optimum, exactly). Otherwise OSQP's ``x``
  is kept.

Fast settings and the certificate (the defaults since issue 5). ADMM only has to find
the active bounds; the polish then gives the exact optimum. So the workspace runs at a
loose tolerance (``eps_abs = eps_rel = 1e-4``) and ``rho = 3``, cold started: fewer
iterations and less OSQP time per call than at the former strict settings
(``STRICT_SETTINGS``; measured in ``docs/allocation.md``, *QP back ends*, and
``docs/results.md``, *Speed*). Warm starting was measured too: faster on the closed
loop's smooth stream, slower on unrelated requests, so it stays off.

A loose ADMM can misidentify a weakly active bound: without a check, the moment
priority (1, 4/b) on the benchmark's random requests was 4.4 N off. So every answer is
**certified**: the KKT conditions of the box QP are checked on it (feasibility to
1e-9 N; the gradient ``P x + q`` zero on free wheels and of the right sign on wheels at
a bound, to 1e-9 (1 + |q|)). An answer that fails is solved again on a second, strict
workspace (the former defaults: ``STRICT_SETTINGS``, 1e-9, cold start) and
:attr:`OSQPBackend.refines` counts it (``docs/allocation.md`` gives the counts). A
passing answer is within ``1e-9 (1 + |q|) / (2 eps)`` of the optimum (the
QP's smallest curvature is 2 eps), 5e-5 N at the default eps; measured, 1.1e-10 N.

Speed. The public ``OSQP.update``/``OSQP.solve`` add Python work to every call
(clipping the bounds, building a result namespace). When the wrapper exposes
its compiled solver (``OSQP._solver``, osqp >= 1.0) the back end calls it directly and
holds its solution and info views; otherwise it uses the public API.

OSQP prints through ``sys.stdout`` ("Polishing not needed"); the back end swaps in a
null stream around each solve, so nothing reaches the caller's stdout.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._osqp import describe, refused_settings
from ..._quiet import NULL_STREAM
from ...compiled import jit
from ...errors import ParameterError, SolverNotFoundError
from ...rebuild import Rebuilt
from ..problem import AllocationQP
from .base import SOLVED, BackendSolution

__all__ = ["DEFAULT_SETTINGS", "STRICT_SETTINGS", "OSQPBackend", "certify"]

#: OSQP settings of the back end's workspace (see the module docstring).
DEFAULT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-4,
    "eps_rel": 1e-4,
    "polishing": True,
    "warm_starting": False,
    "rho": 3.0,
    "adaptive_rho": True,
    "check_termination": 5,
    "max_iter": 4000,
}

#: The strict workspace's changes to the settings: an answer that fails the KKT
#: certificate is solved again with these (the back end's defaults before issue 5).
STRICT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-9,
    "eps_rel": 1e-9,
    "warm_starting": False,
    "rho": 0.3,
}

_GRAD_TOL = 1e-9  # relative KKT gradient tolerance of the certificate
_BOUND_TOL = 1e-9  # [N] feasibility and activity tolerance of the certificate

_POLISH_NO_ACTIVE_SET = (
    2  # OSQP_POLISH_NO_ACTIVE_SET_FOUND (osqp/include/public/osqp_api_constants.h)
)


class OSQPBackend(Rebuilt):
    """The saturated QP on one persistent ``osqp.OSQP`` workspace.

    Parameters
    ----------
    problem : AllocationQP
        The QP's data.
    polish_unconstrained : bool, optional
        Complete OSQP's polish when it finds no active bound (see the module
        docstring); default True.
    certified : bool, optional
        Check every answer's KKT conditions and solve the failures again on a strict
        workspace (default True; see the module docstring).
    **settings
        OSQP settings overriding :data:`DEFAULT_SETTINGS` (the strict workspace takes
        them too, then :data:`STRICT_SETTINGS`). ``verbose`` is not accepted (the back
        end is silent); unknown settings raise ParameterError.

    Attributes
    ----------
    calls, refines : int
        Solves, and answers that failed the certificate and were solved again.
    """

    name = "osqp"

    def __init__(
        self,
        problem: AllocationQP,
        polish_unconstrained: bool = True,
        certified: bool = True,
        **settings: Any,
    ) -> None:
        try:
            import osqp
            import scipy.sparse as sp
        except ImportError as exc:  # pragma: no cover - osqp is a dependency
            raise SolverNotFoundError(
                f"the OSQP back end needs the osqp package: pip install osqp ({exc})"
            ) from exc
        if "verbose" in settings:
            raise ParameterError("OSQPBackend: 'verbose' is not an option: the back end is silent")
        self.settings: dict[str, Any] = {**DEFAULT_SETTINGS, **settings}
        self.polish_unconstrained = bool(polish_unconstrained)
        self.certified = bool(certified)
        self.problem = problem
        self.calls = 0
        self.refines = 0
        # P x = 2 ((alpha + eps) x_i + alpha x_j + beta (x_k + x_l)) for the certificate.
        self._pc = (2.0 * (problem.alpha + problem.regularization), 2.0 * problem.alpha,
                    2.0 * problem.beta)
        self._strict: OSQPBackend | None = None
        if self.certified:
            self._strict = OSQPBackend(
                problem, polish_unconstrained, False, **{**settings, **STRICT_SETTINGS}
            )
        hessian = problem.hessian()
        self._prob = osqp.OSQP()
        old = sys.stdout
        sys.stdout = NULL_STREAM  # type: ignore[assignment]
        try:
            self._prob.setup(
                sp.csc_matrix(np.triu(hessian)),
                np.zeros(4),
                sp.identity(4, format="csc"),
                -np.ones(4),
                np.ones(4),
                verbose=False,
                **self.settings,
            )
        except (ValueError, TypeError) as exc:
            raise ParameterError(refused_settings("OSQPBackend.backend_options", settings,
                                                  exc)) from exc
        except osqp.OSQPException as exc:  # a value OSQP's own validation refuses
            raise ParameterError(
                f"OSQPBackend: OSQP refuses the setting(s) {settings!r} ({describe(exc)})"
            ) from None
        finally:
            sys.stdout = old
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self._status_names = {int(s): s.name for s in osqp.SolverStatus}
        raw: Any = getattr(self._prob, "_solver", None)
        fast = all(hasattr(raw, m) for m in ("update_data_vec", "solve", "solution", "info"))
        self._raw = raw if fast else None
        # The compiled solver's solution and info structs are views that each solve
        # refreshes: hold them instead of fetching them per call.
        self._sol: Any = raw.solution if fast else None
        self._info: Any = raw.info if fast else None
        self._last_lo: Sequence[float] | None = None
        self._last_hi: Sequence[float] | None = None
        self._consts = (problem.wx2, problem.wpsi2_b)
        self._q = np.zeros(4)
        # Polish with an empty active set: x = -P^-1 q = K t, K = 2 P^-1 A_t' W^2 (4 x 2).
        K = np.linalg.solve(hessian, 2.0 * problem.A_t.T @ problem.W @ problem.W)
        self._K: tuple[float, ...] = tuple(K.ravel().tolist())

    def solve(
        self, t_x: float, t_psi: float, lower: Sequence[float], upper: Sequence[float]
    ) -> tuple[BackendSolution, str]:
        """Update ``q`` (and the bounds if they changed) and solve; return ``(x, status)``.

        ``lower`` and ``upper`` are any sequences of 4 floats [N] (lists, as the
        allocators pass them, tuples or arrays).
        """
        if type(lower) is not list:  # compared and kept below: a list of its own
            lower = [float(v) for v in lower]
        if type(upper) is not list:
            upper = [float(v) for v in upper]
        wx2, wpsi2_b = self._consts
        qr = -2.0 * (wx2 * t_x + wpsi2_b * t_psi)  # q = -2 A_t' W^2 t
        ql = -2.0 * (wx2 * t_x - wpsi2_b * t_psi)
        q = self._q  # OSQP copies it: one array, refilled per call
        q[0] = q[1] = qr
        q[2] = q[3] = ql
        raw = self._raw
        old = sys.stdout
        sys.stdout = NULL_STREAM  # type: ignore[assignment]
        try:
            if raw is not None:
                # Bounds usually repeat from one control step to the next: skip them then.
                if lower == self._last_lo and upper == self._last_hi:
                    raw.update_data_vec(q, None, None)
                else:
                    raw.update_data_vec(
                        q, np.array(lower, dtype=float), np.array(upper, dtype=float)
                    )
                    self._last_lo = lower[:]
                    self._last_hi = upper[:]
                raw.solve()
                x = self._sol.x
                info = self._info
                status = info.status_val
                polish = info.status_polish
            else:  # pragma: no cover - older/newer wrappers without the compiled handle
                self._prob.update(
                    q=q, l=np.array(lower, dtype=float), u=np.array(upper, dtype=float)
                )
                res = self._prob.solve(raise_error=False)
                x = res.x
                status = res.info.status_val
                polish = res.info.status_polish
        finally:
            sys.stdout = old
        self.calls += 1
        if status != self._solved:
            return x, f"osqp: {self._status_names.get(int(status), status)}"
        if polish == _POLISH_NO_ACTIVE_SET and self.polish_unconstrained:
            k = self._K
            x1 = k[0] * t_x + k[1] * t_psi
            x2 = k[2] * t_x + k[3] * t_psi
            x3 = k[4] * t_x + k[5] * t_psi
            x4 = k[6] * t_x + k[7] * t_psi
            lo1, lo2, lo3, lo4 = lower
            hi1, hi2, hi3, hi4 = upper
            if lo1 <= x1 <= hi1 and lo2 <= x2 <= hi2 and lo3 <= x3 <= hi3 and lo4 <= x4 <= hi4:
                return [x1, x2, x3, x4], SOLVED
        strict = self._strict
        if strict is not None:
            d, a, b = self._pc
            lo = (float(lower[0]), float(lower[1]), float(lower[2]), float(lower[3]))
            hi = (float(upper[0]), float(upper[1]), float(upper[2]), float(upper[3]))
            if _certify(x, qr, ql, lo, hi, d, a, b):
                return x, SOLVED
            self.refines += 1
            return strict.solve(t_x, t_psi, lower, upper)
        return x, SOLVED


def certify(
    x: Sequence[float],
    q_right: float,
    q_left: float,
    lower: Sequence[float],
    upper: Sequence[float],
    pc: tuple[float, float, float],
) -> bool:
    """True when x [N] satisfies the box QP's KKT conditions (module docstring).

    ``q = (q_right, q_right, q_left, q_left)`` and ``pc = (2 (alpha + eps), 2 alpha,
    2 beta)`` give the gradient ``P x + q``. Feasibility and activity are judged to
    ``1e-9`` N, the gradient to ``1e-9 (1 + max |q|)``. (The back end calls the
    compiled kernel behind this function directly.)
    """
    lo = tuple(float(v) for v in lower)
    hi = tuple(float(v) for v in upper)
    if len(lo) != 4 or len(hi) != 4:
        raise ParameterError(f"certify: lower = {lower!r}, upper = {upper!r}: expected 4 each")
    return bool(_certify(np.asarray(x, dtype=float), float(q_right), float(q_left), lo, hi,
                         *pc))


@jit
def _certify(
    x: NDArray[np.float64],
    q_right: float,
    q_left: float,
    lower: tuple[float, float, float, float],
    upper: tuple[float, float, float, float],
    d: float,
    a: float,
    b: float,
) -> bool:
    x1 = x[0]
    x2 = x[1]
    x3 = x[2]
    x4 = x[3]
    right = b * (x3 + x4)
    left = b * (x1 + x2)
    g = (d * x1 + a * x2 + right + q_right, a * x1 + d * x2 + right + q_right,
         left + d * x3 + a * x4 + q_left, left + a * x3 + d * x4 + q_left)
    gtol = _GRAD_TOL * (1.0 + max(abs(q_right), abs(q_left)))
    for i in range(4):
        xi = x[i]
        gi = g[i]
        lo = lower[i]
        hi = upper[i]
        if not (lo - _BOUND_TOL <= xi <= hi + _BOUND_TOL):
            return False  # infeasible (or NaN)
        at_lo = xi <= lo + _BOUND_TOL
        at_hi = xi >= hi - _BOUND_TOL
        if at_lo and at_hi:
            continue  # a fixed wheel (lower = upper)
        if at_lo:
            if gi < -gtol:
                return False  # the objective would fall by leaving the lower bound
        elif at_hi:
            if gi > gtol:
                return False
        elif not -gtol <= gi <= gtol:
            return False
    return True
