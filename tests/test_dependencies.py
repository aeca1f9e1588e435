"""The dependency rule: qprover <- planar_sim <- analysis, checked on the source's imports."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imported_top_levels(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


LIB_FILES = sorted((ROOT / "src" / "qprover").rglob("*.py"))
SIM_FILES = sorted((ROOT / "planar_sim").rglob("*.py"))


def test_there_is_code_to_check() -> None:
    assert len(LIB_FILES) >= 5 and len(SIM_FILES) >= 2


@pytest.mark.parametrize("path", LIB_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_library_imports_no_simulator(path: Path) -> None:
    bad = _imported_top_levels(path) & {"planar_sim", "analysis", "pymunk"}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}: qprover must stay pure"


@pytest.mark.parametrize("path", SIM_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_simulator_imports_no_analysis(path: Path) -> None:
    bad = _imported_top_levels(path) & {"analysis"}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_checker_detects_a_violation(tmp_path: Path) -> None:
    f = tmp_path / "x.py"
    f.write_text("import os\nfrom planar_sim.simulator import Simulator\n")
    assert "planar_sim" in _imported_top_levels(f)
