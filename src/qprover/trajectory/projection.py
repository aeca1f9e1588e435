"""Local projection of a point onto a path, robust on self-crossing paths.

A global nearest-point search is ambiguous where a path crosses itself (the
figure-eight's centre) or comes back near itself: two branches are equally near, and
the projection could jump from one to the other. :class:`LocalProjector` instead tracks
the arc position: it remembers the last foot point and only searches a window
``[s_prev - window_back, s_prev + window_ahead]`` around it. The window must be shorter
than the arc length between two branches that pass near each other (half a loop of the
smallest closed loop): the defaults (0.5 m back, 1.5 m ahead) suit every built-in
reference.

Algorithm (per call):

1. Newton's method on the along-track residual ``g(s) = (q - p(s)) . T(s)`` from the
   previous arc position, with ``g'(s) = -1 + kappa(s) d`` (d the signed distance),
   steps clamped to 0.25 m. At the control rate the foot point moves by millimetres
   and this converges in one to three iterations.
2. If Newton leaves the window, meets a point where ``g' >= 0`` (beyond the centre of
   curvature, not a minimum) or does not converge in 12 iterations, the window is
   scanned on a 1 cm grid for the nearest point, and a safeguarded Newton / bisection
   on ``g`` inside the grid bracket refines it.

A path made of the built-in segment types is projected by the compiled form of this
algorithm (:func:`qprover.trajectory.path_kernel.project_local`);
the methods below are its interpreted reference (``compiled=False``) and serve paths
with other segment types.
"""

from __future__ import annotations

import math

from ..validation import check_range
from .base import Projection
from .path import Path
from .path_kernel import compile_path, project_local

__all__ = ["LocalProjector"]

_MAX_NEWTON = 12
_MAX_STEP = 0.25  # [m] largest Newton step
_TOL = 1e-10  # [m] convergence of the arc position
_SCAN_STEP = 0.01  # [m] grid of the fallback scan
_tuple_new = tuple.__new__  # builds the named tuple without its Python-level __new__


class LocalProjector:
    """Stateful projector onto one path.

    Parameters
    ----------
    path : Path
        The path.
    window_back, window_ahead : float
        Search window behind and ahead of the previous arc position [m].
    compiled : bool
        Use the compiled projection when the path's segments allow it (default True).
    """

    __slots__ = ("_table", "arc_position", "fallbacks", "path", "window_ahead", "window_back")

    def __init__(self, path: Path, window_back: float = 0.5, window_ahead: float = 1.5,
                 compiled: bool = True):
        self.path = path
        self._table = compile_path(path) if compiled else None
        self.window_back = check_range("LocalProjector", "window_back", window_back, gt=0.0,
                                       unit="m")
        self.window_ahead = check_range("LocalProjector", "window_ahead", window_ahead,
                                        gt=0.0, unit="m")
        #: The arc position of the last projection [m]: the next search starts there (a
        #: compiled caller that projects by itself writes its answer back here).
        self.arc_position = 0.0
        #: How many calls needed the fallback scan (for diagnostics and tests).
        self.fallbacks = 0

    def reset(self, s_arc: float = 0.0) -> None:
        """Restart the tracking at arc position ``s_arc`` [m]."""
        self.arc_position = float(s_arc)
        self.fallbacks = 0

    def _newton(
        self, x: float, y: float, s: float, lo: float, hi: float
    ) -> tuple[float, float, float, float, float] | None:
        """Newton on g from s; returns (s, px, py, psi, kappa) of the foot, or None.

        The iteration stops when the next step would be below the tolerance, and returns
        the pose it has just evaluated, so a converged call costs one pose evaluation
        more than the number of steps taken.
        """
        pose = self.path.pose
        for _ in range(_MAX_NEWTON):
            px, py, psi, k = pose(s)
            c = math.cos(psi)
            sn = math.sin(psi)
            dx = x - px
            dy = y - py
            g = dx * c + dy * sn
            gp = -1.0 + k * (dy * c - dx * sn)
            if gp > -1e-3:
                return None  # not a minimum of the distance
            step = -g / gp
            if -_TOL < step < _TOL:
                return (s, px, py, psi, k)
            if step > _MAX_STEP:
                step = _MAX_STEP
            elif step < -_MAX_STEP:
                step = -_MAX_STEP
            s += step
            if s < lo or s > hi:
                return None
        return None

    def _scan(self, x: float, y: float, lo: float, hi: float) -> float:
        pose = self.path.pose
        n = max(2, math.ceil((hi - lo) / _SCAN_STEP))
        h = (hi - lo) / n
        best_i = 0
        best = math.inf
        for i in range(n + 1):
            px, py, _, _ = pose(lo + i * h)
            d2 = (x - px) ** 2 + (y - py) ** 2
            if d2 < best:
                best = d2
                best_i = i
        a = lo + max(best_i - 1, 0) * h
        b = lo + min(best_i + 1, n) * h
        return self._refine(x, y, a, b)

    def _residual(self, x: float, y: float, s: float) -> tuple[float, float]:
        px, py, psi, k = self.path.pose(s)
        c = math.cos(psi)
        sn = math.sin(psi)
        dx = x - px
        dy = y - py
        return dx * c + dy * sn, -1.0 + k * (dy * c - dx * sn)

    def _refine(self, x: float, y: float, a: float, b: float) -> float:
        """Minimise the distance on [a, b]: safeguarded Newton on g (g decreasing)."""
        ga, _ = self._residual(x, y, a)
        gb, _ = self._residual(x, y, b)
        if ga <= 0.0:
            return a  # the distance increases from a on: the minimum is at a
        if gb >= 0.0:
            return b
        s = 0.5 * (a + b)
        for _ in range(100):
            g, gp = self._residual(x, y, s)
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

    @property
    def compiled(self) -> bool:
        """Whether :meth:`project` runs the compiled projection."""
        return self._table is not None

    def project(self, x: float, y: float) -> Projection:
        """Project (x, y) [m] on the path near the last arc position; see the module doc."""
        s0 = self.arc_position
        lo = s0 - self.window_back
        hi = s0 + self.window_ahead
        tab = self._table
        if tab is not None:
            s, d, px, py, psi, k, scanned = project_local(
                tab.segs, tab.knots, tab.ends, tab.gl, float(x), float(y), s0, lo, hi
            )
            if scanned:
                self.fallbacks += 1
            self.arc_position = s
            return _tuple_new(Projection, (s, d, px, py, psi, k))  # type: ignore[no-any-return]
        found = self._newton(x, y, s0, lo, hi)
        if found is None:
            self.fallbacks += 1
            s = self._scan(x, y, lo, hi)
            px, py, psi, k = self.path.pose(s)
        else:
            s, px, py, psi, k = found
        self.arc_position = s
        d = (y - py) * math.cos(psi) - (x - px) * math.sin(psi)
        return Projection(s, d, px, py, psi, k)
