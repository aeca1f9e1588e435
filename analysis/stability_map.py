"""Stability map of the closed loop: every stack on a bend, over cruise speed x radius x soil.

A SPEC (TOML, validated like a scenario; ``analysis/stability_map_small.toml``) names a
base scenario with a ``right-bend`` reference, the stacks, the soils and a grid of
cruise speed [m/s] and minimum radius [m]. Each (soil, stack, speed, radius) point is
one independent closed-loop run (:func:`planar_sim.runner.run_scenario`), classified by
the main job's criterion (:class:`qprover.metrics.StabilityCriterion`, ``stable``) with
its metrics.

The geometry of each point (the *duration rule*, ``[duration]``):

* ``lead_in = v^2 / (2 a) + v * cruise_before_bend_s``: the bend starts
  ``cruise_before_bend_s`` after the ramp to the cruise speed ends (0.33 s gives the
  paper's 2.0 m at 1.7 m/s and 1 m/s^2); omit it to keep the base's lead-in;
* ``run_out = v * after_bend_s + run_out_margin_m``; the run lasts until
  ``after_bend_s`` after the bend ends, so it stays inside the path
  (``duration < PathReference.duration``) and sees a divergence that appears late
  (``docs/theory.md``, *Known sensitivities of the closed loop*).

The map is the grid sampler of the sweep engine (:mod:`analysis.sweep`), which runs
the tasks on dask.distributed: by default a :class:`distributed.LocalCluster` on
localhost with one single-threaded worker process per core (no dashboard); with
``scheduler="tcp://HOST:PORT"`` an existing cluster, whose workers must be able to
import ``planar_sim``. The engine writes each result as it arrives, atomically, to
``OUT/runs/<key>.json`` (:class:`analysis.sweep.JsonRowStore`); the key hashes the
resolved scenario and the stack (:func:`analysis.sweep.run_key`). A re-run
with the same grid skips every key already there, so an interrupted map loses at most
the runs in flight, and ends with no missing and no duplicate rows. At the end the runs
of the grid are gathered into ``OUT/map.parquet`` (one row per run), with
``OUT/summary.json`` and one heat map per stack and soil
(``OUT/heatmap_<soil>__<stack>.png``).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from planar_sim.runner import write_atomic, write_text_atomic
from planar_sim.scenario import (
    Real,
    Scenario,
    ScenarioError,
    Whole,
    parse_scenario,
)
from qprover import control
from qprover.errors import ParameterError, QproverError
from qprover.metrics import RunMetrics
from qprover.trajectory import RightBend
from qprover.trajectory.right_bend import RightBendParams

from .sweep import (
    METRIC_DTYPES,
    METRIC_FIELDS,
    PLAN_DRIVEN,
    ClusterConnectionError,
    Interrupt,
    JsonRowStore,
    SweepRunOptions,
    check_cluster_options,
    check_names,
    closed_loop_row,
    grid_design,
    load_base,
    located,
    plan_driven,
    progress_bar,
    read_spec,
    run_key,
    run_sweep,
)
from .sweep.command import StudyCommand

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "PLAN_DRIVEN",
    "ROW_VERSION",
    "ClusterConnectionError",
    "DurationRule",
    "GridSpec",
    "LinspaceSpec",
    "MapRun",
    "MapSpec",
    "MapTask",
    "SweepRunOptions",
    "build_tasks",
    "cell_counts",
    "cli_main",
    "collect_rows",
    "load_spec",
    "main",
    "run_stability_map",
    "run_task",
    "stability_heatmap",
    "validate_tasks",
]

#: Version of the row format; part of every key (a new format re-runs the map).
ROW_VERSION = 1

_METRIC_FIELDS = METRIC_FIELDS
assert _METRIC_FIELDS == tuple(RunMetrics.__dataclass_fields__)

_DTYPES: dict[str, str] = {
    "key": "string", "soil": "string", "stack": "string", "cruise_speed_mps": "float64",
    "radius_m": "float64", "lateral_accel_mps2": "float64", "planned_duration_s": "float64",
    "lead_in_m": "float64", "run_out_m": "float64", "status": "string", "error": "string",
    **METRIC_DTYPES,
    "task_wall_s": "float64",
}

#: Columns of ``map.parquet``, in order.
COLUMNS: tuple[str, ...] = (
    "key", "soil", "stack", "cruise_speed_mps", "radius_m", "lateral_accel_mps2",
    "planned_duration_s", "lead_in_m", "run_out_m", "status", "error", *_METRIC_FIELDS,
    "task_wall_s",
)


# ---------------------------------------------------------------------------------------
# The SPEC
# ---------------------------------------------------------------------------------------


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LinspaceSpec(_Strict):
    """An axis of ``num`` evenly spaced values from ``start`` to ``stop`` (inclusive)."""

    start: Real
    stop: Real
    num: Whole = Field(ge=1, le=200)

    def values(self) -> list[float]:
        if self.num == 1:
            return [self.start]
        h = (self.stop - self.start) / (self.num - 1)
        return [round(self.start + i * h, 12) for i in range(self.num)]


class GridSpec(_Strict):
    """``[grid]``: the cruise speeds [m/s] and minimum radii [m] (lists or linspaces)."""

    cruise_speed: list[Real] | LinspaceSpec
    radius: list[Real] | LinspaceSpec

    def axis(self, name: str) -> list[float]:
        a = getattr(self, name)
        vals = a.values() if isinstance(a, LinspaceSpec) else [float(x) for x in a]
        return vals

    @model_validator(mode="after")
    def _check_axes(self) -> GridSpec:
        for name, lo in (("cruise_speed", 0.0), ("radius", 0.0)):
            vals = self.axis(name)
            if not vals:
                raise ValueError(f"grid.{name} is empty: expected at least one value")
            bad = [v for v in vals if not (math.isfinite(v) and v > lo)]
            if bad:
                raise ValueError(f"grid.{name} = {bad}: expected finite values > {lo:g}")
            if len(set(vals)) != len(vals):
                raise ValueError(f"grid.{name} = {vals}: values repeat")
        return self


class DurationRule(_Strict):
    """``[duration]``: lead-in, run-out and duration of each point (module docstring)."""

    after_bend_s: Real = Field(4.0, gt=0, le=300, description="simulated after the bend [s]")
    cruise_before_bend_s: Real | None = Field(
        0.33, ge=0, le=60, description="cruise before the bend [s]; None: the base's lead-in")
    run_out_margin_m: Real = Field(1.0, gt=0, le=100, description="path beyond the run [m]")


class MapSpec(_Strict):
    """A stability-map SPEC (see the module docstring and ``docs/stability.md``)."""

    name: str
    description: str = ""
    base: str = Field("paper-right-bend", description="built-in scenario or TOML path")
    overrides: list[str] = Field(default_factory=list, description="key.path=value overrides")
    stacks: list[str] = Field(min_length=1)
    soils: list[str] = Field(min_length=1)
    grid: GridSpec
    duration: DurationRule = DurationRule()

    @field_validator("stacks")
    @classmethod
    def _stacks(cls, v: list[str]) -> list[str]:
        return check_names(v, control.available(), "stack", "stacks")

    @field_validator("soils")
    @classmethod
    def _soils(cls, v: list[str]) -> list[str]:
        from qprover.terramechanics import preset_names

        return check_names(v, preset_names(), "soil preset", "soils")


def load_spec(path: str | Path) -> tuple[MapSpec, dict[str, Any], str]:
    """Read a SPEC file; return it with its base scenario's mapping and source.

    A relative ``base`` path is taken relative to the SPEC file.

    Raises
    ------
    ScenarioError
        Naming the file, the key path and the value.
    """
    p = Path(path)
    spec = read_spec(p, MapSpec, "stability-map")
    base, source, sc = load_base(spec.base, p, list(spec.overrides))
    if sc.reference.path != "right-bend":
        raise ScenarioError(f"{source}: reference.path = {sc.reference.path!r}: a stability "
                            "map needs a 'right-bend' base")
    return spec, base, source


# ---------------------------------------------------------------------------------------
# Tasks
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapTask:
    """One run of the map: a resolved scenario mapping and a stack.

    Attributes
    ----------
    key : str
        Hash of the resolved scenario (name and description aside), the stack and
        :data:`ROW_VERSION`: the run's identity and its file name.
    soil, stack : str
        The soil preset and the controller stack.
    cruise_speed, radius : float
        The grid point [m/s], [m].
    lead_in, run_out, duration : float
        The geometry and length of the run from the duration rule [m], [m], [s].
    scenario : dict
        The scenario mapping (plain data, so the task pickles cheaply).
    """

    key: str
    soil: str
    stack: str
    cruise_speed: float
    radius: float
    lead_in: float
    run_out: float
    duration: float
    scenario: dict[str, Any] = field(repr=False)

    def base_row(self) -> dict[str, Any]:
        """The row's columns known before the run (the grid point and its geometry)."""
        return {
            "key": self.key, "soil": self.soil, "stack": self.stack,
            "cruise_speed_mps": self.cruise_speed, "radius_m": self.radius,
            "lateral_accel_mps2": self.cruise_speed**2 / self.radius,
            "planned_duration_s": self.duration, "lead_in_m": self.lead_in,
            "run_out_m": self.run_out,
        }


def _key(sc: Scenario, stack: str) -> str:
    return run_key(sc, stack, ROW_VERSION)


def build_tasks(spec: MapSpec, base: dict[str, Any], source: str = "<base>") -> list[MapTask]:
    """Every (soil, stack, speed, radius) run of the SPEC, the longest runs first.

    Raises
    ------
    ScenarioError
        When a grid point gives an invalid path or scenario (the message names it).
    """
    import copy

    speeds, radii = spec.grid.axis("cruise_speed"), spec.grid.axis("radius")
    rule = spec.duration
    ref_base = {k: v for k, v in base.get("reference", {}).items() if k != "path"}
    tasks: list[MapTask] = []
    # the grid sampler of the sweep engine: soil x speed x radius, the radius fastest
    for point in grid_design({"soil": spec.soils, "v": speeds, "r": radii}):
        soil, v, r = point["soil"], point["v"], point["r"]
        params = dict(ref_base, cruise_speed=v, radius=r)
        accel = float(params.get("accel", RightBendParams.accel))
        if rule.cruise_before_bend_s is not None:
            params["lead_in"] = v * v / (2.0 * accel) + v * rule.cruise_before_bend_s
        params["run_out"] = v * rule.after_bend_s + rule.run_out_margin_m
        where = f"{source}: grid point cruise_speed = {v:g} m/s, radius = {r:g} m"
        try:
            ref = RightBend(**params)
        except ParameterError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
        t_bend_end = ref.time_at(ref.length - params["run_out"])
        duration = round(t_bend_end + rule.after_bend_s, 6)
        if duration > 600.0:
            raise ScenarioError(f"{where}: the run would last {duration:.0f} s: "
                                "expected at most 600 s")
        data = copy.deepcopy(base)
        data["name"] = f"{spec.name}: {soil}, v = {v:g} m/s, R = {r:g} m"
        data["duration_s"] = duration
        data["reference"] = {"path": "right-bend", **params}
        data.setdefault("terrain", {})["soil"] = {"preset": soil}
        data.pop("estimate", None)  # the controller's estimate: the true soil
        sc = parse_scenario(data, where)
        for stack in spec.stacks:
            sdata = copy.deepcopy(data)
            sdata.setdefault("controller", {})["stack"] = stack
            tasks.append(MapTask(
                key=_key(sc, stack), soil=soil, stack=stack, cruise_speed=v,
                radius=r, lead_in=float(params.get("lead_in", RightBendParams.lead_in)),
                run_out=float(params["run_out"]), duration=duration,
                scenario=sdata))
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):  # pragma: no cover - would be a hashing bug
        raise ScenarioError(f"{source}: two grid points resolve to the same run")
    tasks.sort(key=lambda t: -t.duration)
    return tasks


def validate_tasks(tasks: Sequence[MapTask]) -> None:
    """Build (not run) the closed loop of every grid point with its first stack, and of the
    first grid point with every stack, so that a bad override or grid point fails before
    any run.

    Raises
    ------
    ScenarioError
        Naming the grid point (soil, speed, radius, stack) and the key.
    """
    from planar_sim.runner import build_closed_loop

    seen_points: set[tuple[str, float, float]] = set()
    seen_stacks: set[str] = set()
    for t in tasks:
        point = (t.soil, t.cruise_speed, t.radius)
        if point in seen_points and t.stack in seen_stacks:
            continue
        seen_points.add(point)
        seen_stacks.add(t.stack)
        where = (f"grid point soil = {t.soil}, cruise_speed = {t.cruise_speed:g} m/s, "
                 f"radius = {t.radius:g} m, stack = {t.stack}")
        try:
            sc = parse_scenario(t.scenario, where)
            build_closed_loop(sc, t.stack)
        except ScenarioError as exc:
            raise located(where, exc) from None
        except QproverError as exc:
            raise ScenarioError(f"{where}: {type(exc).__name__}: {exc}") from None


def run_task(task: MapTask) -> dict[str, Any]:
    """Run one task (on a worker) and return its row (:data:`COLUMNS`).

    A failure of the run (an invalid scenario, a run that stops before two control
    steps) becomes a row with ``status = "error"``
    (:func:`analysis.sweep.closed_loop_row`); a run that diverges is an ordinary row
    (``stable = False``, ``partial = True``).
    """
    row = closed_loop_row(task)
    return {c: row.get(c) for c in COLUMNS}


# ---------------------------------------------------------------------------------------
# Results on disk
# ---------------------------------------------------------------------------------------


def _runs_dir(out: Path) -> Path:
    return out / "runs"


def _store(out: Path) -> JsonRowStore:
    return JsonRowStore(_runs_dir(out))


def _read_row(path: Path) -> dict[str, Any] | None:
    return JsonRowStore(path.parent).read(path.stem)


def _done_keys(out: Path, keys: set[str]) -> set[str]:
    return _store(out).done_keys(keys)


def _write_row(out: Path, row: dict[str, Any]) -> Path:
    return _store(out).write_one(row)


def collect_rows(out: str | Path, tasks: Sequence[MapTask]) -> Any:
    """The rows of ``tasks`` found under ``out/runs`` as a DataFrame (:data:`COLUMNS`).

    One row per task that has a result, sorted by soil, stack, speed and radius; a task
    without a result has no row.
    """
    import pandas as pd

    rows = [{c: row.get(c) for c in COLUMNS}
            for row in _store(Path(out)).rows(t.key for t in tasks)]
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    order = {s: i for i, s in enumerate(dict.fromkeys(t.soil for t in tasks))}
    sorder = {s: i for i, s in enumerate(dict.fromkeys(t.stack for t in tasks))}
    if not df.empty:
        df = df.assign(_o=df["soil"].map(order), _s=df["stack"].map(sorder)).sort_values(
            ["_o", "_s", "cruise_speed_mps", "radius_m"]).drop(columns=["_o", "_s"])
        df = df.reset_index(drop=True)
    return df.astype(_DTYPES)


# ---------------------------------------------------------------------------------------
# Running the map
# ---------------------------------------------------------------------------------------


@dataclass
class MapRun:
    """What :func:`run_stability_map` did.

    Attributes
    ----------
    out : Path
        Output directory.
    n_tasks : int
        Runs in the grid.
    n_skipped : int
        Runs already done (found under ``out/runs``) and not run again.
    n_run : int
        Runs completed now.
    n_failed : int
        Runs that failed on the cluster (no row written; a re-run retries them).
    elapsed_s : float
        Wall time of the whole call [s].
    cluster_s : float
        Of which starting and stopping the cluster (or connecting to it) [s].
    loop_s : float
        Of which submitting the runs and collecting their results [s].
    workers : int
        Workers of the cluster.
    table : pandas.DataFrame
        The rows of the grid (``map.parquet``).
    files : list of Path
        Files written at the end (not the per-run files).
    interrupted : bool
        True when a Ctrl-C stopped the map early.
    """

    out: Path
    n_tasks: int
    n_skipped: int
    n_run: int
    n_failed: int
    elapsed_s: float
    cluster_s: float
    loop_s: float
    workers: int
    table: Any
    files: list[Path] = field(default_factory=list)
    interrupted: bool = False

    @property
    def complete(self) -> bool:
        """Every run of the grid has a row."""
        return len(self.table) == self.n_tasks


#: The engine's cluster option check (kept under its former name).
_check_cluster_options = check_cluster_options
#: The engine's Ctrl-C handler and progress bar (kept under their former names).
_Interrupt = Interrupt
_progress_bar = progress_bar


def _describe(row: dict[str, Any]) -> str:
    verdict = "error" if row["status"] != "ok" else (
        "stable" if row["stable"] else "unstable")
    return (f"{row['stack']} {row['soil']} v={row['cruise_speed_mps']:g} "
            f"R={row['radius_m']:g}: {verdict}")


def run_stability_map(
    spec_path: str | Path,
    out: str | Path,
    options: SweepRunOptions = SweepRunOptions(),
) -> MapRun:
    """Run (or complete) the stability map of a SPEC; see the module docstring.

    Parameters
    ----------
    spec_path : path
        The SPEC TOML.
    out : path
        Output directory; results already there for the same grid are kept and skipped.
    options : SweepRunOptions
        How the sweep runs (default ``SweepRunOptions()``); its ``figures`` are the heat maps.

    Raises
    ------
    ScenarioError
        For an invalid SPEC or a grid point whose closed loop cannot be built (nothing
        is run, nothing is written).
    ParameterError
        For invalid ``options.scheduler`` / ``options.workers`` (nothing is run).
    ClusterConnectionError
        When ``options.scheduler`` does not answer (nothing is run, nothing is written).
    MissingExtraError
        Without dask and distributed (``qprover[sweep]``).

    Notes
    -----
    A Ctrl-C (SIGINT) stops the map between results: the runs in flight are cancelled,
    the workers stop quietly, and what finished is written (``map.parquet``,
    ``summary.json`` with ``interrupted: true``); a re-run completes it.
    """
    t_start = time.perf_counter()
    options.check("the stability map")
    spec, base, source = load_spec(spec_path)
    tasks = build_tasks(spec, base, source)
    outp = Path(out)
    store = _store(outp)
    done = store.done_keys({t.key for t in tasks})
    validate_tasks([t for t in tasks if t.key not in done])

    def prepare() -> None:  # only once the cluster is there: an error leaves nothing
        write_text_atomic(outp / "spec.toml", Path(spec_path).read_text(encoding="utf-8"))

    with Interrupt() as stop:
        sweep = run_sweep(tasks, store, fn=run_task, scheduler=options.scheduler,
                          workers=options.workers, connect_timeout=options.connect_timeout,
                          progress=options.progress, title="stability map",
                          describe=_describe, prepare=prepare, stop=stop)
        table = collect_rows(outp, tasks)
        run = MapRun(out=outp, n_tasks=len(tasks), n_skipped=sweep.n_skipped,
                     n_run=sweep.n_run, n_failed=sweep.n_failed, elapsed_s=0.0,
                     cluster_s=sweep.cluster_s, loop_s=sweep.loop_s, workers=sweep.workers,
                     table=table, interrupted=sweep.interrupted)
        run.files = _write_outputs(run, spec, options.figures and not run.interrupted,
                                   t_start)
    return run


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in name)


def _lateral_limit(soil: str) -> float:
    """mu_ls g [m/s^2]: the lateral acceleration the soil's lateral force law can give."""
    from qprover.terramechanics import get_preset

    return get_preset(soil).mu_ls * 9.81


def cell_counts(df: Any, soil: str, stack: str) -> dict[str, Any]:
    """The summary of one (soil, stack) of a map table: its runs, the stable ones, the
    errors, and for a stack with a plan the stable runs its plan drove.

    ``stable_plan_driven`` counts the stable runs whose ``mpc_active_fraction`` is at
    least :data:`~analysis.sweep.PLAN_DRIVEN` (:func:`analysis.sweep.plan_driven`). It is
    None for a stack whose rows have no plan share: the stacks without a plan, and rows
    written before the metric existed.
    """
    sel = df[(df["soil"] == soil) & (df["stack"] == stack)] if not df.empty else df
    ok = sel[sel["status"] == "ok"] if not sel.empty else sel
    stable = ok["stable"].astype("boolean").fillna(False).to_numpy(dtype=bool)
    return {
        "soil": soil, "stack": stack, "runs": len(sel),
        "stable": int(stable.sum()),
        "errors": int((sel["status"] != "ok").sum()) if not sel.empty else 0,
        "stable_plan_driven": plan_driven(ok, stable),
    }


def stability_heatmap(
    rows: pd.DataFrame,
    *,
    stack: str,
    soil: str,
    lateral_limit_mps2: float | None = None,
    value: str = "rms_cross_track_m",
) -> Any:
    """Heat map of one (stack, soil) of the stability map.

    Left: the verdict at each (cruise speed, radius) point (stable, unstable with the
    failure, or an error). Right: ``value`` (default the rms cross-track error [m]) of
    each run, hatched where the run was not stable.

    Parameters
    ----------
    rows : pandas.DataFrame
        The map's table (``map.parquet``), at least the rows of this stack and soil.
    stack, soil : str
        The cell to draw.
    lateral_limit_mps2 : float, optional
        Draws the curve ``v^2 / R = lateral_limit_mps2`` [m/s^2] (the soil's grip).
    value : str
        Numeric column of the right panel.

    Returns
    -------
    matplotlib.figure.Figure
    """
    sel = rows[(rows["stack"] == stack) & (rows["soil"] == soil)]
    if sel.empty:
        raise ParameterError(f"no rows for stack {stack!r} and soil {soil!r}")
    if value not in sel.columns:
        raise ParameterError(f"value = {value!r}: not a column of the map")
    speeds = np.array(sorted(set(sel["cruise_speed_mps"].astype(float))))
    radii = np.array(sorted(set(sel["radius_m"].astype(float))))
    verdict = np.full((radii.size, speeds.size), np.nan)
    val = np.full((radii.size, speeds.size), np.nan)
    text = np.full((radii.size, speeds.size), "", dtype=object)
    iv = {v: i for i, v in enumerate(speeds)}
    ir = {r: i for i, r in enumerate(radii)}
    for _, row in sel.iterrows():
        i, j = ir[float(row["radius_m"])], iv[float(row["cruise_speed_mps"])]
        if row["status"] != "ok":
            verdict[i, j] = 0.5
            text[i, j] = "error"
            continue
        verdict[i, j] = 1.0 if bool(row["stable"]) else 0.0
        x = row[value]
        val[i, j] = float(x) if x is not None and np.isfinite(float(x)) else np.nan
        if not row["stable"]:
            f = str(row["failure"] or "")
            short = ("runaway" if "runaway" in f else "stall" if "stall" in f else
                     "d>lim" if "cross-track" in f else "heading" if "heading" in f else
                     "stopped" if "stopped" in f else f[:8])
            at = row["diverged_at_s"]
            text[i, j] = short + (f"\n{float(at):.1f}s" if at is not None and
                                  np.isfinite(float(at)) else "")
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 4.8), layout="constrained")
    ax_v, ax_x = fig.subplots(1, 2)
    xe, ye = _edges(speeds), _edges(radii)
    cmap = ListedColormap(["#d7301f", "#bdbdbd", "#1a9850"])
    ax_v.pcolormesh(xe, ye, np.ma.masked_invalid(verdict), cmap=cmap, vmin=0.0, vmax=1.0,
                    edgecolors="w", linewidth=0.5)
    for i in range(radii.size):
        for j in range(speeds.size):
            if text[i, j]:
                ax_v.text(speeds[j], radii[i], text[i, j], ha="center", va="center",
                          fontsize=7, color="white")
    n_ok = int(np.sum(verdict == 1.0))
    ax_v.set(title=f"{stack} on {soil}: stable (green) {n_ok}/{verdict.size}",
             xlabel="cruise speed [m/s]", ylabel="minimum radius [m]")
    im = ax_x.pcolormesh(xe, ye, np.ma.masked_invalid(val), cmap="viridis",
                         edgecolors="w", linewidth=0.5)
    for i in range(radii.size):
        for j in range(speeds.size):
            if verdict[i, j] == 0.0:
                ax_x.text(speeds[j], radii[i], "x", ha="center", va="center",
                          fontsize=10, color="white")
    fig.colorbar(im, ax=ax_x, label=value)
    ax_x.set(title=f"{value} (x: not stable)", xlabel="cruise speed [m/s]",
             ylabel="minimum radius [m]")
    for ax in (ax_v, ax_x):
        ax.set_xticks(speeds)
        ax.set_yticks(radii)
        if lateral_limit_mps2 is not None and lateral_limit_mps2 > 0.0:
            vv = np.linspace(xe[0], xe[-1], 200)
            ax.plot(vv, vv * vv / lateral_limit_mps2, color="k", ls="--", lw=1.2)
            ax.set_xlim(xe[0], xe[-1])
            ax.set_ylim(ye[0], ye[-1])
    if lateral_limit_mps2 is not None and lateral_limit_mps2 > 0.0:
        ax_v.plot([], [], color="k", ls="--",
                  label=f"v^2/R = {lateral_limit_mps2:.2g} m/s^2 (mu_ls g)")
        ax_v.legend(fontsize=7, loc="upper left")
    return fig


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around increasing centres: midpoints, extended by half a cell."""
    if c.size == 1:
        h = 0.1 * max(abs(float(c[0])), 1.0)
        return np.array([c[0] - h, c[0] + h], dtype=float)
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _write_outputs(run: MapRun, spec: MapSpec, figures: bool, t_start: float) -> list[Path]:
    out = run.out
    df = run.table
    files = [write_atomic(out / "map.parquet",
                          lambda p: df.to_parquet(p, index=False, engine="pyarrow"))]
    cells = [cell_counts(df, soil, stack) for soil in spec.soils for stack in spec.stacks]
    run.elapsed_s = time.perf_counter() - t_start
    summary = {
        "name": spec.name, "tasks": run.n_tasks, "rows": len(df), "skipped": run.n_skipped,
        "run": run.n_run, "failed_on_cluster": run.n_failed, "complete": run.complete,
        "interrupted": run.interrupted, "workers": run.workers,
        "elapsed_s": round(run.elapsed_s, 3), "cluster_s": round(run.cluster_s, 3),
        "loop_s": round(run.loop_s, 3),
        "cells": cells,
    }

    files.append(write_text_atomic(out / "summary.json", json.dumps(summary, indent=2) + "\n"))
    if figures and not df.empty:
        from planar_sim.plots import save_figure

        for soil in spec.soils:
            for stack in spec.stacks:
                sel = df[(df["soil"] == soil) & (df["stack"] == stack)]
                if sel.empty:
                    continue
                fig = stability_heatmap(df, stack=stack, soil=soil,
                                        lateral_limit_mps2=_lateral_limit(soil))
                files.append(save_figure(
                    fig, out / f"heatmap_{_safe(soil)}__{_safe(stack)}.png", dpi=110))
    return files


def _report(run: MapRun) -> None:
    """Print a finished map: rows, then each (stack, soil) cell's stable count."""
    where = f"{run.workers} workers" if run.workers else "nothing to run"
    print(f"stability map: {len(run.table)}/{run.n_tasks} runs in {run.out}/map.parquet "
          f"({run.n_run} run now, {run.n_skipped} already done, {run.n_failed} failed; "
          f"{where}; {run.elapsed_s:.1f} s)")
    for c in json.loads((run.out / "summary.json").read_text(encoding="utf-8"))["cells"]:
        driven = c.get("stable_plan_driven")
        print(f"  {c['stack']:26s} {c['soil']:22s} stable {c['stable']}/{c['runs']}"
              + (f", {c['errors']} errors" if c["errors"] else "")
              + ("" if driven is None else
                 f" ({driven} of them driven by the plan for >= {PLAN_DRIVEN:.0%} of the run)"))


#: ``qprover analyze stability-map SPEC.toml --out DIR``: :func:`run_stability_map`,
#: then its outcome printed (``main``: the exit code; ``cli_main``: ``python -m``).
COMMAND: StudyCommand[MapRun] = StudyCommand(
    "python -m analysis.stability_map",
    "Stability map of the closed loop on dask.distributed.", "no heat maps",
    run_stability_map, lambda run: (len(run.table), run.n_tasks), _report)
main = COMMAND.main
cli_main = COMMAND.cli_main


if __name__ == "__main__":
    raise SystemExit(cli_main())
