"""The compiled core's decorator: numba's ``njit``, one set of options for the project.

The hot loops (the plant's wheel law, the controller's per-wheel layer) are written
as plain-float Python functions decorated with :func:`jit`. numba compiles each on
its first call and caches the machine code next to the module (``__pycache__``), so a
fresh process pays only the cache load after the first run (``docs/results.md``, *Speed*).

* ``fastmath`` is off: the kernels follow IEEE arithmetic in the order written, as
  the interpreted functions do, and ``tests/test_compiled_core.py`` checks that each
  compiled kernel returns the same values as its interpreted form (``kernel.py_func``).
* ``NUMBA_DISABLE_JIT=1`` in the environment runs every kernel interpreted (slow,
  for debugging and line coverage). Checked: the simulator, stack, trajectory,
  allocation, compiled-core and golden regression tests pass that way too.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

__all__ = ["jit"]

F = TypeVar("F", bound=Callable[..., Any])


def jit(func: F) -> F:
    """Compile ``func`` in nopython mode, cached on disk, without fastmath."""
    return cast(F, numba.njit(cache=True, fastmath=False, nogil=True)(func))
