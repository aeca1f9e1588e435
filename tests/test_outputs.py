"""Every file the host and the studies write is whole and UTF-8.

* Text goes through :func:`planar_sim.runner.write_text_atomic` (UTF-8, atomic) and
  figures through :func:`planar_sim.plots.save_figure` (atomic): a run that stops
  mid-write leaves the old file or none, never half of one.
* Text is written and read as UTF-8 whatever the locale: TOML must be UTF-8, and a
  scenario's description may hold any character. Before, ``qprover run`` under an ASCII
  locale stopped with ``UnicodeEncodeError`` on a description with an en dash, after
  writing ``metrics.json`` and before ``scenario.toml``.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from _source_rules import named_calls

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(p for d in ("src/qprover", "planar_sim", "analysis")
                 for p in (ROOT / d).rglob("*.py"))
#: The one function allowed to call each writer directly.
WRITERS = {"write_text": ("planar_sim/runner.py", "write_text_atomic"),
           "savefig": ("planar_sim/plots.py", "save_figure")}


def _rel(p: Path) -> str:
    return p.relative_to(ROOT).as_posix() if p.is_relative_to(ROOT) else p.name


def _direct_writes(path: Path) -> list[str]:
    """``name@line`` of each ``write_text``/``savefig`` call outside its one writer."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for fn in [tree, *ast.walk(tree)]:
        if fn is not tree and not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        body = fn.body if fn is not tree else [n for n in tree.body if not isinstance(
            n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)]
        for node in (n for stmt in body for n in ast.walk(stmt)):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                name = node.func.attr
                if name in WRITERS and WRITERS[name] != (_rel(path), getattr(fn, "name", "")):
                    found.append(f"{name}@{node.lineno}")
    return sorted(set(found))


def _unencoded(path: Path) -> list[str]:
    """``name@line`` of each text read or write without ``encoding=``."""
    found = []
    for node, name in named_calls(path):
        f = node.func
        keywords = {k.arg for k in node.keywords}
        if "encoding" in keywords:
            continue
        if name in ("write_text", "read_text"):
            found.append(f"{name}@{node.lineno}")
        elif name == "open":
            method = isinstance(f, ast.Attribute) and not (
                isinstance(f.value, ast.Name) and f.value.id in ("io", "os", "gzip"))
            args = node.args[0:1] if method else node.args[1:2]
            mode = [*args, *(k.value for k in node.keywords if k.arg == "mode")]
            value = mode[0].value if mode and isinstance(mode[0], ast.Constant) else "r"
            if "b" not in str(value):
                found.append(f"open@{node.lineno}")
    return found


@pytest.mark.parametrize("path", SOURCES, ids=_rel)
def test_writes_are_atomic_and_text_is_utf8(path: Path) -> None:
    """No writer outside its one helper, no text read or written without an encoding."""
    found = {"direct writes": _direct_writes(path), "no encoding": _unencoded(path)}
    assert found == {"direct writes": [], "no encoding": []}, _rel(path)


def test_the_checks_catch_a_direct_write_and_a_missing_encoding(tmp_path: Path) -> None:
    (tmp_path / "bad.py").write_text(
        "def f(p, fig):\n    p.write_text('x')\n    fig.savefig(p)\n"
        "    open(p, 'w')\n    open(p)\n    p.open('rb')\n", encoding="utf-8")
    assert _direct_writes(tmp_path / "bad.py") == ["savefig@3", "write_text@2"]
    assert _unencoded(tmp_path / "bad.py") == ["write_text@2", "open@4", "open@5"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a POSIX locale")
def test_a_run_under_an_ascii_locale_writes_utf8(tmp_path: Path) -> None:
    from planar_sim.scenario import load_scenario, scenario_to_toml

    text = scenario_to_toml(load_scenario("straight")).replace(
        '\ndescription = "', '\ndescription = "Wong\u2013Reece \u00b5 \u03c8: ', 1)
    (tmp_path / "s.toml").write_text(text, encoding="utf-8")
    described = tomllib.loads(text)["description"]
    assert "\u2013" in described
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONCOERCECLOCALE": "0",
           "PYTHONUTF8": "0", "PYTHONIOENCODING": ""}
    check = subprocess.run([sys.executable, "-c", "import locale; "
                            "print(locale.getpreferredencoding())"], env=env,
                           capture_output=True, text=True, check=True)
    if "UTF" in check.stdout.upper():
        pytest.skip(f"the C locale is UTF-8 here ({check.stdout.strip()})")
    out = subprocess.run(
        [sys.executable, "-c", "from analysis.cli import main; main()", "run",
         str(tmp_path / "s.toml"), "--out",
         str(tmp_path / "out"), "--no-figures", "--quiet", "--set", "duration_s=1.0"],
        env=env, capture_output=True, text=True, check=False, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    written = (tmp_path / "out" / "scenario.toml").read_bytes().decode("utf-8")
    assert tomllib.loads(written)["description"].startswith(described)
