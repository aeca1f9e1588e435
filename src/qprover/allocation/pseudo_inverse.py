"""The paper's unconstrained allocation: the pseudo-inverse of A_t (Eq. 19) and its
closed form (Eq. 20). Both ignore the per-wheel bounds: they are the baseline against
which the saturated QP is compared. :func:`clipped_pseudo_inverse` is the QP's
fallback when a back end fails."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..physics import eq20_split
from ..vehicle import VehicleParams
from .base import AllocationResult, make_result
from .cells import BAD_REQUEST, pinv_on_request, request_on
from .problem import unpack_request


def _overflow(*request: Any) -> ParameterError:
    return ParameterError(
        f"allocation request {request!r}: its numbers overflow in floating point: expected "
        "finite forces [N] and moments [N m] of a physical size")

__all__ = ["ClosedFormAllocator", "PseudoInverseAllocator", "clipped_pseudo_inverse"]

_perf_counter = time.perf_counter


def clipped_pseudo_inverse(
    b: float, t_x: float, t_psi: float, lo: Sequence[float], hi: Sequence[float]
) -> list[float]:
    """Eq. 20 applied to ``t = (t_X [N], t_psi [N m])``, each wheel clipped to its bounds [N].

    ``x_i = t_X / 4 +- t_psi / (4 b)`` (+ for the right wheels 1, 2), then
    ``min(max(x_i, lo_i), hi_i)``.
    """
    right, left = eq20_split(t_x, t_psi, b)
    return [
        min(max(right, lo[0]), hi[0]),
        min(max(right, lo[1]), hi[1]),
        min(max(left, lo[2]), hi[2]),
        min(max(left, lo[3]), hi[3]),
    ]


class PseudoInverseAllocator:
    """Eq. 19: ``DP* = A_t^+ (F* - A_l F_l)``, with the numeric pseudo-inverse computed once.

    The bounds are not enforced; ``saturated`` reports whether the answer violates or
    touches them, so a run can count how often the paper's allocation asks for more
    than the soil gives. ``allocate`` checks its input like every allocator
    (:func:`~qprover.allocation.problem.unpack_request`; ParameterError on bad shapes,
    NaN/inf, ``lower > upper``).

    Parameters
    ----------
    vehicle : VehicleParams, optional
        The geometry (a, b); default :meth:`VehicleParams.paper`.
    """

    name = "pinv"

    def __init__(self, vehicle: VehicleParams | None = None) -> None:
        self.vehicle = vehicle if vehicle is not None else VehicleParams.paper()
        self._A_l = np.array(self.vehicle.A_l)
        self.pinv: NDArray[np.float64] = self._build_pinv()
        self.pinv.setflags(write=False)
        self._pinv_rows = np.ascontiguousarray(self.pinv)  # (4, 2), for the kernel
        self._x = np.empty(4)  # the kernel's answer [N]
        self._a = self.vehicle.a

    def _build_pinv(self) -> NDArray[np.float64]:
        return np.linalg.pinv(np.array(self.vehicle.A_t))

    def kernel_workspace(self) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """``(rows, x, a)``: the (4, 2) pseudo-inverse, the answer's forces [N] and the
        half wheelbase ``a`` [m], the arguments of
        :func:`~qprover.allocation.cells.pinv_on_request` (for a fused kernel that calls
        it, ``qprover.control.period``)."""
        return self._pinv_rows, self._x, self._a

    def allocate(
        self, wrench: ArrayLike, lateral: ArrayLike, lower: ArrayLike, upper: ArrayLike
    ) -> AllocationResult:
        """Allocate F* = (F_X [N], M_psi [N m]); bounds (4,) [N] are only reported."""
        t0 = _perf_counter()
        f_x, m_psi, f_l, lo, hi = request_on(wrench, lateral, lower, upper, self._a)
        x = self._x
        code = pinv_on_request(f_x, m_psi, f_l, lo, hi, self._a, self._pinv_rows, x)
        if code == BAD_REQUEST:  # a request whose float sums overflow: the named error
            unpack_request(wrench, lateral, lower, upper, self._a)
            raise _overflow(wrench, lateral, lower, upper)
        return make_result(x.copy(), code == 2, "solved", False, _perf_counter() - t0)


class ClosedFormAllocator(PseudoInverseAllocator):
    """Eq. 20 literally: ``A_t^+ = 1/(4b) [[b, 1], [b, 1], [b, -1], [b, -1]]``."""

    name = "closed-form"

    def _build_pinv(self) -> NDArray[np.float64]:
        b = self.vehicle.b
        # Eq. 20's columns: the split of a unit force and of a unit moment.
        (rx, lx), (rm, lm) = eq20_split(1.0, 0.0, b), eq20_split(0.0, 1.0, b)
        return np.array([[rx, rm], [rx, rm], [lx, lm], [lx, lm]])
