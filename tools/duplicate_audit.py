"""What the pairs of a duplicate listing share: declarations, or logic?

A duplicate finder lists pairs of places that share six or more lines, the same or of
the same shape. A field list, a signature or a numpydoc section of one shape is not a
copy of logic: a change to one does not have to be made in the other. This tool reads
such a listing (rows ``D1 a.py:10-24 ~ b.py:40-54 ...``), and gives every line of both
sides of every pair a category from the file's syntax tree:

``doc``        a docstring, a comment or a blank line;
``import``     an import statement;
``signature``  a ``def`` line and its parameters, or a decorator;
``class``      a ``class`` line (and its decorators);
``field``      an assignment in a class body (a dataclass field, an enum member, a
               class constant);
``table``      an assignment at module level (``__all__``, a registry, a constant);
``unpack``     in a function, a name bound to one element of an array by a named
               index (``R = p[WR_R]``): the reading side of a named layout;
``logic``      any other statement in a function, or a statement at module level that
               is not an assignment (a call, a loop).

A pair is *logic* when both of its sides hold a ``logic`` line; the others share only
declarations. Usage (``docs/results.md``, *The duplicate count*, has the run)::

    duplicates --seconds 120 --most 200 | .venv/bin/python tools/duplicate_audit.py
    .venv/bin/python tools/duplicate_audit.py --run    # runs ``duplicates`` itself

It reads the files of the working tree; the exit code is 1 when a pair shares logic.
"""

from __future__ import annotations

import argparse
import ast
import io
import re
import shutil
import subprocess
import sys
import tokenize
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

CATEGORIES = ("doc", "import", "signature", "class", "field", "table", "unpack", "logic")

_ROW = re.compile(r"^(D\d+)\s+(\S+):(\d+)-(\d+)\s+~\s+(\S+):(\d+)-(\d+)(.*)$")


@dataclass(frozen=True)
class Side:
    """One side of a pair: a file and an inclusive line range (1-based)."""

    path: str
    first: int
    last: int


@dataclass(frozen=True)
class Pair:
    """A row of the listing and the categories of its two sides' lines."""

    name: str
    a: Side
    b: Side
    note: str
    kinds_a: Counter[str]
    kinds_b: Counter[str]

    @property
    def shares_logic(self) -> bool:
        """Both sides hold a line of logic."""
        return self.kinds_a["logic"] > 0 and self.kinds_b["logic"] > 0


def _span(node: ast.AST) -> range:
    return range(node.lineno, (node.end_lineno or node.lineno) + 1)  # type: ignore[attr-defined]


def _is_docstring(stmt: ast.stmt) -> bool:
    return (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant)
            and isinstance(stmt.value.value, str))


def _is_named_unpack(stmt: ast.stmt) -> bool:
    """``name = array[INDEX]`` with INDEX a name, an attribute or a constant."""
    if not (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
            and isinstance(stmt.targets[0], ast.Name) and isinstance(stmt.value, ast.Subscript)):
        return False
    v = stmt.value
    return isinstance(v.value, ast.Name) and isinstance(v.slice, ast.Name | ast.Attribute |
                                                        ast.Constant)


def line_kinds(source: str) -> dict[int, str]:
    """The category of each line of a Python source (1-based line numbers)."""
    n = source.count("\n") + 1
    kinds = dict.fromkeys(range(1, n + 1), "doc")  # blank lines and comments stay doc
    tree = ast.parse(source)

    def mark(lines: range, kind: str) -> None:
        for i in lines:
            kinds[i] = kind

    def body(stmts: list[ast.stmt], where: str) -> None:
        for k, stmt in enumerate(stmts):
            if _is_docstring(stmt) and (k == 0 or where != "function"):
                mark(_span(stmt), "doc")  # a docstring, or an attribute's below it
            elif isinstance(stmt, ast.Import | ast.ImportFrom):
                mark(_span(stmt), "import")
            elif isinstance(stmt, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                head = "class" if isinstance(stmt, ast.ClassDef) else "signature"
                start = min([stmt.lineno, *(d.lineno for d in stmt.decorator_list)])
                mark(range(start, stmt.body[0].lineno), head)
                body(stmt.body, "class" if head == "class" else "function")
            elif isinstance(stmt, ast.Assign | ast.AnnAssign | ast.AugAssign) and (
                    where != "function"):
                mark(_span(stmt), "field" if where == "class" else "table")
            elif where == "function" and _is_named_unpack(stmt):
                mark(_span(stmt), "unpack")
            else:
                mark(_span(stmt), "logic")
                for child in ast.iter_child_nodes(stmt):  # defs nested in a block
                    if isinstance(child, ast.FunctionDef | ast.ClassDef):
                        body([child], where)

    body(tree.body, "module")
    # Comments inside a statement stay with it; a line that is only a comment is doc.
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT and source.splitlines()[tok.start[0] - 1].strip() \
                .startswith("#"):
            kinds[tok.start[0]] = "doc"
    return kinds


def parse_listing(text: str) -> list[tuple[str, Side, Side, str]]:
    """The rows of a ``duplicates`` listing: (name, side a, side b, the rest of the row)."""
    rows = []
    for line in text.splitlines():
        m = _ROW.match(line.strip())
        if m:
            name, pa, a0, a1, pb, b0, b1, rest = m.groups()
            rows.append((name, Side(pa, int(a0), int(a1)), Side(pb, int(b0), int(b1)),
                         rest.strip()))
    return rows


def audit(text: str, root: Path) -> list[Pair]:
    """Categorise both sides of every row of ``text`` from the files under ``root``."""
    cache: dict[str, dict[int, str]] = {}

    def kinds(side: Side) -> Counter[str]:
        if side.path not in cache:
            cache[side.path] = line_kinds((root / side.path).read_text(encoding="utf-8"))
        k = cache[side.path]
        return Counter(k[i] for i in range(side.first, side.last + 1))

    return [Pair(name, a, b, note, kinds(a), kinds(b))
            for name, a, b, note in parse_listing(text)]


def _fmt(c: Counter[str]) -> str:
    return " ".join(f"{k}:{c[k]}" for k in CATEGORIES if c[k])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--run", action="store_true",
                    help="run `duplicates --seconds 120 --most 200` here instead of reading stdin")
    ap.add_argument("--root", type=Path, default=Path("."), help="the tree the rows name")
    args = ap.parse_args(argv)
    if args.run:
        exe = shutil.which("duplicates")
        if exe is None:
            print("error: `duplicates` is not on PATH: pipe its listing in instead",
                  file=sys.stderr)
            return 2
        text = subprocess.run([exe, "--seconds", "120", "--most", "200"], cwd=args.root,
                              capture_output=True, text=True, check=True).stdout
    else:
        text = sys.stdin.read()
    pairs = audit(text, args.root)
    for p in pairs:
        verdict = "LOGIC" if p.shares_logic else "declarations"
        print(f"{p.name:>4} {verdict:<12} {p.a.path}:{p.a.first}-{p.a.last} [{_fmt(p.kinds_a)}]"
              f" ~ {p.b.path}:{p.b.first}-{p.b.last} [{_fmt(p.kinds_b)}]")
    n_logic = sum(p.shares_logic for p in pairs)
    total: Counter[str] = Counter()
    for p in pairs:
        total += p.kinds_a + p.kinds_b
    print(f"{len(pairs)} pairs: {n_logic} share logic, {len(pairs) - n_logic} only "
          f"declarations; lines by category: {_fmt(total)}")
    return 1 if n_logic else 0


if __name__ == "__main__":
    raise SystemExit(main())
