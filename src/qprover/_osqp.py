"""OSQP's exceptions in words: its error code by name, for statuses and error messages,
and the settings it does not know, named with the closest one it does.

Used by the allocators' OSQP back end and by the predictive stacks' workspace.
"""

from __future__ import annotations

import ast
import functools
import re
from typing import Any

__all__ = ["describe", "refused_settings", "setting_names", "unrecognized"]

_UNRECOGNIZED = re.compile(r"Unrecognized settings (\[.*\])")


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


@functools.cache
def setting_names() -> frozenset[str]:
    """The names of OSQP's settings, as far as this osqp lets them be read (its
    settings struct, and the names ``setup`` takes beside it), but ``verbose``, which
    qprover's solvers set themselves; empty when they cannot be read, and then nothing
    is suggested."""
    import osqp

    try:
        fields = vars(osqp.OSQP().ext.OSQPSettings)
    except AttributeError:  # another osqp layout: no suggestions
        return frozenset()
    names = {k for k in fields if not k.startswith("_")} - {"verbose"}  # ours: silent
    return frozenset(names | {"solver_type", "cg_preconditioner"})


def unrecognized(exc: BaseException, given: dict[str, Any]) -> list[str] | None:
    """The settings of ``given`` that OSQP's ``ValueError("Unrecognized settings [...]")``
    names, or None when ``exc`` is not that error."""
    m = _UNRECOGNIZED.search(str(exc)) if isinstance(exc, ValueError) else None
    if m is None:
        return None
    try:
        names = ast.literal_eval(m.group(1))
    except (ValueError, SyntaxError):
        return None
    return [n for n in names if n in given] or None


def refused_settings(field: str, given: dict[str, Any], exc: BaseException) -> str:
    """The message for settings that OSQP's ``setup`` refused with ``exc``.

    ``field`` is the option that holds them (``"Owner.option"``). An unknown setting is
    named with the closest one OSQP has (:func:`~qprover.registry.did_you_mean`);
    another refusal (a value of the wrong type) names all of ``given``.
    """
    from .registry import did_you_mean

    bad = unrecognized(exc, given)
    if bad is None:
        why = "a value of the wrong type" if isinstance(exc, TypeError) else describe(exc)
        return (f"{field} = {given!r}: OSQP refuses them ({why}); expected settings of "
                "osqp.OSQP.setup with valid values")
    said = ", ".join(f"{n!r}{did_you_mean(n, setting_names())}" for n in bad)
    return f"{field} = {({n: given[n] for n in bad})!r}: OSQP has no setting {said}"
