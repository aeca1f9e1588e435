"""Registries of swappable parts: allocators, reference families, stack families, QP
back ends.

Each is a :class:`Registry`, a dict from a name to a factory with the kind of part it
holds, so that every registry looks a name up and reports a wrong one the same way.
Adding a part is one module and one line in its package's registry (or, from outside,
``REGISTRY[name] = factory``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any, TypeVar

from .errors import OptionError, ParameterError

__all__ = ["Registry", "options_error"]

_UNEXPECTED = re.compile(r"unexpected keyword argument '([^']+)'")


def options_error(what: str, options: Mapping[str, Any], exc: TypeError) -> OptionError:
    """The :class:`~qprover.errors.OptionError` for a factory's ``TypeError`` on its
    options.

    It names the option the factory does not take when the ``TypeError`` says which
    and that option was given; otherwise every option given (the error may come from
    deeper down).
    """
    m = _UNEXPECTED.search(str(exc))
    names = [m.group(1)] if m is not None and m.group(1) in options else sorted(options)
    return OptionError(f"{what}: bad option(s) {names}: {exc}", names)

T = TypeVar("T")


class Registry(dict[str, T]):
    """Named factories of one kind of part.

    Parameters
    ----------
    kind : str
        What the entries are, for messages (``"allocator"``, ``"reference"``, ...).
    entries : mapping of str to factory
        The registered names and their factories, in the order :meth:`names` lists them.
    """

    def __init__(self, kind: str, entries: Mapping[str, T]) -> None:
        super().__init__(entries)
        self.kind = kind

    def names(self) -> list[str]:
        """The registered names, in order."""
        return list(self)

    def lookup(self, name: str) -> T:
        """The entry ``name``.

        Raises
        ------
        ParameterError
            For an unknown name; the message lists the registered ones.
        """
        try:
            return self[name]
        except KeyError:
            raise ParameterError(
                f"{self.kind} {name!r} is unknown: expected one of {self.names()}") from None

    def build(self, name: str, *args: Any, **options: Any) -> Any:
        """``lookup(name)(*args, **options)``.

        Raises
        ------
        ParameterError
            For an unknown name; for options the factory does not take (its
            ``TypeError``), the subclass :class:`~qprover.errors.OptionError`, with the
            options named.
        """
        factory: Any = self.lookup(name)
        try:
            return factory(*args, **options)
        except TypeError as exc:
            raise options_error(f"{self.kind} {name!r}", options, exc) from exc
