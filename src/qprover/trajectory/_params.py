"""Shared helpers of the path families: keyword validation, the common speed fields and
the base of every family's parameter dataclass."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar, TypeVar

from ..errors import ParameterError
from ..registry import did_you_mean
from ..validation import FieldSpec, check_fields

T = TypeVar("T")


def make_params(cls: type[T], options: dict[str, Any]) -> T:
    """Build the frozen parameter dataclass ``cls`` from keywords, naming unknown ones."""
    names = [f.name for f in fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(options) - set(names))
    if unknown:
        said = ", ".join(f"{n!r}{did_you_mean(n, names)}" for n in unknown)
        raise ParameterError(f"{cls.__name__} has no parameter {said}: expected some of {names}")
    return cls(**options)


def check_clothoid_turn(obj: Any) -> None:
    """Check that a bend's ``angle`` [rad] exceeds the turn of its clothoids.

    ``obj`` has ``angle`` [rad], ``radius`` [m] and ``clothoid_length`` [m]; the two
    clothoids of a bend turn by ``clothoid_length / radius`` together, the arc by the
    rest, which must be positive.

    Raises
    ------
    ParameterError
        Naming ``<Owner>.angle``, its value and the bound.
    """
    if obj.clothoid_length / obj.radius >= obj.angle:
        raise ParameterError(
            f"{type(obj).__name__}.angle = {obj.angle!r} rad is too small for the clothoids: "
            f"expected angle > clothoid_length / radius = "
            f"{obj.clothoid_length / obj.radius:.6g} rad"
        )


#: Validation of the two speed-law fields every family has (and
#: :class:`~qprover.trajectory.speed_profile.SpeedProfile`'s).
SPEED_FIELDS: FieldSpec = {
    "cruise_speed": dict(gt=0.0, le=50.0, unit="m/s"),
    "accel": dict(gt=0.0, le=100.0, unit="m/s^2"),
}


@dataclass(frozen=True)
class SpeedLawParams:
    """The speed law every path family has: the base of the families' parameters.

    A family subclasses it (frozen), adds its geometry fields, lists their
    :func:`~qprover.validation.check_range` keywords in ``FIELDS`` and puts any check
    across fields in :meth:`check`; construction validates the speed fields, then
    ``FIELDS`` in order, then calls :meth:`check`.

    Parameters
    ----------
    cruise_speed : float
        Cruise speed [m/s].
    accel : float
        Acceleration from rest [m/s^2].
    """

    cruise_speed: float = 1.0
    accel: float = 1.0

    #: The family's own fields: name -> check_range keywords (bounds, unit).
    FIELDS: ClassVar[FieldSpec] = {}

    def __post_init__(self) -> None:
        check_fields(self, {**SPEED_FIELDS, **self.FIELDS})
        self.check()

    def check(self) -> None:
        """Checks across fields, after the field ranges (none by default).

        Raises
        ------
        ParameterError
            In a subclass, naming the field, its value and what was expected.
        """
