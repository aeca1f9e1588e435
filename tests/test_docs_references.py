"""Every dotted name of the package that the docs write as code resolves.

A name such as ``qprover.control.options_of`` or ``planar_sim.runner.build_closed_loop``
in an inline code span or a code block of README.md or docs/*.md must import (its longest
importable prefix) and then resolve attribute by attribute. A function moved or renamed
leaves the docs pointing at nothing; this finds it.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_CODE = re.compile(r"```[^\n]*\n(.*?)```|`([^`\n]+)`", re.S)
_NAME = re.compile(r"(?<![\w./-])((?:qprover|planar_sim|analysis)(?:\.[A-Za-z_]\w*)+)")


def _names() -> list[tuple[str, int, str]]:
    """``(doc, line, name)`` for each dotted package name written as code."""
    out = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for m in _CODE.finditer(text):
            code = m.group(1) if m.group(1) is not None else m.group(2)
            start = m.start(1) if m.group(1) is not None else m.start(2)
            for n in _NAME.finditer(code):
                line = text.count("\n", 0, start + n.start()) + 1
                out.append((doc.name, line, n.group(1)))
    return out


def resolves(name: str) -> bool:
    """Whether ``name`` is a module, or an attribute path below its longest importable
    module prefix."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_the_resolver_can_fail() -> None:
    assert resolves("qprover.control.options_of") and resolves("planar_sim.runner")
    assert not resolves("qprover.control.kernels.four")  # moved to qprover.validation
    assert not resolves("qprover.no_such_module.x")


NAMES = _names()


def test_the_docs_name_the_package_as_code() -> None:
    assert len({n for _, _, n in NAMES}) > 100


@pytest.mark.parametrize("name", sorted({n for _, _, n in NAMES}))
def test_a_dotted_name_in_the_docs_resolves(name: str) -> None:
    where = [f"{doc}:{line}" for doc, line, n in NAMES if n == name]
    assert resolves(name), f"{name} (at {', '.join(where)}) does not resolve"
