"""The sweep engine: run every task of a study on dask, into a crash-consistent store.

:func:`run_sweep` skips the tasks whose key the store already has, groups the rest in
batches (:func:`~analysis.sweep.tasks.batch_size_for`), submits them to a LocalCluster
or to ``--scheduler``, and hands each finished batch's rows to the store as it arrives.
A Ctrl-C (SIGINT) stops it between results: the batches in flight are cancelled, every
row received is flushed, and the call returns with ``interrupted = True`` (the study
writes what finished; the same command resumes). A batch that fails at the dask level
(a worker died) is counted in ``n_failed`` and has no rows: a re-run retries it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from .cluster import check_cluster_options, client
from .store import RowStore
from .tasks import batch_size_for, batches, closed_loop_row, run_batch

__all__ = ["Interrupt", "SweepRun", "progress_bar", "run_sweep"]


class Interrupt:
    """A SIGINT handler that records the Ctrl-C instead of raising in the middle of I/O;
    a second Ctrl-C raises KeyboardInterrupt as usual."""

    def __init__(self) -> None:
        self.hit = False
        self._previous: Any = None

    def __enter__(self) -> Interrupt:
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
def progress_bar(enabled: bool, title: str, total: int,
                 done: int) -> Iterator[Callable[[int, str], None] | None]:
    """Yield ``update(n_done, status)`` drawing a rich bar on stderr, or None."""
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(TextColumn(f"[bold]{title}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
                  TimeRemainingColumn(), console=Console(stderr=True)) as prog:
        task = prog.add_task(title, total=total, completed=done, status="")

        def update(n_done: int, status: str) -> None:
            prog.update(task, completed=n_done, status=status)

        yield update


@dataclass
class SweepRun:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    n_tasks : int
        Runs of the study.
    n_skipped : int
        Runs already in the store, not run again.
    n_run : int
        Runs done now (rows written).
    n_failed : int
        Runs of batches that failed at the dask level (no row; a re-run retries them).
    workers : int
        Workers of the cluster (0 when nothing had to run).
    batch_size : int
        Runs per dask task.
    cluster_s : float
        Starting and stopping the cluster, or connecting to it [s].
    warm_s : float
        Loading the kernels on the workers before the first batch [s].
    loop_s : float
        Submitting the batches and collecting their rows [s].
    run_s : float
        Sum over the runs done now of their ``task_wall_s`` [s].
    batch_s : float
        Sum over the batches of their time on the worker [s].
    interrupted : bool
        A Ctrl-C stopped the sweep early.
    """

    n_tasks: int
    n_skipped: int
    n_run: int = 0
    n_failed: int = 0
    workers: int = 0
    batch_size: int = 0
    cluster_s: float = 0.0
    warm_s: float = 0.0
    loop_s: float = 0.0
    run_s: float = 0.0
    batch_s: float = 0.0
    interrupted: bool = False

    @property
    def overhead_fraction(self) -> float:
        """Share of the workers' time in the loop not spent in runs:
        ``1 - run_s / (workers * loop_s)`` (scheduling, transfer, idle tail)."""
        if self.workers == 0 or self.loop_s <= 0.0:
            return 0.0
        return 1.0 - self.run_s / (self.workers * self.loop_s)


def run_sweep(
    tasks: Sequence[Any],
    store: RowStore,
    *,
    fn: Callable[[Any], dict[str, Any]] = closed_loop_row,
    scheduler: str | None = None,
    workers: int | None = None,
    connect_timeout: float = 10.0,
    progress: bool = True,
    title: str = "sweep",
    describe: Callable[[dict[str, Any]], str] | None = None,
    batch_size: int | None = None,
    prepare: Callable[[], None] | None = None,
    warm: Callable[[], object] | None = None,
    flush_s: float = 1.0,
    stop: Interrupt | None = None,
) -> SweepRun:
    """Run the tasks not yet in ``store`` on dask; see the module docstring.

    Parameters
    ----------
    tasks : sequence of SweepTask
        Every run of the study (their keys unique), in the order to submit them.
    store : RowStore
        Where the rows go and where done keys are found.
    fn : callable
        A picklable function task -> row, run on the workers (default
        :func:`~analysis.sweep.tasks.closed_loop_row`).
    scheduler, workers, connect_timeout
        The cluster (:func:`analysis.sweep.cluster.client`).
    progress : bool
        Draw a progress bar on stderr.
    title : str
        The bar's title.
    describe : callable, optional
        row -> the bar's status text.
    batch_size : int, optional
        Runs per dask task; default :func:`~analysis.sweep.tasks.batch_size_for`.
    prepare : callable, optional
        Called once the cluster is up, before the first write (so that an unreachable
        scheduler leaves nothing behind); at once when nothing has to run.
    warm : callable, optional
        Run once on every worker before the first batch (compiled kernels).
    flush_s : float
        Flush the store at least this often while rows arrive [s].
    stop : Interrupt, optional
        The caller's Ctrl-C handler; default one of the call's own.

    Raises
    ------
    ParameterError
        For bad cluster options (nothing is run).
    ClusterConnectionError
        When ``scheduler`` does not answer (nothing is run, nothing written).
    """
    check_cluster_options(scheduler, workers)
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("two tasks share a key")
    done = store.done_keys(set(keys))
    todo = [t for t in tasks if t.key not in done]
    run = SweepRun(n_tasks=len(tasks), n_skipped=len(done))
    own = stop is None
    stopper = Interrupt() if stop is None else stop
    if own:
        stopper.__enter__()
    try:
        if not todo:
            store.prepare()
            if prepare is not None:
                prepare()
            return run
        t_cluster = time.perf_counter()
        with client(scheduler, workers, connect_timeout) as (c, n_workers), \
                progress_bar(progress, title, len(tasks), len(done)) as bar:
            store.prepare()
            if prepare is not None:
                prepare()
            run.workers = n_workers
            run.cluster_s = time.perf_counter() - t_cluster
            if warm is not None and not stopper.hit:
                from .cluster import warm_workers

                run.warm_s = warm_workers(c, warm)
            size = batch_size or batch_size_for(len(todo), max(1, n_workers))
            run.batch_size = size
            groups = batches(todo, size)
            _collect(c, groups, fn, store, run, stopper, bar, describe, flush_s,
                     len(done))
            t_close = time.perf_counter()
        run.cluster_s += time.perf_counter() - t_close
    finally:
        store.flush()
        run.interrupted = stopper.hit
        if own:
            stopper.__exit__(None, None, None)
    return run


def _collect(c: Any, groups: list[Any], fn: Callable[[Any], dict[str, Any]],
             store: RowStore, run: SweepRun, stop: Interrupt,
             bar: Callable[[int, str], None] | None,
             describe: Callable[[dict[str, Any]], str] | None, flush_s: float,
             n_done: int) -> None:
    from distributed import as_completed

    t_loop = time.perf_counter()
    futures = [] if stop.hit else c.map(
        run_batch, groups, fn=fn, key=[f"sweep-{g.tasks[0].key}-{len(g.tasks)}"
                                       for g in groups], pure=False)
    sizes = {f.key: len(g.tasks) for f, g in zip(futures, groups, strict=True)}
    results = as_completed(futures)
    last_flush = time.perf_counter()
    while not stop.hit and not results.is_empty():
        if not results.has_ready():
            time.sleep(0.02)
            if time.perf_counter() - last_flush > flush_s:
                store.flush()
                last_flush = time.perf_counter()
            continue
        for fut in results.next_batch(block=False):
            try:
                out = fut.result()
            except Exception as exc:  # a worker died, a dask-level failure
                run.n_failed += sizes[fut.key]
                print(f"warning: a batch of {sizes[fut.key]} runs failed on the cluster: "
                      f"{exc!r}", file=sys.stderr)
                continue
            rows = out["rows"]
            store.write(rows)
            run.n_run += len(rows)
            run.batch_s += float(out["wall_s"])
            run.run_s += sum(float(r.get("task_wall_s") or 0.0) for r in rows)
            if bar is not None and rows:
                bar(n_done + run.n_run, describe(rows[-1]) if describe else "")
        if time.perf_counter() - last_flush > flush_s:
            store.flush()
            last_flush = time.perf_counter()
    if stop.hit:
        c.cancel(futures)
    store.flush()
    run.loop_s = time.perf_counter() - t_loop
