"""``backend="qpsolvers:<name>"``: the saturated QP on any solver qpsolvers has installed.

The problem is handed to :func:`qpsolvers.solve_problem` as ``P``, ``q`` and the box
``lb <= x <= ub`` on every call (qpsolvers has no persistent workspace): a reference
and a comparison, not the fast path. ``P`` is dense for qpsolvers' dense solvers
(daqp, quadprog, ...) and CSC for its sparse ones (osqp, clarabel, scs, highs, ...).
Nothing reaches stdout (see ``qprover._quiet``).

:data:`ACCURATE_OPTIONS` tightens the tolerances of the iterative solvers so that they
meet the allocation's accuracy target (1e-3 N per wheel); ``backend_options`` override
them.
"""

from __future__ import annotations

import sys
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._quiet import NULL_STREAM, fd_stdout_silenced
from ...errors import ParameterError, SolverNotFoundError
from ...rebuild import Rebuilt
from ...registry import did_you_mean
from ..problem import AllocationQP
from .base import SOLVED, BackendSolution

__all__ = ["ACCURATE_OPTIONS", "QpsolversBackend"]

#: Per-solver keyword arguments that make the iterative solvers accurate enough.
ACCURATE_OPTIONS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 20000},
    "scs": {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iters": 100000},
    # Clarabel reports AlmostSolved at 1e-12 on some requests; 1e-11 is its tightest.
    "clarabel": {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11},
    # HiGHS regularises the QP Hessian by 1e-7 by default. Even without it, it returns
    # 0 for a side whose optimal total is ~1e-4 N (a wrench error ~1e-4, measured).
    "highs": {"qp_regularization_value": 1e-12},
    "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
}


class QpsolversBackend(Rebuilt):
    """The saturated QP through qpsolvers.

    Parameters
    ----------
    problem : AllocationQP
        The QP's data.
    solver : str
        A name in ``qpsolvers.available_solvers``.
    **options
        Keyword arguments for the solver, over :data:`ACCURATE_OPTIONS`.

    Raises
    ------
    SolverNotFoundError
        If qpsolvers is missing or does not have ``solver`` installed (the message
        says how to install it).
    """

    def __init__(self, problem: AllocationQP, solver: str, **options: Any) -> None:
        try:
            import qpsolvers
        except ImportError as exc:  # pragma: no cover - qpsolvers is in qprover[solvers]
            raise SolverNotFoundError(
                f"backend 'qpsolvers:{solver}' needs qpsolvers: "
                f'pip install "qprover[solvers]" ({exc})'
            ) from exc
        if solver not in qpsolvers.available_solvers:
            installed = sorted(qpsolvers.available_solvers)
            hint = did_you_mean(solver, installed)
            raise SolverNotFoundError(
                f"backend 'qpsolvers:{solver}': qpsolvers has no solver {solver!r} installed"
                f"{hint} (installed: {installed})" + ("" if hint else
                "; install it with `pip install \"qprover[solvers]\"`, "
                f"`pip install qpsolvers[{solver}]` or the solver's own package")
            )
        if "verbose" in options:
            raise ParameterError(f"QpsolversBackend({solver}): 'verbose' is not an option")
        self.name = f"qpsolvers:{solver}"
        self.solver = solver
        self.options: dict[str, Any] = {**ACCURATE_OPTIONS.get(solver, {}), **options}
        self.problem = problem
        self._qpsolvers = qpsolvers
        P = problem.hessian()
        self._sparse = solver in qpsolvers.sparse_solvers and solver not in qpsolvers.dense_solvers
        self._P: Any = self._as_matrix(P)
        # A set-up solve with fd 1 silenced swallows one-time banners (HiGHS prints one
        # from C on its first use). An exception here is a bad option, caught at set-up
        # rather than as a fallback on every call.
        try:
            with fd_stdout_silenced():
                self.solve(0.0, 0.0, [-1.0] * 4, [1.0] * 4)
        except Exception as exc:
            raise ParameterError(
                f"backend {self.name!r} with options {sorted(options)}: set-up solve failed: "
                f"{type(exc).__name__}: {exc}"
            ) from exc

    def _as_matrix(self, M: NDArray[np.float64]) -> Any:
        """M as the solver takes it: CSC for the sparse-only solvers, else dense."""
        if self._sparse:
            import scipy.sparse as sp

            return sp.csc_matrix(M)
        return M

    def solve(
        self, t_x: float, t_psi: float, lower: Sequence[float], upper: Sequence[float]
    ) -> tuple[BackendSolution, str]:
        """Solve one request with qpsolvers; return ``(x, status)``."""
        qps = self._qpsolvers
        lb = np.array(lower, dtype=float)
        ub = np.array(upper, dtype=float)
        q = self.problem.linear_term(t_x, t_psi)
        fixed = lb == ub
        free = ~fixed
        P = self._P
        if fixed.any():
            # A wheel with lower = upper is fixed there: it is substituted out and the
            # solver gets the QP of the other wheels (P_ff, q_f + P_fc x_c). Passed as a
            # degenerate box, quadprog rejected it as inconsistent; passed as an
            # equality, HiGHS found no solution for a bound of 1.2e-7 N (both found by
            # hypothesis).
            x = lb.copy()
            if not free.any():
                return x, SOLVED
            P_full = self.problem.hessian()
            q = q[free] + P_full[np.ix_(free, fixed)] @ lb[fixed]
            P = self._as_matrix(P_full[np.ix_(free, free)])
            lb = lb[free]
            ub = ub[free]
        prob = qps.Problem(P, q, lb=lb, ub=ub)
        old = sys.stdout
        sys.stdout = NULL_STREAM  # type: ignore[assignment]
        try:
            with warnings.catch_warnings():
                # qpsolvers calls osqp.solve() without raise_error, which osqp >= 1.0
                # flags on every call; the warning is addressed to qpsolvers, not to us.
                warnings.filterwarnings("ignore", "The default value of raise_error")
                sol = qps.solve_problem(prob, solver=self.solver, verbose=False, **self.options)
        finally:
            sys.stdout = old
        if not sol.found or sol.x is None:
            return np.full(4, np.nan), f"{self.name}: no solution found"
        if fixed.any():
            x[free] = sol.x
            return x, SOLVED
        return sol.x, SOLVED
