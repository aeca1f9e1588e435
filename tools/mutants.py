"""Mutation check of the test suite: does some test fail when the code is wrong?

It makes one small change at a time (a *mutant*) to the named source files, in a
temporary git worktree of the working tree (the checkout itself is never touched), and
runs the named tests against it. A mutant that no test fails on *survives*: either the
tests miss a behaviour, or the change does not alter it (an *equivalent* mutant, such as
``<`` made ``<=`` at a tie whose two branches give the same value). Each survivor is a
place to look, not a verdict.

The changes: ``+``/``-`` and ``*``/``/`` swapped, ``**`` made ``*``, ``<``/``<=`` and
``>``/``>=`` swapped, a unary minus dropped, a float constant ``c`` made ``1.5 c`` (0 made
0.1). Docstrings are left alone.

Usage (``docs/results.md``, *Test strength*, has the runs and what survived)::

    .venv/bin/python tools/mutants.py src/qprover/physics/bekker_janosi.py \\
        --tests tests/test_physics.py tests/test_terramechanics.py

By default numba is off (``NUMBA_DISABLE_JIT=1``), so that a mutant costs a test run,
not a compilation; ``--jit`` runs the compiled kernels (tests that compare compiled and
interpreted forms need it). ``--only LINE:CHANGE`` runs the mutants so named (as the
output names them, e.g. ``87:Gt->GtE``). The worktree holds the working tree's tracked
files, uncommitted changes included (``git stash create``); untracked files are not in it.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_BINOP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
          ast.Pow: ast.Mult}
_CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt}


@dataclass(frozen=True)
class Mutant:
    """One change: the node's index in ``ast.walk`` order, its line and what it does."""

    file: str
    index: int
    line: int
    change: str

    @property
    def name(self) -> str:
        return f"{self.line}:{self.change}"


@dataclass(frozen=True)
class Outcome:
    """What the tests did with one mutant."""

    file: str
    line: int
    change: str
    killed: bool
    by: str
    seconds: float


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the docstring constants of the module, classes and functions."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def _change(node: ast.AST, skip: set[int]) -> str | None:
    """What mutating ``node`` does, or None when it is not mutated."""
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOP:
        return f"{type(node.op).__name__}->{_BINOP[type(node.op)].__name__}"
    if isinstance(node, ast.Compare) and type(node.ops[0]) in _CMP:
        return f"{type(node.ops[0]).__name__}->{_CMP[type(node.ops[0])].__name__}"
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return "drop-unary-minus"
    if (isinstance(node, ast.Constant) and type(node.value) is float
            and id(node) not in skip):
        return f"{node.value!r}->{_scaled(node.value)!r}"
    return None


def _scaled(value: float) -> float:
    return value * 1.5 if value else 0.1


def mutants(file: str, source: str) -> list[Mutant]:
    """Every mutant of one source file, in ``ast.walk`` order."""
    tree = ast.parse(source)
    skip = _docstrings(tree)
    out = []
    for i, node in enumerate(ast.walk(tree)):
        change = _change(node, skip)
        if change is not None:
            out.append(Mutant(file, i, getattr(node, "lineno", 0), change))
    return out


def mutated_source(source: str, m: Mutant) -> str:
    """``source`` with the one change ``m``."""
    tree = ast.parse(source)
    node = next(n for i, n in enumerate(ast.walk(tree)) if i == m.index)
    if isinstance(node, ast.BinOp):
        node.op = _BINOP[type(node.op)]()
    elif isinstance(node, ast.Compare):
        node.ops[0] = _CMP[type(node.ops[0])]()
    elif isinstance(node, ast.UnaryOp):
        node.op = ast.UAdd()  # -x made +x: the minus dropped
    elif isinstance(node, ast.Constant) and isinstance(node.value, float):
        node.value = _scaled(node.value)
    return ast.unparse(tree)


def _git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout.strip()


def _pytest(tree: Path, tests: list[str], deselect: list[str], jit: bool,
            timeout: float) -> tuple[bool, str]:
    """(passed, first failure line) of the tests in ``tree``."""
    env = dict(os.environ, PYTHONPATH=f"{tree / 'src'}{os.pathsep}{tree}",
               HYPOTHESIS_PROFILE="mutants")  # the ci examples, no shrinking
    if not jit:
        env["NUMBA_DISABLE_JIT"] = "1"
    cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests]
    for d in deselect:
        cmd += ["--deselect", d]
    try:
        r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f"timeout after {timeout:g} s"
    first = next((ln for ln in r.stdout.splitlines() if ln.startswith(("FAILED", "ERROR"))),
                 r.stdout.strip().splitlines()[-1] if r.stdout.strip() else "")
    return r.returncode == 0, first


def _terminate(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def run(files: list[str], tests: list[str], *, deselect: list[str], only: set[str],
        jit: bool, timeout: float) -> list[Outcome]:
    """Run every mutant of ``files`` (or those named in ``only``) against ``tests``.

    Raises
    ------
    RuntimeError
        When the tests fail on the unmutated tree (nothing to compare with).
    """
    commit = _git("stash", "create") or _git("rev-parse", "HEAD")  # the working tree
    # A SIGTERM ends the run as a Ctrl-C does: through the finally below, which removes
    # the worktree (Python's default for SIGTERM would leave it registered).
    signal.signal(signal.SIGTERM, _terminate)
    with tempfile.TemporaryDirectory(prefix="qprover-mutants-") as tmp:
        tree = Path(tmp) / "tree"
        _git("worktree", "add", "--detach", str(tree), commit)
        try:
            ok, why = _pytest(tree, tests, deselect, jit, timeout)
            if not ok:
                raise RuntimeError(f"the tests fail without a mutant: {why}")
            out = []
            for f in files:
                path = tree / f
                source = path.read_text(encoding="utf-8")
                for m in mutants(f, source):
                    if only and m.name not in only:
                        continue
                    path.write_text(mutated_source(source, m), encoding="utf-8")
                    t0 = time.perf_counter()
                    passed, why = _pytest(tree, tests, deselect, jit, timeout)
                    out.append(Outcome(f, m.line, m.change, not passed, why,
                                       round(time.perf_counter() - t0, 1)))
                    print(json.dumps(asdict(out[-1])), flush=True)
                path.write_text(source, encoding="utf-8")
            return out
        finally:
            _git("worktree", "remove", "--force", str(tree))


def main(argv: list[str] | None = None) -> int:
    """The command line; prints one JSON line per mutant, then the survivors."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", help="source files to mutate, from the root")
    ap.add_argument("--tests", nargs="+", required=True, help="test files or node ids")
    ap.add_argument("--deselect", nargs="*", default=[], help="node ids to leave out")
    ap.add_argument("--only", nargs="*", default=[], help="LINE:CHANGE of the mutants to run")
    ap.add_argument("--jit", action="store_true", help="keep numba on")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per test run")
    a = ap.parse_args(argv)
    for f in a.files:
        if not (ROOT / f).is_file():
            ap.error(f"no file {f!r} under {ROOT}")
    try:
        out = run(a.files, a.tests, deselect=a.deselect, only=set(a.only), jit=a.jit,
                  timeout=a.timeout)
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    survivors = [o for o in out if not o.killed]
    print(f"{len(out)} mutants, {len(out) - len(survivors)} killed, "
          f"{len(survivors)} survived:")
    for o in survivors:
        print(f"  {o.file}:{o.line} {o.change}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
