"""The argparse studies under ``qprover analyze``: their usage and error lines name
``qprover analyze NAME`` (not ``qprover``), and their descriptions are whole sentences
(the docstring's first paragraph, not its first line)."""

from __future__ import annotations

import inspect
import re
from importlib import import_module
from pathlib import Path

import pytest

from analysis.cli import _ARGV_STUDIES, analyze_app, app
from analysis.study_cli import command_name, study_parser, summary


def _squeeze(text: str) -> str:
    """``text`` without whitespace (argparse rewraps a description, and may break a
    hyphenated word at its hyphen)."""
    return "".join(text.split())


def _dispatch(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Run ``qprover ARGV`` in-process: (exit code, stdout, stderr)."""
    with pytest.raises(SystemExit) as exc:
        app(argv, prog_name="qprover")
    out, err = capsys.readouterr()
    code = exc.value.code
    return (code if isinstance(code, int) else 1), out, err


@pytest.mark.parametrize("name", sorted(_ARGV_STUDIES))
def test_study_help_names_the_command_and_a_whole_description(
        name: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _dispatch(["analyze", name, "--help"], capsys)
    assert code == 0, err
    assert out.startswith(f"usage: qprover analyze {name} "), out[:200]
    description = out.split("\n\n")[1]
    assert "usage:" not in description, out[:400]
    module = import_module(f"analysis.{_ARGV_STUDIES[name][0]}")
    doc = inspect.getdoc(module) or ""
    first_paragraph = doc.split("\n\n")[0]
    # The help's first paragraph is the docstring's whole first paragraph, a sentence.
    assert _squeeze(description) == _squeeze(first_paragraph), (description, first_paragraph)
    assert description.rstrip().endswith("."), description


def test_study_error_names_the_command(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _dispatch(["analyze", "predictive-spread", "--nudge"], capsys)
    assert code == 2
    assert err.startswith("usage: qprover analyze predictive-spread "), err
    assert ("qprover analyze predictive-spread: error: argument --nudge: expected one "
            "argument") in err.splitlines()[-1], err


def test_every_analyze_command_summary_is_a_sentence() -> None:
    """The lines of ``qprover analyze --help`` (typer and argparse studies alike)."""
    names = set()
    for command in analyze_app.registered_commands:
        text = command.help or inspect.getdoc(command.callback) or ""
        names.add(command.name)
        assert text.split("\n\n")[0].rstrip().endswith("."), (command.name, text)
    assert set(_ARGV_STUDIES) <= names


def test_command_name_is_scoped() -> None:
    outside = study_parser("A study.").prog
    assert not outside.startswith("qprover analyze")
    with command_name("qprover analyze x"):
        assert study_parser("A study.").prog == "qprover analyze x"
        assert study_parser("A study.", prog="other").prog == "other"
    assert study_parser("A study.").prog == outside


def test_summary_is_the_first_paragraph_on_one_line() -> None:
    doc = "The first sentence wraps\n  over two lines.\n\nThe body.\n"
    assert summary(doc) == "The first sentence wraps over two lines."
    assert summary("One line.") == "One line."
    assert summary(None) == ""
    assert study_parser(doc).description == "The first sentence wraps over two lines."
    assert study_parser(doc, whole=True).description == doc


def test_no_docstring_joins_its_example_lines() -> None:
    """A backslash at the end of a line in a docstring that is not raw joins that line
    with the next (a shell continuation in an example command ran the two lines into one
    in ``--help``); every such docstring is raw."""
    import ast

    root = Path(__file__).resolve().parents[1]
    joined = []
    for path in sorted([*(root / "analysis").rglob("*.py"), *(root / "planar_sim").rglob("*.py"),
                        *(root / "src").rglob("*.py"), *(root / "tools").rglob("*.py")]):
        src = path.read_text(encoding="utf-8")
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef
                          | ast.AsyncFunctionDef) and ast.get_docstring(node, clean=False):
                seg = ast.get_source_segment(src, node.body[0]) or ""
                # an odd run of backslashes before a newline: the last one continues
                if re.search(r"(?<!\\)(?:\\\\)*\\\n", seg) and not seg.lower().startswith("r"):
                    joined.append(f"{path.relative_to(root)}:{node.body[0].lineno}")
    assert joined == []
