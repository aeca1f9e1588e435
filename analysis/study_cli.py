"""The command line shared by the per-case studies (a scenario x stack grid of runs).

- :func:`study_parser` is the parser of every study that parses its own arguments (named
  ``qprover analyze NAME`` under :func:`command_name`, described by its docstring's
  :func:`summary` or the whole docstring);
- :func:`case_parser` gives the options every such study takes (``--scenario`` and
  ``--stack``, repeatable, with their defaults named; ``--set``; ``--out``);
- :func:`refuse_owned_override` keeps ``--set`` off the key the study varies itself, and
  :func:`with_owned_speed` adds that key's value;
- :func:`run_grid` runs a study's scenario x stack x setting grid, and :func:`report`
  prints its table and writes its JSON atomically;
- :func:`one_setting_study` is the whole command line of a study that varies one
  setting;
- :func:`log_columns` reads a run's log columns, with an error naming the one missing.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planar_sim.runner import write_text_atomic
from qprover.errors import ParameterError, QproverError

__all__ = ["case_parser", "command_name", "log_columns", "one_setting_study",
           "refuse_owned_override", "refused", "report", "run_grid", "study_parser", "summary",
           "with_owned_speed"]

#: The program name of the study parsers made now (None: argparse's default).
_PROG: ContextVar[str | None] = ContextVar("analysis_study_prog", default=None)


@contextmanager
def command_name(prog: str) -> Iterator[None]:
    """Name the program ``prog`` in the usage and error lines of the study parsers made
    meanwhile (by :func:`study_parser`, hence :func:`case_parser`).

    The ``qprover analyze`` dispatcher runs a study's entry point inside
    ``command_name("qprover analyze NAME")``; outside it argparse's default stands (the
    basename of ``sys.argv[0]``, e.g. under ``python -m analysis.NAME``).

    Parameters
    ----------
    prog : str
        The program name, e.g. ``"qprover analyze estimation"``.
    """
    token = _PROG.set(prog)
    try:
        yield
    finally:
        _PROG.reset(token)


def summary(doc: str | None) -> str:
    """The first paragraph of a docstring on one line: a study's short description.

    Parameters
    ----------
    doc : str or None
        A module docstring.

    Returns
    -------
    str
        Its lines up to the first blank one, joined by single spaces (a summary that wraps
        over several lines stays whole); ``""`` for None.
    """
    first = re.split(r"\n[ \t]*\n", (doc or "").strip(), maxsplit=1)[0]
    return " ".join(first.split())


def study_parser(doc: str | None, *, whole: bool = False,
                 **kwargs: Any) -> argparse.ArgumentParser:
    """The argument parser of a study that parses its own arguments.

    Parameters
    ----------
    doc : str or None
        The study's module docstring.
    whole : bool
        False: the description is :func:`summary` of ``doc``; True: the whole of ``doc``,
        laid out as written (``argparse.RawDescriptionHelpFormatter``).
    **kwargs
        Further keywords of ``argparse.ArgumentParser`` (``formatter_class``, ``prog``,
        ...). Without ``prog``, the name :func:`command_name` gives, if any.

    Returns
    -------
    argparse.ArgumentParser
        The parser, without arguments; the study adds its own.
    """
    kwargs.setdefault("prog", _PROG.get())
    if whole:
        kwargs.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
    return argparse.ArgumentParser(description=doc if whole else summary(doc), **kwargs)


def case_parser(doc: str | None, scenarios: Sequence[str], stacks: Sequence[str],
                out: str, stack_kind: str = "a stack") -> argparse.ArgumentParser:
    """A parser with ``--scenario``, ``--stack``, ``--set`` (into ``overrides``) and
    ``--out`` (default ``out``); the study adds its own options to it.

    Parameters
    ----------
    doc : str or None
        The study's module docstring (the ``--help`` text).
    scenarios, stacks : sequence of str
        The defaults the help names (the study applies them when none is given).
    out : str
        The default output folder.
    stack_kind : str
        How the help calls a stack (``"a predictive stack"``, say).
    """
    ap = study_parser(doc, whole=True)
    ap.add_argument("--scenario", action="append", help="a scenario (repeatable; "
                    f"default: {', '.join(scenarios)})")
    ap.add_argument("--stack", action="append",
                    help=f"{stack_kind} (repeatable; default: {', '.join(stacks)})")
    ap.add_argument("--set", action="append", default=[], dest="overrides",
                    help="a scenario override applied to every run (repeatable)")
    ap.add_argument("--out", type=Path, default=Path(out))
    return ap


def refuse_owned_override(overrides: Sequence[str], key: str, name: str, owner: str) -> None:
    """Refuse an override of ``key``, which the study sets itself.

    Raises
    ------
    ParameterError
        ``overrides: NAME is the study's OWNER; leave it out`` when an override starts
        with ``key``.
    """
    if any(o.strip().startswith(key) for o in overrides):
        raise ParameterError(f"overrides: {name} is the study's {owner}; leave it out")


def with_owned_speed(overrides: Sequence[str], key: str, name: str, flag: str,
                     value: float | None) -> list[str]:
    """``overrides`` and then ``key = value`` (a speed [m/s] the study varies), after
    :func:`refuse_owned_override`; ``overrides`` alone when ``value`` is None (the stack's
    default).

    Raises
    ------
    ParameterError
        When an override sets ``key``, or ``value`` is not a finite number
        (``FLAG = VALUE: expected a finite speed [m/s]``, the flag without its dashes).
    """
    refuse_owned_override(overrides, key, name, flag)
    if value is None:
        return list(overrides)
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ParameterError(f"{flag.lstrip('-')} = {value!r}: expected a finite speed [m/s]")
    return [*overrides, f"{key}={float(value)!r}"]


def refused(exc: Exception) -> int:
    """Print a refused study's error on stderr; the exit code 2."""
    print(f"error: {exc}", file=sys.stderr)
    return 2


def report(table: str, path: Path, payload: Any) -> int:
    """Print ``table``, write ``payload`` as JSON to ``path`` (atomically), say where;
    the exit code 0."""
    print(table)
    written = write_text_atomic(path, json.dumps(payload, indent=2) + "\n")
    print(f"wrote {written}")
    return 0


def run_grid(row: Callable[[str, str, Any], Any], args: argparse.Namespace,
             scenarios: Sequence[str], stacks: Sequence[str],
             values: Callable[[str], Sequence[Any]], table: Callable[[list[Any]], str],
             path: Path,
             extra: dict[str, Any] | Callable[[list[Any]], dict[str, Any]] | None = None,
             ) -> int:
    """Run a per-case study's grid and report it: the exit code.

    ``row(scenario, stack, value)`` for every scenario of ``args.scenario`` (default
    ``scenarios``), every stack of ``args.stack`` (default ``stacks``) and every value of
    ``values(stack)`` (the setting the study varies, which may depend on the stack); then
    :func:`report` of ``table(rows)`` and ``{**extra, "rows": [asdict(row), ...]}`` to
    ``path`` (0), or :func:`refused` when a scenario, stack, value or override is refused
    (2, nothing written). ``extra`` may be a function of the rows (what the study derives
    from them).
    """
    try:
        rows = [row(sc, st, v) for sc in args.scenario or scenarios
                for st in args.stack or stacks for v in values(st)]
    except QproverError as exc:  # a bad scenario, stack, value or override
        return refused(exc)
    head = extra(rows) if callable(extra) else (extra or {})
    return report(table(rows), path, {**head, "rows": [asdict(r) for r in rows]})


def one_setting_study(argv: list[str] | None, doc: str | None, *, scenarios: Sequence[str],
                      stacks: Sequence[str], stack_kind: str, out: str, flag: str,
                      help: str, values: Sequence[Any],
                      parse: Callable[[str], Any],
                      row: Callable[[str, str, Any, Sequence[str]], Any],
                      table: Callable[[list[Any]], str], filename: str) -> int:
    """The command line of a per-case study that varies one setting: :func:`case_parser`
    plus ``flag`` (repeatable, each value through ``parse``; default ``values``), then
    :func:`run_grid` of ``row(scenario, stack, value, overrides)`` into ``OUT/filename``.
    The exit code: 0, or 2 for a refused input."""
    ap = case_parser(doc, scenarios, stacks, out, stack_kind=stack_kind)
    ap.add_argument(flag, action="append", dest="values", type=parse, help=help,
                    metavar=flag.lstrip("-").upper())
    args = ap.parse_args(argv)
    return run_grid(lambda sc, st, v: row(sc, st, v, args.overrides), args, scenarios,
                    stacks, lambda st: args.values or values, table, args.out / filename)


def log_columns(log: Mapping[str, Any], names: Sequence[str], expected: str
                ) -> list[NDArray[np.float64]]:
    """The columns ``names`` of a run's log as float arrays.

    Raises
    ------
    ParameterError
        ``log: no column 'NAME': expected EXPECTED`` for the first one missing.
    """
    try:
        return [np.asarray(log[n], dtype=float) for n in names]
    except KeyError as exc:
        raise ParameterError(f"log: no column {exc.args[0]!r}: expected {expected}") from None
