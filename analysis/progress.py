"""Progress of a long study on the terminal (rich, on stderr), or nothing.

A study reports ``progress(step, done, total)`` before each of its steps;
:func:`progress_steps` turns that into a rich progress bar, so that a command working
longer than a couple of seconds is never silent (``--no-progress`` / ``-q`` turns it off).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["Progress", "progress_steps"]

Progress = Callable[[str, int, int], None]


@contextmanager
def progress_steps(title: str, *, enabled: bool = True) -> Iterator[Progress | None]:
    """Yield a ``progress(step, done, total)`` callback drawing a bar, or None."""
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        TextColumn,
        TimeElapsedColumn,
    )
    from rich.progress import Progress as RichProgress

    console = Console(stderr=True)
    with RichProgress(TextColumn(f"[bold]{title}"), BarColumn(), MofNCompleteColumn(),
                      TimeElapsedColumn(), TextColumn("{task.fields[step]}"),
                      console=console, transient=False) as prog:
        task = prog.add_task(title, total=None, step="")
        totals: dict[str, int] = {}

        def update(step: str, done: int, total: int) -> None:
            # a study may run in phases, each with its own total: stack them
            phase = step.split(" ", 1)[0] if step.startswith("figure") else "compute"
            totals[phase] = total
            offset = 0 if phase == "compute" else totals.get("compute", 0)
            prog.update(task, total=sum(totals.values()), completed=offset + done, step=step)

        yield update
