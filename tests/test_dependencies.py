"""The dependency rule: qprover <- planar_sim <- analysis, checked on the source's imports.

* ``src/qprover`` (the controller library) imports neither ``planar_sim`` nor ``analysis``
  nor any optional dependency at module level (those are imported on demand, or guarded
  by :mod:`qprover.extras`);
* ``planar_sim`` (the plant and host) never imports ``analysis``;
* no module outside ``src/qprover`` imports a private qprover module (``qprover._x`` or
  ``qprover.pkg._x``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from _source_rules import named_calls

ROOT = Path(__file__).resolve().parents[1]


def _imported_modules(path: Path, *, top_level_only: bool = False) -> set[str]:
    """Absolute module names imported by a file (``from x import y`` gives x and x.y).

    ``top_level_only`` keeps the imports executed when the module is imported (not those
    inside functions or classes).
    """
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    if top_level_only:  # imports under module-level if/try blocks count too
        stack, nodes = list(tree.body), []
        while stack:
            n = stack.pop()
            nodes.append(n)
            if isinstance(n, ast.If | ast.Try | ast.With):
                stack.extend(ast.iter_child_nodes(n))
    names: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def _imported_top_levels(path: Path, **kw: bool) -> set[str]:
    return {m.split(".")[0] for m in _imported_modules(path, **kw)}


def _rel(p: Path) -> str:
    return str(p.relative_to(ROOT))


def _is_private_qprover_module(name: str) -> bool:
    """``qprover._x`` or ``qprover.pkg._x`` that is a module (a private *name* imported
    from a public module is not a module and is not flagged)."""
    parts = name.split(".")
    if parts[0] != "qprover" or not any(p.startswith("_") for p in parts[1:]):
        return False
    where = ROOT / "src" / Path(*parts)
    return where.with_suffix(".py").is_file() or (where / "__init__.py").is_file()


LIB_FILES = sorted((ROOT / "src" / "qprover").rglob("*.py"))
SIM_FILES = sorted((ROOT / "planar_sim").rglob("*.py"))
ANALYSIS_FILES = sorted((ROOT / "analysis").rglob("*.py"))
OUTSIDE_FILES = sorted(
    p for d in ("planar_sim", "analysis", "tests", "benchmarks", "tools")
    for p in (ROOT / d).rglob("*.py")
)
#: What the core install does not have (the extras); src/qprover imports them on demand.
OPTIONAL = {"pandas", "pyarrow", "matplotlib", "typer", "rich", "pydantic", "cvxpy",
            "qpsolvers", "daqp", "quadprog", "pymunk", "dask", "distributed"}


def test_there_is_code_to_check() -> None:
    assert len(LIB_FILES) >= 5 and len(SIM_FILES) >= 2 and len(ANALYSIS_FILES) >= 5


@pytest.mark.parametrize("path", LIB_FILES, ids=_rel)
def test_library_imports_no_simulator(path: Path) -> None:
    bad = _imported_top_levels(path) & {"planar_sim", "analysis", "pymunk"}
    assert not bad, f"{_rel(path)} imports {sorted(bad)}: qprover must stay pure"


@pytest.mark.parametrize("path", LIB_FILES, ids=_rel)
def test_library_imports_no_extra_at_import_time(path: Path) -> None:
    bad = _imported_top_levels(path, top_level_only=True) & OPTIONAL
    assert not bad, (f"{_rel(path)} imports {sorted(bad)} at module level: the core install "
                     "lacks them; import them where they are used")


@pytest.mark.parametrize("path", SIM_FILES, ids=_rel)
def test_simulator_imports_no_analysis(path: Path) -> None:
    bad = _imported_top_levels(path) & {"analysis"}
    assert not bad, f"{_rel(path)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", OUTSIDE_FILES, ids=_rel)
def test_no_private_qprover_module_outside_the_library(path: Path) -> None:
    private = sorted(m for m in _imported_modules(path) if _is_private_qprover_module(m))
    assert not private, f"{_rel(path)} imports private qprover modules {private}"


def test_checker_detects_a_violation(tmp_path: Path) -> None:
    f = tmp_path / "x.py"
    f.write_text("import os\nfrom planar_sim.simulator import Simulator\n"
                 "from qprover.slip_loop import _freq\n"
                 "def f():\n    import pandas\n")
    assert "planar_sim" in _imported_top_levels(f)
    assert _is_private_qprover_module("qprover.slip_loop._freq")
    assert "qprover.slip_loop._freq" in _imported_modules(f)
    assert not _is_private_qprover_module("qprover.terramechanics._shear_fraction")
    assert "pandas" in _imported_top_levels(f)
    assert "pandas" not in _imported_top_levels(f, top_level_only=True)


#: Calls that write files (a method or function name): the library computes and returns
#: data and figures, the studies and the host write them.
_WRITERS = {"write_text", "write_bytes", "savefig", "to_parquet", "to_csv", "mkdir",
            "write_atomic", "dump", "touch", "unlink", "rename", "replace"}


def _file_writes(path: Path) -> list[str]:
    """``name@line`` of every call of a writer, and of ``open`` in a write mode (except
    ``os.devnull``, where a back end's output is silenced)."""
    found = []
    for node, name in named_calls(path):
        f = node.func
        if name == "replace" and isinstance(f, ast.Attribute) and not node.args:
            continue  # dataclasses' / str's replace(...) with keywords only
        if name in _WRITERS - {"replace"} or (name == "replace" and len(node.args) == 1
                                               and isinstance(f.value, ast.Name)
                                               and f.value.id in {"os", "shutil"}):
            found.append(f"{name}@{node.lineno}")
        if name == "open" and len(node.args) >= 2:
            mode = node.args[1]
            first = ast.unparse(node.args[0])
            if (isinstance(mode, ast.Constant) and any(c in str(mode.value) for c in "wax")
                    and "devnull" not in first):
                found.append(f"open@{node.lineno}")
    return found


@pytest.mark.parametrize("path", LIB_FILES, ids=_rel)
def test_library_writes_no_files(path: Path) -> None:
    assert not _file_writes(path), f"{_rel(path)} writes files: {_file_writes(path)}"


def test_the_write_check_detects_a_writer(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("def f(p, fig):\n    fig.savefig(p)\n    open(p, 'w')\n"
                   "    import os\n    open(os.devnull, 'w')\n")
    assert _file_writes(bad) == ["savefig@2", "open@3"]
