"""The ``qprover`` command line (typer). It lives in ``analysis``, above the controller
library and the simulator, so that neither depends on it."""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from pathlib import Path
from typing import Any

import typer

app = typer.Typer(
    name="qprover",
    help="Model-based control of skid-steering rovers on soft soil: library, simulator, studies.",
    no_args_is_help=True,
    add_completion=False,
)


def _print_version(value: bool) -> None:
    if value:
        from qprover import __version__

        typer.echo(f"qprover {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", help="Print the version and exit.",
                                 callback=_print_version, is_eager=True),
) -> None:
    """qprover: model-based trajectory and traction control of skid-steering rovers."""


def _out(out: str | None, command: str) -> Path:
    """Check ``--out`` before any work (exit 2 with a message); warn on others' files."""
    from .outdir import OutDirError, check_out_dir, foreign_files

    try:
        path = check_out_dir(out)
    except OutDirError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    for other, names in foreign_files(path, command).items():
        typer.echo(f"warning: --out {str(path)!r} holds files of `qprover {other}` "
                   f"({', '.join(names)}); they are kept, and this command's files are "
                   "written beside them", err=True)
    return path


_OUT_HELP = "Output folder."
_QUIET_HELP = "No progress display."
_NO_PROGRESS = typer.Option(False, "--no-progress", "--quiet", "-q", help=_QUIET_HELP)


@app.command()
def soil(
    preset: str = typer.Option("paper-dry-sand", help="Soil preset name (see --list)."),
    out: str | None = typer.Option(None, help="Write the soil figures (PNG) to this folder."),
    list_: bool = typer.Option(False, "--list", help="List the soil presets and exit."),
    normal_load: float | None = typer.Option(
        None, "--fn", help="Normal load per wheel [N]; default Eq. 21 for the paper's rover."
    ),
) -> None:
    """Print the derived contact quantities of a soil and draw its figures."""
    outp = _out(out, "soil") if out is not None and not list_ else None
    from . import soil_report

    raise typer.Exit(soil_report.main(preset=preset, out=outp, list_presets=list_,
                                      fn=normal_load))


def main() -> None:  # pragma: no cover - console entry point
    app()


_SET_HELP = "Override a scenario key: key.path=value (TOML value). Repeatable."

# The parameters that several commands share (one typer declaration each).
_SCENARIO = typer.Argument(..., help="Built-in scenario name or path to a TOML file.")
_SET = typer.Option([], "--set", help=_SET_HELP)
_OUT = typer.Option(..., "--out", "-o", help=_OUT_HELP)
_CSV = typer.Option(False, "--csv", help="Write log.csv instead of log.parquet.")
_NO_FIGURES = typer.Option(False, "--no-figures", help="Skip the figures.")
_QUIET = typer.Option(False, "--quiet", "-q", help="No progress bar.")


def _scenario_job_command(name: str, summary: str, stacks: Any, job: str,
                          stacks_of: Callable[[str | None], Any]) -> None:
    """Declare ``qprover NAME SCENARIO [stack option] [--set ...] --out DIR [...]``.

    ``run`` and ``compare`` take the same options and run the same way: check ``--out``,
    then ``planar_sim.jobs.<job>(scenario, stacks_of(option), overrides, out, csv=...,
    figures=..., show_progress=...)``, whose exit code is the command's.

    Parameters
    ----------
    name, summary : str
        The command's name and help text.
    stacks : typer option
        The stack option (``--controller`` or ``--controllers``).
    job : str
        The function of :mod:`planar_sim.jobs` (imported when the command runs).
    stacks_of : callable
        The option's text to what ``job`` takes.
    """

    def command(
        scenario: str = _SCENARIO,
        stack: str | None = stacks,
        set_: list[str] = _SET,
        out: str = _OUT,
        csv: bool = _CSV,
        no_figures: bool = _NO_FIGURES,
        quiet: bool = _QUIET,
    ) -> None:
        outp = _out(out, name)
        run_job = getattr(import_module("planar_sim.jobs"), job)
        raise typer.Exit(run_job(scenario, stacks_of(stack), set_, outp, csv=csv,
                                 figures=not no_figures, show_progress=not quiet))

    command.__doc__ = summary
    app.command(name)(command)


_scenario_job_command(
    "run", "Run one controller stack on a scenario: log, metrics and figures.",
    typer.Option(None, "--controller", "-c",
                 help="Stack (default: the scenario's): baseline, model-based/<allocator>, "
                      "adaptive/<allocator> or predictive/<allocator>, e.g. model-based/qp; "
                      "an unknown name lists them all."),
    "run_job", lambda text: text)
_scenario_job_command(
    "compare",
    "Run several stacks on one scenario: a metrics table, comparison.json, overlays.",
    typer.Option(None, "--controllers",
                 help="Comma-separated stacks (default: every stack)."),
    "compare_job",
    lambda text: [s.strip() for s in text.split(",") if s.strip()] if text else None)


@app.command()
def scenarios() -> None:
    """List the built-in scenarios."""
    from planar_sim.jobs import scenarios_job

    raise typer.Exit(scenarios_job())


scenario_app = typer.Typer(help="Inspect built-in scenarios.", no_args_is_help=True)
app.add_typer(scenario_app, name="scenario")


@scenario_app.command("show")
def scenario_show(name: str = typer.Argument(..., help="Built-in scenario name.")) -> None:
    """Print a built-in scenario's TOML (copy it, edit it, run it)."""
    from planar_sim.jobs import show_job

    raise typer.Exit(show_job(name))


analyze_app = typer.Typer(
    help="The studies: stability (the slip loop, closed-loop maps), the Wong-Reece plant, "
         "estimation, robustness and the predictive stack.",
    no_args_is_help=True)
app.add_typer(analyze_app, name="analyze")


@analyze_app.command("slip-loop")
def analyze_slip_loop(
    soil: str = typer.Option("paper-dry-sand", help="Soil preset of the linearised loop."),
    rate_hz: float = typer.Option(1000.0, help="Control rate of the sample-and-hold [Hz]."),
    out: str = _OUT,
    no_figures: bool = typer.Option(False, "--no-figures", help="Only margins.json."),
    no_progress: bool = _NO_PROGRESS,
) -> None:
    """Margins of the slip PI (Table I and Fig. 10 gains), loop-shaped gains, figures."""
    outp = _out(out, "analyze slip-loop")
    from qprover.errors import ParameterError
    from qprover.terramechanics import get_preset

    from .progress import progress_steps
    from .slip_loop_study import write_slip_loop_study

    try:
        get_preset(soil)  # a bad soil fails before the progress display
        with progress_steps("slip-loop study", enabled=not no_progress) as step:
            study, files = write_slip_loop_study(outp, soil=soil, rate_hz=rate_hz,
                                                 figures=not no_figures, progress=step)
    except ParameterError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    typer.echo(study.summary())
    typer.echo(f"wrote {len(files)} files to {out}/ (margins.json, loopshaped.json, ...)")


@app.command()
def regress(
    update: bool = typer.Option(False, "--update", help="Rewrite the golden metrics."),
    golden: Path | None = typer.Option(
        None, help="Golden file (default: the one shipped with planar_sim)."),
) -> None:
    """Check tracking metrics against the golden file (or rewrite it with --update)."""
    from planar_sim.regression import regress_job

    raise typer.Exit(regress_job(update, golden))


# The options of the dask studies (stability map, robustness), declared once.
_OUT_RESUMABLE = typer.Option(..., "--out", "-o", help="Output folder (resumable).")
_SCHEDULER = typer.Option(
    None, "--scheduler", help="Address of a running dask scheduler, e.g. tcp://HOST:PORT "
                              "(default: a LocalCluster sized to the machine's cores).")
_CONNECT_TIMEOUT = typer.Option(10.0, "--connect-timeout", min=0.1, max=3600.0,
                                help="Seconds to wait for --scheduler before giving up.")
_WORKERS = typer.Option(None, "--workers", help="Workers of the LocalCluster.")


def _sweep_study_command(name: str, module: str, summary: str, spec_help: str,
                         figures_help: str) -> None:
    """Declare ``qprover analyze NAME SPEC --out DIR [...]``, a dask study.

    Both studies take the same options and run the same way: check ``--out``, then
    ``analysis.<module>.main(spec, out, options)`` with one
    :class:`~analysis.sweep.SweepRunOptions`, whose exit code is the command's.

    Parameters
    ----------
    name : str
        The command's name under ``qprover analyze``.
    module : str
        The study's module in ``analysis`` (imported when the command runs).
    summary : str
        The command's help text.
    spec_help, figures_help : str
        The help of ``SPEC`` and of ``--no-figures``.
    """

    def command(
        spec: Path = typer.Argument(..., help=spec_help),
        out: str = _OUT_RESUMABLE,
        scheduler: str | None = _SCHEDULER,
        connect_timeout: float = _CONNECT_TIMEOUT,
        workers: int | None = _WORKERS,
        no_progress: bool = _NO_PROGRESS,
        no_figures: bool = typer.Option(False, "--no-figures", help=figures_help),
    ) -> None:
        outp = _out(out, f"analyze {name}")
        from .sweep import SweepRunOptions

        study_main: Callable[[Path, Path, SweepRunOptions], int] = import_module(
            f".{module}", __package__).main
        options = SweepRunOptions(scheduler=scheduler, workers=workers,
                                  progress=not no_progress, figures=not no_figures,
                                  connect_timeout=connect_timeout)
        raise typer.Exit(study_main(spec, outp, options))

    command.__doc__ = summary
    analyze_app.command(name)(command)


_sweep_study_command(
    "stability-map", "stability_map",
    "Closed-loop stability over (cruise speed, minimum radius) per soil and stack, on dask.",
    "SPEC.toml: grid, soils, stacks, base scenario.", "Skip the heat maps.")
_sweep_study_command(
    "robustness", "robustness",
    "Monte Carlo robustness of the stacks to uncertain soil/vehicle keys, on dask.",
    "SPEC.toml: base, stacks, samples, sampler, [parameters] (docs/robustness.md).",
    "Skip the figures.")


@analyze_app.command("fig10")
def analyze_fig10(
    out: str = _OUT,
    soil: str = typer.Option("paper-dry-sand", help="Soil preset."),
    no_figures: bool = typer.Option(False, "--no-figures", help="Skip the figure."),
    no_progress: bool = _NO_PROGRESS,
) -> None:
    """Fig. 10: one-wheel slip step response from rest (s* = 0.8, Kp = Ki = 100)."""
    outp = _out(out, "analyze fig10")
    from . import fig10
    from .progress import progress_steps

    with progress_steps("Fig. 10 study", enabled=not no_progress) as step:
        code = fig10.main(outp, soil=soil, figures=not no_figures, progress=step)
    raise typer.Exit(code)


# The studies whose module parses its own arguments (also run as ``python -m
# analysis.<module>``): subcommand -> (module, its entry point ``f(argv) -> int``, help).
# Their options and --help are the module's own; their parsers (``study_cli.study_parser``)
# name the program ``qprover analyze <subcommand>``, which `_argv_study` sets.
_ARGV_STUDIES = {
    "wong-reece-curves": ("wong_reece_curves", "main", "Wong-Reece against the paper's "
                          "model: DP, T and sinkage on three soils, convergence, limits."),
    "wong-reece-published": ("wong_reece_published", "main", "Wong-Reece against a "
                             "published single-wheel curve (Ding et al. 2011, Fig. 9)."),
    "wong-reece-mismatch": ("wong_reece_mismatch", "cli", "Where the stacks' soil model is "
                            "wrong on the Wong-Reece plant (slip, sinkage, lateral)."),
    "wong-reece-estimation": ("wong_reece_estimation", "cli", "The soil estimator and the "
                              "adaptive stack on the Wong-Reece plant."),
    "envelope": ("envelope", "main", "The predictive stack against the physically "
                 "achievable envelope of the bend."),
    "estimation": ("estimation_study", "main", "The soil estimator: identifiability and "
                   "the figures of docs/estimation.md."),
    "sensitivity": ("sensitivity", "cli", "The 48-gain-set sensitivity of the paper's "
                    "claim (and its other studies) on the bend."),
    "loopshaped-vs-table1": ("loopshaped_vs_table1", "cli", "Loop-shaped slip gains "
                             "against Table I in closed loop."),
    "predictive-spread": ("predictive_spread", "cli", "How far each stack's metrics move "
                          "when the start moves sideways by 1e-12 or 1e-9 m."),
    "stall-guard": ("stall_guard", "cli", "The predictive stacks' stall guard: how often "
                    "it switches, per release speed, and the plan at its bounds."),
    "stall-recovery": ("stall_recovery", "cli", "The stall recovery, switched or mixed "
                       "over a band: how often it acts and what the torques do."),
    "map-cell": ("map_cell", "cli", "One grid point of a stability map as a scenario "
                 "TOML (to run, nudge or study alone)."),
    "plan-hold": ("plan_hold", "cli", "The predictive stacks' reading of the plan between "
                  "solves: the wrench's jumps and the torques, per hold."),
}


def _argv_study(name: str, module: str, entry: str,
                doc: str) -> Callable[[typer.Context], None]:
    """The command ``qprover analyze NAME [ARGS...]``: ``analysis.<module>.<entry>(ARGS)``.

    Parameters
    ----------
    name : str
        The subcommand; the study's usage and error lines name ``qprover analyze NAME``.
    module, entry : str
        The study's module in ``analysis`` and its entry point (imported when the command
        runs).
    doc : str
        The command's line in ``qprover analyze --help``.
    """

    def command(ctx: typer.Context) -> None:
        from .study_cli import command_name

        study_main = getattr(import_module(f"analysis.{module}"), entry)
        with command_name(f"qprover analyze {name}"):
            code = study_main(list(ctx.args))
        raise typer.Exit(int(code or 0))

    command.__doc__ = doc
    return command


for _name, (_module, _entry, _doc) in _ARGV_STUDIES.items():
    analyze_app.command(
        _name, add_help_option=False,
        context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    )(_argv_study(_name, _module, _entry, _doc))
