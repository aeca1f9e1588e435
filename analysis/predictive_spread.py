"""How far a stack's metrics move when the start moves sideways by a hair.

Each (scenario, stack) is run once as built and once per *nudge*: the initial position
moved sideways (``initial.y``) by a distance far below anything physical (default 1e-12
and 1e-9 m). A closed loop that contracts perturbations gives the same metrics to many
digits; one that amplifies them gives a spread, and its figures are a sample of a range,
not a value. For each nudged run the study reports:

* the metrics (those the regression stores, :data:`planar_sim.regression.STORED`);
* the *tolerance fraction* of each metric the regression compares: ``|nudged - base| /
  (abs + rel |base|)`` with the regression's own tolerances
  (:data:`planar_sim.regression.TOLERANCES`). Above 1, a golden value recorded on one
  machine could fail on another whose rounding differs by as little;
* when the two runs part: the first time [s] the distance between their positions
  exceeds 1e-9, 1e-6 and 1e-3 m (None: never).

Prints a table and writes ``spread.json`` (atomically)::

    .venv/bin/python -m analysis.predictive_spread --out results/predictive-spread
    qprover analyze predictive-spread --scenario figure-eight --stack predictive/qp

``docs/results.md`` (*The predictive stacks' spread*) gives the measured table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planar_sim.regression import TOLERANCES, stored_metrics, tolerance
from planar_sim.runner import run_scenario
from planar_sim.scenario import Scenario, load_scenario
from qprover.errors import ParameterError, QproverError

from .study_cli import case_parser, refuse_owned_override, refused, report

__all__ = [
    "DEFAULT_NUDGES",
    "DEFAULT_SCENARIOS",
    "DEFAULT_STACKS",
    "PART_THRESHOLDS",
    "SpreadRow",
    "SpreadStudy",
    "check_nudges",
    "cli",
    "first_exceedance",
    "nudge_spread",
    "nudged_scenario",
    "spread_study",
    "tolerance_fraction",
]

#: Sideways moves of the start [m].
DEFAULT_NUDGES = (1e-12, 1e-9)
#: Distances [m] between the two runs' positions whose first crossing is reported.
PART_THRESHOLDS = (1e-9, 1e-6, 1e-3)
#: The study's default cases: the regression's predictive cases and the curved scenarios.
DEFAULT_SCENARIOS = ("paper-right-bend", "lane-change", "circle", "s-curve", "figure-eight",
                     "paper-right-bend-lete-sand", "paper-right-bend-wong-reece")
DEFAULT_STACKS = ("model-based/qp", "predictive/qp", "predictive/pinv")


@dataclass(frozen=True)
class SpreadRow:
    """One nudged run against the run as built.

    Attributes
    ----------
    scenario, stack : str
        The case.
    nudge_m : float
        Sideways move of the start [m].
    base, nudged : dict
        The stored metrics of the run as built and of the nudged run.
    tolerance_fraction : dict
        Per compared metric, ``|nudged - base| / (abs + rel |base|)`` [-]
        (:func:`tolerance_fraction`).
    parted_at_s : dict
        Per threshold of :data:`PART_THRESHOLDS` [m] (as a string key), the first time
        [s] the two positions are farther apart, or None.
    """

    scenario: str
    stack: str
    nudge_m: float
    base: dict[str, Any]
    nudged: dict[str, Any]
    tolerance_fraction: dict[str, float]
    parted_at_s: dict[str, float | None]

    @property
    def worst_fraction(self) -> float:
        """The largest tolerance fraction over the compared metrics [-]."""
        return max(self.tolerance_fraction.values())


@dataclass(frozen=True)
class SpreadStudy:
    """The rows of a study, in (scenario, stack, nudge) order."""

    rows: tuple[SpreadRow, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the rows, the tolerances and the thresholds used."""
        return {
            "tolerances": {k: {"abs": a, "rel": r} for k, (a, r) in TOLERANCES.items()},
            "part_thresholds_m": list(PART_THRESHOLDS),
            "rows": [asdict(r) for r in self.rows],
        }

    def to_pandas(self) -> Any:
        """One row per nudged run: the case, the fractions and the parting times."""
        import pandas as pd

        return pd.DataFrame([
            {"scenario": r.scenario, "stack": r.stack, "nudge_m": r.nudge_m,
             **{f"frac_{k}": v for k, v in r.tolerance_fraction.items()},
             **{f"parted_{k}_m_s": v for k, v in r.parted_at_s.items()}}
            for r in self.rows
        ])


def tolerance_fraction(base: dict[str, Any], nudged: dict[str, Any]) -> dict[str, float]:
    """``|nudged - base| / (abs + rel |base|)`` for each metric of the regression's
    :data:`~planar_sim.regression.TOLERANCES` [-].

    Raises
    ------
    ParameterError
        When a metric is missing or not finite in either dict.
    """
    out = {}
    for key in TOLERANCES:
        try:
            b, n = float(base[key]), float(nudged[key])
        except (KeyError, TypeError):
            raise ParameterError(f"metric {key!r}: expected a number in both runs, got "
                                 f"{base.get(key)!r} and {nudged.get(key)!r}") from None
        if not (math.isfinite(b) and math.isfinite(n)):
            raise ParameterError(f"metric {key!r} = {b!r} / {n!r}: expected finite values")
        out[key] = abs(n - b) / tolerance(key, b)
    return out


def first_exceedance(
    t: NDArray[np.float64], distance: NDArray[np.float64],
    thresholds: Sequence[float] = PART_THRESHOLDS,
) -> dict[str, float | None]:
    """The first time [s] ``distance`` [m] exceeds each threshold (None: never).

    Raises
    ------
    ParameterError
        When ``t`` and ``distance`` differ in shape.
    """
    t = np.asarray(t, dtype=float)
    d = np.asarray(distance, dtype=float)
    if t.shape != d.shape or t.ndim != 1:
        raise ParameterError(f"t {t.shape} and distance {d.shape}: expected two 1-D arrays "
                             "of one length")
    out: dict[str, float | None] = {}
    for thr in thresholds:
        above = np.nonzero(d > thr)[0]
        out[f"{thr:g}"] = float(t[above[0]]) if above.size else None
    return out


def check_nudges(nudges: Sequence[float], overrides: Sequence[str] = ()) -> None:
    """Check the sideways moves of the start, and that ``overrides`` leave ``initial.y``
    to them.

    Raises
    ------
    ParameterError
        ``nudge = V: expected a finite move with 0 < |nudge| <= 1e-3 m``, or when an
        override sets ``initial.y``.
    """
    for dy in nudges:
        if not (math.isfinite(dy) and 0.0 < abs(dy) <= 1e-3):
            raise ParameterError(f"nudge = {dy!r}: expected a finite move with "
                                 "0 < |nudge| <= 1e-3 m")
    refuse_owned_override(overrides, "initial.y", "initial.y", "nudge")


def nudged_scenario(scenario: str, dy: float, overrides: Sequence[str] = ()) -> Scenario:
    """``scenario`` with ``overrides`` and its start moved sideways by ``dy`` [m]
    (``initial.y``; 0 is the scenario as built)."""
    return load_scenario(scenario, [*overrides, f"initial.y={dy!r}"])


def _run(scenario: str, stack: str, dy: float, overrides: Sequence[str]) -> Any:
    return run_scenario(nudged_scenario(scenario, dy, overrides), stack)


def nudge_spread(
    scenario: str, stack: str, nudges: Sequence[float] = DEFAULT_NUDGES,
    overrides: Sequence[str] = (),
) -> list[SpreadRow]:
    """Run ``stack`` on ``scenario`` as built and once per nudge; compare.

    Parameters
    ----------
    scenario : str
        A built-in scenario or a TOML path.
    stack : str
        A controller stack.
    nudges : sequence of float
        Sideways moves of the start [m], each nonzero and at most 1e-3 m in size.
    overrides : sequence of str
        ``--set`` overrides applied to every run (``initial.y`` is the study's).
    """
    check_nudges(nudges, overrides)
    base_run = _run(scenario, stack, 0.0, overrides)
    base = stored_metrics(base_run)
    rows = []
    for dy in nudges:
        run = _run(scenario, stack, dy, overrides)
        nudged = stored_metrics(run)
        n = min(len(base_run["t"]), len(run["t"]))  # a diverged run stops early
        dist = np.hypot(run["x"][:n] - base_run["x"][:n], run["y"][:n] - base_run["y"][:n])
        rows.append(SpreadRow(
            scenario=scenario, stack=stack, nudge_m=float(dy), base=base, nudged=nudged,
            tolerance_fraction=tolerance_fraction(base, nudged),
            parted_at_s=first_exceedance(base_run["t"][:n], dist),
        ))
    return rows


def spread_study(
    scenarios: Sequence[str] = DEFAULT_SCENARIOS, stacks: Sequence[str] = DEFAULT_STACKS,
    nudges: Sequence[float] = DEFAULT_NUDGES, overrides: Sequence[str] = (),
) -> SpreadStudy:
    """:func:`nudge_spread` over every (scenario, stack)."""
    return SpreadStudy(tuple(
        row for sc in scenarios for st in stacks
        for row in nudge_spread(sc, st, nudges, overrides)
    ))


def format_table(study: SpreadStudy) -> str:
    """The study as a text table: the worst fraction, its metric, the parting times."""
    head = (f"{'scenario':<28} {'stack':<16} {'nudge m':>8} {'worst':>6} {'metric':<24} "
            + " ".join(f"{'>' + k + ' m':>8}" for k in map("{:g}".format, PART_THRESHOLDS)))
    lines = [head]
    for r in study.rows:
        key = max(r.tolerance_fraction, key=r.tolerance_fraction.__getitem__)
        parts = " ".join(f"{'-' if v is None else f'{v:.2f}':>8}" for v in r.parted_at_s.values())
        lines.append(f"{r.scenario:<28} {r.stack:<16} {r.nudge_m:>8.0e} "
                     f"{r.worst_fraction:>6.2f} {key:<24} {parts}")
    return "\n".join(lines)


def cli(argv: list[str] | None = None) -> int:
    """The study's command line (``--scenario``, ``--stack``, ``--nudge``, ``--set``,
    ``--out``)."""
    ap = case_parser(__doc__, DEFAULT_SCENARIOS, DEFAULT_STACKS, "results/predictive-spread")
    ap.add_argument("--nudge", action="append", type=float,
                    help="a sideways move of the start [m] (repeatable; default: 1e-12, 1e-9)")
    args = ap.parse_args(argv)
    try:
        study = spread_study(args.scenario or DEFAULT_SCENARIOS, args.stack or DEFAULT_STACKS,
                             args.nudge or DEFAULT_NUDGES, args.overrides)
    except QproverError as exc:  # a bad scenario, stack, nudge or override
        return refused(exc)
    return report(format_table(study), args.out / "spread.json", study.to_dict())

if __name__ == "__main__":
    raise SystemExit(cli())
