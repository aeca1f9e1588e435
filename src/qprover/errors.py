"""The exception tree of qprover.

Every error raised on purpose by the library derives from :class:`QproverError`, so a
caller can catch the whole family at once, in the manner of qpsolvers' ``QPError``.
Errors about bad input also derive from :class:`ValueError`, so that code written
against the standard exception keeps working.
"""

from __future__ import annotations


class QproverError(Exception):
    """Base class of every error raised on purpose by qprover."""


class ParameterError(QproverError, ValueError):
    """A parameter or an input value is invalid.

    The message names the field, the value received and what was expected.
    """


class AllocationError(QproverError):
    """A force allocation could not be computed."""


class SolverError(AllocationError):
    """A QP back end failed, or returned a status other than solved."""


class SolverNotFoundError(QproverError, ImportError):
    """A requested QP back end is not installed; the message says how to install it."""
