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

The runs are tasks on dask.distributed: by default a :class:`distributed.LocalCluster`
on localhost with one single-threaded worker process per core (no dashboard); with
``scheduler="tcp://HOST:PORT"`` an existing cluster, whose workers must be able to
import ``planar_sim``. The client writes each result as it arrives, atomically, to
``OUT/runs/<key>.json``; the key hashes the resolved scenario and the stack. A re-run
with the same grid skips every key already there, so an interrupted map loses at most
the runs in flight, and ends with no missing and no duplicate rows. At the end the runs
of the grid are gathered into ``OUT/map.parquet`` (one row per run), with
``OUT/summary.json`` and one heat map per stack and soil
(``OUT/heatmap_<soil>__<stack>.png``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import time
import tomllib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from planar_sim.runner import run_scenario, write_atomic
from planar_sim.scenario import (
    Scenario,
    ScenarioError,
    apply_overrides,
    builtin_text,
    parse_scenario,
)
from qprover import control
from qprover.errors import ParameterError, QproverError
from qprover.metrics import RunMetrics
from qprover.trajectory import RightBend
from qprover.trajectory.right_bend import RightBendParams

__all__ = [
    "ROW_VERSION",
    "ClusterConnectionError",
    "DurationRule",
    "GridSpec",
    "LinspaceSpec",
    "MapRun",
    "MapSpec",
    "MapTask",
    "build_tasks",
    "cli_main",
    "collect_rows",
    "load_spec",
    "main",
    "run_stability_map",
    "run_task",
    "validate_tasks",
]

#: Version of the row format; part of every key (a new format re-runs the map).
ROW_VERSION = 1

_METRIC_FIELDS = tuple(RunMetrics.__dataclass_fields__)

_PANDAS_DTYPE = {"float": "float64", "float | None": "float64", "int": "Int64",
                 "bool": "boolean", "str | None": "string"}
_DTYPES: dict[str, str] = {
    "key": "string", "soil": "string", "stack": "string", "cruise_speed_mps": "float64",
    "radius_m": "float64", "lateral_accel_mps2": "float64", "planned_duration_s": "float64",
    "lead_in_m": "float64", "run_out_m": "float64", "status": "string", "error": "string",
    **{f.name: _PANDAS_DTYPE[str(f.type)] for f in RunMetrics.__dataclass_fields__.values()},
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

    start: float
    stop: float
    num: int = Field(ge=1, le=200)

    def values(self) -> list[float]:
        if self.num == 1:
            return [self.start]
        h = (self.stop - self.start) / (self.num - 1)
        return [round(self.start + i * h, 12) for i in range(self.num)]


class GridSpec(_Strict):
    """``[grid]``: the cruise speeds [m/s] and minimum radii [m] (lists or linspaces)."""

    cruise_speed: list[float] | LinspaceSpec
    radius: list[float] | LinspaceSpec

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

    after_bend_s: float = Field(4.0, gt=0, le=300, description="simulated after the bend [s]")
    cruise_before_bend_s: float | None = Field(
        0.33, ge=0, le=60, description="cruise before the bend [s]; None: the base's lead-in")
    run_out_margin_m: float = Field(1.0, gt=0, le=100, description="path beyond the run [m]")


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
        unknown = [s for s in v if s not in control.available()]
        if unknown:
            raise ValueError(f"unknown stack(s) {unknown}: expected some of "
                             f"{control.available()}")
        if len(set(v)) != len(v):
            raise ValueError(f"{v}: stacks repeat")
        return v

    @field_validator("soils")
    @classmethod
    def _soils(cls, v: list[str]) -> list[str]:
        from qprover.terramechanics import preset_names

        unknown = [s for s in v if s not in preset_names()]
        if unknown:
            raise ValueError(f"unknown soil preset(s) {unknown}: expected some of "
                             f"{preset_names()}")
        if len(set(v)) != len(v):
            raise ValueError(f"{v}: soils repeat")
        return v


def load_spec(path: str | Path) -> tuple[MapSpec, dict[str, Any], str]:
    """Read a SPEC file; return it with its base scenario's mapping and source.

    A relative ``base`` path is taken relative to the SPEC file.

    Raises
    ------
    ScenarioError
        Naming the file, the key path and the value.
    """
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{p}: no such stability-map SPEC file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: not valid TOML: {exc}") from None
    try:
        spec = MapSpec.model_validate(data)
    except ValidationError as exc:
        lines = [f"{p}: invalid stability-map SPEC"]
        for e in exc.errors():
            loc = ".".join(str(x) for x in e["loc"]) or "(top level)"
            lines.append(f"  {loc} = {e.get('input')!r}: {e['msg']}")
        raise ScenarioError("\n".join(lines)) from None
    base_path = Path(spec.base)
    if spec.base.endswith(".toml") or base_path.suffix == ".toml":
        bp = base_path if base_path.is_absolute() else p.parent / base_path
        if not bp.is_file():
            raise ScenarioError(f"{p}: base = {spec.base!r}: no such scenario file ({bp})")
        text, source = bp.read_text(encoding="utf-8"), str(bp)
    else:
        text, source = builtin_text(spec.base), f"<builtin {spec.base}>"
    try:
        base = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    if spec.overrides:
        base = apply_overrides(base, list(spec.overrides), f"{p}: overrides")
    sc = parse_scenario(base, source)  # the base itself must be a valid scenario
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


def _key(sc: Scenario, stack: str) -> str:
    body = sc.model_dump(mode="json", exclude={"name", "description"})
    blob = json.dumps({"v": ROW_VERSION, "stack": stack, "scenario": body}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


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
    for soil in spec.soils:
        for v in speeds:
            for r in radii:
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
            raise ScenarioError(f"{where}: {exc}") from None
        except QproverError as exc:
            raise ScenarioError(f"{where}: {type(exc).__name__}: {exc}") from None


def run_task(task: MapTask) -> dict[str, Any]:
    """Run one task (on a worker) and return its row (:data:`COLUMNS`).

    A deterministic failure of the library (an invalid scenario, a run that stops before
    two control steps) becomes a row with ``status = "error"``; a run that diverges is
    an ordinary row (``stable = False``, ``partial = True``).
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {
        "key": task.key, "soil": task.soil, "stack": task.stack,
        "cruise_speed_mps": task.cruise_speed, "radius_m": task.radius,
        "lateral_accel_mps2": task.cruise_speed**2 / task.radius,
        "planned_duration_s": task.duration, "lead_in_m": task.lead_in,
        "run_out_m": task.run_out,
    }
    try:
        sc = parse_scenario(task.scenario, f"<map task {task.key}>")
        res = run_scenario(sc, task.stack)
        row.update(status="ok", error=res.error, **res.metrics.to_dict())
    except QproverError as exc:
        row.update(status="error", error=f"{type(exc).__name__}: {exc}",
                   **dict.fromkeys(_METRIC_FIELDS))
    row["task_wall_s"] = time.perf_counter() - t0
    return row


# ---------------------------------------------------------------------------------------
# Results on disk
# ---------------------------------------------------------------------------------------


def _runs_dir(out: Path) -> Path:
    return out / "runs"


def _read_row(path: Path) -> dict[str, Any] | None:
    try:
        row = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    return row if isinstance(row, dict) and row.get("key") == path.stem else None


def _done_keys(out: Path, keys: set[str]) -> set[str]:
    d = _runs_dir(out)
    if not d.is_dir():
        return set()
    return {p.stem for p in d.glob("*.json") if p.stem in keys and _read_row(p) is not None}


def _write_row(out: Path, row: dict[str, Any]) -> Path:
    text = json.dumps(row, allow_nan=True) + "\n"

    def write(p: Path) -> None:
        with open(p, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())

    return write_atomic(_runs_dir(out) / f"{row['key']}.json", write)


def collect_rows(out: str | Path, tasks: Sequence[MapTask]) -> Any:
    """The rows of ``tasks`` found under ``out/runs`` as a DataFrame (:data:`COLUMNS`).

    One row per task that has a result, sorted by soil, stack, speed and radius; a task
    without a result has no row.
    """
    import pandas as pd

    d = _runs_dir(Path(out))
    rows = []
    for t in tasks:
        row = _read_row(d / f"{t.key}.json")
        if row is not None:
            rows.append({c: row.get(c) for c in COLUMNS})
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


def _check_cluster_options(scheduler: str | None, workers: int | None) -> None:
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise ParameterError(f"scheduler = {scheduler!r}: expected an address like "
                                 "tcp://HOST:PORT")
        if workers is not None:
            raise ParameterError(f"workers = {workers!r}: it sizes the local cluster; with "
                                 f"scheduler = {scheduler!r} the cluster is yours")
    elif workers is not None and (not isinstance(workers, int) or isinstance(workers, bool)
                                  or workers < 1):
        raise ParameterError(f"workers = {workers!r}: expected an int >= 1")


class ClusterConnectionError(QproverError, ConnectionError):
    """The dask scheduler given by ``scheduler`` could not be reached (nothing was run)."""


def _connect(scheduler: str, timeout: float) -> Any:
    """A Client of ``scheduler``, or :class:`ClusterConnectionError` after ``timeout`` s."""
    import logging

    from distributed import Client

    quiet = [logging.getLogger(n) for n in ("distributed", "distributed.comm",
                                              "distributed.client")]
    levels = [lg.level for lg in quiet]
    for lg in quiet:
        lg.setLevel(logging.CRITICAL)
    try:
        return Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ClusterConnectionError(
            f"scheduler = {scheduler!r}: no dask scheduler answered within {timeout:g} s "
            f"({reason}); start one (`dask scheduler`) or omit --scheduler for a local "
            "cluster") from None
    finally:
        for lg, lvl in zip(quiet, levels, strict=True):
            lg.setLevel(lvl)


@contextmanager
def _client(scheduler: str | None, workers: int | None,
            connect_timeout: float = 10.0) -> Iterator[tuple[Any, int]]:
    import logging

    from distributed import Client, LocalCluster

    _check_cluster_options(scheduler, workers)
    if scheduler is not None:
        with _connect(scheduler, connect_timeout) as client:
            n = len(client.scheduler_info().get("workers", {}))
            yield client, n
        return
    n = (os.cpu_count() or 1) if workers is None else workers
    with _workers_ignore_sigint():  # only while the worker processes start
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1",
                               silence_logs=logging.CRITICAL)
    with cluster, Client(cluster) as client:
        yield client, n


@contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """Start worker processes with SIGINT ignored (Python keeps an inherited SIG_IGN), so
    that a Ctrl-C reaches the client alone, which stops them quietly. (A Ctrl-C in the
    second or so while they start is ignored; the next one stops the map.)"""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _Interrupt:
    """A SIGINT handler that records the Ctrl-C instead of raising in the middle of I/O;
    a second Ctrl-C raises KeyboardInterrupt as usual."""

    def __init__(self) -> None:
        self.hit = False
        self._previous: Any = None

    def __enter__(self) -> _Interrupt:
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        import signal

        if self.hit:
            raise KeyboardInterrupt
        self.hit = True
        signal.signal(signal.SIGINT, signal.default_int_handler)

    def __exit__(self, *exc: Any) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


@contextmanager
def _progress_bar(enabled: bool, total: int, done: int) -> Iterator[Any]:
    if not enabled:
        yield None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(TextColumn("[bold]stability map"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
                  TimeRemainingColumn()) as prog:
        task = prog.add_task("map", total=total, completed=done, status="")

        def update(n_done: int, status: str) -> None:
            prog.update(task, completed=n_done, status=status)

        yield update


def run_stability_map(
    spec_path: str | Path,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    figures: bool = True,
    connect_timeout: float = 10.0,
) -> MapRun:
    """Run (or complete) the stability map of a SPEC; see the module docstring.

    Parameters
    ----------
    spec_path : path
        The SPEC TOML.
    out : path
        Output directory; results already there for the same grid are kept and skipped.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running dask scheduler; default a new LocalCluster.
    workers : int, optional
        Workers of the LocalCluster; default the machine's cores (``os.cpu_count()``).
    progress : bool
        Show a progress bar.
    figures : bool
        Write the heat maps.
    connect_timeout : float
        Seconds to wait for ``scheduler`` [s].

    A Ctrl-C (SIGINT) stops the map between results: the runs in flight are cancelled,
    the workers stop quietly, and what finished is written (``map.parquet``,
    ``summary.json`` with ``interrupted: true``); a re-run completes it.

    Raises
    ------
    ScenarioError
        For an invalid SPEC or a grid point whose closed loop cannot be built (nothing
        is run, nothing is written).
    ParameterError
        For invalid ``scheduler`` / ``workers`` (nothing is run).
    ClusterConnectionError
        When ``scheduler`` does not answer (nothing is run, nothing is written).
    MissingExtraError
        Without dask and distributed (``qprover[sweep]``).
    """
    from qprover.extras import require_all

    t_start = time.perf_counter()
    _check_cluster_options(scheduler, workers)
    require_all("sweep", "the stability map")
    spec, base, source = load_spec(spec_path)
    tasks = build_tasks(spec, base, source)
    outp = Path(out)
    done = _done_keys(outp, {t.key for t in tasks})
    todo = [t for t in tasks if t.key not in done]
    validate_tasks(todo)
    n_run = n_failed = 0
    cluster_s = loop_s = 0.0
    n_workers = 0

    def prepare() -> None:  # only once the cluster is there: an error leaves nothing
        _runs_dir(outp).mkdir(parents=True, exist_ok=True)
        for stale in _runs_dir(outp).glob(".*.tmp"):  # left by a kill in mid-write
            stale.unlink(missing_ok=True)
        write_atomic(outp / "spec.toml", lambda p: _copy_text(Path(spec_path), p))

    with _Interrupt() as stop:
        if todo:
            t_cluster = time.perf_counter()
            with _client(scheduler, workers, connect_timeout) as (client, n_workers), \
                    _progress_bar(progress, len(tasks), len(done)) as bar:
                prepare()
                cluster_s = time.perf_counter() - t_cluster
                from distributed import as_completed

                t_loop = time.perf_counter()
                futures = [] if stop.hit else client.map(
                    run_task, todo, key=[f"map-{t.key}" for t in todo], pure=False)
                results = as_completed(futures)
                while not stop.hit and not results.is_empty():
                    if not results.has_ready():
                        time.sleep(0.05)
                        continue
                    for fut in results.next_batch(block=False):
                        try:
                            row = fut.result()
                        except Exception as exc:  # a worker died, a dask-level failure
                            n_failed += 1
                            print(f"warning: a run failed on the cluster: {exc!r}",
                                  file=sys.stderr)
                            continue
                        _write_row(outp, row)
                        n_run += 1
                        if bar is not None:
                            verdict = "error" if row["status"] != "ok" else (
                                "stable" if row["stable"] else "unstable")
                            bar(len(done) + n_run, f"{row['stack']} {row['soil']} "
                                f"v={row['cruise_speed_mps']:g} R={row['radius_m']:g}: "
                                f"{verdict}")
                if stop.hit:
                    client.cancel(futures)
                t_close = time.perf_counter()
                loop_s = t_close - t_loop
            cluster_s += time.perf_counter() - t_close
        else:
            prepare()
        interrupted = stop.hit
        table = collect_rows(outp, tasks)
        run = MapRun(out=outp, n_tasks=len(tasks), n_skipped=len(done), n_run=n_run,
                     n_failed=n_failed, elapsed_s=0.0, cluster_s=cluster_s, loop_s=loop_s,
                     workers=n_workers, table=table, interrupted=interrupted)
        run.files = _write_outputs(run, spec, figures and not interrupted, t_start)
    return run


def _copy_text(src: Path, dst: Path) -> None:
    dst.write_text(src.read_text(encoding="utf-8"), encoding="utf-8")


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in name)


def _lateral_limit(soil: str) -> float:
    """mu_ls g [m/s^2]: the lateral acceleration the soil's lateral force law can give."""
    from qprover.terramechanics import get_preset

    return get_preset(soil).mu_ls * 9.81


def _write_outputs(run: MapRun, spec: MapSpec, figures: bool, t_start: float) -> list[Path]:
    out = run.out
    df = run.table
    files = [write_atomic(out / "map.parquet",
                          lambda p: df.to_parquet(p, index=False, engine="pyarrow"))]
    cells = []
    for soil in spec.soils:
        for stack in spec.stacks:
            sel = df[(df["soil"] == soil) & (df["stack"] == stack)] if not df.empty else df
            ok = sel[sel["status"] == "ok"] if not sel.empty else sel
            cells.append({
                "soil": soil, "stack": stack, "runs": len(sel),
                "stable": int(ok["stable"].sum()) if not ok.empty else 0,
                "errors": int((sel["status"] != "ok").sum()) if not sel.empty else 0,
            })
    run.elapsed_s = time.perf_counter() - t_start
    summary = {
        "name": spec.name, "tasks": run.n_tasks, "rows": len(df), "skipped": run.n_skipped,
        "run": run.n_run, "failed_on_cluster": run.n_failed, "complete": run.complete,
        "interrupted": run.interrupted, "workers": run.workers,
        "elapsed_s": round(run.elapsed_s, 3), "cluster_s": round(run.cluster_s, 3),
        "loop_s": round(run.loop_s, 3),
        "cells": cells,
    }

    def write_summary(p: Path) -> None:
        p.write_text(json.dumps(summary, indent=2) + "\n")

    files.append(write_atomic(out / "summary.json", write_summary))
    if figures and not df.empty:
        from .plots import stability_heatmap

        for soil in spec.soils:
            for stack in spec.stacks:
                sel = df[(df["soil"] == soil) & (df["stack"] == stack)]
                if sel.empty:
                    continue
                fig = stability_heatmap(df, stack=stack, soil=soil,
                                        lateral_limit_mps2=_lateral_limit(soil))

                def save(p: Path, fig: Any = fig) -> None:
                    fig.savefig(p, dpi=110, format="png")

                files.append(write_atomic(
                    out / f"heatmap_{_safe(soil)}__{_safe(stack)}.png", save))
    return files


def main(
    spec_path: str | Path,
    out: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    figures: bool = True,
    connect_timeout: float = 10.0,
) -> int:
    """The ``qprover analyze stability-map SPEC.toml --out DIR`` command.

    Returns
    -------
    int
        0 when every run of the grid has a row; 1 when some are missing (a run failed on
        the cluster: run it again to complete it); 2 for an invalid SPEC, grid point or
        option, or an unreachable scheduler (nothing run, nothing written); 130 when a
        Ctrl-C stopped it (what finished is written; run it again to resume).
    """
    from qprover.extras import MissingExtraError

    try:
        run = run_stability_map(spec_path, out, scheduler=scheduler, workers=workers,
                                progress=progress, figures=figures,
                                connect_timeout=connect_timeout)
    except (ScenarioError, ParameterError, ClusterConnectionError, MissingExtraError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if run.interrupted:
        print(f"interrupted: {len(run.table)} of {run.n_tasks} runs done, rerun the same "
              "command to resume", file=sys.stderr)
        return 130
    where = f"{run.workers} workers" if run.workers else "nothing to run"
    print(f"stability map: {len(run.table)}/{run.n_tasks} runs in {run.out}/map.parquet "
          f"({run.n_run} run now, {run.n_skipped} already done, {run.n_failed} failed; "
          f"{where}; {run.elapsed_s:.1f} s)")
    for c in json.loads((run.out / "summary.json").read_text())["cells"]:
        print(f"  {c['stack']:26s} {c['soil']:22s} stable {c['stable']}/{c['runs']}"
              + (f", {c['errors']} errors" if c["errors"] else ""))
    return 0 if run.complete else 1


def cli_main(argv: Sequence[str] | None = None) -> int:
    """``python -m analysis.stability_map SPEC --out DIR [...]``."""
    ap = argparse.ArgumentParser(
        prog="python -m analysis.stability_map",
        description="Stability map of the closed loop on dask.distributed.")
    ap.add_argument("spec", help="SPEC TOML")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of a dask scheduler")
    ap.add_argument("--workers", type=int, default=None,
                    help="workers of the local cluster (default: the cores)")
    ap.add_argument("--connect-timeout", type=float, default=10.0,
                    help="seconds to wait for --scheduler")
    ap.add_argument("--no-progress", "-q", "--quiet", action="store_true",
                    help="no progress bar")
    ap.add_argument("--no-figures", action="store_true", help="no heat maps")
    a = ap.parse_args(argv)
    return main(a.spec, a.out, scheduler=a.scheduler, workers=a.workers,
                progress=not a.no_progress, figures=not a.no_figures,
                connect_timeout=a.connect_timeout)


if __name__ == "__main__":
    raise SystemExit(cli_main())
