"""``qp-exact`` against an exact rational-arithmetic oracle, and its structural properties.

The oracle (:func:`oracle_box_qp`) solves ``min 1/2 x' P x + q' x, lo <= x <= hi`` for
the 4 x 4 problem in :class:`fractions.Fraction` arithmetic, with no rounding at all:
it enumerates the 81 active sets (each wheel free, at its lower or at its upper bound),
solves each reduced system exactly and accepts the one whose KKT conditions hold
exactly. It uses nothing of ``qp-exact``'s side structure (it works on the generic
4 x 4 ``P`` and ``q``), only the float data of the request, converted exactly.
``qp-exact`` must agree with it to 1e-9 N per wheel.
"""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_allocation_strategies import VEHICLE, Request, requests

from qprover.allocation import cells, exact, get
from qprover.allocation.exact import SaturatedQPExact
from qprover.allocation.problem import AllocationQP
from qprover.allocation.pseudo_inverse import clipped_pseudo_inverse

TOL_EXACT = 1e-9  # [N] qp-exact vs the rational oracle, per wheel

Frac = Fraction
Mat = list[list[Fraction]]


def _solve_exact(M: Mat, v: list[Fraction]) -> list[Fraction]:
    """Gaussian elimination in rationals (M is positive definite here)."""
    n = len(v)
    a = [[*row, v[i]] for i, row in enumerate(M)]
    for c in range(n):
        p = next(r for r in range(c, n) if a[r][c] != 0)
        a[c], a[p] = a[p], a[c]
        for r in range(n):
            if r != c and a[r][c] != 0:
                f = a[r][c] / a[c][c]
                a[r] = [x - f * y for x, y in zip(a[r], a[c], strict=True)]
    return [a[i][n] / a[i][i] for i in range(n)]


def exact_problem(qp: AllocationQP, req: Request) -> tuple[Mat, list[Fraction]]:
    """``P = 2 (A_t' W^2 A_t + eps I)`` and ``q = -2 A_t' W^2 (F* - A_l F_l)``, exactly."""
    wrench, lat, _, _ = req
    a, b = Frac(qp.a), Frac(qp.b)
    wx, wp = Frac(qp.weights[0]), Frac(qp.weights[1])
    eps = Frac(qp.regularization)
    At = [[Frac(1)] * 4, [b, b, -b, -b]]
    Al = [[Frac(0)] * 4, [-a, a, a, -a]]
    w2 = [wx * wx, wp * wp]
    t = [Frac(wrench[r]) - sum(Al[r][j] * Frac(lat[j]) for j in range(4)) for r in range(2)]
    P = [
        [
            2 * (sum(w2[r] * At[r][i] * At[r][j] for r in range(2)) + (eps if i == j else 0))
            for j in range(4)
        ]
        for i in range(4)
    ]
    q = [-2 * sum(w2[r] * At[r][i] * t[r] for r in range(2)) for i in range(4)]
    return P, q


def oracle_box_qp(
    P: Mat, q: list[Fraction], lo: list[float], hi: list[float], guess: list[int] | None = None
) -> list[Fraction]:
    """The exact minimiser of ``1/2 x'Px + q'x`` on the box, by KKT enumeration."""
    L = [Frac(v) for v in lo]
    H = [Frac(v) for v in hi]
    cells = list(itertools.product((-1, 0, 1), repeat=4))
    if guess is not None:
        cells.remove(tuple(guess))
        cells.insert(0, tuple(guess))
    for cell in cells:
        x: list[Fraction | None] = [
            L[i] if s < 0 else H[i] if s > 0 else None for i, s in enumerate(cell)
        ]
        free = [i for i, s in enumerate(cell) if s == 0]
        if free:
            M = [[P[i][j] for j in free] for i in free]
            rhs = [-q[i] - sum(P[i][j] * x[j] for j in range(4) if cell[j] != 0) for i in free]
            for i, v in zip(free, _solve_exact(M, rhs), strict=True):
                x[i] = v
        xs = [v for v in x if v is not None]
        if any(xs[i] < L[i] or xs[i] > H[i] for i in free):
            continue
        g = [sum(P[i][j] * xs[j] for j in range(4)) + q[i] for i in range(4)]
        if all(
            (s < 0 and g[i] >= 0) or (s > 0 and g[i] <= 0) or s == 0 for i, s in enumerate(cell)
        ):
            return xs
    raise AssertionError("no KKT point: the oracle is wrong")


def _guess(x: np.ndarray, lo: list[float], hi: list[float]) -> list[int]:
    return [-1 if x[i] == lo[i] else 1 if x[i] == hi[i] else 0 for i in range(4)]


def check_against_oracle(alloc: SaturatedQPExact, req: Request) -> np.ndarray:
    res = alloc.allocate(*req)
    P, q = exact_problem(alloc.problem, req)
    ref = oracle_box_qp(P, q, req[2], req[3], _guess(res.forces, req[2], req[3]))
    err = max(abs(float(Frac(res.forces[i]) - ref[i])) for i in range(4))
    assert err <= TOL_EXACT, (err, res.forces, [float(v) for v in ref])
    return res.forces


# -- the oracle itself ----------------------------------------------------------------------


def test_oracle_matches_a_hand_solved_problem() -> None:
    # 1/2 x'(2I)x + q'x: the minimiser is clip(-q/2) per coordinate.
    P = [[Frac(2) if i == j else Frac(0) for j in range(4)] for i in range(4)]
    q = [Frac(-10), Frac(4), Frac(0), Frac(-1)]
    x = oracle_box_qp(P, q, [-1.0, -1.0, -1.0, -1.0], [3.0, 3.0, 3.0, 3.0])
    assert x == [3, -1, 0, Frac(1, 2)]


# -- qp-exact vs the oracle -----------------------------------------------------------------

weights = st.one_of(
    st.just(None),
    st.tuples(st.floats(0.1, 10.0), st.floats(0.1, 50.0)),
)
regularizations = st.sampled_from([1e-9, 1e-6, 1e-3, 1e-1])


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(requests(), weights, regularizations)
def test_qp_exact_is_the_exact_optimum(req: Request, w: tuple | None, eps: float) -> None:
    """Every wheel within 1e-9 N of the rational optimum; bounds respected to 1e-9 N."""
    alloc = SaturatedQPExact(VEHICLE, weights=w, regularization=eps)
    x = check_against_oracle(alloc, req)
    assert np.all(x >= np.array(req[2]) - 1e-9) and np.all(x <= np.array(req[3]) + 1e-9)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(requests(), weights)
def test_exhaustive_enumeration_is_exact(req: Request, w: tuple | None) -> None:
    """The enumeration (the walk's last resort) gives the same exact optimum: with the
    walk cut to the all-free cell, every request whose unconstrained optimum is not
    consistent goes to the enumeration, which must then agree with the oracle."""
    alloc = SaturatedQPExact(VEHICLE, weights=w)
    p = alloc.problem
    t_psi = req[0][1] - VEHICLE.a * (req[1][1] + req[1][2] - req[1][0] - req[1][3])
    c_r, c_l = p.side_targets(req[0][0], t_psi)
    free, _ = cells.walk_cells(p.alpha, p.beta, p.regularization, c_r, c_l,
                               np.array(req[2], dtype=float), np.array(req[3], dtype=float),
                               0, 0, 0, 0, 1, False, np.zeros(4, dtype=np.int64), np.zeros(4))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(exact, "MAX_WALK", 1)  # only the all-free cell, then the enumeration
        x = check_against_oracle(alloc, req)
    assert alloc.exhaustive_calls == (0 if free == 1 else 1)
    walked = alloc.allocate(*req).forces
    np.testing.assert_allclose(x, walked, rtol=0, atol=1e-9)


def test_degenerate_box_makes_the_walk_cycle_and_the_enumeration_answers() -> None:
    """Found by hypothesis: with wheel 1's box degenerate (lo = hi = 0) the walk from the
    all-free cell cycles between the all-upper and all-lower cells, and the 81-cell
    enumeration gives the optimum (checked against the rational oracle)."""
    req: Request = ([0.0, 5.0], [0.0] * 4, [0.0, -5.0, -5.0, -5.0], [0.0, 5.0, 5.0, 5.0])
    alloc = SaturatedQPExact(VEHICLE, weights=(1.0, 1.0))
    x = check_against_oracle(alloc, req)
    assert alloc.exhaustive_calls == 1
    assert x[0] == 0.0 and x[1] == 5.0


def test_the_walk_can_cycle_on_non_overlapping_boxes_and_the_enumeration_answers() -> None:
    """Found in review: wheel 1's box [63, 69] N and wheel 2's [-78, -42] N do not
    overlap, so no common level frees both; the walk alternates between two cells and
    the enumeration gives the optimum (checked against the rational oracle)."""
    req: Request = (
        [-276.88527462, 53.57726056],
        [23.12306931, -19.01554474, 9.91876668, -2.80474918],
        [62.97734599, -78.34238725, 5.36686402, -52.09385154],
        [69.31544617, -42.25913167, 50.06639235, 11.25693051],
    )
    alloc = SaturatedQPExact(VEHICLE)
    check_against_oracle(alloc, req)
    assert alloc.exhaustive_calls == 1


# -- structure ------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(requests(kind="free"), weights, regularizations)
def test_unsaturated_optimum_is_the_ridge_solution(
    req: Request, w: tuple | None, eps: float
) -> None:
    """No bound active: x = (A_t'W^2A_t + eps I)^-1 A_t'W^2 t, to 1e-9 N.

    The ridge formula is evaluated exactly (rationals): a float ``numpy.linalg.solve``
    of the same 4 x 4 system is itself off by ~1e-16 cond(P) ~ 1e-9 N at eps = 1e-4
    and w_X = 7, which is why ``AllocationQP.ridge_solution`` is checked separately,
    at a tolerance that reflects its conditioning."""
    alloc = SaturatedQPExact(VEHICLE, weights=w, regularization=eps)
    res = alloc.allocate(*req)
    if not res.saturated:
        P, q = exact_problem(alloc.problem, req)
        ridge = [float(v) for v in _solve_exact(P, [-v for v in q])]
        np.testing.assert_allclose(res.forces, ridge, rtol=0, atol=TOL_EXACT)
        t = alloc.problem.target(req[0], req[1])
        cond = np.linalg.cond(alloc.problem.hessian())
        np.testing.assert_allclose(
            alloc.problem.ridge_solution(t),
            ridge,
            rtol=0,
            atol=1e-14 * cond * (1 + max(map(abs, ridge))),
        )


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    requests(kind="free"),
    st.one_of(st.just(None), st.tuples(st.floats(1.0, 10.0), st.floats(1.0, 50.0))),
)
def test_tiny_regularization_gives_the_pseudo_inverse(req: Request, w: tuple | None) -> None:
    """With eps = 1e-9 and the request attainable, qp-exact = A_t^+ t to 1e-6 N.

    The ridge shrinks the pseudo-inverse by eps / (4 w_X^2) along the side sum and
    eps / (4 w_psi^2 b^2) along the side difference (relative): under 5e-9 for weights
    >= 1, so 1e-6 N holds; a weight of 0.1 would shrink it by 1e-7 relative."""
    res = SaturatedQPExact(VEHICLE, weights=w, regularization=1e-9).allocate(*req)
    pinv = get("pinv").allocate(*req)
    np.testing.assert_allclose(res.forces, pinv.forces, rtol=0, atol=1e-6)
    assert not res.saturated


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(requests(kind="sat"), weights, regularizations)
def test_saturated_residual_no_larger_than_clipped_pinv(
    req: Request, w: tuple | None, eps: float
) -> None:
    """The QP's weighted residual beats the clipped pseudo-inverse's.

    Both are feasible and the QP minimises ``res^2 + eps ||x||^2``, so
    ``res_qp^2 <= res_clip^2 + eps (||x_clip||^2 - ||x_qp||^2)``: the residual is no
    larger up to that eps term (asserted exactly that way, plus 1e-9 rounding)."""
    alloc = SaturatedQPExact(VEHICLE, weights=w, regularization=eps)
    res = alloc.allocate(*req)
    qp = alloc.problem
    t = qp.target(req[0], req[1])
    clip = np.array(clipped_pseudo_inverse(qp.b, float(t[0]), float(t[1]), req[2], req[3]))
    r_qp, r_clip = qp.weighted_residual(res.forces, t), qp.weighted_residual(clip, t)
    slack = eps * (clip @ clip - res.forces @ res.forces)
    assert r_qp**2 <= r_clip**2 + slack + 1e-9
    assert qp.objective(res.forces, t) <= qp.objective(clip, t) + 1e-9


def test_golden_neutral_weights_per_side_clipping() -> None:
    """Hand derivation. Neutral weights (1, 1/b): the objective is
    ``2 (S_R - t_R)^2 + 2 (S_L - t_L)^2 + eps ||x||^2`` with ``t_R,L = (t_X +- t_psi/b)/2``.
    F* = (100 N, 30 N m), F_l = 0, bounds [-28.5, 14.6] N: t_R = 115.217 N > 2 * 14.6, so
    the right wheels sit at 14.6 N; t_L = -15.2174 N is attainable and
    ``S_L = t_L / (1 + eps/4)`` (the minimiser of ``2 (S - t_L)^2 + eps S^2 / 2``)."""
    eps = 1e-3
    t_l = (100.0 - 30.0 / 0.23) / 2.0
    s_l = t_l / (1.0 + eps / 4.0)
    res = SaturatedQPExact(VEHICLE, regularization=eps).allocate(
        (100.0, 30.0), [0.0] * 4, [-28.5] * 4, [14.6] * 4
    )
    np.testing.assert_allclose(res.forces, [14.6, 14.6, s_l / 2, s_l / 2], rtol=0, atol=1e-12)
    assert res.saturated and res.status == "solved" and not res.fallback


def test_golden_water_filling_within_a_side() -> None:
    """A side asked for 30 N with wheel boxes [-20, 10] and [-20, 25]: the minimum-norm
    split clips wheel 1 at 10 N and gives wheel 2 the remaining 20 N (within tiny eps)."""
    # t_R = 30 N (both sides' totals with t_psi = b (S_R - S_L), t_X = S_R + S_L), t_L = 0.
    s_r, s_l = 30.0, 0.0
    wrench = (s_r + s_l, VEHICLE.b * (s_r - s_l))
    res = SaturatedQPExact(VEHICLE, regularization=1e-9).allocate(
        wrench, [0.0] * 4, [-20.0, -20.0, -20.0, -20.0], [10.0, 25.0, 25.0, 25.0]
    )
    np.testing.assert_allclose(res.forces, [10.0, 20.0, 0.0, 0.0], rtol=0, atol=1e-6)
    assert res.forces[0] == 10.0  # pinned exactly on its bound


def test_degenerate_box_is_respected() -> None:
    res = SaturatedQPExact(VEHICLE).allocate(
        (40.0, 5.0), [0.0] * 4, [3.0, -20, -20, -20], [3.0, 20, 20, 20]
    )
    assert res.forces[0] == 3.0
    assert math.isfinite(float(np.sum(res.forces)))


@settings(max_examples=200, deadline=None)
@given(cell=st.tuples(*[st.sampled_from([-1, 0, 1])] * 4),
       alpha=st.floats(0.5, 4.0), ratio=st.floats(-0.99, 0.99), eps=st.floats(1e-6, 1.0),
       c=st.tuples(st.floats(-200.0, 200.0), st.floats(-200.0, 200.0)),
       lo=st.tuples(*[st.floats(-30.0, -1.0)] * 4), width=st.tuples(*[st.floats(0.0, 40.0)] * 4))
def test_cell_levels_solve_the_cells_side_equations(cell, alpha, ratio, eps, c, lo, width):
    """On a cell, each side's level lambda and the side's total S (its free wheels at
    lambda, its pinned ones at their bounds) satisfy
    ``eps lambda_R + alpha S_R + beta S_L = c_R`` and
    ``eps lambda_L + beta S_R + alpha S_L = c_L`` (``docs/allocation.md``); the totals
    are what the kernel returns."""
    beta = ratio * alpha
    lo_a = np.array(lo)
    hi_a = lo_a + np.array(width)
    lam_r, lam_l, s_r, s_l = cells.cell_levels(*cell, alpha, beta, eps, c[0], c[1], lo_a, hi_a)
    force = [lam_r if cell[i] == 0 and i < 2 else lam_l if cell[i] == 0 else
             (lo_a[i] if cell[i] < 0 else hi_a[i]) for i in range(4)]
    S_r, S_l = force[0] + force[1], force[2] + force[3]
    scale = 1.0 + abs(c[0]) + abs(c[1]) + alpha * (abs(S_r) + abs(S_l)) + abs(lam_r) + abs(lam_l)
    assert s_r == pytest.approx(S_r, rel=1e-12, abs=1e-12 * scale)
    assert s_l == pytest.approx(S_l, rel=1e-12, abs=1e-12 * scale)
    assert eps * lam_r + alpha * S_r + beta * S_l == pytest.approx(c[0], abs=1e-9 * scale)
    assert eps * lam_l + beta * S_r + alpha * S_l == pytest.approx(c[1], abs=1e-9 * scale)


@pytest.mark.parametrize("code_type", [int, np.int64])
def test_cell_levels_interpreted_equal_compiled_for_any_integer_codes(code_type) -> None:
    """The interpreted form of the kernel gives the compiled one's levels on all 81
    cells, whether the cell codes are Python ints or numpy int64 (a hot start reads them
    from an int64 array). With ``(s1 == 0) + (s2 == 0)`` two numpy bools added to a
    bool: True + True = True, so a side with two free wheels counted one, and the
    interpreted hot start (NUMBA_DISABLE_JIT=1, the mutation tool's mode) gave twice
    the forces."""
    lo = np.array([-20.0, -18.0, -25.0, -22.0])
    hi = np.array([12.0, 15.0, 11.0, 14.0])
    args = (2.0, 0.7, 1e-3, 30.0, -12.0, lo, hi)
    for cell in itertools.product((-1, 0, 1), repeat=4):
        want = cells.cell_levels(*cell, *args)
        interpreted = getattr(cells.cell_levels, "py_func", cells.cell_levels)  # numba off: itself
        got = interpreted(*(code_type(s) for s in cell), *args)
        assert got == pytest.approx(want, rel=1e-14, abs=1e-12), cell
