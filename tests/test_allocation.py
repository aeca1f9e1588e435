"""Allocation registry, the pseudo-inverse (Eq. 19) and closed form (Eq. 20), input
checks, failure injection (fallback, never an exception) and silence on stdout."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_allocation_strategies import VEHICLE, Request, requests

from qprover import allocation
from qprover.allocation import AllocationResult, Allocator, available, get
from qprover.allocation.backends import SOLVED, available_backends, make_backend
from qprover.allocation.problem import AllocationQP, default_weights, unpack_request
from qprover.allocation.pseudo_inverse import clipped_pseudo_inverse
from qprover.errors import ParameterError, SolverNotFoundError
from qprover.vehicle import VehicleParams

ALLOCATORS = ["pinv", "closed-form", "qp", "qp-exact"]
REQ: Request = ([60.0, 12.0], [3.0, -2.0, 1.0, 4.0], [-28.6] * 4, [14.6] * 4)


# -- registry -------------------------------------------------------------------------------


def test_registry_lists_the_four_allocators() -> None:
    assert available() == ALLOCATORS == list(allocation.REGISTRY)


@pytest.mark.parametrize("name", ALLOCATORS)
def test_get_builds_an_allocator_for_the_paper_vehicle(name: str) -> None:
    alloc = get(name)
    assert isinstance(alloc, Allocator)
    assert alloc.name == name
    res = alloc.allocate(*REQ)
    assert isinstance(res, AllocationResult)
    assert res.forces.shape == (4,) and res.forces.dtype == float
    assert res.status == "solved" and not res.fallback and res.solve_time_s > 0.0


def test_unknown_allocator_and_option_raise_parameter_error() -> None:
    with pytest.raises(ParameterError, match=r"allocator 'lp' is unknown.*'qp-exact'"):
        get("lp")
    with pytest.raises(ParameterError, match=r"^allocator 'pinv' takes no option 'weights': "
                                             r"it takes no options$"):
        get("pinv", weights=(1.0, 1.0))
    with pytest.raises(ParameterError, match=r"^allocator 'qp-exact' takes no option "
                       r"'tolerance': expected some of \['regularization', 'weights'\]$"):
        get("qp-exact", tolerance=1e-3)


def test_unknown_backend_and_missing_qpsolvers_solver() -> None:
    with pytest.raises(ParameterError, match="backend = 'gurobi' is unknown"):
        get("qp", backend="gurobi")
    with pytest.raises(SolverNotFoundError, match=r"qpsolvers has no solver 'nosuch'.*pip install"):
        get("qp", backend="qpsolvers:nosuch")
    # a misspelt installed solver: the closest one, no advice to install the misspelling
    with pytest.raises(SolverNotFoundError, match=r"no solver 'osqpp' installed \(did you "
                       r"mean 'osqp'\?\) \(installed: \[[^]]*\]\)$"):
        get("qp", backend="qpsolvers:osqpp")
    # an unknown OSQP setting: named alone (not with the back end's own settings), with
    # the option that holds it and the closest setting OSQP has
    with pytest.raises(ParameterError, match=r"^OSQPBackend\.backend_options = "
                       r"\{'eps_abss': 1e-05\}: OSQP has no setting 'eps_abss' \(did you "
                       r"mean 'eps_abs'\?\)$"):
        get("qp", backend_options={"eps_abss": 1e-5, "eps_rel": 1e-5})
    with pytest.raises(ParameterError, match=r"OSQP has no setting 'zzz'$"):
        get("qp", backend_options={"zzz": 1})
    # a known setting with a value OSQP's validation refuses: a ParameterError naming
    # the setting and OSQP's code, not a bare OSQPException(2)
    with pytest.raises(ParameterError,
                       match=r"refuses the setting\(s\) \{'rho': -1.0\} .*SETTINGS_VALIDATION"):
        get("qp", backend_options={"rho": -1.0})
    with pytest.raises(ParameterError, match=r"'qpsolvers:quadprog'.*set-up solve failed"):
        get("qp", backend="qpsolvers:quadprog", backend_options={"not_a_setting": 1})
    assert "osqp" in available_backends() and "qpsolvers:daqp" in available_backends()


def test_qp_exposes_weights_and_regularization() -> None:
    b = VEHICLE.b
    for name in ("qp", "qp-exact"):
        alloc = get(name)
        assert alloc.weights == (1.0, 1.0 / b) == default_weights(VEHICLE)
        assert alloc.regularization == 1e-3
        alloc = get(name, weights=(2.0, 3.0), regularization=1e-5)
        assert alloc.weights == (2.0, 3.0) and alloc.regularization == 1e-5


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"weights": (0.0, 1.0)}, r"weights\[0\] \(w_X\) = 0.0 is out of range"),
        ({"weights": (1.0, -2.0)}, r"weights\[1\] \(w_psi\) = -2.0 is out of range"),
        ({"weights": (1.0,)}, r"weights = \(1.0,\): expected \(w_X, w_psi\)"),
        ({"weights": 3.0}, r"weights = 3.0: expected \(w_X, w_psi\)"),
        ({"regularization": 0.0}, "regularization = 0.0 is out of range"),
        ({"regularization": float("nan")}, "regularization = nan is not finite"),
    ],
)
def test_bad_qp_parameters_name_the_field(kwargs: dict, match: str) -> None:
    for name in ("qp", "qp-exact"):
        with pytest.raises(ParameterError, match=match):
            get(name, **kwargs)


def test_allocators_follow_the_vehicle_geometry() -> None:
    wide = VehicleParams.paper(b=0.4, a=0.5)
    p = AllocationQP.for_vehicle(wide)
    assert (p.a, p.b) == (0.5, 0.4)
    # A pure moment on the wide vehicle: DP = +-M / (4 b) per wheel (Eq. 20).
    res = get("closed-form", vehicle=wide).allocate([0.0, 4.0], [0.0] * 4, [-50] * 4, [50] * 4)
    np.testing.assert_allclose(res.forces, [2.5, 2.5, -2.5, -2.5], rtol=0, atol=1e-12)
    ex = get("qp-exact", vehicle=wide, regularization=1e-9)
    ex_res = ex.allocate([0.0, 4.0], [0.0] * 4, [-50] * 4, [50] * 4)
    np.testing.assert_allclose(ex_res.forces, res.forces, atol=1e-6)


# -- Eqs. 19-20 -----------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.05, 1.0),
    st.floats(0.05, 1.0),
    st.lists(st.floats(-200, 200), min_size=2, max_size=2),
    st.lists(st.floats(-50, 50), min_size=4, max_size=4),
)
def test_closed_form_equals_pinv(a: float, b: float, wrench: list, lat: list) -> None:
    vehicle = VehicleParams.paper(a=a, b=b)
    bounds = ([-1e3] * 4, [1e3] * 4)
    x_pinv = get("pinv", vehicle=vehicle).allocate(wrench, lat, *bounds).forces
    x_cf = get("closed-form", vehicle=vehicle).allocate(wrench, lat, *bounds).forces
    np.testing.assert_allclose(x_cf, x_pinv, rtol=0, atol=1e-12 * (1 + np.max(np.abs(x_pinv))))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(requests())
def test_pinv_delivers_the_wrench_and_reports_saturation(req: Request) -> None:
    """A_t x = F* - A_l F_l exactly (Eq. 19); ``saturated`` iff a wheel leaves/touches its box."""
    res = get("pinv").allocate(*req)
    p = AllocationQP.for_vehicle(VEHICLE)
    t = p.target(req[0], req[1])
    np.testing.assert_allclose(p.A_t @ res.forces, t, rtol=0, atol=1e-9)
    lo, hi = np.array(req[2]), np.array(req[3])
    outside = np.any(res.forces <= lo + 1e-9) or np.any(res.forces >= hi - 1e-9)
    assert res.saturated == outside


def test_pinv_hand_values() -> None:
    # Eq. 20 with b = 0.23: DP_i = F_X/4 +- M/(4 b); lateral forces enter through
    # A_l = [[0]*4, [-a, a, a, -a]] (Eq. 18): F_l = (1, 0, 0, 0) adds a moment of -a.
    x = get("pinv").allocate([8.0, 0.92], [1.0, 0.0, 0.0, 0.0], [-50] * 4, [50] * 4).forces
    m = 0.92 + 0.35
    np.testing.assert_allclose(x, [2 + m / 0.92, 2 + m / 0.92, 2 - m / 0.92, 2 - m / 0.92])


def test_clipped_pseudo_inverse_clips_each_wheel() -> None:
    x = clipped_pseudo_inverse(0.23, 100.0, 30.0, [-28.6] * 4, [14.6, 14.6, 14.6, 5.0])
    right = 25.0 + 30.0 / 0.92
    left = 25.0 - 30.0 / 0.92
    assert x == [14.6, 14.6, max(left, -28.6), min(left, 5.0)]
    assert right > 14.6


# -- input checks ---------------------------------------------------------------------------

BAD_INPUTS = [
    (([np.nan, 0.0], [0.0] * 4, [-1.0] * 4, [1.0] * 4), "expected finite values"),
    (([0.0, 0.0], [0.0, np.inf, 0.0, 0.0], [-1.0] * 4, [1.0] * 4), "expected finite values"),
    (([0.0, 0.0], [0.0] * 4, [-1.0, -1.0, 2.0, -1.0], [1.0] * 4), "lower <= upper"),
    (([0.0, 0.0], [0.0] * 4, [-1.0] * 4, [1.0, 1.0, np.nan, 1.0]), "finite bounds"),
    (([0.0, 0.0], [0.0] * 4, [-np.inf] * 4, [1.0] * 4), "finite bounds"),
    (([0.0, 0.0, 0.0], [0.0] * 4, [-1.0] * 4, [1.0] * 4), "expected 2, 4, 4 and 4 real numbers"),
    (([0.0, 0.0], [0.0] * 3, [-1.0] * 4, [1.0] * 4), "expected 2, 4, 4 and 4 real numbers"),
    (([0.0, 0.0], [0.0] * 4, np.zeros((4, 1)), [1.0] * 4), "expected 2, 4, 4 and 4 real numbers"),
    (([0.0, "x"], [0.0] * 4, [-1.0] * 4, [1.0] * 4), "expected 2, 4, 4 and 4 real numbers"),
    ((None, [0.0] * 4, [-1.0] * 4, [1.0] * 4), "expected 2, 4, 4 and 4 real numbers"),
]


@pytest.mark.parametrize("name", ALLOCATORS)
@pytest.mark.parametrize(("req", "match"), BAD_INPUTS)
def test_bad_requests_raise_parameter_error(name: str, req: tuple, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        get(name).allocate(*req)


@pytest.mark.parametrize("name", ALLOCATORS)
def test_array_tuple_and_list_inputs_agree(name: str) -> None:
    alloc = get(name)
    x_list = alloc.allocate(*REQ).forces
    x_arr = alloc.allocate(*(np.array(v) for v in REQ)).forces
    x_tup = alloc.allocate(*(tuple(v) for v in REQ)).forces
    np.testing.assert_allclose(x_arr, x_list, atol=1e-9)
    np.testing.assert_allclose(x_tup, x_list, atol=1e-9)


# -- failure injection ----------------------------------------------------------------------


class _Raises:
    name = "raises"

    def __init__(self, problem: AllocationQP) -> None:
        pass

    def solve(self, t_x: float, t_psi: float, lower: list, upper: list) -> tuple:
        raise RuntimeError("solver crashed")


class _NotSolved:
    name = "not-solved"

    def __init__(self, problem: AllocationQP) -> None:
        pass

    def solve(self, t_x: float, t_psi: float, lower: list, upper: list) -> tuple:
        return [0.0] * 4, "not-solved: primal infeasible"


class _NaN:
    name = "nan"

    def __init__(self, problem: AllocationQP) -> None:
        pass

    def solve(self, t_x: float, t_psi: float, lower: list, upper: list) -> tuple:
        return np.array([1.0, np.nan, 0.0, 0.0]), SOLVED


@pytest.mark.parametrize(
    ("backend", "options", "status"),
    [
        (_Raises, {}, "raises: RuntimeError: solver crashed"),
        (_NotSolved, {}, "not-solved: primal infeasible"),
        (_NaN, {}, "nan: non-finite or malformed solution"),
        ("osqp", {"max_iter": 1}, "osqp: OSQP_MAX_ITER_REACHED"),
        ("cvxpy", {"solver": "NO_SUCH_SOLVER"}, "cvxpy: SolverError"),
    ],
)
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(req=requests())
def test_failing_backend_falls_back_to_clipped_pinv(
    backend: object, options: dict, status: str, req: Request
) -> None:
    alloc = get("qp", backend=backend, backend_options=options, interior_shortcut=False,
                hot_start=False)
    if backend == "osqp":
        # OSQP's one iteration from x = 0 does solve a request whose target is ~0 (a
        # fresh clone's run drew a 1e-45 wrench): only a real target must fail there.
        t = alloc.problem.target(req[0], req[1])
        assume(float(np.hypot(t[0], t[1])) > 1e-2)
    for k in (1, 2):
        res = alloc.allocate(*req)  # never raises
        assert res.fallback and res.status.startswith(status)
        assert alloc.fallbacks == k and alloc.calls == k
        p = alloc.problem
        t = p.target(req[0], req[1])
        expected = clipped_pseudo_inverse(p.b, float(t[0]), float(t[1]), req[2], req[3])
        np.testing.assert_allclose(res.forces, expected, rtol=0, atol=1e-12)
        assert np.all(res.forces >= np.array(req[2])) and np.all(res.forces <= np.array(req[3]))
    assert alloc.last_failure.startswith(status)
    alloc.reset()
    assert alloc.fallbacks == 0 and alloc.calls == 0


def test_backend_factory_receives_the_problem_and_options() -> None:
    seen: dict = {}

    class Probe:
        name = "probe"

        def __init__(self, problem: AllocationQP, **opts: object) -> None:
            seen.update(problem=problem, opts=opts)

        def solve(self, t_x: float, t_psi: float, lower: list, upper: list) -> tuple:
            return [0.5, 0.5, 0.5, 0.5], SOLVED

    alloc = get("qp", backend=Probe, backend_options={"k": 1}, weights=(1.0, 2.0),
                interior_shortcut=False, hot_start=False)
    assert seen["opts"] == {"k": 1} and seen["problem"].weights == (1.0, 2.0)
    res = alloc.allocate(*REQ)
    assert not res.fallback and list(res.forces) == [0.5] * 4
    assert isinstance(make_backend(Probe, alloc.problem), Probe)


# -- silence --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "backend", ["osqp", "cvxpy", *[b for b in available_backends() if b.startswith("qpsolvers:")]]
)
def test_qp_prints_nothing(backend: str, capfd: pytest.CaptureFixture[str]) -> None:
    """Nothing on stdout (fd 1 included), saturated or not: OSQP would otherwise print
    "Polishing not needed" on every unsaturated solve and HiGHS a banner once."""
    alloc = get("qp", backend=backend, interior_shortcut=False, hot_start=False)
    for req in (REQ, ([0.0, 0.0], [0.0] * 4, [-5.0] * 4, [5.0] * 4), ([300.0, 90.0], *REQ[1:])):
        alloc.allocate(*req)
    out, _ = capfd.readouterr()
    assert out == ""


# -- the interior shortcut of SaturatedQP ---------------------------------------------------


@pytest.mark.parametrize("weights", [None, (1.0, 4.0 / VEHICLE.b), (3.0, 1.0 / VEHICLE.b)])
def test_interior_optimum_is_the_ridge_solution(weights: tuple | None) -> None:
    p = AllocationQP.for_vehicle(VEHICLE, weights)
    for t in ([60.0, 12.0], [-30.0, 0.0], [0.0, -7.5], [1e3, 1e2]):
        x_r, x_l = p.interior_optimum(*t)
        np.testing.assert_allclose([x_r, x_r, x_l, x_l], p.ridge_solution(t), rtol=1e-9,
                                   atol=1e-9)


class _Counting:
    """A back end that records its calls and answers with the exact allocator."""

    name = "counting"

    def __init__(self, problem: AllocationQP) -> None:
        self.calls = 0
        self.exact = get("qp-exact", weights=problem.weights,
                         regularization=problem.regularization)

    def solve(self, t_x: float, t_psi: float, lower: list, upper: list) -> tuple:
        self.calls += 1
        res = self.exact.allocate([t_x, t_psi], [0.0] * 4, lower, upper)
        return res.forces.tolist(), SOLVED


@settings(max_examples=200, deadline=None)
@given(req=requests())
def test_interior_shortcut_skips_the_back_end_only_inside_the_box(req: Request) -> None:
    """The shortcut answers exactly when the unconstrained optimum is feasible, and
    then equals the exact QP; otherwise the back end is called."""
    alloc = get("qp", backend=_Counting)
    res = alloc.allocate(*req)
    p = alloc.problem
    t_x, t_psi, _, _ = unpack_request(*req, p.a)  # the allocator's own t, to the last bit
    x_r, x_l = p.interior_optimum(t_x, t_psi)
    free = np.array([x_r, x_r, x_l, x_l])
    # Feasible to the certificate's tolerance, 1e-12 (1 + |x|) (cells.cell_violation);
    # an answer at such a tie is clipped onto the bound.
    tol = 1e-12 * (1.0 + np.abs(free))
    inside = bool(np.all(free >= np.array(req[2]) - tol) and np.all(free <= np.array(req[3]) + tol))
    assert alloc.interior == int(inside)
    assert alloc.backend.calls == int(not inside)  # type: ignore[attr-defined]
    ref = get("qp-exact").allocate(*req)
    np.testing.assert_allclose(res.forces, ref.forces, rtol=0, atol=1e-9)
    assert res.status == SOLVED and not res.fallback
    if inside:
        np.testing.assert_allclose(res.forces, free, rtol=1e-12, atol=1e-11)


def test_interior_shortcut_can_be_turned_off_and_is_validated() -> None:
    req: Request = ([10.0, 1.0], [0.0] * 4, [-20.0] * 4, [20.0] * 4)  # well inside
    on = get("qp", backend=_Counting)
    off = get("qp", backend=_Counting, interior_shortcut=False, hot_start=False)
    on.allocate(*req)
    off.allocate(*req)
    assert (on.interior, on.backend.calls) == (1, 0)  # type: ignore[attr-defined]
    assert (off.interior, off.backend.calls) == (0, 1)  # type: ignore[attr-defined]
    on.reset()
    assert on.interior == 0
    with pytest.raises(ParameterError, match="interior_shortcut = 'yes': expected a bool"):
        get("qp", interior_shortcut="yes")


# -- the hot start of SaturatedQP (the previous call's active set, certified) ---------------


#: A request whose moment is beyond the box: saturated, the back end's to answer.
SATURATED: Request = ([0.0, 30.0], [0.0] * 4, [-5.0] * 4, [5.0] * 4)


def _arrays(req: Request) -> tuple:
    """The request as the stacks pass it: a tuple wrench and float64 arrays."""
    return (tuple(req[0]), *(np.array(v, dtype=float) for v in req[1:]))


@settings(max_examples=300, deadline=None)
@given(first=requests(), second=requests(), as_arrays=st.booleans())
def test_hot_start_never_changes_the_answer(first: Request, second: Request,
                                            as_arrays: bool) -> None:
    """Whatever the previous request left as the guess, the answer is the exact
    optimum (qp-exact to 1e-9 N), and every call is answered exactly once: by the hot
    start, the interior shortcut or the back end."""
    alloc = get("qp", backend=_Counting)
    for req in (first, second):
        res = alloc.allocate(*(_arrays(req) if as_arrays else req))
        ref = get("qp-exact").allocate(*req)
        np.testing.assert_allclose(res.forces, ref.forces, rtol=0, atol=1e-9)
        assert res.saturated == ref.saturated and not res.fallback
    assert alloc.calls == 2
    assert alloc.hot_starts + alloc.interior + alloc.backend.calls == 2  # type: ignore[attr-defined]


@pytest.mark.parametrize("bound", [0.0, -3.0, 40.0])
def test_the_hot_start_guess_pins_a_wheel_within_its_tolerance(bound: float) -> None:
    """The guess for the next call pins a wheel at a bound when its answer is within
    1e-6 (1 + |bound|) N of it (at the tolerance itself too), and leaves it free 1.2
    tolerances away; upper bounds likewise."""
    from qprover.allocation.qp import _cell_of

    tol = 1e-6 * (1.0 + abs(bound))
    free = [-1e3, -1e3, -1e3, -1e3]  # a far box for the other wheels
    far = [1e3, 1e3, 1e3, 1e3]
    cell = np.zeros(4, dtype=np.int64)
    for x0, expected in ((bound + tol, -1), (bound + 1.2 * tol, 0), (bound, -1)):
        _cell_of([x0, 0.0, 0.0, 0.0], [bound, *free[1:]], far, cell)
        assert cell.tolist() == [expected, 0, 0, 0], (x0, expected)
    for x0, expected in ((bound - tol, 1), (bound - 1.2 * tol, 0)):
        _cell_of([0.0, 0.0, 0.0, x0], free, [*far[:3], bound], cell)
        assert cell.tolist() == [0, 0, 0, expected], (x0, expected)


def test_cell_answers_from_a_fused_loop_are_counted() -> None:
    """Of the calls a fused loop answered, those of the hot start count as hot starts,
    the others as interior answers; every one as a call."""
    from qprover.allocation.cells import FREE_CELL_ANSWERED, HOT_CELL_ANSWERED

    alloc = get("qp")
    alloc.count_cell_answers({HOT_CELL_ANSWERED: 3, FREE_CELL_ANSWERED: 5}, 0)
    assert (alloc.calls, alloc.hot_starts, alloc.interior) == (8, 3, 5)


def test_a_solved_call_reports_its_own_time() -> None:
    """The time of a call the back end answers is the call's wall time (above 0, well
    below a second), not a clock reading."""
    sat = SATURATED
    alloc = get("qp", interior_shortcut=False, hot_start=False)
    res = alloc.allocate(*sat)
    assert res.status == SOLVED and not res.fallback
    assert 0.0 < res.solve_time_s < 1.0


def test_hot_start_reuses_the_active_set_until_it_changes() -> None:
    """A saturated request reaches the back end once; the same active set then answers
    without it, on arrays and on lists; a request on another active set, a reset and
    hot_start=False each send it back to the back end."""
    sat = SATURATED
    alloc = get("qp", backend=_Counting, interior_shortcut=False)
    backend = alloc.backend
    for k, req in enumerate((sat, sat, ([1.0, 29.0], *sat[1:]))):
        res = alloc.allocate(*_arrays(req))
        np.testing.assert_allclose(res.forces, get("qp-exact").allocate(*req).forces,
                                   rtol=0, atol=1e-9)
        assert (alloc.hot_starts, backend.calls) == (k, 1)  # type: ignore[attr-defined]
    alloc.allocate(*sat)  # lists take the same path after the request check
    assert (alloc.hot_starts, backend.calls) == (3, 1)  # type: ignore[attr-defined]
    alloc.allocate([0.0, -30.0], *sat[1:])  # the other side saturates: a new active set
    assert (alloc.hot_starts, backend.calls) == (3, 2)  # type: ignore[attr-defined]
    alloc.reset()
    assert alloc.hot_starts == 0
    alloc.allocate(*sat)  # the guess was forgotten
    assert (alloc.hot_starts, backend.calls) == (0, 3)  # type: ignore[attr-defined]
    cold = get("qp", backend=_Counting, interior_shortcut=False, hot_start=False)
    for _ in range(3):
        cold.allocate(*sat)
    assert (cold.hot_starts, cold.backend.calls) == (0, 3)  # type: ignore[attr-defined]
    with pytest.raises(ParameterError, match="hot_start = 1: expected a bool"):
        get("qp", hot_start=1)


def test_a_fallback_forgets_the_hot_start_guess() -> None:
    sat = SATURATED
    alloc = get("qp", backend=_Counting, interior_shortcut=False)
    alloc.allocate(*sat)
    alloc.backend = _Failing()  # type: ignore[assignment]
    alloc.allocate([0.0, -30.0], *sat[1:])  # a new active set, and the back end fails
    assert alloc.fallbacks == 1
    res = alloc.allocate(*sat)  # no guess left: the back end is asked (and fails) again
    assert res.fallback and alloc.fallbacks == 2 and alloc.hot_starts == 0


class _Failing:
    name = "failing"

    def solve(self, t_x: float, t_psi: float, lower: list, upper: list) -> tuple:
        return None, "failing: no"


@pytest.mark.parametrize("name", ["qp", "qp-exact"])
@pytest.mark.parametrize(
    ("lateral", "lower", "upper", "match"),
    [
        (np.zeros(5), -np.ones(4), np.ones(4), "expected 2, 4, 4 and 4 real numbers"),
        (np.zeros(4), -np.ones(3), np.ones(4), "expected 2, 4, 4 and 4 real numbers"),
        (np.array([0.0, np.nan, 0.0, 0.0]), -np.ones(4), np.ones(4), "expected finite values"),
        (np.zeros(4), -np.ones(4), np.array([1.0, 1.0, -2.0, 1.0]), "lower <= upper"),
        (np.zeros(4), np.array([-1.0, -np.inf, -1.0, -1.0]), np.ones(4), "lower <= upper"),
        (np.zeros((2, 2)), -np.ones(4), np.ones(4), "expected 2, 4, 4 and 4 real numbers"),
    ],
)
def test_array_requests_are_checked_like_lists(
    name: str, lateral: np.ndarray, lower: np.ndarray, upper: np.ndarray, match: str
) -> None:
    """The compiled front checks arrays; a bad one raises the same named error."""
    alloc = get(name)
    with pytest.raises(ParameterError, match=match):
        alloc.allocate((10.0, 1.0), lateral, lower, upper)
    with pytest.raises(ParameterError, match="expected 2, 4, 4 and 4 real numbers"):
        alloc.allocate((10.0,), np.zeros(4), -np.ones(4), np.ones(4))


@pytest.mark.parametrize("name", ["qp", "qp-exact"])
def test_every_input_form_gives_the_same_answer(name: str) -> None:
    """Float lists, tuples, integer lists, float64 and integer arrays reach the same cell
    solve (the compiled front takes float64 vectors and tuples of floats; the rest goes
    through the request check first); a (4, 1) array is rejected with the named error."""
    alloc = get(name, interior_shortcut=False) if name == "qp" else get(name)
    base = alloc.allocate([60.0, 20.0], [1.0, -2.0, 3.0, 0.0], [-10.0] * 4, [10.0] * 4)
    forms = [
        ((60.0, 20.0), (1.0, -2.0, 3.0, 0.0), (-10.0,) * 4, (10.0,) * 4),
        ([60, 20], [1, -2, 3, 0], [-10] * 4, [10] * 4),
        (np.array([60.0, 20.0]), np.array([1.0, -2.0, 3.0, 0.0]), np.full(4, -10.0),
         np.full(4, 10.0)),
        (np.array([60, 20]), np.array([1, -2, 3, 0]), np.full(4, -10), np.full(4, 10)),
    ]
    for form in forms:
        res = alloc.allocate(*form)
        np.testing.assert_allclose(res.forces, base.forces, rtol=0, atol=1e-12)
        assert res.saturated == base.saturated and res.status == SOLVED
    with pytest.raises(ParameterError, match="lower"):
        alloc.allocate([60.0, 20.0], np.zeros(4), np.full((4, 1), -10.0), np.full(4, 10.0))


# -- found in review: overflow, counters, non-numbers -------------------------------------


@pytest.mark.parametrize("name", ["qp", "qp-exact"])
def test_a_request_that_overflows_never_returns_a_stale_or_nan_answer(name: str) -> None:
    """Numbers near the float range (valid to the request check, whose integer sums are
    exact) make every cell solve overflow: the allocator falls back to the clipped
    pseudo-inverse, flagged, instead of returning the previous answer or NaN."""
    alloc = get(name)
    first = alloc.allocate((5.0, 1.0), [0.0] * 4, [-1.0] * 4, [1.0] * 4)
    big = 10**308
    fixed = [big, big, -big, -big]
    for req in (((0.0, 0.0), [0.0] * 4, fixed, list(fixed)),
                ((1.5e308, -1.4e308), np.zeros(4), np.full(4, -1e300), np.full(4, 1e300))):
        res = alloc.allocate(*req)
        assert np.all(np.isfinite(res.forces)), res
        assert not np.array_equal(res.forces, first.forces)
        assert np.all(res.forces >= np.array(req[2], dtype=float))
        assert np.all(res.forces <= np.array(req[3], dtype=float))
        assert res.fallback or res.status == SOLVED


def test_qp_counts_only_valid_requests() -> None:
    alloc = get("qp")
    lat, lo, hi = np.zeros(4), np.full(4, -100.0), np.full(4, 100.0)
    alloc.allocate((50.0, 10.0), lat, lo, hi)
    for bad in (((1.0,), lat, lo, hi), ((1.0, 2.0), lat, hi + 300.0, hi),
                ((np.nan, 1.0), lat, lo, hi)):
        with pytest.raises(ParameterError):
            alloc.allocate(*bad)
    assert alloc.calls == 1


@pytest.mark.parametrize("name", ["qp", "qp-exact"])
@pytest.mark.parametrize(
    "req",
    [
        ("12", np.zeros(4), -np.ones(4), np.ones(4)),
        ((1.0, 2.0), ["0", "0", "0", "0"], [-100] * 4, ["100"] * 4),
        ((1.0, 2.0), [0.0] * 4, [-1.0] * 4, [1.0, 1.0, 1.0, 1j]),
    ],
    ids=["string-wrench", "string-lists", "complex-bound"],
)
def test_non_numbers_are_rejected_with_the_named_error(name: str, req: tuple) -> None:
    """The compiled front converts lists with x + 0.0 and float(): strings and complex
    numbers do not pass, and the request check raises its named error."""
    with pytest.raises(ParameterError, match="expected"):
        get(name).allocate(*req)


@pytest.mark.parametrize("name", ["qp", "qp-exact"])
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(stream=st.lists(requests(), min_size=2, max_size=6))
def test_allocate_into_is_allocate_bit_for_bit(name: str, stream: list[Request]) -> None:
    """The stacks' entry (floats and float64 vectors in, the forces written into an
    array) answers a stream of requests exactly as ``allocate`` does, hot start and
    counters included, on two allocators fed the same stream."""
    a, b = get(name, VEHICLE), get(name, VEHICLE)
    out = np.zeros(4)
    for wrench, lateral, lower, upper in stream:
        lat, lo, hi = (np.array(v, dtype=float) for v in (lateral, lower, upper))
        ref = a.allocate(tuple(wrench), lat, lo, hi)
        sat, status, fallback, _ = b.allocate_into(float(wrench[0]), float(wrench[1]),
                                                   lat, lo, hi, out)
        assert np.array_equal(out, ref.forces)
        assert (sat, status, fallback) == (ref.saturated, ref.status, ref.fallback)
    counters = ("calls", "fallbacks", "interior", "hot_starts", "exhaustive_calls")
    assert all(getattr(a, c, None) == getattr(b, c, None) for c in counters)


@pytest.mark.parametrize("name", available())
def test_the_reported_solve_time_is_a_duration_within_the_call(name: str) -> None:
    import time

    alloc = get(name)
    t0 = time.perf_counter()
    res = alloc.allocate((30.0, 4.0), np.zeros(4), np.full(4, -20.0), np.full(4, 20.0))
    wall = time.perf_counter() - t0
    assert 0.0 <= res.solve_time_s <= wall


@pytest.mark.parametrize("form", ["compiled", "interpreted"])
def test_at_bound_is_the_one_rule_of_saturation(form):
    """A wheel is saturated within 1e-9 N of a bound (``docs/allocation.md``) or beyond
    it, and not 1.2e-9 N inside; the compiled kernel (what the cells and the compiled
    pseudo-inverse call) and its interpreted form (what ``is_saturated`` calls) agree."""
    from qprover.allocation.base import at_bound, is_saturated

    f = at_bound if form == "compiled" else getattr(at_bound, "py_func", at_bound)
    lo, hi = -10.0, 25.0
    for x, want in [(lo - 1.0, True), (lo, True), (lo + 0.8e-9, True),
                    (lo + 1.2e-9, False), (0.0, False), (hi - 1.2e-9, False),
                    (hi - 0.8e-9, True), (hi, True), (hi + 1.0, True)]:
        assert bool(f(x, lo, hi)) is want, x
        four = [0.0, 0.0, 0.0, 0.0]
        for i in range(4):
            four[i] = x
            assert is_saturated(four, [lo] * 4, [hi] * 4) is want
            four[i] = 0.0
