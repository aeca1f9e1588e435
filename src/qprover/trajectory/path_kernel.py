"""A :class:`~qprover.trajectory.path.Path` compiled to arrays, and the local projection
of :class:`~qprover.trajectory.projection.LocalProjector` on it (:mod:`qprover.compiled`).

:func:`compile_path` turns a chain of :class:`Straight`, :class:`Arc` and
:class:`Clothoid` segments into a :class:`PathTable`; :func:`project_local` is the
projector's algorithm (Newton from the previous arc position, the grid scan and the
safeguarded refinement, with the same constants) on that table. The interpreted
classes stay the reference: ``tests/test_trajectory.py`` checks that both give the same
foot points on every built-in path. A path with a segment of another type is not
compiled (:func:`compile_path` returns None) and is projected by the interpreted code.

Table layout: ``segs`` (n, 11) holds per segment ``(kind, s_start, s_end, x0, y0,
psi0, p1 .. p5)`` with kind 0 a straight (p1, p2 = cos, sin psi0), 1 an arc (p1 = k,
p2 = 1/k, p3, p4 = the centre) and 2 a clothoid (p1 = k0, p2 = dk, p3 = knot spacing,
p4 = knot count, p5 = offset of its knots in ``knots``); ``knots`` (2, m) the
clothoids' knot positions; ``ends`` the total length and the start and end poses with
their cosines and sines; ``gl`` (2, 6) the Gauss-Legendre nodes and weights.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..compiled import jit
from .geometry import _GL_NODES, _GL_WEIGHTS, Arc, Clothoid, Straight
from .path import Path

__all__ = [
    "PathTable",
    "compile_path",
    "path_pose",
    "project_local",
    "project_track",
    "sample_track",
    "speed_law",
]

Array = NDArray[np.float64]

# The constants of projection.py (kept equal; the tests compare both projectors).
_MAX_NEWTON = 12
_MAX_STEP = 0.25  # [m]
_TOL = 1e-10  # [m]
_SCAN_STEP = 0.01  # [m]


class PathTable(NamedTuple):
    """The arrays of one compiled path (see the module docstring)."""

    segs: Array
    knots: Array
    ends: Array
    gl: Array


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


@jit
def _residual(
    segs: Array, knots: Array, ends: Array, gl: Array, x: float, y: float, s: float
) -> tuple[float, float]:
    px, py, psi, k = path_pose(segs, knots, ends, gl, s)
    c = math.cos(psi)
    sn = math.sin(psi)
    dx = x - px
    dy = y - py
    return dx * c + dy * sn, -1.0 + k * (dy * c - dx * sn)


@jit
def _refine(
    segs: Array, knots: Array, ends: Array, gl: Array, x: float, y: float, a: float, b: float
) -> float:
    ga, _ = _residual(segs, knots, ends, gl, x, y, a)
    gb, _ = _residual(segs, knots, ends, gl, x, y, b)
    if ga <= 0.0:
        return a
    if gb >= 0.0:
        return b
    s = 0.5 * (a + b)
    for _ in range(100):
        g, gp = _residual(segs, knots, ends, gl, x, y, s)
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


@jit
def project_local(
    segs: Array, knots: Array, ends: Array, gl: Array, x: float, y: float, s0: float,
    lo: float, hi: float,
) -> tuple[float, float, float, float, float, float, bool]:
    """:meth:`LocalProjector.project` from arc position s0 [m] in the window ``[lo, hi]``.

    Returns ``(s_arc, d, x_foot, y_foot, psi, curvature, used_scan)``.
    """
    s = s0
    found = False
    px = py = psi = k = 0.0
    for _ in range(_MAX_NEWTON):  # LocalProjector._newton
        px, py, psi, k = path_pose(segs, knots, ends, gl, s)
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
    if not found:  # LocalProjector._scan
        n = max(2, math.ceil((hi - lo) / _SCAN_STEP))
        h = (hi - lo) / n
        best_i = 0
        best = math.inf
        for i in range(n + 1):
            qx, qy, _, _ = path_pose(segs, knots, ends, gl, lo + i * h)
            d2 = (x - qx) ** 2 + (y - qy) ** 2
            if d2 < best:
                best = d2
                best_i = i
        a = lo + max(best_i - 1, 0) * h
        b = lo + min(best_i + 1, n) * h
        s = _refine(segs, knots, ends, gl, x, y, a, b)
        px, py, psi, k = path_pose(segs, knots, ends, gl, s)
    d = (y - py) * math.cos(psi) - (x - px) * math.sin(psi)
    return s, d, px, py, psi, k, not found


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
    s = s0
    scans = 0
    for i in range(xs.shape[0]):
        s, d, px, py, psi, k, scanned = project_local(
            segs, knots, ends, gl, xs[i], ys[i], s, s - window_back, s + window_ahead
        )
        out[i, 0] = s
        out[i, 1] = d
        out[i, 2] = px
        out[i, 3] = py
        out[i, 4] = psi
        out[i, 5] = k
        if scanned:
            scans += 1
    return scans


@jit
def speed_law(profile: Array, t: float) -> tuple[float, float, float]:
    """:class:`~qprover.trajectory.speed_profile.SpeedProfile` at time t [s]: ``(v*
    [m/s], s* [m], dv*/dt [m/s^2])``, with ``profile = (accel, cruise speed, ramp time,
    ramp distance, ...)`` (``CompiledReference.profile``)."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < profile[2]:
        v = profile[0] * t
        return v, 0.5 * v * t, profile[0]
    v = profile[1]
    return v, profile[3] + v * (t - profile[2]), 0.0


@jit
def sample_track(
    segs: Array, knots: Array, ends: Array, gl: Array, profile: Array, ts: Array, out: Array
) -> None:
    """:meth:`PathReference.sample` at each time of ``ts``: ``out`` (n, 7) rows
    ``(x, y, psi, v, curvature, s_arc, accel)``."""
    for i in range(ts.shape[0]):
        v, s, a = speed_law(profile, ts[i])
        x, y, psi, k = path_pose(segs, knots, ends, gl, s)
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = psi
        out[i, 3] = v
        out[i, 4] = k
        out[i, 5] = s
        out[i, 6] = a
