"""A path plus a speed law: the one implementation of the :class:`Reference` protocol.

The reference point moves along the path with the speed profile: at time t it sits at
arc length ``s*(t) = int_0^t v*`` (:meth:`SpeedProfile.distance`). Past the end of the
path it continues on the end tangent at the cruise speed (see :class:`Path`); the
:attr:`PathReference.duration` is the time it reaches the end.

Every path family (``right_bend``, ``straight``, ``circle``, ...) is a subclass that
builds its path from a frozen parameter dataclass.
"""

from __future__ import annotations

from .base import Projection, ReferencePoint
from .path import Path
from .projection import LocalProjector
from .speed_profile import SpeedProfile

__all__ = ["PathReference"]


class PathReference:
    """A reference: a :class:`Path`, a :class:`SpeedProfile` and a :class:`LocalProjector`.

    Parameters
    ----------
    path : Path
        The geometry.
    profile : SpeedProfile
        The time law of the reference point along the path.
    name : str
        A name for logs and plots.
    window_back, window_ahead : float
        The projector's search window [m] (see :class:`LocalProjector`).
    """

    def __init__(
        self,
        path: Path,
        profile: SpeedProfile,
        name: str = "path",
        *,
        window_back: float = 0.5,
        window_ahead: float = 1.5,
    ) -> None:
        self.name = name
        self.path = path
        self.profile = profile
        self.projector = LocalProjector(path, window_back, window_ahead)
        self._accel = profile.accel
        self._v_cruise = profile.cruise_speed
        self._t_ramp = profile.ramp_time
        self._s_ramp = profile.ramp_distance

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(name={self.name!r}, length={self.length:.4g} m, "
            f"duration={self.duration:.4g} s)"
        )

    @property
    def length(self) -> float:
        """Arc length of the path [m]."""
        return self.path.length

    @property
    def duration(self) -> float:
        """Time [s] at which the reference point reaches the end of the path."""
        return self.profile.time_at(self.path.length)

    def time_at(self, s_arc: float) -> float:
        """Time [s] at which the reference point reaches arc length s_arc [m]."""
        return self.profile.time_at(s_arc)

    def sample(self, t: float) -> ReferencePoint:
        """The reference point at time t [s] (at rest on the start before t = 0)."""
        # SpeedProfile.speed / distance / acceleration, inlined (hot path).
        if t <= 0.0:
            v = s = a = 0.0
        elif t < self._t_ramp:
            a = self._accel
            v = a * t
            s = 0.5 * v * t
        else:
            a = 0.0
            v = self._v_cruise
            s = self._s_ramp + v * (t - self._t_ramp)
        x, y, psi, k = self.path.pose(s)
        return ReferencePoint(x, y, psi, v, k, s, a)

    def project(self, x: float, y: float) -> Projection:
        """Project (x, y) [m] on the path, tracking the arc position locally."""
        return self.projector.project(x, y)

    def reset(self) -> None:
        """Restart the projection tracking at s = 0."""
        self.projector.reset(0.0)
