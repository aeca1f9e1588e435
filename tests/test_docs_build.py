"""The documentation builds with ``mkdocs build --strict`` (what ``make docs`` runs).

Strict mode turns every warning into a failure: a link to a page or to an anchor
(``page.md#heading``) that does not exist (``validation.links.anchors: warn`` in
``mkdocs.yml``), a page left out of the navigation, an API reference
(``::: qprover.module``) that mkdocstrings cannot resolve. The suite runs this so that
CI, which runs ``make test``, keeps the docs whole too. (Not with ``-q``: mkdocs 1.6
then leaves its warnings uncounted and a strict build passes with them.)
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_docs_build_strictly(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert run.returncode == 0, run.stderr[-3000:]
    assert (tmp_path / "site" / "index.html").exists()


def test_mkdocs_checks_anchors() -> None:
    """Without this setting a broken ``page.md#anchor`` link is only an INFO line."""
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert "validation:\n  links:\n    anchors: warn\n" in text
