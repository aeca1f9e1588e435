"""A study SPEC: its file (:func:`read_spec`), its lists of names (:func:`check_names`),
its base scenario (a built-in name or a TOML path, with overrides: :func:`load_base`)."""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["check_names", "load_base", "located", "read_spec"]


def located(where: str, exc: Exception) -> Exception:
    """A ``ScenarioError`` whose message starts with ``where`` (a grid point, a sample)
    once: a scenario parsed with ``where`` as its source already says it."""
    from planar_sim.scenario import ScenarioError

    msg = str(exc)
    return ScenarioError(msg if msg.startswith(where) else f"{where}: {msg}")


def read_spec(path: str | Path, model: Any, what: str) -> Any:
    """Read a study's SPEC file and validate it with the pydantic ``model``.

    Raises
    ------
    ScenarioError
        For a missing file, invalid TOML, or a SPEC that ``model`` rejects: the message
        names the file (and ``what`` the SPEC is), every key path, value and reason.
    """
    from pydantic import ValidationError

    from planar_sim.scenario import ScenarioError

    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{p}: no such {what} SPEC file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        lines = [f"{p}: invalid {what} SPEC"]
        for e in exc.errors():
            loc = ".".join(str(x) for x in e["loc"]) or "(top level)"
            lines.append(f"  {loc} = {e.get('input')!r}: {e['msg']}")
        raise ScenarioError("\n".join(lines)) from None


def check_names(values: list[str], known: Sequence[str], what: str,
                plural: str) -> list[str]:
    """A SPEC's list of names (its stacks, its soils), checked: a pydantic validator's body.

    Parameters
    ----------
    values : list of str
        The SPEC's names.
    known : sequence of str
        The names there are (``control.available()``, ``preset_names()``).
    what, plural : str
        The kind of name for the messages (``"soil preset"``, ``"soils"``).

    Returns
    -------
    list of str
        ``values``.

    Raises
    ------
    ValueError
        For a name not in ``known`` (naming them and ``known``), or one that repeats.
    """
    unknown = [s for s in values if s not in known]
    if unknown:
        raise ValueError(f"unknown {what}(s) {unknown}: expected some of {known}")
    if len(set(values)) != len(values):
        raise ValueError(f"{values}: {plural} repeat")
    return values


def load_base(base: str, spec_path: str | Path,
              overrides: list[str] | None = None) -> tuple[dict[str, Any], str, Any]:
    """Read a SPEC's base scenario and apply its overrides.

    A ``base`` ending in ``.toml`` is a file, relative to the SPEC's folder unless
    absolute; anything else is a built-in scenario.

    Parameters
    ----------
    base : str
        The SPEC's ``base``.
    spec_path : path
        The SPEC file (for relative paths and messages).
    overrides : list of str, optional
        ``key.path=value`` overrides (``--set`` syntax).

    Returns
    -------
    tuple
        The scenario mapping, its source (for messages) and the parsed
        :class:`~planar_sim.scenario.Scenario`.

    Raises
    ------
    ScenarioError
        Naming the SPEC, the base and what is wrong.
    """
    from planar_sim.scenario import ScenarioError, apply_overrides, builtin_text, parse_scenario

    p = Path(spec_path)
    base_path = Path(base)
    if base.endswith(".toml") or base_path.suffix == ".toml":
        bp = base_path if base_path.is_absolute() else p.parent / base_path
        if not bp.is_file():
            raise ScenarioError(f"{p}: base = {base!r}: no such scenario file ({bp})")
        text, source = bp.read_text(encoding="utf-8"), str(bp)
    else:
        try:
            text, source = builtin_text(base), f"<builtin {base}>"
        except ScenarioError as exc:
            raise ScenarioError(f"{p}: base = {base!r}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    if overrides:
        data = apply_overrides(data, list(overrides), f"{p}: overrides")
    sc = parse_scenario(data, source)  # the base itself must be a valid scenario
    return data, source, sc
