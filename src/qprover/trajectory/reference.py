"""A path plus a speed law: the one implementation of the :class:`Reference` protocol.

The reference point moves along the path with the speed profile: at time t it sits at
arc length ``s*(t) = int_0^t v*`` (:meth:`SpeedProfile.distance`). Past the end of the
path it continues on the end tangent at the cruise speed (see :class:`Path`); the
:attr:`PathReference.duration` is the time it reaches the end.

Every path family (``right_bend``, ``straight``, ``circle``, ...) is a
:class:`ParametricReference`: it names its frozen parameter dataclass and builds its path
from it.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, ClassVar, Generic, NamedTuple, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ._params import SpeedLawParams, make_params
from .base import Projection, ReferencePoint
from .path import Path
from .path_kernel import ProfileRow, path_pose, project_track, sample_track, speed_state
from .projection import LocalProjector
from .speed_profile import SpeedProfile

__all__ = ["CompiledReference", "ParametricReference", "PathReference"]

_tuple_new = tuple.__new__
P = TypeVar("P", bound=SpeedLawParams)


class CompiledReference(NamedTuple):
    """A :class:`PathReference` as the arrays of the compiled kernels.

    ``profile`` holds the speed law and the projector's window (rows
    :class:`~qprover.trajectory.path_kernel.ProfileRow`); the other fields are the path's
    :class:`~qprover.trajectory.path_kernel.PathTable`.
    """

    profile: NDArray[np.float64]
    segs: NDArray[np.float64]
    knots: NDArray[np.float64]
    ends: NDArray[np.float64]
    gl: NDArray[np.float64]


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
        tab = self.projector._table
        #: The compiled form (None when the path has a segment type the kernels lack).
        self.compiled: CompiledReference | None = (
            None
            if tab is None
            else CompiledReference(
                ProfileRow.pack(accel=self._accel, cruise_speed=self._v_cruise,
                                ramp_time=self._t_ramp, ramp_distance=self._s_ramp,
                                window_back=self.projector.window_back,
                                window_ahead=self.projector.window_ahead),
                tab.segs, tab.knots, tab.ends, tab.gl,
            )
        )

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
        v, s, a = speed_state(self._accel, self._v_cruise, self._t_ramp, self._s_ramp, t)
        c = self.compiled
        if c is not None:
            x, y, psi, k = path_pose(c.segs, c.knots, c.ends, c.gl, s)
        else:
            x, y, psi, k = self.path.pose(s)
        return _tuple_new(ReferencePoint, (x, y, psi, v, k, s, a))  # type: ignore[no-any-return]

    def project(self, x: float, y: float) -> Projection:
        """Project (x, y) [m] on the path, tracking the arc position locally."""
        return self.projector.project(x, y)

    def reset(self) -> None:
        """Restart the projection tracking at s = 0."""
        self.projector.reset(0.0)

    def sample_many(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`sample` at each time of ``ts`` [s]: an (n, 7) array of rows ``(x, y,
        psi, v, curvature, s_arc, accel)``."""
        ts = np.ascontiguousarray(ts, dtype=float).reshape(-1)
        out = np.empty((ts.size, 7))
        c = self.compiled
        if c is not None:
            sample_track(c.segs, c.knots, c.ends, c.gl, c.profile, ts, out)
        else:
            for i, t in enumerate(ts.tolist()):
                out[i] = self.sample(t)
        return out

    def project_many(self, xs: NDArray[np.float64], ys: NDArray[np.float64]) -> NDArray[np.float64]:
        """Project the points (xs[i], ys[i]) [m] in order, each from the previous foot
        point, as successive :meth:`project` calls do (the projector's state advances):
        an (n, 6) array of rows ``(s_arc, d, x, y, psi, curvature)``."""
        xs = np.ascontiguousarray(xs, dtype=float).reshape(-1)
        ys = np.ascontiguousarray(ys, dtype=float).reshape(-1)
        if xs.size != ys.size:
            raise ParameterError(
                f"PathReference.project_many: xs has {xs.size} points, ys {ys.size}: "
                "expected as many"
            )
        out = np.empty((xs.size, 6))
        c = self.compiled
        proj = self.projector
        if c is not None and xs.size:
            proj.fallbacks += project_track(
                c.segs, c.knots, c.ends, c.gl, xs, ys, proj.arc_position, proj.window_back,
                proj.window_ahead, out,
            )
            proj.arc_position = float(out[-1, 0])
        else:
            for i, (x, y) in enumerate(zip(xs.tolist(), ys.tolist(), strict=True)):
                out[i] = self.project(x, y)
        return out


class ParametricReference(PathReference, Generic[P]):
    """A path family's reference, built from keywords of its parameter dataclass.

    A family sets :attr:`PARAMS` (a :class:`~qprover.trajectory._params.SpeedLawParams`
    subclass) and :attr:`NAME`, and builds its geometry in :meth:`build_path`; the
    speed law is ``SpeedProfile(cruise_speed, accel)`` of the parameters.

    Parameters
    ----------
    **params
        Fields of the family's :attr:`PARAMS`; an unknown name raises
        :class:`~qprover.errors.ParameterError`.
    """

    #: The family's frozen parameter dataclass.
    PARAMS: ClassVar[type[SpeedLawParams]] = SpeedLawParams
    #: The reference's name in logs and plots (the registry key).
    NAME: ClassVar[str] = "path"

    @classmethod
    def declared_options(cls) -> frozenset[str]:
        """The keywords the family takes: the fields of its :attr:`PARAMS`
        (:func:`qprover.registry.option_names`)."""
        return frozenset(f.name for f in fields(cls.PARAMS))

    def __init__(self, **params: Any) -> None:
        #: The validated parameters (an instance of :attr:`PARAMS`).
        self.params: P = cast(P, make_params(self.PARAMS, params))
        p = self.params
        super().__init__(self.build_path(p), SpeedProfile(p.cruise_speed, p.accel), self.NAME)

    def build_path(self, p: P) -> Path:
        """The family's path for the parameters ``p`` (an instance of :attr:`PARAMS`)."""
        raise NotImplementedError(f"{type(self).__name__}.build_path")
