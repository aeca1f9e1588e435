"""Terrain: which soil lies under a point of the ground plane.

A :class:`Terrain` is a default :class:`~qprover.terramechanics.Soil` plus an ordered
list of :class:`SoilPatch` es, each a region (:class:`Rectangle` or :class:`Polygon`,
world frame, metres) covered by another soil. Later patches win over earlier ones, so
a patch can be punched into a bigger one by listing it after it.

The simulator asks :meth:`Terrain.soil_at` for the soil under each wheel's contact
point once per physics step, and only when the terrain is not uniform
(:attr:`Terrain.is_uniform`); a uniform terrain costs nothing per step.

Example
-------
>>> from qprover.terramechanics import Soil, get_preset
>>> from planar_sim.terrain import Rectangle, SoilPatch, Terrain
>>> clay = get_preset("lean-clay-wes-22")
>>> terrain = Terrain(
...     default=Soil.paper_dry_sand(),
...     patches=[SoilPatch(Rectangle(2.0, -1.0, 3.0, 1.0), clay)],
... )
>>> terrain.soil_at(2.5, 0.0) is clay
True
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from qprover.errors import ParameterError
from qprover.terramechanics import Soil
from qprover.validation import check_finite

__all__ = ["Polygon", "Rectangle", "Shape", "SoilPatch", "Terrain"]


def _items(owner: str, name: str, value: Any, expected: str) -> tuple[Any, ...]:
    """``tuple(value)``; a :class:`ParameterError` naming ``owner.name`` and ``expected``
    when ``value`` is not iterable."""
    try:
        return tuple(value)
    except TypeError:
        raise ParameterError(f"{owner}.{name} = {value!r}: expected {expected}") from None


@runtime_checkable
class Shape(Protocol):
    """A region of the ground plane (world frame, metres)."""

    def contains(self, x: float, y: float) -> bool:
        """Whether the point (x, y) [m] lies in the region."""
        ...

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounding box ``(x_min, y_min, x_max, y_max)`` [m]."""
        ...


@dataclass(frozen=True, slots=True)
class Rectangle:
    """An axis-aligned rectangle, boundary included (world frame).

    Parameters
    ----------
    x_min, y_min, x_max, y_max : float
        Corners [m], with ``x_min < x_max`` and ``y_min < y_max``.

    Notes
    -----
    Use a :class:`Polygon` for a rotated rectangle.
    """

    x_min: float
    y_min: float
    x_max: float
    y_max: float

    def __post_init__(self) -> None:
        for name in ("x_min", "y_min", "x_max", "y_max"):
            object.__setattr__(self, name, check_finite("Rectangle", name, getattr(self, name)))
        if not self.x_min < self.x_max:
            raise ParameterError(
                f"Rectangle.x_max = {self.x_max!r} is not above x_min = {self.x_min!r}: "
                "expected x_min < x_max [m]"
            )
        if not self.y_min < self.y_max:
            raise ParameterError(
                f"Rectangle.y_max = {self.y_max!r} is not above y_min = {self.y_min!r}: "
                "expected y_min < y_max [m]"
            )

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` [m]."""
        return (self.x_min, self.y_min, self.x_max, self.y_max)

    def contains(self, x: float, y: float) -> bool:
        """Whether (x, y) [m] lies in the closed rectangle."""
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


@dataclass(frozen=True)
class Polygon:
    """A simple polygon given by its vertices in order (either orientation).

    Membership uses the even-odd (ray casting) rule; a point exactly on an edge may
    fall on either side. Self-intersecting outlines are accepted and read by the same
    even-odd rule.

    Parameters
    ----------
    vertices : sequence of (x, y)
        At least three finite vertices [m]; the outline closes by itself (do not repeat
        the first vertex). The enclosed area must be positive. Stored as a tuple of
        float pairs.
    """

    vertices: Sequence[tuple[float, float]]
    _bounds: tuple[float, float, float, float] = field(
        init=False, repr=False, compare=False, default=(0.0, 0.0, 0.0, 0.0)
    )

    def __post_init__(self) -> None:
        pts: list[tuple[float, float]] = []
        raw = _items("Polygon", "vertices", self.vertices, "a sequence of (x, y) pairs [m]")
        for k, v in enumerate(raw):
            try:
                vx, vy = v
            except (TypeError, ValueError):
                raise ParameterError(
                    f"Polygon.vertices[{k}] = {v!r} is not a point: expected a pair (x, y) [m]"
                ) from None
            pts.append(
                (
                    check_finite("Polygon", f"vertices[{k}].x", vx),
                    check_finite("Polygon", f"vertices[{k}].y", vy),
                )
            )
        if len(pts) < 3:
            raise ParameterError(
                f"Polygon.vertices has {len(pts)} point(s): expected at least 3 vertices"
            )
        area2 = 0.0
        for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1], strict=True):
            area2 += x0 * y1 - x1 * y0
        if not abs(area2) > 0.0:
            raise ParameterError(
                f"Polygon.vertices = {pts!r} enclose no area: expected a non-degenerate outline"
            )
        xs = [p[0] for p in pts]
        ys = [p[1] for p in pts]
        object.__setattr__(self, "vertices", tuple(pts))
        object.__setattr__(self, "_bounds", (min(xs), min(ys), max(xs), max(ys)))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """Bounding box ``(x_min, y_min, x_max, y_max)`` [m]."""
        return self._bounds

    def contains(self, x: float, y: float) -> bool:
        """Whether (x, y) [m] lies inside (even-odd rule)."""
        x0, y0, x1, y1 = self._bounds
        if x < x0 or x > x1 or y < y0 or y > y1:
            return False
        inside = False
        pts = self.vertices
        xj, yj = pts[-1]
        for xi, yi in pts:
            if (yi > y) != (yj > y) and x < (xj - xi) * (y - yi) / (yj - yi) + xi:
                inside = not inside
            xj, yj = xi, yi
        return inside


@dataclass(frozen=True, slots=True)
class SoilPatch:
    """A region of the ground covered by one soil.

    Parameters
    ----------
    shape : Shape
        The region (:class:`Rectangle`, :class:`Polygon`, or anything with
        ``contains(x, y)`` and ``bounds``), world frame [m].
    soil : Soil
        The soil inside the region.
    """

    shape: Shape
    soil: Soil

    def __post_init__(self) -> None:
        if not isinstance(self.shape, Shape):
            raise ParameterError(
                f"SoilPatch.shape = {self.shape!r}: expected a Rectangle, a Polygon or "
                "an object with contains(x, y) and bounds"
            )
        if not isinstance(self.soil, Soil):
            raise ParameterError(
                f"SoilPatch.soil = {self.soil!r}: expected a qprover.terramechanics.Soil"
            )


@dataclass(frozen=True)
class Terrain:
    """A default soil with patches of other soils on it.

    Parameters
    ----------
    default : Soil
        The soil wherever no patch lies.
    patches : sequence of SoilPatch
        Regions of other soils; where patches overlap, the later one wins. Stored as a
        tuple.
    """

    default: Soil
    patches: Sequence[SoilPatch] = ()
    # The patches last-first: soil_at returns the first hit, i.e. the latest patch.
    _lookup: tuple[SoilPatch, ...] = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self) -> None:
        if not isinstance(self.default, Soil):
            raise ParameterError(
                f"Terrain.default = {self.default!r}: expected a qprover.terramechanics.Soil"
            )
        pts = _items("Terrain", "patches", self.patches, "a sequence of SoilPatch")
        for k, p in enumerate(pts):
            if not isinstance(p, SoilPatch):
                raise ParameterError(f"Terrain.patches[{k}] = {p!r}: expected a SoilPatch")
        object.__setattr__(self, "patches", pts)
        object.__setattr__(self, "_lookup", tuple(reversed(pts)))

    @classmethod
    def uniform(cls, soil: Soil) -> Terrain:
        """A terrain of one soil everywhere."""
        return cls(default=soil)

    @classmethod
    def coerce(cls, terrain: Terrain | Soil) -> Terrain:
        """Return ``terrain`` as a :class:`Terrain` (a bare ``Soil`` becomes uniform).

        Raises
        ------
        ParameterError
            If ``terrain`` is neither a ``Terrain`` nor a ``Soil``.
        """
        if isinstance(terrain, Terrain):
            return terrain
        if isinstance(terrain, Soil):
            return cls(default=terrain)
        raise ParameterError(
            f"terrain = {terrain!r}: expected a qprover.terramechanics.Soil or a "
            "planar_sim.Terrain"
        )

    @property
    def is_uniform(self) -> bool:
        """True when there are no patches (the soil is the same everywhere)."""
        return not self.patches

    @property
    def soils(self) -> tuple[Soil, ...]:
        """The distinct soils of the terrain, the default first."""
        out: list[Soil] = [self.default]
        for p in self.patches:
            if p.soil not in out:
                out.append(p.soil)
        return tuple(out)

    def soil_at(self, x: float, y: float) -> Soil:
        """The soil under the point (x, y) [m] of the world frame."""
        for p in self._lookup:
            if p.shape.contains(x, y):
                return p.soil
        return self.default

