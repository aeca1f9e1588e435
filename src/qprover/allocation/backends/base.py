"""The QP back-end protocol: what :class:`~qprover.allocation.qp.SaturatedQP` calls.

A back end is built once for one :class:`~qprover.allocation.problem.AllocationQP`
(it may set up a persistent workspace then) and solves one request per call. It
returns the solution and a status string: ``"solved"`` on success, anything else
names the failure, and the QP falls back to the clipped pseudo-inverse. A back end
may also raise: the QP catches the exception and falls back as well.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, TypeAlias, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["SOLVED", "BackendSolution", "QPBackend"]

#: The ``x`` a back end returns: 4 floats [N], as a sequence or an ndarray.
BackendSolution: TypeAlias = Sequence[float] | NDArray[np.float64]

#: The status string of a successful solve.
SOLVED = "solved"


@runtime_checkable
class QPBackend(Protocol):
    """Solves ``min ||W (A_t x - t)||^2 + eps ||x||^2, lower <= x <= upper`` for one geometry."""

    name: str

    def solve(
        self, t_x: float, t_psi: float, lower: Sequence[float], upper: Sequence[float]
    ) -> tuple[BackendSolution, str]:
        """Return ``(x, status)`` for the target ``t = (t_X [N], t_psi [N m])`` and bounds [N]."""
        ...
