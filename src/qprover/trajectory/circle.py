"""A circle, run for a number of laps, starting from rest on the circle.

It starts at the origin heading along +x; the centre is at (0, radius) for a left
(counter-clockwise) circle and at (0, -radius) for a right one. The curvature steps
from 0 to +-1/radius at the start (the vehicle starts at rest, so that step asks for
no lateral acceleration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import ParameterError
from ._params import SPEED_FIELDS, check_fields, make_params
from .path import PathBuilder
from .reference import PathReference
from .speed_profile import SpeedProfile

__all__ = ["Circle", "CircleParams"]


@dataclass(frozen=True)
class CircleParams:
    """A circle.

    Parameters
    ----------
    cruise_speed : float
        Cruise speed [m/s].
    accel : float
        Acceleration from rest [m/s^2].
    radius : float
        Radius [m]; at least 0.5 m so that one lap is much longer than the projector's
        1.5 m look-ahead window.
    laps : float
        Number of laps (need not be an integer).
    direction : str
        ``"left"`` (counter-clockwise) or ``"right"``.
    """

    cruise_speed: float = 1.0
    accel: float = 1.0
    radius: float = 2.0
    laps: float = 2.0
    direction: str = "left"

    def __post_init__(self) -> None:
        check_fields(
            self,
            {**SPEED_FIELDS, "radius": dict(ge=0.5, unit="m"),
             "laps": dict(gt=0.0, le=1000.0, unit="-")},
        )
        if self.direction not in ("left", "right"):
            raise ParameterError(
                f"CircleParams.direction = {self.direction!r}: expected 'left' or 'right'"
            )


class Circle(PathReference):
    """A circular reference.

    Parameters
    ----------
    **params
        Fields of :class:`CircleParams`.
    """

    def __init__(self, **params: Any) -> None:
        self.params = make_params(CircleParams, params)
        p = self.params
        sign = 1.0 if p.direction == "left" else -1.0
        path = PathBuilder().arc(2.0 * math.pi * p.radius * p.laps, sign / p.radius).build()
        super().__init__(path, SpeedProfile(p.cruise_speed, p.accel), "circle")
