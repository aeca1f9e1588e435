"""Keeping the solvers silent: nothing they print reaches the caller's stdout.

Used by the allocators' QP back ends and by the predictive stacks' OSQP workspace.

Some solvers print through Python's ``sys.stdout`` on every call (OSQP's "Polishing
not needed"): the hot path swaps in :data:`NULL_STREAM` around the call, which costs
two attribute writes. Others print once per process from C (HiGHS' banner):
:func:`fd_stdout_silenced` redirects file descriptor 1 for a warm-up solve at set-up.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

__all__ = ["NULL_STREAM", "fd_stdout_silenced"]


class _NullStream:
    """A write-only text sink."""

    def write(self, s: str) -> int:
        return len(s)

    def flush(self) -> None:
        pass


#: Swap this in for ``sys.stdout`` around a solver call.
NULL_STREAM = _NullStream()


@contextlib.contextmanager
def fd_stdout_silenced() -> Iterator[None]:
    """Send file descriptor 1 (and ``sys.stdout``) to /dev/null inside the block.

    For set-up only (it is slow): C libraries that write to fd 1
    directly are silenced too.
    """
    sys.stdout.flush()
    saved_fd = os.dup(1)
    saved_py = sys.stdout
    try:
        with open(os.devnull, "w", encoding="utf-8") as null:
            os.dup2(null.fileno(), 1)
            sys.stdout = NULL_STREAM  # type: ignore[assignment]
            try:
                yield
            finally:
                sys.stdout = saved_py
                os.dup2(saved_fd, 1)
    finally:
        os.close(saved_fd)
