"""The optional parts of the install, and the error that names the extra to install.

``pip install qprover`` gives the controller library alone (numpy, scipy, osqp, numba).
The rest comes in extras (``pyproject.toml``):

* ``qprover[slip-loop]``: :mod:`qprover.slip_loop` (python-control);
* ``qprover[sim]``: ``planar_sim`` and the ``qprover`` command line (pymunk 7, pandas,
  pyarrow, matplotlib, typer, rich, pydantic, python-control);
* ``qprover[sweep]``: the stability map on dask.distributed;
* ``qprover[solvers]``: the qpsolvers and cvxpy allocation back ends;
* ``qprover[all]``: everything.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Iterable
from types import ModuleType

from .errors import QproverError

__all__ = ["EXTRAS", "MissingExtraError", "install_hint", "missing", "require", "require_all"]

#: Import names that each extra provides.
EXTRAS: dict[str, tuple[str, ...]] = {
    "slip-loop": ("control", "matplotlib"),
    "sim": ("pymunk", "pandas", "pyarrow", "matplotlib", "typer", "rich", "pydantic",
            "control"),
    "sweep": ("dask", "distributed"),
    "solvers": ("qpsolvers", "daqp", "quadprog", "cvxpy"),
}


class MissingExtraError(QproverError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


def install_hint(extra: str) -> str:
    """``pip install "qprover[<extra>]"``."""
    return f'pip install "qprover[{extra}]"'


def missing(modules: Iterable[str]) -> list[str]:
    """The names of ``modules`` that cannot be imported (checked without importing)."""
    out = []
    for m in modules:
        try:
            found = importlib.util.find_spec(m) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            out.append(m)
    return out


def require_all(extra: str, what: str, modules: Iterable[str] | None = None) -> None:
    """Raise :class:`MissingExtraError` unless every module of ``extra`` is installed.

    Parameters
    ----------
    extra : str
        The extra's name (a key of :data:`EXTRAS`).
    what : str
        What needs it, for the message (``"planar_sim (the simulator)"``).
    modules : iterable of str, optional
        The modules to check; default those of the extra.
    """
    absent = missing(EXTRAS[extra] if modules is None else modules)
    if absent:
        raise MissingExtraError(
            f"{what} needs {', '.join(absent)}, which {'is' if len(absent) == 1 else 'are'} "
            f"not installed: {install_hint(extra)}")


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import ``module`` or raise :class:`MissingExtraError` naming ``extra``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{what} needs {module}, which is not installed ({exc}): "
            f"{install_hint(extra)}") from exc
