"""What the tests of source rules share (no private imports, no file writes in the
library, atomic UTF-8 outputs): each call of a source file with the name it calls."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path


def named_calls(path: Path) -> Iterator[tuple[ast.Call, str]]:
    """Each call in ``path`` with the name it calls: ``f`` of ``f(...)`` or ``x.f(...)``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            yield node, f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
