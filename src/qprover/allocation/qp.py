"""``qp``: the saturated allocation QP on a pluggable back end (OSQP by default).

    min_x  ||W (A_t x - (F* - A_l F_l))||^2 + eps ||x||^2    s.t.  lower <= x <= upper

(:mod:`qprover.allocation.problem`). When the request is attainable within the bounds,
the answer is (to eps) the pseudo-inverse of Eq. 19; when it is not, the QP gives up
the part of F* that costs least under ``W = diag(w_X, w_psi)``.

Interior shortcut (``interior_shortcut=True``, the default). The objective is strictly
convex, so when its unconstrained minimiser (closed form,
:meth:`~qprover.allocation.problem.AllocationQP.interior_optimum`) lies inside the box
it *is* the constrained optimum. The allocator checks that first (about 1 us) and calls
the back end only for requests that meet a bound. On the paper's bend half of the
control steps take the shortcut (``docs/allocation.md``); :attr:`SaturatedQP.interior`
counts them. Turn it off to send every request to the back end (back-end studies).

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
from numpy.typing import ArrayLike

from ..errors import ParameterError
from ..vehicle import VehicleParams
from .backends import SOLVED, QPBackend, make_backend
from .base import AllocationResult, is_saturated, make_result
from .problem import DEFAULT_REGULARIZATION, AllocationQP, unpack_request
from .pseudo_inverse import clipped_pseudo_inverse

__all__ = ["SaturatedQP"]

_perf_counter = time.perf_counter
_isfinite = math.isfinite


class SaturatedQP:
    """``qp``: the saturated QP, solved by a back end built once for this geometry.

    Parameters
    ----------
    vehicle : VehicleParams, optional
        The geometry (a, b); default :meth:`VehicleParams.paper`.
    weights : (float, float), optional
        ``(w_X, w_psi)`` [1/N, 1/(N m)], the force / moment priority; default
        ``(1, 1/b)`` (:func:`~qprover.allocation.problem.default_weights`).
    regularization : float, optional
        ``eps`` > 0; default :data:`~qprover.allocation.problem.DEFAULT_REGULARIZATION`.
    backend : str or callable, optional
        ``"osqp"`` (default: one persistent workspace), ``"cvxpy"`` (the readable
        reference), ``"qpsolvers:<solver>"``, or a factory ``(problem, **options) ->
        QPBackend`` (e.g. a test double).
    backend_options : dict, optional
        Keyword arguments of the back end (OSQP settings, solver options).
    interior_shortcut : bool, optional
        Return the unconstrained optimum without calling the back end when it lies
        inside the bounds (default True; see the module docstring).

    Attributes
    ----------
    weights, regularization
        As resolved.
    problem : AllocationQP
        The QP's data.
    backend : QPBackend
        The back end.
    calls, fallbacks, interior : int
        Calls made, calls that fell back to the clipped pseudo-inverse, and calls
        answered by the interior shortcut (the back end was not called).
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
    ) -> None:
        self.vehicle = vehicle if vehicle is not None else VehicleParams.paper()
        self.problem = AllocationQP.for_vehicle(self.vehicle, weights, regularization)
        self.weights: tuple[float, float] = self.problem.weights
        self.regularization: float = self.problem.regularization
        if backend_options is not None and not isinstance(backend_options, dict):
            raise ParameterError(f"backend_options = {backend_options!r}: expected a dict")
        self.backend: QPBackend = make_backend(backend, self.problem, **(backend_options or {}))
        if not isinstance(interior_shortcut, bool):
            raise ParameterError(
                f"SaturatedQP.interior_shortcut = {interior_shortcut!r}: expected a bool"
            )
        self.interior_shortcut = interior_shortcut
        self.calls = 0
        self.fallbacks = 0
        self.interior = 0
        self.last_failure = ""
        self._a = self.problem.a
        self._b = self.problem.b

    def reset(self) -> None:
        """Zero the call, fallback and shortcut counters."""
        self.calls = 0
        self.fallbacks = 0
        self.interior = 0
        self.last_failure = ""

    def allocate(
        self, wrench: ArrayLike, lateral: ArrayLike, lower: ArrayLike, upper: ArrayLike
    ) -> AllocationResult:
        """Allocate F* = (F_X [N], M_psi [N m]) given F_l (4,) [N] and the bounds (4,) [N]."""
        t0 = _perf_counter()
        t_x, t_psi, lo, hi = unpack_request(wrench, lateral, lower, upper, self._a)
        self.calls += 1
        if self.interior_shortcut:
            x_r, x_l = self.problem.interior_optimum(t_x, t_psi)
            if (lo[0] <= x_r <= hi[0] and lo[1] <= x_r <= hi[1]
                    and lo[2] <= x_l <= hi[2] and lo[3] <= x_l <= hi[3]):
                self.interior += 1
                xs = [x_r, x_r, x_l, x_l]
                return make_result(
                    np.array(xs), is_saturated(xs, lo, hi), SOLVED, False, _perf_counter() - t0
                )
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
            return make_result(
                np.array(x), is_saturated(x, lo, hi), status, False, _perf_counter() - t0
            )
        x = clipped_pseudo_inverse(self._b, t_x, t_psi, lo, hi)
        self.fallbacks += 1
        self.last_failure = status
        return make_result(np.array(x), is_saturated(x, lo, hi), status, True, _perf_counter() - t0)
