"""The kernels' disk cache follows the sources, not only each kernel's own file.

numba alone checks a cached kernel against its own file: a caller in ``caller.py`` kept
the machine code of an edited callee in ``callee.py``. :func:`qprover.compiled.jit`
keys the cache folder on a hash of the package's sources, so the edit recompiles.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from qprover import compiled

CALLER = """
from qprover.compiled import jit
from .callee import value

@jit
def twice():
    return 2.0 * value()
"""

CALLEE = """
from qprover.compiled import jit

@jit
def value():
    return {v}
"""


def _run(root: Path, **env_vars: str) -> float:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    env["PYTHONPATH"] = os.pathsep.join([str(root), *sys.path])
    env.update(env_vars)
    out = subprocess.run(
        [sys.executable, "-W", "error::RuntimeWarning:kernelpkg.callee", "-c",
         "from kernelpkg.caller import twice; print(twice())"],
        env=env, capture_output=True, text=True, check=False, cwd=root,
    )
    assert out.returncode == 0, out.stderr
    return float(out.stdout.strip())


def _package(root: Path) -> Path:
    pkg = root / "kernelpkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(textwrap.dedent(CALLER))
    (pkg / "callee.py").write_text(textwrap.dedent(CALLEE.format(v="1.0")))
    return pkg


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")), reason="no cache without jit")
def test_editing_a_callee_in_another_file_recompiles_the_caller(tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    assert _run(tmp_path) == 2.0
    root = pkg / "__pycache__" / "numba"
    first = sorted(root.iterdir())
    assert len(first) == 1 and list(root.rglob("*.nbi")), "the first run wrote no cache"
    assert _run(tmp_path) == 2.0  # loaded from the cache: no new folder
    assert sorted(root.iterdir()) == first
    (pkg / "callee.py").write_text(textwrap.dedent(CALLEE.format(v="5.0")))
    assert _run(tmp_path) == 10.0  # numba's own check alone gives 2.0 here
    assert len(list(root.iterdir())) == 2


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")), reason="no cache without jit")
def test_an_install_the_user_cannot_write_caches_in_the_user_cache(tmp_path: Path) -> None:
    """A read-only install (here: ``__pycache__`` is a file, so no folder can be made in
    the package) caches under ``$XDG_CACHE_HOME/qprover/numba``, still keyed on the
    sources. numba's own fallback (its user-wide cache, keyed on each file alone) would
    keep the stale 2.0 after the callee's edit."""
    pkg = _package(tmp_path / "site")
    (pkg / "__pycache__").write_text("not a folder")
    xdg = tmp_path / "xdg"
    assert _run(pkg.parent, XDG_CACHE_HOME=str(xdg)) == 2.0
    root = xdg / "qprover" / "numba"
    first = sorted(root.iterdir())
    assert len(first) == 1 and list(root.rglob("*.nbi")), "the first run wrote no cache"
    (pkg / "callee.py").write_text(textwrap.dedent(CALLEE.format(v="5.0")))
    assert _run(pkg.parent, XDG_CACHE_HOME=str(xdg)) == 10.0
    assert len(list(root.iterdir())) == 2


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")), reason="no cache without jit")
def test_no_writable_cache_folder_compiles_without_a_cache(tmp_path: Path) -> None:
    """With no folder to write, the kernel still runs (numba alone raises "cannot cache
    function" at import), with one warning naming the folders tried."""
    pkg = _package(tmp_path)
    (pkg / "__pycache__").write_text("not a folder")
    (tmp_path / "xdg").write_text("not a folder")
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    env.update(PYTHONPATH=os.pathsep.join([str(tmp_path), *sys.path]),
               XDG_CACHE_HOME=str(tmp_path / "xdg"))
    out = subprocess.run(
        [sys.executable, "-c", "from kernelpkg.caller import twice; print(twice())"],
        env=env, capture_output=True, text=True, check=True, cwd=tmp_path,
    )
    assert float(out.stdout.strip()) == 2.0
    assert out.stderr.count("no writable folder for the kernels' cache") == 1
    assert str(tmp_path / "xdg" / "qprover" / "numba") in out.stderr
    assert not list(tmp_path.rglob("*.nbi"))


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")), reason="no cache without jit")
def test_a_kernel_without_a_source_file_compiles_without_a_cache(tmp_path: Path) -> None:
    """``python -c`` code has no file to cache against: numba alone raises "cannot cache
    function ... '<string>'"; jit compiles it without a cache, silently."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    code = ("from qprover.compiled import jit\n"
            "@jit\ndef f(x):\n    return 2.0 * x\n"
            "print(f(3.0))")
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], env=env,
                         capture_output=True, text=True, check=False, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "6.0"
    assert not list(tmp_path.rglob("*.nbi"))


def test_cache_folders_in_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    folders = compiled.cache_folders("qprover.physics.bekker_janosi")
    expected = [compiled._QPROVER_DIR / "__pycache__" / "numba", tmp_path / "qprover" / "numba"]
    if compiled._USER_CACHE_DIR:
        expected.insert(0, Path(compiled._USER_CACHE_DIR))
    assert folders == expected
    blocked = tmp_path / "file"
    blocked.write_text("")
    writable = compiled._writable.__wrapped__
    assert not writable(blocked / "numba") and not writable(blocked)
    assert writable(tmp_path / "new" / "numba") and writable(tmp_path)
    assert not (tmp_path / "new").exists()  # the check makes nothing


def test_fingerprint_follows_content_and_names(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text("x = 1\n")
    fp = compiled.source_fingerprint.__wrapped__
    first = fp(tmp_path)
    assert fp(tmp_path) == first and len(first) == 16
    (tmp_path / "a.py").write_text("x = 2\n")
    second = fp(tmp_path)
    assert second != first
    (tmp_path / "a.py").rename(tmp_path / "b.py")
    assert fp(tmp_path) != second
    (tmp_path / "notes.txt").write_text("not a source")
    assert fp(tmp_path) == fp(tmp_path)


def test_kernels_cache_under_the_fingerprint() -> None:
    from qprover.physics import bekker_janosi

    kernel = bekker_janosi.slip
    if not hasattr(kernel, "_cache"):
        pytest.skip("interpreted kernels (NUMBA_DISABLE_JIT)")
    path = Path(kernel._cache._cache_path)
    assert compiled.source_fingerprint(compiled._QPROVER_DIR, compiled._QPROVER_DIR) in path.parts
    import numba

    assert numba.config.CACHE_DIR == compiled._USER_CACHE_DIR  # restored after each jit
