"""Loop-shaping design of the slip PI over an operating envelope.

:func:`loopshape` picks (kp, ki), one pair or a table scheduled on speed, so that at every
operating point of an envelope (a grid of v0 and s0):

* the gain crossover is at or above the target ``crossover`` [rad/s] (the loop is at
  least that fast),
* the phase margin is at least ``min_phase_margin_deg`` [deg],
* the sensitivity peak Ms is at most ``max_sensitivity``,
* and the closed loop is stable.

Method (per speed node for a schedule, over the whole envelope for a single pair). The
PI is ``kp (1 + r wt / s)``: its zero sits at ``r wt``, a fraction r of the target
crossover wt. For a given r, |L| scales with kp, so the smallest kp that puts every
point's crossover at or above wt is ``kp_need = max_i 1 / |L_i(j wt) / kp|`` (the
slowest point sets it; for the implicit discrete PI, whose loop gain is not
proportional to kp, it is found by bisection). Larger kp only costs robustness once the
sample-and-hold delay is in, so the routine takes ``kp = kp_need`` and, scanning r from 1 down to
``10**-2.5``, keeps the largest r (the most integral action) at which every point meets
the phase-margin, Ms and stability targets. When no r does, it keeps, for each r, the
largest kp that is still robust (bisection) and returns the r that comes closest to the
crossover target; the crossover then falls short and the result says where and by how
much.

The search uses a vectorised numpy evaluation of the first-order plant with a small
safety allowance (0.25 deg of phase margin, 0.005 of Ms). The verdict it reports comes
from :func:`~qprover.slip_loop.analyze` (python-control loops, refined crossings) at every
envelope point with the final gains.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from ..angles import wrap_angles
from ..errors import ParameterError
from ..terramechanics import SLIP_SPEED_FLOOR, Soil
from ..validation import as_finite_array, check_range
from ..vehicle import VehicleParams
from .loop import PIGains, SampleHold, sampling_label
from .margins import MarginRow, analyze
from .plant import OperatingPoint, operating_point

__all__ = [
    "GainSchedule",
    "LoopShapingResult",
    "LoopTargets",
    "TargetMiss",
    "loopshape",
]

#: Zero-to-crossover ratios r = (ki / kp) / wt tried by the design, largest first.
RATIOS = tuple(float(x) for x in np.geomspace(1.0, 10.0**-2.5, 16))
_PM_ALLOWANCE = 0.25  # [deg] kept in hand by the fast search
_MS_ALLOWANCE = 0.005  # [-]
_PER_DECADE = 100
_KP_BRACKET = 1e-3  # the robust kp is searched in [1e-3 kp_need, kp_need]


@dataclass(frozen=True)
class LoopTargets:
    """Targets of the loop-shaping design.

    Parameters
    ----------
    crossover : float
        Smallest acceptable gain-crossover frequency wt [rad/s], ``> 0``.
    min_phase_margin_deg : float
        Smallest acceptable phase margin [deg], ``0 < PM < 90``.
    max_sensitivity : float
        Largest acceptable sensitivity peak Ms [-], ``> 1``.
    """

    crossover: float
    min_phase_margin_deg: float = 45.0
    max_sensitivity: float = 2.0

    def __post_init__(self) -> None:
        o = "LoopTargets"
        object.__setattr__(
            self, "crossover", check_range(o, "crossover", self.crossover, gt=0.0, unit="rad/s")
        )
        object.__setattr__(
            self, "min_phase_margin_deg",
            check_range(o, "min_phase_margin_deg", self.min_phase_margin_deg,
                        gt=0.0, lt=90.0, unit="deg"),
        )
        object.__setattr__(
            self, "max_sensitivity",
            check_range(o, "max_sensitivity", self.max_sensitivity, gt=1.0, unit="-"),
        )


@dataclass(frozen=True)
class GainSchedule:
    """Slip-PI gains scheduled on forward speed, linearly interpolated.

    Parameters
    ----------
    speeds : tuple of float
        Node speeds [m/s], strictly increasing, ``> 0``. One node: constant gains.
    kp : tuple of float
        Proportional gain at each node [N m].
    ki : tuple of float
        Integral gain at each node [N m/s].

    Notes
    -----
    :meth:`gains_at` uses ``|v|`` and holds the end values outside the nodes.
    """

    speeds: tuple[float, ...]
    kp: tuple[float, ...]
    ki: tuple[float, ...]

    def __post_init__(self) -> None:
        n = len(self.speeds)
        if n == 0 or len(self.kp) != n or len(self.ki) != n:
            raise ParameterError(
                f"GainSchedule: speeds, kp and ki have lengths {n}, {len(self.kp)}, "
                f"{len(self.ki)}: expected the same length >= 1"
            )
        sp = tuple(float(x) for x in as_finite_array("GainSchedule.speeds", self.speeds))
        if any(x <= 0.0 for x in sp) or any(b <= a for a, b in itertools.pairwise(sp)):
            raise ParameterError(
                f"GainSchedule.speeds = {self.speeds!r}: expected strictly increasing "
                "speeds > 0 [m/s]"
            )
        for i in range(n):
            PIGains(self.kp[i], self.ki[i])  # validates
        object.__setattr__(self, "speeds", sp)
        object.__setattr__(self, "kp", tuple(float(x) for x in self.kp))
        object.__setattr__(self, "ki", tuple(float(x) for x in self.ki))

    @classmethod
    def constant(cls, gains: PIGains, speed: float = 1.0) -> GainSchedule:
        """One pair of gains at every speed."""
        return cls(speeds=(speed,), kp=(gains.kp,), ki=(gains.ki,))

    @property
    def scheduled(self) -> bool:
        """True when the gains vary with speed (more than one node)."""
        return len(self.speeds) > 1

    def gains_at(self, v: float) -> tuple[float, float]:
        """(kp [N m], ki [N m/s]) at speed v [m/s]: plain floats for a controller's step."""
        sp = self.speeds
        x = abs(v)
        if x <= sp[0]:
            return self.kp[0], self.ki[0]
        if x >= sp[-1]:
            return self.kp[-1], self.ki[-1]
        j = bisect.bisect_right(sp, x)
        t = (x - sp[j - 1]) / (sp[j] - sp[j - 1])
        return (
            self.kp[j - 1] + t * (self.kp[j] - self.kp[j - 1]),
            self.ki[j - 1] + t * (self.ki[j] - self.ki[j - 1]),
        )

    def at(self, v: float) -> PIGains:
        """The gains at speed v [m/s] as a validated :class:`PIGains`."""
        kp, ki = self.gains_at(v)
        return PIGains(kp, ki)

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-ready ``{"speeds": [...], "kp": [...], "ki": [...]}``."""
        return {"speeds": list(self.speeds), "kp": list(self.kp), "ki": list(self.ki)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GainSchedule:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(tuple(d["speeds"]), tuple(d["kp"]), tuple(d["ki"]))
        except KeyError as e:
            raise ParameterError(
                f"GainSchedule dict lacks {e.args[0]!r}: expected keys speeds, kp, ki"
            ) from None


@dataclass(frozen=True)
class TargetMiss:
    """One target missed at one operating point.

    Attributes
    ----------
    v0, s0 : float
        The operating point [m/s], [-].
    target : str
        ``"crossover"``, ``"phase_margin"``, ``"sensitivity"`` or ``"stability"``.
    required : float
        The target's value (rad/s, deg, -; 1.0 for stability).
    achieved : float or None
        What the loop achieves (None where undefined, e.g. no crossover).
    shortfall : float
        By how much, in the target's units, always ``> 0`` (inf when undefined).
    """

    v0: float
    s0: float
    target: str
    required: float
    achieved: float | None
    shortfall: float


@dataclass(frozen=True)
class LoopShapingResult:
    """The outcome of :func:`loopshape`.

    Attributes
    ----------
    targets : LoopTargets
        What was asked.
    sampling : str
        The sampling the design assumed.
    schedule : GainSchedule
        The gains: one node (a single pair) or one per envelope speed.
    rows : tuple of MarginRow
        The margins at every envelope point with the final gains (from :func:`analyze`).
    misses : tuple of TargetMiss
        Every (point, target) not met; empty when the design meets every target.
    ratio : tuple of float
        The zero ratio r = (ki / kp) / crossover chosen at each node.
    """

    targets: LoopTargets
    sampling: str
    schedule: GainSchedule
    rows: tuple[MarginRow, ...]
    misses: tuple[TargetMiss, ...]
    ratio: tuple[float, ...] = field(default=())

    @property
    def feasible(self) -> bool:
        """True when every target is met at every envelope point."""
        return not self.misses

    def met_at(self, v0: float, s0: float) -> bool:
        """True when the design meets every target at the envelope point (v0, s0)."""
        return not any(m.v0 == v0 and m.s0 == s0 for m in self.misses)

    def summary(self) -> str:
        """A few human-readable lines: the gains and where targets are missed."""
        t = self.targets
        lines = [
            f"loop-shaped slip PI ({self.sampling}): crossover >= {t.crossover:g} rad/s, "
            f"PM >= {t.min_phase_margin_deg:g} deg, Ms <= {t.max_sensitivity:g}",
        ]
        for v, kp, ki in zip(self.schedule.speeds, self.schedule.kp, self.schedule.ki,
                             strict=True):
            at = f"v = {v:g} m/s: " if self.schedule.scheduled else ""
            lines.append(f"  {at}kp = {kp:.4g} N m, ki = {ki:.4g} N m/s")
        n = len(self.rows)
        bad = {(m.v0, m.s0) for m in self.misses}
        lines.append(f"  targets met at {n - len(bad)} of {n} operating points")
        for m in self.misses:
            a = "undefined" if m.achieved is None else f"{m.achieved:.4g}"
            lines.append(
                f"  miss v0={m.v0:g} s0={m.s0:g}: {m.target} {a} vs {m.required:g} "
                f"(short by {m.shortfall:.3g})"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (targets, schedule, misses)."""
        t = self.targets
        return {
            "targets": {
                "crossover_rad_s": t.crossover,
                "min_phase_margin_deg": t.min_phase_margin_deg,
                "max_sensitivity": t.max_sensitivity,
            },
            "sampling": self.sampling,
            "schedule": self.schedule.to_dict(),
            "ratio": list(self.ratio),
            "feasible": self.feasible,
            "points": len(self.rows),
            "misses": [
                {
                    "v0": m.v0, "s0": m.s0, "target": m.target, "required": m.required,
                    "achieved": m.achieved,
                    "shortfall": m.shortfall if math.isfinite(m.shortfall) else None,
                }
                for m in self.misses
            ],
        }


# ---------------------------------------------------------------------------------------
# Fast vectorised evaluation of the first-order plant under a PI
# ---------------------------------------------------------------------------------------


def _polymul_rows(a: NDArray[Any], b: NDArray[Any]) -> NDArray[Any]:
    """Row-wise product of polynomials (descending coefficients), shapes (N, ka), (N, kb)."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1), dtype=np.result_type(a, b))
    for i in range(a.shape[1]):
        out[:, i:i + b.shape[1]] += a[:, i:i + 1] * b
    return out


def _polyval_rows(c: NDArray[Any], x: NDArray[Any]) -> NDArray[Any]:
    """Row i of c (N, k) evaluated at x (F,) or (N, F): Horner's scheme -> (N, F)."""
    out = np.broadcast_to(c[:, :1], (c.shape[0], x.shape[-1])).astype(complex)
    for j in range(1, c.shape[1]):
        out = out * x + c[:, j:j + 1]
    return out


#: Largest kp the design considers [N m] (the implicit PI's loop gain saturates in kp).
_KP_MAX = 1e6


class _Family:
    """The loops of a set of operating points under one sampling, as per-row polynomials.

    Plant ``G_i = b_i / (s + p_i)``, ZOH-discretised ``g_i / (z - a_i)`` or with the Padé
    delay; PI coefficients as in :func:`~qprover.slip_loop.loop.pi_coefficients`.
    """

    def __init__(self, ops: Sequence[OperatingPoint], sampling: SampleHold | None) -> None:
        n = len(ops)
        b = np.array([op.gain for op in ops])
        p = np.array([op.pole for op in ops])
        self.p = p
        self.b = b
        self.sampling = sampling
        self.T = sampling.period if sampling is not None else 0.0
        self.discrete = sampling is not None and sampling.method == "c2d"
        self.form = sampling.discretisation if self.discrete and sampling else "continuous"
        if self.discrete:
            a = np.exp(-p * self.T)
            self.pn = (b / p * (1.0 - a))[:, None]  # ZOH: g / (z - a)
            self.pd = np.column_stack([np.ones(n), -a])
        else:
            self.pn = b[:, None]
            self.pd = np.column_stack([np.ones(n), p])
            if sampling is not None:  # Padé of the hold's mean delay T / 2
                num, den = control.pade(self.T / 2.0, sampling.pade_order)
                self.pn = _polymul_rows(self.pn, np.tile(np.asarray(num, float), (n, 1)))
                self.pd = _polymul_rows(self.pd, np.tile(np.asarray(den, float), (n, 1)))
        if self.form == "implicit":
            self.kg_per_kp = np.array([self.T * op.ds_domega / op.J for op in ops])
            self.Rk = np.array([op.R * op.slope for op in ops])

    def controller(self, kp: float, ki: float) -> tuple[NDArray[Any], NDArray[Any]]:
        """PI numerator and denominator rows (N, 2)."""
        n = self.p.size
        T = self.T
        if self.form == "continuous":
            cn, cd = np.array([kp, ki]), np.array([1.0, 0.0])
        elif self.form == "forward":
            cn, cd = np.array([kp, ki * T - kp]), np.array([1.0, -1.0])
        elif self.form == "backward":
            cn, cd = np.array([kp + ki * T, -kp]), np.array([1.0, -1.0])
        else:
            kg = kp * self.kg_per_kp
            kq = kp - kg * self.Rk
            return (np.column_stack([kq, ki * T - kq]),
                    np.column_stack([1.0 + kg, -(1.0 + kg)]))
        return np.tile(cn, (n, 1)), np.tile(cd, (n, 1))

    def _x(self, w: NDArray[Any]) -> NDArray[Any]:
        return np.exp(1j * w * self.T) if self.discrete else 1j * w

    def loop(self, w: NDArray[Any], kp: float, ki: float) -> NDArray[Any]:
        """L_i at w: w of shape (F,) or (N, F) -> (N, F)."""
        x = self._x(w)
        cn, cd = self.controller(kp, ki)
        return (_polyval_rows(cn, x) * _polyval_rows(self.pn, x)) / (
            _polyval_rows(cd, x) * _polyval_rows(self.pd, x)
        )

    def stable(self, kp: float, ki: float) -> NDArray[np.bool_]:
        """Closed-loop stability of every point (eigenvalues of companion matrices)."""
        cn, cd = self.controller(kp, ki)
        den = _polymul_rows(cd, self.pd)
        num = _polymul_rows(cn, self.pn)
        char = den.copy()
        char[:, den.shape[1] - num.shape[1]:] += num
        n = char.shape[0]
        lead = char[:, :1]
        if np.any(lead == 0.0):
            return np.zeros(n, dtype=bool)
        c = char[:, 1:] / lead
        d = c.shape[1]
        comp = np.zeros((n, d, d))
        comp[:, 0, :] = -c
        if d > 1:
            comp[:, np.arange(1, d), np.arange(d - 1)] = 1.0
        ev = np.linalg.eigvals(comp)
        if self.discrete:
            return np.asarray(np.max(np.abs(ev), axis=1) < 1.0)
        return np.asarray(np.max(ev.real, axis=1) < 0.0)

    def grid(self, kp: float, wi: float, wt: float) -> NDArray[np.float64]:
        lo = 1e-3 * min(wt, wi, float(self.p.min()))
        if self.discrete:
            hi = math.pi / self.T
        else:
            hi = 1e3 * max(wt, float(self.p.max()), kp * float(self.b.max()))
            if self.sampling is not None:
                hi = min(hi, 1e3 * 2.0 * self.sampling.pade_order / self.T)
        n = max(int(math.log10(hi / lo) * _PER_DECADE), 50)
        return np.geomspace(lo, hi, n)

    def robust(self, kp: float, wi: float, targets: LoopTargets) -> NDArray[np.bool_]:
        """Which points meet the phase-margin, Ms and stability targets (with allowance)."""
        ki = kp * wi
        w = self.grid(kp, wi, targets.crossover)
        L = self.loop(w, kp, ki)
        mag = np.abs(L)
        ms = np.max(1.0 / np.abs(1.0 + L), axis=1)
        lm = np.log(mag)
        cross = (lm[:, :-1] > 0.0) != (lm[:, 1:] > 0.0)
        lw = np.log(w)
        t = lm[:, :-1] / np.where(cross, lm[:, :-1] - lm[:, 1:], 1.0)
        wx = np.exp(lw[:-1] + t * (lw[1:] - lw[:-1]))
        # 180 deg + arg L, wrapped to (-180, 180] (qprover.angles)
        pm = np.degrees(wrap_angles(np.pi + np.angle(self.loop(wx, kp, ki))))
        pm = np.where(cross, pm, np.inf).min(axis=1)
        ok = (pm >= targets.min_phase_margin_deg + _PM_ALLOWANCE) & (
            ms <= targets.max_sensitivity - _MS_ALLOWANCE
        )
        return np.asarray(ok & self.stable(kp, ki))

    def attainment(self, kp: float, wi: float, wt: float) -> float:
        """min_i |L_i(j wt)|: at least 1 when every point crosses over at or above wt."""
        return float(np.min(np.abs(self.loop(np.array([wt]), kp, kp * wi))))

    def kp_needed(self, wi: float, wt: float) -> float:
        """Smallest kp with |L_i(j wt)| >= 1 at every point (inf if none up to _KP_MAX)."""
        if self.form != "implicit":  # |L| is proportional to kp at a fixed zero wi
            return (1.0 + 1e-3) / self.attainment(1.0, wi, wt)
        if self.attainment(_KP_MAX, wi, wt) < 1.0:
            return math.inf  # the implicit PI's loop gain saturates below 1 at wt
        lo, hi = math.log(1e-6), math.log(_KP_MAX)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.attainment(math.exp(mid), wi, wt) >= 1.0:
                hi = mid
            else:
                lo = mid
        return math.exp(hi) * (1.0 + 1e-3)


def _design_node(fam: _Family, targets: LoopTargets) -> tuple[float, float, float]:
    """(kp, ki, r) for one family of loops (see the module docstring)."""
    wt = targets.crossover
    best: tuple[float, float, float, float] | None = None  # (attainment, kp, ki, r)
    for r in RATIOS:
        wi = r * wt
        kp_need = fam.kp_needed(wi, wt)
        if math.isfinite(kp_need) and bool(np.all(fam.robust(kp_need, wi, targets))):
            return kp_need, kp_need * wi, r
        top = min(kp_need, _KP_MAX)
        lo, hi = math.log(top * _KP_BRACKET), math.log(top)
        if not bool(np.all(fam.robust(math.exp(lo), wi, targets))):
            continue
        for _ in range(14):  # 2**-14 of the log bracket: kp to 0.05 %
            mid = 0.5 * (lo + hi)
            if bool(np.all(fam.robust(math.exp(mid), wi, targets))):
                lo = mid
            else:
                hi = mid
        kp = math.exp(lo)
        attain = fam.attainment(kp, wi, wt)
        if best is None or attain > best[0] * 1.01:  # ties (1 %) keep the larger r
            best = (attain, kp, kp * wi, r)
    if best is None:  # not even small gains are robust: return the smallest tried
        r = RATIOS[-1]
        kp = min(fam.kp_needed(r * wt, wt), _KP_MAX) * _KP_BRACKET
        return kp, kp * r * wt, r
    return best[1], best[2], best[3]


def _misses(rows: Sequence[MarginRow], targets: LoopTargets) -> list[TargetMiss]:
    out: list[TargetMiss] = []
    for row in rows:
        v, s = row.v0, row.s0
        if not row.stable:
            out.append(TargetMiss(v, s, "stability", 1.0, 0.0, math.inf))
            continue
        if row.wc is None:
            out.append(TargetMiss(v, s, "crossover", targets.crossover, None, math.inf))
        elif row.wc < targets.crossover:
            out.append(TargetMiss(v, s, "crossover", targets.crossover, row.wc,
                                  targets.crossover - row.wc))
        if row.pm_deg < targets.min_phase_margin_deg:
            out.append(TargetMiss(v, s, "phase_margin", targets.min_phase_margin_deg,
                                  row.pm_deg, targets.min_phase_margin_deg - row.pm_deg))
        if row.ms > targets.max_sensitivity:
            out.append(TargetMiss(v, s, "sensitivity", targets.max_sensitivity, row.ms,
                                  row.ms - targets.max_sensitivity))
    return out


def loopshape(
    vehicle: VehicleParams,
    soil: Soil,
    targets: LoopTargets,
    v0: Sequence[float],
    s0: Sequence[float],
    *,
    sampling: SampleHold | None = None,
    schedule: bool = True,
    floor: float = SLIP_SPEED_FLOOR,
) -> LoopShapingResult:
    """Choose slip-PI gains that meet loop-shaping targets over an operating envelope.

    Parameters
    ----------
    vehicle : VehicleParams
        The vehicle.
    soil : Soil
        The terrain.
    targets : LoopTargets
        Crossover, phase margin and Ms targets.
    v0 : sequence of float
        Envelope speeds [m/s] (each in [0.01, 10]).
    s0 : sequence of float
        Envelope slips [-] (each in (-1, 1)); the envelope is the grid v0 x s0.
    sampling : SampleHold, optional
        The sample-and-hold the design must tolerate (e.g. ``SampleHold(1e-3)`` for the
        1 kHz loop); None for the continuous loop.
    schedule : bool
        True: one gain pair per envelope speed (interpolated on speed between them).
        False: a single pair for the whole envelope.
    floor : float
        Speed floor of the slip denominator [m/s].

    Returns
    -------
    LoopShapingResult
        The gains, the margins at every envelope point and every target missed.
    """
    if not isinstance(targets, LoopTargets):
        raise ParameterError(f"targets = {targets!r}: expected a LoopTargets")
    if sampling is not None and not isinstance(sampling, SampleHold):
        raise ParameterError(f"sampling = {sampling!r}: expected a SampleHold or None")
    vs = sorted({float(x) for x in as_finite_array("v0", list(v0)).ravel()})
    ss = [float(x) for x in as_finite_array("s0", list(s0)).ravel()]
    if not vs or not ss:
        raise ParameterError("v0 and s0: expected non-empty sequences")
    ops = {v: [operating_point(vehicle, soil, v, s, floor=floor) for s in ss] for v in vs}
    if schedule:
        nodes = [_design_node(_Family(ops[v], sampling), targets) for v in vs]
        sched = GainSchedule(
            speeds=tuple(vs), kp=tuple(n[0] for n in nodes), ki=tuple(n[1] for n in nodes)
        )
        ratio = tuple(n[2] for n in nodes)
    else:
        kp, ki, r = _design_node(_Family([o for v in vs for o in ops[v]], sampling), targets)
        sched = GainSchedule.constant(PIGains(kp, ki), speed=vs[0])
        ratio = (r,)
    rows = tuple(
        analyze(vehicle, soil, v, s, sched.at(v), sampling, floor=floor) for v in vs for s in ss
    )
    return LoopShapingResult(
        targets=targets,
        sampling=sampling_label(sampling),
        schedule=sched,
        rows=rows,
        misses=tuple(_misses(rows, targets)),
        ratio=ratio,
    )
