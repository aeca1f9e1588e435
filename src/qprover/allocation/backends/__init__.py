"""QP back ends of the saturated allocation QP, in the manner of qpsolvers' solver table.

:data:`BACKENDS` maps a name to a factory ``(problem, **options) -> QPBackend``;
``"qpsolvers:<name>"`` selects any solver that qpsolvers has installed. Adding a back
end is one module with a class satisfying :class:`~.base.QPBackend` and one line in
:data:`BACKENDS`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ...errors import ParameterError
from ...registry import Registry
from ..problem import AllocationQP
from .base import SOLVED, BackendSolution, QPBackend
from .cvxpy_backend import CvxpyBackend
from .osqp_backend import OSQPBackend
from .qpsolvers_backend import QpsolversBackend

__all__ = [
    "BACKENDS",
    "SOLVED",
    "BackendSolution",
    "QPBackend",
    "available_backends",
    "make_backend",
]

#: name -> factory(problem, **options) returning a QPBackend.
BACKENDS: Registry[Callable[..., QPBackend]] = Registry("backend", {
    "osqp": OSQPBackend,
    "cvxpy": CvxpyBackend,
})

_QPSOLVERS_PREFIX = "qpsolvers:"


def available_backends() -> list[str]:
    """Names accepted by :func:`make_backend`: :data:`BACKENDS` plus installed qpsolvers solvers."""
    try:
        import qpsolvers

        extra = [_QPSOLVERS_PREFIX + s for s in sorted(qpsolvers.available_solvers)]
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        extra = []
    return [*BACKENDS, *extra]


def make_backend(
    spec: str | Callable[..., QPBackend], problem: AllocationQP, **options: Any
) -> QPBackend:
    """Build a back end from a name (``"osqp"``, ``"cvxpy"``, ``"qpsolvers:daqp"``, ...)
    or from a factory ``(problem, **options) -> QPBackend``.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the known ones).
    SolverNotFoundError
        For a qpsolvers solver that is not installed.
    """
    if callable(spec):
        return spec(problem, **options)
    if not isinstance(spec, str):
        raise ParameterError(f"backend = {spec!r}: expected a name or a factory")
    if spec.startswith(_QPSOLVERS_PREFIX):
        return QpsolversBackend(problem, spec[len(_QPSOLVERS_PREFIX) :], **options)
    try:
        factory = BACKENDS[spec]
    except KeyError:
        raise ParameterError(
            f"backend = {spec!r} is unknown: expected one of {list(BACKENDS)} or "
            f"'qpsolvers:<solver>' (installed: {available_backends()})"
        ) from None
    return factory(problem, **options)
