"""The allocation protocol, its result type and the allocator registry.

An allocator maps a desired body wrench F* = (F_X [N], M_psi [N m]) to four wheel
drawbar pulls DP* [N] (Eq. 19), given the estimated lateral forces and per-wheel bounds.
Adding an allocator is one new module with a class that satisfies :class:`Allocator`
and one line in :data:`REGISTRY` (see ``qprover/allocation/__init__.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..compiled import jit

__all__ = ["SAT_TOL", "AllocationResult", "Allocator", "at_bound", "is_saturated",
           "make_result"]

#: Distance to a bound [N] at which a wheel counts as saturated.
SAT_TOL = 1e-9


@jit
def at_bound(x: float, lo: float, hi: float) -> bool:
    """True when a wheel force ``x`` [N] is within :data:`SAT_TOL` of, or beyond, a bound
    of its box ``[lo, hi]`` [N]: the one rule of saturation, which the compiled cells,
    the compiled pseudo-inverse and :func:`is_saturated` all call."""
    return x <= lo + SAT_TOL or x >= hi - SAT_TOL


# The interpreted form, for Python callers (a compiled call from Python costs a dispatch).
_at_bound = getattr(at_bound, "py_func", at_bound)


class AllocationResult(NamedTuple):
    """The outcome of one allocation (immutable).

    A named tuple rather than a frozen dataclass: it is built once per control step
    (1 kHz) and a frozen dataclass costs more to construct (``docs/allocation.md``,
    *The interface*).

    Attributes
    ----------
    forces : ndarray, shape (4,)
        Wheel drawbar pulls DP_i [N], wheels 1-4.
    saturated : bool
        True when at least one wheel sits on or beyond a bound (to :data:`SAT_TOL`).
        For the bound-blind ``pinv`` and ``closed-form`` it says that the request
        asks for more than the bounds allow.
    status : str
        ``"solved"`` on success; otherwise names the failure (the back end's own
        status, or the exception), and ``fallback`` is True.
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


_tuple_new = tuple.__new__


def make_result(
    forces: NDArray[np.float64], saturated: bool, status: str, fallback: bool, solve_time_s: float
) -> AllocationResult:
    """Build an :class:`AllocationResult` without the named tuple's Python-level
    ``__new__`` (faster, and it runs once per control step)."""
    return _tuple_new(AllocationResult, (forces, saturated, status, fallback, solve_time_s))  # type: ignore[no-any-return]


def is_saturated(x: Sequence[float], lo: Sequence[float], hi: Sequence[float]) -> bool:
    """True when a wheel force ``x_i`` [N] is within :data:`SAT_TOL` of, or beyond, a bound
    (:func:`at_bound` of some wheel)."""
    return (_at_bound(x[0], lo[0], hi[0]) or _at_bound(x[1], lo[1], hi[1])
            or _at_bound(x[2], lo[2], hi[2]) or _at_bound(x[3], lo[3], hi[3]))

