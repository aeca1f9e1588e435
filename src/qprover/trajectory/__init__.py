"""Reference paths for the trajectory controller (Eqs. 8-12).

A reference is a path (a chain of straights, arcs and clothoids, parametrised by arc
length) with a time law (constant-rate acceleration from rest, then cruise) and a
local projector (robust on self-crossing paths). Build one by name::

    from qprover import trajectory
    ref = trajectory.get("right-bend")            # the paper's manoeuvre
    ref = trajectory.get("circle", radius=3.0, cruise_speed=1.2)
    p = ref.sample(2.0)                            # x*, y*, psi*, v*, curvature, s_arc
    proj = ref.project(x, y)                       # s_arc, d (> 0 left of the path)

Adding a path family is one module with a :class:`ParametricReference` subclass (its
parameter dataclass, its name and its path) and one line in :data:`REGISTRY`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..registry import Registry
from .base import Projection, Reference, ReferencePoint
from .circle import Circle, CircleParams
from .figure_eight import FigureEight, FigureEightParams
from .lane_change import LaneChange, LaneChangeParams
from .path import Path, PathBuilder
from .projection import LocalProjector
from .reference import ParametricReference, PathReference
from .right_bend import RightBend, RightBendParams
from .s_curve import SCurve, SCurveParams
from .speed_profile import SpeedProfile
from .straight import StraightLine, StraightLineParams

__all__ = [
    "REGISTRY",
    "Circle",
    "CircleParams",
    "FigureEight",
    "FigureEightParams",
    "LaneChange",
    "LaneChangeParams",
    "LocalProjector",
    "ParametricReference",
    "Path",
    "PathBuilder",
    "PathReference",
    "Projection",
    "Reference",
    "ReferencePoint",
    "RightBend",
    "RightBendParams",
    "SCurve",
    "SCurveParams",
    "SpeedProfile",
    "StraightLine",
    "StraightLineParams",
    "available",
    "get",
]

#: name -> factory(**params) returning a Reference.
REGISTRY: Registry[Callable[..., PathReference]] = Registry("reference", {
    "right-bend": RightBend,
    "straight": StraightLine,
    "circle": Circle,
    "lane-change": LaneChange,
    "s-curve": SCurve,
    "figure-eight": FigureEight,
})


def available() -> list[str]:
    """Names of the registered reference families."""
    return REGISTRY.names()


def get(name: str, **params: Any) -> PathReference:
    """Build the reference ``name`` with the given parameters.

    Parameters
    ----------
    name : str
        A key of :data:`REGISTRY` (see :func:`available`).
    **params
        Fields of the family's parameter dataclass (e.g. :class:`RightBendParams`);
        unknown names raise.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the valid ones) or parameter.
    """
    return REGISTRY.lookup(name)(**params)
