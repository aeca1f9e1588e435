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


def _run(root: Path) -> float:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    env["PYTHONPATH"] = os.pathsep.join([str(root), *sys.path])
    out = subprocess.run(
        [sys.executable, "-c", "from kernelpkg.caller import twice; print(twice())"],
        env=env, capture_output=True, text=True, check=True, cwd=root,
    )
    return float(out.stdout.strip())


@pytest.mark.skipif(bool(os.environ.get("NUMBA_DISABLE_JIT")), reason="no cache without jit")
def test_editing_a_callee_in_another_file_recompiles_the_caller(tmp_path: Path) -> None:
    pkg = tmp_path / "kernelpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(textwrap.dedent(CALLER))
    (pkg / "callee.py").write_text(textwrap.dedent(CALLEE.format(v="1.0")))
    assert _run(tmp_path) == 2.0
    root = pkg / "__pycache__" / "numba"
    first = sorted(root.iterdir())
    assert len(first) == 1 and list(root.rglob("*.nbi")), "the first run wrote no cache"
    assert _run(tmp_path) == 2.0  # loaded from the cache: no new folder
    assert sorted(root.iterdir()) == first
    (pkg / "callee.py").write_text(textwrap.dedent(CALLEE.format(v="5.0")))
    assert _run(tmp_path) == 10.0  # numba's own check alone gives 2.0 here
    assert len(list(root.iterdir())) == 2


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
