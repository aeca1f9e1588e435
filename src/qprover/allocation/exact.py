"""``qp-exact``: the saturated allocation QP solved exactly by exploiting its structure.

The QP (see :mod:`qprover.allocation.problem`) is

    min_x  ||W (A_t x - t)||^2 + eps ||x||^2    s.t.  lower <= x <= upper.

Its gradient with respect to wheel i is ``2 (g_side(i) + eps x_i)``, where

    g_R = alpha S_R + beta S_L - c_R,    g_L = beta S_R + alpha S_L - c_L

depend on x only through the side totals ``S_R = x_1 + x_2`` and ``S_L = x_3 + x_4``.
The KKT conditions of a box-constrained problem therefore read

    x_i = clip(lambda_side(i), lower_i, upper_i),    lambda_side = -g_side / eps,

that is, each side's total is split by *water-filling* at a common level lambda
(the minimum-norm split of the side total within the wheels' boxes), and the two
levels solve the piecewise-linear system

    eps lambda_R + alpha S_R(lambda_R) + beta S_L(lambda_L) = c_R
    eps lambda_L + beta S_R(lambda_R) + alpha S_L(lambda_L) = c_L

with ``S_side(lambda) = sum_i clip(lambda, lower_i, upper_i)``. On a *cell* (each
wheel either free, at its lower or at its upper bound) ``S_side = k lambda + m``
(k free wheels, m the sum of the pinned bounds) and the system is linear, 2 x 2, with
determinant ``eps^2 + eps alpha (k_R + k_L) + (alpha^2 - beta^2) k_R k_L > 0``. A cell
whose solution is consistent with the cell's own assumptions (free levels inside
their boxes, pinned wheels with multipliers of the sign that keeps them pinned)
satisfies the KKT conditions, so it gives the optimum, which is unique because the
objective is strictly convex (at a tie, neighbouring cells give the same point).

The solver starts from the all-free cell (the ridge solution), moves to the cell the
new levels fall in, and stops at the first self-consistent cell: an active-set
(piecewise-linear Newton) iteration. It can cycle (when a side's two boxes do not
overlap, or a box is degenerate); if it has not stopped after
:data:`~qprover.allocation.cells.MAX_WALK` moves, it enumerates the 81 cells (counted
in ``exhaustive_calls``; none on the benchmark's stream). Only rounding separates the
answer from the optimum: a cell is accepted at a tie when it is consistent to 1e-12
relative (:func:`~qprover.allocation.cells.cell_violation`). Checked against an exact
rational-arithmetic KKT enumeration to 1e-9 N (tests/test_allocation_exact.py).

The cell solve, the consistency check and the walk are compiled
(:mod:`qprover.allocation.cells`), and shared with ``qp``, which uses one cell
solve as a certified guess before its back end.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from .base import AllocationResult
from .cell_allocator import CellAllocator
from .cells import (
    MAX_WALK,
    NEEDS_SOLVER,
    NO_CELL,
    allocate_on_cells,
    as_floats,
    walk_cells,
)

__all__ = ["SaturatedQPExact", "solve_levels"]

_perf_counter = time.perf_counter
_tuple_new = tuple.__new__  # builds the named tuple without its Python-level __new__


def solve_levels(
    alpha: float,
    beta: float,
    eps: float,
    c_r: float,
    c_l: float,
    lo: Sequence[float],
    hi: Sequence[float],
) -> tuple[list[float], int, bool]:
    """Exact minimiser of the allocation QP from its side constants.

    Parameters
    ----------
    alpha, beta, eps : float
        ``w_X^2 + w_psi^2 b^2``, ``w_X^2 - w_psi^2 b^2`` and the regularization.
    c_r, c_l : float
        ``w_X^2 t_X +- w_psi^2 b t_psi`` for the right and left side.
    lo, hi : sequence of 4 float
        Finite bounds [N], ``lo <= hi``.

    Returns
    -------
    x : list of 4 float
        The optimal drawbar pulls [N]; pinned wheels sit exactly on their bounds.
    iterations : int
        Cells visited; ``-1`` when the exhaustive enumeration was needed.
    saturated : bool
        Whether a wheel is pinned or within :data:`~qprover.allocation.base.SAT_TOL`
        of a bound.
    """
    x = np.empty(4)
    cell = np.full(4, NO_CELL, dtype=np.int64)
    it, sat = walk_cells(float(alpha), float(beta), float(eps), float(c_r), float(c_l),
                         as_floats(lo), as_floats(hi),
                         0, 0, 0, 0, MAX_WALK, True, cell, x)
    return x.tolist(), it, sat


class SaturatedQPExact(CellAllocator):
    """``qp-exact``: the saturated QP of ``qp``, solved exactly (to rounding).

    Its parameters (vehicle, weights, regularization) are those of
    :class:`~qprover.allocation.cell_allocator.CellAllocator`.

    Attributes
    ----------
    exhaustive_calls : int
        Calls that needed the exhaustive enumeration because the walk cycled (none on
        the benchmark's stream; it happens when a side's two boxes do not overlap or a
        box is degenerate, see ``docs/allocation.md``).
    fallbacks : int
        Calls whose numbers overflow floating point (magnitudes near 1e308), answered
        by the clipped pseudo-inverse with ``fallback=True``.

    Notes
    -----
    ``allocate`` checks the request (shape, finiteness and ``lower <= upper``, as
    :func:`~qprover.allocation.problem.unpack_request`; raises ParameterError). The
    only fallback is the overflow above.
    """

    name = "qp-exact"

    def reset(self) -> None:
        """Zero :attr:`exhaustive_calls` and :attr:`fallbacks`."""
        self.exhaustive_calls = 0
        self.fallbacks = 0

    def allocate(
        self, wrench: ArrayLike, lateral: ArrayLike, lower: ArrayLike, upper: ArrayLike
    ) -> AllocationResult:
        """Exact optimum for F* = (F_X [N], M_psi [N m]), F_l (4,) [N], bounds (4,) [N]."""
        t0 = _perf_counter()
        x = self._x
        hot, walk, exhaustive = self.cell_walk()
        code, it, sat = allocate_on_cells(wrench, lateral, lower, upper, self._kc, hot, walk,
                                          exhaustive, self._cell, x)  # raises on a bad request
        if code <= NEEDS_SOLVER:
            # A valid request whose numbers overflow in floating point (near 1e308): no
            # cell solve is finite. The clipped pseudo-inverse, flagged, as qp does.
            res = self._fallback(wrench, lateral, lower, upper,
                                 "qp-exact: the cell solve overflowed", t0)
            return res._replace(saturated=True)
        self.count_cell_answer(code, it)
        return _tuple_new(  # type: ignore[no-any-return]
            AllocationResult, (x.copy(), sat, "solved", False, _perf_counter() - t0)
        )

    def cell_walk(self) -> tuple[bool, int, bool]:
        """:meth:`CellAllocator.cell_walk`: the whole walk from the all-free cell, then
        the enumeration."""
        return False, MAX_WALK, True

    def count_cell_answer(self, code: int, visited: int) -> None:
        """:meth:`CellAllocator.count_cell_answer`: the calls that needed the
        enumeration (``visited < 0``)."""
        if visited < 0:
            self.exhaustive_calls += 1

    def count_cell_answers(self, answers: dict[int, int], enumerated: int) -> None:
        """:meth:`CellAllocator.count_cell_answers`: the enumerated ones."""
        self.exhaustive_calls += enumerated
