"""The command line shared by the per-case studies (a scenario x stack grid of runs).

:func:`case_parser` gives the options every such study takes (``--scenario`` and
``--stack``, repeatable, with their defaults named; ``--set``; ``--out``),
:func:`refuse_owned_override` keeps ``--set`` off the key the study varies itself, and
:func:`report` prints the study's table and writes its JSON atomically.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from planar_sim.runner import write_text_atomic
from qprover.errors import ParameterError

__all__ = ["case_parser", "refuse_owned_override", "refused", "report", "with_owned_speed"]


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
    ap = argparse.ArgumentParser(description=doc,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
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
