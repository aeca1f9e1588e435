"""A :class:`~qprover.trajectory.path.Path` compiled to arrays, and the local projection
of :class:`~qprover.trajectory.projection.LocalProjector` on it (:mod:`qprover.compiled`).

:func:`compile_path` turns a chain of :class:`Straight`, :class:`Arc` and
:class:`Clothoid` segments into a :class:`PathTable`, and :func:`path_pose` evaluates it
as :meth:`Path.pose <qprover.trajectory.path.Path.pose>` does (the interpreted segment
classes stay the reference: ``tests/test_trajectory.py`` checks both poses on every
built-in path). :func:`local_projection` is the projector's algorithm (Newton from the
previous arc position, the grid scan and the safeguarded refinement), written once for
anything with a ``pose(s)`` method: :func:`project_local` runs it compiled on a table
(:meth:`PathTable.pose` is :func:`path_pose`), and
:class:`~qprover.trajectory.projection.LocalProjector` runs the same function
interpreted on a path with a segment of another type (:func:`compile_path` returns None
for it).

Table layout: ``segs`` (n, 11) holds per segment ``(kind, s_start, s_end, x0, y0,
psi0, p1 .. p5)`` with kind 0 a straight (p1, p2 = cos, sin psi0), 1 an arc (p1 = k,
p2 = 1/k, p3, p4 = the centre) and 2 a clothoid (p1 = k0, p2 = dk, p3 = knot spacing,
p4 = knot count, p5 = offset of its knots in ``knots``); ``knots`` (2, m) the
clothoids' knot positions; ``ends`` the total length and the start and end poses with
their cosines and sines; ``gl`` (2, 6) the Gauss-Legendre nodes and weights.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol, TypeVar, cast

import numpy as np
from numba import types
from numba.extending import overload_method, register_jitable
from numpy.typing import NDArray

from ..compiled import jit, put
from .geometry import _GL_NODES, _GL_WEIGHTS, Arc, Clothoid, Pose, Straight
from .path import Path

__all__ = [
    "PathTable",
    "compile_path",
    "local_projection",
    "path_pose",
    "project_local",
    "project_track",
    "sample_track",
    "speed_law",
    "speed_state",
]

Array = NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])

# The constants of the projection (module docstring of projection.py).
_MAX_NEWTON = 12
_MAX_STEP = 0.25  # [m] largest Newton step
_TOL = 1e-10  # [m] convergence of the arc position
_SCAN_STEP = 0.01  # [m] grid of the fallback scan


class _Posed(Protocol):
    """What :func:`local_projection` projects on: a :class:`Path` or a :class:`PathTable`."""

    def pose(self, s: float) -> Pose:
        """(x [m], y [m], psi [rad], curvature [1/m]) at arc length s [m]."""
        ...


class PathTable(NamedTuple):
    """The arrays of one compiled path (see the module docstring)."""

    segs: Array
    knots: Array
    ends: Array
    gl: Array

    def pose(self, s: float) -> Pose:
        """:func:`path_pose` of the table at arc length s [m] (:meth:`Path.pose`); also in
        compiled code."""
        return path_pose(self.segs, self.knots, self.ends, self.gl, s)


def compile_path(path: Path) -> PathTable | None:
    """The :class:`PathTable` of ``path``, or None if it has a segment of another type."""
    rows = []
    kx: list[float] = []
    ky: list[float] = []
    s0 = 0.0
    for seg in path.segments:
        t = type(seg)
        row = [0.0] * 11
        row[1] = s0
        row[2] = s0 + seg.length
        row[3], row[4], row[5] = seg.x0, seg.y0, seg.psi0
        if t is Straight:
            row[0] = 0.0
            row[6], row[7] = seg._c, seg._s  # type: ignore[attr-defined]
        elif t is Arc:
            row[0] = 1.0
            row[6] = seg.curvature  # type: ignore[attr-defined]
            row[7] = seg._r  # type: ignore[attr-defined]
            row[8], row[9] = seg._cx, seg._cy  # type: ignore[attr-defined]
        elif t is Clothoid:
            row[0] = 2.0
            row[6], row[7] = seg.k0, seg.dk  # type: ignore[attr-defined]
            row[8] = seg._h  # type: ignore[attr-defined]
            row[9] = float(seg._n)  # type: ignore[attr-defined]
            row[10] = float(len(kx))
            kx += seg._kx  # type: ignore[attr-defined]
            ky += seg._ky  # type: ignore[attr-defined]
        else:
            return None
        rows.append(row)
        s0 = path._starts[len(rows)]
    first = path.segments[0]
    xe, ye, pe, _ = path.end_pose
    ends = np.array([
        path.length, first.x0, first.y0, first.psi0, path._cos_start, path._sin_start,
        xe, ye, pe, path._cos_end, path._sin_end,
    ])
    knots = np.array([kx, ky]) if kx else np.zeros((2, 1))
    gl = np.array([_GL_NODES, _GL_WEIGHTS])
    return PathTable(np.array(rows), knots, ends, gl)


@jit
def _segment_pose(
    segs: Array, knots: Array, gl: Array, i: int, u: float
) -> tuple[float, float, float, float]:
    kind = segs[i, 0]
    if kind == 0.0:  # Straight.pose
        return (segs[i, 3] + u * segs[i, 6], segs[i, 4] + u * segs[i, 7], segs[i, 5], 0.0)
    if kind == 1.0:  # Arc.pose
        k = segs[i, 6]
        r = segs[i, 7]
        psi = segs[i, 5] + k * u
        return (segs[i, 8] + r * math.sin(psi), segs[i, 9] - r * math.cos(psi), psi, k)
    # Clothoid.pose: from the nearest knot, 6-point Gauss-Legendre.
    k0 = segs[i, 6]
    dk = segs[i, 7]
    h = segs[i, 8]
    n = int(segs[i, 9])
    off = int(segs[i, 10])
    p0 = segs[i, 5]
    j = int(u / h + 0.5)
    if j < 0:
        j = 0
    elif j > n:
        j = n
    ui = j * h
    du = u - ui
    x = knots[0, off + j]
    y = knots[1, off + j]
    if du != 0.0:
        hd = 0.5 * dk
        sx = 0.0
        sy = 0.0
        for q in range(gl.shape[1]):
            v = ui + gl[0, q] * du
            psi = p0 + v * (k0 + hd * v)
            sx += gl[1, q] * math.cos(psi)
            sy += gl[1, q] * math.sin(psi)
        x += sx * du
        y += sy * du
    return (x, y, p0 + u * (k0 + 0.5 * dk * u), k0 + dk * u)


@jit
def path_pose(
    segs: Array, knots: Array, ends: Array, gl: Array, s: float
) -> tuple[float, float, float, float]:
    """:meth:`Path.pose`: (x [m], y [m], psi [rad], curvature [1/m]) at arc length s [m]."""
    if s < 0.0:
        return (ends[1] + s * ends[4], ends[2] + s * ends[5], ends[3], 0.0)
    if s > ends[0]:
        e = s - ends[0]
        return (ends[6] + e * ends[9], ends[7] + e * ends[10], ends[8], 0.0)
    n = segs.shape[0]
    lo = 0
    hi = n  # bisect_right on the segment starts
    while lo < hi:
        mid = (lo + hi) // 2
        if s < segs[mid, 1]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    if i < 0:
        i = 0
    elif i >= n:
        i = n - 1
    return _segment_pose(segs, knots, gl, i, s - segs[i, 1])


@overload_method(types.BaseNamedTuple, "pose", inline="always")
def _path_table_pose(tab: Any, s: Any) -> Callable[[Any, Any], Pose] | None:
    """:meth:`PathTable.pose` in compiled code (numba's form of the method, inlined)."""
    if getattr(tab, "instance_class", None) is not PathTable:
        return None

    def pose(tab: Any, s: Any) -> Pose:  # numba wants the overload's parameters
        return path_pose(tab.segs, tab.knots, tab.ends, tab.gl, s)

    return pose


def _jitable(func: F) -> F:
    """Make ``func`` callable from the compiled kernels while it stays a plain Python
    function when called from Python: numba inlines it into each kernel that calls it,
    which compiles it with its own options (:func:`~qprover.compiled.jit`)."""
    return cast(F, register_jitable(inline="always")(func))


@_jitable
def _residual(path: _Posed, x: float, y: float, s: float) -> tuple[float, float]:
    """The along-track residual ``g(s) = (q - p(s)) . T(s)`` and ``g'(s) = -1 + k d``."""
    px, py, psi, k = path.pose(s)
    c = math.cos(psi)
    sn = math.sin(psi)
    dx = x - px
    dy = y - py
    return dx * c + dy * sn, -1.0 + k * (dy * c - dx * sn)


@_jitable
def _refine(path: _Posed, x: float, y: float, a: float, b: float) -> float:
    """Minimise the distance on [a, b]: safeguarded Newton on g (g decreasing)."""
    ga, _ = _residual(path, x, y, a)
    gb, _ = _residual(path, x, y, b)
    if ga <= 0.0:
        return a  # the distance increases from a on: the minimum is at a
    if gb >= 0.0:
        return b
    s = 0.5 * (a + b)
    for _ in range(100):
        g, gp = _residual(path, x, y, s)
        if g > 0.0:
            a = s
        else:
            b = s
        s_new = s - g / gp if gp < 0.0 else 0.5 * (a + b)
        if not (a < s_new < b):
            s_new = 0.5 * (a + b)
        if abs(s_new - s) < _TOL or b - a < _TOL:
            return s_new
        s = s_new
    return s


@_jitable
def local_projection(
    path: _Posed, x: float, y: float, s0: float, lo: float, hi: float
) -> tuple[float, float, float, float, float, float, bool]:
    """The algorithm of :class:`~qprover.trajectory.projection.LocalProjector`: project
    (x, y) [m] on ``path`` from arc position s0 [m] in the window ``[lo, hi]``.

    The one implementation of the projection, generic in ``path``: anything with
    ``pose(s)``. :func:`project_local` runs it compiled on a :class:`PathTable`, the
    projector runs it interpreted on a :class:`Path` the kernels cannot compile.

    Returns ``(s_arc, d, x_foot, y_foot, psi, curvature, used_scan)``.
    """
    # Newton on g from s0. It stops when the next step would be below the tolerance and
    # keeps the pose it has just evaluated (a converged call costs one pose evaluation
    # more than the number of steps taken).
    s = s0
    found = False
    px = py = psi = k = 0.0
    for _ in range(_MAX_NEWTON):
        px, py, psi, k = path.pose(s)
        c = math.cos(psi)
        sn = math.sin(psi)
        dx = x - px
        dy = y - py
        g = dx * c + dy * sn
        gp = -1.0 + k * (dy * c - dx * sn)
        if gp > -1e-3:
            break  # not a minimum of the distance
        step = -g / gp
        if -_TOL < step < _TOL:
            found = True
            break
        if step > _MAX_STEP:
            step = _MAX_STEP
        elif step < -_MAX_STEP:
            step = -_MAX_STEP
        s += step
        if s < lo or s > hi:
            break
    if not found:  # the grid scan of the window, then the safeguarded refinement
        n = max(2, math.ceil((hi - lo) / _SCAN_STEP))
        h = (hi - lo) / n
        best_i = 0
        best = math.inf
        for i in range(n + 1):
            qx, qy, _, _ = path.pose(lo + i * h)
            d2 = (x - qx) ** 2 + (y - qy) ** 2
            if d2 < best:
                best = d2
                best_i = i
        a = lo + max(best_i - 1, 0) * h
        b = lo + min(best_i + 1, n) * h
        s = _refine(path, x, y, a, b)
        px, py, psi, k = path.pose(s)
    d = (y - py) * math.cos(psi) - (x - px) * math.sin(psi)
    return s, d, px, py, psi, k, not found


@jit
def project_local(
    segs: Array, knots: Array, ends: Array, gl: Array, x: float, y: float, s0: float,
    lo: float, hi: float,
) -> tuple[float, float, float, float, float, float, bool]:
    """:meth:`LocalProjector.project` from arc position s0 [m] in the window ``[lo, hi]``:
    :func:`local_projection` on the compiled path.

    Returns ``(s_arc, d, x_foot, y_foot, psi, curvature, used_scan)``.
    """
    return local_projection(PathTable(segs, knots, ends, gl), x, y, s0, lo, hi)


@jit
def project_track(
    segs: Array, knots: Array, ends: Array, gl: Array, xs: Array, ys: Array, s0: float,
    window_back: float, window_ahead: float, out: Array,
) -> int:
    """:func:`project_local` along a sequence of points, each from the previous foot.

    Fills ``out`` (n, 6) with ``(s_arc, d, x_foot, y_foot, psi, curvature)`` per point,
    as n successive calls of :meth:`LocalProjector.project` from arc position s0 would;
    returns how many needed the grid scan.
    """
    tab = PathTable(segs, knots, ends, gl)
    s = s0
    scans = 0
    for i in range(xs.shape[0]):
        s, d, px, py, psi, k, scanned = local_projection(
            tab, xs[i], ys[i], s, s - window_back, s + window_ahead
        )
        put(out[i], 0, (s, d, px, py, psi, k))
        if scanned:
            scans += 1
    return scans


@_jitable
def speed_state(
    accel: float, cruise_speed: float, ramp_time: float, ramp_distance: float, t: float
) -> tuple[float, float, float]:
    """:class:`~qprover.trajectory.speed_profile.SpeedProfile` at time t [s]: ``(v* [m/s],
    s* [m], dv*/dt [m/s^2])``; the one form of :meth:`PathReference.sample
    <qprover.trajectory.reference.PathReference.sample>` and of the kernels."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < ramp_time:
        v = accel * t
        return v, 0.5 * v * t, accel
    v = cruise_speed
    return v, ramp_distance + v * (t - ramp_time), 0.0


@jit
def speed_law(profile: Array, t: float) -> tuple[float, float, float]:
    """:func:`speed_state` with ``profile = (accel, cruise speed, ramp time, ramp
    distance, ...)`` (``CompiledReference.profile``)."""
    return speed_state(profile[0], profile[1], profile[2], profile[3], t)


@jit
def sample_track(
    segs: Array, knots: Array, ends: Array, gl: Array, profile: Array, ts: Array, out: Array
) -> None:
    """:meth:`PathReference.sample` at each time of ``ts``: ``out`` (n, 7) rows
    ``(x, y, psi, v, curvature, s_arc, accel)``."""
    for i in range(ts.shape[0]):
        v, s, a = speed_law(profile, ts[i])
        x, y, psi, k = path_pose(segs, knots, ends, gl, s)
        put(out[i], 0, (x, y, psi, v, k, s, a))
