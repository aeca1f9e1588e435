"""The jobs behind the command line: run, compare, list and show scenarios.

Each job returns an exit code, one rule for ``run`` and ``compare``:

====  ==================================================================================
code  meaning
====  ==================================================================================
0     every run reached the scenario's duration (``stable`` or not: see its metrics)
1     a run diverged: the plant left its sanity bounds (its partial log is written,
      flagged ``partial``; ``compare`` runs the other stacks)
2     invalid input (scenario, override, stack): nothing run, nothing written
130   interrupted with Ctrl-C: what finished is written, the interrupted run flagged
      ``partial`` with status ``interrupted``; ``compare`` skips the remaining stacks
====  ==================================================================================

Tables and the "wrote ..." lines go to stdout; errors, warnings, the progress bar and
the "compiling kernels" notice go to stderr (the progress bar only on a terminal).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console, Group
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table
from rich.text import Text

from qprover import control
from qprover.errors import QproverError

from .errors import SimulationError
from .runner import (
    ClosedLoop,
    RunResult,
    build_closed_loop,
    check_option_names,
    unused_tables,
    write_text_atomic,
)
from .scenario import (
    ScenarioError,
    StackOptionError,
    builtin_names,
    builtin_text,
    load_scenario,
)

__all__ = ["METRIC_COLUMNS", "compare_job", "metrics_table", "run_job", "scenarios_job",
           "show_job"]

#: Metrics shown in the metrics table: (key, header, format).
METRIC_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("status", "status", "{}"),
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
    ("torque_change_rms_Nm", "torque chatter [N m]", "{:.2f}"),
    ("allocation_time_us_median", "alloc med [us]", "{:.1f}"),
    ("fallback_count", "fallbacks", "{}"),
    ("mpc_fallback_count", "MPC fallbacks", "{}"),
    ("mpc_active_fraction", "MPC active", "{:.2f}"),
    ("realtime_factor", "x real time", "{:.1f}"),
)

#: Rows of :data:`METRIC_COLUMNS` shown only where a predictive stack is.
_PREDICTIVE_ONLY = ("mpc_fallback_count", "mpc_active_fraction")

#: Said while a kind of loop first runs in a process: numba compiles its kernels on a
#: fresh checkout and loads them from its cache afterwards (seconds rather than a minute).
COMPILING = "compiling kernels (or loading them from numba's cache)…"
_said: set[str] = set()  # messages already printed once to a non-terminal stderr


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


#: Short forms of the stack families in table heads (said in the caption).
FAMILY_ABBREVIATIONS = {"model-based": "mb", "adaptive": "ad", "predictive": "pr"}
#: Width budget of one table [characters]: an 80-column terminal.
TABLE_WIDTH = 80


def _short_names(stacks: Sequence[str]) -> tuple[list[str], list[str]]:
    """Column heads, ``model-based/qp`` -> ``mb/qp`` (unambiguous), and the legend of the
    abbreviations used."""
    out, used = [], []
    for s in stacks:
        family, sep, rest = s.partition("/")
        abbr = FAMILY_ABBREVIATIONS.get(family)
        if sep and abbr is not None:
            out.append(f"{abbr}/{rest}")
            if f"{abbr} = {family}" not in used:
                used.append(f"{abbr} = {family}")
        else:
            out.append(s)
    if len(set(out)) != len(out):  # an abbreviation would collide: keep the names
        return list(stacks), []
    return out, used


def metrics_table(title: str, rows: dict[str, dict[str, Any]]) -> Group:
    """Rich tables of :data:`METRIC_COLUMNS`: one row per metric, one column per stack.

    Stack families are abbreviated (``model-based/qp`` -> ``mb/qp``, said in the
    caption); the MPC fallbacks and the MPC's active share are shown where a predictive
    stack is. The stacks are
    split over as many tables as it takes for each to fit an 80-column terminal
    unclipped (:data:`TABLE_WIDTH`).
    """
    names, legend = _short_names(list(rows))
    records = list(rows.values())
    predictive = any(name.startswith("predictive") for name in rows)
    shown = [(key, head, fmt) for key, head, fmt in METRIC_COLUMNS
             if (key != "status" or any("status" in m for m in records))
             and (key not in _PREDICTIVE_ONLY or predictive)]
    label_width = max(len(head) for _, head, _ in shown) + 4
    cell_width = max(max(len(n) for n in names),
                     *(len(fmt.format(m[key])) for m in records for key, _, fmt in shown
                       if m.get(key) is not None)) + 3
    per_table = max(1, (TABLE_WIDTH - label_width) // cell_width)
    notes = list(legend)
    if any(_fused_allocation(name) for name in rows):
        notes.append("alloc med in mb/ad: the allocation's own time inside the fused "
                     "period, without the Python call that the others include")
    caption = "; ".join(notes) if notes else None
    tables = []
    for start in range(0, len(names), per_table):
        part = range(start, min(start + per_table, len(names)))
        table = Table(title=title if start == 0 else None)
        table.add_column("metric", style="bold", no_wrap=True)
        for j in part:
            table.add_column(names[j], justify="right", no_wrap=True, min_width=len(names[j]))
        for key, head, fmt in shown:
            cells = []
            for j in part:
                v = records[j].get(key)
                cells.append("-" if v is None else fmt.format(v))
            table.add_row(_escape(head), *cells)
        tables.append(table)
    # the notes under the last table, wrapped at the console's width rather than at the
    # last table's (which may be one stack wide)
    return Group(*tables, *([Text(caption, style="dim")] if caption else []))


def _fused_allocation(stack: str) -> bool:
    """Whether the stack's periods run fused (``qprover.control.period``), so that its
    allocation time is timed inside the kernel."""
    family, _, allocator = stack.partition("/")
    return family in ("model-based", "adaptive") and allocator in ("qp", "qp-exact", "pinv",
                                                                    "closed-form")


def _row(res: RunResult) -> dict[str, Any]:
    """A stack's record in the table and ``comparison.json``."""
    return {"status": res.status, "error": res.error, **res.metrics.to_dict(),
            "compile_time_s": res.compile_time_s}


def _load(err: Console, scenario: str, overrides: Sequence[str]) -> Any:
    try:
        return load_scenario(scenario, list(overrides))
    except ScenarioError as exc:
        err.print(f"[red]error:[/red] {_escape(str(exc))}", highlight=False, soft_wrap=True)
        return None


def _build(err: Console, sc: Any, stack: str | None) -> ClosedLoop | None:
    try:
        return build_closed_loop(sc, stack)
    except (ScenarioError, QproverError) as exc:
        _error(err, exc)
        return None


def _error(err: Console, exc: Exception) -> int:
    """Print a set-up error; the exit code of one (2)."""
    err.print(f"[red]error:[/red] {_escape(str(exc))}", highlight=False, soft_wrap=True)
    return 2


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text)


def _run_one(err: Console, loop: ClosedLoop, show_progress: bool) -> RunResult | int:
    """Run one built loop: its result, or an exit code (1 diverged at once, 130 Ctrl-C)."""
    stack = loop.stack
    compile_s = 0.0
    if loop.needs_warm_up():
        if show_progress and err.is_terminal:
            with err.status(COMPILING):
                compile_s = loop.warm_up()
        else:
            if show_progress and COMPILING not in _said:  # one line in a log, not one a stack
                _said.add(COMPILING)
                err.print(COMPILING, highlight=False)
            compile_s = loop.warm_up()
    with _progress(err, stack, show_progress and err.is_terminal) as cb:
        try:
            res = loop.run(progress=cb, warm_up=False)
        except SimulationError as exc:  # diverged before two control steps: no log
            err.print(f"[red]error:[/red] {stack}: {_escape(str(exc))}", highlight=False,
                      soft_wrap=True)
            return 1
    res.compile_time_s = compile_s
    if res.interrupted:
        err.print(f"[yellow]interrupted:[/yellow] {stack}: {res.error} (log kept, partial)",
                  highlight=False)
    elif res.error:
        err.print(f"[yellow]warning:[/yellow] {stack}: {_escape(res.error)} (log kept, partial)",
                  highlight=False, soft_wrap=True)
    return res


def _write_run(res: RunResult, out: Path, csv: bool, figures: bool) -> None:
    from .plots import save_run_figures

    res.save(out, csv=csv)
    if figures:
        save_run_figures(res, out)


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
    console, err = Console(), Console(stderr=True)
    sc = _load(err, scenario, overrides)
    if sc is None:
        return 2
    loop = _build(err, sc, stack)  # None: the scenario's own
    if loop is None:
        return 2
    for table in unused_tables(sc, loop.stack):
        err.print(f"note: {loop.stack} does not use the scenario's {table} (it is for "
                  "other stacks)", markup=False, highlight=False, soft_wrap=True)
    try:
        res = _run_one(err, loop, show_progress)
        if isinstance(res, int):
            return res
        _write_run(res, out, csv, figures and not res.interrupted)
    except KeyboardInterrupt:
        err.print("interrupted: nothing more written (every file written is whole)")
        return 130
    console.print(metrics_table(f"{sc.name}", {res.stack: _row(res)}))
    console.print(f"wrote {out}/ (metrics.json, log.{'csv' if csv else 'parquet'}, "
                  f"scenario.toml{', figures' if figures and not res.interrupted else ''})",
                  highlight=False)
    if res.interrupted:
        err.print(f"interrupted: {res.error}; the partial run is in {out}/ "
                  "(metrics.json: partial true, status interrupted)", highlight=False)
        return 130
    return 1 if res.partial else 0


def compare_job(
    scenario: str,
    stacks: Sequence[str] | None,
    overrides: Sequence[str],
    out: Path,
    csv: bool = False,
    figures: bool = True,
    show_progress: bool = True,
) -> int:
    """``qprover compare``: every stack (or the listed ones) on one scenario.

    Each stack's folder is written as soon as it has run. ``comparison.json`` holds
    ``{"scenario", "complete", "interrupted", "stacks": {stack: metrics}, "not_run",
    "failed_at_start", "not_applicable"}``; after a Ctrl-C it lists what finished and the
    interrupted stack (``partial``).

    Without ``stacks``, a stack that does not take some option the scenario sets
    (:class:`~planar_sim.scenario.StackOptionError`: another family's option, such as
    the baseline and ``low_speed``) is left out, said on stderr and listed in
    ``not_applicable`` with the options; when no stack takes them, or a listed stack
    does not, it is an error.
    """
    from .plots import save_comparison_figures

    console, err = Console(), Console(stderr=True)
    sc = _load(err, scenario, overrides)
    if sc is None:
        return 2
    names = list(stacks) if stacks else control.available()
    unknown = [s for s in names if s not in control.available()]
    if unknown:
        err.print(f"[red]error:[/red] unknown stack(s) {unknown}: expected some of "
                  f"{control.available()}", highlight=False, soft_wrap=True)
        return 2
    if not stacks:  # a misspelt option: said once, with what any of the stacks takes
        try:
            check_option_names(sc)
        except ScenarioError as exc:
            return _error(err, exc)
    loops = []
    refused: dict[str, StackOptionError] = {}
    for stack in names:  # every stack is built (validated) before anything runs
        try:
            loops.append(build_closed_loop(sc, stack))
        except StackOptionError as exc:
            if stacks:  # asked for by name: the scenario does not fit it
                return _error(err, exc)
            refused[stack] = exc
        except (ScenarioError, QproverError) as exc:
            return _error(err, exc)
    if not loops:  # no stack takes the options: a misspelt one, most likely
        return _error(err, next(iter(refused.values())))
    for stack, why in refused.items():
        err.print(f"note: {stack} not run: it does not take the scenario's option(s) "
                  f"{list(why.names)}", highlight=False, soft_wrap=True)
    names = [loop.stack for loop in loops]
    results: list[RunResult] = []
    failed: list[str] = []
    interrupted = False
    done: list[str] = []
    try:
        for loop in loops:
            res = _run_one(err, loop, show_progress)
            if isinstance(res, int):
                if res == 130:
                    interrupted = True
                    break
                failed.append(loop.stack)
                done.append(loop.stack)
                continue
            results.append(res)
            _write_run(res, out / res.stack.replace("/", "_"), csv,
                       figures and not res.interrupted)
            done.append(loop.stack)
            if res.interrupted:
                interrupted = True  # Ctrl-C: keep what ran, skip the remaining stacks
                break
    except KeyboardInterrupt:
        interrupted = True
    rows = {r.stack: _row(r) for r in results}
    not_run = [s for s in names if s not in done]
    record = {"scenario": sc.name, "complete": not interrupted and not not_run,
              "interrupted": interrupted, "stacks": rows, "not_run": not_run,
              "failed_at_start": failed,
              "not_applicable": {s: list(e.names) for s, e in refused.items()}}
    write_text_atomic(out / "comparison.json", json.dumps(record, indent=2) + "\n")
    if figures and results and not interrupted:
        save_comparison_figures(results, out)
    if rows:
        console.print(metrics_table(f"{sc.name}: comparison", rows))
    console.print(f"wrote {out}/ (comparison.json; one folder per stack"
                  f"{'; compare_*.png' if figures and results and not interrupted else ''})",
                  highlight=False)
    if interrupted:
        part = [r.stack for r in results if r.interrupted]
        err.print(f"interrupted: {len([r for r in results if not r.interrupted])} of "
                  f"{len(names)} stacks finished"
                  + (f", {part[0]} partial" if part else "")
                  + (f", not run: {', '.join(not_run)}" if not_run else "")
                  + "; comparison.json lists what ran (complete: false)", highlight=False)
        return 130
    if failed or any(r.partial for r in results):
        return 1
    return 0


def scenarios_job() -> int:
    """``qprover scenarios``: list the built-in scenarios."""
    console = Console()
    table = Table(title="Built-in scenarios")
    table.add_column("name", style="bold", no_wrap=True)
    table.add_column("description")
    for name in builtin_names():
        try:
            description = load_scenario(name).description
        except ScenarioError as exc:  # a broken built-in: say so, list the others
            description = f"(invalid: {exc})"
        table.add_row(name, description)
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
