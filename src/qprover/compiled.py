"""The compiled core's decorator: numba's ``njit``, one set of options for the project.

The hot loops (the plant's wheel law, the controller's per-wheel layer) are written
as plain-float Python functions decorated with :func:`jit`. numba compiles each on
its first call and caches the machine code on disk (where: below), so a fresh process
pays only the cache load after the first run (``docs/results.md``, *Speed*).

* ``fastmath`` is off: the kernels follow IEEE arithmetic in the order written, as
  the interpreted functions do, and ``tests/test_compiled_core.py`` checks that each
  compiled kernel returns the same values as its interpreted form (``kernel.py_func``).
* numba checks a cached kernel against its own module's source only: a kernel that
  calls a kernel of another module (every caller of :mod:`qprover.physics`) would keep
  its cached machine code when only the callee changed, and a module constant is
  frozen into the code that reads it. :func:`jit` therefore keys the cache on the
  sources: each kernel's cache lives in a folder named by a hash of every ``.py`` file
  of ``qprover`` and of the kernel's own top-level package (or module)
  (:func:`source_fingerprint`). The folder is under the first writable one of
  ``NUMBA_CACHE_DIR`` (when set), ``<package>/__pycache__/numba/`` and the user's
  cache, ``$XDG_CACHE_HOME/qprover/numba`` (default ``~/.cache``), so that an install
  the user cannot write to keeps the keying; with none writable the kernels compile
  in every process, with one warning per package. An edit anywhere in those sources
  starts a new folder (one recompilation); ``make clean-cache`` removes the old in-tree
  ones.
* ``NUMBA_DISABLE_JIT=1`` in the environment runs every kernel interpreted (slow,
  for debugging and line coverage). Checked: the simulator, stack, trajectory,
  allocation, compiled-core and golden regression tests pass that way too.
* :func:`entry_point` gives the hot loop's call sites a kernel's compiled entry for
  one fixed set of argument types, which skips numba's dispatch (the typing of every
  argument on every call). ``QPROVER_DISPATCH=1`` in the environment turns it off: every
  call then goes through the dispatcher (the test of their equality uses it).
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
import warnings
from collections.abc import Callable
from enum import IntEnum
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Layout", "cache_folders", "entry_point", "jit", "monotonic_s", "put", "source_fingerprint",
]

F = TypeVar("F", bound=Callable[..., Any])


#: numba's configuration (its options are set at run time: typed as Any).
_NUMBA_CONFIG: Any = numba.config
#: ``NUMBA_CACHE_DIR`` as numba read it at import (empty: none set).
_USER_CACHE_DIR: str = _NUMBA_CONFIG.CACHE_DIR
_QPROVER_DIR = Path(__file__).resolve().parent


def _own_sources(module: str) -> Path:
    """The folder of ``module``'s top-level package, or the module's file if it is in
    none (a script or a test module)."""
    top = sys.modules.get(module.partition(".")[0])
    path = getattr(top, "__file__", None)
    if path and hasattr(top, "__path__"):
        return Path(path).resolve().parent
    own = getattr(sys.modules.get(module), "__file__", None)
    return Path(own).resolve() if own else _QPROVER_DIR


@functools.cache
def source_fingerprint(*sources: Path) -> str:
    """A hash [hex, 16 digits] of the path and bytes of every ``.py`` file of ``sources``.

    Parameters
    ----------
    *sources : Path
        Source folders (every ``.py`` file below them) or files: ``qprover``'s folder and
        a kernel's own package (or module).

    Returns
    -------
    str
        Changes whenever a file is edited, added, removed or renamed; computed once per
        process and set of sources.
    """
    h = hashlib.sha1()
    for src in sorted(set(sources)):
        root = src if src.is_dir() else src.parent
        for f in sorted(src.rglob("*.py")) if src.is_dir() else [src]:
            h.update(str(f.relative_to(root)).encode())
            h.update(b"\0")
            h.update(f.read_bytes())
            h.update(b"\0")
    return h.hexdigest()[:16]


@functools.cache
def _writable(folder: Path) -> bool:
    """Whether ``folder`` could hold the cache: its nearest existing part is a folder
    the process may write to (numba makes the rest; this writes nothing)."""
    part = folder
    while not part.exists() and part != part.parent:
        part = part.parent
    return part.is_dir() and os.access(part, os.W_OK | os.X_OK)


def _user_cache() -> Path | None:
    """``$XDG_CACHE_HOME/qprover/numba`` (default ``~/.cache``); None without a home."""
    xdg = os.environ.get("XDG_CACHE_HOME")
    try:
        root = Path(xdg) if xdg else Path.home() / ".cache"
    except RuntimeError:  # no HOME and no passwd entry
        return None
    return root / "qprover" / "numba"


def cache_folders(module: str) -> list[Path]:
    """The folders, in order of preference, under which ``module``'s kernels may cache.

    ``NUMBA_CACHE_DIR`` when set, then ``<package>/__pycache__/numba`` of the module's
    top-level package (or of its own folder), then the user's cache (module
    docstring).
    """
    own = _own_sources(module)
    pkg = own if own.is_dir() else own.parent
    found = [Path(_USER_CACHE_DIR)] if _USER_CACHE_DIR else []
    found.append(pkg / "__pycache__" / "numba")
    user = _user_cache()
    return found + ([user] if user is not None else [])


#: The packages (or modules) already warned of compiling without a cache.
_warned_no_cache: set[Path] = set()


def _cache_dir(func: Callable[..., Any]) -> str | None:
    """The cache folder of ``func``: under the first writable one of
    :func:`cache_folders`, named by the sources' fingerprint. None for a function with
    no source file (nothing to check a cache against) and where no folder is writable
    (then with one ``RuntimeWarning`` per package)."""
    source = func.__code__.co_filename
    if not (os.path.exists(source) or source.startswith("<ipython-")):
        return None
    folders = cache_folders(func.__module__)
    own = _own_sources(func.__module__)
    base = next((f for f in folders if _writable(f)), None)
    if base is not None:
        return str(base / source_fingerprint(_QPROVER_DIR, own))
    if own not in _warned_no_cache:
        _warned_no_cache.add(own)
        warnings.warn(f"qprover: no writable folder for the kernels' cache (tried "
                      f"{', '.join(map(str, folders))}): they are compiled in every "
                      "process", RuntimeWarning, stacklevel=3)
    return None


def jit(func: F) -> F:
    """Compile ``func`` in nopython mode, cached on disk, without fastmath.

    The cache folder is keyed on the sources (module docstring): numba reads
    ``numba.config.CACHE_DIR`` when the dispatcher is made, so it is set for that call
    alone and restored. Where no cache folder is writable the kernel is compiled
    without a cache (each process compiles it), with one ``RuntimeWarning`` per package.
    A function with no source file (``python -c``, ``exec``) is compiled without a cache
    too, silently: there is no file to check a cache against (numba alone raises
    "cannot cache function"). A notebook's cell is cached by numba's own IPython cache.
    """
    folder = _cache_dir(func)
    saved = _NUMBA_CONFIG.CACHE_DIR
    _NUMBA_CONFIG.CACHE_DIR = folder or saved
    try:
        return cast(F, numba.njit(cache=folder is not None, fastmath=False, nogil=True)(func))
    finally:
        _NUMBA_CONFIG.CACHE_DIR = saved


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
    (what skipping it saves in closed loop: ``docs/results.md``, *Compiled entry
    points*). A call site whose argument types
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
