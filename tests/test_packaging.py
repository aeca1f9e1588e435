"""Packaging guards: every sub-package ships, and the typed markers are there."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _declared() -> tuple[set[str], dict[str, str]]:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return set(cfg["packages"]), cfg["package-dir"]


def test_every_subpackage_is_declared() -> None:
    declared, dirs = _declared()
    found = set()
    for top, where in dirs.items():
        base = ROOT / where
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base)
            found.add(".".join((top, *rel.parts)) if rel.parts else top)
    missing = found - declared
    assert not missing, f"add to [tool.setuptools].packages in pyproject.toml: {sorted(missing)}"
    assert not (declared - found), f"declared but absent: {sorted(declared - found)}"


def test_typed_markers() -> None:
    assert (ROOT / "src" / "qprover" / "py.typed").exists()
    assert (ROOT / "planar_sim" / "py.typed").exists()
    assert (ROOT / "analysis" / "py.typed").exists()


def test_study_specs_ship_as_package_data() -> None:
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "specs/*.toml" in data["package-data"]["analysis"]
    assert list((ROOT / "analysis" / "specs").glob("*.toml"))


def test_core_dependencies_are_light() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    core = {d.split(">")[0].split("<")[0].split("=")[0].strip() for d in project["dependencies"]}
    assert core == {"numpy", "scipy", "osqp", "numba"}
    extras = project["optional-dependencies"]
    assert {"sim", "sweep", "solvers", "all", "dev"} <= set(extras)
    assert any(d.startswith("pymunk") and "<8" in d for d in extras["sim"])
    assert project["scripts"]["qprover"] == "analysis.cli:app"
