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
from typing import Any

import numpy as np
from scipy.optimize import brentq

from ..errors import ParameterError
from ._params import SPEED_FIELDS, check_fields, make_params
from .path import PathBuilder
from .reference import PathReference
from .speed_profile import SpeedProfile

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
class LaneChangeParams:
    """A lane change.

    Parameters
    ----------
    cruise_speed : float
        Cruise speed [m/s].
    accel : float
        Acceleration from rest [m/s^2].
    offset : float
        Lateral offset [m], > 0 to the left; ``0 < |offset| < 0.6 transition``.
    lead_in : float
        Straight before the manoeuvre [m].
    transition : float
        Arc length of the manoeuvre itself [m].
    run_out : float
        Straight after it [m].
    """

    cruise_speed: float = 1.0
    accel: float = 1.0
    offset: float = 1.0
    lead_in: float = 3.0
    transition: float = 5.0
    run_out: float = 5.0

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                **SPEED_FIELDS,
                "offset": dict(gt=-1e3, lt=1e3, unit="m"),
                "lead_in": dict(gt=0.0, unit="m"),
                "transition": dict(gt=0.0, unit="m"),
                "run_out": dict(gt=0.0, unit="m"),
            },
        )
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


class LaneChange(PathReference):
    """A lane-change reference.

    Parameters
    ----------
    **params
        Fields of :class:`LaneChangeParams`.
    """

    def __init__(self, **params: Any) -> None:
        self.params = make_params(LaneChangeParams, params)
        p = self.params
        k = p.peak_curvature
        L4 = p.transition / 4.0
        path = (
            PathBuilder()
            .straight(p.lead_in)
            .clothoid(L4, k)
            .clothoid(L4, 0.0)
            .clothoid(L4, -k)
            .clothoid(L4, 0.0)
            .straight(p.run_out)
            .build()
        )
        super().__init__(path, SpeedProfile(p.cruise_speed, p.accel), "lane-change")
