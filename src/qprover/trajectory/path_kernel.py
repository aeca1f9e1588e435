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

Table layout, by name on both sides (:class:`~qprover.compiled.Layout`): ``segs`` (n,
10) holds a row per segment, its columns :class:`SegCol` (the kind, the arc length at
its start, the start pose, then the kind's own parameters: a straight's cos and sin of its
heading, an arc's curvature, radius and centre, a clothoid's k0, dk, knot spacing,
knot count and the offset of its knots in ``knots``); ``knots`` (2, m) the clothoids'
knot positions; ``ends`` (:class:`EndRow`) the total length and the start and end poses
with their cosines and sines; ``gl`` (2, 6) the Gauss-Legendre nodes and weights.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple, Protocol, TypeVar, cast

import numpy as np
from numba import types
from numba.extending import overload_method, register_jitable
from numpy.typing import NDArray

from ..compiled import Layout, jit, put
from .geometry import _GL_NODES, _GL_WEIGHTS, Arc, Clothoid, Pose, Straight
from .path import Path

__all__ = [
    "EndRow",
    "PathTable",
    "ProfileRow",
    "SegCol",
    "SegKind",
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


class SegKind(Layout):
    """The segment kinds of :attr:`SegCol.KIND` (stored as floats)."""

    STRAIGHT = 0
    ARC = 1
    CLOTHOID = 2


class SegCol(Layout):
    """The columns of ``PathTable.segs``: shared ones, then each kind's own (one column
    has a name per kind)."""

    KIND = 0  # SegKind
    S_START = 1  # arc length at the segment's start [m]
    X0 = 2  # start pose [m, m, rad]
    Y0 = 3
    PSI0 = 4
    LINE_COS = 5  # straight: cos, sin of PSI0
    LINE_SIN = 6
    ARC_K = 5  # arc: curvature [1/m], its inverse [m], centre [m]
    ARC_R = 6
    ARC_CX = 7
    ARC_CY = 8
    CLO_K0 = 5  # clothoid: curvature at the start [1/m], its rate [1/m^2],
    CLO_DK = 6
    CLO_H = 7  # knot spacing [m],
    CLO_N = 8  # knot count (float) and
    CLO_OFF = 9  # the offset of its knots in ``knots``


class EndRow(Layout):
    """The rows of ``PathTable.ends``: the length, the start and end poses and their
    heading's cosine and sine (the straight continuations before 0 and after the end)."""

    LENGTH = 0  # [m]
    X_START = 1
    Y_START = 2
    PSI_START = 3
    COS_START = 4
    SIN_START = 5
    X_END = 6
    Y_END = 7
    PSI_END = 8
    COS_END = 9
    SIN_END = 10


class ProfileRow(Layout):
    """The rows of ``CompiledReference.profile``: the speed law of
    :class:`~qprover.trajectory.speed_profile.SpeedProfile` and the projector's window."""

    ACCEL = 0  # [m/s^2]
    CRUISE_SPEED = 1  # [m/s]
    RAMP_TIME = 2  # [s]
    RAMP_DISTANCE = 3  # [m]
    WINDOW_BACK = 4  # [m] behind the previous arc position
    WINDOW_AHEAD = 5  # [m] ahead of it


_SEG_COLUMNS = max(SegCol) + 1  # 10
# The kinds as the floats the table holds (numba compares a float with these constants).
_STRAIGHT = float(SegKind.STRAIGHT)
_ARC = float(SegKind.ARC)
_CLOTHOID = float(SegKind.CLOTHOID)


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
    C = SegCol
    for seg in path.segments:
        t = type(seg)
        row = [0.0] * _SEG_COLUMNS
        row[C.S_START] = s0
        row[C.X0], row[C.Y0], row[C.PSI0] = seg.x0, seg.y0, seg.psi0
        if t is Straight:
            row[C.KIND] = _STRAIGHT
            row[C.LINE_COS], row[C.LINE_SIN] = seg._c, seg._s  # type: ignore[attr-defined]
        elif t is Arc:
            row[C.KIND] = _ARC
            row[C.ARC_K] = seg.curvature  # type: ignore[attr-defined]
            row[C.ARC_R] = seg._r  # type: ignore[attr-defined]
            row[C.ARC_CX], row[C.ARC_CY] = seg._cx, seg._cy  # type: ignore[attr-defined]
        elif t is Clothoid:
            row[C.KIND] = _CLOTHOID
            row[C.CLO_K0], row[C.CLO_DK] = seg.k0, seg.dk  # type: ignore[attr-defined]
            row[C.CLO_H] = seg._h  # type: ignore[attr-defined]
            row[C.CLO_N] = float(seg._n)  # type: ignore[attr-defined]
            row[C.CLO_OFF] = float(len(kx))
            kx += seg._kx  # type: ignore[attr-defined]
            ky += seg._ky  # type: ignore[attr-defined]
        else:
            return None
        rows.append(row)
        s0 = path._starts[len(rows)]
    first = path.segments[0]
    xe, ye, pe, _ = path.end_pose
    ends = EndRow.pack(
        length=path.length, x_start=first.x0, y_start=first.y0, psi_start=first.psi0,
        cos_start=path._cos_start, sin_start=path._sin_start,
        x_end=xe, y_end=ye, psi_end=pe, cos_end=path._cos_end, sin_end=path._sin_end,
    )
    knots = np.array([kx, ky]) if kx else np.zeros((2, 1))
    gl = np.array([_GL_NODES, _GL_WEIGHTS])
    return PathTable(np.array(rows), knots, ends, gl)


@jit
def _segment_pose(
    segs: Array, knots: Array, gl: Array, i: int, u: float
) -> tuple[float, float, float, float]:
    C = SegCol
    kind = segs[i, C.KIND]
    if kind == _STRAIGHT:  # Straight.pose
        return (segs[i, C.X0] + u * segs[i, C.LINE_COS], segs[i, C.Y0] + u * segs[i, C.LINE_SIN],
                segs[i, C.PSI0], 0.0)
    if kind == _ARC:  # Arc.pose
        k = segs[i, C.ARC_K]
        r = segs[i, C.ARC_R]
        psi = segs[i, C.PSI0] + k * u
        return (segs[i, C.ARC_CX] + r * math.sin(psi), segs[i, C.ARC_CY] - r * math.cos(psi),
                psi, k)
    # Clothoid.pose: from the nearest knot, 6-point Gauss-Legendre.
    k0 = segs[i, C.CLO_K0]
    dk = segs[i, C.CLO_DK]
    h = segs[i, C.CLO_H]
    n = int(segs[i, C.CLO_N])
    off = int(segs[i, C.CLO_OFF])
    p0 = segs[i, C.PSI0]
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
    E = EndRow
    if s < 0.0:
        return (ends[E.X_START] + s * ends[E.COS_START], ends[E.Y_START] + s * ends[E.SIN_START],
                ends[E.PSI_START], 0.0)
    if s > ends[E.LENGTH]:
        e = s - ends[E.LENGTH]
        return (ends[E.X_END] + e * ends[E.COS_END], ends[E.Y_END] + e * ends[E.SIN_END],
                ends[E.PSI_END], 0.0)
    n = segs.shape[0]
    lo = 0
    hi = n  # bisect_right on the segment starts
    while lo < hi:
        mid = (lo + hi) // 2
        if s < segs[mid, SegCol.S_START]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1
    if i < 0:
        i = 0
    elif i >= n:
        i = n - 1
    return _segment_pose(segs, knots, gl, i, s - segs[i, SegCol.S_START])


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
    """:func:`speed_state` of ``profile`` (``CompiledReference.profile``, rows
    :class:`ProfileRow`)."""
    P = ProfileRow
    return speed_state(profile[P.ACCEL], profile[P.CRUISE_SPEED], profile[P.RAMP_TIME],
                       profile[P.RAMP_DISTANCE], t)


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
