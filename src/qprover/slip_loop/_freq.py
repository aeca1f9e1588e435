"""Frequency-response helpers on SISO transfer functions (plain numpy).

A transfer function is held as its numerator and denominator coefficients (descending
powers) and evaluated with ``numpy.polyval`` at ``s = j w`` (continuous) or
``z = exp(j w T)`` (discrete).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError

#: Points per decade of the default frequency grids.
POINTS_PER_DECADE = 250


@dataclass(frozen=True)
class Rational:
    """A SISO transfer function as coefficient arrays and its sampling period."""

    num: NDArray[np.float64]
    den: NDArray[np.float64]
    dt: float  # 0 for continuous time [s]

    @classmethod
    def of(cls, sys: control.LTI) -> Rational:
        if not isinstance(sys, control.LTI):
            raise ParameterError(f"loop = {sys!r}: expected a python-control LTI system")
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise ParameterError(
                f"loop has {sys.ninputs} inputs and {sys.noutputs} outputs: expected SISO"
            )
        tf = sys if isinstance(sys, control.TransferFunction) else control.ss2tf(sys)
        num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
        den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
        dt = float(tf.dt) if control.isdtime(tf, strict=True) else 0.0
        if dt is True or not math.isfinite(dt) or dt < 0.0:  # dt=True: unspecified
            raise ParameterError(f"loop.dt = {tf.dt!r}: expected 0 or a sampling period > 0")
        return cls(num=num, den=den, dt=dt)

    @property
    def discrete(self) -> bool:
        return self.dt > 0.0

    @property
    def nyquist(self) -> float:
        """pi / T [rad/s] for a discrete system, inf otherwise."""
        return math.pi / self.dt if self.discrete else math.inf

    def point(self, w: NDArray[np.float64] | float) -> NDArray[np.complex128]:
        """The complex variable at frequency w [rad/s]: j w or exp(j w T)."""
        w = np.asarray(w, dtype=float)
        return np.asarray(np.exp(1j * w * self.dt) if self.discrete else 1j * w, dtype=complex)

    def __call__(self, w: NDArray[np.float64] | float) -> NDArray[np.complex128]:
        """Frequency response at w [rad/s]."""
        x = self.point(w)
        return np.asarray(np.polyval(self.num, x) / np.polyval(self.den, x))

    def closed_loop_poles(self) -> NDArray[np.complex128]:
        """Roots of den + num: the poles of L / (1 + L)."""
        n = max(self.num.size, self.den.size)
        char = np.zeros(n)
        char[n - self.den.size:] += self.den
        char[n - self.num.size:] += self.num
        nz = np.flatnonzero(char)
        if nz.size == 0:
            raise ParameterError("1 + L is identically zero: no closed loop")
        return np.asarray(np.roots(char[nz[0]:]), dtype=complex)

    def closed_loop_stable(self) -> bool:
        p = self.closed_loop_poles()
        if p.size == 0:
            return True
        if self.discrete:
            return bool(np.max(np.abs(p)) < 1.0)
        return bool(np.max(p.real) < 0.0)

    def characteristic_frequencies(self) -> NDArray[np.float64]:
        """|poles| and |zeros| as frequencies [rad/s], those at 0 (or z = 1, z = 0) left out."""
        roots = np.concatenate([np.roots(self.num), np.roots(self.den)])
        if self.discrete:
            roots = roots[np.abs(roots) > 1e-12]
            roots = np.log(roots.astype(complex)) / self.dt
        mags = np.abs(roots)
        return np.asarray(mags[mags > 1e-9], dtype=float)


def frequency_grid(sys: Rational, points_per_decade: int = POINTS_PER_DECADE
                   ) -> NDArray[np.float64]:
    """A log grid [rad/s] wide enough to hold the crossovers and the peak of |S|.

    Starts three decades around the poles and zeros and widens until |L| is large at the
    low end and small (or flat) at the high end; a discrete grid ends at pi / T.
    """
    freqs = sys.characteristic_frequencies()
    lo = float(freqs.min()) if freqs.size else 1.0
    hi = float(freqs.max()) if freqs.size else 1.0
    w_lo, w_hi = lo * 1e-3, hi * 1e3
    if sys.discrete:
        w_hi = sys.nyquist
        w_lo = min(w_lo, w_hi * 1e-6)
    else:
        for _ in range(12):
            a, b = abs(sys(w_hi)[()]), abs(sys(10.0 * w_hi)[()])
            if a < 0.05 or abs(b / a - 1.0) < 0.01:
                break
            w_hi *= 10.0
    for _ in range(12):
        if abs(sys(w_lo)[()]) > 20.0:
            break
        a, b = abs(sys(w_lo)[()]), abs(sys(0.1 * w_lo)[()])
        if abs(b / a - 1.0) < 0.01:  # flat: no integrator, nothing more to find
            break
        w_lo *= 0.1
    n = max(math.ceil(math.log10(w_hi / w_lo) * points_per_decade), 50)
    return np.geomspace(w_lo, w_hi, n)
