"""A straight line from the origin."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ._params import FieldSpec, SpeedLawParams
from .path import Path, PathBuilder
from .reference import ParametricReference

__all__ = ["StraightLine", "StraightLineParams"]


@dataclass(frozen=True)
class StraightLineParams(SpeedLawParams):
    """A straight line from the origin (speed fields: :class:`SpeedLawParams`).

    Parameters
    ----------
    length : float
        Length of the line [m].
    heading : float
        Direction of the line [rad], counter-clockwise from x.
    """

    length: float = 20.0
    heading: float = 0.0

    FIELDS: ClassVar[FieldSpec] = {
        "length": dict(gt=0.0, unit="m"),
        "heading": dict(gt=-10.0, lt=10.0, unit="rad"),
    }


class StraightLine(ParametricReference[StraightLineParams]):
    """A straight-line reference (keywords: the fields of :class:`StraightLineParams`)."""

    PARAMS = StraightLineParams
    NAME = "straight"

    def build_path(self, p: StraightLineParams) -> Path:
        """One straight of ``length`` at ``heading``."""
        return PathBuilder(psi0=p.heading).straight(p.length).build()
