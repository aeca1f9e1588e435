"""A straight line from the origin."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ._params import SPEED_FIELDS, check_fields, make_params
from .path import PathBuilder
from .reference import PathReference
from .speed_profile import SpeedProfile

__all__ = ["StraightLine", "StraightLineParams"]


@dataclass(frozen=True)
class StraightLineParams:
    """A straight line from the origin.

    Parameters
    ----------
    cruise_speed : float
        Cruise speed [m/s].
    accel : float
        Acceleration from rest [m/s^2].
    length : float
        Length of the line [m].
    heading : float
        Direction of the line [rad], counter-clockwise from x.
    """

    cruise_speed: float = 1.0
    accel: float = 1.0
    length: float = 20.0
    heading: float = 0.0

    def __post_init__(self) -> None:
        check_fields(
            self,
            {**SPEED_FIELDS, "length": dict(gt=0.0, unit="m"),
             "heading": dict(gt=-10.0, lt=10.0, unit="rad")},
        )


class StraightLine(PathReference):
    """A straight-line reference.

    Parameters
    ----------
    **params
        Fields of :class:`StraightLineParams`.
    """

    def __init__(self, **params: Any) -> None:
        self.params = make_params(StraightLineParams, params)
        p = self.params
        path = PathBuilder(psi0=p.heading).straight(p.length).build()
        super().__init__(path, SpeedProfile(p.cruise_speed, p.accel), "straight")
