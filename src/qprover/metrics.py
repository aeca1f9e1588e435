"""Tracking, effort and outcome metrics of one closed-loop run, from its logged arrays.

The definitions are those of ``docs/metrics.md``. The functions take plain arrays (one
sample per control step), so they work on any log, simulated or measured.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .angles import wrap_angles as wrap_angle  # the array form, under the old name
from .errors import ParameterError
from .validation import check_finite, check_range

__all__ = ["RunMetrics", "StabilityCriterion", "compute_metrics", "wrap_angle"]


@dataclass(frozen=True)
class StabilityCriterion:
    """What counts as a stable (tracking) run. Every threshold is checked at every sample.

    Parameters
    ----------
    max_cross_track_m : float
        The vehicle stays within this distance of the path [m].
    max_heading_error_rad : float
        Its heading stays within this angle of the path's heading [rad].
    stall_speed_mps : float
        Speed along the path below which the vehicle counts as stalled [m/s] ...
    stall_time_s : float
        ... for longer than this [s], while the reference moves faster than
        ``stall_speed_mps`` (a vehicle that stops while its reference runs on is not
        tracking).
    runaway_rim_speed_factor : float
        A wheel runs away when its rim speed |R omega| exceeds this factor times the
        reference's peak speed (with a floor of ``runaway_rim_speed_floor_mps``) ...
        The default 20 is the rim speed of a slip of 0.95 at that speed,
        ``1 / (1 - 0.95)``: a slip cap of 0.9 bounds a controlled wheel at 10 times the
        ground speed, a runaway wheel exceeds it without bound.
    runaway_rim_speed_floor_mps : float
        ... [m/s].
    recover_cross_track_m, recover_heading_rad : float
        At the end of the run, within these of the path counts as ``recovered``.
    """

    max_cross_track_m: float = 1.0
    max_heading_error_rad: float = math.pi / 2
    stall_speed_mps: float = 0.1
    stall_time_s: float = 1.0
    runaway_rim_speed_factor: float = 20.0
    runaway_rim_speed_floor_mps: float = 5.0
    recover_cross_track_m: float = 0.25
    recover_heading_rad: float = math.radians(20.0)

    def __post_init__(self) -> None:
        for name in (
            "max_cross_track_m",
            "max_heading_error_rad",
            "stall_speed_mps",
            "stall_time_s",
            "runaway_rim_speed_factor",
            "runaway_rim_speed_floor_mps",
            "recover_cross_track_m",
            "recover_heading_rad",
        ):
            check_range("StabilityCriterion", name, getattr(self, name), gt=0.0)


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of one run (see ``docs/metrics.md`` for each definition)."""

    rms_cross_track_m: float
    max_cross_track_m: float
    rms_heading_error_rad: float
    max_heading_error_rad: float
    final_position_error_m: float
    slip_saturated_fraction: float
    negative_speed_time_s: float
    energy_J: float
    allocation_time_us_median: float
    allocation_time_us_p99: float
    fallback_count: int
    saturated_fraction: float
    max_rim_speed_mps: float
    stable: bool
    diverged_at_s: float | None
    failure: str | None
    recovered: bool
    duration_s: float
    wall_time_s: float
    realtime_factor: float
    partial: bool
    mpc_fallback_count: int = 0
    torque_change_rms_Nm: float = 0.0
    mpc_active_fraction: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (floats, ints, bools, None)."""
        return asdict(self)


def _first_sustained(mask: NDArray[np.bool_], t: NDArray[np.float64], hold: float) -> int | None:
    """Index at which ``mask`` has been true continuously for ``hold`` seconds, or None:
    the first i, in a run of true values that starts at j, with ``t[i] - t[j] >= hold``
    (one vectorised test per run, not a Python loop over the samples)."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return None
    before = np.concatenate(([False], m[:-1]))
    after = np.concatenate((m[1:], [False]))
    for j, e in zip(np.flatnonzero(m & ~before), np.flatnonzero(m & ~after), strict=True):
        hit = np.flatnonzero(t[j:e + 1] - t[j] >= hold)
        if hit.size:
            return int(j + hit[0])
    return None


def _column(name: str, value: ArrayLike, t: NDArray[np.float64], *, wheels: bool = False,
            nan_ok: bool = False) -> NDArray[np.float64]:
    """``value`` as float samples, one row per sample of ``t``: shape (N,), or (N, k)
    with ``wheels``; finite unless ``nan_ok``. Raises :class:`ParameterError` naming the
    argument, what it holds and what was expected."""
    a = np.asarray(value, dtype=float)
    n = t.size
    if wheels:
        if a.ndim != 2 or a.shape[0] != n or a.shape[1] < 1:
            raise ParameterError(f"compute_metrics: {name} has shape {a.shape}: expected "
                                 f"({n}, wheels), a row per sample of t")
    elif a.shape != (n,):
        raise ParameterError(f"compute_metrics: {name} has shape {a.shape}: expected "
                             f"({n},), one value per sample of t")
    if not nan_ok:
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.flatnonzero(bad.reshape(n, -1).any(axis=1))[0])
            raise ParameterError(f"compute_metrics: {name} is not finite at sample {i} "
                                 f"(t = {t[i]:g} s): expected finite values")
    return a


def compute_metrics(
    *,
    t: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    cross_track: ArrayLike,
    heading_error: ArrayLike,
    path_speed: ArrayLike,
    ref_speed: ArrayLike,
    ref_x_final: float,
    ref_y_final: float,
    slips: ArrayLike,
    rim_speeds: ArrayLike,
    vx: ArrayLike,
    torques: ArrayLike,
    wheel_speeds: ArrayLike,
    allocation_time_s: ArrayLike,
    fallback: ArrayLike,
    saturated: ArrayLike,
    wall_time_s: float,
    partial: bool = False,
    criterion: StabilityCriterion | None = None,
    mpc_fallback_count: int = 0,
    mpc_active: ArrayLike | None = None,
) -> RunMetrics:
    """Compute :class:`RunMetrics` from one sample per control step.

    Parameters
    ----------
    t : (N,) array
        Sample times [s], increasing, uniform (the control period).
    x, y : (N,) arrays
        Position of G [m].
    cross_track : (N,) array
        Signed distance d to the path [m] (Eq. 10's d).
    heading_error : (N,) array
        Vehicle heading minus the path heading at the foot point [rad] (any wrap).
    path_speed : (N,) array
        Speed of the foot point along the path [m/s] (progress rate).
    ref_speed : (N,) array
        Reference speed v* [m/s].
    ref_x_final, ref_y_final : float
        Reference position at the last sample [m].
    slips : (N, 4) array
        True wheel slips [-].
    rim_speeds : (N, 4) array
        R omega of each wheel [m/s].
    vx : (N,) array
        Forward body speed [m/s].
    torques, wheel_speeds : (N, 4) arrays
        Applied torques [N m] and spin rates [rad/s], for the energy (and the torques
        for their change per step).
    allocation_time_s : (N,) array
        Allocation solve time per step [s] (NaN where no allocation ran).
    fallback, saturated : (N,) bool arrays
        Allocation fallback and saturation flags.
    wall_time_s : float
        Wall time of the run [s].
    partial : bool
        True when the run stopped early (divergence or interruption).
    mpc_fallback_count : int
        Receding-horizon solves that failed and fell back to the paper's law (the
        predictive stacks; 0 for the others). Passed through, checked to be >= 0.
    mpc_active : (N,) array, optional
        1 in the periods in which a predictive stack's plan drove the wheels, 0 in those
        of its fallback or its stall guard (the runner passes the log's
        ``ctrl_mpc_active`` times ``1 - ctrl_mpc_guarded``); None for a stack without a
        plan (then ``mpc_active_fraction`` is None).
    criterion : StabilityCriterion, optional
        Thresholds of ``stable`` and ``recovered``; default :class:`StabilityCriterion`.

    Raises
    ------
    ParameterError
        Fewer than two samples, a ``t`` that does not increase, an array that is not one
        row per sample of ``t``, a NaN or infinite sample (naming the array and the
        sample; ``allocation_time_s`` alone may be NaN), a non-finite reference point or
        a negative wall time.
    """
    crit = criterion if criterion is not None else StabilityCriterion()
    if not isinstance(crit, StabilityCriterion):
        raise ParameterError(f"compute_metrics: criterion = {crit!r}: expected a "
                             "StabilityCriterion")
    if (isinstance(mpc_fallback_count, bool) or not isinstance(mpc_fallback_count, int | np.integer)
            or mpc_fallback_count < 0):
        raise ParameterError(f"compute_metrics: mpc_fallback_count = {mpc_fallback_count!r}: "
                             "expected an int >= 0")
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1:
        raise ParameterError(f"compute_metrics: t has shape {tt.shape}: expected (N,)")
    n = tt.size
    if n < 2:
        raise ParameterError(f"t has {n} samples: expected at least 2 to compute metrics")
    tt = _column("t", tt, tt)
    step = np.diff(tt)
    if not np.all(step > 0.0):
        i = int(np.flatnonzero(~(step > 0.0))[0]) + 1
        raise ParameterError(f"compute_metrics: t is not increasing at sample {i} "
                             f"(t = {tt[i]:g} s after {tt[i - 1]:g} s)")
    dt = float(np.median(step))
    xs = _column("x", x, tt)
    ys = _column("y", y, tt)
    d = _column("cross_track", cross_track, tt)
    he = np.abs(wrap_angle(_column("heading_error", heading_error, tt)))
    s = _column("slips", slips, tt, wheels=True)
    rim = np.abs(_column("rim_speeds", rim_speeds, tt, wheels=True))
    vs = _column("vx", vx, tt)
    vref = _column("ref_speed", ref_speed, tt)
    vpath = _column("path_speed", path_speed, tt)
    tq = _column("torques", torques, tt, wheels=True)
    om = _column("wheel_speeds", wheel_speeds, tt, wheels=True)
    if tq.shape != om.shape:
        raise ParameterError(f"compute_metrics: torques {tq.shape} and wheel_speeds "
                             f"{om.shape}: expected the same shape")
    power = np.sum(np.abs(tq * om), axis=1)
    dtq = np.diff(tq, axis=0)  # the torques' change per control step, every wheel
    at = _column("allocation_time_s", allocation_time_s, tt, nan_ok=True) * 1e6
    at = at[np.isfinite(at)]
    fb = np.asarray(fallback, dtype=bool)
    sat = np.asarray(saturated, dtype=bool)
    for name, flags in (("fallback", fb), ("saturated", sat)):
        if flags.shape != (n,):
            raise ParameterError(f"compute_metrics: {name} has shape {flags.shape}: "
                                 f"expected ({n},), one flag per sample of t")
    x_f = check_finite("compute_metrics", "ref_x_final", ref_x_final)
    y_f = check_finite("compute_metrics", "ref_y_final", ref_y_final)
    wall = check_range("compute_metrics", "wall_time_s", wall_time_s, ge=0.0, unit="s")

    # --- outcome ---------------------------------------------------------------------
    max_rim = float(np.max(rim))
    runaway_limit = max(
        crit.runaway_rim_speed_factor * float(np.max(vref)), crit.runaway_rim_speed_floor_mps
    )
    candidates: list[tuple[int, str]] = []
    off = np.flatnonzero(np.abs(d) > crit.max_cross_track_m)
    if off.size:
        candidates.append((int(off[0]), f"cross-track error above {crit.max_cross_track_m} m"))
    bad_heading = np.flatnonzero(he > crit.max_heading_error_rad)
    if bad_heading.size:
        candidates.append(
            (
                int(bad_heading[0]),
                f"heading error above {math.degrees(crit.max_heading_error_rad):.0f} deg",
            )
        )
    runaway = np.flatnonzero(np.max(rim, axis=1) > runaway_limit)
    if runaway.size:
        candidates.append((int(runaway[0]), f"wheel runaway (|R omega| > {runaway_limit:.2f} m/s)"))
    stalled = (vpath < crit.stall_speed_mps) & (vref > crit.stall_speed_mps)
    i_stall = _first_sustained(stalled, tt, crit.stall_time_s)
    if i_stall is not None:
        candidates.append((i_stall, f"stalled for {crit.stall_time_s:g} s"))
    if partial:
        candidates.append((n - 1, "run stopped early"))
    if candidates:
        i_fail, why = min(candidates)
        stable, diverged_at, failure = False, float(tt[i_fail]), why
    else:
        stable, diverged_at, failure = True, None, None
    recovered = bool(
        abs(d[-1]) < crit.recover_cross_track_m and he[-1] < crit.recover_heading_rad
    )
    duration = float(tt[-1] - tt[0] + dt)
    return RunMetrics(
        rms_cross_track_m=float(np.sqrt(np.mean(d * d))),
        max_cross_track_m=float(np.max(np.abs(d))),
        rms_heading_error_rad=float(np.sqrt(np.mean(he * he))),
        max_heading_error_rad=float(np.max(he)),
        final_position_error_m=float(math.hypot(float(xs[-1]) - x_f, float(ys[-1]) - y_f)),
        slip_saturated_fraction=float(np.mean(np.any(np.abs(s) >= 0.95, axis=1))),
        negative_speed_time_s=float(np.count_nonzero(vs < 0.0) * dt),
        energy_J=float(np.sum(power) * dt),
        allocation_time_us_median=float(np.median(at)) if at.size else 0.0,
        allocation_time_us_p99=float(np.percentile(at, 99)) if at.size else 0.0,
        fallback_count=int(np.count_nonzero(fb)),
        saturated_fraction=float(np.mean(sat)),
        max_rim_speed_mps=max_rim,
        stable=stable,
        diverged_at_s=diverged_at,
        failure=failure,
        recovered=recovered,
        duration_s=duration,
        wall_time_s=wall,
        realtime_factor=float(duration / wall) if wall > 0 else math.inf,
        partial=bool(partial),
        mpc_fallback_count=int(mpc_fallback_count),
        torque_change_rms_Nm=float(np.sqrt(np.mean(dtq * dtq))),
        mpc_active_fraction=(None if mpc_active is None else
                             float(np.mean(_column("mpc_active", mpc_active, tt) > 0.5))),
    )
