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
new levels fall in, and stops at the first self-consistent cell: a finite active-set
(piecewise-linear Newton) iteration. If it has not stopped after ``_MAX_ITER`` moves,
it enumerates the 81 cells (never seen in the tests; counted in ``exhaustive_calls``).
Only rounding separates the answer from the optimum: a cell is accepted at a tie
when it is consistent to 1e-12 relative (see ``_violation``). Checked against an
exact rational-arithmetic KKT enumeration to 1e-9 N (tests/test_allocation_exact.py).
Plain floats throughout: no numpy in the loop (about 1.5 us of the 5 us per call).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..vehicle import VehicleParams
from .base import SAT_TOL, AllocationResult, is_saturated
from .problem import DEFAULT_REGULARIZATION, AllocationQP, unpack_request

__all__ = ["SaturatedQPExact", "solve_levels"]

_MAX_ITER = 12
_perf_counter = time.perf_counter
_tuple_new = tuple.__new__  # builds the named tuple without its Python-level __new__
_REL_TOL = 1e-12
_CELLS = tuple(itertools.product((-1, 0, 1), repeat=4))


def _cell(
    s: Sequence[int],
    alpha: float,
    beta: float,
    eps: float,
    c_r: float,
    c_l: float,
    lo: Sequence[float],
    hi: Sequence[float],
) -> tuple[float, float, float, float]:
    """Solve the 2 x 2 system on cell ``s``; return (lambda_R, lambda_L, S_R, S_L)."""
    s1, s2, s3, s4 = s
    k_r = (s1 == 0) + (s2 == 0)
    k_l = (s3 == 0) + (s4 == 0)
    m_r = (lo[0] if s1 < 0 else hi[0] if s1 > 0 else 0.0) + (
        lo[1] if s2 < 0 else hi[1] if s2 > 0 else 0.0
    )
    m_l = (lo[2] if s3 < 0 else hi[2] if s3 > 0 else 0.0) + (
        lo[3] if s4 < 0 else hi[3] if s4 > 0 else 0.0
    )
    r_r = c_r - alpha * m_r - beta * m_l
    r_l = c_l - beta * m_r - alpha * m_l
    a11 = eps + alpha * k_r
    a22 = eps + alpha * k_l
    a12 = beta * k_l
    a21 = beta * k_r
    det = a11 * a22 - a12 * a21
    lam_r = (r_r * a22 - a12 * r_l) / det
    lam_l = (a11 * r_l - a21 * r_r) / det
    return lam_r, lam_l, k_r * lam_r + m_r, k_l * lam_l + m_l


def _violation(
    s: Sequence[int],
    lam_r: float,
    lam_l: float,
    s_r: float,
    s_l: float,
    alpha: float,
    beta: float,
    eps: float,
    c_r: float,
    c_l: float,
    lo: Sequence[float],
    hi: Sequence[float],
) -> float:
    """How far cell ``s``'s solution is from satisfying the cell's assumptions.

    Measured relative to the tolerances: <= 1 means consistent.

    - A free wheel's level must lie in its box, to ``1e-12 (1 + |lambda|)`` N.
    - A pinned wheel on a side that has a free wheel shares that wheel's level, which
      the cell's solve gives accurately: the level must lie beyond the bound, to the
      same tolerance. (Its multiplier ``eps (bound - lambda)`` is of the order of
      eps: a tolerance on it would accept a wrong split of the side.)
    - On a side with every wheel pinned, the level ``-g / eps`` comes from a division
      by eps; there the multiplier ``eps (bound - lambda)`` (half the gradient) must
      have the sign that keeps the wheel pinned, to ``1e-12`` of the size of the
      gradient's terms. Accepting a small wrong sign there moves no wheel by more
      than about that tolerance over ``alpha``.
    """
    tol_g = _REL_TOL * (1.0 + abs(c_r) + abs(c_l) + (alpha + abs(beta)) * (abs(s_r) + abs(s_l)))
    free_r = s[0] == 0 or s[1] == 0
    free_l = s[2] == 0 or s[3] == 0
    worst = 0.0
    for i in range(4):
        right = i < 2
        lam = lam_r if right else lam_l
        tol_x = _REL_TOL * (1.0 + abs(lam))
        si = s[i]
        if si == 0:
            v = max(lo[i] - lam, lam - hi[i], 0.0) / tol_x
        elif free_r if right else free_l:
            v = max(lam - lo[i], 0.0) / tol_x if si < 0 else max(hi[i] - lam, 0.0) / tol_x
        elif si < 0:
            v = max(eps * (lam - lo[i]), 0.0) / tol_g
        else:
            v = max(eps * (hi[i] - lam), 0.0) / tol_g
        worst = max(worst, v)
    return worst


def _free_cell(alpha: float, beta: float, eps: float) -> tuple[float, float]:
    """``(a / det, b2 / det)`` of the all-free cell's 2 x 2 system."""
    a11 = eps + 2.0 * alpha
    b2 = 2.0 * beta
    det = a11 * a11 - b2 * b2
    return a11 / det, b2 / det


def solve_levels(
    alpha: float,
    beta: float,
    eps: float,
    c_r: float,
    c_l: float,
    lo: Sequence[float],
    hi: Sequence[float],
    free_cell: tuple[float, float] | None = None,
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
    free_cell : (float, float), optional
        ``(a / det, b2 / det)`` of the all-free cell (``a = eps + 2 alpha``,
        ``b2 = 2 beta``, ``det = a^2 - b2^2``), precomputed by the allocator;
        computed here when omitted.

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
    lo1, lo2, lo3, lo4 = lo
    hi1, hi2, hi3, hi4 = hi
    # Cell 0: every wheel free, S_side = 2 lambda_side.
    f1, f2 = free_cell if free_cell is not None else _free_cell(alpha, beta, eps)
    lam_r = f1 * c_r - f2 * c_l
    lam_l = f1 * c_l - f2 * c_r
    s1 = -1 if lam_r <= lo1 else (1 if lam_r >= hi1 else 0)
    s2 = -1 if lam_r <= lo2 else (1 if lam_r >= hi2 else 0)
    s3 = -1 if lam_l <= lo3 else (1 if lam_l >= hi3 else 0)
    s4 = -1 if lam_l <= lo4 else (1 if lam_l >= hi4 else 0)
    it = 1
    if s1 or s2 or s3 or s4:
        found = False
        # The body below is _cell() written inline on purpose: a function call per
        # iteration costs about 0.3 us against this solver's 5 us budget. Keep the two in
        # step; the exhaustive path (and the rational-oracle tests) use _cell().
        while it < _MAX_ITER:
            it += 1
            k_r = (s1 == 0) + (s2 == 0)
            k_l = (s3 == 0) + (s4 == 0)
            m_r = (lo1 if s1 < 0 else hi1 if s1 > 0 else 0.0) + (
                lo2 if s2 < 0 else hi2 if s2 > 0 else 0.0
            )
            m_l = (lo3 if s3 < 0 else hi3 if s3 > 0 else 0.0) + (
                lo4 if s4 < 0 else hi4 if s4 > 0 else 0.0
            )
            r_r = c_r - alpha * m_r - beta * m_l
            r_l = c_l - beta * m_r - alpha * m_l
            a11 = eps + alpha * k_r
            a22 = eps + alpha * k_l
            a12 = beta * k_l
            a21 = beta * k_r
            det = a11 * a22 - a12 * a21
            lam_r = (r_r * a22 - a12 * r_l) / det
            lam_l = (a11 * r_l - a21 * r_r) / det
            n1 = -1 if lam_r <= lo1 else (1 if lam_r >= hi1 else 0)
            n2 = -1 if lam_r <= lo2 else (1 if lam_r >= hi2 else 0)
            n3 = -1 if lam_l <= lo3 else (1 if lam_l >= hi3 else 0)
            n4 = -1 if lam_l <= lo4 else (1 if lam_l >= hi4 else 0)
            if n1 == s1 and n2 == s2 and n3 == s3 and n4 == s4:
                found = True
                break
            # A change of cell: accept this one anyway if it is consistent to rounding
            # (a tie at a breakpoint, where two neighbouring cells give the same point).
            cell = (s1, s2, s3, s4)
            s_r = k_r * lam_r + m_r
            s_l = k_l * lam_l + m_l
            if _violation(cell, lam_r, lam_l, s_r, s_l, alpha, beta, eps, c_r, c_l, lo, hi) <= 1.0:
                found = True
                break
            s1, s2, s3, s4 = n1, n2, n3, n4
        if not found:
            it = -1
            best = math.inf
            for c in _CELLS:
                sol = _cell(c, alpha, beta, eps, c_r, c_l, lo, hi)
                v = _violation(c, *sol, alpha, beta, eps, c_r, c_l, lo, hi)
                if v < best:
                    best = v
                    s1, s2, s3, s4 = c
                    lam_r, lam_l = sol[0], sol[1]
                    if v <= 1.0:
                        break
    if it == 1:
        # The all-free cell was consistent: the levels are strictly inside every box.
        sat = (
            lam_r - lo1 <= SAT_TOL
            or hi1 - lam_r <= SAT_TOL
            or lam_r - lo2 <= SAT_TOL
            or hi2 - lam_r <= SAT_TOL
            or lam_l - lo3 <= SAT_TOL
            or hi3 - lam_l <= SAT_TOL
            or lam_l - lo4 <= SAT_TOL
            or hi4 - lam_l <= SAT_TOL
        )
        return [lam_r, lam_r, lam_l, lam_l], it, sat
    x = [
        lo1 if s1 < 0 else hi1 if s1 > 0 else min(max(lam_r, lo1), hi1),
        lo2 if s2 < 0 else hi2 if s2 > 0 else min(max(lam_r, lo2), hi2),
        lo3 if s3 < 0 else hi3 if s3 > 0 else min(max(lam_l, lo3), hi3),
        lo4 if s4 < 0 else hi4 if s4 > 0 else min(max(lam_l, lo4), hi4),
    ]
    return x, it, bool(s1 or s2 or s3 or s4) or is_saturated(x, lo, hi)


class SaturatedQPExact:
    """``qp-exact``: the saturated QP of ``qp``, solved exactly (to rounding).

    Parameters
    ----------
    vehicle : VehicleParams, optional
        The geometry (a, b); default :meth:`VehicleParams.paper`.
    weights : (float, float), optional
        ``(w_X, w_psi)`` [1/N, 1/(N m)]; default ``(1, 1/b)`` (see
        :func:`~qprover.allocation.problem.default_weights`).
    regularization : float, optional
        ``eps`` > 0; default :data:`~qprover.allocation.problem.DEFAULT_REGULARIZATION`.

    Attributes
    ----------
    weights, regularization
        As resolved.
    problem : AllocationQP
        The QP's data.
    exhaustive_calls : int
        Calls that needed the exhaustive enumeration (none seen in the tests and the
        benchmark; :func:`solve_levels` returns the cells visited per call).

    Notes
    -----
    ``allocate`` runs :func:`~qprover.allocation.problem.unpack_request` (shape,
    finiteness and ``lower <= upper``; raises ParameterError). There is no solver
    that can fail: ``fallback`` is always False.
    """

    name = "qp-exact"

    def __init__(
        self,
        vehicle: VehicleParams | None = None,
        weights: Sequence[float] | None = None,
        regularization: float = DEFAULT_REGULARIZATION,
    ) -> None:
        self.vehicle = vehicle if vehicle is not None else VehicleParams.paper()
        self.problem = AllocationQP.for_vehicle(self.vehicle, weights, regularization)
        self.weights: tuple[float, float] = self.problem.weights
        self.regularization: float = self.problem.regularization
        p = self.problem
        self._consts = (p.a, p.alpha, p.beta, p.regularization, p.wx2, p.wpsi2_b)
        self._free_cell = _free_cell(p.alpha, p.beta, p.regularization)
        self.exhaustive_calls = 0

    def reset(self) -> None:
        """Zero :attr:`exhaustive_calls`."""
        self.exhaustive_calls = 0

    def allocate(
        self, wrench: ArrayLike, lateral: ArrayLike, lower: ArrayLike, upper: ArrayLike
    ) -> AllocationResult:
        """Exact optimum for F* = (F_X [N], M_psi [N m]), F_l (4,) [N], bounds (4,) [N]."""
        t0 = _perf_counter()
        a, alpha, beta, eps, wx2, wpsi2_b = self._consts
        t_x, t_psi, lo, hi = unpack_request(wrench, lateral, lower, upper, a)
        x, it, sat = solve_levels(
            alpha,
            beta,
            eps,
            wx2 * t_x + wpsi2_b * t_psi,
            wx2 * t_x - wpsi2_b * t_psi,
            lo,
            hi,
            self._free_cell,
        )
        if it < 0:
            self.exhaustive_calls += 1
        return _tuple_new(  # type: ignore[no-any-return]
            AllocationResult, (np.array(x), sat, "solved", False, _perf_counter() - t0)
        )
