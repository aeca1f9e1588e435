"""The one sweep engine of qprover's studies (the stability map, the robustness study).

A study turns its SPEC into tasks (a scenario mapping, a stack, a key: :mod:`.tasks`),
drawn by a sampler (:mod:`.samplers`: a grid, random, Sobol', LHS or Saltelli points of
scenario key paths); :func:`run_sweep` (:mod:`.engine`) runs the tasks not yet in the
study's store (:mod:`.store`: crash-consistent Parquet or one JSON file per row) in
batches on dask (:mod:`.cluster`: a LocalCluster or ``--scheduler``), with progress and
Ctrl-C handling; a run that fails is a row (``status``, ``error``), never a crash.
The studies' commands share :mod:`.command`: the options of a run
(:class:`SweepRunOptions`), the ``python -m`` parser, the exit-code rule and
:class:`StudyCommand`, which gives a study its ``main`` and ``cli_main``.
"""

from __future__ import annotations

from .base import check_names, load_base, located, read_spec
from .cluster import ClusterConnectionError, check_cluster_options, client, connect
from .command import StudyCommand, SweepRunOptions
from .engine import Interrupt, SweepRun, progress_bar, run_sweep
from .samplers import (
    DISTRIBUTIONS,
    SAMPLERS,
    Parameter,
    SamplerError,
    grid_design,
    parse_parameter,
    saltelli_blocks,
    saltelli_unit,
    to_override,
    unit_design,
    valid_bounds,
)
from .store import JsonRowStore, ParquetStore, RowStore
from .tasks import (
    METRIC_DTYPES,
    METRIC_FIELDS,
    PLAN_DRIVEN,
    Batch,
    SweepTask,
    Task,
    batch_size_for,
    batches,
    closed_loop_row,
    plan_driven,
    run_batch,
    run_key,
    warm_closed_loops,
)

__all__ = [
    "DISTRIBUTIONS",
    "METRIC_DTYPES",
    "METRIC_FIELDS",
    "PLAN_DRIVEN",
    "SAMPLERS",
    "Batch",
    "ClusterConnectionError",
    "Interrupt",
    "JsonRowStore",
    "Parameter",
    "ParquetStore",
    "RowStore",
    "SamplerError",
    "StudyCommand",
    "SweepRun",
    "SweepRunOptions",
    "SweepTask",
    "Task",
    "batch_size_for",
    "batches",
    "check_cluster_options",
    "check_names",
    "client",
    "closed_loop_row",
    "connect",
    "grid_design",
    "load_base",
    "located",
    "parse_parameter",
    "plan_driven",
    "progress_bar",
    "read_spec",
    "run_batch",
    "run_key",
    "run_sweep",
    "saltelli_blocks",
    "saltelli_unit",
    "to_override",
    "unit_design",
    "valid_bounds",
    "warm_closed_loops",
]
