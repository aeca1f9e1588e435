"""The dask cluster of a sweep: a LocalCluster by default, or an existing scheduler.

:func:`client` yields a :class:`distributed.Client` and its number of workers. With
``scheduler=None`` it starts a :class:`distributed.LocalCluster` on 127.0.0.1 with
``workers`` single-threaded worker processes (default: the machine's cores), without a
dashboard, whose processes ignore SIGINT (a Ctrl-C reaches the client alone, which
stops them quietly). With ``scheduler="tcp://HOST:PORT"`` it connects to a running
scheduler within ``connect_timeout`` seconds, or raises
:class:`ClusterConnectionError` (nothing is run).

The LocalCluster's workers run without dask's statistical profiler
(:data:`WORKER_CONFIG`): it samples the running task's stack every 10 ms, from a second
thread that takes the GIL, for a dashboard that the sweep does not start (its cost is
measured in ``docs/results.md``). Workers of an external scheduler are configured by
whoever starts them (``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False`` does the
same).
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from qprover.errors import ParameterError, QproverError

__all__ = [
    "WORKER_CONFIG",
    "ClusterConnectionError",
    "check_cluster_options",
    "client",
    "connect",
    "warm_workers",
    "workers_ignore_sigint",
]


#: dask settings of the LocalCluster's workers: no statistical profiler (see above).
WORKER_CONFIG: dict[str, Any] = {"distributed.worker.profile.enabled": False}


class ClusterConnectionError(QproverError, ConnectionError):
    """The dask scheduler given by ``scheduler`` could not be reached (nothing was run)."""


def check_cluster_options(scheduler: str | None, workers: int | None) -> None:
    """Reject a malformed ``scheduler`` address, ``workers`` < 1, or both together.

    Raises
    ------
    ParameterError
        Naming the option and the value.
    """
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


def connect(scheduler: str, timeout: float) -> Any:
    """A Client of ``scheduler``, or :class:`ClusterConnectionError` after ``timeout`` s.

    Parameters
    ----------
    scheduler : str
        ``tcp://HOST:PORT``.
    timeout : float
        Seconds to wait for the scheduler [s].
    """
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
def workers_ignore_sigint() -> Iterator[None]:
    """Start worker processes with SIGINT ignored (Python keeps an inherited SIG_IGN).

    A Ctrl-C then reaches the client alone, which stops the workers quietly. (A Ctrl-C
    in the second or so while they start is ignored; the next one stops the sweep.)
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def client(scheduler: str | None, workers: int | None,
           connect_timeout: float = 10.0) -> Iterator[tuple[Any, int]]:
    """Yield ``(client, n_workers)`` of a new LocalCluster or of ``scheduler``.

    Parameters
    ----------
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running scheduler; default a new LocalCluster.
    workers : int, optional
        Worker processes of the LocalCluster; default ``os.cpu_count()``.
    connect_timeout : float
        Seconds to wait for ``scheduler`` [s].

    Raises
    ------
    ParameterError
        For bad options (:func:`check_cluster_options`).
    ClusterConnectionError
        When ``scheduler`` does not answer.
    """
    from distributed import Client, LocalCluster

    check_cluster_options(scheduler, workers)
    if scheduler is not None:
        with connect(scheduler, connect_timeout) as c:
            n = len(c.scheduler_info().get("workers", {}))
            yield c, n
        return
    import dask

    n = (os.cpu_count() or 1) if workers is None else workers
    with dask.config.set(WORKER_CONFIG), workers_ignore_sigint():  # while the workers start
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1",
                               silence_logs=logging.CRITICAL)
    with cluster, Client(cluster) as c:
        yield c, n


def warm_workers(c: Any, warm: Callable[[], object]) -> float:
    """Run ``warm`` once on every worker (load the compiled kernels); return the seconds.

    Parameters
    ----------
    c : distributed.Client
        The sweep's client.
    warm : callable
        A picklable function of no argument (a module-level function or a partial).
    """
    import time

    t0 = time.perf_counter()
    c.run(warm)
    return time.perf_counter() - t0
