"""A lane change: a lateral offset made with four clothoids, between two straights.

The curvature goes 0 -> +k -> 0 -> -k -> 0 through four clothoids of length
``transition / 4`` each, so the curvature is continuous, the heading is a symmetric
bump that peaks at ``k transition / 4`` halfway, and the path ends parallel to its start,
``offset`` to the left (a negative offset moves right). The peak curvature k is solved
for the requested offset (one-dimensional root finding on an exact quadrature of the
heading law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.optimize import brentq

from ..errors import ParameterError
from ._params import FieldSpec, SpeedLawParams
from .path import Path, PathBuilder
from .reference import ParametricReference

__all__ = ["LaneChange", "LaneChangeParams"]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(40)


def _lateral_offset(k: float, L4: float) -> float:
    """Lateral offset [m] of the four-clothoid manoeuvre with peak curvature k [1/m]."""
    # First quarter: psi = k u^2 / (2 L4); second: psi = k L4 - k (2 L4 - u)^2 / (2 L4).
    # The heading bump is symmetric about 2 L4, so the offset is twice the first half.
    u = 0.5 * L4 * (_GL_X + 1.0)
    w = 0.5 * L4 * _GL_W
    q1 = np.sum(w * np.sin(k * u * u / (2.0 * L4)))
    q2 = np.sum(w * np.sin(k * L4 - k * (L4 - u) ** 2 / (2.0 * L4)))
    return float(2.0 * (q1 + q2))


@dataclass(frozen=True)
class LaneChangeParams(SpeedLawParams):
    """A lane change (speed fields: :class:`SpeedLawParams`).

    Parameters
    ----------
    offset : float
        Lateral offset [m], > 0 to the left; ``0 < |offset| < 0.6 transition``.
    lead_in : float
        Straight before the manoeuvre [m].
    transition : float
        Arc length of the manoeuvre itself [m].
    run_out : float
        Straight after it [m].
    """

    offset: float = 1.0
    lead_in: float = 3.0
    transition: float = 5.0
    run_out: float = 5.0

    FIELDS: ClassVar[FieldSpec] = {
        "offset": dict(gt=-1e3, lt=1e3, unit="m"),
        "lead_in": dict(gt=0.0, unit="m"),
        "transition": dict(gt=0.0, unit="m"),
        "run_out": dict(gt=0.0, unit="m"),
    }

    def check(self) -> None:
        """Check ``0 < |offset| < 0.6 transition``."""
        if not 0.0 < abs(self.offset) < 0.6 * self.transition:
            raise ParameterError(
                f"LaneChangeParams.offset = {self.offset!r} m: expected 0 < |offset| < "
                f"0.6 * transition = {0.6 * self.transition:g} m"
            )

    @property
    def peak_curvature(self) -> float:
        """Peak curvature k [1/m] of the manoeuvre (signed like the offset)."""
        L4 = self.transition / 4.0
        target = abs(self.offset)
        k_max = 0.5 * math.pi / L4  # heading peak of pi/2
        k = brentq(lambda kk: _lateral_offset(kk, L4) - target, 0.0, k_max, xtol=1e-15,
                   rtol=1e-15)
        return math.copysign(float(k), self.offset)


class LaneChange(ParametricReference[LaneChangeParams]):
    """A lane-change reference (keywords: the fields of :class:`LaneChangeParams`)."""

    PARAMS = LaneChangeParams
    NAME = "lane-change"

    def build_path(self, p: LaneChangeParams) -> Path:
        """Lead-in, the four clothoids and the run-out."""
        k = p.peak_curvature
        L4 = p.transition / 4.0
        return (
            PathBuilder()
            .straight(p.lead_in)
            .clothoid(L4, k)
            .clothoid(L4, 0.0)
            .clothoid(L4, -k)
            .clothoid(L4, 0.0)
            .straight(p.run_out)
            .build()
        )
