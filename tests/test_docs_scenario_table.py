"""The user guide's table of built-in scenarios names every built-in scenario, once, and
nothing else (the set ``qprover scenarios`` lists)."""

from __future__ import annotations

import re
from pathlib import Path

from planar_sim.scenario import builtin_names

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "user-guide.md"
HEADER = "| scenario | what |"


def table_scenarios(text: str) -> list[str]:
    """The scenario names of the table headed ``| scenario | what |`` in ``text``.

    Parameters
    ----------
    text : str
        The Markdown of the user guide.

    Returns
    -------
    list of str
        The first cell of each row (a backticked name), in the table's order.
    """
    lines = text.splitlines()
    start = lines.index(HEADER)  # ValueError: the table is gone
    names = []
    for line in lines[start + 2:]:  # past the header and its |---|---| line
        if not line.startswith("|"):
            break
        match = re.match(r"\|\s*`([^`]+)`\s*\|", line)
        assert match, f"a row of the scenario table without a `name` first: {line!r}"
        names.append(match.group(1))
    return names


def test_table_lists_exactly_the_builtin_scenarios() -> None:
    names = table_scenarios(GUIDE.read_text(encoding="utf-8"))
    assert len(names) == len(set(names)), f"a scenario listed twice: {names}"
    builtin = set(builtin_names())
    assert builtin, "no built-in scenarios found"
    missing, extra = sorted(builtin - set(names)), sorted(set(names) - builtin)
    assert not missing and not extra, (
        f"docs/user-guide.md's scenario table: missing {missing}, not built in {extra}")


def test_table_parser_reads_rows_until_the_table_ends() -> None:
    text = f"intro\n\n{HEADER}\n|---|---|\n| `a` | one |\n| `b` | two |\n\n| `c` | after |\n"
    assert table_scenarios(text) == ["a", "b"]
