"""A planar path: a chain of arc-length parametrised segments with a continuous heading.

A :class:`Path` is built with :class:`PathBuilder`, which starts every segment at the
end pose of the previous one, so the path is C1 (position and heading continuous); the
curvature is continuous too when every curvature change goes through a clothoid.

The path is parametrised by its arc length ``s`` [m] from its start, ``0 <= s <= length``.
Outside that range it continues along its end tangents: ``s < 0`` on the start tangent
(backwards) and ``s > length`` on the end tangent, with zero curvature. So a reference
that runs past the end of its path keeps going straight, and a vehicle that starts
behind the path's start still has a well-defined projection.
"""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..validation import check_finite, check_range
from .geometry import Arc, Clothoid, Pose, Segment, Straight

__all__ = ["Path", "PathBuilder"]


class Path:
    """A chain of segments, evaluated by arc length.

    Parameters
    ----------
    segments : sequence of Segment
        Consecutive segments; each must start where the previous one ends (to 1e-9 m
        and 1e-9 rad). Use :class:`PathBuilder` rather than building them by hand.
    """

    __slots__ = (
        "_cos_end",
        "_cos_start",
        "_end_pose",
        "_hi",
        "_lo",
        "_seg",
        "_sin_end",
        "_sin_start",
        "_starts",
        "length",
        "segments",
    )

    def __init__(self, segments: list[Segment] | tuple[Segment, ...]):
        segs = tuple(segments)
        if not segs:
            raise ParameterError("Path.segments = (): expected at least one segment")
        for i in range(1, len(segs)):
            prev, cur = segs[i - 1], segs[i]
            xe, ye, pe, _ = prev.pose(prev.length)
            gap = math.hypot(cur.x0 - xe, cur.y0 - ye)
            if gap > 1e-9 or abs(cur.psi0 - pe) > 1e-9:
                raise ParameterError(
                    f"Path.segments[{i}] starts at ({cur.x0:g}, {cur.y0:g}, {cur.psi0:g}), "
                    f"not at the end of segment {i - 1} ({xe:g}, {ye:g}, {pe:g}): expected "
                    "a continuous chain (use PathBuilder)"
                )
        self.segments = segs
        starts = [0.0]
        for seg in segs:
            starts.append(starts[-1] + seg.length)
        self._starts = starts  # cumulative arc length at each segment start [m]
        #: Total arc length [m].
        self.length: float = starts[-1]
        first, last = segs[0], segs[-1]
        self._cos_start = math.cos(first.psi0)
        self._sin_start = math.sin(first.psi0)
        self._end_pose = last.pose(last.length)
        self._cos_end = math.cos(self._end_pose[2])
        self._sin_end = math.sin(self._end_pose[2])
        # The last segment used and its arc-length range: consecutive calls (a
        # projector's Newton steps, a reference moving at the control rate) mostly stay
        # in one segment, which then needs no bisection.
        self._seg = segs[0]
        self._lo = 0.0
        self._hi = segs[0].length

    def __repr__(self) -> str:
        return f"Path(length={self.length:.6g} m, segments={len(self.segments)})"

    @property
    def start_pose(self) -> Pose:
        """(x, y, psi, curvature) at s = 0."""
        return self.segments[0].pose(0.0)

    @property
    def end_pose(self) -> Pose:
        """(x, y, psi, curvature) at s = length."""
        return self._end_pose

    def segment_index(self, s: float) -> int:
        """Index of the segment holding arc length s [m] (clamped to the first / last)."""
        i = bisect_right(self._starts, s) - 1
        n = len(self.segments)
        return 0 if i < 0 else (n - 1 if i >= n else i)

    def pose(self, s: float) -> Pose:
        """(x [m], y [m], psi [rad], curvature [1/m]) at arc length s [m].

        Outside ``[0, length]`` the path continues on its end tangents (curvature 0).
        """
        if self._lo <= s < self._hi:
            return self._seg.pose(s - self._lo)
        if s < 0.0:
            seg = self.segments[0]
            return (seg.x0 + s * self._cos_start, seg.y0 + s * self._sin_start, seg.psi0, 0.0)
        if s > self.length:
            x, y, psi, _ = self._end_pose
            e = s - self.length
            return (x + e * self._cos_end, y + e * self._sin_end, psi, 0.0)
        i = bisect_right(self._starts, s) - 1
        if i >= len(self.segments):
            i = len(self.segments) - 1
        seg = self.segments[i]
        lo = self._starts[i]
        self._seg = seg
        self._lo = lo
        self._hi = self._starts[i + 1]
        return seg.pose(s - lo)

    def sample(self, n: int = 500) -> NDArray[np.float64]:
        """(n, 4) array of (x, y, psi, curvature) at n arc lengths evenly over the path."""
        if n < 2:
            raise ParameterError(f"Path.sample n = {n!r}: expected n >= 2")
        return np.array([self.pose(float(s)) for s in np.linspace(0.0, self.length, n)])


class PathBuilder:
    """Build a :class:`Path` segment by segment from a start pose.

    Each method appends a segment that starts at the current end pose and returns the
    builder, so calls chain::

        path = (PathBuilder().straight(2.0).clothoid(0.3, -1 / 0.54)
                .arc(0.55, -1 / 0.54).clothoid(0.3, 0.0).straight(8.0).build())

    Parameters
    ----------
    x0, y0 : float
        Start position [m].
    psi0 : float
        Start heading [rad], counter-clockwise from the world x axis.
    """

    def __init__(self, x0: float = 0.0, y0: float = 0.0, psi0: float = 0.0):
        self._x = check_finite("PathBuilder", "x0", x0)
        self._y = check_finite("PathBuilder", "y0", y0)
        self._psi = check_finite("PathBuilder", "psi0", psi0)
        self._kappa = 0.0
        self._segments: list[Segment] = []

    @property
    def curvature(self) -> float:
        """Curvature at the current end [1/m]."""
        return self._kappa

    @property
    def heading(self) -> float:
        """Heading at the current end [rad]."""
        return self._psi

    def _append(self, seg: Segment) -> PathBuilder:
        self._segments.append(seg)
        self._x, self._y, self._psi, self._kappa = seg.pose(seg.length)
        return self

    def straight(self, length: float) -> PathBuilder:
        """Append a straight line of ``length`` [m]."""
        return self._append(Straight(length, self._x, self._y, self._psi))

    def arc(self, length: float, curvature: float) -> PathBuilder:
        """Append a circular arc of ``length`` [m] and signed ``curvature`` [1/m]."""
        return self._append(Arc(length, curvature, self._x, self._y, self._psi))

    def arc_angle(self, angle: float, radius: float) -> PathBuilder:
        """Append an arc turning by ``angle`` [rad] (> 0 left, < 0 right) at ``radius`` [m]."""
        check_range("PathBuilder.arc_angle", "radius", radius, gt=0.0, unit="m")
        a = check_finite("PathBuilder.arc_angle", "angle", angle)
        if a == 0.0:
            raise ParameterError("PathBuilder.arc_angle angle = 0.0: expected a nonzero turn [rad]")
        return self.arc(abs(a) * radius, math.copysign(1.0 / radius, a))

    def clothoid(self, length: float, to_curvature: float) -> PathBuilder:
        """Append a clothoid of ``length`` [m] from the current curvature to ``to_curvature``."""
        return self._append(
            Clothoid(length, self._kappa, to_curvature, self._x, self._y, self._psi)
        )

    def build(self) -> Path:
        """The path made of the segments appended so far."""
        return Path(self._segments)
