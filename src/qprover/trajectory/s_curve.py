"""An S-curve: a left bend then a right bend of the same radius and angle.

Each bend is a clothoid from curvature 0 to +-1/radius, an arc and a clothoid back to
0; a straight of ``middle`` [m] may separate the bends (``middle = 0`` joins them with
back-to-back clothoids, through zero curvature). Curvature is continuous throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ._params import FieldSpec, SpeedLawParams, check_clothoid_turn
from .path import Path, PathBuilder
from .reference import ParametricReference

__all__ = ["SCurve", "SCurveParams"]


@dataclass(frozen=True)
class SCurveParams(SpeedLawParams):
    """An S-curve (speed fields: :class:`SpeedLawParams`).

    Parameters
    ----------
    radius : float
        Radius of both arcs [m].
    angle : float
        Turn of each bend [rad], ``clothoid_length / radius < angle <= pi``.
    clothoid_length : float
        Length of each of the four clothoids [m].
    lead_in, middle, run_out : float
        Straights before, between and after the bends [m] (``middle`` may be 0).
    """

    radius: float = 1.5
    angle: float = math.pi / 2
    clothoid_length: float = 0.5
    lead_in: float = 3.0
    middle: float = 0.0
    run_out: float = 5.0

    FIELDS: ClassVar[FieldSpec] = {
        "radius": dict(gt=0.0, unit="m"),
        "angle": dict(gt=0.0, le=math.pi, unit="rad"),
        "clothoid_length": dict(gt=0.0, unit="m"),
        "lead_in": dict(gt=0.0, unit="m"),
        "middle": dict(ge=0.0, unit="m"),
        "run_out": dict(gt=0.0, unit="m"),
    }

    def check(self) -> None:
        """Check that each bend turns by more than its clothoids."""
        check_clothoid_turn(self)


class SCurve(ParametricReference[SCurveParams]):
    """An S-curve reference (left bend first) (keywords: the fields of :class:`SCurveParams`)."""

    PARAMS = SCurveParams
    NAME = "s-curve"

    def build_path(self, p: SCurveParams) -> Path:
        """Lead-in, the left bend, the middle straight, the right bend and the run-out."""
        k = 1.0 / p.radius
        arc_len = (p.angle - p.clothoid_length / p.radius) * p.radius
        b = PathBuilder().straight(p.lead_in)
        b.clothoid(p.clothoid_length, k).arc(arc_len, k).clothoid(p.clothoid_length, 0.0)
        if p.middle > 0.0:
            b.straight(p.middle)
        b.clothoid(p.clothoid_length, -k).arc(arc_len, -k).clothoid(p.clothoid_length, 0.0)
        return b.straight(p.run_out).build()
