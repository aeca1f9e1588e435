"""A figure-eight: two circles joined by two straights that cross at the origin.

The circles, of radius r, are centred at (+c, 0) and (-c, 0) with c > r. The path
starts at the origin on the straight at heading ``alpha = asin(r / c)``, goes
``L = sqrt(c^2 - r^2)`` to its tangent point on the right circle, turns clockwise by
``pi + 2 alpha`` round it, runs ``2 L`` back through the origin (the crossing, at
heading ``pi - alpha``) to the left circle, turns counter-clockwise by ``pi + 2 alpha``
and comes back to the origin along the first straight: a closed, C1 loop (the curvature
steps between 0 and +-1/r at the tangent points). ``laps`` repeats it.

The path crosses itself at the origin, at ``s = 0``, ``s = lap / 2`` and every half lap:
a global nearest-point projection is ambiguous there, the local projector
(:class:`~qprover.trajectory.projection.LocalProjector`) is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..errors import ParameterError
from ._params import FieldSpec, SpeedLawParams
from .path import Path, PathBuilder
from .reference import ParametricReference

__all__ = ["FigureEight", "FigureEightParams"]


@dataclass(frozen=True)
class FigureEightParams(SpeedLawParams):
    """A figure-eight (speed fields: :class:`SpeedLawParams`).

    Parameters
    ----------
    radius : float
        Radius r of both circles [m], ``r >= 0.5``.
    centre_distance : float
        Distance c from the crossing to each circle's centre [m], ``c > r``.
    laps : int
        Number of full figure-eights, 1 to 100.
    """

    radius: float = 1.5
    centre_distance: float = 3.0
    laps: int = 1

    FIELDS: ClassVar[FieldSpec] = {
        "radius": dict(ge=0.5, unit="m"),
        "centre_distance": dict(gt=0.0, unit="m"),
    }

    def check(self) -> None:
        """Check ``centre_distance > radius`` and ``laps``."""
        if self.centre_distance <= self.radius * (1.0 + 1e-6):
            raise ParameterError(
                f"FigureEightParams.centre_distance = {self.centre_distance!r} m: expected "
                f"centre_distance > radius = {self.radius!r} m"
            )
        if not isinstance(self.laps, int) or isinstance(self.laps, bool) or not (
            1 <= self.laps <= 100
        ):
            raise ParameterError(
                f"FigureEightParams.laps = {self.laps!r}: expected an integer 1 <= laps <= 100"
            )

    @property
    def alpha(self) -> float:
        """Heading of the first straight at the crossing [rad]."""
        return math.asin(self.radius / self.centre_distance)

    @property
    def straight_length(self) -> float:
        """Distance L from the crossing to a tangent point [m]."""
        return math.sqrt(self.centre_distance**2 - self.radius**2)

    @property
    def lap_length(self) -> float:
        """Arc length of one figure-eight [m]."""
        return 4.0 * self.straight_length + 2.0 * (math.pi + 2.0 * self.alpha) * self.radius


class FigureEight(ParametricReference[FigureEightParams]):
    """A figure-eight reference (keywords: the fields of :class:`FigureEightParams`)."""

    PARAMS = FigureEightParams
    NAME = "figure-eight"

    def build_path(self, p: FigureEightParams) -> Path:
        """The straights and circles of ``laps`` figure-eights (module doc)."""
        L = p.straight_length
        turn = math.pi + 2.0 * p.alpha
        b = PathBuilder(psi0=p.alpha).straight(L)
        for lap in range(p.laps):
            b.arc_angle(-turn, p.radius).straight(2.0 * L).arc_angle(turn, p.radius)
            b.straight(2.0 * L if lap < p.laps - 1 else L)
        return b.build()
