"""qprover: model-based control of skid-steering rovers on soft soil."""

from __future__ import annotations


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("qprover")
    except PackageNotFoundError:  # a source tree on sys.path, not installed
        return "0+unknown"


__version__: str = _version()

__all__ = ["__version__"]
