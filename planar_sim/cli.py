"""The ``qprover`` command line (typer). It lives in planar_sim, the closed-loop host, so
that the controller library never depends on the simulator."""

from __future__ import annotations

from pathlib import Path

import typer

app = typer.Typer(
    name="qprover",
    help="Model-based control of skid-steering rovers on soft soil: library, simulator, studies.",
    no_args_is_help=True,
    add_completion=False,
)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", help="Print the version and exit."),
) -> None:
    """qprover: model-based trajectory and traction control of skid-steering rovers."""
    if version:
        from importlib.metadata import version as _v

        typer.echo(f"qprover {_v('qprover')}")
        raise typer.Exit(0)


@app.command()
def soil(
    preset: str = typer.Option("paper-dry-sand", help="Soil preset name (see --list)."),
    out: Path | None = typer.Option(None, help="Write the soil figures (PNG) to this folder."),
    list_: bool = typer.Option(False, "--list", help="List the soil presets and exit."),
    normal_load: float | None = typer.Option(
        None, "--fn", help="Normal load per wheel [N]; default Eq. 21 for the paper's rover."
    ),
) -> None:
    """Print the derived contact quantities of a soil and draw its figures."""
    from . import soil_report

    raise typer.Exit(soil_report.main(preset=preset, out=out, list_presets=list_, fn=normal_load))


def main() -> None:  # pragma: no cover - console entry point
    app()
