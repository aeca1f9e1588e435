"""``qp``: the saturated allocation QP on a pluggable back end (OSQP by default).

    min_x  ||W (A_t x - (F* - A_l F_l))||^2 + eps ||x||^2    s.t.  lower <= x <= upper

(:mod:`qprover.allocation.problem`). When the request is attainable within the bounds,
the answer is (to eps) the pseudo-inverse of Eq. 19; when it is not, the QP gives up
the part of F* that costs least under ``W = diag(w_X, w_psi)``.

Certified guesses before the back end. The objective is strictly convex, so its optimum
is the unique KKT point, and the KKT conditions on one *cell* (each wheel free or at
one of its bounds) are a 2 x 2 linear system (:mod:`qprover.allocation.cells`). A
cell whose solution is consistent with the cell's own assumptions is therefore the
optimum, exact to rounding. Before calling the back end the allocator tries, in one
compiled call (``docs/allocation.md``, *The allocators*):

1. ``hot_start=True`` (default): the previous call's active set, the cell of the last
   answer. In a control loop the bounds and the request move little from one period
   to the next, so the active set rarely changes: this is the hot start of
   active-set MPC solvers (qpOASES). The back end is called when the active set has
   changed. :attr:`SaturatedQP.hot_starts` counts these answers.
2. ``interior_shortcut=True`` (default): the all-free cell, the closed-form
   unconstrained optimum (:meth:`~qprover.allocation.problem.AllocationQP.interior_optimum`),
   which is the optimum when it lies inside the box. :attr:`SaturatedQP.interior`
   counts these answers.

On the paper's bend the back end then solves only a handful of the requests
(``docs/results.md``, *Speed*). Turn both off to send every request to the back end
(back-end studies and comparisons; ``benchmarks/bench_allocation.py`` does).

A back-end failure (a status other than solved, a non-finite answer, or any exception)
never reaches the control loop: the allocator returns the clipped pseudo-inverse
(:func:`~qprover.allocation.pseudo_inverse.clipped_pseudo_inverse`) with
``fallback=True`` and a status naming the failure, and counts it in
:attr:`SaturatedQP.fallbacks`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..vehicle import VehicleParams
from .backends import SOLVED, QPBackend, make_backend
from .base import AllocationResult, is_saturated, make_result
from .cell_allocator import CellAllocator
from .cells import (
    HOT_CELL_ANSWERED,
    NEEDS_SOLVER,
    NO_CELL,
    allocate_on_cells,
)
from .problem import DEFAULT_REGULARIZATION, unpack_request

__all__ = ["SaturatedQP"]

_perf_counter = time.perf_counter
_isfinite = math.isfinite


def _cell_of(x: Sequence[float], lo: Sequence[float], hi: Sequence[float],
             cell: np.ndarray) -> None:
    """The cell an answer ``x`` [N] sits on, into ``cell``: a wheel within
    ``1e-6 (1 + |bound|)`` N of a bound counts as pinned there. Only a guess for the
    next call, which certifies it before use."""
    for i in range(4):
        if x[i] <= lo[i] + 1e-6 * (1.0 + abs(lo[i])):
            cell[i] = -1
        elif x[i] >= hi[i] - 1e-6 * (1.0 + abs(hi[i])):
            cell[i] = 1
        else:
            cell[i] = 0


class SaturatedQP(CellAllocator):
    """``qp``: the saturated QP, solved by a back end built once for this geometry.

    Parameters
    ----------
    backend : str or callable, optional
        ``"osqp"`` (default: one persistent workspace), ``"cvxpy"`` (the readable
        reference), ``"qpsolvers:<solver>"``, or a factory ``(problem, **options) ->
        QPBackend`` (e.g. a test double).
    backend_options : dict, optional
        Keyword arguments of the back end (OSQP settings, solver options).
    interior_shortcut : bool, optional
        Return the unconstrained optimum without calling the back end when it lies
        inside the bounds (default True; see the module docstring).
    hot_start : bool, optional
        Try the previous call's active set, certified, before the back end (default
        True; see the module docstring).
    vehicle, weights, regularization
        As :class:`~qprover.allocation.cell_allocator.CellAllocator`: the geometry, the
        force / moment priority and the objective's ``eps``.

    Attributes
    ----------
    backend : QPBackend
        The back end.
    calls, fallbacks, interior, hot_starts : int
        Calls made, calls that fell back to the clipped pseudo-inverse, and calls
        answered by the interior shortcut or by the hot start (the back end was not
        called for these two).
    last_failure : str
        The status of the last fallback ("" if none yet).

    Notes
    -----
    ``allocate`` checks its input (:func:`~qprover.allocation.problem.unpack_request`:
    shapes, NaN/inf, ``lower <= upper``) and raises ParameterError on bad input; it
    never raises for a solver failure.
    """

    name = "qp"

    def __init__(
        self,
        vehicle: VehicleParams | None = None,
        weights: Sequence[float] | None = None,
        regularization: float = DEFAULT_REGULARIZATION,
        backend: str | Callable[..., QPBackend] = "osqp",
        backend_options: dict[str, Any] | None = None,
        interior_shortcut: bool = True,
        hot_start: bool = True,
    ) -> None:
        super().__init__(vehicle, weights, regularization)
        if backend_options is not None and not isinstance(backend_options, dict):
            raise ParameterError(f"backend_options = {backend_options!r}: expected a dict")
        self.backend: QPBackend = make_backend(backend, self.problem, **(backend_options or {}))
        if not isinstance(interior_shortcut, bool):
            raise ParameterError(
                f"SaturatedQP.interior_shortcut = {interior_shortcut!r}: expected a bool"
            )
        self.interior_shortcut = interior_shortcut
        if not isinstance(hot_start, bool):
            raise ParameterError(f"SaturatedQP.hot_start = {hot_start!r}: expected a bool")
        self.hot_start = hot_start
        self.reset()

    def reset(self) -> None:
        """Zero the counters and forget the last active set (the hot start's guess)."""
        self.calls = 0
        self.fallbacks = 0
        self.interior = 0
        self.hot_starts = 0
        self.last_failure = ""
        self._cell[0] = NO_CELL

    def allocate(
        self, wrench: ArrayLike, lateral: ArrayLike, lower: ArrayLike, upper: ArrayLike
    ) -> AllocationResult:
        """Allocate F* = (F_X [N], M_psi [N m]) given F_l (4,) [N] and the bounds (4,) [N]."""
        t0 = _perf_counter()
        hot, walk, exhaustive = self.cell_walk()
        if hot or walk:  # raises the named error on a bad request
            code, visited, sat = allocate_on_cells(wrench, lateral, lower, upper, self._kc,
                                                   hot, walk, exhaustive, self._cell, self._x)
            if code > NEEDS_SOLVER:
                self.count_cell_answer(code, visited)
                return make_result(self._x.copy(), sat, SOLVED, False, _perf_counter() - t0)
        return self._solve(wrench, lateral, lower, upper, t0)

    def cell_walk(self) -> tuple[bool, int, bool]:
        """:meth:`CellAllocator.cell_walk`: the hot start's cell, then the interior
        shortcut's one free cell, as set."""
        return self.hot_start, int(self.interior_shortcut), False

    def count_cell_answer(self, code: int, visited: int) -> None:
        """:meth:`CellAllocator.count_cell_answer`: a call, answered by the hot start
        or by the interior shortcut."""
        self.calls += 1
        if code == HOT_CELL_ANSWERED:
            self.hot_starts += 1
        else:
            self.interior += 1

    def count_cell_answers(self, answers: dict[int, int], enumerated: int) -> None:
        """:meth:`CellAllocator.count_cell_answers`: the calls, those answered by the
        hot start and the others (the interior shortcut)."""
        n = sum(answers.values())
        hot = answers.get(HOT_CELL_ANSWERED, 0)
        self.calls += n
        self.hot_starts += hot
        self.interior += n - hot

    def _without_cells(self, f_x: float, m_psi: float, lateral: NDArray[np.float64],
                       lower: NDArray[np.float64], upper: NDArray[np.float64],
                       t0: float) -> AllocationResult:
        """The back end (:meth:`_solve`)."""
        return self._solve((f_x, m_psi), lateral, lower, upper, t0)

    def _solve(self, wrench: Any, lateral: Any, lower: Any, upper: Any,
               t0: float) -> AllocationResult:
        """The back end (the cells did not answer, or are off), then the fallback."""
        hot = self.hot_start
        cell = self._cell
        # The back end's form of the request (and the check, when the guesses are off).
        t_x, t_psi, lo, hi = unpack_request(wrench, lateral, lower, upper, self._a)
        self.calls += 1
        try:
            sol, status = self.backend.solve(t_x, t_psi, lo, hi)
            if status == SOLVED:
                x: Any = sol
                if type(sol) is not list:
                    x = sol.tolist() if type(sol) is np.ndarray else list(sol)  # type: ignore[union-attr]
                # One isfinite on the sum: NaN and inf propagate through it.
                if len(x) != 4 or not _isfinite(x[0] + x[1] + x[2] + x[3]):
                    status = f"{self.backend.name}: non-finite or malformed solution {x!r}"
        except Exception as exc:  # any back-end failure falls back; see the module doc
            status = f"{self.backend.name}: {type(exc).__name__}: {exc}"
        if status == SOLVED:
            if hot:
                _cell_of(x, lo, hi, cell)  # the next call's hot-start guess
            return make_result(
                np.array(x, dtype=float), is_saturated(x, lo, hi), status, False,
                _perf_counter() - t0
            )
        self.last_failure = status
        return self._fallback(wrench, lateral, lower, upper, status, t0)
