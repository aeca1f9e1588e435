"""The predictive stacks' reading of the plan between solves: what each hold does.

A predictive stack solves its MPC at 50 Hz for a plan of 40 ms steps and asks the wheels,
every 1 kHz period, for a pull read from that plan as ``plan_hold`` says
(:data:`qprover.control.predictive.PLAN_HOLDS`): ``"zero"`` (the plan's step, the
default), ``"linear"`` (between the plan's steps) or ``"ramp"`` (from the pull asked
before the solve to the plan's, over one solve period).

For each (scenario, stack, hold) the study runs the closed loop once and gives:

* the largest step of the forward force asked of the wheels between two periods in
  which the plan acts [N] (:func:`largest_wrench_step`, from ``ctrl_F_X`` and
  ``ctrl_mpc_active``): the jump at a solve;
* the rms change of the four motor torques from one period to the next [N m] (the run
  metric ``torque_change_rms_Nm``), the tracking metrics, the energy and the verdict.

The default cases are the built-in scenarios on which the predictive stacks run. Prints
a table and writes ``holds.json`` (atomically)::

    qprover analyze plan-hold --out results/plan-hold
    qprover analyze plan-hold --scenario paper-right-bend --hold zero --hold ramp

``docs/results.md`` (*Reading the plan between solves*) gives the measured table. One
run per case: on the cases the predictive spread study finds sensitive, a nudge of the
start moves the tracking metrics as much as a change of hold does.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planar_sim.runner import build_closed_loop
from planar_sim.scenario import load_scenario
from qprover.control.predictive import PLAN_HOLDS
from qprover.errors import ParameterError

from .study_cli import log_columns, one_setting_study, refuse_owned_override

__all__ = [
    "DEFAULT_SCENARIOS",
    "DEFAULT_STACKS",
    "HoldRow",
    "cli",
    "format_table",
    "hold_row",
    "largest_wrench_step",
]

DEFAULT_SCENARIOS = ("paper-right-bend", "lane-change", "figure-eight", "s-curve", "circle",
                     "paper-right-bend-lete-sand", "paper-right-bend-wong-reece",
                     "lane-change-wong-reece")
DEFAULT_STACKS = ("predictive/qp",)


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
class HoldRow:
    """One (scenario, stack, hold) run.

    Attributes
    ----------
    scenario, stack, hold : str
        The case and the ``plan_hold``.
    largest_wrench_step_N : float or None
        :func:`largest_wrench_step` of the run [N].
    metrics : dict
        The run's :class:`~qprover.metrics.RunMetrics` (``to_dict``).
    """

    scenario: str
    stack: str
    hold: str
    largest_wrench_step_N: float | None
    metrics: dict[str, Any]


def hold_row(scenario: str, stack: str, hold: str, overrides: Sequence[str] = ()) -> HoldRow:
    """Run a predictive ``stack`` on ``scenario`` with ``plan_hold = hold``.

    Parameters
    ----------
    scenario : str
        A built-in scenario or a TOML path.
    stack : str
        A predictive stack (``predictive/<allocator>``).
    hold : str
        One of :data:`~qprover.control.predictive.PLAN_HOLDS`.
    overrides : sequence of str
        ``--set`` overrides applied to the run before the hold (not ``plan_hold``).

    Raises
    ------
    ParameterError
        When the hold is not one of ``PLAN_HOLDS``, the overrides set ``plan_hold``, or the
        stack is not predictive.
    ScenarioError
        When the scenario or an override is refused.
    """
    if not stack.startswith("predictive/"):
        raise ParameterError(f"stack = {stack!r}: expected a predictive stack "
                             "(predictive/<allocator>)")
    if hold not in PLAN_HOLDS:
        raise ParameterError(f"--hold = {hold!r}: expected one of {PLAN_HOLDS}")
    refuse_owned_override(overrides, "controller.options.plan_hold", "plan_hold", "--hold")
    sets = [*overrides, f"controller.options.plan_hold='{hold}'"]
    res = build_closed_loop(load_scenario(scenario, sets), stack).run()
    step = largest_wrench_step({k: res[k] for k in ("ctrl_F_X", "ctrl_mpc_active")})
    return HoldRow(scenario=scenario, stack=stack, hold=hold, largest_wrench_step_N=step,
                   metrics=res.metrics.to_dict())


def format_table(rows: Sequence[HoldRow]) -> str:
    """The rows as a text table (``dF max``: :func:`largest_wrench_step`, "-" for none)."""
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
    """The study's command line (``--scenario``, ``--stack``, ``--hold``, ``--set``,
    ``--out``)."""
    return one_setting_study(
        argv, __doc__, scenarios=DEFAULT_SCENARIOS, stacks=DEFAULT_STACKS,
        stack_kind="a predictive stack", out="results/plan-hold", flag="--hold",
        help=f"a plan_hold (repeatable; default: {', '.join(PLAN_HOLDS)})",
        values=PLAN_HOLDS, parse=str, row=hold_row, table=format_table,
        filename="holds.json")

if __name__ == "__main__":
    raise SystemExit(cli())
