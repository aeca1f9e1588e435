"""The compiled core's decorator: numba's ``njit``, one set of options for the project.

The hot loops (the plant's wheel law, the controller's per-wheel layer) are written
as plain-float Python functions decorated with :func:`jit`. numba compiles each on
its first call and caches the machine code next to the module (``__pycache__``), so a
fresh process pays only the cache load after the first run (``docs/results.md``, *Speed*).

* ``fastmath`` is off: the kernels follow IEEE arithmetic in the order written, as
  the interpreted functions do, and ``tests/test_compiled_core.py`` checks that each
  compiled kernel returns the same values as its interpreted form (``kernel.py_func``).
* numba checks a cached kernel against its own module's source only: a kernel that
  calls a kernel of another module (every caller of :mod:`qprover.physics`) keeps its
  cached machine code when only the callee changes. After editing a shared kernel,
  drop the caches (``make clean-cache``); a fresh checkout has none.
* ``NUMBA_DISABLE_JIT=1`` in the environment runs every kernel interpreted (slow,
  for debugging and line coverage). Checked: the simulator, stack, trajectory,
  allocation, compiled-core and golden regression tests pass that way too.
* :func:`entry_point` gives the hot loop's call sites a kernel's compiled entry for
  one fixed set of argument types, which skips numba's dispatch (the typing of every
  argument on every call). ``QPROVER_DISPATCH=1`` in the environment turns it off: every
  call then goes through the dispatcher (the test of their equality uses it).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from enum import IntEnum
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["Layout", "entry_point", "jit", "monotonic_s", "put"]

F = TypeVar("F", bound=Callable[..., Any])


def jit(func: F) -> F:
    """Compile ``func`` in nopython mode, cached on disk, without fastmath."""
    return cast(F, numba.njit(cache=True, fastmath=False, nogil=True)(func))


#: libc's ``clock_gettime(clk_id, struct timespec *)``, bound by name when a kernel that
#: calls it is compiled or loaded from the cache (the pointer passes as an integer).
_clock_gettime: Any = numba.types.ExternalFunction(
    "clock_gettime", numba.types.int32(numba.types.int32, numba.types.intp))
#: ``CLOCK_MONOTONIC``, the clock of Python's ``time.perf_counter`` on Linux.
_CLOCK_MONOTONIC = 1


@jit
def put(row: NDArray[np.float64], start: int, values: tuple[float, ...]) -> None:
    """``row[start + j] = values[j]`` for each value of the tuple ``values`` (a kernel's
    record written in one line, in the order of its layout)."""
    for j in range(len(values)):
        row[start + j] = values[j]


@jit
def monotonic_s(ts: NDArray[np.int64]) -> float:
    """The monotonic clock [s] inside a kernel: ``time.perf_counter``'s clock on Linux.

    ``ts`` is a C-contiguous (2,) int64 scratch array (a ``struct timespec``: seconds,
    nanoseconds), owned by the caller so that the kernel allocates nothing. Under
    ``NUMBA_DISABLE_JIT`` it reads ``time.perf_counter`` instead.
    """
    _clock_gettime(_CLOCK_MONOTONIC, ts.ctypes.data)
    return float(ts[0]) + 1e-9 * float(ts[1])


if getattr(numba.config, "DISABLE_JIT", False):  # pragma: no cover - the interpreted debugging mode
    import time as _time

    def monotonic_s(ts: NDArray[np.int64]) -> float:
        """``time.perf_counter`` (the interpreted form of the compiled clock)."""
        return _time.perf_counter()


#: Whether :func:`entry_point` returns compiled entries (``QPROVER_DISPATCH=1``: no).
FAST_ENTRY = os.environ.get("QPROVER_DISPATCH", "") != "1"


def entry_point(kernel: F, *example: Any) -> F:
    """``kernel``'s compiled entry for the numba types of the ``example`` arguments.

    numba's dispatcher types every argument of every call to choose a compiled version
    (about 0.3 us for a kernel of a dozen arguments). A call site whose argument types
    never change can call the entry of its version directly: this compiles the version
    now (or loads it from the cache) and returns that callable.

    The caller must pass arguments of the example's types on every call. A wrong type
    raises TypeError. An array that is not C-contiguous is **not** detected: the entry
    reads it as contiguous. So use it only with arrays the caller owns, or checks, as C-contiguous
    float64. With ``QPROVER_DISPATCH=1``, under ``NUMBA_DISABLE_JIT`` or when numba has no
    such entry, returns ``kernel`` itself (the dispatcher).

    Parameters
    ----------
    kernel : callable
        A :func:`jit` kernel.
    *example
        Arguments of the types of every later call.
    """
    compile_ = getattr(kernel, "compile", None)
    if not FAST_ENTRY or compile_ is None:
        return kernel
    try:
        entry = compile_(tuple(numba.typeof(a) for a in example))
    except Exception:  # an internal API: the dispatcher always works
        return kernel
    return cast(F, entry) if callable(entry) else kernel


class Layout(IntEnum):
    """The named rows of a flat float64 array that a kernel reads and a builder fills.

    A kernel indexes ``prm[MyLayout.DT]`` (numba compiles an ``IntEnum`` member to a
    constant); the builder calls ``MyLayout.pack(dt=..., ...)`` with one keyword per
    member (the member's name in lower case), so both sides name every row and a missing
    or unknown row is an error rather than a silent shift.
    """

    @classmethod
    def pack(cls, **values: float) -> NDArray[np.float64]:
        """The array of the layout's rows from one keyword per member (lower-case name).

        Raises
        ------
        TypeError
            When a row is missing or a keyword names no row.
        """
        names = {m.name.lower(): m for m in cls}
        missing = sorted(set(names) - set(values))
        unknown = sorted(set(values) - set(names))
        if missing or unknown:
            raise TypeError(
                f"{cls.__name__}.pack: missing rows {missing}, unknown rows {unknown}")
        out = np.empty(len(cls))
        for name, member in names.items():
            out[member] = float(values[name])
        return out
