"""An S-curve: a left bend then a right bend of the same radius and angle.

Each bend is a clothoid from curvature 0 to +-1/radius, an arc and a clothoid back to
0; a straight of ``middle`` [m] may separate the bends (``middle = 0`` joins them with
back-to-back clothoids, through zero curvature). Curvature is continuous throughout.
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

__all__ = ["SCurve", "SCurveParams"]


@dataclass(frozen=True)
class SCurveParams:
    """An S-curve.

    Parameters
    ----------
    cruise_speed : float
        Cruise speed [m/s].
    accel : float
        Acceleration from rest [m/s^2].
    radius : float
        Radius of both arcs [m].
    angle : float
        Turn of each bend [rad], ``clothoid_length / radius < angle <= pi``.
    clothoid_length : float
        Length of each of the four clothoids [m].
    lead_in, middle, run_out : float
        Straights before, between and after the bends [m] (``middle`` may be 0).
    """

    cruise_speed: float = 1.0
    accel: float = 1.0
    radius: float = 1.5
    angle: float = math.pi / 2
    clothoid_length: float = 0.5
    lead_in: float = 3.0
    middle: float = 0.0
    run_out: float = 5.0

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                **SPEED_FIELDS,
                "radius": dict(gt=0.0, unit="m"),
                "angle": dict(gt=0.0, le=math.pi, unit="rad"),
                "clothoid_length": dict(gt=0.0, unit="m"),
                "lead_in": dict(gt=0.0, unit="m"),
                "middle": dict(ge=0.0, unit="m"),
                "run_out": dict(gt=0.0, unit="m"),
            },
        )
        if self.clothoid_length / self.radius >= self.angle:
            raise ParameterError(
                f"SCurveParams.angle = {self.angle!r} rad is too small for the clothoids: "
                f"expected angle > clothoid_length / radius = "
                f"{self.clothoid_length / self.radius:.6g} rad"
            )


class SCurve(PathReference):
    """An S-curve reference (left bend first).

    Parameters
    ----------
    **params
        Fields of :class:`SCurveParams`.
    """

    def __init__(self, **params: Any) -> None:
        self.params = make_params(SCurveParams, params)
        p = self.params
        k = 1.0 / p.radius
        arc_len = (p.angle - p.clothoid_length / p.radius) * p.radius
        b = PathBuilder().straight(p.lead_in)
        b.clothoid(p.clothoid_length, k).arc(arc_len, k).clothoid(p.clothoid_length, 0.0)
        if p.middle > 0.0:
            b.straight(p.middle)
        b.clothoid(p.clothoid_length, -k).arc(arc_len, -k).clothoid(p.clothoid_length, 0.0)
        path = b.straight(p.run_out).build()
        super().__init__(path, SpeedProfile(p.cruise_speed, p.accel), "s-curve")
