"""The predictive stacks' stall guard: how often it switches, and the plan at its bounds.

A predictive stack hands over to the paper's law while the rover runs below
``stall_guard`` and its reference moves faster. Without hysteresis, a rover that the plan
slows and the paper's law speeds up rides the guard's speed, and the guard can switch
every period. ``stall_guard_release`` lets an engaged guard go only above that speed
(by default 0.05 m/s above ``stall_guard``; equal to it, no hysteresis).
For each (scenario, stack, release) the study runs the closed loop once, and reads from
its log:

* the periods under the guard and its engagements (``ctrl_mpc_guarded``), and the time
  of its first engagement [s];
* the rms change of the four motor torques from one period to the next [N m]: the
  chatter (the run metric ``torque_change_rms_Nm``, :mod:`qprover.metrics`);
* the periods under the stall recovery's low-speed allocator and how often it is
  switched in (:func:`analysis.stall_recovery.low_speed_metrics`; any model-based stack
  with ``low_speed_allocator_options``);
* the rms change of the plan's ``F_X`` [N] and ``M_psi`` [N m] from one solve to the
  next, over pairs of solves at which the plan acted (no guard, no fallback);
* the share of the periods in which the plan acts where a wheel's pull is within
  :data:`NEAR_BOUND` of its bound, and, at the upper and at the lower bound, the pull
  the wheels delivered as a share of the pull asked (``force_x / ctrl_DP``, over
  wheel-periods with ``|DP| > 1 N``);
* the run's tracking metrics; with ``--spread``, the worst tolerance share of nudged
  starts (:func:`analysis.predictive_spread.nudge_spread`).

Prints a table and writes ``guard.json`` (atomically)::

    .venv/bin/python -m analysis.stall_guard --out results/stall-guard
    qprover analyze stall-guard --release 0.4 --release 0.45 --spread

``docs/results.md`` (*The stall guard's chatter*) gives the measured table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qprover.control.predictive import PredictiveStack
from qprover.errors import ParameterError

from .stall_recovery import recovery_run, rising_edges
from .study_cli import case_parser, log_columns, run_grid, with_owned_speed

__all__ = [
    "DEFAULT_RELEASES",
    "DEFAULT_SCENARIOS",
    "DEFAULT_STACKS",
    "NEAR_BOUND",
    "GuardRow",
    "cli",
    "guard_metrics",
    "guard_row",
]

#: Release speeds [m/s] of the default study: 0.4 (the guard's speed: no hysteresis),
#: None (the stack's default, 0.45 m/s) and 0.6.
DEFAULT_RELEASES: tuple[float | None, ...] = (0.4, None, 0.6)
DEFAULT_SCENARIOS = ("paper-right-bend-wong-reece",)
DEFAULT_STACKS = ("predictive/qp", "predictive/pinv")
#: A pull within this share of its bound's size counts as at the bound [-].
NEAR_BOUND = 0.05
#: Smallest |asked pull| [N] over which the delivered share is averaged.
_MIN_PULL = 1.0

_WHEELS = (1, 2, 3, 4)


#: The per-wheel log columns guard_metrics reads, by prefix (``NAME_1`` .. ``NAME_4``).
_WHEEL_COLUMNS = ("ctrl_DP", "ctrl_lower", "ctrl_upper", "force_x")


def _rms(x: NDArray[np.float64]) -> float | None:
    return float(np.sqrt(np.mean(x ** 2))) if x.size else None


def guard_metrics(log: Mapping[str, NDArray[np.float64]], every: int) -> dict[str, Any]:
    """The guard's and the plan's figures from one predictive run's log.

    Parameters
    ----------
    log : mapping of str to ndarray
        The log's columns: ``t``, ``ctrl_mpc_guarded``, ``ctrl_mpc_active``,
        ``ctrl_F_X``, ``ctrl_M_psi``, ``ctrl_DP_i``, ``ctrl_lower_i``, ``ctrl_upper_i``,
        ``force_x_i`` (i = 1..4), one row per control period.
    every : int
        Control periods per MPC solve (a solve at rows 0, every, 2 every, ...).

    Returns
    -------
    dict
        ``guarded_periods``, ``engagements``, ``first_engaged_s`` (None: never),
        ``plan_F_X_change_rms_N``,
        ``plan_M_psi_change_rms_Nm`` (None: no two consecutive solves with the plan
        acting), ``near_bound_share`` (None: the plan never acts), and
        ``delivered_share_at_upper`` and ``_at_lower`` (None: no pull of more than 1 N
        at that bound).

    Raises
    ------
    ParameterError
        When ``every`` is not a positive int, or a column is missing.
    """
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ParameterError(f"every = {every!r}: expected an int >= 1 (control periods "
                             "per MPC solve)")
    wheel_names = [f"{name}_{i}" for name in _WHEEL_COLUMNS for i in _WHEELS]
    t, g, a, F, M, *per_wheel = log_columns(
        log, ("t", "ctrl_mpc_guarded", "ctrl_mpc_active", "ctrl_F_X", "ctrl_M_psi",
              *wheel_names), "a predictive stack's log")
    guarded, active = g > 0.0, a > 0.0
    dp, lo, up, fx = (np.column_stack(per_wheel[k:k + 4]) for k in range(0, 16, 4))
    starts = rising_edges(guarded)
    plan = active & ~guarded
    solves = np.arange(0, t.size, every)
    pair = solves[:-1][plan[solves[:-1]] & plan[solves[1:]]]
    at_up = plan[:, None] & (up - dp < NEAR_BOUND * np.abs(up))
    at_lo = plan[:, None] & (dp - lo < NEAR_BOUND * np.abs(lo))
    near = at_up | at_lo
    return {
        "guarded_periods": int(guarded.sum()),
        "engagements": int(starts.size),
        "first_engaged_s": float(t[starts[0]]) if starts.size else None,
        "plan_F_X_change_rms_N": _rms(F[pair + every] - F[pair]),
        "plan_M_psi_change_rms_Nm": _rms(M[pair + every] - M[pair]),
        "near_bound_share": float(near[plan].any(axis=1).mean()) if plan.any() else None,
        "delivered_share_at_upper": _delivered(fx, dp, at_up),
        "delivered_share_at_lower": _delivered(fx, dp, at_lo),
    }


def _delivered(fx: NDArray[np.float64], dp: NDArray[np.float64],
               at: NDArray[np.bool_]) -> float | None:
    """Mean delivered / asked pull over the wheel-periods ``at`` with ``|DP| > 1 N``."""
    asked = at & (np.abs(dp) > _MIN_PULL)
    return float(np.mean(fx[asked] / dp[asked])) if asked.any() else None


@dataclass(frozen=True)
class GuardRow:
    """One (scenario, stack, release) run.

    Attributes
    ----------
    scenario, stack : str
        The case.
    release_mps : float or None
        ``stall_guard_release`` [m/s] (None: the stack's default).
    guard : dict or None
        :func:`guard_metrics` of the run, with the guard's speed and the release in
        effect (``stall_guard_mps``, ``release_in_effect_mps``); None: not a predictive
        stack.
    low_speed : dict
        How the stall recovery acted (:func:`analysis.stall_recovery.recovery_run`), with
        its ``low_speed`` and ``low_speed_blend`` [m/s] (``low_speed_mps``,
        ``blend_mps``; None without a low-speed allocator).
    metrics : dict
        The run's :class:`~qprover.metrics.RunMetrics` (``to_dict``).
    worst_shares : list of float
        With ``spread``, the worst tolerance share per nudge [-]; else empty.
    """

    scenario: str
    stack: str
    release_mps: float | None
    guard: dict[str, Any] | None
    low_speed: dict[str, Any]
    metrics: dict[str, Any]
    worst_shares: list[float]


def _overrides(release: float | None, overrides: Sequence[str]) -> list[str]:
    return with_owned_speed(overrides, "controller.options.stall_guard_release",
                            "stall_guard_release", "--release", release)


def guard_row(
    scenario: str, stack: str, release: float | None = None,
    overrides: Sequence[str] = (), spread: bool = False,
) -> GuardRow:
    """Run ``stack`` on ``scenario`` with ``stall_guard_release = release``.

    Parameters
    ----------
    scenario : str
        A built-in scenario or a TOML path.
    stack : str
        A predictive stack (``predictive/<allocator>``), or a model-based or adaptive
        one (then only its stall recovery's figures; no ``release``).
    release : float, optional
        ``stall_guard_release`` [m/s]; None: the stack's default.
    overrides : sequence of str
        ``--set`` overrides applied to the run (not ``stall_guard_release``).
    spread : bool
        Also run nudged starts and give their worst tolerance shares.

    Raises
    ------
    ParameterError
        When the stack has no stall guard and a release is given (or is not a
        model-based stack at all), the release is not finite, or the overrides set
        ``stall_guard_release``.
    ScenarioError
        When the scenario, an override or the release is refused by the scenario or the
        stack (a release below ``stall_guard``, say).
    """
    if release is not None and not stack.startswith("predictive/"):
        raise ParameterError(f"release = {release!r}: stack {stack!r} has no stall guard "
                             "(a predictive stack has)")
    sets = _overrides(release, overrides)
    c, res, log, low = recovery_run(scenario, sets, stack)
    guard = None
    if isinstance(c, PredictiveStack):
        guard = {**guard_metrics(log, round(c.rate_hz / c.mpc_rate_hz)),
                 "stall_guard_mps": c.stall_guard, "release_in_effect_mps":
                 c.stall_guard_release}
    shares: list[float] = []
    if spread:
        from .predictive_spread import nudge_spread

        shares = [r.worst_fraction for r in nudge_spread(scenario, stack, overrides=sets)]
    return GuardRow(scenario=scenario, stack=stack, release_mps=release, guard=guard,
                    low_speed=low,
                    metrics=res.metrics.to_dict(), worst_shares=shares)


def _fmt(v: Any, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _release_text(r: GuardRow) -> str:
    if r.guard is None:
        return "-"
    if r.release_mps is None:
        return f"{r.guard['release_in_effect_mps']:.2f}*"
    return f"{r.release_mps:.2f}"


def format_table(rows: Sequence[GuardRow]) -> str:
    """The rows as a text table ("-": not measured, or no such stack part; a release
    marked * is the stack's default)."""
    head = (f"{'scenario':<28} {'stack':<16} {'release':>7} {'guarded':>7} {'engaged':>7} "
            f"{'slow':>5} {'slow on':>7} {'dT rms':>6} {'dF plan':>7} {'at bound':>8} "
            f"{'up/lo':>9} {'rms m':>6} {'max m':>6} {'final m':>7} shares")
    lines = [head]
    for r in rows:
        g, m, low = r.guard or {}, r.metrics, r.low_speed
        lines.append(
            f"{r.scenario:<28} {r.stack:<16} {_release_text(r):>7} "
            f"{_fmt(g.get('guarded_periods'), 'd'):>7} {_fmt(g.get('engagements'), 'd'):>7} "
            f"{low['low_speed_periods']:>5d} {low['low_speed_switches']:>7d} "
            f"{m['torque_change_rms_Nm']:>6.2f} "
            f"{_fmt(g.get('plan_F_X_change_rms_N'), '.1f'):>7} "
            f"{_fmt(g.get('near_bound_share'), '.3f'):>8} "
            f"{_fmt(g.get('delivered_share_at_upper'), '.2f'):>4}/"
            f"{_fmt(g.get('delivered_share_at_lower'), '.2f'):<4} "
            f"{m['rms_cross_track_m']:>6.3f} {m['max_cross_track_m']:>6.3f} "
            f"{m['final_position_error_m']:>7.2f} "
            + ", ".join(f"{x:.2f}" for x in r.worst_shares))
    return "\n".join(lines)


def _release(text: str) -> float | None:
    return None if text.strip().lower() in ("none", "default") else float(text)


def cli(argv: list[str] | None = None) -> int:
    """The study's command line (``--scenario``, ``--stack``, ``--release``, ``--spread``,
    ``--set``, ``--out``)."""
    ap = case_parser(__doc__, DEFAULT_SCENARIOS, DEFAULT_STACKS, "results/stall-guard",
                     stack_kind="a stack (a predictive one: its guard too, per release)")
    ap.add_argument("--release", action="append", type=_release,
                    help="a stall_guard_release [m/s], or 'none' for the stack's default "
                         "(repeatable; default: 0.4, none, 0.6)")
    ap.add_argument("--spread", action="store_true",
                    help="also run nudged starts (1e-12, 1e-9 m) and give the worst shares")
    args = ap.parse_args(argv)
    return run_grid(lambda sc, st, rel: guard_row(sc, st, rel, args.overrides, args.spread),
                    args, DEFAULT_SCENARIOS, DEFAULT_STACKS,
                    lambda st: ((args.release or DEFAULT_RELEASES)
                                if st.startswith("predictive/") else (None,)),
                    format_table, args.out / "guard.json", {"near_bound": NEAR_BOUND})

if __name__ == "__main__":
    raise SystemExit(cli())
