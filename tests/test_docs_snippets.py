"""Issue 12, item 16: every snippet of README.md and docs/user-guide.md runs as written.

The python blocks are executed; every ``qprover ...`` line of the bash blocks parses
(the command and its options exist: ``--help`` appended); the README's ``run`` example
runs and does what the text implies (a stable run).
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from typer.testing import CliRunner

from analysis.cli import app

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "docs" / "user-guide.md"]


def _blocks(lang: str) -> list[tuple[str, int, str]]:
    out = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for i, m in enumerate(re.finditer(rf"```{lang}\n(.*?)```", text, re.S)):
            out.append((doc.name, i, m.group(1)))
    return out


def _commands() -> list[list[str]]:
    cmds = []
    for _, _, block in _blocks("bash"):
        for line in block.splitlines():
            line = line.split(">", 1)[0]  # a redirection is not part of the command
            args = shlex.split(line, comments=True)
            # synopsis lines ([--opt X], SCENARIO) are not commands to run
            if not args or args[0] != "qprover" or any("[" in a or a.isupper() for a in args):
                continue
            cmds.append(args[1:])
    return cmds


PYTHON = _blocks("python")
COMMANDS = _commands()


def test_the_docs_have_snippets() -> None:
    assert len(PYTHON) >= 4 and len(COMMANDS) >= 10


@pytest.mark.parametrize("snippet", PYTHON, ids=[f"{d}-{i}" for d, i, _ in PYTHON])
def test_python_snippet_runs(snippet: tuple[str, int, str], tmp_path: Path,
                             monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.chdir(tmp_path)
    exec(compile(snippet[2], f"{snippet[0]}:{snippet[1]}", "exec"), {})


@pytest.mark.parametrize("args", COMMANDS, ids=[" ".join(a) for a in COMMANDS])
def test_command_line_parses(args: list[str]) -> None:
    res = CliRunner().invoke(app, [*args, "--help"])
    assert res.exit_code == 0, (args, res.output)
    assert "Traceback" not in res.output


def test_readme_run_example_is_stable(tmp_path: Path) -> None:
    import json

    line = next(a for a in COMMANDS if a[:2] == ["run", "circle"])
    args = [*line[: line.index("--out")], "--out", str(tmp_path), "-q", "--no-figures"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    meta = json.loads((tmp_path / "metrics.json").read_text())
    assert meta["stable"] is True, meta
    assert "overridden: reference.radius=" in (tmp_path / "scenario.toml").read_text()
