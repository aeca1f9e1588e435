"""Robustness to soil (and vehicle) uncertainty: a Monte Carlo study of the closed loop.

A SPEC (TOML; ``analysis/specs/robustness-*.toml``, ``docs/robustness.md``) names a base
scenario and its overrides, the stacks, the number of samples, a seed, a sampler
(``random``, ``sobol`` or ``lhs``) and a distribution per scenario key path
(:mod:`analysis.sweep.samplers`). Sample ``i`` has the same parameters for every stack
(a paired design). Every sample is drawn and validated before any run (an invalid one is
refused naming its key and its index); then the sweep engine (:mod:`analysis.sweep`)
runs every (sample, stack) closed loop on dask into ``OUT/runs.parquet``
(crash-consistent, resumable), and the study writes:

* ``summary.json``: per stack the runs, the stable runs, the pass rate with its Wilson
  95 % interval and the failures by mode; per pair of stacks the paired verdicts (both
  pass, only A, only B, neither) with McNemar's exact p-value (and the chi-squared one
  with continuity correction); ``complete``;
* ``sensitivity.json``: with ``sampler = "sobol"``, SALib's first-order and total Sobol'
  indices (with 95 % intervals) of the failure indicator and of ``rms_cross_track_m``,
  on the Saltelli design the study draws itself (``samples`` is its base size ``N``:
  ``N (D + 2)`` samples per stack); otherwise Spearman rank correlations and a one-line
  ranking. A stack with fewer than :data:`MIN_VERDICTS` runs of one verdict (passed or
  failed) gets a note in place of its failure indices: a handful of events gives Sobol'
  indices whose intervals span the whole range;
* figures: ``pass_rate.png``, ``cdf_rms_cross_track.png``, ``verdict_scatter.png``
  (the verdict over the two most influential parameters), ``sensitivity.png``.

With the Saltelli design the pass rates and the paired comparison use its A and B
blocks (``2 N`` points of one scrambled Sobol' sequence), whose rows are not built from
each other; the AB blocks serve the indices.

A failure is a run that is not ``stable`` (:class:`qprover.metrics.StabilityCriterion`)
or that could not run (``status = "error"``, counted under ``error: <type>``).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial
from itertools import combinations
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from planar_sim.runner import write_text_atomic
from planar_sim.scenario import ScenarioError, Whole, apply_overrides, parse_scenario
from qprover import control

from .sweep import (
    METRIC_DTYPES,
    PLAN_DRIVEN,
    Interrupt,
    Parameter,
    ParquetStore,
    SamplerError,
    SweepRun,
    SweepRunOptions,
    Task,
    check_names,
    load_base,
    located,
    parse_parameter,
    plan_driven,
    read_spec,
    run_key,
    run_sweep,
    saltelli_blocks,
    saltelli_unit,
    to_override,
    unit_design,
    warm_closed_loops,
)
from .sweep.command import StudyCommand

__all__ = [
    "ROW_VERSION",
    "Design",
    "RobustnessRun",
    "RobustnessSpec",
    "SweepRunOptions",
    "bootstrap_seed",
    "build_tasks",
    "cli_main",
    "draw_design",
    "load_spec",
    "main",
    "mcnemar",
    "paired",
    "run_robustness",
    "sensitivity",
    "summarize",
    "validate_tasks",
    "wilson",
]

#: Version of the row format; part of every key (a new format re-runs the study).
ROW_VERSION = 1

#: z of a two-sided 95 % interval.
Z95 = 1.959963984540054


# ---------------------------------------------------------------------------------------
# The SPEC
# ---------------------------------------------------------------------------------------


class RobustnessSpec(BaseModel):
    """A robustness SPEC (see the module docstring and ``docs/robustness.md``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    description: str = ""
    base: str = Field("paper-right-bend", description="built-in scenario or TOML path")
    overrides: list[str] = Field(default_factory=list, description="key.path=value")
    stacks: list[str] = Field(min_length=1)
    samples: Whole = Field(ge=2, le=1_000_000)
    seed: Whole = Field(0, ge=0)
    sampler: Literal["random", "sobol", "lhs"] = "random"
    parameters: dict[str, Any] = Field(min_length=1)

    @field_validator("stacks")
    @classmethod
    def _stacks(cls, v: list[str]) -> list[str]:
        return check_names(v, control.available(), "stack", "stacks")


def _base_value(sc: Any, path: str) -> Any:
    """The base scenario's value at ``path`` (a preset's field when not set)."""
    from planar_sim.runner import build_soil, build_vehicle

    node: Any = sc.model_dump(mode="python")
    for part in path.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            node = None
            break
    if node is not None:
        return node
    head, _, leaf = path.rpartition(".")
    try:
        if head == "vehicle":
            return getattr(build_vehicle(sc), leaf, None)
        if head in ("terrain.soil", "estimate"):
            spec = sc.terrain.soil if head == "terrain.soil" or sc.estimate is None \
                else sc.estimate
            return getattr(build_soil(spec, head), leaf, None)
    except ScenarioError:
        return None
    return None


def load_spec(path: str | Path) -> tuple[RobustnessSpec, dict[str, Any], str,
                                         list[Parameter]]:
    """Read and validate a SPEC; return it, its base mapping, its source, its parameters.

    Raises
    ------
    ScenarioError
        Naming the file and the key (``parameters."terrain.soil.c".uniform``, ...).
    """
    p = Path(path)
    spec = read_spec(p, RobustnessSpec, "robustness")
    base, source, sc = load_base(spec.base, p, spec.overrides)
    params = []
    for key, dist in spec.parameters.items():
        try:
            params.append(parse_parameter(key, dist, _base_value(sc, key)))
        except SamplerError as exc:
            raise ScenarioError(f"{p}: {exc}") from None
    if spec.sampler == "sobol" and spec.samples & (spec.samples - 1):
        raise ScenarioError(f"{p}: samples = {spec.samples}: the Saltelli design of "
                            "sampler = 'sobol' needs a power of two")
    return spec, base, source, params


# ---------------------------------------------------------------------------------------
# The design and the tasks
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Design:
    """The samples of a study.

    Attributes
    ----------
    unit : ndarray (n, d)
        The points on the unit cube.
    values : list of dict
        Per sample, key path -> value drawn.
    blocks : list of str or None
        Per sample, the Saltelli block (``"A"``, ``"AB1"``, ..., ``"B"``), or None.
    """

    unit: Any
    values: list[dict[str, Any]]
    blocks: list[str] | None = None

    def __len__(self) -> int:
        return len(self.values)


def draw_design(spec: RobustnessSpec, params: Sequence[Parameter]) -> Design:
    """Draw the samples of ``spec`` (a function of the SPEC alone: same seed, same points).

    With ``sampler = "sobol"`` the Saltelli design of ``spec.samples`` base points
    (``samples (D + 2)`` rows); otherwise ``spec.samples`` points of the sampler.
    """
    d = len(params)
    if spec.sampler == "sobol":
        unit = saltelli_unit(spec.samples, d, spec.seed)
        blocks: list[str] | None = saltelli_blocks(spec.samples, d)
    else:
        unit = unit_design(spec.sampler, spec.samples, d, spec.seed)
        blocks = None
    cols = [p.from_unit(unit[:, j]) for j, p in enumerate(params)]
    values = [{p.path: cols[j][i] for j, p in enumerate(params)} for i in range(len(unit))]
    return Design(unit=unit, values=values, blocks=blocks)


def sample_overrides(spec: RobustnessSpec, values: dict[str, Any]) -> list[str]:
    """The ``--set`` overrides that give sample ``values`` from the base (SPEC's first)."""
    return [*spec.overrides, *(to_override(k, v) for k, v in values.items())]


def build_tasks(spec: RobustnessSpec, base: dict[str, Any], params: Sequence[Parameter],
                design: Design, source: str = "<spec>") -> list[Task]:
    """One task per (sample, stack), sample-major (the stacks of a sample together).

    A task's key is :func:`~analysis.sweep.tasks.run_key` of its scenario and stack, so
    that a resumed study keeps the rows it has. A sample whose values repeat an earlier
    one's (a Saltelli design's two matrices can draw the same row when a parameter is a
    ``choice``, and so can any sampler over choices alone) gets that key with ``~i``
    appended: every sample keeps a row of its own, as the estimators need.

    Raises
    ------
    ScenarioError
        When a sample makes an invalid scenario: the message names the sample, its
        values and the key.
    """
    tasks: list[Task] = []
    seen: set[str] = set()
    for i, vals in enumerate(design.values):
        sets = [to_override(k, v) for k, v in vals.items()]
        where = f"{source}: sample {i} ({', '.join(sets)})"
        data = apply_overrides(base, sets, where)
        sc = parse_scenario(data, where)
        meta: dict[str, Any] = {"sample": i}
        if design.blocks is not None:
            meta["block"] = design.blocks[i]
        meta.update(vals)
        for stack in spec.stacks:
            key = run_key(sc, stack, ROW_VERSION)
            if key in seen:  # a sample that repeats another: its own row all the same
                key = f"{key}~{i}"
            seen.add(key)
            tasks.append(Task(key=key, stack=stack, scenario=data, meta=meta))
    return tasks


def validate_tasks(tasks: Sequence[Task]) -> None:
    """Build (not run) every sample's closed loop with its first stack, and the first
    sample's with every stack, so that a bad sample fails before any run.

    Raises
    ------
    ScenarioError
        Naming the sample, its values and the key.
    """
    from planar_sim.runner import build_closed_loop

    seen_samples: set[int] = set()
    seen_stacks: set[str] = set()
    for t in tasks:
        i = int(t.meta["sample"])
        if i in seen_samples and t.stack in seen_stacks:
            continue
        seen_samples.add(i)
        seen_stacks.add(t.stack)
        vals = {k: v for k, v in t.meta.items() if k not in ("sample", "block")}
        where = (f"sample {i} ({', '.join(to_override(k, v) for k, v in vals.items())}), "
                 f"stack {t.stack}")
        try:
            build_closed_loop(parse_scenario(t.scenario, where), t.stack)
        except ScenarioError as exc:
            raise located(where, exc) from None


def columns(spec: RobustnessSpec, params: Sequence[Parameter]) -> dict[str, str]:
    """The columns of ``runs.parquet`` and their pandas dtypes, in order."""
    cols: dict[str, str] = {"key": "string", "sample": "Int64"}
    if spec.sampler == "sobol":
        cols["block"] = "string"
    cols.update({p.path: p.dtype for p in params})
    cols.update({"stack": "string", "status": "string", "error": "string",
                 **METRIC_DTYPES, "task_wall_s": "float64"})
    return cols


# ---------------------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------------------


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``k / n`` (95 % by default).

    ``(p + z^2 / 2n +- z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n)``;
    ``(0, 1)`` for ``n = 0``.
    """
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    z2 = z * z
    den = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / den
    lo = 0.0 if k <= 0 else max(0.0, centre - half)
    hi = 1.0 if k >= n else min(1.0, centre + half)  # exact ends: no 1 - 1e-16
    return (lo, hi)


def mcnemar(only_a: int, only_b: int) -> dict[str, float]:
    """McNemar's test of paired verdicts from the discordant counts.

    Returns
    -------
    dict
        ``p_exact``: the exact two-sided test, ``min(1, 2 P[X <= min(b, c)])`` for
        ``X ~ Binomial(b + c, 1/2)`` (what ``scipy.stats.binomtest(min, b + c).pvalue``
        gives); ``chi2_cc`` and ``p_chi2_cc``: ``(|b - c| - 1)^2 / (b + c)`` and its
        chi-squared (1 dof) tail. Both p-values are 1 without discordant pairs.
    """
    b, c = int(only_a), int(only_b)
    n = b + c
    if n == 0:
        return {"p_exact": 1.0, "chi2_cc": 0.0, "p_chi2_cc": 1.0}
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    chi2 = (abs(b - c) - 1.0) ** 2 / n if abs(b - c) > 0 else 0.0
    p_chi2 = math.erfc(math.sqrt(chi2 / 2.0))  # chi2(1) survival: P[|N(0,1)| > sqrt(x)]
    return {"p_exact": min(1.0, 2.0 * tail), "chi2_cc": chi2, "p_chi2_cc": p_chi2}


def _failure_mode(status: Any, failure: Any, error: Any) -> str:
    if status != "ok":
        return "error: " + (str(error).split(":", 1)[0] if error else "unknown")
    return str(failure).split(" (", 1)[0]


def _verdicts(df: Any) -> Any:
    """Per row: passed (stable and ran)."""
    return (df["status"] == "ok") & df["stable"].fillna(False).astype(bool)


def _rate_rows(df: Any) -> Any:
    """The rows the pass rates use (the A and B blocks of a Saltelli design)."""
    if "block" in df.columns:
        return df[df["block"].isin(["A", "B"])]
    return df


def paired(df: Any, a: str, b: str) -> dict[str, Any]:
    """The paired verdicts of stacks ``a`` and ``b`` over the samples both ran."""
    va = df[df["stack"] == a].set_index("sample")
    vb = df[df["stack"] == b].set_index("sample")
    common = va.index.intersection(vb.index)
    pa, pb = _verdicts(va.loc[common]), _verdicts(vb.loc[common])
    both, only_a = int((pa & pb).sum()), int((pa & ~pb).sum())
    only_b, neither = int((~pa & pb).sum()), int((~pa & ~pb).sum())
    test = mcnemar(only_a, only_b)
    return {"a": a, "b": b, "samples": len(common), "both_pass": both, "only_a": only_a,
            "only_b": only_b, "neither": neither, "mcnemar_p": test["p_exact"],
            "mcnemar_test": "exact (binomial, two-sided)",
            "mcnemar_chi2_cc": test["chi2_cc"], "mcnemar_p_chi2_cc": test["p_chi2_cc"]}


def summarize(df: Any, spec: RobustnessSpec, n_tasks: int) -> dict[str, Any]:
    """The ``summary.json`` mapping of a table of rows (see the module docstring)."""
    import pandas as pd

    rates = _rate_rows(df)
    stacks: dict[str, Any] = {}
    for s in spec.stacks:
        sel = rates[rates["stack"] == s]
        n = len(sel)
        k = int(_verdicts(sel).sum()) if n else 0
        lo, hi = wilson(k, n)
        modes: dict[str, int] = {}
        for st, fl, er in zip(sel["status"], sel["failure"], sel["error"], strict=True):
            if st == "ok" and (fl is None or pd.isna(fl)):
                continue  # stable
            m = _failure_mode(st, fl, er)
            modes[m] = modes.get(m, 0) + 1
        rms = sel["rms_cross_track_m"].dropna()
        stacks[s] = {
            "runs": n, "stable": k,
            "stable_plan_driven": plan_driven(sel, _verdicts(sel)),
            "pass_rate": (k / n) if n else None,
            "ci95": [lo, hi], "failures": dict(sorted(modes.items(), key=lambda x: -x[1])),
            "errors": int((sel["status"] != "ok").sum()),
            "rms_cross_track_m": {"median": _num(rms.median()),
                                  "p90": _num(rms.quantile(0.9)) if len(rms) else None},
        }
    pairs = [paired(rates, a, b) for a, b in combinations(spec.stacks, 2)]
    return {"name": spec.name, "base": spec.base, "overrides": list(spec.overrides),
            "sampler": spec.sampler, "samples": spec.samples, "seed": spec.seed,
            "design": ("saltelli (A and B blocks for the rates)" if spec.sampler == "sobol"
                       else spec.sampler),
            "parameters": dict(spec.parameters), "stacks": stacks, "paired": pairs,
            "tasks": n_tasks, "rows": len(df), "complete": len(df) == n_tasks}


def _num(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _outputs(df: Any, stack: str) -> dict[str, Any]:
    import numpy as np

    sel = df[df["stack"] == stack].sort_values("sample")
    fail = (~_verdicts(sel)).to_numpy(dtype=float)
    rms = sel["rms_cross_track_m"].to_numpy(dtype=float, na_value=np.nan)
    return {"failure": fail, "rms_cross_track_m": rms}


def _codes(df: Any, p: Parameter) -> Any:
    import numpy as np

    col = df[p.path]
    if p.kind == "choice" and not p.numeric:
        order = {v: i for i, v in enumerate(p.args)}
        return col.map(order).to_numpy(dtype=float)
    return col.to_numpy(dtype=float, na_value=np.nan)


#: Fewest runs of each verdict (passed, failed) for the Sobol' indices of failure.
MIN_VERDICTS = 10


def bootstrap_seed(seed: int) -> int:
    """The seed of the Sobol indices' bootstrap intervals for the spec's ``seed``:
    ``seed + 1``, since SALib's ``sobol.analyze`` takes a seed of 0 as "no seed" (its
    intervals would then change from one run to the next)."""
    return seed + 1


def sensitivity(df: Any, spec: RobustnessSpec, params: Sequence[Parameter]) -> dict[str, Any]:
    """The ``sensitivity.json`` mapping (see the module docstring)."""
    import numpy as np

    out: dict[str, Any] = {"sampler": spec.sampler, "parameters": [p.path for p in params],
                           "stacks": {}}
    if spec.sampler == "sobol":
        from SALib.analyze import sobol as salib_sobol

        out["method"] = ("Sobol' indices (SALib.analyze.sobol, Saltelli design, "
                         f"N = {spec.samples}, 95 % bootstrap intervals)")
        problem = {"num_vars": len(params), "names": [p.path for p in params],
                   "bounds": [[0.0, 1.0]] * len(params)}
        for s in spec.stacks:
            res: dict[str, Any] = {}
            outs = _outputs(df, s)
            for name, y in outs.items():
                if len(y) != spec.samples * (len(params) + 2):
                    res[name] = {"note": "the study is incomplete: no indices"}
                    continue
                if not np.all(np.isfinite(y)):
                    res[name] = {"note": f"{int((~np.isfinite(y)).sum())} runs without a "
                                         "value: no indices"}
                    continue
                if np.var(y) == 0.0:
                    res[name] = {"note": f"constant ({y[0]:g}) over every sample: "
                                         "no variance to apportion"}
                    continue
                n_fail = int(y.sum())
                if name == "failure" and min(n_fail, len(y) - n_fail) < MIN_VERDICTS:
                    res[name] = {"note": f"{n_fail} failures in {len(y)} runs: fewer than "
                                         f"{MIN_VERDICTS} of one verdict, too few to "
                                         "apportion (no indices)", "failures": n_fail}
                    continue
                si = salib_sobol.analyze(problem, y, calc_second_order=False,
                                         conf_level=0.95, num_resamples=1000,
                                         seed=bootstrap_seed(spec.seed),
                                         print_to_console=False)
                res[name] = {p.path: {"S1": _num(si["S1"][j]), "S1_ci95": _num(si["S1_conf"][j]),
                                      "ST": _num(si["ST"][j]), "ST_ci95": _num(si["ST_conf"][j])}
                             for j, p in enumerate(params)}
                rank = sorted(params, key=lambda p: -(res[name][p.path]["ST"] or 0.0))
                res[name + "_ranking"] = " > ".join(
                    f"{p.path} (ST {res[name][p.path]['ST']:.2f})" for p in rank)
            out["stacks"][s] = res
        return out
    from scipy.stats import spearmanr

    out["method"] = "Spearman rank correlation (scipy.stats.spearmanr), two-sided p"
    for s in spec.stacks:
        sel = df[df["stack"] == s].sort_values("sample")
        outs = _outputs(df, s)
        res = {}
        for name, y in outs.items():
            table: dict[str, Any] = {}
            for p in params:
                x = _codes(sel, p)
                ok = np.isfinite(x) & np.isfinite(y)
                if ok.sum() < 3 or np.var(y[ok]) == 0.0 or np.var(x[ok]) == 0.0:
                    table[p.path] = {"rho": None, "p": None}
                    continue
                r = spearmanr(x[ok], y[ok])
                table[p.path] = {"rho": _num(r.statistic), "p": _num(r.pvalue)}
            res[name] = table
            rank = sorted(params, key=lambda p: -abs(table[p.path]["rho"] or 0.0))
            res[name + "_ranking"] = (" > ".join(
                f"{p.path} (rho {table[p.path]['rho']:+.2f})" for p in rank
                if table[p.path]["rho"] is not None) or "no variation")
        out["stacks"][s] = res
    return out


def _influence(sens: dict[str, Any], stack: str, params: Sequence[Parameter]) -> list[float]:
    res = sens["stacks"].get(stack, {}).get("failure", {})
    vals = []
    for p in params:
        e = res.get(p.path) if isinstance(res, dict) else None
        if not isinstance(e, dict):
            vals.append(0.0)
        elif "ST" in e:
            vals.append(abs(e["ST"] or 0.0))
        else:
            vals.append(abs(e.get("rho") or 0.0))
    return vals


# ---------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------


def figures(df: Any, spec: RobustnessSpec, params: Sequence[Parameter],
            summary: dict[str, Any], sens: dict[str, Any], out: Path) -> list[Path]:
    """The four figures of the module docstring, written atomically; their paths."""
    import numpy as np
    from matplotlib.figure import Figure

    files: list[Path] = []
    stacks = spec.stacks

    from planar_sim.plots import save_figure

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        files.append(save_figure(fig, out / name, dpi=110))

    # pass rate with its Wilson interval
    fig = Figure(figsize=(1.6 + 1.3 * len(stacks), 3.6))
    ax = fig.add_subplot()
    rates = [summary["stacks"][s]["pass_rate"] or 0.0 for s in stacks]
    lo = [max(0.0, r - summary["stacks"][s]["ci95"][0])
          for r, s in zip(rates, stacks, strict=True)]
    hi = [max(0.0, summary["stacks"][s]["ci95"][1] - r)
          for r, s in zip(rates, stacks, strict=True)]
    ax.bar(range(len(stacks)), rates, yerr=[lo, hi], capsize=5, color="tab:blue", alpha=0.8)
    for i, s in enumerate(stacks):
        st = summary["stacks"][s]
        ax.text(i, min(1.02, rates[i] + hi[i] + 0.02), f"{st['stable']}/{st['runs']}",
                ha="center", fontsize=8)
    ax.set_xticks(range(len(stacks)), stacks, rotation=15, fontsize=8)
    ax.set_ylim(0, 1.1)
    ax.set_ylabel("pass rate (Wilson 95 % CI)")
    ax.set_title(spec.name, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    save(fig, "pass_rate.png")

    # CDF of rms cross-track
    fig = Figure(figsize=(5.2, 3.6))
    ax = fig.add_subplot()
    rate_rows = _rate_rows(df)
    for s in stacks:
        y = np.sort(rate_rows[rate_rows["stack"] == s]["rms_cross_track_m"].dropna()
                    .to_numpy(dtype=float))
        if y.size:
            ax.step(y, np.arange(1, y.size + 1) / y.size, where="post", label=s)
    ax.axvline(1.0, color="grey", ls=":", lw=1)
    ax.set_xscale("log")
    ax.set_xlabel("rms cross-track error [m]")
    ax.set_ylabel("fraction of samples")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "cdf_rms_cross_track.png")

    # verdict over the two most influential parameters (for the first stack that fails)
    numeric = [p for p in params if p.numeric or p.kind == "choice"]
    if len(numeric) >= 2:
        fig = Figure(figsize=(3.4 * len(stacks), 3.4))
        for i, s in enumerate(stacks):
            ax = fig.add_subplot(1, len(stacks), i + 1)
            infl = _influence(sens, s, params)
            order = sorted(range(len(params)), key=lambda j: -infl[j])[:2]
            px, py = params[order[0]], params[order[1]]
            sel = rate_rows[rate_rows["stack"] == s]
            ok = _verdicts(sel).to_numpy()
            x, y = _codes(sel, px), _codes(sel, py)
            ax.scatter(x[ok], y[ok], s=9, c="tab:green", label="stable")
            ax.scatter(x[~ok], y[~ok], s=9, c="tab:red", marker="x", label="failed")
            ax.set_xlabel(px.path, fontsize=8)
            ax.set_ylabel(py.path, fontsize=8)
            if px.kind == "loguniform":
                ax.set_xscale("log")
            if py.kind == "loguniform":
                ax.set_yscale("log")
            ax.set_title(s, fontsize=9)
            ax.legend(fontsize=7)
        save(fig, "verdict_scatter.png")

    # sensitivity bars
    fig = Figure(figsize=(7.5, 1.2 + 0.45 * len(params) * len(stacks) / 2 + 1.5))
    for k, name in enumerate(("failure", "rms_cross_track_m")):
        ax = fig.add_subplot(1, 2, k + 1)
        h = 0.8 / len(stacks)
        for i, s in enumerate(stacks):
            res = sens["stacks"].get(s, {}).get(name, {})
            vals, errs = [], []
            for p in params:
                e = res.get(p.path) if isinstance(res, dict) else None
                if isinstance(e, dict) and "ST" in e:
                    vals.append(e["ST"] or 0.0)
                    errs.append(e["ST_ci95"] or 0.0)
                elif isinstance(e, dict):
                    vals.append(e.get("rho") or 0.0)
                    errs.append(0.0)
                else:
                    vals.append(0.0)
                    errs.append(0.0)
            ypos = np.arange(len(params)) + i * h
            ax.barh(ypos, vals, height=h, xerr=errs, capsize=2, label=s)
        ax.set_yticks(np.arange(len(params)) + 0.4 - h / 2, [p.path for p in params],
                      fontsize=7)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel(("total Sobol' index ST" if spec.sampler == "sobol"
                       else "Spearman rho") + f" of {name}", fontsize=8)
        ax.grid(axis="x", alpha=0.3)
        if k == 0:
            ax.legend(fontsize=7)
    save(fig, "sensitivity.png")
    return files


# ---------------------------------------------------------------------------------------
# Running the study
# ---------------------------------------------------------------------------------------


@dataclass
class RobustnessRun:
    """What :func:`run_robustness` did.

    Attributes
    ----------
    out : Path
        The output folder.
    sweep : SweepRun
        What the engine did (runs done, skipped, failed, timings).
    table : pandas.DataFrame
        ``runs.parquet``.
    summary : dict
        ``summary.json``.
    files : list of Path
        Files written at the end.
    elapsed_s : float
        Wall time of the call [s].
    """

    out: Path
    sweep: SweepRun
    table: Any
    summary: dict[str, Any]
    files: list[Path] = field(default_factory=list)
    elapsed_s: float = 0.0

    @property
    def complete(self) -> bool:
        """Every (sample, stack) has a row."""
        return bool(self.summary["complete"])

    @property
    def interrupted(self) -> bool:
        """A Ctrl-C stopped the study."""
        return self.sweep.interrupted


def _describe(row: dict[str, Any]) -> str:
    verdict = "error" if row.get("status") != "ok" else (
        "stable" if row.get("stable") else "failed")
    return f"sample {row.get('sample')} {row.get('stack')}: {verdict}"


def prepare_study(spec_path: str | Path) -> tuple[RobustnessSpec, list[Parameter],
                                                  Design, list[Task]]:
    """Load, draw and validate a study (no run); its SPEC, parameters, design, tasks.

    Raises
    ------
    ScenarioError
        For a bad SPEC or a sample that makes an invalid scenario (naming it).
    """
    spec, base, source, params = load_spec(spec_path)
    design = draw_design(spec, params)
    tasks = build_tasks(spec, base, params, design, source)
    validate_tasks(tasks)
    return spec, params, design, tasks


def run_robustness(
    spec_path: str | Path,
    out: str | Path,
    options: SweepRunOptions = SweepRunOptions(),
    *,
    batch_size: int | None = None,
) -> RobustnessRun:
    """Run (or complete) a robustness study; see the module docstring.

    A Ctrl-C stops the study between results; what finished is written
    (``summary.json`` with ``complete: false``) and a re-run completes it.

    Parameters
    ----------
    spec_path : path
        The SPEC TOML.
    out : path
        Output folder; rows already there for the same samples are kept and skipped.
    options : SweepRunOptions
        How the sweep runs (default ``SweepRunOptions()``).
    batch_size : int, optional
        Runs per dask task (default: the engine's choice).

    Raises
    ------
    ScenarioError
        For a bad SPEC or sample (nothing is run, nothing is written).
    ParameterError
        For invalid ``options.scheduler`` / ``options.workers``.
    ClusterConnectionError
        When ``options.scheduler`` does not answer (nothing is written).
    MissingExtraError
        Without dask and distributed (``qprover[sweep]``).
    """
    t0 = time.perf_counter()
    options.check("the robustness study")
    spec, params, _, tasks = prepare_study(spec_path)
    outp = Path(out)
    store = ParquetStore(outp / "runs.parquet", columns(spec, params))

    def prepare() -> None:
        write_text_atomic(outp / "robustness-spec.toml",
                          Path(spec_path).read_text(encoding="utf-8"))

    with Interrupt() as stop:  # a Ctrl-C while the outputs are written waits for them
        sweep = run_sweep(tasks, store, scheduler=options.scheduler, workers=options.workers,
                          connect_timeout=options.connect_timeout, progress=options.progress,
                          title=f"robustness {spec.name}", describe=_describe,
                          batch_size=batch_size, prepare=prepare, stop=stop,
                          warm=partial(warm_closed_loops, tasks[0].scenario, spec.stacks))
        df = store.consolidate([t.key for t in tasks])
        summary = summarize(df, spec, len(tasks))
        summary.update(interrupted=sweep.interrupted, workers=sweep.workers,
                       run_now=sweep.n_run, skipped=sweep.n_skipped,
                       failed_on_cluster=sweep.n_failed, batch_size=sweep.batch_size,
                       loop_s=round(sweep.loop_s, 3), run_s=round(sweep.run_s, 3),
                       overhead_fraction=round(sweep.overhead_fraction, 4))
        files = [store.path]
        sens = sensitivity(df, spec, params) if summary["complete"] else {
            "note": "the study is incomplete: rerun the same command to complete it"}
        summary["elapsed_s"] = round(time.perf_counter() - t0, 3)

        files.append(write_text_atomic(outp / "summary.json",
                                       json.dumps(summary, indent=2) + "\n"))
        files.append(write_text_atomic(outp / "sensitivity.json",
                                       json.dumps(sens, indent=2) + "\n"))
        if options.figures and summary["complete"] and not df.empty:
            files += figures(df, spec, params, summary, sens, outp)
        return RobustnessRun(out=outp, sweep=sweep, table=df, summary=summary, files=files,
                             elapsed_s=time.perf_counter() - t0)


def _report(run: RobustnessRun) -> None:
    """Print a finished study: rows, pass rates with their intervals, paired counts."""
    s = run.summary
    print(f"robustness {s['name']}: {s['rows']}/{s['tasks']} runs in "
          f"{run.out}/runs.parquet ({run.sweep.n_run} run now, {run.sweep.n_skipped} "
          f"already done, {run.sweep.n_failed} failed; {run.sweep.workers} workers; "
          f"{run.elapsed_s:.1f} s)")
    for name, st in s["stacks"].items():
        lo, hi = st["ci95"]
        rate = st["pass_rate"]
        driven = st.get("stable_plan_driven")
        print(f"  {name:26s} pass {st['stable']}/{st['runs']} = "
              f"{(rate or 0.0):.3f} [{lo:.3f}, {hi:.3f}]"
              + ("" if driven is None else
                 f" ({driven} of them driven by the plan for >= {PLAN_DRIVEN:.0%} of the run)"))
    for p in s["paired"]:
        print(f"  {p['a']} vs {p['b']}: both {p['both_pass']}, only {p['a']} "
              f"{p['only_a']}, only {p['b']} {p['only_b']}, neither {p['neither']}; "
              f"McNemar p = {p['mcnemar_p']:.3g}")


#: ``qprover analyze robustness SPEC.toml --out DIR``: :func:`run_robustness`, then
#: its outcome printed (``main``: the exit code; ``cli_main``: ``python -m``).
COMMAND: StudyCommand[RobustnessRun] = StudyCommand(
    "python -m analysis.robustness", "Monte Carlo robustness study on dask.", "no figures",
    run_robustness, lambda run: (run.summary["rows"], run.summary["tasks"]), _report)
main = COMMAND.main
cli_main = COMMAND.cli_main


if __name__ == "__main__":
    raise SystemExit(cli_main())
