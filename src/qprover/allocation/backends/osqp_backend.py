"""The default QP back end: one persistent OSQP workspace.

Set up once per allocator with ``P = 2 (A_t' W^2 A_t + eps I)`` (upper triangle, CSC)
and ``A = I``; each call updates ``q``, ``l``, ``u`` and solves, warm-started from the
previous solution when ``warm_starting`` is on.

Settings (:data:`DEFAULT_SETTINGS`, each overridable through ``backend_options``) were
chosen by measurement (docs/allocation.md): OSQP's default ``eps_abs = eps_rel = 1e-3``
leaves the split between the two wheels of a side off by up to ~10 N, because that
direction is pinned only by the ``eps ||x||^2`` term (curvature ``2 eps``); with
1e-8 tolerances, polishing and the default ``eps = 1e-3`` the wheel forces agree with
the exact optimum to ~1e-7 N.

The wrapper's public ``update``/``solve`` cost about 45 us per call in Python overhead
(clipping the bounds, building a result namespace); when the wrapper exposes its
compiled solver (``OSQP._solver``, osqp >= 1.0) the back end calls it directly
(about 8 us), otherwise it uses the public API. OSQP prints through ``sys.stdout``
(e.g. "Polishing not needed"); the back end swaps in a null stream around each solve,
so nothing reaches the caller's stdout.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...errors import ParameterError, SolverNotFoundError
from ..problem import AllocationQP
from ._quiet import NULL_STREAM
from .base import SOLVED, BackendSolution

__all__ = ["DEFAULT_SETTINGS", "OSQPBackend"]

#: OSQP settings of the back end (see the module docstring and docs/allocation.md).
DEFAULT_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-7,
    "eps_rel": 1e-7,
    "polishing": True,
    "warm_starting": False,
    "rho": 0.3,
    "adaptive_rho": True,
    "check_termination": 5,
    "max_iter": 4000,
}


class OSQPBackend:
    """The saturated QP on one persistent ``osqp.OSQP`` workspace.

    Parameters
    ----------
    problem : AllocationQP
        The QP's data.
    **settings
        OSQP settings overriding :data:`DEFAULT_SETTINGS` (``verbose`` is always
        False). Unknown settings raise ParameterError.
    """

    name = "osqp"

    def __init__(self, problem: AllocationQP, **settings: Any) -> None:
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
        self.problem = problem
        P = sp.csc_matrix(np.triu(problem.hessian()))
        A = sp.identity(4, format="csc")
        self._prob = osqp.OSQP()
        old = sys.stdout
        sys.stdout = NULL_STREAM  # type: ignore[assignment]
        try:
            self._prob.setup(
                P, np.zeros(4), A, -np.ones(4), np.ones(4), verbose=False, **self.settings
            )
        except (ValueError, TypeError) as exc:
            raise ParameterError(
                f"OSQPBackend: bad OSQP setting(s) {sorted(settings)}: {exc}"
            ) from exc
        finally:
            sys.stdout = old
        self._solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self._status_names = {int(s): s.name for s in osqp.SolverStatus}
        raw: Any = getattr(self._prob, "_solver", None)
        fast = all(hasattr(raw, m) for m in ("update_data_vec", "solve", "solution", "info"))
        self._raw = raw if fast else None
        # The compiled solver's solution and info structs are views that each solve
        # refreshes: hold them instead of fetching them per call (2.5 us saved).
        self._sol: Any = raw.solution if fast else None
        self._info: Any = raw.info if fast else None
        self._last_lo: Sequence[float] | None = None
        self._last_hi: Sequence[float] | None = None
        p = problem
        self._consts = (p.wx2, p.wpsi2_b)

    def solve(
        self, t_x: float, t_psi: float, lower: Sequence[float], upper: Sequence[float]
    ) -> tuple[BackendSolution, str]:
        """Update ``q``, ``l``, ``u`` and solve; return ``(x, status)``."""
        wx2, wpsi2_b = self._consts
        qr = -2.0 * (wx2 * t_x + wpsi2_b * t_psi)  # q = -2 A_t' W^2 t
        ql = -2.0 * (wx2 * t_x - wpsi2_b * t_psi)
        q = np.array((qr, qr, ql, ql))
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
                status = self._info.status_val
            else:  # pragma: no cover - older/newer wrappers without the compiled handle
                self._prob.update(
                    q=q, l=np.array(lower, dtype=float), u=np.array(upper, dtype=float)
                )
                res = self._prob.solve(raise_error=False)
                x = res.x
                status = res.info.status_val
        finally:
            sys.stdout = old
        if status == self._solved:
            return x, SOLVED
        return x, f"osqp: {self._status_names.get(int(status), status)}"
