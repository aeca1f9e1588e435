"""Every default a public docstring states as a number is the default the code has.

A docstring's Parameters entry that says ``(default 0.05)``, ``(default 1 kHz)`` or
``(defaults 0.05, 0.02)`` for ``a, b`` is read, its unit converted to SI, and compared
with the signature's default; so is one that is a word, ``(default "pinv")``,
``(default False)``, ``"implicit"`` (default). (The mutation runs found defaults that
no test read: a changed default then changed behaviour silently, and the documentation
went stale.)
"""

from __future__ import annotations

import importlib
import inspect
import math
import pkgutil
import re
from collections.abc import Iterator
from typing import Any

import pytest

import planar_sim
import qprover

#: Unit words after a documented default, to SI.
UNITS = {"": 1.0, "khz": 1e3, "hz": 1.0, "ms": 1e-3, "s": 1.0, "cm": 1e-2, "mm": 1e-3,
         "m": 1.0, "n": 1.0, "m/s": 1.0, "rad": 1.0, "rad/s": 1.0, "n m": 1.0}
_NUM = r"[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|\.\d+)"
_DEFAULT = re.compile(r"\b[Dd]efaults?:?\s+(?:is\s+)?(?:``)?(" + _NUM + r"(?:\s*,\s*" + _NUM
                      + r")*)(?:``)?\s*([a-zA-Z/ ]*?)\s*[;,):.]")


def _parameters(doc: str) -> dict[str, tuple[list[str], str]]:
    """numpydoc Parameters entries: name -> (the names of its entry, its description)."""
    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, tuple[list[str], str]] = {}
    for i, line in enumerate(lines[:-1]):
        if line.strip() == "Parameters" and set(lines[i + 1].strip()) == {"-"}:
            break
    else:
        return out
    names: list[str] = []
    for j in range(i + 2, len(lines)):
        line = lines[j]
        if not line.strip():
            continue
        if j + 1 < len(lines) and set(lines[j + 1].strip()) == {"-"} and line == line.lstrip():
            break  # the next section
        if line == line.lstrip():
            names = [n.strip().lstrip("*") for n in line.split(":")[0].split(",")]
            for n in names:
                out[n] = (names, "")
        elif names:
            for n in names:
                out[n] = (names, out[n][1] + " " + line.strip())
    return out


def _public_callables() -> Iterator[tuple[str, Any, str]]:
    seen: set[int] = set()
    for root in (qprover, planar_sim):
        for info in pkgutil.walk_packages(root.__path__, root.__name__ + "."):
            mod = importlib.import_module(info.name)
            for name in getattr(mod, "__all__", ()):
                obj = getattr(mod, name)
                if id(obj) in seen:
                    continue
                seen.add(id(obj))
                if inspect.isclass(obj):
                    yield f"{info.name}.{name}", obj.__init__, obj.__doc__ or ""
                elif inspect.isfunction(obj):
                    yield f"{info.name}.{name}", obj, obj.__doc__ or ""


def _entries() -> Iterator[tuple[str, str, Any, list[str], str]]:
    """(callable, parameter, its default, the names of its docstring entry, the entry's
    text) for every documented parameter with a default of a public callable."""
    for qual, fn, doc in _public_callables():
        try:
            sig = inspect.signature(fn)
        except (TypeError, ValueError):
            continue
        entries = _parameters(doc) if doc else {}
        for p in sig.parameters.values():
            if p.name in entries and p.default is not inspect.Parameter.empty:
                names, text = entries[p.name]
                yield qual, p.name, p.default, names, text


def _documented_defaults() -> list[tuple[str, str, float, float, str]]:
    rows = []
    for qual, name, d, names, text in _entries():
        if isinstance(d, bool) or not isinstance(d, (int, float)):
            continue
        m = _DEFAULT.search(text + ")")
        if m is None:
            continue
        values = [float(x) for x in re.split(r"\s*,\s*", m.group(1))]
        if len(values) not in (1, len(names)):
            continue
        value = values[names.index(name)] if len(values) == len(names) else values[0]
        rows.append((qual, name, float(d), value, m.group(2).strip().lower()))
    return rows


DOCUMENTED = _documented_defaults()

#: A documented default that is a word: a quoted string, True, False or None.
_WORD_DEFAULT = re.compile(r"\b[Dd]efaults?:?\s+(?:is\s+)?(?:``)?"
                           r"(\"[^\"]*\"|'[^']*'|True|False|None)(?:``)?")
#: ... or a quoted choice followed by "(default)".
_WORD_THEN_DEFAULT = re.compile(r"(?:``)?(\"[^\"]*\"|'[^']*')(?:``)?\s+\(default\)")


def _documented_word_defaults() -> list[tuple[str, str, str, str]]:
    """(callable, parameter, the code's default as written, the docstring's)."""
    rows = []
    for qual, name, d, names, text in _entries():
        if len(names) != 1 or not (d is None or isinstance(d, (bool, str))):
            continue
        m = _WORD_DEFAULT.search(text) or _WORD_THEN_DEFAULT.search(text)
        if m is None:
            continue
        word = m.group(1)
        doc_value = word[1:-1] if word[0] in "\"'" else word
        rows.append((qual, name, d if isinstance(d, str) else repr(d), doc_value))
    return rows


DOCUMENTED_WORDS = _documented_word_defaults()


def test_the_reader_finds_the_documented_defaults() -> None:
    """The parser must keep finding them (a broken parser would check nothing)."""
    assert len(DOCUMENTED) >= 30
    found = {(q.rsplit(".", 1)[-1], p) for q, p, *_ in DOCUMENTED}
    assert {("SoilEstimator", "window_s"), ("StackBase", "rate_hz"),
            ("SanityLimits", "body_speed")} <= found


@pytest.mark.parametrize(("qual", "param", "code", "doc", "unit"), DOCUMENTED,
                         ids=[f"{q.rsplit('.', 1)[-1]}.{p}" for q, p, *_ in DOCUMENTED])
def test_a_documented_default_is_the_code_default(qual: str, param: str, code: float,
                                                  doc: float, unit: str) -> None:
    assert unit in UNITS, f"{qual}({param}): unit {unit!r} of the documented default"
    assert math.isclose(doc * UNITS[unit], code, rel_tol=1e-12), (
        f"{qual}({param}): the docstring says {doc:g} {unit}, the signature {code!r}")


def test_the_reader_finds_the_documented_word_defaults() -> None:
    assert len(DOCUMENTED_WORDS) >= 10
    found = {(q.rsplit(".", 1)[-1], p) for q, p, *_ in DOCUMENTED_WORDS}
    assert ("ModelBasedStack", "allocator") in found


@pytest.mark.parametrize(("qual", "param", "code", "doc"), DOCUMENTED_WORDS,
                         ids=[f"{q.rsplit('.', 1)[-1]}.{p}" for q, p, *_ in DOCUMENTED_WORDS])
def test_a_documented_word_default_is_the_code_default(qual: str, param: str, code: str,
                                                       doc: str) -> None:
    """The same for defaults that are strings, booleans or None."""
    assert doc == code, f"{qual}({param}): the docstring says {doc!r}, the signature {code!r}"
