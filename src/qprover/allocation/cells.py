"""The allocation QP's cells: the compiled active-set core of ``qp-exact`` and of ``qp``'s
certified guesses.

The theory is in :mod:`qprover.allocation.exact`. In short: the box QP's optimum lies
on one *cell* (each wheel free, at its lower bound or at its upper bound); on a cell
the KKT conditions are a linear 2 x 2 system in the two side levels
``(lambda_R, lambda_L)``, and a cell whose solution is consistent with the cell's own
assumptions satisfies the KKT conditions, so it *is* the optimum (unique: the
objective is strictly convex). Checking one cell is therefore a certificate, exact to
rounding, and costs a 2 x 2 solve.

Cells are coded per wheel as ``-1`` (at the lower bound), ``0`` (free) or ``+1`` (at
the upper bound). The kernels take the bounds as float64 arrays of 4 and write their
answers into caller-owned arrays (no allocation per call); the bounds may also be
tuples of four floats (:func:`as_floats`, the path of list inputs):

- :func:`cell_levels`: the cell's 2 x 2 solve;
- :func:`cell_violation`: how far a cell's solution is from consistent (<= 1:
  consistent, see its docstring);
- :func:`walk_cells`: the active-set walk from a starting cell (``qp-exact`` starts
  from the all-free cell, ``qp``'s hot start tries the previous call's cell alone),
  with the enumeration of the 81 cells as the last resort;
- :func:`solve_on_cells`: the allocators' compiled front: the request check, then
  (``qp``) the previous call's cell and the all-free cell (the interior shortcut), or
  (``qp-exact``) the whole walk from the all-free cell.
"""

from __future__ import annotations

import math
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import NDArray

from ..compiled import Layout, jit
from ..physics import lateral_moment
from .base import at_bound
from .problem import AllocationQP, unpack_request

__all__ = [
    "BAD_REQUEST",
    "FREE_CELL_ANSWERED",
    "HOT_CELL_ANSWERED",
    "MAX_WALK",
    "NEEDS_SOLVER",
    "NO_CELL",
    "REL_TOL",
    "CellPrm",
    "allocate_on_cells",
    "as_floats",
    "cell_levels",
    "cell_violation",
    "is_vector",
    "pinv_on_request",
    "qp_constants",
    "request_on",
    "request_target",
    "solve_on_cells",
    "walk_cells",
]

#: Relative tolerance of the consistency check (a tie at a breakpoint, rounding).
REL_TOL = 1e-12
#: Cells the walk visits before it enumerates all 81.
MAX_WALK = 12
#: ``cell[0]`` of a cell memory that holds no guess (after a reset or a fallback).
NO_CELL = 2

#: :func:`solve_on_cells` codes.
BAD_REQUEST = -1
NEEDS_SOLVER = 0
HOT_CELL_ANSWERED = 1
FREE_CELL_ANSWERED = 2


_ND = np.ndarray
_F8 = np.dtype(np.float64)

#: Four values per wheel [N]: a float64 array or a tuple of four floats.
Vector4 = NDArray[np.float64] | tuple[float, float, float, float]


class CellPrm(Layout):
    """The rows of the ``consts`` array of :func:`solve_on_cells` (:func:`qp_constants`
    fills them from an :class:`~qprover.allocation.problem.AllocationQP`)."""

    A = 0  # Eq. 18's A_l: the lateral forces' moment arm [m]
    WX2 = 1  # w_X^2
    WPSI2_B = 2  # w_psi^2 b
    ALPHA = 3
    BETA = 4
    EPS = 5  # the regularization


def qp_constants(problem: AllocationQP) -> NDArray[np.float64]:
    """The ``consts`` array of :func:`solve_on_cells` for one QP (rows :class:`CellPrm`):
    ``a`` [m] (Eq. 18's ``A_l``), the weights' ``w_X^2``, ``w_psi^2 b``, ``alpha``,
    ``beta`` and the regularization."""
    p = problem
    return CellPrm.pack(a=p.a, wx2=p.wx2, wpsi2_b=p.wpsi2_b, alpha=p.alpha, beta=p.beta,
                        eps=p.regularization)


def as_floats(v: Any) -> tuple[float, float, float, float]:
    """Four numbers as a tuple of floats: how lists and tuples reach the kernels, which
    take float64 arrays or such tuples (a tuple is cheaper to build than a small array,
    ``docs/allocation.md``). Raises ValueError or TypeError for anything but four real numbers
    (``x + 0.0`` rejects strings, ``float`` rejects complex numbers)."""
    a, b, c, d = v
    return float(a + 0.0), float(b + 0.0), float(c + 0.0), float(d + 0.0)


_A = int(CellPrm.A)  # an int: cheaper to index from Python than the enum member
_SEQUENCES = (list, tuple)
_NO_LATERAL = np.zeros(4)  # F_l of a request whose t = F* - A_l F_l is already formed


def allocate_on_cells(
    wrench: Any, lateral: Any, lower: Any, upper: Any, consts: NDArray[np.float64],
    hot_start: bool, free_walk: int, enumerate_all: bool, cell: NDArray[np.int64],
    x: NDArray[np.float64],
) -> tuple[int, int, bool]:
    """:func:`solve_on_cells` on a request as the allocators receive it.

    float64 vectors go to the kernel as they are, lists and tuples as tuples of floats
    (:func:`as_floats`). Anything else, or anything that does not convert, goes
    through :func:`~qprover.allocation.problem.unpack_request` first, which raises the
    named ParameterError for a bad request, or accepts it (e.g. integer arrays) and
    hands the kernel its checked form. The code can still be :data:`BAD_REQUEST` for
    a request the check accepts: numbers whose float sums overflow (near 1e308).
    """
    f_x, m_psi, f_l, lo, hi = request_on(wrench, lateral, lower, upper, float(consts[_A]))
    return solve_on_cells(f_x, m_psi, f_l, lo, hi, consts, hot_start, free_walk,
                          enumerate_all, cell, x)


def is_vector(v: Any) -> TypeGuard[NDArray[np.float64]]:
    """Whether ``v`` is a float64 ndarray of one dimension: the compiled front's input
    type (its length is checked by :func:`solve_on_cells`)."""
    return type(v) is _ND and v.dtype is _F8 and v.ndim == 1


@jit
def cell_levels(
    s1: int, s2: int, s3: int, s4: int,
    alpha: float, beta: float, eps: float, c_r: float, c_l: float,
    lo: Vector4, hi: Vector4,
) -> tuple[float, float, float, float]:
    """Solve the 2 x 2 system on cell ``(s1..s4)``; return (lambda_R, lambda_L, S_R, S_L).

    ``S_side = k lambda_side + m`` with ``k`` the free wheels of the side and ``m`` the
    sum of its pinned bounds [N]; the determinant
    ``eps^2 + eps alpha (k_R + k_L) + (alpha^2 - beta^2) k_R k_L`` is > 0.
    """
    # int(): compiled, bool + bool is an int; interpreted, two numpy bools (the codes of a
    # hot start come from an int64 array) would add to a bool, True + True = True.
    k_r = int(s1 == 0) + int(s2 == 0)
    k_l = int(s3 == 0) + int(s4 == 0)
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


@jit
def _side_of(lam: float, lo: float, hi: float) -> int:
    """The cell code of a wheel whose side level is ``lam``: -1, 0 or +1."""
    return -1 if lam <= lo else (1 if lam >= hi else 0)


@jit
def cell_violation(
    s1: int, s2: int, s3: int, s4: int,
    lam_r: float, lam_l: float, s_r: float, s_l: float,
    alpha: float, beta: float, eps: float, c_r: float, c_l: float,
    lo: Vector4, hi: Vector4,
) -> float:
    """How far cell ``(s1..s4)``'s solution is from satisfying the cell's assumptions.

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
    - A wheel with ``lo == hi`` is pinned whichever bound the cell names: its
      multiplier may take either sign (without this the walk could cycle between
      its two pins).
    """
    tol_g = REL_TOL * (1.0 + abs(c_r) + abs(c_l) + (alpha + abs(beta)) * (abs(s_r) + abs(s_l)))
    free_r = s1 == 0 or s2 == 0
    free_l = s3 == 0 or s4 == 0
    worst = 0.0
    for i in range(4):
        si = s1 if i == 0 else s2 if i == 1 else s3 if i == 2 else s4
        right = i < 2
        lam = lam_r if right else lam_l
        tol_x = REL_TOL * (1.0 + abs(lam))
        if si == 0:
            v = max(lo[i] - lam, lam - hi[i], 0.0) / tol_x
        elif lo[i] == hi[i]:
            v = 0.0
        elif free_r if right else free_l:
            v = max(lam - lo[i], 0.0) / tol_x if si < 0 else max(hi[i] - lam, 0.0) / tol_x
        elif si < 0:
            v = max(eps * (lam - lo[i]), 0.0) / tol_g
        else:
            v = max(eps * (hi[i] - lam), 0.0) / tol_g
        worst = max(worst, v)
    return worst


@jit
def _write_forces(
    s1: int, s2: int, s3: int, s4: int, lam_r: float, lam_l: float,
    lo: Vector4, hi: Vector4, x: NDArray[np.float64],
) -> bool:
    """The cell's forces into ``x`` (pinned wheels exactly on their bounds); return
    whether a wheel is pinned or within :data:`~qprover.allocation.base.SAT_TOL` of a
    bound."""
    x[0] = lo[0] if s1 < 0 else hi[0] if s1 > 0 else min(max(lam_r, lo[0]), hi[0])
    x[1] = lo[1] if s2 < 0 else hi[1] if s2 > 0 else min(max(lam_r, lo[1]), hi[1])
    x[2] = lo[2] if s3 < 0 else hi[2] if s3 > 0 else min(max(lam_l, lo[2]), hi[2])
    x[3] = lo[3] if s4 < 0 else hi[3] if s4 > 0 else min(max(lam_l, lo[3]), hi[3])
    sat = s1 != 0 or s2 != 0 or s3 != 0 or s4 != 0
    for i in range(4):
        if at_bound(x[i], lo[i], hi[i]):
            sat = True
    return sat


@jit
def walk_cells(
    alpha: float, beta: float, eps: float, c_r: float, c_l: float,
    lo: Vector4, hi: Vector4,
    s1: int, s2: int, s3: int, s4: int,
    max_walk: int, enumerate_all: bool,
    cell: NDArray[np.int64], x: NDArray[np.float64],
) -> tuple[int, bool]:
    """The active-set walk from cell ``(s1..s4)`` to the optimum.

    Solve the cell, move to the cell its levels fall in, and stop at the first
    self-consistent cell (a piecewise-linear Newton iteration, without a guarantee: it
    can cycle, e.g. when a side's two boxes do not overlap, and then the enumeration
    answers); a cell whose
    levels fall in another cell is still accepted when it is consistent to rounding
    (a tie at a breakpoint, where neighbouring cells give the same point).

    Parameters
    ----------
    alpha, beta, eps, c_r, c_l : float
        The side constants of :mod:`qprover.allocation.exact`.
    lo, hi : (4,) float64 arrays
        Finite bounds [N], ``lo <= hi``.
    s1, s2, s3, s4 : int
        The starting cell.
    max_walk : int
        Cells visited at most before giving up (or enumerating).
    enumerate_all : bool
        After ``max_walk`` cells, enumerate the 81 and take the most consistent one.
    cell : (4,) int64 array
        Output: the accepted cell (left untouched when nothing was accepted).
    x : (4,) float64 array
        Output: the optimal drawbar pulls [N] (untouched when nothing was accepted).

    Returns
    -------
    (int, bool)
        Cells visited (``-1``: the enumeration was needed, and it takes the most
        consistent cell; ``0``: no answer, either no cell accepted within ``max_walk``
        and ``enumerate_all`` False, or a cell's levels overflowed to inf or NaN, which
        a request near the float range can do), and whether the answer is saturated (a
        wheel pinned or within ``SAT_TOL`` of a bound).
    """
    it = 0
    while it < max_walk:
        it += 1
        lam_r, lam_l, s_r, s_l = cell_levels(s1, s2, s3, s4, alpha, beta, eps, c_r, c_l, lo, hi)
        if not math.isfinite(lam_r + lam_l):
            return 0, False  # overflow (a request near the float range): no answer here
        n1 = _side_of(lam_r, lo[0], hi[0])
        n2 = _side_of(lam_r, lo[1], hi[1])
        n3 = _side_of(lam_l, lo[2], hi[2])
        n4 = _side_of(lam_l, lo[3], hi[3])
        if (n1 == s1 and n2 == s2 and n3 == s3 and n4 == s4) or cell_violation(
            s1, s2, s3, s4, lam_r, lam_l, s_r, s_l, alpha, beta, eps, c_r, c_l, lo, hi
        ) <= 1.0:
            cell[0], cell[1], cell[2], cell[3] = s1, s2, s3, s4
            return it, _write_forces(s1, s2, s3, s4, lam_r, lam_l, lo, hi, x)
        s1, s2, s3, s4 = n1, n2, n3, n4
    if not enumerate_all:
        return 0, False
    best = math.inf
    b1 = b2 = b3 = b4 = 0
    blr = bll = 0.0
    for c1 in range(-1, 2):
        for c2 in range(-1, 2):
            for c3 in range(-1, 2):
                for c4 in range(-1, 2):
                    lam_r, lam_l, s_r, s_l = cell_levels(
                        c1, c2, c3, c4, alpha, beta, eps, c_r, c_l, lo, hi)
                    v = cell_violation(c1, c2, c3, c4, lam_r, lam_l, s_r, s_l,
                                       alpha, beta, eps, c_r, c_l, lo, hi)
                    if v < best:
                        best = v
                        b1, b2, b3, b4 = c1, c2, c3, c4
                        blr, bll = lam_r, lam_l
    if best == math.inf:  # every cell's solve overflowed (NaN): no answer
        return 0, False
    cell[0], cell[1], cell[2], cell[3] = b1, b2, b3, b4
    return -1, _write_forces(b1, b2, b3, b4, blr, bll, lo, hi, x)


@jit
def request_target(f_x: float, m_psi: float, f_l: Vector4, lo: Vector4, hi: Vector4,
                   a: float) -> tuple[bool, float]:
    """The request check of the compiled allocators and the moment target of Eq. 19.

    Returns ``(ok, t_psi)``: ``t_psi = M* - A_l F_l`` [N m] (the half wheelbase ``a``
    [m]), and ``ok`` False for sizes other than 4, NaN/inf (or sums that overflow) and
    ``lo > hi`` on a wheel (the caller raises the named error).
    """
    if len(f_l) != 4 or len(lo) != 4 or len(hi) != 4:
        return False, 0.0
    t_psi = m_psi - lateral_moment(a, f_l[0], f_l[1], f_l[2], f_l[3])  # Eq. 19
    if not math.isfinite(f_x + t_psi):
        return False, 0.0
    if not math.isfinite(lo[0] + lo[1] + lo[2] + lo[3] + hi[0] + hi[1] + hi[2] + hi[3]):
        return False, 0.0
    if lo[0] > hi[0] or lo[1] > hi[1] or lo[2] > hi[2] or lo[3] > hi[3]:
        return False, 0.0
    return True, t_psi


@jit
def pinv_on_request(f_x: float, m_psi: float, f_l: Vector4, lo: Vector4, hi: Vector4,
                    a: float, rows: NDArray[np.float64], x: NDArray[np.float64]) -> int:
    """Eq. 19 with a fixed pseudo-inverse, compiled: the request check, then
    ``x = A_t^+ (F* - A_l F_l)`` into ``x`` with ``rows`` the (4, 2) pseudo-inverse.

    Returns :data:`BAD_REQUEST`, or 1 (answered, unsaturated) or 2 (answered, a wheel
    on or beyond a bound to :data:`~qprover.allocation.base.SAT_TOL`).
    """
    ok, t_psi = request_target(f_x, m_psi, f_l, lo, hi, a)
    if not ok:
        return BAD_REQUEST
    sat = False
    for i in range(4):
        v = rows[i, 0] * f_x + rows[i, 1] * t_psi
        x[i] = v
        if at_bound(v, lo[i], hi[i]):
            sat = True
    return 2 if sat else 1


def request_on(wrench: Any, lateral: Any, lower: Any, upper: Any, a: float,
               ) -> tuple[float, float, Vector4, Vector4, Vector4]:
    """A request in the compiled allocators' input form: ``(f_x, m_psi, f_l, lo, hi)``.

    float64 vectors pass as they are, lists and tuples become tuples of floats
    (:func:`as_floats`); anything else goes through
    :func:`~qprover.allocation.problem.unpack_request`, which raises the named
    ParameterError for a bad request or returns its checked form (with F_l folded
    into the moment target).
    """
    try:
        w = wrench.tolist() if type(wrench) is _ND else wrench
        if type(w) in _SEQUENCES:
            f_x, m_psi = w
            f_x = float(f_x + 0.0)
            m_psi = float(m_psi + 0.0)
            if is_vector(lateral) and is_vector(lower) and is_vector(upper):
                return f_x, m_psi, lateral, lower, upper
            if (type(lateral) in _SEQUENCES and type(lower) in _SEQUENCES
                    and type(upper) in _SEQUENCES):
                return f_x, m_psi, as_floats(lateral), as_floats(lower), as_floats(upper)
    except (TypeError, ValueError):
        pass
    t_x, t_psi, lo, hi = unpack_request(wrench, lateral, lower, upper, a)
    return float(t_x), float(t_psi), _NO_LATERAL, as_floats(lo), as_floats(hi)


@jit
def solve_on_cells(
    f_x: float, m_psi: float,
    f_l: Vector4, lo: Vector4, hi: Vector4,
    consts: NDArray[np.float64], hot_start: bool, free_walk: int, enumerate_all: bool,
    cell: NDArray[np.int64], x: NDArray[np.float64],
) -> tuple[int, int, bool]:
    """Check one allocation request, then answer it on the QP's cells if it can.

    The request is ``F* = (f_x [N], m_psi [N m])``, the lateral forces ``f_l`` (4,)
    [N] and the bounds ``lo``, ``hi`` (4,) [N]; ``t = F* - A_l F_l`` (Eq. 19).
    ``consts`` holds the QP's constants (rows :class:`CellPrm`: a [m], w_X^2, w_psi^2 b,
    alpha, beta, eps; :func:`qp_constants`; one array, since each kernel argument costs
    time to pass). Then,
    each answer certified by :func:`walk_cells` (exact to rounding when accepted):

    1. ``hot_start``: the cell held in ``cell`` (the previous call's active set)
       alone, unless ``cell[0] == NO_CELL``;
    2. ``free_walk > 0``: the walk from the all-free cell, at most ``free_walk``
       cells (1: the unconstrained optimum alone, ``qp``'s interior shortcut;
       :data:`MAX_WALK` with ``enumerate_all``: ``qp-exact``), skipped when the
       first guess was the all-free cell and ``free_walk == 1``.

    Returns
    -------
    (int, int, bool)
        The code: :data:`BAD_REQUEST` (sizes, NaN/inf, ``lo > hi``: the caller
        raises the named error), :data:`NEEDS_SOLVER` (no answer: ask the back end),
        :data:`HOT_CELL_ANSWERED` or :data:`FREE_CELL_ANSWERED` (``x`` and ``cell``
        hold the answer); the cells the walk visited (``-1``: it enumerated); and
        whether the answer is saturated.
    """
    ok, t_psi = request_target(f_x, m_psi, f_l, lo, hi, consts[CellPrm.A])
    if not ok:
        return BAD_REQUEST, 0, False
    wx2 = consts[CellPrm.WX2]
    wpsi2_b = consts[CellPrm.WPSI2_B]
    alpha = consts[CellPrm.ALPHA]
    beta = consts[CellPrm.BETA]
    eps = consts[CellPrm.EPS]
    c_r = wx2 * f_x + wpsi2_b * t_psi
    c_l = wx2 * f_x - wpsi2_b * t_psi
    tried_free = False
    if hot_start and cell[0] != NO_CELL:
        s1, s2, s3, s4 = cell[0], cell[1], cell[2], cell[3]
        it, sat = walk_cells(alpha, beta, eps, c_r, c_l, lo, hi, s1, s2, s3, s4, 1, False,
                             cell, x)
        if it > 0:
            return HOT_CELL_ANSWERED, it, sat
        tried_free = s1 == 0 and s2 == 0 and s3 == 0 and s4 == 0
    if free_walk > 1 or (free_walk == 1 and not tried_free):
        it, sat = walk_cells(alpha, beta, eps, c_r, c_l, lo, hi, 0, 0, 0, 0, free_walk,
                             enumerate_all, cell, x)
        if it != 0:
            return FREE_CELL_ANSWERED, it, sat
    return NEEDS_SOLVER, 0, False
