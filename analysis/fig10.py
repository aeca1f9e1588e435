"""Fig. 10 reproduced: the slip step response of a one-wheel vehicle from rest.

The paper's set-up (Section III-E): one wheel carrying a quarter of the vehicle, at rest
(v = 0, omega = 0), the desired slip steps to s* = 0.8 at t = 0, the PI of Fig. 9 with
K_p = K_i = 100. Here:

* :func:`simulate_step` runs the nonlinear model, :class:`planar_sim.OneWheelSimulator`
  (the four-wheel plant's wheel law, the quarter mass, F_n of Eq. 21) under
  :class:`qprover.control.SlipPI` sampled at the control rate (1 kHz), with either
  discretisation of the PI (``"implicit"``, the library default, or ``"forward"``, the
  PI sampled literally). It logs the slip the PI measures (the corrected Eq. 1 with the
  speed floor ``SLIP_SPEED_FLOOR``) and the *exact* slip of the same (v, R omega) without
  the floor, undefined at rest.
* :func:`linear_prediction` is the response the linear analysis
  (:mod:`qprover.slip_loop`) predicts: the slip plant linearised about (v0, s0 = s*),
  with the same sampled PI, started from s = 0 and an empty integrator. The linear
  model is affine about the slip-stationary trajectory, so starting there is a step of
  the reference plus a constant torque offset at the plant input,
  ``d = (p / b) s0 - Gamma0`` (+ ``k_g R F_t(s0) / (1 + k_g)`` for the implicit PI):
  ``s = T s* + P S d``, with ``T = CP / (1 + CP)`` and ``P S = P / (1 + CP)``. It has no
  torque limit.
* :func:`start_analysis` measures, from a logged response, the short discontinuity at
  t = 0+ that the paper remarks on (Fig. 3): at v = 0 and omega > 0 the exact slip is 1.
* :func:`fig10_study` runs it all, writes ``fig10.png``, ``fig10.json`` and the logs
  (``fig10_nonlinear.parquet``, ``fig10_linear.parquet``); :func:`main` is the command.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from planar_sim import OneWheelSimulator
from planar_sim.runner import write_atomic, write_text_atomic
from qprover.control import SlipPI
from qprover.errors import ParameterError
from qprover.physics import slip
from qprover.slip_loop import PIGains, SampleHold, operating_point
from qprover.slip_loop.loop import pi_controller, sampled_plant
from qprover.terramechanics import SLIP_SPEED_FLOOR, Soil, get_preset
from qprover.validation import check_choice, check_range
from qprover.vehicle import VehicleParams

__all__ = [
    "FIG10_S_REF",
    "Fig10Study",
    "LinearPrediction",
    "StartAnalysis",
    "StepResponse",
    "cli_main",
    "fig10_plot",
    "fig10_study",
    "linear_prediction",
    "main",
    "simulate_step",
    "start_analysis",
    "tail_rate",
]

#: The desired slip of Fig. 10 [-].
FIG10_S_REF = 0.8

_DISCRETISATIONS = ("implicit", "forward")


@dataclass(frozen=True)
class StepResponse:
    """A logged nonlinear step response, one row per control sample.

    Each row holds the state measured at ``t`` and the torque then applied over the
    next control period.

    Attributes
    ----------
    label : str
        Legend text.
    discretisation : str
        The PI's discretisation (``"implicit"`` or ``"forward"``).
    s_ref : float
        Desired slip [-].
    gains : PIGains
        The PI gains.
    rate_hz : float
        Control rate [Hz].
    floor : float
        Speed floor of the slip denominator [m/s] (plant and PI).
    t : ndarray
        Sample times [s].
    v : ndarray
        Speed of the wheel centre [m/s].
    rim_speed : ndarray
        R omega [m/s].
    slip : ndarray
        Slip the PI measures: the corrected Eq. 1 with the floor [-].
    slip_exact : ndarray
        The corrected Eq. 1 without the floor [-]; NaN at v = R omega = 0.
    torque : ndarray
        Torque applied after the sample [N m].
    traction : ndarray
        Raw traction F_t over the last physics sub-step [N].
    saturated : ndarray of bool
        Whether the PI's output was clipped at the torque limit.
    """

    label: str
    discretisation: str
    s_ref: float
    gains: PIGains
    rate_hz: float
    floor: float
    t: NDArray[np.float64]
    v: NDArray[np.float64]
    rim_speed: NDArray[np.float64]
    slip: NDArray[np.float64]
    slip_exact: NDArray[np.float64]
    torque: NDArray[np.float64]
    traction: NDArray[np.float64]
    saturated: NDArray[np.bool_]

    def to_pandas(self) -> Any:
        """The log as a pandas DataFrame (one row per sample, with the label)."""
        import pandas as pd

        return pd.DataFrame({
            "label": self.label, "discretisation": self.discretisation, "t": self.t,
            "v": self.v, "rim_speed": self.rim_speed, "slip": self.slip,
            "slip_exact": self.slip_exact, "torque": self.torque,
            "traction": self.traction, "saturated": self.saturated,
        })


_NO_FLOOR = 5e-324  # the smallest positive float [m/s]


def _exact_slip(v: NDArray[np.float64], rw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Corrected Eq. 1 without a floor, ``(R w - v) / max(|R w|, |v|)``; NaN at rest.

    The kernel :func:`qprover.physics.slip` with the smallest positive float as its
    floor: exact wherever a speed is non-zero."""
    s = np.array([slip(a, b, _NO_FLOOR) for a, b in zip(v.tolist(), rw.tolist(), strict=True)])
    return np.where((v == 0.0) & (rw == 0.0), np.nan, s)


def _check_common(vehicle: VehicleParams, soil: Soil, gains: PIGains) -> None:
    if not isinstance(vehicle, VehicleParams):
        raise ParameterError(f"vehicle = {vehicle!r}: expected a qprover.vehicle.VehicleParams")
    if not isinstance(soil, Soil):
        raise ParameterError(f"soil = {soil!r}: expected a qprover.terramechanics.Soil")
    if not isinstance(gains, PIGains):
        raise ParameterError(f"gains = {gains!r}: expected a qprover.slip_loop.PIGains")


def simulate_step(
    vehicle: VehicleParams,
    soil: Soil,
    *,
    s_ref: float = FIG10_S_REF,
    gains: PIGains | None = None,
    duration_s: float = 3.0,
    rate_hz: float = 1000.0,
    dt: float = 1e-3,
    discretisation: str = "implicit",
    floor: float = SLIP_SPEED_FLOOR,
    label: str | None = None,
) -> StepResponse:
    """Simulate the slip step response of one wheel from rest (the nonlinear model).

    Parameters
    ----------
    vehicle : VehicleParams
        The rover: wheel radius and inertia, torque limit, quarter mass (Eq. 21).
    soil : Soil
        The soil (the PI's traction estimate uses the same soil).
    s_ref : float
        Desired slip s* [-], ``-1 < s_ref < 1`` (Fig. 10: 0.8).
    gains : PIGains, optional
        PI gains; default Fig. 10's K_p = K_i = 100.
    duration_s : float
        Simulated time [s], ``0 < duration_s <= 60``.
    rate_hz : float
        Control rate [Hz]; the control period must be a whole number of ``dt``.
    dt : float
        Physics step [s].
    discretisation : {"implicit", "forward"}
        The PI's discretisation (:class:`qprover.control.SlipPI`).
    floor : float
        Speed floor of the slip denominator [m/s], for the plant and the PI.
    label : str, optional
        Legend text; default names the discretisation.

    Returns
    -------
    StepResponse

    Raises
    ------
    ParameterError
        For a value out of range, naming it.
    """
    gains = PIGains.fig10() if gains is None else gains
    _check_common(vehicle, soil, gains)
    o = "simulate_step"
    s_ref = check_range(o, "s_ref", s_ref, gt=-1.0, lt=1.0, unit="-")
    duration_s = check_range(o, "duration_s", duration_s, gt=0.0, le=60.0, unit="s")
    rate_hz = check_range(o, "rate_hz", rate_hz, gt=0.0, le=1e6, unit="Hz")
    dt = check_range(o, "dt", dt, gt=0.0, le=0.05, unit="s")
    check_choice(o, "discretisation", discretisation, _DISCRETISATIONS)
    ratio = 1.0 / (rate_hz * dt)
    nsub = round(ratio)
    if nsub < 1 or abs(ratio - nsub) > 1e-9 * ratio:
        raise ParameterError(
            f"{o}: rate_hz = {rate_hz:g} and dt = {dt:g}: the control period must be a "
            "whole number of physics steps")
    sim = OneWheelSimulator(vehicle, soil, dt, slip_floor=floor)
    pi = SlipPI(gains.kp, gains.ki, vehicle.torque_limit, rate_hz=rate_hz,
                discretisation=discretisation, radius=vehicle.radius, inertia=vehicle.J,
                patch=sim.patch, floor=floor)
    n = round(duration_s * rate_hz)
    R = vehicle.radius
    log = np.empty((n, 6))
    sat = np.zeros(n, dtype=bool)
    ref4 = [s_ref] * 4
    for k in range(n):
        st = sim.state
        v, om = st.v, st.omega
        # SlipPI serves four wheels: give all four the same wheel, use the first.
        tq = pi.step(ref4, (v, v, v, v), (om, om, om, om))[0]
        log[k] = (st.t, v, R * om, pi.s[0], tq, st.traction)
        sat[k] = pi.saturated[0]
        for _ in range(nsub):
            sim.step(tq)
    return StepResponse(
        label=label or f"nonlinear, {discretisation} PI",
        discretisation=discretisation, s_ref=s_ref, gains=gains, rate_hz=rate_hz,
        floor=floor, t=log[:, 0].copy(), v=log[:, 1].copy(), rim_speed=log[:, 2].copy(),
        slip=log[:, 3].copy(), slip_exact=_exact_slip(log[:, 1], log[:, 2]),
        torque=log[:, 4].copy(), traction=log[:, 5].copy(), saturated=sat,
    )


@dataclass(frozen=True)
class LinearPrediction:
    """The linear closed loop's response to the same step, about (v0, s0 = s*).

    Attributes
    ----------
    label : str
        Legend text.
    v0 : float
        Speed of the linearisation [m/s].
    s0 : float
        Slip of the linearisation, the desired slip [-].
    t : ndarray
        Times [s].
    slip : ndarray
        Predicted slip [-].
    offset_torque : float
        The constant torque offset d at the plant input [N m] (module docstring).
    poles : tuple of complex
        Closed-loop poles as continuous-time rates [rad/s] (``log(z) / T`` for a
        sampled loop).
    """

    label: str
    v0: float
    s0: float
    t: NDArray[np.float64]
    slip: NDArray[np.float64]
    offset_torque: float
    poles: tuple[complex, ...]

    @property
    def slow_pole(self) -> float:
        """The closed-loop rate nearest to 0, ``-min |Re(pole)|`` [rad/s]."""
        return -min(abs(p.real) for p in self.poles)


def linear_prediction(
    vehicle: VehicleParams,
    soil: Soil,
    v0: float,
    *,
    s_ref: float = FIG10_S_REF,
    gains: PIGains | None = None,
    sampling: SampleHold | None = None,
    duration_s: float = 3.0,
    floor: float = SLIP_SPEED_FLOOR,
    label: str | None = None,
) -> LinearPrediction:
    """The slip step response from rest predicted by the linear loop at (v0, s_ref).

    Parameters
    ----------
    vehicle, soil : VehicleParams, Soil
        As in :func:`simulate_step`.
    v0 : float
        Speed at which the plant is linearised [m/s] (the linear plant is frozen there;
        ``qprover.slip_loop.V0_RANGE``).
    s_ref : float
        Desired slip, also the slip of the linearisation [-].
    gains : PIGains, optional
        Default Fig. 10's gains.
    sampling : SampleHold, optional
        The sample-and-hold (``c2d`` with the PI's discretisation, or Padé); None for
        the continuous loop (then sampled on a 1 ms grid).
    duration_s : float
        Length of the prediction [s].
    floor : float
        Speed floor of the slip [m/s].
    label : str, optional
        Legend text.

    Returns
    -------
    LinearPrediction
    """
    gains = PIGains.fig10() if gains is None else gains
    _check_common(vehicle, soil, gains)
    duration_s = check_range("linear_prediction", "duration_s", duration_s, gt=0.0, le=60.0,
                             unit="s")
    op = operating_point(vehicle, soil, v0, s_ref, floor=floor)
    P = sampled_plant(op, sampling)
    C = pi_controller(gains, sampling, op)
    # The affine model about the slip-stationary trajectory, from s = 0, I = 0:
    # a step of the reference plus a torque offset d at the plant input.
    d = op.pole / op.gain * op.s0 - op.torque
    implicit = (sampling is not None and sampling.method == "c2d"
                and sampling.discretisation == "implicit")
    if implicit:
        assert sampling is not None
        kg = gains.kp * sampling.period * op.ds_domega / op.J  # K_p g (SlipPI)
        d += kg * op.R * op.traction / (1.0 + kg)
    T = control.feedback(C * P, 1)
    PS = control.feedback(P, C)
    if sampling is not None and sampling.method == "c2d":
        h = sampling.period
        tt = np.arange(round(duration_s / h)) * h
    else:
        h = 0.0
        tt = np.linspace(0.0, duration_s, round(duration_s / 1e-3) + 1)
    y_r = np.asarray(control.step_response(T, T=tt).outputs, dtype=float).reshape(-1)
    y_d = np.asarray(control.step_response(PS, T=tt).outputs, dtype=float).reshape(-1)
    poles = np.asarray(control.poles(T), dtype=complex)
    if h > 0.0:
        poles = np.log(poles.astype(complex)) / h
    if label is None:
        how = "continuous" if sampling is None else sampling.label
        label = f"linear, v0 = {op.v0:g} m/s ({how})"
    return LinearPrediction(
        label=label, v0=op.v0, s0=op.s0, t=np.asarray(tt, dtype=np.float64),
        slip=s_ref * y_r + d * y_d,
        offset_torque=float(d), poles=tuple(complex(p) for p in poles),
    )


@dataclass(frozen=True)
class StartAnalysis:
    """What happens at t = 0+, read from a logged response (see ``docs/stability.md``).

    Attributes
    ----------
    label : str
        The response's label.
    floor : float
        Speed floor of the slip denominator [m/s].
    first_step_rim_accel : float
        R d(omega)/dt over the first control period [m/s^2].
    first_step_body_accel : float
        dv/dt over the first control period [m/s^2].
    exact_slip_after_first_step : float
        Exact slip (no floor) at the first sample after t = 0 [-]: the value it jumps to.
    slip_after_first_step : float
        The slip the PI measures there (with the floor) [-].
    exact_slip_limit : float
        ``1 - a_v / a_rim``: the exact slip's limit as t -> 0+ along the first step's
        direction in the (v, R omega) plane [-].
    t_leave_floor : float or None
        Time from which max(|v|, |R omega|) stays at or above the floor [s]: from then
        on the measured slip is exact (None if it never does).
    max_jump_exact : float
        Largest one-sample change of the exact slip over the first ``window_s`` [-].
    max_jump_measured : float
        The same for the measured slip [-].
    saturated_until : float or None
        End of the first stretch of torque saturation [s] (None if never saturated).
    t_within_5pct : float or None
        First time after which |s - s*| stays within 5 % of s* [s].
    window_s : float
        Window of the jump statistics [s].
    """

    label: str
    floor: float
    first_step_rim_accel: float
    first_step_body_accel: float
    exact_slip_after_first_step: float
    slip_after_first_step: float
    exact_slip_limit: float
    t_leave_floor: float | None
    max_jump_exact: float
    max_jump_measured: float
    saturated_until: float | None
    t_within_5pct: float | None
    window_s: float

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return asdict(self)


def _settle_time(t: NDArray[np.float64], s: NDArray[np.float64], s_ref: float,
                 tol: float) -> float | None:
    out = np.abs(s - s_ref) > tol
    if not out.any():
        return float(t[0])
    last = int(np.flatnonzero(out)[-1])
    return float(t[last + 1]) if last + 1 < t.size else None


def start_analysis(resp: StepResponse, *, window_s: float = 0.05) -> StartAnalysis:
    """Measure the start of a step response from rest (module docstring).

    Parameters
    ----------
    resp : StepResponse
        A response of :func:`simulate_step` started from rest.
    window_s : float
        Window after t = 0 of the one-sample jump statistics [s].
    """
    if not isinstance(resp, StepResponse):
        raise ParameterError(f"resp = {resp!r}: expected a StepResponse")
    if resp.t.size < 3 or resp.v[0] != 0.0 or resp.rim_speed[0] != 0.0:
        raise ParameterError("resp: expected a response from rest (v = R omega = 0 at t = 0) "
                             "with at least 3 samples")
    h = float(resp.t[1] - resp.t[0])
    a_rim = float(resp.rim_speed[1] / h)
    a_v = float(resp.v[1] / h)
    lim = 1.0 - a_v / a_rim if a_rim > 0.0 else math.nan
    below = np.flatnonzero(np.maximum(np.abs(resp.v), np.abs(resp.rim_speed)) < resp.floor)
    t_leave = float(resp.t[below[-1] + 1]) if below[-1] + 1 < resp.t.size else None
    w = resp.t <= window_s
    se = resp.slip_exact[w]
    # The exact slip is undefined at t = 0 (rest); its jump is from the measured 0 there.
    se = np.where(np.isnan(se), resp.slip[w], se)
    sat = resp.saturated
    sat_until: float | None = None
    if sat.any():
        first = int(np.flatnonzero(sat)[0])
        after = np.flatnonzero(~sat[first:])
        sat_until = float(resp.t[first + after[0]]) if after.size else None
    return StartAnalysis(
        label=resp.label,
        floor=resp.floor,
        first_step_rim_accel=a_rim,
        first_step_body_accel=a_v,
        exact_slip_after_first_step=float(resp.slip_exact[1]),
        slip_after_first_step=float(resp.slip[1]),
        exact_slip_limit=lim,
        t_leave_floor=t_leave,
        max_jump_exact=float(np.max(np.abs(np.diff(se)))),
        max_jump_measured=float(np.max(np.abs(np.diff(resp.slip[w])))),
        saturated_until=sat_until,
        t_within_5pct=_settle_time(resp.t, resp.slip, resp.s_ref, 0.05 * abs(resp.s_ref)),
        window_s=window_s,
    )


def tail_rate(t: NDArray[np.float64], s: NDArray[np.float64], s_ref: float,
              t0: float, t1: float) -> float:
    """Decay rate of the slip error over (t0, t1), in 1/s: minus the slope of log|s* - s|.

    A least-squares fit; NaN if the error changes sign or vanishes in the window.
    """
    w = (t >= t0) & (t <= t1)
    e = s_ref - s[w]
    if e.size < 2 or not (np.all(e > 0.0) or np.all(e < 0.0)):
        return math.nan
    slope = np.polyfit(t[w], np.log(np.abs(e)), 1)[0]
    return float(-slope)


@dataclass
class Fig10Study:
    """The Fig. 10 study: responses, predictions, the t = 0+ analysis and the files.

    Attributes
    ----------
    responses : list of StepResponse
        Nonlinear responses, one per PI discretisation.
    predictions : list of LinearPrediction
        Linear predictions, one per linearisation speed.
    starts : list of StartAnalysis
        The t = 0+ analysis of each response.
    tail_window : tuple of float
        Window of the tail-rate fit [s].
    files : list of Path
        Files written.
    """

    responses: list[StepResponse]
    predictions: list[LinearPrediction]
    starts: list[StartAnalysis]
    tail_window: tuple[float, float]
    files: list[Path] = field(default_factory=list)

    def summary_dict(self) -> dict[str, Any]:
        """Every number of the study, JSON-ready."""
        t0, t1 = self.tail_window
        out: dict[str, Any] = {"tail_window_s": [t0, t1], "nonlinear": [], "linear": []}
        for r, st in zip(self.responses, self.starts, strict=True):
            out["nonlinear"].append({
                "label": r.label, "discretisation": r.discretisation, "s_ref": r.s_ref,
                "kp": r.gains.kp, "ki": r.gains.ki, "rate_hz": r.rate_hz,
                "duration_s": float(r.t[-1] + r.t[1] - r.t[0]),
                "final_slip": float(r.slip[-1]),
                "final_error": float(r.s_ref - r.slip[-1]),
                "max_error_after_1s": float(np.max(np.abs(r.s_ref - r.slip[r.t >= 1.0])))
                if np.any(r.t >= 1.0) else None,
                "tail_rate_per_s": tail_rate(r.t, r.slip, r.s_ref, t0, t1),
                "final_speed_mps": float(r.v[-1]),
                "start": st.to_dict(),
            })
        for p in self.predictions:
            out["linear"].append({
                "label": p.label, "v0": p.v0, "s0": p.s0,
                "offset_torque_Nm": p.offset_torque,
                "poles_rad_s": [[z.real, z.imag] for z in p.poles],
                "slow_pole_rad_s": p.slow_pole,
                "tail_rate_per_s": tail_rate(p.t, p.slip, p.s0, t0, t1),
                "final_slip": float(p.slip[-1]),
            })
        return out

    def summary(self) -> str:
        """A few lines for the terminal."""
        d = self.summary_dict()
        lines = []
        for r in d["nonlinear"]:
            st = r["start"]
            lines.append(
                f"{r['label']}: s({r['duration_s']:g} s) = {r['final_slip']:.4f}, "
                f"tail rate {r['tail_rate_per_s']:.3f} 1/s; t=0+: exact slip jumps to "
                f"{st['exact_slip_after_first_step']:.3f} (measured "
                f"{st['slip_after_first_step']:.3f}), exact from t = {st['t_leave_floor']} s")
        for p in d["linear"]:
            lines.append(f"{p['label']}: slow pole {p['slow_pole_rad_s']:.3f} rad/s, "
                         f"offset {p['offset_torque_Nm']:.3f} N m, "
                         f"s(end) = {p['final_slip']:.4f}")
        return "\n".join(lines)


def fig10_study(
    out: str | Path | None = None,
    *,
    vehicle: VehicleParams | None = None,
    soil: Soil | str = "paper-dry-sand",
    s_ref: float = FIG10_S_REF,
    gains: PIGains | None = None,
    duration_s: float = 3.0,
    rate_hz: float = 1000.0,
    discretisations: tuple[str, ...] = _DISCRETISATIONS,
    linear_speeds: tuple[float, ...] = (0.1, 0.5, 2.0),
    tail_window: tuple[float, float] = (0.5, 2.5),
    figures: bool = True,
    progress: Any = None,
) -> Fig10Study:
    """Run the Fig. 10 study and, with ``out``, write its files.

    Parameters
    ----------
    out : path, optional
        Output directory (created); None computes only.
    vehicle : VehicleParams, optional
        Default the paper's rover (Table I).
    soil : Soil or str
        A soil or a preset name.
    s_ref, gains, duration_s, rate_hz : as in :func:`simulate_step`
    discretisations : tuple of str
        PI discretisations to simulate.
    linear_speeds : tuple of float
        Speeds of the linear predictions [m/s]; each uses the sampled loop with the
        first discretisation (``SampleHold`` ``c2d``).
    tail_window : (float, float)
        Window of the tail-rate fit [s].
    figures : bool
        Write ``fig10.png`` too.
    progress : callable, optional
        ``progress(step, done, total)``, called before each simulation and prediction.
    """
    vehicle = VehicleParams.paper() if vehicle is None else vehicle
    soil_ = get_preset(soil) if isinstance(soil, str) else soil
    gains = PIGains.fig10() if gains is None else gains
    if not discretisations:
        raise ParameterError("discretisations: expected at least one of "
                             f"{_DISCRETISATIONS}")
    total = len(discretisations) + len(linear_speeds) + (1 if out is not None else 0)

    def step(what: str, done: int) -> None:
        if progress is not None:
            progress(what, done, total)

    responses = []
    for i, d in enumerate(discretisations):
        step(f"nonlinear step response ({d} PI)", i)
        responses.append(simulate_step(vehicle, soil_, s_ref=s_ref, gains=gains,
                                       duration_s=duration_s, rate_hz=rate_hz,
                                       discretisation=d))
    hold = SampleHold.at_rate(rate_hz, method="c2d", discretisation=discretisations[0])
    predictions = []
    for i, v0 in enumerate(linear_speeds):
        step(f"linear prediction at v0 = {v0:g} m/s", len(discretisations) + i)
        predictions.append(linear_prediction(vehicle, soil_, v0, s_ref=s_ref, gains=gains,
                                             sampling=hold, duration_s=duration_s))
    step("writing files", total - 1)
    study = Fig10Study(responses=responses, predictions=predictions,
                       starts=[start_analysis(r) for r in responses],
                       tail_window=(float(tail_window[0]), float(tail_window[1])))
    if out is None:
        return study
    import pandas as pd

    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    nl = pd.concat([r.to_pandas() for r in responses], ignore_index=True)
    lin = pd.concat([pd.DataFrame({"label": p.label, "v0": p.v0, "t": p.t, "slip": p.slip})
                     for p in predictions], ignore_index=True)
    summary = json.dumps(study.summary_dict(), indent=2, allow_nan=True) + "\n"
    study.files += [
        write_text_atomic(outp / "fig10.json", summary),
        write_atomic(outp / "fig10_nonlinear.parquet",
                     lambda p: nl.to_parquet(p, index=False, engine="pyarrow")),
        write_atomic(outp / "fig10_linear.parquet",
                     lambda p: lin.to_parquet(p, index=False, engine="pyarrow")),
    ]
    if figures:
        from planar_sim.plots import save_figure

        fig = fig10_plot(study)
        study.files.append(save_figure(fig, outp / "fig10.png", dpi=130))
    step("done", total)
    return study


#: Line colours of the responses in :func:`fig10_plot`.
_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def fig10_plot(study: Fig10Study, *, zoom_s: float = 0.03) -> Any:
    """Fig. 10: the slip step response, nonlinear and linear, with a zoom on t = 0+.

    Parameters
    ----------
    study : Fig10Study
        From :func:`fig10_study`.
    zoom_s : float
        Length of the zoom on the start [s].

    Returns
    -------
    matplotlib.figure.Figure
        Four panels: the whole response; the slip error on a log scale; the slip over
        the first ``zoom_s`` (measured, with the speed floor, and exact); the speeds and
        torque over the same window.
    """
    from matplotlib.figure import Figure

    if not isinstance(study, Fig10Study):
        raise ParameterError(f"study = {study!r}: expected a Fig10Study")
    fig = Figure(figsize=(9.0, 13.0), layout="constrained")
    ax_a, ax_e, ax_b, ax_c = fig.subplots(4, 1)
    s_ref = study.responses[0].s_ref
    t_end = float(study.responses[0].t[-1])
    ax_a.step([-0.05 * t_end, 0.0, t_end], [0.0, s_ref, s_ref], where="post", color="k",
              ls="--", lw=1.0, label=f"desired s* = {s_ref:g}")
    for i, r in enumerate(study.responses):
        ax_a.plot(r.t, r.slip, color=_COLOURS[i % 5], lw=1.6, label=r.label)
    for j, p in enumerate(study.predictions):
        ax_a.plot(p.t, p.slip, color=str(0.15 + 0.25 * j), lw=1.0, ls=":", label=p.label)
    g = study.responses[0].gains
    ax_a.set(xlabel="t [s]", ylabel="slip s [-]",
             title=f"Fig. 10: slip step from rest, Kp = {g.kp:g}, Ki = {g.ki:g}, "
                   f"{study.responses[0].rate_hz:g} Hz")
    ax_a.set_ylim(-0.05, 1.05)
    ax_a.grid(True, alpha=0.3)
    ax_a.legend(fontsize=8, loc="lower right")

    for i, r in enumerate(study.responses):
        ax_e.semilogy(r.t, np.abs(r.s_ref - r.slip), color=_COLOURS[i % 5], lw=1.6,
                      label=r.label)
    for j, p in enumerate(study.predictions):
        ax_e.semilogy(p.t, np.abs(p.s0 - p.slip), color=str(0.15 + 0.25 * j), lw=1.0,
                      ls=":", label=f"{p.label}, slow pole {p.slow_pole:.3f} rad/s")
    t0, t1 = study.tail_window
    ax_e.axvspan(t0, t1, color="k", alpha=0.05, label="window of the tail-rate fit")
    ax_e.set(xlabel="t [s]", ylabel="|s* - s| [-]",
             title="slip error: the tail decays at the slow closed-loop pole")
    ax_e.set_ylim(1e-4, 1.0)
    ax_e.grid(True, which="both", alpha=0.3)
    ax_e.legend(fontsize=7, loc="upper right")

    for i, (r, st) in enumerate(zip(study.responses, study.starts, strict=True)):
        w = r.t <= zoom_s
        c = _COLOURS[i % 5]
        ax_b.plot(r.t[w] * 1e3, r.slip[w], color=c, marker=".", lw=1.4,
                  label=f"{r.label}: measured (floor {r.floor:g} m/s)")
        ax_b.plot(r.t[w] * 1e3, r.slip_exact[w], color=c, marker="x", ls="--", lw=0.9,
                  label=f"{r.label}: exact (no floor)")
        if st.t_leave_floor is not None:
            ax_b.axvline(st.t_leave_floor * 1e3, color=c, lw=0.7, alpha=0.6)
        ax_c.plot(r.t[w] * 1e3, r.rim_speed[w], color=c, lw=1.4, label=f"R omega, {r.label}")
        ax_c.plot(r.t[w] * 1e3, r.v[w], color=c, lw=1.0, ls="--", label=f"v, {r.label}")
    ax_b.axhline(s_ref, color="k", ls="--", lw=0.8)
    ax_b.set(xlabel="t [ms]", ylabel="slip s [-]",
             title="t = 0+: the exact slip jumps (Fig. 3); vertical lines: both speeds "
                   "above the floor")
    ax_b.set_ylim(-1.05, 1.05)
    ax_b.grid(True, alpha=0.3)
    ax_b.legend(fontsize=7, loc="lower right")
    ax_c.axhline(study.responses[0].floor, color="k", lw=0.8, ls=":",
                 label="slip speed floor")
    ax_c.set(xlabel="t [ms]", ylabel="speed [m/s]")
    ax_c.grid(True, alpha=0.3)
    ax_t = ax_c.twinx()
    for i, r in enumerate(study.responses):
        w = r.t <= zoom_s
        ax_t.step(r.t[w] * 1e3, r.torque[w], where="post", color=_COLOURS[i % 5], lw=0.7,
                  alpha=0.5)
    ax_t.set_ylabel("torque [N m] (thin steps)")
    ax_c.legend(fontsize=7, loc="upper left")
    return fig


def main(out: str | Path, *, soil: str = "paper-dry-sand", figures: bool = True,
         progress: Any = None) -> int:
    """The ``qprover analyze fig10`` command: run :func:`fig10_study`, print a summary.

    Returns
    -------
    int
        0 on success, 2 for invalid input.
    """
    t0 = time.perf_counter()
    try:
        study = fig10_study(out, soil=soil, figures=figures, progress=progress)
    except (ParameterError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(study.summary())
    print(f"wrote {len(study.files)} files to {out} in {time.perf_counter() - t0:.1f} s")
    return 0


def cli_main(argv: list[str] | None = None) -> int:
    """``python -m analysis.fig10 --out DIR [--soil NAME] [--no-figures]``."""
    import argparse

    from qprover.terramechanics import preset_names

    ap = argparse.ArgumentParser(prog="python -m analysis.fig10",
                                 description="Fig. 10: the slip step response of one wheel "
                                             "from rest (s* = 0.8, Kp = Ki = 100).")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--soil", default="paper-dry-sand", choices=preset_names())
    ap.add_argument("--no-figures", action="store_true", help="write the data files only")
    args = ap.parse_args(argv)
    return main(args.out, soil=args.soil, figures=not args.no_figures)


if __name__ == "__main__":
    raise SystemExit(cli_main())
