"""``qprover soil``: a soil's derived contact quantities and its figures.

Data and drawing are kept apart: :func:`soil_curves` computes a :class:`SoilCurves`
object of arrays, and the ``plot_*`` functions take it and return a matplotlib figure.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray
from rich.console import Console
from rich.table import Table

from planar_sim.plots import finish_axes, save_figure
from qprover.errors import ParameterError
from qprover.terramechanics import (
    ContactModel,
    ContactPatch,
    get_preset,
    presets,
    slip_ratio,
)
from qprover.vehicle import VehicleParams

__all__ = [
    "SoilCurves",
    "main",
    "plot_drawbar_pull",
    "plot_inversion",
    "plot_slip_map",
    "plot_traction",
    "save_figure",
    "soil_curves",
]


@dataclass(frozen=True)
class SoilCurves:
    """Curves of one soil under one normal load, for plotting.

    Attributes
    ----------
    preset : str
        Soil name.
    patch : ContactPatch
        The contact at the load (sinkage, F_tmax, ...).
    slip : ndarray
        Slip grid s in [-1, 1].
    traction, drawbar_pull : ndarray
        F_t(s) and DP(s) = F_t(s) - R_r [N] on that grid (Eqs. 5 and 3).
    force_grid, slip_of_force : ndarray
        Requested F_t [N] over +-1.2 F_tmax and the slip the inversion returns.
    speed_grid : ndarray
        Speeds [m/s] for the slip map; ``slip_map[i, j] = s(v=speed_grid[j], Rw=speed_grid[i])``.
    """

    preset: str
    patch: ContactPatch
    slip: NDArray[np.float64]
    traction: NDArray[np.float64]
    drawbar_pull: NDArray[np.float64]
    force_grid: NDArray[np.float64]
    slip_of_force: NDArray[np.float64]
    speed_grid: NDArray[np.float64]
    slip_map: NDArray[np.float64]


def soil_curves(model: ContactModel, fn: float, name: str = "custom") -> SoilCurves:
    """Compute the curves of Figs. 3-4, the drawbar pull and the inversion for one load."""
    p = model.patch(fn)
    s = np.linspace(-1.0, 1.0, 401)
    ft = np.array([p.traction(x) for x in s])
    fgrid = np.linspace(-1.2 * p.F_tmax, 1.2 * p.F_tmax, 401)
    sf = np.array([p.slip_for_traction(f) for f in fgrid])
    g = np.linspace(-2.0, 2.0, 201)
    v, rw = np.meshgrid(g, g)
    return SoilCurves(
        preset=name,
        patch=p,
        slip=s,
        traction=ft,
        drawbar_pull=ft - p.R_r,
        force_grid=fgrid,
        slip_of_force=sf,
        speed_grid=g,
        slip_map=np.asarray(slip_ratio(v, rw)),
    )


def _curve_figure(
    x: NDArray[np.float64], y: NDArray[np.float64], color: str, label: str
) -> tuple[Figure, Axes]:
    """A 6 in x 4 in figure with one curve y(x) of a :class:`SoilCurves`."""
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(x, y, lw=2, color=color, label=label)
    return fig, ax


def _plus_minus(line: Callable[..., object], value: float) -> None:
    """Draw the dashed grey limits ``+-value`` with ``line`` (``ax.axhline`` or ``axvline``)."""
    for sign in (1, -1):
        line(sign * value, color="0.5", ls="--", lw=1)


def plot_traction(c: SoilCurves) -> Figure:
    """Fig. 4: traction force F_t against slip s."""
    fig, ax = _curve_figure(c.slip, c.traction, "C0", "$F_t(s)$ (Eq. 5, odd extension)")
    _plus_minus(ax.axhline, c.patch.F_tmax)
    ax.text(-0.95, c.patch.F_tmax * 0.9, f"$F_{{tmax}}$ = {c.patch.F_tmax:.1f} N", va="top")
    return finish_axes(
        fig, ax, legend="lower right", xlabel="slip rate s [-]",
        ylabel="traction force $F_t$ [N]",
        title=f"Traction force vs. slip ({c.preset}, $F_n$ = {c.patch.Fn:.1f} N)")


def plot_drawbar_pull(c: SoilCurves) -> Figure:
    """Drawbar pull DP = F_t - R_r against slip, forward travel (Eq. 3)."""
    fig, ax = _curve_figure(c.slip, c.drawbar_pull, "C1", "DP(s) = $F_t(s) - R_r$")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axhline(-c.patch.R_r, color="0.5", ls=":", lw=1, label=f"$-R_r$ = {-c.patch.R_r:.2f} N")
    return finish_axes(fig, ax, legend="lower right", xlabel="slip rate s [-]",
                       ylabel="drawbar pull DP [N]", title=f"Drawbar pull vs. slip ({c.preset})")


def plot_inversion(c: SoilCurves) -> Figure:
    """The force-to-slip inversion s*(F_t*) used by the traction controller."""
    fig, ax = _curve_figure(c.force_grid, c.slip_of_force, "C2", "$s^* = F_t^{-1}(F_t^*)$")
    _plus_minus(ax.axvline, c.patch.F_tmax)
    return finish_axes(
        fig, ax, legend="lower right", xlabel="requested traction $F_t^*$ [N]",
        ylabel="desired slip $s^*$ [-]",
        title=f"Force-to-slip inversion ({c.preset}); saturates at $\\pm F_{{tmax}}$")


def plot_slip_map(c: SoilCurves) -> Figure:
    """Fig. 3: slip rate as a function of v and R*omega (corrected Eq. 1)."""
    fig, ax = plt.subplots(figsize=(5.5, 4.6))
    g = c.speed_grid
    im = ax.pcolormesh(g, g, c.slip_map, cmap="RdBu_r", vmin=-1, vmax=1, shading="auto")
    ax.contour(g, g, c.slip_map, levels=[-0.8, -0.5, -0.2, 0.0, 0.2, 0.5, 0.8], colors="k",
               linewidths=0.6)
    fig.colorbar(im, ax=ax, label="slip rate s [-]")
    ax.set(xlabel="wheel-centre speed v [m/s]", ylabel="rim speed $R\\omega$ [m/s]",
           title="Slip rate s(v, $R\\omega$)", aspect="equal")
    fig.tight_layout()
    return fig


def _list_presets(console: Console) -> None:
    """Print one line per preset: name, parameters (SI) and source; never truncated."""
    head = (f"{'name':24s} {'n':>5s} {'k_c':>9s} {'k_phi':>9s} {'c[Pa]':>7s} "
            f"{'phi[deg]':>8s} {'K[m]':>7s}  source")
    console.print(head, soft_wrap=True, highlight=False, markup=False)
    for p in presets():
        s = p.soil
        line = (f"{p.name:24s} {s.n:5.3g} {s.k_c:9.4g} {s.k_phi:9.4g} {s.c:7.4g} "
                f"{math.degrees(s.phi):8.1f} {s.K:7.4g}  {p.source}")
        console.print(line, soft_wrap=True, highlight=False, markup=False)


def main(
    preset: str = "paper-dry-sand",
    out: Path | None = None,
    list_presets: bool = False,
    fn: float | None = None,
) -> int:
    """Run ``qprover soil``; return the exit code."""
    console = Console()
    if list_presets:
        _list_presets(console)
        return 0
    vehicle = VehicleParams.paper()
    try:
        model = ContactModel(get_preset(preset), vehicle.wheel)
        load = vehicle.normal_load if fn is None else fn
        p = model.patch(load)
    except ParameterError as exc:
        console.print(f"[red]error:[/red] {exc}")
        return 2
    t = Table(title=f"Contact of the paper's wheel (R = {vehicle.radius} m, w = {vehicle.width} m)"
                    f" on {preset}")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    t.add_column("unit")
    rows = [
        ("normal load F_n (Eq. 21)", p.Fn, "N"),
        ("sinkage z (Eq. 2)", p.z * 1e3, "mm"),
        ("contact length l", p.l * 1e3, "mm"),
        ("rolling resistance R_r (Eq. 4)", p.R_r, "N"),
        ("max shear force F_m (Eq. 5)", p.F_m, "N"),
        ("max traction F_tmax = F_t(1)", p.F_tmax, "N"),
        ("max drawbar pull DP_max = F_tmax - R_r", p.dp_max, "N"),
        ("lateral limit mu_ls F_n (Eq. 6)", p.mu_ls * p.Fn, "N"),
        ("4-wheel acceleration limit 4 DP_max / m", 4 * p.dp_max / vehicle.total_mass, "m/s^2"),
    ]
    for name, value, unit in rows:
        t.add_row(name, f"{value:.4g}", unit)
    console.print(t)
    if out is not None:
        curves = soil_curves(model, load, preset)
        written = [
            save_figure(plot_slip_map(curves), out / "fig3_slip_map.png"),
            save_figure(plot_traction(curves), out / "fig4_traction.png"),
            save_figure(plot_drawbar_pull(curves), out / "drawbar_pull.png"),
            save_figure(plot_inversion(curves), out / "force_to_slip.png"),
        ]
        for w in written:
            console.print(f"wrote {w}")
    return 0
