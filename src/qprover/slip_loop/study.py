"""The slip-loop study: margin maps, Bode and Nyquist figures, loop-shaped gains.

:func:`slip_loop_study` is what ``analysis/slip_loop_study.py`` (and the ``qprover analyze
slip-loop`` command) run. It writes into ``out_dir``:

* ``margins.json``: one row per operating point, gain set and sampling (v0, s0, kp, ki,
  gain margin, phase margin [deg], crossover [rad/s], Ms, bandwidth [rad/s], stable);
  infinite or undefined values are JSON null;
* ``loopshaped.json``: the loop-shaped gains (scheduled on speed and a single pair for the
  forward PI, scheduled for the implicit PI), their targets and every point where a
  target is missed;
* ``margin_map_<gains>_<sampling>.png``, ``bode_<gains>.png``, ``nyquist_<gains>.png``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..terramechanics import Soil, get_preset
from ..vehicle import VehicleParams
from .design import LoopShapingResult, LoopTargets, loopshape
from .loop import PIGains, SampleHold
from .margins import MarginMap, margin_map

__all__ = [
    "DEFAULT_S0",
    "DEFAULT_TARGETS",
    "DEFAULT_V0",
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


def paper_gain_sets() -> dict[str, PIGains]:
    """The paper's two gain sets: Table I (300, 1000) and Fig. 10 (100, 100)."""
    return {"table-i": PIGains.table_i(), "fig10": PIGains.fig10()}


@dataclass(frozen=True)
class SlipLoopStudy:
    """What :func:`slip_loop_study` computed and wrote.

    Attributes
    ----------
    maps : dict
        ``(gain set, sampling label) -> MarginMap``.
    designs : dict
        ``name -> LoopShapingResult``: ``"scheduled-forward"``, ``"single-forward"`` and
        ``"scheduled-implicit"`` (the discretisation of the sampled PI they assume).
    files : tuple of Path
        Every file written.
    """

    maps: Mapping[tuple[str, str], MarginMap]
    designs: Mapping[str, LoopShapingResult]
    files: tuple[Path, ...]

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


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def slip_loop_study(
    out_dir: str | Path,
    *,
    soil: str | Soil = "paper-dry-sand",
    vehicle: VehicleParams | None = None,
    v0: Sequence[float] = DEFAULT_V0,
    s0: Sequence[float] = DEFAULT_S0,
    rate_hz: float = 1000.0,
    gain_sets: Mapping[str, PIGains] | None = None,
    targets: LoopTargets = DEFAULT_TARGETS,
    figures: bool = True,
) -> SlipLoopStudy:
    """Run the slip-loop study and write its files (see the module docstring).

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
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
    figures : bool
        False writes the JSON files only.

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
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    hold = SampleHold.at_rate(rate_hz)
    implicit = SampleHold.at_rate(rate_hz, discretisation="implicit")
    samplings: list[SampleHold | None] = [
        None, hold, implicit, SampleHold.at_rate(rate_hz, method="pade")
    ]

    maps: dict[tuple[str, str], MarginMap] = {}
    for name, gains in sets.items():
        for samp in samplings:
            m = margin_map(veh, soil_obj, v0, s0, gains, samp)
            maps[(name, m.sampling)] = m
    designs = {
        "scheduled-forward": loopshape(veh, soil_obj, targets, v0, s0, sampling=hold),
        "single-forward": loopshape(veh, soil_obj, targets, v0, s0, sampling=hold,
                                    schedule=False),
        "scheduled-implicit": loopshape(veh, soil_obj, targets, v0, s0, sampling=implicit),
    }

    rows: list[dict[str, Any]] = []
    for (name, _), m in maps.items():
        rows.extend({"gain_set": name, **r.to_dict()} for r in m.rows)
    for name in ("scheduled-forward", "scheduled-implicit"):
        rows.extend({"gain_set": f"loopshaped-{name}", **r.to_dict()}
                    for r in designs[name].rows)
    files: list[Path] = []
    meta = {
        "soil": soil_name,
        "rate_hz": rate_hz,
        "gain_sets": {k: {"kp": g.kp, "ki": g.ki} for k, g in sets.items()},
        "null_means": "infinite or undefined: gm with no phase crossover, pm/wc with no "
        "gain crossover, ms for an unstable loop, bandwidth above the grid",
        "units": {"v0": "m/s", "s0": "-", "kp": "N m", "ki": "N m/s", "gm": "-",
                  "gm_db": "dB", "pm_deg": "deg", "wc": "rad/s", "ms": "-",
                  "bandwidth": "rad/s"},
    }
    p = out / "margins.json"
    p.write_text(json.dumps({**meta, "rows": rows}, indent=1))
    files.append(p)
    p = out / "loopshaped.json"
    p.write_text(json.dumps(
        {"soil": soil_name, **{k: d.to_dict() for k, d in designs.items()}}, indent=1
    ))
    files.append(p)

    if figures:
        files.extend(_write_figures(out, veh, soil_obj, sets, maps, samplings))
    return SlipLoopStudy(maps=maps, designs=designs, files=tuple(files))


def _write_figures(
    out: Path,
    veh: VehicleParams,
    soil: Soil,
    sets: Mapping[str, PIGains],
    maps: Mapping[tuple[str, str], MarginMap],
    samplings: Sequence[SampleHold | None],
) -> list[Path]:
    from .plots import bode_plot, margin_map_plot, nyquist_plot
    from .response import loop_response

    files: list[Path] = []
    for (name, samp), m in maps.items():
        p = out / f"margin_map_{_slug(name)}_{_slug(samp)}.png"
        margin_map_plot(m, title=f"{name}: kp={m.gains.kp:g}, ki={m.gains.ki:g} ({samp}); "
                        "x = unstable").savefig(p, dpi=110)
        files.append(p)
    hold = samplings[1]
    for name, gains in sets.items():
        resp = [loop_response(veh, soil, v, s, gains, hold) for v, s in RESPONSE_POINTS]
        v, s = RESPONSE_POINTS[1]
        resp.append(loop_response(veh, soil, v, s, gains, None))
        for kind, fn in (("bode", bode_plot), ("nyquist", nyquist_plot)):
            p = out / f"{kind}_{_slug(name)}.png"
            fn(resp, title=f"{name}: kp={gains.kp:g}, ki={gains.ki:g}").savefig(p, dpi=110)
            files.append(p)
    return files
