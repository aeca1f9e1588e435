"""The reference-path protocol and its two small result types.

A :class:`Reference` is what the trajectory controller (Eqs. 8-12) follows. It has
two questions to answer at every control step:

* :meth:`Reference.sample` ``(t)``: where the reference point is at time t, how fast it
  moves and how the path bends there (x*, y*, psi*, v*, curvature);
* :meth:`Reference.project` ``(x, y)``: where the vehicle's centre of mass is relative
  to the path: the arc position of its foot point and the signed distance d of Eq. 10.

Sign of d: **d > 0 when the vehicle is to the LEFT of the path** (on the side of the
path's left normal ``N = (-sin psi, cos psi)``): ``d = (q - p(s)) . N``. With this sign,
Eq. 10's ``psi~ = psi* - atan(k_f d)`` turns a vehicle that is left of the path to the
right, back towards it, so the distance converges (``d' = v sin(psi - psi*) ~ -v k_f d``).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

__all__ = ["Projection", "Reference", "ReferencePoint"]


class ReferencePoint(NamedTuple):
    """The reference at one instant.

    Attributes
    ----------
    x, y : float
        Position x*, y* [m] in the world frame.
    psi : float
        Path heading psi* [rad], counter-clockwise from x, continuous (not wrapped).
    v : float
        Reference speed v* [m/s] (Eq. 8).
    curvature : float
        Path curvature [1/m], > 0 turning left.
    s_arc : float
        Arc position of the reference point along the path [m].
    accel : float
        Reference tangential acceleration dv*/dt [m/s^2].
    """

    x: float
    y: float
    psi: float
    v: float
    curvature: float
    s_arc: float
    accel: float


class Projection(NamedTuple):
    """The foot point of the vehicle's centre of mass on the path.

    Attributes
    ----------
    s_arc : float
        Arc position of the foot point [m].
    d : float
        Signed distance of Eq. 10 [m]: > 0 when the vehicle is left of the path.
    x, y : float
        Foot point [m].
    psi : float
        Path heading at the foot point [rad].
    curvature : float
        Path curvature at the foot point [1/m].
    """

    s_arc: float
    d: float
    x: float
    y: float
    psi: float
    curvature: float


@runtime_checkable
class Reference(Protocol):
    """A reference path with a time law, and a local projector onto it."""

    name: str

    @property
    def length(self) -> float:
        """Arc length of the path [m]."""
        ...

    @property
    def duration(self) -> float:
        """Time [s] at which the reference point reaches the end of the path."""
        ...

    def sample(self, t: float) -> ReferencePoint:
        """The reference point at time t [s]."""
        ...

    def project(self, x: float, y: float) -> Projection:
        """Project the point (x, y) [m] on the path, near the previous projection."""
        ...

    def reset(self) -> None:
        """Forget the projection history (the next projection starts from s = 0)."""
        ...
