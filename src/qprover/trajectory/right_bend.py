"""The paper's manoeuvre (Section IV): a right bend at 1.7 m/s after a constant-rate
acceleration, with a minimum radius of curvature of 0.54 m.

The paper gives only the cruise speed and the minimum radius. The project fixes the
rest (``docs/control.md``, *Reference paths*; close to the manoeuvre of an independent
re-implementation of the stack: 1 m/s^2 to 1.7 m/s, 0.3 m clothoids, >= 4 s of straight):

* acceleration from rest at 1 m/s^2 to 1.7 m/s (1.7 s, 1.445 m);
* a 2.0 m straight lead-in, so the rover cruises for 0.33 s before the bend;
* a 0.3 m clothoid from curvature 0 to -1/0.54 m^-1 (turning right), a 0.54 m-radius
  arc, and a 0.3 m clothoid back to 0, turning right by 90 deg in all: each clothoid
  turns by 0.278 rad, the arc by the remaining 1.015 rad (0.548 m of arc);
* an 8 m straight run-out: 4.7 s at 1.7 m/s, more than 4 s, so
  a divergence that appears seconds after the bend is inside the run.

The path starts at the origin heading along +x and ends heading along -y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ._params import FieldSpec, SpeedLawParams, check_clothoid_turn
from .path import Path, PathBuilder
from .reference import ParametricReference

__all__ = ["RightBend", "RightBendParams"]


@dataclass(frozen=True)
class RightBendParams(SpeedLawParams):
    """Geometry and speed law of the right bend (defaults: the paper's manoeuvre).

    Parameters
    ----------
    cruise_speed : float
        Cruise speed [m/s]: the paper's 1.7 m/s (``accel`` as in :class:`SpeedLawParams`).
    lead_in : float
        Straight before the bend [m].
    clothoid_length : float
        Length of each of the two clothoids [m] (0 gives a pure arc with curvature steps).
    radius : float
        Minimum radius of curvature, that of the arc [m].
    angle : float
        Total turn to the right [rad], ``clothoid_length / radius < angle < 2 pi``.
    run_out : float
        Straight after the bend [m].
    """

    cruise_speed: float = 1.7
    lead_in: float = 2.0
    clothoid_length: float = 0.3
    radius: float = 0.54
    angle: float = math.pi / 2
    run_out: float = 8.0

    FIELDS: ClassVar[FieldSpec] = {
        "lead_in": dict(gt=0.0, unit="m"),
        "clothoid_length": dict(ge=0.0, unit="m"),
        "radius": dict(gt=0.0, unit="m"),
        "angle": dict(gt=0.0, lt=2.0 * math.pi, unit="rad"),
        "run_out": dict(gt=0.0, unit="m"),
    }

    def check(self) -> None:
        """Check that the bend turns by more than its clothoids."""
        check_clothoid_turn(self)


def right_bend_path(p: RightBendParams) -> Path:
    """The path of a right bend: straight, clothoid, arc, clothoid, straight."""
    k = -1.0 / p.radius  # turning right: negative curvature
    arc_angle = p.angle - p.clothoid_length / p.radius  # heading left for the arc [rad]
    b = PathBuilder().straight(p.lead_in)
    if p.clothoid_length > 0.0:
        b.clothoid(p.clothoid_length, k)
    b.arc(arc_angle * p.radius, k)
    if p.clothoid_length > 0.0:
        b.clothoid(p.clothoid_length, 0.0)
    return b.straight(p.run_out).build()


class RightBend(ParametricReference[RightBendParams]):
    """The right-bend reference (keywords: the fields of :class:`RightBendParams`);
    :meth:`paper` is the paper's manoeuvre."""

    PARAMS = RightBendParams
    NAME = "right-bend"

    def build_path(self, p: RightBendParams) -> Path:
        """:func:`right_bend_path`."""
        return right_bend_path(p)

    @classmethod
    def paper(cls) -> RightBend:
        """The paper's manoeuvre with the project's documented choices (module doc)."""
        return cls()
