"""Registries of swappable parts: allocators, reference families, stack families, QP
back ends.

Each is a :class:`Registry`, a dict from a name to a factory with the kind of part it
holds, so that every registry looks a name up and reports a wrong one the same way.
Adding a part is one module and one line in its package's registry (or, from outside,
``REGISTRY[name] = factory``).
"""

from __future__ import annotations

import difflib
import functools
import inspect
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, TypeVar

from .errors import OptionError, ParameterError

__all__ = ["Registry", "build_checked", "did_you_mean", "option_names", "options_error",
           "passes_options_to_base", "unknown_options_error"]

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


_KEYWORD = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)


def option_names(factory: Callable[..., Any]) -> frozenset[str] | None:
    """The keywords ``factory`` takes: the contract of a registry's entries.

    In order:

    * a class that declares them (a classmethod ``declared_options()``, such as a path
      family, whose keywords are its parameter dataclass's fields) gives those;
    * otherwise they are read from the signature: for a class, the parameters of its
      ``__init__``, and where that ``__init__`` takes ``**options`` and its class is
      marked :func:`passes_options_to_base` (it hands them to ``super().__init__``), those of
      the next ``__init__`` up its method resolution order too (a stack family built on
      another, such as the adaptive stack on the model-based one).

    None when the names cannot be read: a ``**options`` not marked as passed on, or a
    callable without a signature.
    """
    return _option_names(factory)


def _init_chain(factory: Any) -> list[tuple[Any, Callable[..., Any]]]:
    """``(owner, __init__)`` of a class's constructors, most derived first;
    ``[(None, factory)]`` for any other callable."""
    if isinstance(factory, type):
        return [(k, vars(k)["__init__"]) for k in factory.__mro__ if "__init__" in vars(k)]
    return [(None, factory)]


@functools.cache
def _option_names(factory: Any) -> frozenset[str] | None:
    declared = getattr(factory, "declared_options", None)
    if isinstance(factory, type) and callable(declared):
        return frozenset(declared())
    names: set[str] = set()
    for owner, init in _init_chain(factory):
        if init is object.__init__:
            return None
        try:
            params = list(inspect.signature(init).parameters.values())
        except (TypeError, ValueError):  # a builtin without a signature
            return None
        names.update(p.name for p in params if p.kind in _KEYWORD and p.name != "self")
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
            return frozenset(names)
        if owner is None or not vars(owner).get("PASSES_OPTIONS_TO_BASE", False):
            return None
    return None


C = TypeVar("C", bound=type)


def passes_options_to_base(cls: C) -> C:
    """Class decorator: ``cls.__init__`` hands its ``**options`` to its base's, so that
    :func:`option_names` counts the base's options as its own (sets
    ``PASSES_OPTIONS_TO_BASE = True``)."""
    setattr(cls, "PASSES_OPTIONS_TO_BASE", True)  # noqa: B010  (a class attribute)
    return cls


#: How alike a name must be to be offered for a misspelt one (difflib's ratio, 0-1).
#: One wrong, missing or swapped letter in a name of five letters or more scores at
#: least 0.8 (``wieghts`` for ``weights``: 0.86), a dropped unit suffix about 0.73
#: (``rate`` for ``rate_hz``); difflib's default, 0.6, also offered unrelated names
#: (``warm_starting`` for ``not_a_setting``: 0.62).
HINT_CUTOFF = 0.7


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the name of ``known`` closest to a misspelt
    ``name``, or ``""`` when none is close: the one name that ``name`` begins, when it
    has three letters or more (``mem`` for ``memory``), else the closest at
    :data:`HINT_CUTOFF` (:func:`difflib.get_close_matches`)."""
    names = sorted(known)
    begun = [k for k in names if k.startswith(name)] if len(name) >= 3 else []
    close = begun if len(begun) == 1 else difflib.get_close_matches(
        name, names, n=1, cutoff=HINT_CUTOFF)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_options_error(what: str, unknown: Sequence[str],
                          accepted: Iterable[str]) -> OptionError:
    """The :class:`~qprover.errors.OptionError` for options that ``what`` does not take:
    each named, with the closest accepted name where one is close
    (:func:`did_you_mean`), and the accepted names listed."""
    known = sorted(accepted)
    said = [f"{name!r}{did_you_mean(name, known)}" for name in unknown]
    expected = f"expected some of {known}" if known else "it takes no options"
    return OptionError(f"{what} takes no option {', '.join(said)}: {expected}", unknown)


def build_checked(what: str, factory: Callable[..., Any], accepted: frozenset[str] | None,
                  *args: Any, **options: Any) -> Any:
    """``factory(*args, **options)`` once ``options`` are known to be among ``accepted``.

    Raises
    ------
    OptionError
        For options not in ``accepted`` (:func:`unknown_options_error`), before the
        call; when ``accepted`` is None (the factory does not say), from the factory's
        own ``TypeError`` (:func:`options_error`). A ``TypeError`` of a factory whose
        options are known is its own fault and comes out as it is.
    """
    if accepted is None:
        try:
            return factory(*args, **options)
        except TypeError as exc:
            raise options_error(what, options, exc) from exc
    unknown = [k for k in options if k not in accepted]
    if unknown:
        raise unknown_options_error(what, unknown, accepted)
    return factory(*args, **options)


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
                f"{self.kind} {name!r} is unknown{did_you_mean(str(name), self.names())}: "
                f"expected one of {self.names()}") from None

    def options_of(self, name: str, n_args: int = 0) -> frozenset[str] | None:
        """The keyword options of the entry ``name`` (:func:`option_names`), without
        the first ``n_args`` parameters, which :meth:`build` is given by position.

        Raises
        ------
        ParameterError
            For an unknown name.
        """
        factory: Any = self.lookup(name)
        names = option_names(factory)
        if names is None or not n_args:
            return names
        params = [p for p in inspect.signature(_init_chain(factory)[0][1]).parameters.values()
                  if p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD and p.name != "self"]
        return names - {p.name for p in params[:n_args]}

    def build(self, name: str, *args: Any, **options: Any) -> Any:
        """``lookup(name)(*args, **options)``.

        Raises
        ------
        ParameterError
            For an unknown name; for options the factory does not take, the subclass
            :class:`~qprover.errors.OptionError`, with the options named. They are read
            from the factory's signature (:func:`option_names`), before it is called;
            where the signature cannot tell, from the factory's ``TypeError``.
        """
        factory: Any = self.lookup(name)
        return build_checked(f"{self.kind} {name!r}", factory,
                             self.options_of(name, len(args)), *args, **options)
