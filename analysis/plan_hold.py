r"""The predictive stacks' reading of the plan between solves: what each hold does.

A predictive stack solves its MPC at 50 Hz for a plan of 40 ms steps and asks the wheels,
every 1 kHz period, for a pull read from that plan as ``plan_hold`` says
(:data:`qprover.control.predictive.PLAN_HOLDS`): ``"zero"`` (the plan's step, the
default), ``"linear"`` (between the plan's steps) or ``"ramp"`` (from the pull asked
before the solve to the plan's, over one solve period).

For each (scenario, stack, hold) the study runs the closed loop (once, or once per start
with ``--nudge``, below) and gives:

* the largest step of the forward force asked of the wheels between two periods in
  which the plan acts [N] (:func:`largest_wrench_step`, from ``ctrl_F_X`` and
  ``ctrl_mpc_active``): the jump at a solve;
* the rms change of the four motor torques from one period to the next [N m] (the run
  metric ``torque_change_rms_Nm``), the tracking metrics, the energy and the verdict.

The default cases are the built-in scenarios on which the predictive stacks run. Prints
a table and writes ``holds.json`` (atomically)::

    qprover analyze plan-hold --out results/plan-hold
    qprover analyze plan-hold --scenario paper-right-bend --hold zero --hold ramp

By default each case is one run. On the cases the predictive spread study
(:mod:`analysis.predictive_spread`) finds sensitive, a nudge of the start moves the
tracking metrics as much as a change of hold does, so one run per hold cannot tell the
holds apart. ``--nudge M`` (repeatable) also runs each case with its start moved
sideways by M [m] (``initial.y``, the same moves for every hold; write a negative move
as ``--nudge=-1e-9``). The table then gives the median and the range over the runs.
For every hold against the first one it also gives a paired comparison
(:func:`paired_holds`): the runs of the same start are compared, and the table gives
how many are lower and higher, the median difference and the two-sided Wilcoxon
signed-rank p-value::

    qprover analyze plan-hold --scenario cell.toml --hold zero --hold ramp \
        --nudge 1e-12 --nudge=-1e-12 --nudge 1e-9 --nudge=-1e-9

(``cell.toml`` from ``qprover analyze map-cell``). ``docs/results.md`` (*Reading the
plan between solves*) gives the measured tables.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planar_sim.runner import build_closed_loop
from qprover.control.predictive import PLAN_HOLDS
from qprover.errors import ParameterError

from .predictive_spread import check_nudges, nudged_scenario
from .study_cli import case_parser, log_columns, refuse_owned_override, run_grid

__all__ = [
    "DEFAULT_SCENARIOS",
    "DEFAULT_STACKS",
    "PAIRED_METRICS",
    "HoldRow",
    "NudgedRun",
    "PairedHolds",
    "cli",
    "format_table",
    "hold_row",
    "largest_wrench_step",
    "paired_holds",
]

DEFAULT_SCENARIOS = ("paper-right-bend", "lane-change", "figure-eight", "s-curve", "circle",
                     "paper-right-bend-lete-sand", "paper-right-bend-wong-reece",
                     "lane-change-wong-reece")
DEFAULT_STACKS = ("predictive/qp",)
#: The metrics :func:`paired_holds` compares by default.
PAIRED_METRICS = ("rms_cross_track_m", "max_cross_track_m", "torque_change_rms_Nm")


def largest_wrench_step(log: Mapping[str, NDArray[np.float64]]) -> float | None:
    """The largest ``|F_X(k) - F_X(k-1)|`` [N] over the consecutive periods in which the
    plan acted (``ctrl_mpc_active`` 1 in both); None when there are no such two periods.

    Raises
    ------
    ParameterError
        When a column is missing.
    """
    f_x, flag = log_columns(log, ("ctrl_F_X", "ctrl_mpc_active"), "a predictive stack's log")
    active = flag == 1.0
    both = active[1:] & active[:-1]
    if not both.any():
        return None
    return float(np.abs(np.diff(f_x))[both].max())


@dataclass(frozen=True)
class NudgedRun:
    """One run of a case with its start moved sideways.

    Attributes
    ----------
    nudge_m : float
        The move of the start [m] (``initial.y``).
    largest_wrench_step_N : float or None
        :func:`largest_wrench_step` of the run [N].
    metrics : dict
        The run's :class:`~qprover.metrics.RunMetrics` (``to_dict``).
    """

    nudge_m: float
    largest_wrench_step_N: float | None
    metrics: dict[str, Any]


@dataclass(frozen=True)
class HoldRow:
    """One (scenario, stack, hold) case: its run as built, and its nudged runs.

    Attributes
    ----------
    scenario, stack, hold : str
        The case and the ``plan_hold``.
    largest_wrench_step_N : float or None
        :func:`largest_wrench_step` of the run as built [N].
    metrics : dict
        The run's :class:`~qprover.metrics.RunMetrics` (``to_dict``), as built.
    nudged : tuple of NudgedRun
        The runs with the start moved (``--nudge``), in the order of the moves; empty by
        default.
    """

    scenario: str
    stack: str
    hold: str
    largest_wrench_step_N: float | None
    metrics: dict[str, Any]
    nudged: tuple[NudgedRun, ...] = field(default=())

    def values(self, metric: str) -> list[Any]:
        """``metric`` of the run as built, then of each nudged run (``largest_wrench_step_N``
        or a :class:`~qprover.metrics.RunMetrics` field)."""
        if metric == "largest_wrench_step_N":
            return [self.largest_wrench_step_N, *(r.largest_wrench_step_N for r in self.nudged)]
        return [self.metrics[metric], *(r.metrics[metric] for r in self.nudged)]


@dataclass(frozen=True)
class PairedHolds:
    """One hold against a reference hold on the same starts of one case, for one metric.

    Attributes
    ----------
    scenario, stack : str
        The case.
    hold, against : str
        The hold compared and the reference hold.
    metric : str
        The metric (lower is better for every default one).
    n : int
        Pairs compared: the runs of the same start with the metric finite in both.
    lower, higher : int
        Pairs in which ``hold``'s value is below, above ``against``'s.
    median_difference : float or None
        Median of ``hold - against`` over the pairs (None without a pair).
    p_value : float or None
        Two-sided Wilcoxon signed-rank p-value of the differences (:func:`scipy.stats.
        wilcoxon`, exact for small samples); 1.0 when every difference is 0, None
        without a pair.
    """

    scenario: str
    stack: str
    hold: str
    against: str
    metric: str
    n: int
    lower: int
    higher: int
    median_difference: float | None
    p_value: float | None


def _one_run(scenario: str, stack: str, sets: Sequence[str], dy: float
             ) -> tuple[float | None, dict[str, Any]]:
    res = build_closed_loop(nudged_scenario(scenario, dy, sets), stack).run()
    step = largest_wrench_step({k: res[k] for k in ("ctrl_F_X", "ctrl_mpc_active")})
    return step, res.metrics.to_dict()


def hold_row(scenario: str, stack: str, hold: str, overrides: Sequence[str] = (),
             nudges: Sequence[float] = ()) -> HoldRow:
    """Run a predictive ``stack`` on ``scenario`` with ``plan_hold = hold``, as built and
    once per nudge.

    Parameters
    ----------
    scenario : str
        A built-in scenario or a TOML path.
    stack : str
        A predictive stack (``predictive/<allocator>``).
    hold : str
        One of :data:`~qprover.control.predictive.PLAN_HOLDS`.
    overrides : sequence of str
        ``--set`` overrides applied to the run before the hold (not ``plan_hold``, not
        ``initial.y``).
    nudges : sequence of float
        Sideways moves of the start [m] (each nonzero, at most 1e-3 m in size), one nudged
        run each (:func:`analysis.predictive_spread.nudged_scenario`).

    Raises
    ------
    ParameterError
        When the hold is not one of ``PLAN_HOLDS``, the overrides set ``plan_hold`` or
        ``initial.y``, a nudge is out of range, or the stack is not predictive.
    ScenarioError
        When the scenario or an override is refused.
    """
    if not stack.startswith("predictive/"):
        raise ParameterError(f"stack = {stack!r}: expected a predictive stack "
                             "(predictive/<allocator>)")
    if hold not in PLAN_HOLDS:
        raise ParameterError(f"--hold = {hold!r}: expected one of {PLAN_HOLDS}")
    refuse_owned_override(overrides, "controller.options.plan_hold", "plan_hold", "--hold")
    check_nudges(nudges, overrides)
    sets = [*overrides, f"controller.options.plan_hold='{hold}'"]
    step, metrics = _one_run(scenario, stack, sets, 0.0)
    nudged = tuple(NudgedRun(float(dy), *_one_run(scenario, stack, sets, dy))
                   for dy in nudges)
    return HoldRow(scenario=scenario, stack=stack, hold=hold, largest_wrench_step_N=step,
                   metrics=metrics, nudged=nudged)


def paired_holds(rows: Sequence[HoldRow], metrics: Sequence[str] = PAIRED_METRICS
                 ) -> list[PairedHolds]:
    """Every hold of a case against the case's first hold, start by start.

    The rows of one (scenario, stack) are paired run by run: the run as built with the run
    as built, each nudged run with the run of the same move. A case with one hold, or
    rows whose moves differ, gives no comparison.

    Parameters
    ----------
    rows : sequence of HoldRow
        The study's rows (:func:`hold_row`), the reference hold first in each case.
    metrics : sequence of str
        The metrics compared (default :data:`PAIRED_METRICS`).
    """
    from scipy.stats import wilcoxon

    cases: dict[tuple[str, str], list[HoldRow]] = {}
    for r in rows:
        cases.setdefault((r.scenario, r.stack), []).append(r)
    out = []
    for (scenario, stack), group in cases.items():
        ref = group[0]
        for other in group[1:]:
            if [n.nudge_m for n in other.nudged] != [n.nudge_m for n in ref.nudged]:
                continue
            for metric in metrics:
                diffs = [float(a) - float(b)
                         for a, b in zip(other.values(metric), ref.values(metric), strict=True)
                         if a is not None and b is not None
                         and math.isfinite(a) and math.isfinite(b)]
                d = np.array(diffs)
                p: float | None
                if d.size == 0:
                    p = None
                elif not d.any():
                    p = 1.0
                else:
                    p = float(wilcoxon(d).pvalue)
                out.append(PairedHolds(
                    scenario=scenario, stack=stack, hold=other.hold, against=ref.hold,
                    metric=metric, n=int(d.size), lower=int((d < 0).sum()),
                    higher=int((d > 0).sum()),
                    median_difference=float(np.median(d)) if d.size else None, p_value=p))
    return out


def _spread(values: Sequence[Any], digits: int) -> str:
    v = np.array([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return "-"
    return f"{np.median(v):.{digits}f} [{v.min():.{digits}f}, {v.max():.{digits}f}]"


def _nudged_table(rows: Sequence[HoldRow]) -> str:
    w = max([len("scenario"), *(len(r.scenario) for r in rows)])
    lines = [f"{'scenario':<{w}} {'stack':<16} {'hold':<6} {'stable':>6}  median [min, max]: "
             "rms m | max m | dT rms N m | dF max N"]
    for r in rows:
        stable = sum(bool(s) for s in r.values("stable"))
        lines.append(
            f"{r.scenario:<{w}} {r.stack:<16} {r.hold:<6} {stable:>3}/{1 + len(r.nudged):<2}  "
            f"{_spread(r.values('rms_cross_track_m'), 4)} | "
            f"{_spread(r.values('max_cross_track_m'), 3)} | "
            f"{_spread(r.values('torque_change_rms_Nm'), 3)} | "
            f"{_spread(r.values('largest_wrench_step_N'), 1)}")
    pairs = paired_holds(rows)
    if pairs:
        lines += ["", "paired, start by start (the hold's value minus the reference's):",
                  f"{'scenario':<{w}} {'stack':<16} {'hold':<6} {'vs':<6} {'metric':<22} "
                  f"{'n':>3} {'lower':>5} {'higher':>6} {'median diff':>12} {'p':>7}"]
        for q in pairs:
            med = "-" if q.median_difference is None else f"{q.median_difference:+.4f}"
            p = "-" if q.p_value is None else f"{q.p_value:.3g}"
            lines.append(f"{q.scenario:<{w}} {q.stack:<16} {q.hold:<6} {q.against:<6} "
                         f"{q.metric:<22} {q.n:>3} {q.lower:>5} {q.higher:>6} {med:>12} "
                         f"{p:>7}")
    return "\n".join(lines)


def format_table(rows: Sequence[HoldRow]) -> str:
    """The rows as a text table (``dF max``: :func:`largest_wrench_step`, "-" for none).

    With nudged runs, the median and range of each metric over a case's runs, the count of
    stable runs, then the paired comparisons (:func:`paired_holds`)."""
    if any(r.nudged for r in rows):
        return _nudged_table(rows)
    w = max([len("scenario"), *(len(r.scenario) for r in rows)])
    lines = [f"{'scenario':<{w}} {'stack':<22} {'hold':<6} {'dF max N':>8} {'dT rms':>7} "
             f"{'rms m':>7} {'max m':>7} {'energy J':>9} failure"]
    for r in rows:
        m = r.metrics
        step = "-" if r.largest_wrench_step_N is None else f"{r.largest_wrench_step_N:.2f}"
        lines.append(
            f"{r.scenario:<{w}} {r.stack:<22} {r.hold:<6} {step:>8} "
            f"{m['torque_change_rms_Nm']:>7.3f} {m['rms_cross_track_m']:>7.4f} "
            f"{m['max_cross_track_m']:>7.4f} {m['energy_J']:>9.1f} {m['failure'] or '-'}")
    return "\n".join(lines)


def cli(argv: list[str] | None = None) -> int:
    """The study's command line (``--scenario``, ``--stack``, ``--hold``, ``--nudge``,
    ``--set``, ``--out``)."""
    ap = case_parser(__doc__, DEFAULT_SCENARIOS, DEFAULT_STACKS, "results/plan-hold",
                     stack_kind="a predictive stack")
    ap.add_argument("--hold", action="append", dest="holds", metavar="HOLD",
                    help=f"a plan_hold (repeatable; default: {', '.join(PLAN_HOLDS)}); "
                    "the first is the paired comparisons' reference")
    ap.add_argument("--nudge", action="append", type=float, default=[], metavar="M",
                    help="also run each case with its start moved sideways by M [m] "
                    "(repeatable; default: none)")
    args = ap.parse_args(argv)

    def paired(rows: list[HoldRow]) -> dict[str, Any]:
        return {"paired": [asdict(q) for q in paired_holds(rows)]}

    return run_grid(lambda sc, st, h: hold_row(sc, st, h, args.overrides, args.nudge), args,
                    DEFAULT_SCENARIOS, DEFAULT_STACKS, lambda st: args.holds or PLAN_HOLDS,
                    format_table, args.out / "holds.json", extra=paired)

if __name__ == "__main__":
    raise SystemExit(cli())
