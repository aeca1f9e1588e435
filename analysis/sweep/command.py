"""What the sweep studies' commands share: the options of a run
(:class:`SweepRunOptions`), the ``python -m`` argument parser, the exit-code rule
around a study run (``docs/user-guide.md``, *Exit codes*), and :class:`StudyCommand`,
which gives a study its ``main`` and ``cli_main`` from its run and report functions."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from planar_sim.scenario import ScenarioError
from qprover.errors import ParameterError

from .cluster import ClusterConnectionError, check_cluster_options

__all__ = ["StudyCommand", "SweepRunOptions", "study_argparser", "study_exit_code"]

R = TypeVar("R")


@dataclass(frozen=True)
class SweepRunOptions:
    """How a sweep study runs: its cluster, its progress display and its figures.

    The options that the stability map and the robustness study share, on the command
    line (``--scheduler``, ``--workers``, ``--no-progress``, ``--no-figures``,
    ``--connect-timeout``) and in their ``run_*`` and ``main`` functions.

    Attributes
    ----------
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running dask scheduler; default a new LocalCluster.
    workers : int, optional
        Workers of the LocalCluster; default the machine's cores (``os.cpu_count()``).
    progress : bool
        Show a progress bar.
    figures : bool
        Write the study's figures.
    connect_timeout : float
        Seconds to wait for ``scheduler`` [s].
    """

    scheduler: str | None = None
    workers: int | None = None
    progress: bool = True
    figures: bool = True
    connect_timeout: float = 10.0

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> SweepRunOptions:
        """The options of a command line parsed by :func:`study_argparser`."""
        return cls(scheduler=args.scheduler, workers=args.workers,
                   progress=not args.no_progress, figures=not args.no_figures,
                   connect_timeout=args.connect_timeout)

    def check(self, study: str) -> None:
        """Fail before anything runs: a bad ``scheduler`` or ``workers``, or no dask.

        Parameters
        ----------
        study : str
            The study, for the missing-extra message (``"the stability map"``).

        Raises
        ------
        ParameterError
            For an invalid ``scheduler`` / ``workers``
            (:func:`~analysis.sweep.cluster.check_cluster_options`).
        MissingExtraError
            Without dask and distributed (``qprover[sweep]``).
        """
        from qprover.extras import require_all

        check_cluster_options(self.scheduler, self.workers)
        require_all("sweep", study)


def study_argparser(prog: str, description: str, figures_help: str) -> argparse.ArgumentParser:
    """The parser of ``python -m <study> SPEC --out DIR [--scheduler ADDR] [--workers N]
    [--connect-timeout S] [--no-progress] [--no-figures]``."""
    ap = argparse.ArgumentParser(prog=prog, description=description)
    ap.add_argument("spec", help="SPEC TOML")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of a dask scheduler")
    ap.add_argument("--workers", type=int, default=None,
                    help="workers of the local cluster (default: the cores)")
    ap.add_argument("--connect-timeout", type=float, default=10.0,
                    help="seconds to wait for --scheduler")
    ap.add_argument("--no-progress", "-q", "--quiet", action="store_true",
                    help="no progress bar")
    ap.add_argument("--no-figures", action="store_true", help=figures_help)
    return ap


def study_exit_code(run_study: Callable[[], R], done: Callable[[R], tuple[int, int]],
                    report: Callable[[R], None]) -> int:
    """Run a study and return its command's exit code.

    2 for an invalid SPEC, sample or option, a missing extra or an unreachable scheduler
    (the message on stderr; nothing run, nothing written); 130 when a Ctrl-C stopped it
    (``done(run)`` gives the runs done and in all for the message; what finished is
    written); otherwise ``report(run)`` prints the outcome and the code is 0 when every
    run has a row, 1 when some are missing (a batch failed on the cluster).
    """
    from qprover.extras import MissingExtraError

    try:
        run: Any = run_study()
    except (ScenarioError, ParameterError, ClusterConnectionError, MissingExtraError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if run.interrupted:
        n, total = done(run)
        print(f"interrupted: {n} of {total} runs done, rerun the same command to resume",
              file=sys.stderr)
        return 130
    report(run)
    return 0 if run.complete else 1


@dataclass(frozen=True)
class StudyCommand(Generic[R]):
    """The command of a sweep study: ``main`` for the library and ``qprover analyze``,
    ``cli_main`` for ``python -m``.

    Attributes
    ----------
    prog, description, figures_help : str
        The ``python -m`` program name, its description and the help of ``--no-figures``.
    run : callable
        ``run(spec_path, out, options) -> R``, the study's ``run_*`` function; ``R`` has
        ``interrupted`` and ``complete``.
    done : callable
        ``done(run) -> (rows written, runs in all)``, for the Ctrl-C message.
    report : callable
        ``report(run)`` prints the outcome of a finished run.
    """

    prog: str
    description: str
    figures_help: str
    run: Callable[[str | Path, str | Path, SweepRunOptions], R]
    done: Callable[[R], tuple[int, int]]
    report: Callable[[R], None]

    def main(self, spec_path: str | Path, out: str | Path,
             options: SweepRunOptions = SweepRunOptions()) -> int:
        """Run the study on ``spec_path`` into ``out`` and print its outcome.

        Returns
        -------
        int
            0 when every run has a row; 1 when some are missing (a batch failed on the
            cluster: run it again to complete it); 2 for an invalid SPEC, sample or
            option, a missing extra, or an unreachable scheduler (nothing run, nothing
            written); 130 after a Ctrl-C (what finished is written; run it again to
            resume). See :func:`study_exit_code`.
        """
        return study_exit_code(lambda: self.run(spec_path, out, options), self.done,
                               self.report)

    def cli_main(self, argv: Sequence[str] | None = None) -> int:
        """``python -m <study> SPEC --out DIR [...]`` (:func:`study_argparser`)."""
        a = study_argparser(self.prog, self.description, self.figures_help).parse_args(argv)
        return self.main(a.spec, a.out, SweepRunOptions.from_args(a))
