"""Stability margins of the slip loop: gain and phase margins, crossover, Ms, bandwidth.

:func:`loop_margins` works on any SISO python-control loop (continuous or discrete). It
evaluates L on a dense log grid (:func:`~qprover.slip_loop._freq.frequency_grid`) and
refines every crossing with a bracketed root finder:

* gain crossover ``|L(j wc)| = 1``; the phase margin ``PM = 180 + arg L(j wc)`` [deg],
  wrapped to (-180, 180], is the smallest over the crossovers and ``wc`` the frequency
  that gives it;
* phase crossover where L is real and negative; ``GM = 1 / |L|`` there, the smallest;
  a discrete loop is also tested at the Nyquist frequency, where L is real;
* ``Ms = max |S(j w)|`` from ``S = 1 / (1 + L)`` itself (python-control's
  ``stability_margins`` reports an infinite stability margin for some PI loops);
* the closed-loop bandwidth: the first frequency where ``|T| = |L / (1 + L)|`` falls
  below ``|T(0)| / sqrt(2)`` (-3 dB);
* stability from the closed-loop poles (roots of den + num), not from the margins.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, minimize_scalar

from ..angles import wrap_angle
from ..errors import ParameterError
from ..terramechanics import SLIP_SPEED_FLOOR, Soil
from ..validation import as_finite_array, check_range
from ..vehicle import VehicleParams
from ._freq import Rational, frequency_grid
from .loop import PIGains, SampleHold, loop_transfer, sampling_label
from .plant import operating_point

__all__ = [
    "LoopMargins",
    "MarginMap",
    "MarginRow",
    "analyze",
    "critical_speed",
    "loop_margins",
    "margin_map",
]

_INV_SQRT2 = 1.0 / math.sqrt(2.0)


def _db(ratio: float) -> float:
    """A gain ratio in dB, 20 log10; inf stays inf."""
    return 20.0 * math.log10(ratio) if math.isfinite(ratio) else math.inf


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one open loop L (frequencies in rad/s).

    Attributes
    ----------
    gm : float
        Gain margin [-] (a ratio, not dB); ``inf`` when L never crosses the negative
        real axis.
    w_gm : float or None
        Phase-crossover frequency of ``gm`` [rad/s]; None when ``gm`` is infinite.
    pm_deg : float
        Phase margin [deg]; ``inf`` when |L| never crosses 1.
    wc : float or None
        Gain-crossover frequency of ``pm_deg`` [rad/s]; None when there is none.
    ms : float
        Sensitivity peak ``max |S(j w)|`` [-] over the grid, refined: the H-infinity
        norm of S, so ``inf`` when the closed loop is unstable.
    w_ms : float or None
        Frequency of the peak [rad/s]; ``inf`` when the supremum is the limit at infinite
        frequency (``|S| -> 1`` for a strictly proper continuous L); None when ``ms`` is
        infinite.
    bandwidth : float or None
        Closed-loop bandwidth [rad/s]: the first frequency where |T| falls to half power
        (1 / sqrt 2, -3.01 dB) of its DC gain; None when it stays above up to the end of
        the grid (the Nyquist frequency of a discrete loop).
    stable : bool
        All closed-loop poles in the open left half plane (inside the unit circle).
    """

    gm: float
    w_gm: float | None
    pm_deg: float
    wc: float | None
    ms: float
    w_ms: float | None
    bandwidth: float | None
    stable: bool

    @property
    def gm_db(self) -> float:
        """Gain margin in dB (``inf`` when infinite)."""
        return _db(self.gm)


def _refine(f: Any, a: float, b: float) -> float:
    """Root of f(log w) between frequencies a and b [rad/s] (a sign change)."""
    la, lb = math.log(a), math.log(b)
    fa, fb = f(la), f(lb)
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    return math.exp(brentq(f, la, lb, xtol=1e-13, rtol=1e-14, maxiter=200))


def _dc_closed_loop_gain(L: Rational, lowest: float) -> float:
    """|T| = |L / (1 + L)| at DC (s = 0, z = 1): 1 when L has a pole there; ``lowest``
    (|T| at the grid's lowest frequency) when L is 0 / 0 there."""
    x = 1.0 if L.discrete else 0.0
    num, den = float(np.polyval(L.num, x)), float(np.polyval(L.den, x))
    if den == 0.0:
        return 1.0 if num != 0.0 else lowest
    l0 = num / den
    return abs(l0 / (1.0 + l0)) if l0 != -1.0 else math.inf


def _wrap_pm(angle_rad: float) -> float:
    """Phase margin [deg] from arg L [rad]: 180 deg + arg, wrapped to (-180, 180]."""
    return math.degrees(wrap_angle(math.pi + angle_rad))


def loop_margins(
    loop: control.LTI, omega: NDArray[np.float64] | None = None
) -> LoopMargins:
    """Gain and phase margins, crossover, Ms and bandwidth of a SISO open loop.

    Parameters
    ----------
    loop : control.LTI
        The open loop L (``TransferFunction`` or ``StateSpace``, continuous or
        discrete). Negative unity feedback is assumed.
    omega : array, optional
        Frequency grid [rad/s] (increasing, > 0); default: a dense log grid around the
        poles and zeros, widened until |L| is large at the low end and small at the high
        end, ending at pi / T for a discrete loop.

    Returns
    -------
    LoopMargins
    """
    L = Rational.of(loop)
    if omega is None:
        w = frequency_grid(L)
    else:
        w = as_finite_array("omega", omega)
        if w.ndim != 1 or w.size < 3 or np.any(w <= 0.0) or np.any(np.diff(w) <= 0.0):
            raise ParameterError(
                "omega: expected an increasing 1-d array of at least 3 frequencies > 0 [rad/s]"
            )
        if L.discrete and w[-1] > L.nyquist * (1.0 + 1e-12):
            raise ParameterError(
                f"omega reaches {w[-1]:g} rad/s: expected <= pi / T = {L.nyquist:g} rad/s"
            )
    Lw = L(w)
    mag = np.abs(Lw)
    if not np.all(np.isfinite(mag)):
        raise ParameterError(
            "L is infinite on the frequency grid (a pole on the imaginary axis or the unit "
            "circle away from 0): expected a loop with at most an integrator"
        )

    def logmag(lw: float) -> float:
        return float(np.log(abs(L(math.exp(lw))[()])))

    def imag(lw: float) -> float:
        return float(L(math.exp(lw))[()].imag)

    # gain crossovers
    g = np.log(mag)
    idx = np.flatnonzero((g[:-1] > 0.0) != (g[1:] > 0.0))
    pm_deg, wc = math.inf, None
    for i in idx:
        wx = _refine(logmag, w[i], w[i + 1])
        pm = _wrap_pm(float(np.angle(L(wx)[()])))
        if pm < pm_deg:
            pm_deg, wc = pm, wx

    # phase crossovers: L real and negative
    im = Lw.imag
    cands: list[float] = []
    for i in np.flatnonzero((im[:-1] > 0.0) != (im[1:] > 0.0)):
        wx = _refine(imag, w[i], w[i + 1])
        if L(wx)[()].real < 0.0:
            cands.append(wx)
    if L.discrete:
        ln = L(L.nyquist)[()]
        if ln.real < 0.0 and abs(ln.imag) <= 1e-9 * abs(ln):
            cands.append(L.nyquist)
    gm, w_gm = math.inf, None
    for wx in cands:
        a = float(abs(L(wx)[()]))
        if a > 0.0 and 1.0 / a < gm:
            gm, w_gm = 1.0 / a, wx

    # sensitivity peak from S itself
    s_mag = 1.0 / np.abs(1.0 + Lw)
    k = int(np.argmax(s_mag))
    ms, w_ms = float(s_mag[k]), float(w[k])  # meaningful only for a stable loop
    if 0 < k < w.size - 1:
        res = minimize_scalar(
            lambda lw: -1.0 / abs(1.0 + L(math.exp(lw))[()]),
            bounds=(math.log(w[k - 1]), math.log(w[k + 1])),
            method="bounded",
            options={"xatol": 1e-10},
        )
        if -res.fun > ms:
            ms, w_ms = float(-res.fun), float(math.exp(res.x))
    if not L.discrete:  # the supremum may sit at w -> infinity: |S| -> 1 / |1 + L(inf)|
        n_num = np.trim_zeros(L.num, "f").size
        n_den = np.trim_zeros(L.den, "f").size
        l_inf = 0.0 if n_num < n_den else float(L.num[-n_num] / L.den[-n_den])
        s_inf = 1.0 / abs(1.0 + l_inf) if l_inf != -1.0 else math.inf
        if s_inf > ms:
            ms, w_ms = s_inf, math.inf

    # closed-loop bandwidth: |T| at half power (1 / sqrt 2, -3.01 dB) of its DC gain
    t_mag = mag / np.abs(1.0 + Lw)
    t_ref = _dc_closed_loop_gain(L, float(t_mag[0])) * _INV_SQRT2
    below = np.flatnonzero(t_mag < t_ref)
    bandwidth = None
    if below.size and below[0] > 0:
        j = int(below[0])

        def t_db(lw: float) -> float:
            x = L(math.exp(lw))[()]
            return float(np.log(abs(x / (1.0 + x)) / t_ref))

        bandwidth = _refine(t_db, w[j - 1], w[j])

    stable = L.closed_loop_stable()
    return LoopMargins(
        gm=gm,
        w_gm=w_gm,
        pm_deg=pm_deg,
        wc=wc,
        ms=ms if stable else math.inf,
        w_ms=w_ms if stable else None,
        bandwidth=bandwidth,
        stable=stable,
    )


def _json_float(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass(frozen=True)
class MarginRow:
    """Margins of the slip loop at one operating point and gain set (``margins.json``).

    Attributes
    ----------
    v0 : float
        Forward speed [m/s].
    s0 : float
        Slip rate [-].
    kp, ki : float
        PI gains [N m], [N m/s].
    sampling : str
        ``"continuous"`` or the hold's label (``"c2d 1000 Hz"``).
    gm : float
        Gain margin [-] (inf: no phase crossover).
    pm_deg : float
        Phase margin [deg] (inf: no gain crossover).
    wc : float or None
        Gain-crossover frequency [rad/s].
    ms : float
        Sensitivity peak [-] (inf: unstable closed loop).
    bandwidth : float or None
        Closed-loop half-power bandwidth [rad/s] (:class:`LoopMargins`).
    stable : bool
        Closed-loop poles stable.
    """

    v0: float
    s0: float
    kp: float
    ki: float
    sampling: str
    gm: float
    pm_deg: float
    wc: float | None
    ms: float
    bandwidth: float | None
    stable: bool

    @property
    def gm_db(self) -> float:
        """Gain margin in dB (inf when infinite)."""
        return _db(self.gm)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict; infinite or undefined values are ``None`` (JSON null)."""
        d = asdict(self)
        for key in ("gm", "pm_deg", "wc", "ms", "bandwidth"):
            d[key] = _json_float(d[key])
        d["gm_db"] = _json_float(self.gm_db)
        return d


def analyze(
    vehicle: VehicleParams,
    soil: Soil,
    v0: float,
    s0: float,
    gains: PIGains,
    sampling: SampleHold | None = None,
    *,
    floor: float = SLIP_SPEED_FLOOR,
) -> MarginRow:
    """Margins of the slip PI loop at one operating point.

    Parameters
    ----------
    vehicle, soil, v0, s0, floor
        The operating point, as in :func:`~qprover.slip_loop.plant`.
    gains : PIGains
        The PI gains.
    sampling : SampleHold, optional
        Sample-and-hold at the control rate; None for the continuous loop.

    Returns
    -------
    MarginRow
    """
    op = operating_point(vehicle, soil, v0, s0, floor=floor)
    m = loop_margins(loop_transfer(op, gains, sampling))
    return MarginRow(
        v0=op.v0, s0=op.s0, kp=gains.kp, ki=gains.ki, sampling=sampling_label(sampling),
        gm=m.gm, pm_deg=m.pm_deg, wc=m.wc, ms=m.ms, bandwidth=m.bandwidth, stable=m.stable,
    )


def critical_speed(
    vehicle: VehicleParams,
    soil: Soil,
    s0: float,
    gains: PIGains,
    sampling: SampleHold | None = None,
    *,
    lo: float = 0.01,
    hi: float = 5.0,
    tol: float = 1e-4,
    floor: float = SLIP_SPEED_FLOOR,
) -> float | None:
    """The speed [m/s] below which the slip loop at slip ``s0`` is unstable.

    A bisection on the stability of :func:`analyze` between ``lo`` and ``hi`` [m/s],
    to ``tol`` [m/s]; it assumes one change from unstable (below) to stable (above) in
    that bracket.

    Returns
    -------
    float or None
        The lowest speed found stable, within ``tol`` of the change; None when there is no
        change in the bracket (the loop is stable at ``lo``, or unstable at ``hi``).
    """
    lo = check_range("critical_speed", "lo", lo, gt=0.0, unit="m/s")
    hi = check_range("critical_speed", "hi", hi, gt=lo, unit="m/s")
    tol = check_range("critical_speed", "tol", tol, gt=0.0, unit="m/s")

    def stable(v: float) -> bool:
        return analyze(vehicle, soil, v, s0, gains, sampling, floor=floor).stable

    if stable(lo) or not stable(hi):
        return None
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if stable(mid):
            hi = mid
        else:
            lo = mid
    return hi


#: Fields of :class:`MarginRow` that :meth:`MarginMap.field` can return.
MAP_FIELDS = ("gm", "gm_db", "pm_deg", "wc", "ms", "bandwidth", "stable")


@dataclass(frozen=True)
class MarginMap:
    """Margins over a (v0, s0) grid for one gain set and one sampling.

    Attributes
    ----------
    v0 : tuple of float
        Speeds [m/s] (rows of the grid).
    s0 : tuple of float
        Slip rates [-] (columns).
    gains : PIGains
        The PI gains.
    sampling : str
        Sampling label.
    rows : tuple of MarginRow
        ``len(v0) * len(s0)`` rows, v0-major.
    """

    v0: tuple[float, ...]
    s0: tuple[float, ...]
    gains: PIGains
    sampling: str
    rows: tuple[MarginRow, ...]

    def field(self, name: str) -> np.ma.MaskedArray:
        """A (len(v0), len(s0)) masked array of one field; masked where infinite/None.

        ``name`` is one of :data:`MAP_FIELDS`.
        """
        if name not in MAP_FIELDS:
            raise ParameterError(f"field {name!r} is unknown: expected one of {MAP_FIELDS}")
        vals = np.empty(len(self.rows))
        mask = np.zeros(len(self.rows), dtype=bool)
        for i, r in enumerate(self.rows):
            x = getattr(r, name)
            if x is None or not math.isfinite(float(x)):
                mask[i] = True
                vals[i] = 0.0
            else:
                vals[i] = float(x)
        shape = (len(self.v0), len(self.s0))
        return np.ma.MaskedArray(vals.reshape(shape), mask=mask.reshape(shape))

    @property
    def all_stable(self) -> bool:
        """True when every operating point of the map has a stable closed loop."""
        return all(r.stable for r in self.rows)


def _grid(name: str, values: Iterable[float]) -> tuple[float, ...]:
    arr = as_finite_array(name, list(values))
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(f"{name}: expected a non-empty 1-d sequence")
    return tuple(float(x) for x in arr)


def margin_map(
    vehicle: VehicleParams,
    soil: Soil,
    v0: Sequence[float],
    s0: Sequence[float],
    gains: PIGains,
    sampling: SampleHold | None = None,
    *,
    floor: float = SLIP_SPEED_FLOOR,
) -> MarginMap:
    """Margins of the slip loop over every (v0, s0) of a grid (see :func:`analyze`)."""
    vs = _grid("v0", v0)
    ss = _grid("s0", s0)
    rows = tuple(
        analyze(vehicle, soil, v, s, gains, sampling, floor=floor) for v in vs for s in ss
    )
    return MarginMap(v0=vs, s0=ss, gains=gains, sampling=sampling_label(sampling), rows=rows)
