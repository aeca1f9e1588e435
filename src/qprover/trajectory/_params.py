"""Shared helpers of the path families: keyword validation and the common speed fields."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, TypeVar

from ..errors import ParameterError
from ..validation import check_range

T = TypeVar("T")


def make_params(cls: type[T], options: dict[str, Any]) -> T:
    """Build the frozen parameter dataclass ``cls`` from keywords, naming unknown ones."""
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(options) - set(names))
    if unknown:
        raise ParameterError(
            f"{cls.__name__} has no parameter(s) {unknown}: expected some of {names}"
        )
    return cls(**options)


def check_fields(obj: Any, spec: dict[str, dict[str, Any]]) -> None:
    """Validate and normalise (to float) the fields of a frozen dataclass in place."""
    owner = type(obj).__name__
    for name, kw in spec.items():
        value = check_range(owner, name, getattr(obj, name), **kw)
        object.__setattr__(obj, name, value)


#: Validation of the two speed-law fields every family has.
SPEED_FIELDS: dict[str, dict[str, Any]] = {
    "cruise_speed": dict(gt=0.0, le=50.0, unit="m/s"),
    "accel": dict(gt=0.0, le=100.0, unit="m/s^2"),
}
