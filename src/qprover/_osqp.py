"""OSQP's exceptions in words: its error code by name, for statuses and error messages.

Used by the allocators' OSQP back end and by the predictive stacks' workspace.
"""

from __future__ import annotations

__all__ = ["describe"]


def describe(exc: BaseException) -> str:
    """``exc`` in words; an ``OSQPException`` by its code's name (``OSQPException(4)`` is
    ``"OSQPException OSQP_NONCVX_ERROR"``), anything else as ``"Type: message"``."""
    import osqp  # a core dependency; imported here so that the module costs nothing

    if isinstance(exc, osqp.OSQPException) and exc.args and isinstance(exc.args[0], int):
        try:
            return f"OSQPException {osqp.SolverError(exc.args[0]).name}"
        except ValueError:  # a code this osqp does not name
            pass
    return f"{type(exc).__name__}: {exc}"
