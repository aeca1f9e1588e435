"""The ``--out`` folder of every command: checked before any work.

:func:`check_out_dir` rejects an empty path, a path that is a file (or under one), and a
folder that cannot be created or written, with a message that names the path, so that a
command fails in a second rather than after its work, and exits 2. :func:`foreign_files`
finds the files another command left there, so that the command can warn that outputs
would be mixed.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from qprover.errors import ParameterError

__all__ = ["OUTPUTS", "OutDirError", "check_out_dir", "foreign_files"]

#: Files by which each command's output is recognised.
OUTPUTS: dict[str, tuple[str, ...]] = {
    "run": ("metrics.json", "log.parquet", "log.csv", "scenario.toml"),
    "compare": ("comparison.json",),
    "soil": ("fig3_slip_map.png", "fig4_traction.png"),
    "analyze fig10": ("fig10.json", "fig10_nonlinear.parquet"),
    "analyze slip-loop": ("margins.json", "loopshaped.json"),
    "analyze stability-map": ("map.parquet", "spec.toml", "runs"),
    "analyze robustness": ("runs.parquet", "robustness-spec.toml", "sensitivity.json"),
}


class OutDirError(ParameterError):
    """The ``--out`` folder is unusable (the message names it and says why)."""


def check_out_dir(path: str | os.PathLike[str] | None, *, option: str = "--out") -> Path:
    """Check that ``path`` is (or can become) a writable folder; return it as a Path.

    Nothing is left behind: folders created to test the path are removed again.

    Raises
    ------
    OutDirError
        For ``""``, a file, a path under a file, or a folder that cannot be created or
        written.
    """
    if path is None or str(path).strip() == "":
        raise OutDirError(f"{option} {str(path or '')!r}: expected a folder path "
                          "(use . for the current folder)")
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise OutDirError(f"{option} {str(p)!r} is a file: expected a folder")
    created: list[Path] = []
    probe = p
    while not probe.exists():
        created.append(probe)
        probe = probe.parent
    if not probe.is_dir():
        raise OutDirError(f"{option} {str(p)!r}: {str(probe)!r} is a file, not a folder")
    try:
        for d in reversed(created):
            d.mkdir()
        fd, tmp = tempfile.mkstemp(dir=p, prefix=".qprover-write-check-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OutDirError(f"{option} {str(p)!r}: cannot create or write this folder "
                          f"({reason})") from None
    finally:
        for d in created:  # innermost first
            try:
                d.rmdir()
            except OSError:
                pass
    return p


def foreign_files(path: Path, command: str) -> dict[str, list[str]]:
    """Files in ``path`` that belong to a command other than ``command``."""
    if not path.is_dir():
        return {}
    found: dict[str, list[str]] = {}
    for other, names in OUTPUTS.items():
        if other == command:
            continue
        hits = [n for n in names if (path / n).exists()]
        if hits:
            found[other] = hits
    return found
