"""The jobs behind the command line: run, compare, list and show scenarios.

Each job returns an exit code: 0 on success, 2 for invalid input (nothing written),
1 when a run diverged (its partial log is still written, flagged ``partial``), 130 when
it was interrupted with Ctrl-C (what ran is written, flagged ``partial``; ``compare``
skips the remaining stacks).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from qprover import control
from qprover.errors import QproverError

from .errors import SimulationError
from .runner import RunResult, build_closed_loop, write_atomic
from .scenario import ScenarioError, builtin_names, builtin_text, load_scenario

__all__ = ["METRIC_COLUMNS", "compare_job", "metrics_table", "run_job", "scenarios_job",
           "show_job"]

#: Metrics shown in the comparison table: (key, header, format).
METRIC_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("stable", "stable", "{}"),
    ("diverged_at_s", "fails at [s]", "{:.2f}"),
    ("recovered", "recovered", "{}"),
    ("rms_cross_track_m", "rms d [m]", "{:.3f}"),
    ("max_cross_track_m", "max d [m]", "{:.3f}"),
    ("rms_heading_error_rad", "rms e_psi [rad]", "{:.3f}"),
    ("final_position_error_m", "final err [m]", "{:.2f}"),
    ("slip_saturated_fraction", "|s|>=0.95", "{:.2f}"),
    ("negative_speed_time_s", "v<0 [s]", "{:.2f}"),
    ("energy_J", "energy [J]", "{:.0f}"),
    ("allocation_time_us_median", "alloc med [us]", "{:.1f}"),
    ("fallback_count", "fallbacks", "{}"),
    ("realtime_factor", "x real time", "{:.1f}"),
)


@contextmanager
def _progress(console: Console, label: str, enabled: bool) -> Iterator[Callable[[float, float],
                                                                              None] | None]:
    if not enabled:
        yield None
        return
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                  TextColumn("{task.completed:.2f}/{task.total:.2f} s simulated"),
                  TimeRemainingColumn(), console=console, transient=True) as prog:
        task = prog.add_task(label, total=1.0)

        def update(t: float, total: float) -> None:
            prog.update(task, completed=t, total=total)

        yield update


def metrics_table(title: str, rows: dict[str, dict[str, Any]]) -> Table:
    """A rich table of :data:`METRIC_COLUMNS`: one row per metric, one column per stack."""
    table = Table(title=title)
    table.add_column("metric", style="bold", no_wrap=True)
    for stack in rows:
        table.add_column(stack, justify="right")
    for key, head, fmt in METRIC_COLUMNS:
        cells = []
        for m in rows.values():
            v = m.get(key)
            cells.append("-" if v is None else fmt.format(v))
        table.add_row(head, *cells)
    return table


def _load(console: Console, scenario: str, overrides: Sequence[str]) -> Any:
    try:
        return load_scenario(scenario, list(overrides))
    except ScenarioError as exc:
        console.print(f"[red]error:[/red] {exc}", highlight=False)
        return None


def _run_one(console: Console, sc: Any, stack: str, show_progress: bool) -> RunResult | None:
    try:
        loop = build_closed_loop(sc, stack)
    except (ScenarioError, QproverError) as exc:
        console.print(f"[red]error:[/red] {exc}", highlight=False)
        return None
    with _progress(console, stack, show_progress) as cb:
        try:
            res = loop.run(progress=cb)
        except SimulationError as exc:  # diverged before two control steps: no log
            console.print(f"[red]error:[/red] {stack}: {exc}", highlight=False)
            return None
    if res.error:
        console.print(f"[yellow]warning:[/yellow] {stack}: {res.error} (log kept, partial)")
    return res


def run_job(
    scenario: str,
    stack: str | None,
    overrides: Sequence[str],
    out: Path,
    csv: bool = False,
    figures: bool = True,
    show_progress: bool = True,
) -> int:
    """``qprover run``: one stack on one scenario; writes the log, metrics and figures."""
    from .plots import save_run_figures

    console = Console()
    sc = _load(console, scenario, overrides)
    if sc is None:
        return 2
    res = _run_one(console, sc, stack or sc.controller.stack, show_progress)
    if res is None:
        return 2
    res.save(out, csv=csv)
    if figures:
        save_run_figures(res, out)
    console.print(metrics_table(f"{sc.name}", {res.stack: res.metrics.to_dict()}))
    console.print(f"wrote {out}/ (metrics.json, log.{'csv' if csv else 'parquet'}, "
                  f"scenario.toml{', figures' if figures else ''})")
    if _interrupted(res):
        return 130
    return 1 if res.partial else 0


def _interrupted(res: RunResult) -> bool:
    return res.error is not None and res.error.startswith("interrupted")


def compare_job(
    scenario: str,
    stacks: Sequence[str] | None,
    overrides: Sequence[str],
    out: Path,
    csv: bool = False,
    figures: bool = True,
    show_progress: bool = True,
) -> int:
    """``qprover compare``: every stack (or the listed ones) on one scenario."""
    from .plots import save_comparison_figures, save_run_figures

    console = Console()
    sc = _load(console, scenario, overrides)
    if sc is None:
        return 2
    names = list(stacks) if stacks else control.available()
    unknown = [s for s in names if s not in control.available()]
    if unknown:
        console.print(f"[red]error:[/red] unknown stack(s) {unknown}: expected some of "
                      f"{control.available()}")
        return 2
    results: list[RunResult] = []
    interrupted = False
    for stack in names:
        res = _run_one(console, sc, stack, show_progress)
        if res is None:
            return 2
        results.append(res)
        if _interrupted(res):
            interrupted = True  # Ctrl-C: keep what ran, skip the remaining stacks
            break
    rows = {r.stack: r.metrics.to_dict() for r in results}
    for r in results:
        sub = out / r.stack.replace("/", "_")
        r.save(sub, csv=csv)
        if figures:
            save_run_figures(r, sub)
    write_atomic(out / "comparison.json",
                 lambda p: p.write_text(json.dumps(rows, indent=2) + "\n"))
    if figures:
        save_comparison_figures(results, out)
    console.print(metrics_table(f"{sc.name}: comparison", rows))
    console.print(f"figures and logs in {out}/ (compare_*.png; one folder per stack)")
    return 130 if interrupted else 0


def scenarios_job() -> int:
    """``qprover scenarios``: list the built-in scenarios."""
    console = Console()
    table = Table(title="Built-in scenarios")
    table.add_column("name", style="bold", no_wrap=True)
    table.add_column("description")
    for name in builtin_names():
        sc = load_scenario(name)
        table.add_row(name, sc.description)
    console.print(table)
    return 0


def show_job(name: str) -> int:
    """``qprover scenario show NAME``: print a built-in scenario's TOML."""
    try:
        text = builtin_text(name)
    except ScenarioError as exc:
        Console(stderr=True).print(f"[red]error:[/red] {exc}")
        return 2
    print(text, end="")
    return 0
