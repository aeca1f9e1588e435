"""The runs of a sweep: tasks, their keys, the closed-loop row, and batches of runs.

A task is one closed-loop run: a resolved scenario mapping (plain data, so it pickles
cheaply), a stack, a ``key`` and the columns known before the run
(:meth:`Task.base_row`). :func:`closed_loop_row` runs it on a worker and returns its
row: those columns, ``status`` (``"ok"`` or ``"error"``) and ``error``, every
:class:`qprover.metrics.RunMetrics` field and ``task_wall_s`` (the wall time of the
task: building the loop, running it, computing the metrics). A run that raises gives an
``"error"`` row with the exception's type and message: one bad run never stops a sweep.

Several runs go in one dask task (:func:`batches`, :func:`run_batch`), so that the
scheduler's per-task cost (a few milliseconds) stays well below 5 % of the batch.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np

from qprover.metrics import RunMetrics

__all__ = [
    "METRIC_DTYPES",
    "METRIC_FIELDS",
    "PLAN_DRIVEN",
    "Batch",
    "SweepTask",
    "Task",
    "batch_size_for",
    "batches",
    "closed_loop_row",
    "plan_driven",
    "run_batch",
    "run_key",
    "warm_closed_loops",
]

#: The :class:`RunMetrics` fields, in order: a column each.
METRIC_FIELDS: tuple[str, ...] = tuple(RunMetrics.__dataclass_fields__)

#: A predictive run is *driven by its plan* when the plan drove at least this share of its
#: control periods (``mpc_active_fraction``; the rest is the paper's law, under the stall
#: guard or after a failed solve).
PLAN_DRIVEN = 0.9


def plan_driven(rows: Any, passed: Any) -> int | None:
    """How many of ``rows`` passed and were driven by their plan (:data:`PLAN_DRIVEN`).

    Parameters
    ----------
    rows : pandas.DataFrame
        Rows of one stack (a sweep's table).
    passed : array of bool
        Per row, whether it counts as passed (stable, and for a study its own verdict).

    Returns
    -------
    int or None
        None when no row has a plan share: the stacks without a plan, and rows written
        before the metric existed.
    """
    if "mpc_active_fraction" not in rows.columns:
        return None
    share = rows["mpc_active_fraction"].astype("float64")
    if not share.notna().any():
        return None
    return int(((share.fillna(0.0) >= PLAN_DRIVEN).to_numpy() & np.asarray(passed, bool)).sum())


_PANDAS_DTYPE = {"float": "float64", "float | None": "float64", "int": "Int64",
                 "bool": "boolean", "str | None": "string"}
#: pandas dtype of each metric column.
METRIC_DTYPES: dict[str, str] = {
    f.name: _PANDAS_DTYPE[str(f.type)] for f in RunMetrics.__dataclass_fields__.values()}


class SweepTask(Protocol):
    """What the engine needs of a task: a ``key`` and the columns known before the run."""

    key: str

    def base_row(self) -> dict[str, Any]:
        """The row's columns known before the run (its key among them)."""


T = TypeVar("T", bound=SweepTask)


def run_key(scenario: Any, stack: str, version: int) -> str:
    """The identity of one run: a hash of the resolved scenario, the stack and ``version``.

    Parameters
    ----------
    scenario : planar_sim.scenario.Scenario
        The resolved scenario; its ``name`` and ``description`` are left out, so that
        only the physics counts.
    stack : str
        The controller stack.
    version : int
        The row format's version (a new format re-runs everything).
    """
    body = scenario.model_dump(mode="json", exclude={"name", "description"})
    blob = json.dumps({"v": version, "stack": stack, "scenario": body}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class Task:
    """One run of a sweep.

    Attributes
    ----------
    key : str
        :func:`run_key` of the run.
    stack : str
        The controller stack.
    scenario : dict
        The resolved scenario mapping.
    meta : dict
        Columns of the row known before the run (sample index, parameter values, ...).
    """

    key: str
    stack: str
    scenario: dict[str, Any] = field(repr=False)
    meta: dict[str, Any] = field(default_factory=dict)

    def base_row(self) -> dict[str, Any]:
        """``key``, the ``meta`` columns and ``stack``."""
        return {"key": self.key, **self.meta, "stack": self.stack}


def closed_loop_row(task: Any, *, scenario: Mapping[str, Any] | None = None,
                    stack: str | None = None) -> dict[str, Any]:
    """Run one task's closed loop; return its row (see the module docstring).

    Parameters
    ----------
    task : SweepTask
        Gives :meth:`~SweepTask.base_row` and, unless given here, ``scenario`` and
        ``stack``.
    scenario : mapping, optional
        The scenario mapping to run (default ``task.scenario``).
    stack : str, optional
        The stack to run (default ``task.stack``).
    """
    from planar_sim.runner import run_scenario
    from planar_sim.scenario import parse_scenario

    t0 = time.perf_counter()
    row = task.base_row()
    try:
        sc = parse_scenario(dict(scenario if scenario is not None else task.scenario),
                            f"<sweep task {task.key}>")
        res = run_scenario(sc, stack if stack is not None else task.stack)
        row.update(status="ok", error=res.error, **res.metrics.to_dict())
    except Exception as exc:  # one failed run is a row, never a crash
        row.update(status="error", error=f"{type(exc).__name__}: {exc}",
                   **dict.fromkeys(METRIC_FIELDS))
    row["task_wall_s"] = time.perf_counter() - t0
    return row


@dataclass(frozen=True)
class Batch:
    """Several tasks run one after the other by one dask task."""

    index: int
    tasks: tuple[Any, ...]


def batches(tasks: Sequence[T], size: int) -> list[Batch]:
    """Consecutive groups of ``size`` tasks (the last may be shorter)."""
    if size < 1:
        raise ValueError(f"size = {size}: expected >= 1")
    return [Batch(i // size, tuple(tasks[i:i + size])) for i in range(0, len(tasks), size)]


def batch_size_for(n_tasks: int, workers: int, *, max_size: int = 8,
                   tasks_per_worker: int = 6) -> int:
    """Runs per dask task: enough that the per-task cost is small, few enough that every
    worker gets about ``tasks_per_worker`` tasks (load balance at the end) and that a
    Ctrl-C or a kill loses at most one batch per worker.

    Parameters
    ----------
    n_tasks : int
        Runs to do.
    workers : int
        Workers of the cluster.
    max_size : int
        At most this many runs in one task.
    tasks_per_worker : int
        Aim for at least this many tasks per worker.
    """
    per = math.ceil(max(n_tasks, 1) / max(1, workers * tasks_per_worker))
    return max(1, min(max_size, per))


def run_batch(batch: Batch, fn: Callable[[Any], dict[str, Any]]) -> dict[str, Any]:
    """Run every task of ``batch`` with ``fn`` on a worker.

    Returns
    -------
    dict
        ``rows`` (one per task; a task whose ``fn`` raises gets an ``"error"`` row),
        ``batch`` (its index), ``wall_s`` (the batch's time on the worker [s]).
    """
    t0 = time.perf_counter()
    rows = []
    for task in batch.tasks:
        t1 = time.perf_counter()
        try:
            rows.append(fn(task))
        except Exception as exc:  # the row says what went wrong
            row = task.base_row()
            row.update(status="error", error=f"{type(exc).__name__}: {exc}",
                       task_wall_s=time.perf_counter() - t1)
            rows.append(row)
    return {"rows": rows, "batch": batch.index, "wall_s": time.perf_counter() - t0}


def warm_closed_loops(scenario: Mapping[str, Any], stacks: Sequence[str]) -> float:
    """Load the compiled kernels of ``scenario``'s loop with each stack in this process
    (a 0.2 s run of each: the loop, the log's reference columns, the metrics).

    Meant for :func:`analysis.sweep.cluster.warm_workers` (``functools.partial`` of it):
    the runs that follow then time the simulation, not numba's cache. Returns the
    seconds it took; a loop that cannot be built is skipped (its runs report why).
    """
    from planar_sim.runner import run_scenario
    from planar_sim.scenario import parse_scenario

    t0 = time.perf_counter()
    short = {**dict(scenario), "duration_s": 0.2}  # the loop, its log and its metrics
    for stack in stacks:
        try:
            run_scenario(parse_scenario(short), stack)
        except Exception:  # the runs themselves will say what is wrong
            continue
    return time.perf_counter() - t0
