"""The allocation protocol, its result type and the allocator registry.

An allocator maps a desired body wrench F* = (F_X [N], M_psi [N m]) to four wheel
drawbar pulls DP* [N] (Eq. 19), given the estimated lateral forces and per-wheel bounds.
Adding an allocator is one new module with a class that satisfies :class:`Allocator`
and one line in :data:`REGISTRY` (see ``qprover/allocation/__init__.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["AllocationResult", "Allocator"]


@dataclass(frozen=True, slots=True)
class AllocationResult:
    """The outcome of one allocation.

    Attributes
    ----------
    forces : ndarray, shape (4,)
        Wheel drawbar pulls DP_i [N], wheels 1-4.
    saturated : bool
        True when at least one wheel sits on a bound (to 1e-9 N) or the clipped
        fallback was used.
    status : str
        The back end's status string ("solved", "unbounded-ignored", ...).
    fallback : bool
        True when the back end failed and the clipped pseudo-inverse was returned.
    solve_time_s : float
        Wall time of the call [s].
    """

    forces: NDArray[np.float64]
    saturated: bool
    status: str
    fallback: bool
    solve_time_s: float


@runtime_checkable
class Allocator(Protocol):
    """Maps F* = (F_X, M_psi) to wheel drawbar pulls DP* (4,)."""

    name: str

    def allocate(
        self,
        wrench: ArrayLike,
        lateral: ArrayLike,
        lower: ArrayLike,
        upper: ArrayLike,
    ) -> AllocationResult:
        """Allocate the wrench F* [N, N m] given lateral forces F_l (4,) [N] and bounds (4,) [N]."""
        ...


AllocatorFactory = Callable[..., Any]
