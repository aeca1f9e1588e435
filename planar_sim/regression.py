"""CI regression on tracking error: golden metrics per (scenario, stack).

The golden file ships with the package (``planar_sim/regression_golden.json``,
:data:`DEFAULT_GOLDEN`, found whatever the working directory) and maps
``scenario -> stack -> metrics``. :func:`check` re-runs every case and reports a
:class:`Finding` for each tracking metric that got worse beyond its tolerance and for
each flip of ``stable``. ``qprover regress`` prints them; ``--update`` rewrites the file
after an intended change, so that ``git diff`` shows what moved.

Tolerances (a metric may worsen by at most ``abs + rel * golden``; improvements pass):

============================  ========  =====
metric                        abs       rel
============================  ========  =====
``rms_cross_track_m``         0.005 m   5 %
``max_cross_track_m``         0.01 m    5 %
``rms_heading_error_rad``     0.005     5 %
``max_heading_error_rad``     0.01      5 %
``final_position_error_m``    0.02 m    5 %
============================  ========  =====

They absorb floating-point differences between machines and library versions (the
plant is deterministic on one machine, bit for bit) but not a real loss of tracking.

A case whose golden run is unstable is judged on its verdict and on when it fails: it
must still fail, and not more than :data:`DIVERGENCE_SLACK_S` earlier. Its tracking
metrics after the divergence describe a chaotic path and are not compared.

``qprover regress`` also lists every stored number that moved by more than
:data:`MOVED_RTOL` relative without regressing (:func:`moved`: an improvement, a change
inside the tolerance, a context metric such as ``energy_J``). These lines do not change
the exit code; they say the golden file has gone stale, which a check on worsening
alone cannot see.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .runner import run_scenario, write_text_atomic
from .scenario import ScenarioError, builtin_names, load_scenario

__all__ = [
    "CASES",
    "DEFAULT_GOLDEN",
    "MOVED_RTOL",
    "TOLERANCES",
    "Finding",
    "GoldenError",
    "check",
    "check_and_moved",
    "compute",
    "load_golden",
    "missing_cases",
    "moved",
    "regress_job",
    "stored_metrics",
    "tolerance",
    "update",
]

#: (scenario, stacks) re-run by the regression. The paper's scenario with every stack;
#: each built-in with the baseline and the two QP stacks.
CASES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("paper-right-bend", ("baseline", "model-based/pinv", "model-based/closed-form",
                          "model-based/qp", "model-based/qp-exact", "predictive/qp")),
    ("paper-right-bend-lete-sand", ("baseline", "model-based/qp")),
    ("straight", ("baseline", "model-based/qp")),
    ("circle", ("baseline", "model-based/qp")),
    ("lane-change", ("baseline", "model-based/qp", "predictive/qp")),
    ("s-curve", ("baseline", "model-based/qp")),
    ("figure-eight", ("baseline", "model-based/qp-exact")),
    ("straight-soil-mismatch", ("model-based/qp", "adaptive/qp")),
    ("paper-right-bend-stiff-heading", ("model-based/qp-exact",)),
    ("paper-right-bend-stall-recovery", ("model-based/qp", "model-based/qp-exact")),
    ("paper-right-bend-stall-recovery-blend", ("model-based/qp", "model-based/qp-exact")),
    ("paper-right-bend-wong-reece", ("baseline", "model-based/qp")),
    ("lane-change-wong-reece", ("baseline", "model-based/qp")),
)

#: metric -> (absolute, relative) tolerance on a worsening.
TOLERANCES: dict[str, tuple[float, float]] = {
    "rms_cross_track_m": (0.005, 0.05),
    "max_cross_track_m": (0.01, 0.05),
    "rms_heading_error_rad": (0.005, 0.05),
    "max_heading_error_rad": (0.01, 0.05),
    "final_position_error_m": (0.02, 0.05),
}

#: How much earlier [s] an unstable case may fail than its golden run.
DIVERGENCE_SLACK_S = 0.25

#: Metrics stored in the golden file (the tracking ones, the verdict, and context).
STORED = (*TOLERANCES, "stable", "diverged_at_s", "recovered", "slip_saturated_fraction",
          "energy_J")

def tolerance(metric: str, golden: float) -> float:
    """How far ``metric`` may worsen from its golden value before it is a finding:
    ``abs + rel |golden|`` with the metric's row of :data:`TOLERANCES`."""
    a, r = TOLERANCES[metric]
    return a + r * abs(golden)


def stored_metrics(run: Any) -> dict[str, Any]:
    """The metrics of a run (a ``RunResult``) that the golden file keeps (:data:`STORED`)."""
    m = run.metrics.to_dict()
    return {k: m[k] for k in STORED}


#: The golden file shipped with the package (the tests use the same file).
DEFAULT_GOLDEN = Path(__file__).with_name("regression_golden.json")


class GoldenError(ScenarioError):
    """The golden file is missing, not JSON, or names an unknown case or lacks a metric."""


@dataclass(frozen=True)
class Finding:
    """One regression: a metric that worsened beyond tolerance, or a flipped verdict."""

    scenario: str
    stack: str
    metric: str
    golden: Any
    now: Any
    allowed: float | None

    def __str__(self) -> str:
        if self.allowed is None:
            head = f"{self.scenario} / {self.stack}: {self.metric}"
            return f"{head} was {self.golden}, now {self.now}"
        return (f"{self.scenario} / {self.stack}: {self.metric} worsened from {self.golden:.5g} "
                f"to {self.now:.5g} (allowed up to {self.allowed:.5g})")


def compute(
    cases: Sequence[tuple[str, Sequence[str]]] = CASES,
    progress: Callable[[str, str], None] | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Run every case; return ``scenario -> stack -> stored metrics``."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name, stacks in cases:
        sc = load_scenario(name)
        for stack in stacks:
            if progress is not None:
                progress(name, stack)
            out.setdefault(name, {})[stack] = stored_metrics(run_scenario(sc, stack))
    return out


def compare(
    golden: dict[str, dict[str, dict[str, Any]]],
    now: dict[str, dict[str, dict[str, Any]]],
) -> list[Finding]:
    """The findings of ``now`` against ``golden`` (missing cases are findings too)."""
    findings: list[Finding] = []
    for name, stacks in golden.items():
        for stack, g in stacks.items():
            n = now.get(name, {}).get(stack)
            if n is None:
                findings.append(Finding(name, stack, "(case)", "present", "missing", None))
                continue
            if bool(g["stable"]) != bool(n["stable"]):
                findings.append(Finding(name, stack, "stable", g["stable"], n["stable"], None))
                continue
            if not g["stable"]:
                t_g, t_n = g["diverged_at_s"], n["diverged_at_s"]
                if t_g is not None and t_n is not None and t_n < t_g - DIVERGENCE_SLACK_S:
                    findings.append(Finding(name, stack, "diverged_at_s", t_g, t_n, None))
                continue
            for metric in TOLERANCES:
                allowed = g[metric] + tolerance(metric, g[metric])
                if n[metric] > allowed:
                    findings.append(Finding(name, stack, metric, g[metric], n[metric], allowed))
    return findings


#: Relative change [-] above which a stored number counts as moved (see :func:`moved`).
MOVED_RTOL = 1e-6


def moved(
    golden: dict[str, dict[str, dict[str, Any]]],
    now: dict[str, dict[str, dict[str, Any]]],
    rtol: float = MOVED_RTOL,
) -> list[Finding]:
    """The stored numbers of ``now`` that differ from ``golden`` by more than ``rtol``
    relative, in either direction, tolerated or not (``allowed`` is None).

    Not regressions: they say the golden file no longer records what the code computes
    (an improvement, a context metric such as ``energy_J`` that has no tolerance, or a
    change inside the tolerance), so ``--update`` is due once the change is understood.
    Cases missing on either side are left to :func:`compare` and :func:`missing_cases`.
    """
    out: list[Finding] = []
    for name, stacks in golden.items():
        for stack, g in stacks.items():
            n = now.get(name, {}).get(stack)
            if n is None:
                continue
            for metric in STORED:
                a, b = g[metric], n[metric]
                if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
                    continue
                if abs(b - a) > rtol * max(abs(a), abs(b)) and abs(b - a) > 1e-12:
                    out.append(Finding(name, stack, metric, a, b, None))
    return out


def load_golden(golden_path: Path = DEFAULT_GOLDEN) -> dict[str, dict[str, dict[str, Any]]]:
    """Read and check a golden file: every case a built-in scenario and a stack, with
    every stored metric. Raises :class:`GoldenError` naming the file and the problem."""
    from qprover import control

    path = Path(golden_path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise GoldenError(f"{path}: no such golden file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GoldenError(f"{path}: cannot read the golden file: {exc}") from None
    except json.JSONDecodeError as exc:
        raise GoldenError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise GoldenError(f"{path}: expected an object scenario -> stack -> metrics")
    for name, stacks in data.items():
        if name not in builtin_names():
            raise GoldenError(f"{path}: {name!r} is not a built-in scenario: expected one of "
                              f"{builtin_names()}")
        if not isinstance(stacks, dict):
            raise GoldenError(f"{path}: {name}: expected an object stack -> metrics")
        for stack, m in stacks.items():
            if stack not in control.available():
                raise GoldenError(f"{path}: {name} / {stack!r} is not a stack: expected one of "
                                  f"{control.available()}")
            missing = [k for k in STORED if not isinstance(m, dict) or k not in m]
            if missing:
                raise GoldenError(f"{path}: {name} / {stack} lacks the metric(s) {missing}")
            bad = [k for k in TOLERANCES if not isinstance(m[k], int | float)
                   or isinstance(m[k], bool) or not math.isfinite(m[k])]
            if bad:
                raise GoldenError(f"{path}: {name} / {stack}: {bad} must be finite numbers")
    return data


def missing_cases(
    golden: dict[str, dict[str, dict[str, Any]]],
    cases: Sequence[tuple[str, Sequence[str]]] = CASES,
) -> list[tuple[str, str]]:
    """The (scenario, stack) of :data:`CASES` that the golden file lacks."""
    return [(name, stack) for name, stacks in cases for stack in stacks
            if stack not in golden.get(name, {})]


def check(
    golden_path: Path = DEFAULT_GOLDEN,
    progress: Callable[[str, str], None] | None = None,
) -> list[Finding]:
    """Re-run the golden file's cases and return the regressions (empty: all pass).

    A case of :data:`CASES` missing from the golden file is a finding (``(case)``,
    ``missing``). Raises :class:`GoldenError` for a bad golden file.
    """
    return check_and_moved(golden_path, progress)[0]


def check_and_moved(
    golden_path: Path = DEFAULT_GOLDEN,
    progress: Callable[[str, str], None] | None = None,
) -> tuple[list[Finding], list[Finding]]:
    """:func:`check`, and the numbers that moved without regressing (:func:`moved`),
    from one run of the cases."""
    golden = load_golden(golden_path)
    findings = [Finding(name, stack, "(case)", "missing from the golden file", "not checked",
                        None) for name, stack in missing_cases(golden)]
    cases = [(name, tuple(stacks)) for name, stacks in golden.items()]
    now = compute(cases, progress)
    return findings + compare(golden, now), moved(golden, now)


def update(
    golden_path: Path = DEFAULT_GOLDEN,
    progress: Callable[[str, str], None] | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Recompute every case of :data:`CASES` and rewrite the golden file atomically."""
    data = compute(CASES, progress)
    text = json.dumps(data, indent=2, sort_keys=True) + "\n"
    write_text_atomic(Path(golden_path), text)
    return data



def regress_job(update_golden: bool = False, golden_path: Path | None = None) -> int:
    """``qprover regress``: 0 no regression, 1 a regression, 2 a bad or missing golden file.

    The golden file defaults to the one shipped with the package, whatever the working
    directory. ``--update`` rewrites it after an intended change; it is never the fix
    for a missing file (that would compare the code with itself).
    """
    import sys

    path = DEFAULT_GOLDEN if golden_path is None else Path(golden_path)

    def progress(name: str, stack: str) -> None:
        print(f"  running {name} / {stack}", file=sys.stderr)

    if update_golden:
        data = update(path, progress)
        n = sum(len(v) for v in data.values())
        print(f"wrote {n} golden cases to {path} (git diff shows what moved)")
        return 0
    try:
        findings, drift = check_and_moved(path, progress)
    except GoldenError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    regressed = {(f.scenario, f.stack, f.metric) for f in findings}
    drift = [f for f in drift if (f.scenario, f.stack, f.metric) not in regressed]
    for f in drift:
        print(f"moved (not a regression) {f}")
    if drift:
        print(f"{len(drift)} stored number(s) moved by more than {MOVED_RTOL:g} relative: "
              "the golden file no longer records what the code computes; once the change "
              "is understood, record it with --update")
    for f in findings:
        print(f"REGRESSION {f}")
    if findings:
        return 1
    print("no regression: every tracking metric within tolerance, no verdict flipped")
    return 0
