"""Arc-length parametrised path segments: straight lines, circular arcs and clothoids.

Every segment is a planar curve of constant or linearly varying curvature, given by its
start pose and its length, and parametrised by the arc length ``u`` from its start
(``0 <= u <= length``). Curvature is positive to the left (counter-clockwise turning),
as the heading psi (``docs/theory.md``, *Conventions*).

* :class:`Straight` and :class:`Arc` have exact closed forms.
* :class:`Clothoid` (curvature linear in u) has an exact heading; its position is the
  integral of ``(cos psi, sin psi)``, evaluated from a table of knots (every
  :data:`CLOTHOID_KNOT_SPACING` or closer, each computed by composite Gauss-Legendre
  quadrature) plus a 6-point Gauss-Legendre rule from the nearest knot. The integrand is
  entire and the interval at most a few millimetres, so the result is exact to rounding
  (checked against scipy's Fresnel integrals in the tests).

The methods take and return plain floats: they are evaluated at every control step.
"""

from __future__ import annotations

import math
from typing import ClassVar, Protocol

import numpy as np

from ..compiled import jit
from ..errors import ParameterError
from ..validation import check_finite, check_range

__all__ = ["CLOTHOID_KNOT_SPACING", "Arc", "Clothoid", "Segment", "Straight"]

#: Largest spacing of the precomputed knots of a clothoid [m].
CLOTHOID_KNOT_SPACING = 0.005

# 6-point Gauss-Legendre nodes and weights on [0, 1].
_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)
_GL_NODES = tuple(float(0.5 * (x + 1.0)) for x in _GL_X)
_GL_WEIGHTS = tuple(float(0.5 * w) for w in _GL_W)
_GL_NODE_ARRAY = np.array(_GL_NODES)
_GL_WEIGHT_ARRAY = np.array(_GL_WEIGHTS)
#: Gauss-Legendre pieces per knot interval of :func:`clothoid_knots`.
CLOTHOID_PIECES = 4


@jit
def clothoid_knots(
    x0: float, y0: float, psi0: float, k0: float, dk: float, h: float, n: int,
    nodes: np.ndarray, weights: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The clothoid's knot positions ``x[i], y[i]`` [m] at arc lengths ``i h``, i = 0..n.

    Each interval integrates ``(cos psi, sin psi)``, ``psi(u) = psi0 + u (k0 + dk u / 2)``
    [rad] with curvature rate ``dk`` [1/m^2], by :data:`CLOTHOID_PIECES` 6-point
    Gauss-Legendre pieces (``nodes`` and ``weights`` on [0, 1]), summed from the start
    ``(x0, y0)`` (compiled: it runs for every knot of every clothoid a loop builds).
    """
    kx = np.empty(n + 1)
    ky = np.empty(n + 1)
    kx[0] = x0
    ky[0] = y0
    hp = h / CLOTHOID_PIECES
    for i in range(n):
        u0 = i * h
        sx = 0.0
        sy = 0.0
        for p in range(CLOTHOID_PIECES):
            a = u0 + p * hp
            for j in range(nodes.shape[0]):
                u = a + nodes[j] * hp
                psi = psi0 + u * (k0 + 0.5 * dk * u)
                sx += weights[j] * math.cos(psi)
                sy += weights[j] * math.sin(psi)
        kx[i + 1] = kx[i] + sx * hp
        ky[i + 1] = ky[i] + sy * hp
    return kx, ky

Pose = tuple[float, float, float, float]
"""(x [m], y [m], psi [rad], curvature [1/m]) of a point of a path."""


class Segment(Protocol):
    """One piece of a path, parametrised by its own arc length u in [0, length] [m]."""

    length: float
    x0: float
    y0: float
    psi0: float

    def pose(self, u: float) -> Pose:
        """(x, y, psi, curvature) at arc length u [m] from the segment's start."""
        ...

    @property
    def kappa_start(self) -> float:
        """Curvature at u = 0 [1/m]."""
        ...

    @property
    def kappa_end(self) -> float:
        """Curvature at u = length [1/m]."""
        ...

    @property
    def psi_end(self) -> float:
        """Heading at u = length [rad]."""
        ...


def _check_start(owner: str, x0: float, y0: float, psi0: float) -> tuple[float, float, float]:
    return (
        check_finite(owner, "x0", x0),
        check_finite(owner, "y0", y0),
        check_finite(owner, "psi0", psi0),
    )


class _SegmentBase:
    """What the built-in segments share: a curvature linear in u, from
    :attr:`kappa_start` to :attr:`kappa_end` (constant on a straight and an arc).

    A subclass names its constructor's parameters in ``_PARAMS`` (its repr) and the
    attributes that hold its start and end curvatures in ``_KAPPA``.
    """

    __slots__ = ()
    _PARAMS: ClassVar[tuple[str, ...]]
    _KAPPA: ClassVar[tuple[str, str]]
    length: float
    x0: float
    y0: float
    psi0: float

    def __repr__(self) -> str:
        args = ", ".join(f"{name}={getattr(self, name):g}" for name in self._PARAMS)
        return f"{type(self).__name__}({args})"

    @property
    def kappa_start(self) -> float:
        """Curvature at the start [1/m]."""
        return float(getattr(self, self._KAPPA[0]))

    @property
    def kappa_end(self) -> float:
        """Curvature at the end [1/m]."""
        return float(getattr(self, self._KAPPA[1]))

    @property
    def psi_end(self) -> float:
        """Heading at the end [rad]: the start heading plus the length times the mean
        curvature (exact for a linear curvature)."""
        return self.psi0 + 0.5 * (self.kappa_start + self.kappa_end) * self.length


class Straight(_SegmentBase):
    """A straight segment of ``length`` [m] from (x0, y0) [m] at heading psi0 [rad]."""

    __slots__ = ("_c", "_s", "length", "psi0", "x0", "y0")
    _PARAMS = ("length", "x0", "y0", "psi0")
    _KAPPA = ("curvature", "curvature")
    #: Curvature [1/m]: 0.
    curvature: ClassVar[float] = 0.0

    def __init__(self, length: float, x0: float = 0.0, y0: float = 0.0, psi0: float = 0.0):
        self.length = check_range("Straight", "length", length, gt=0.0, unit="m")
        self.x0, self.y0, self.psi0 = _check_start("Straight", x0, y0, psi0)
        self._c = math.cos(self.psi0)
        self._s = math.sin(self.psi0)

    def pose(self, u: float) -> Pose:
        """(x, y, psi, curvature) at arc length u [m]."""
        return (self.x0 + u * self._c, self.y0 + u * self._s, self.psi0, 0.0)


class Arc(_SegmentBase):
    """A circular arc of ``length`` [m] and signed ``curvature`` [1/m] (> 0 turns left)."""

    __slots__ = ("_cx", "_cy", "_r", "curvature", "length", "psi0", "x0", "y0")
    _PARAMS = ("length", "curvature", "x0", "y0", "psi0")
    _KAPPA = ("curvature", "curvature")

    def __init__(
        self, length: float, curvature: float, x0: float = 0.0, y0: float = 0.0, psi0: float = 0.0
    ):
        self.length = check_range("Arc", "length", length, gt=0.0, unit="m")
        k = check_finite("Arc", "curvature", curvature)
        if k == 0.0:
            raise _zero_curvature("Arc")
        self.curvature = k
        self.x0, self.y0, self.psi0 = _check_start("Arc", x0, y0, psi0)
        self._r = 1.0 / k  # signed radius [m]
        # Centre of the circle: to the left of the start heading for k > 0.
        self._cx = self.x0 - self._r * math.sin(self.psi0)
        self._cy = self.y0 + self._r * math.cos(self.psi0)

    def pose(self, u: float) -> Pose:
        """(x, y, psi, curvature) at arc length u [m]."""
        psi = self.psi0 + self.curvature * u
        return (
            self._cx + self._r * math.sin(psi),
            self._cy - self._r * math.cos(psi),
            psi,
            self.curvature,
        )


def _zero_curvature(owner: str) -> ParameterError:
    return ParameterError(
        f"{owner}.curvature = 0.0: expected a nonzero curvature [1/m] (use Straight)"
    )


class Clothoid(_SegmentBase):
    """A clothoid (Euler spiral) of ``length`` [m], curvature linear from k0 to k1 [1/m].

    The heading is exact: ``psi(u) = psi0 + k0 u + (k1 - k0) u^2 / (2 length)``. The
    position integrates ``(cos psi, sin psi)`` from a precomputed knot with a 6-point
    Gauss-Legendre rule (see the module docstring).
    """

    __slots__ = ("_h", "_kx", "_ky", "_n", "dk", "k0", "k1", "length", "psi0", "x0", "y0")
    _PARAMS = ("length", "k0", "k1", "x0", "y0", "psi0")
    _KAPPA = ("k0", "k1")

    def __init__(
        self,
        length: float,
        k0: float,
        k1: float,
        x0: float = 0.0,
        y0: float = 0.0,
        psi0: float = 0.0,
    ):
        self.length = check_range("Clothoid", "length", length, gt=0.0, unit="m")
        self.k0 = check_finite("Clothoid", "k0", k0)
        self.k1 = check_finite("Clothoid", "k1", k1)
        self.x0, self.y0, self.psi0 = _check_start("Clothoid", x0, y0, psi0)
        self.dk = (self.k1 - self.k0) / self.length  # curvature rate [1/m^2]
        n = max(1, math.ceil(self.length / CLOTHOID_KNOT_SPACING))
        self._n = n
        self._h = self.length / n  # knot spacing [m]
        kx, ky = clothoid_knots(self.x0, self.y0, self.psi0, self.k0, self.dk, self._h, n,
                                _GL_NODE_ARRAY, _GL_WEIGHT_ARRAY)
        self._kx: list[float] = kx.tolist()  # plain floats: pose() is the hot path
        self._ky: list[float] = ky.tolist()

    def _heading(self, u: float) -> float:
        return self.psi0 + u * (self.k0 + 0.5 * self.dk * u)

    def pose(self, u: float) -> Pose:
        """(x, y, psi, curvature) at arc length u [m], 0 <= u <= length."""
        i = int(u / self._h + 0.5)  # nearest knot
        if i < 0:
            i = 0
        elif i > self._n:
            i = self._n
        ui = i * self._h
        du = u - ui
        x = self._kx[i]
        y = self._ky[i]
        if du != 0.0:
            # Inline 6-point GL from the knot (the hot path).
            k0 = self.k0
            hd = 0.5 * self.dk
            p0 = self.psi0
            sx = 0.0
            sy = 0.0
            for xn, wn in zip(_GL_NODES, _GL_WEIGHTS, strict=True):
                v = ui + xn * du
                psi = p0 + v * (k0 + hd * v)
                sx += wn * math.cos(psi)
                sy += wn * math.sin(psi)
            x += sx * du
            y += sy * du
        return (x, y, self._heading(u), self.k0 + self.dk * u)
