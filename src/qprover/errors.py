"""The exception tree of qprover.

Every error raised on purpose by the library derives from :class:`QproverError`, so a
caller can catch the whole family at once, in the manner of qpsolvers' ``QPError``.
Errors about bad input also derive from :class:`ValueError`, so that code written
against the standard exception keeps working.

A QP back end's failure is not an exception of this tree: a back end returns a status
that names the failure (or raises whatever it raises), and one layer,
:class:`~qprover.allocation.qp.SaturatedQP`, turns either into a fallback that is
flagged and counted; the model-based stack does the same for any allocator. So a solver
failure inside a control loop degrades and never stops the run.
"""

from __future__ import annotations

from collections.abc import Sequence


class QproverError(Exception):
    """Base class of every error raised on purpose by qprover."""


class ParameterError(QproverError, ValueError):
    """A parameter or an input value is invalid.

    The message names the field, the value received and what was expected.
    """


class OptionError(ParameterError):
    """A factory was given options it does not take (a registry's ``build``).

    Attributes
    ----------
    names : tuple of str
        The options refused: the one the factory's ``TypeError`` names, or every
        option given when it names none that was given.
    """

    def __init__(self, message: str, names: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.names = tuple(names)

    def __reduce__(self) -> tuple[type, tuple[str, tuple[str, ...]]]:
        return (type(self), (str(self), self.names))  # the names survive a pickle


class SolverNotFoundError(QproverError, ImportError):
    """A requested QP back end is not installed; the message says how to install it."""
