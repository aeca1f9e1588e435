"""A circle, run for a number of laps, starting from rest on the circle.

It starts at the origin heading along +x; the centre is at (0, radius) for a left
(counter-clockwise) circle and at (0, -radius) for a right one. The curvature steps
from 0 to +-1/radius at the start (the vehicle starts at rest, so that step asks for
no lateral acceleration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..errors import ParameterError
from ._params import FieldSpec, SpeedLawParams
from .path import Path, PathBuilder
from .reference import ParametricReference

__all__ = ["Circle", "CircleParams"]


@dataclass(frozen=True)
class CircleParams(SpeedLawParams):
    """A circle (speed fields: :class:`SpeedLawParams`).

    Parameters
    ----------
    radius : float
        Radius [m]; at least 0.5 m so that one lap is much longer than the projector's
        1.5 m look-ahead window.
    laps : float
        Number of laps (need not be an integer).
    direction : str
        ``"left"`` (counter-clockwise) or ``"right"``.
    """

    radius: float = 2.0
    laps: float = 2.0
    direction: str = "left"

    FIELDS: ClassVar[FieldSpec] = {
        "radius": dict(ge=0.5, unit="m"),
        "laps": dict(gt=0.0, le=1000.0, unit="-"),
    }

    def check(self) -> None:
        """Check ``direction``."""
        if self.direction not in ("left", "right"):
            raise ParameterError(
                f"CircleParams.direction = {self.direction!r}: expected 'left' or 'right'"
            )


class Circle(ParametricReference[CircleParams]):
    """A circular reference (keywords: the fields of :class:`CircleParams`)."""

    PARAMS = CircleParams
    NAME = "circle"

    def build_path(self, p: CircleParams) -> Path:
        """One arc of ``laps`` turns."""
        sign = 1.0 if p.direction == "left" else -1.0
        return PathBuilder().arc(2.0 * math.pi * p.radius * p.laps, sign / p.radius).build()
