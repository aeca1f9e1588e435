"""The stall recovery: switched or mixed, how often it acts and what the torques do.

A model-based stack with ``low_speed_allocator_options`` gives the forward force a
priority while the rover is nearly stopped although its reference moves on
(:class:`qprover.control.stall_recovery.StallRecovery`). With ``low_speed_blend`` = 0 it
switches allocator at ``low_speed``; with a band it mixes the two allocations, the
low-speed one's weight growing from 0 at ``low_speed`` to 1 at ``low_speed - blend``.

For each (scenario, stack, blend) the study runs the closed loop once and reads from its
log, with the stack's own rule (:meth:`StallRecovery.weights` on ``meas_vx`` and
``ctrl_v_ref``):

* the periods in which the recovery acts (weight > 0), those at full weight, how often
  it is switched in (the periods that enter it) and its mean weight while it acts
  (:func:`low_speed_metrics`);
* the arc position the reference reached [m] (a stalled rover falls behind it, and the
  run's ``failure`` says ``stalled``);
* the rms change of the four motor torques from one period to the next [N m] (the run
  metric ``torque_change_rms_Nm``) and the tracking metrics.

The default cases are the stiff-heading bend with the recovery
(``paper-right-bend-stall-recovery``) and :data:`TIGHT_BEND`, the small map's slowest,
tightest cell (0.5 m/s, radius 0.3 m, 12 s) with the same recovery. Prints a table and
writes ``recovery.json`` (atomically)::

    qprover analyze stall-recovery --out results/stall-recovery
    qprover analyze stall-recovery --blend 0 --blend 0.1 --stack predictive/qp

``docs/results.md`` (*Beyond the paper: stall recovery*) gives the measured table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planar_sim.runner import RunResult, build_closed_loop
from planar_sim.scenario import load_scenario
from qprover.control.model_based import ModelBasedStack
from qprover.control.stall_recovery import StallRecovery
from qprover.errors import ParameterError

from .study_cli import log_columns, one_setting_study, with_owned_speed

__all__ = [
    "DEFAULT_BLENDS",
    "DEFAULT_SCENARIOS",
    "DEFAULT_STACKS",
    "TIGHT_BEND",
    "RecoveryRow",
    "cli",
    "format_table",
    "low_speed_metrics",
    "recovery_row",
    "recovery_run",
    "rising_edges",
]

#: The small map's slowest, tightest cell with the recovery below 0.3 m/s: a case name
#: of this study, the paper's bend with these overrides.
TIGHT_BEND = "tight-bend"
_CASES: dict[str, tuple[str, tuple[str, ...]]] = {
    TIGHT_BEND: ("paper-right-bend", (
        "reference.cruise_speed=0.5", "reference.radius=0.3", "duration_s=12",
        "controller.options.low_speed=0.3",
        "controller.options.low_speed_allocator_options={weights=[3.0, 4.3478260869565215]}",
    )),
}
DEFAULT_SCENARIOS = ("paper-right-bend-stall-recovery", TIGHT_BEND)
DEFAULT_STACKS = ("model-based/qp",)
DEFAULT_BLENDS = (0.0, 0.1, 0.2)


def rising_edges(flag: NDArray[np.bool_]) -> NDArray[np.intp]:
    """The indices where a 0/1 log flag turns on (a flag already on at row 0 counts)."""
    on = np.asarray(flag, dtype=bool)
    return np.flatnonzero(on & ~np.concatenate(([False], on[:-1])))


def low_speed_metrics(log: Mapping[str, NDArray[np.float64]],
                      recovery: StallRecovery | None) -> dict[str, Any]:
    """How a stack's stall recovery acted in a run, from its log and its rule.

    Parameters
    ----------
    log : mapping of str to ndarray
        The log's columns ``meas_vx`` and ``ctrl_v_ref``.
    recovery : StallRecovery or None
        The stack's rule (``ModelBasedStack.stall_recovery``); None: the stack has no
        low-speed allocator.

    Returns
    -------
    dict
        ``low_speed_periods`` (weight > 0), ``low_speed_full_periods`` (weight 1),
        ``low_speed_switches`` (the periods that enter the recovery) and
        ``low_speed_mean_weight`` (over the periods in which it acts; None when it never
        does). All 0 (the weight None) without a low-speed allocator.

    Raises
    ------
    ParameterError
        When a column is missing.
    """
    vx, v_ref = log_columns(log, ("meas_vx", "ctrl_v_ref"), "a stack's log")
    if recovery is None:
        return {"low_speed_periods": 0, "low_speed_full_periods": 0,
                "low_speed_switches": 0, "low_speed_mean_weight": None}
    w = recovery.weights(vx, v_ref)
    acts = w > 0.0
    return {"low_speed_periods": int(acts.sum()),
            "low_speed_full_periods": int((w == 1.0).sum()),
            "low_speed_switches": int(rising_edges(acts).size),
            "low_speed_mean_weight": float(w[acts].mean()) if acts.any() else None}


@dataclass(frozen=True)
class RecoveryRow:
    """One (scenario, stack, blend) run.

    Attributes
    ----------
    scenario, stack : str
        The case (a scenario, or a case of this study such as :data:`TIGHT_BEND`).
    blend_mps : float or None
        ``low_speed_blend`` [m/s] (None: the stack's default).
    low_speed : dict
        :func:`low_speed_metrics` of the run, with the stack's ``low_speed`` and
        ``low_speed_blend`` [m/s] (``low_speed_mps``, ``blend_mps``; None without a
        low-speed allocator).
    final_arc_m : float
        The reference's arc position at the end of the run [m].
    metrics : dict
        The run's :class:`~qprover.metrics.RunMetrics` (``to_dict``).
    """

    scenario: str
    stack: str
    blend_mps: float | None
    low_speed: dict[str, Any]
    final_arc_m: float
    metrics: dict[str, Any]


def _case(scenario: str, blend: float | None, overrides: Sequence[str]
          ) -> tuple[str, list[str]]:
    base, own = _CASES.get(scenario, (scenario, ()))
    return base, with_owned_speed([*own, *overrides], "controller.options.low_speed_blend",
                                  "low_speed_blend", "--blend", blend)


def recovery_run(scenario: str, overrides: Sequence[str], stack: str
                 ) -> tuple[ModelBasedStack, RunResult, dict[str, NDArray[np.float64]],
                            dict[str, Any]]:
    """Run a model-based ``stack`` on ``scenario`` with ``overrides``; return the stack,
    the result, its log's columns, and how the stall recovery acted
    (:func:`low_speed_metrics`, with the rule's ``low_speed_mps`` and ``blend_mps``, None
    without a low-speed allocator).

    Raises
    ------
    ParameterError
        When the stack is not model-based (nor adaptive, nor predictive).
    ScenarioError
        When the scenario or an override is refused.
    """
    loop = build_closed_loop(load_scenario(scenario, list(overrides)), stack)
    c = loop.controller
    if not isinstance(c, ModelBasedStack):
        raise ParameterError(f"stack = {stack!r}: expected a model-based, adaptive or "
                             "predictive stack")
    res = loop.run()
    log = {k: res[k] for k in res.columns}
    rule = c.stall_recovery if c.low_speed_allocator is not None else None
    low = {"low_speed_mps": None if rule is None else rule.low_speed,
           "blend_mps": None if rule is None else rule.blend,
           **low_speed_metrics(log, rule)}
    return c, res, log, low


def recovery_row(scenario: str, stack: str, blend: float | None = None,
                 overrides: Sequence[str] = ()) -> RecoveryRow:
    """Run ``stack`` on ``scenario`` with ``low_speed_blend = blend``.

    Parameters
    ----------
    scenario : str
        A built-in scenario, a TOML path, or :data:`TIGHT_BEND`.
    stack : str
        A model-based, adaptive or predictive stack.
    blend : float, optional
        ``low_speed_blend`` [m/s]; None: the stack's default.
    overrides : sequence of str
        ``--set`` overrides applied to the run after the case's own (not
        ``low_speed_blend``).

    Raises
    ------
    ParameterError
        When the stack is not model-based, the blend is not finite, or the overrides set
        ``low_speed_blend``.
    ScenarioError
        When the scenario, an override or the blend is refused by the scenario or the
        stack (a blend wider than ``low_speed``, say).
    """
    base, sets = _case(scenario, blend, overrides)
    _, res, log, low = recovery_run(base, sets, stack)
    return RecoveryRow(scenario=scenario, stack=stack, blend_mps=blend, low_speed=low,
                       final_arc_m=float(log["ctrl_s_arc"][-1]),
                       metrics=res.metrics.to_dict())


def _fmt(v: Any, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def format_table(rows: Sequence[RecoveryRow]) -> str:
    """The rows as a text table ("-": no low-speed allocator; a blend marked * is the
    stack's default)."""
    w = max([len("scenario"), *(len(r.scenario) for r in rows)])
    head = (f"{'scenario':<{w}} {'stack':<20} {'blend':>6} {'acts':>5} {'full':>5} "
            f"{'entries':>7} {'mean w':>6} {'dT rms':>6} {'arc m':>6} {'rms m':>6} "
            f"{'max m':>6} {'final m':>7} failure")
    lines = [head]
    for r in rows:
        low, m = r.low_speed, r.metrics
        blend = (_fmt(r.blend_mps, '.2f') if r.blend_mps is not None
                 else _fmt(low["blend_mps"], '.2f') + "*")
        lines.append(
            f"{r.scenario:<{w}} {r.stack:<20} {blend:>6} {low['low_speed_periods']:>5d} "
            f"{low['low_speed_full_periods']:>5d} {low['low_speed_switches']:>7d} "
            f"{_fmt(low['low_speed_mean_weight'], '.2f'):>6} "
            f"{m['torque_change_rms_Nm']:>6.2f} {r.final_arc_m:>6.2f} "
            f"{m['rms_cross_track_m']:>6.3f} {m['max_cross_track_m']:>6.3f} "
            f"{m['final_position_error_m']:>7.2f} {m['failure'] or '-'}")
    return "\n".join(lines)


def _blend(text: str) -> float | None:
    return None if text.strip().lower() in ("none", "default") else float(text)


def cli(argv: list[str] | None = None) -> int:
    """The study's command line (``--scenario``, ``--stack``, ``--blend``, ``--set``,
    ``--out``)."""
    return one_setting_study(
        argv, __doc__, scenarios=DEFAULT_SCENARIOS, stacks=DEFAULT_STACKS,
        stack_kind="a model-based, adaptive or predictive stack", out="results/stall-recovery",
        flag="--blend", help="a low_speed_blend [m/s], or 'none' for the stack's default "
                             "(repeatable; default: 0, 0.1, 0.2)",
        values=DEFAULT_BLENDS, parse=_blend, row=recovery_row, table=format_table,
        filename="recovery.json")

if __name__ == "__main__":
    raise SystemExit(cli())
