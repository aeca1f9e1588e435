"""The slip-loop study: margin maps, Bode and Nyquist figures, loop-shaped gains.

:func:`slip_loop_study` computes the study and returns it as data
(:class:`SlipLoopStudy`); it writes no file. :mod:`analysis.slip_loop_study` (and the
``qprover analyze slip-loop`` command) writes it:

* ``margins.json`` (:meth:`SlipLoopStudy.margins_record`): one row per operating point,
  gain set and sampling (v0, s0, kp, ki, gain margin, phase margin [deg], crossover
  [rad/s], Ms, bandwidth [rad/s], stable); infinite or undefined values are JSON null;
* ``critical_speeds.json`` (:meth:`SlipLoopStudy.critical_speeds_record`) and
  ``point_margins.json`` (:meth:`SlipLoopStudy.point_margins_record`): the critical
  speeds of the literal PI, and the margins at the few points the docs name;
* ``loopshaped.json`` (:meth:`SlipLoopStudy.loopshaped_record`): the loop-shaped gains
  (scheduled on speed and a single pair for the forward PI, scheduled for the implicit
  PI), their targets and every point where a target is missed;
* the figures of :meth:`SlipLoopStudy.figures` (matplotlib, imported on demand):
  ``margin_map_<gains>_<sampling>.png``, ``bode_<gains>.png``, ``nyquist_<gains>.png``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from ..errors import ParameterError
from ..terramechanics import Soil, get_preset
from ..vehicle import VehicleParams
from .design import LoopShapingResult, LoopTargets, loopshape
from .loop import PIGains, SampleHold, loop_transfer, sampling_label
from .margins import MarginMap, _json_float, analyze, critical_speed, margin_map
from .plant import operating_point

#: The slips of :meth:`SlipLoopStudy.critical_speeds_record`.
CRITICAL_S0 = (-0.9, -0.5, 0.0, 0.3, 0.6, 0.8)
#: The operating points of :meth:`SlipLoopStudy.point_margins_record`: (gain set,
#: discretisation of the sampled PI, v0 [m/s], s0 [-]). The first two are the paper's
#: cruise speed; the last two are where python-control's gain margin goes wrong.
POINT_MARGINS = (("table-i", "implicit", 1.7, 0.3), ("table-i", "forward", 1.7, 0.3),
                 ("table-i", "forward", 1.5, 0.0), ("table-i", "forward", 3.0, 0.0))

__all__ = [
    "CRITICAL_S0",
    "DEFAULT_S0",
    "DEFAULT_TARGETS",
    "DEFAULT_V0",
    "POINT_MARGINS",
    "SlipLoopStudy",
    "paper_gain_sets",
    "slip_loop_study",
]

#: Default study grid: speeds [m/s] and slips [-].
DEFAULT_V0 = (0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
DEFAULT_S0 = tuple(float(x) for x in np.round(np.linspace(-0.9, 0.9, 19), 10) + 0.0)
#: Default loop-shaping targets of the study.
DEFAULT_TARGETS = LoopTargets(crossover=5.0, min_phase_margin_deg=45.0, max_sensitivity=2.0)
#: Operating points of the Bode and Nyquist figures (v0 [m/s], s0 [-]).
RESPONSE_POINTS = ((0.5, 0.2), (1.5, 0.2), (3.0, 0.2), (1.0, 0.8), (1.0, -0.5))

#: ``progress(step, done, total)``: called before each step of the study.
Progress = Callable[[str, int, int], None]


def paper_gain_sets() -> dict[str, PIGains]:
    """The paper's two gain sets: Table I (300, 1000) and Fig. 10 (100, 100)."""
    return {"table-i": PIGains.table_i(), "fig10": PIGains.fig10()}


@dataclass(frozen=True)
class SlipLoopStudy:
    """What :func:`slip_loop_study` computed.

    Attributes
    ----------
    maps : dict
        ``(gain set, sampling label) -> MarginMap``.
    designs : dict
        ``name -> LoopShapingResult``: ``"scheduled-forward"``, ``"single-forward"`` and
        ``"scheduled-implicit"`` (the discretisation of the sampled PI they assume).
    soil_name : str
        The preset name, or ``"custom"``.
    rate_hz : float
        Control rate of the sample-and-hold [Hz].
    gain_sets : dict
        ``name -> PIGains`` analysed.
    vehicle, soil :
        The vehicle and soil of the linearisation (for the figures).
    """

    maps: Mapping[tuple[str, str], MarginMap]
    designs: Mapping[str, LoopShapingResult]
    soil_name: str = "custom"
    rate_hz: float = 1000.0
    gain_sets: Mapping[str, PIGains] = field(default_factory=dict)
    vehicle: VehicleParams | None = field(default=None, repr=False)
    soil: Soil | None = field(default=None, repr=False)

    def summary(self) -> str:
        """Human-readable lines: stability per map, then the loop-shaping results."""
        lines = []
        for (name, samp), m in self.maps.items():
            n_bad = sum(not r.stable for r in m.rows)
            unstable_v = sorted({r.v0 for r in m.rows if not r.stable})
            where = f" (unstable at v0 in {unstable_v} m/s)" if n_bad else ""
            lines.append(f"{name:9s} {samp:14s}: {len(m.rows) - n_bad}/{len(m.rows)} "
                         f"points stable{where}")
        for name, d in self.designs.items():
            lines.append(f"[{name}] {d.summary()}")
        return "\n".join(lines)

    def margins_record(self) -> dict[str, Any]:
        """The content of ``margins.json``: metadata and one row per point (JSON-safe)."""
        rows: list[dict[str, Any]] = []
        for (name, _), m in self.maps.items():
            rows.extend({"gain_set": name, **r.to_dict()} for r in m.rows)
        for name in ("scheduled-forward", "scheduled-implicit"):
            if name in self.designs:
                rows.extend({"gain_set": f"loopshaped-{name}", **r.to_dict()}
                            for r in self.designs[name].rows)
        return {
            "soil": self.soil_name,
            "rate_hz": self.rate_hz,
            "gain_sets": {k: {"kp": g.kp, "ki": g.ki} for k, g in self.gain_sets.items()},
            "null_means": "infinite or undefined: gm with no phase crossover, pm/wc with no "
            "gain crossover, ms for an unstable loop, bandwidth above the grid",
            "units": {"v0": "m/s", "s0": "-", "kp": "N m", "ki": "N m/s", "gm": "-",
                      "gm_db": "dB", "pm_deg": "deg", "wc": "rad/s", "ms": "-",
                      "bandwidth": "rad/s"},
            "rows": rows,
        }

    def critical_speeds_record(
        self, s0: Sequence[float] = CRITICAL_S0,
    ) -> dict[str, Any]:
        """The content of ``critical_speeds.json``: for each gain set and each sampling
        of the literal PI at :attr:`rate_hz` (``c2d``, forward, and Padé 3), the speed
        [m/s] below which the loop at each slip ``s0`` is unstable
        (:func:`~qprover.slip_loop.margins.critical_speed`, 0.01-5 m/s, to 1e-4 m/s;
        None: no change in that bracket)."""
        if self.vehicle is None or self.soil is None:
            raise ParameterError("SlipLoopStudy.critical_speeds_record: the study has no "
                                 "vehicle and soil (made by slip_loop_study, it has both)")
        holds = {"c2d forward": SampleHold.at_rate(self.rate_hz, method="c2d",
                                                   discretisation="forward"),
                 "pade 3": SampleHold.at_rate(self.rate_hz, method="pade", pade_order=3)}
        rows = [{"gain_set": name, "sampling": label, "s0": float(s),
                 "critical_speed_mps": critical_speed(self.vehicle, self.soil, float(s), g,
                                                      hold)}
                for name, g in self.gain_sets.items() for label, hold in holds.items()
                for s in s0]
        return {"soil": self.soil_name, "rate_hz": self.rate_hz, "bracket_mps": [0.01, 5.0],
                "tol_mps": 1e-4, "rows": rows}

    def point_margins_record(
        self, points: Sequence[tuple[str, str, float, float]] = POINT_MARGINS,
    ) -> dict[str, Any]:
        """The content of ``point_margins.json``: the margins at a few named points.

        For each ``(gain set, discretisation, v0 [m/s], s0 [-])`` of ``points``, the loop
        with the sampled PI at :attr:`rate_hz` (``c2d``): the margins of
        :func:`~qprover.slip_loop.margins.analyze` (``ours``) and those of
        python-control's ``stability_margins`` on the same loop (``python_control``:
        gm, pm_deg, wc, the phase crossover wg [rad/s]). Infinite or undefined values
        are JSON null. The docs quote these; python-control's gain margin is kept to
        show where it differs from the loop's true one.
        """
        if self.vehicle is None or self.soil is None:
            raise ParameterError("SlipLoopStudy.point_margins_record: the study has no "
                                 "vehicle and soil (made by slip_loop_study, it has both)")
        rows = []
        for name, disc, v0, s0 in points:
            if name not in self.gain_sets:
                raise ParameterError(f"SlipLoopStudy.point_margins_record: gain set "
                                     f"{name!r} is not one of {sorted(self.gain_sets)}")
            gains = self.gain_sets[name]
            hold = SampleHold.at_rate(self.rate_hz, method="c2d", discretisation=disc)
            ours = analyze(self.vehicle, self.soil, v0, s0, gains, hold).to_dict()
            loop = loop_transfer(operating_point(self.vehicle, self.soil, v0, s0), gains,
                                 hold)
            gm, pm, _, wg, wc, _ = control.stability_margins(loop)
            theirs = {"gm": _json_float(gm), "pm_deg": _json_float(pm),
                      "wc": _json_float(wc), "wg": _json_float(wg)}
            rows.append({"gain_set": name, "sampling": f"c2d {disc}", "v0": float(v0),
                         "s0": float(s0),
                         "ours": {k: ours[k] for k in ("gm", "gm_db", "pm_deg", "wc", "ms",
                                                       "stable")},
                         "python_control": theirs})
        return {"soil": self.soil_name, "rate_hz": self.rate_hz,
                "units": {"v0": "m/s", "s0": "-", "gm": "-", "gm_db": "dB",
                          "pm_deg": "deg", "wc": "rad/s", "wg": "rad/s", "ms": "-"},
                "null_means": "infinite or undefined (NaN)", "rows": rows}

    def loopshaped_record(self) -> dict[str, Any]:
        """The content of ``loopshaped.json``: every design (JSON-safe)."""
        return {"soil": self.soil_name, **{k: d.to_dict() for k, d in self.designs.items()}}

    def figure_names(self) -> list[str]:
        """File names of :meth:`figures`, in order, without drawing anything."""
        names = [f"margin_map_{_slug(name)}_{_slug(samp)}.png" for name, samp in self.maps]
        for name in self.gain_sets:
            names += [f"bode_{_slug(name)}.png", f"nyquist_{_slug(name)}.png"]
        return names

    def figures(self, progress: Progress | None = None) -> Iterator[tuple[str, Any]]:
        """Yield ``(file name, matplotlib Figure)``: margin maps, Bode and Nyquist plots.

        Needs matplotlib (imported here, not when the package is imported).
        """
        from .plots import bode_plot, margin_map_plot, nyquist_plot
        from .response import loop_response

        if self.vehicle is None or self.soil is None:
            raise ParameterError("figures: this study was built without its vehicle and soil")
        names = self.figure_names()
        k = 0
        for (name, samp), m in self.maps.items():
            if progress is not None:
                progress(f"figure {names[k]}", k, len(names))
            k += 1
            yield names[k - 1], margin_map_plot(
                m, title=f"{name}: kp={m.gains.kp:g}, ki={m.gains.ki:g} ({samp}); "
                "x = unstable")
        hold = SampleHold.at_rate(self.rate_hz)
        for name, gains in self.gain_sets.items():
            resp = [loop_response(self.vehicle, self.soil, v, s, gains, hold)
                    for v, s in RESPONSE_POINTS]
            v, s = RESPONSE_POINTS[1]
            resp.append(loop_response(self.vehicle, self.soil, v, s, gains, None))
            for fn in (bode_plot, nyquist_plot):
                if progress is not None:
                    progress(f"figure {names[k]}", k, len(names))
                k += 1
                yield names[k - 1], fn(resp, title=f"{name}: kp={gains.kp:g}, ki={gains.ki:g}")


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def slip_loop_study(
    *,
    soil: str | Soil = "paper-dry-sand",
    vehicle: VehicleParams | None = None,
    v0: Sequence[float] = DEFAULT_V0,
    s0: Sequence[float] = DEFAULT_S0,
    rate_hz: float = 1000.0,
    gain_sets: Mapping[str, PIGains] | None = None,
    targets: LoopTargets = DEFAULT_TARGETS,
    progress: Progress | None = None,
) -> SlipLoopStudy:
    """Compute the slip-loop study (see the module docstring); write nothing.

    Parameters
    ----------
    soil : str or Soil
        A preset name (``qprover.terramechanics.preset_names()``) or a Soil.
    vehicle : VehicleParams, optional
        Default :meth:`VehicleParams.paper`.
    v0, s0 : sequence of float
        The grid of operating points [m/s], [-].
    rate_hz : float
        Control rate of the sample-and-hold [Hz].
    gain_sets : mapping, optional
        Named PI gains to analyse; default :func:`paper_gain_sets`.
    targets : LoopTargets
        Targets of the loop-shaping design (over the same grid, at ``rate_hz``).
    progress : callable, optional
        ``progress(step, done, total)``, called before each margin map and design.

    Returns
    -------
    SlipLoopStudy
    """
    soil_name = soil if isinstance(soil, str) else "custom"
    soil_obj = get_preset(soil) if isinstance(soil, str) else soil
    if not isinstance(soil_obj, Soil):
        raise ParameterError(f"soil = {soil!r}: expected a preset name or a Soil")
    veh = VehicleParams.paper() if vehicle is None else vehicle
    sets = dict(paper_gain_sets() if gain_sets is None else gain_sets)
    hold = SampleHold.at_rate(rate_hz)
    implicit = SampleHold.at_rate(rate_hz, discretisation="implicit")
    samplings: list[SampleHold | None] = [
        None, hold, implicit, SampleHold.at_rate(rate_hz, method="pade")
    ]
    total = len(sets) * len(samplings) + 3
    done = 0

    def step(what: str) -> None:
        nonlocal done
        if progress is not None:
            progress(what, done, total)
        done += 1

    maps: dict[tuple[str, str], MarginMap] = {}
    for name, gains in sets.items():
        for samp in samplings:
            step(f"margin map {name}, {sampling_label(samp)}")
            m = margin_map(veh, soil_obj, v0, s0, gains, samp)
            maps[(name, m.sampling)] = m
    step("loop shaping: scheduled-forward")
    designs = {"scheduled-forward": loopshape(veh, soil_obj, targets, v0, s0, sampling=hold)}
    step("loop shaping: single-forward")
    designs["single-forward"] = loopshape(veh, soil_obj, targets, v0, s0, sampling=hold,
                                          schedule=False)
    step("loop shaping: scheduled-implicit")
    designs["scheduled-implicit"] = loopshape(veh, soil_obj, targets, v0, s0,
                                              sampling=implicit)
    if progress is not None:
        progress("done", total, total)
    return SlipLoopStudy(maps=maps, designs=designs, soil_name=soil_name, rate_hz=rate_hz,
                         gain_sets=sets, vehicle=veh, soil=soil_obj)
