"""The paper's unconstrained allocation: the pseudo-inverse of A_t (Eq. 19) and its
closed form (Eq. 20). Both ignore the per-wheel bounds: they are the baseline against
which the saturated QP is compared."""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..vehicle import VehicleParams
from .base import AllocationResult

__all__ = ["ClosedFormAllocator", "PseudoInverseAllocator"]

_SAT_TOL = 1e-9  # [N] distance to a bound at which a wheel counts as saturated


class PseudoInverseAllocator:
    """Eq. 19: ``DP* = A_t^+ (F* - A_l F_l)``, with the numeric pseudo-inverse computed once.

    The bounds are not enforced; ``saturated`` reports whether the answer violates or
    touches them, so a run can count how often the paper's allocation asks for more
    than the soil gives.
    """

    name = "pinv"

    def __init__(self, vehicle: VehicleParams | None = None) -> None:
        self.vehicle = vehicle if vehicle is not None else VehicleParams.paper()
        self._A_l = np.array(self.vehicle.A_l)
        self.pinv: NDArray[np.float64] = self._build_pinv()
        self.pinv.setflags(write=False)

    def _build_pinv(self) -> NDArray[np.float64]:
        return np.linalg.pinv(np.array(self.vehicle.A_t))

    def allocate(
        self, wrench: ArrayLike, lateral: ArrayLike, lower: ArrayLike, upper: ArrayLike
    ) -> AllocationResult:
        """Allocate F* = (F_X [N], M_psi [N m]); bounds (4,) [N] are only reported."""
        t0 = time.perf_counter()
        w = np.asarray(wrench, dtype=float)
        fl = np.asarray(lateral, dtype=float)
        target = w - self._A_l @ fl  # F* - A_l F_l
        x = self.pinv @ target  # Eq. 19
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        sat = bool(np.any(x <= lo + _SAT_TOL) or np.any(x >= hi - _SAT_TOL))
        return AllocationResult(
            forces=x,
            saturated=sat,
            status="solved",
            fallback=False,
            solve_time_s=time.perf_counter() - t0,
        )


class ClosedFormAllocator(PseudoInverseAllocator):
    """Eq. 20 literally: ``A_t^+ = 1/(4b) [[b, 1], [b, 1], [b, -1], [b, -1]]``."""

    name = "closed-form"

    def _build_pinv(self) -> NDArray[np.float64]:
        b = self.vehicle.b
        return np.array([[b, 1.0], [b, 1.0], [b, -1.0], [b, -1.0]]) / (4.0 * b)  # Eq. 20
