"""Small validators shared by the parameter dataclasses.

Each raises :class:`qprover.errors.ParameterError` with a message that names the field,
the value and the allowed range, e.g. ``Soil.phi = 2.0 is out of range: expected
0 < phi < pi/2 [rad]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError
from .registry import did_you_mean

__all__ = [
    "as_finite_array",
    "check_choice",
    "check_fields",
    "check_finite",
    "check_instance",
    "check_range",
    "four",
    "options_table",
    "replace_fields",
]


#: Values that ``float()`` would turn into a number but that are not one: text
#: (``"1.0"``) and booleans (``True`` is 1.0). A quoted number in a scenario file or a
#: flag given for a number is refused, not converted silently.
_NOT_REAL = (str, bytes, bytearray, bool, np.bool_)


def check_finite(owner: str, name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise if it is not a finite real number.

    A real number is anything ``float()`` converts (Python and numpy numbers) except
    text and booleans: ``"1.0"`` and ``True`` are refused rather than read as numbers.
    """
    try:
        if isinstance(value, _NOT_REAL):
            raise TypeError
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{owner}.{name} = {value!r} is not a real number: expected a finite float"
        ) from None
    if not math.isfinite(x):
        raise ParameterError(f"{owner}.{name} = {value!r} is not finite: expected a finite float")
    return x


def check_instance(owner: str, name: str, value: Any, cls: type, expected: str) -> None:
    """Raise unless ``value`` is a ``cls`` (``expected`` names it in the message)."""
    if not isinstance(value, cls):
        raise ParameterError(f"{owner}.{name} = {value!r}: expected {expected}")


def check_choice(owner: str, name: str, value: Any, choices: Sequence[str],
                 expected: str | None = None) -> str:
    """``value`` when it is one of the strings ``choices`` (a mode, a law, a model).

    Raises
    ------
    ParameterError
        Naming ``<owner>.<name>``, the value and ``expected`` (default: ``one of
        <choices>``), with the closest choice for a misspelt one. Anything but a string
        is refused, a list or a table too (it cannot even be looked up in a dict).
    """
    if isinstance(value, str) and value in choices:
        return value
    hint = did_you_mean(value, choices) if isinstance(value, str) else ""
    raise ParameterError(f"{owner}.{name} = {value!r}{hint}: expected "
                         f"{expected or f'one of {choices}'}")


def options_table(owner: str, name: str, value: Any) -> dict[str, Any]:
    """A table of options given to a part (``allocator_options``, say) as a new dict:
    ``{}`` for None.

    Raises
    ------
    ParameterError
        When ``value`` is neither a mapping nor None.
    """
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ParameterError(f"{owner}.{name} = {value!r}: expected a dict of options "
                             "(or None)")
    return dict(value)


def check_range(
    owner: str,
    name: str,
    value: Any,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    unit: str = "",
) -> float:
    """Check that ``value`` is finite and inside the stated open/closed bounds."""
    x = check_finite(owner, name, value)
    ok = True
    parts = []
    if gt is not None:
        ok &= x > gt
        parts.append(f"{name} > {gt:g}")
    if ge is not None:
        ok &= x >= ge
        parts.append(f"{name} >= {ge:g}")
    if lt is not None:
        ok &= x < lt
        parts.append(f"{name} < {lt:g}")
    if le is not None:
        ok &= x <= le
        parts.append(f"{name} <= {le:g}")
    if not ok:
        u = f" [{unit}]" if unit else ""
        raise ParameterError(
            f"{owner}.{name} = {value!r} is out of range: expected {' and '.join(parts)}{u}"
        )
    return x


def _real_array(value: Any) -> NDArray[np.float64] | None:
    """``value`` as a float64 array (its own shape; no copy of one already) when it holds
    numbers only (integers or floats); None for text, booleans, None, objects or a
    ragged list (numpy would read ``"1.0"`` and ``True`` as numbers)."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):  # a ragged list
        return None
    return np.asarray(raw, dtype=np.float64) if raw.dtype.kind in "iuf" else None


def as_finite_array(name: str, value: Any) -> np.ndarray:
    """Return ``value`` as a float ndarray, or raise if it is not real numbers (text,
    booleans, None, a ragged list) or any element is NaN or infinite."""
    arr = _real_array(value)
    if arr is None:
        raise ParameterError(f"{name} = {value!r}: expected real numbers")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} = {value!r} contains NaN or inf: expected finite values")
    return arr


_NDARRAY = np.ndarray
_F64 = np.dtype(np.float64)


def four(x: object, what: str) -> NDArray[np.float64]:
    """``x`` as a C-contiguous (4,) float64 array (no copy when it already is one), for a
    kernel.

    Such an array passes as it is (the hot path); anything else, a strided view included,
    is converted and must then be four finite numbers (so ``None`` does not become a
    silent NaN, nor text or booleans numbers).

    Raises
    ------
    ParameterError
        When ``x`` is not four real numbers; the message names ``what``.
    """
    if (type(x) is _NDARRAY and x.dtype is _F64 and x.shape == (4,)  # type: ignore[attr-defined]
            and x.flags.c_contiguous):  # type: ignore[attr-defined]
        return x  # type: ignore[return-value]
    a = _real_array(x)
    if a is not None:
        a = np.ascontiguousarray(a)
    if a is None or a.shape != (4,) or not np.isfinite(a).all():
        raise ParameterError(f"{what} = {x!r}: expected 4 finite real numbers")
    return a


#: How the fields of a parameter dataclass are checked: field name -> the keywords of
#: :func:`check_range` (bounds and unit).
FieldSpec = dict[str, dict[str, Any]]


def check_fields(obj: Any, spec: FieldSpec) -> None:
    """Check the fields named in ``spec`` of the frozen dataclass ``obj`` with
    :func:`check_range` and store each back as a float (for ``__post_init__``).

    Raises
    ------
    ParameterError
        Naming ``<Owner>.<field>``, the value and the expected range.
    """
    owner = type(obj).__name__
    for name, kw in spec.items():
        object.__setattr__(obj, name, check_range(owner, name, getattr(obj, name), **kw))


def replace_fields(obj: Any, changes: dict[str, Any]) -> Any:
    """A copy of the frozen dataclass ``obj`` with ``changes`` applied, validated again by
    its constructor. An unknown field raises ParameterError naming it and the fields."""
    import dataclasses

    names = [f.name for f in dataclasses.fields(obj)]
    unknown = sorted(set(changes) - set(names))
    if unknown:
        raise ParameterError(
            f"{type(obj).__name__} has no field(s) {unknown}: expected one of {names}")
    values = {n: getattr(obj, n) for n in names}
    values.update(changes)
    return type(obj)(**values)
