"""Figures of closed-loop runs, in the style of the paper's Section IV.

Each function takes :class:`~planar_sim.runner.RunResult` objects (data) and returns a
matplotlib figure (drawing); :func:`save_run_figures` and
:func:`save_comparison_figures` write them atomically as PNG.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from qprover.metrics import StabilityCriterion

from .runner import RunResult, build_vehicle, write_atomic

__all__ = [
    "plot_allocation",
    "plot_cross_track",
    "plot_heading",
    "plot_slips",
    "plot_speed",
    "plot_torques",
    "plot_trace",
    "save_comparison_figures",
    "save_run_figures",
]

def save_figure(fig: Figure, path: Path, *, dpi: float = 120) -> Path:
    """Write a figure atomically (temporary file, then rename; mode per the umask) at
    ``dpi``, in the format of ``path``'s suffix (default PNG), and close it."""
    fmt = path.suffix.lstrip(".") or "png"
    try:
        return write_atomic(path, lambda p: fig.savefig(p, dpi=dpi, format=fmt))
    finally:
        plt.close(fig)


def finish_axes(fig: Figure, ax: Axes, *, legend: str = "best", fontsize: float | None = None,
                **props: object) -> Figure:
    """Finish a one-axes figure: ``ax.set(**props)``, a light grid, the legend, the layout.

    Parameters
    ----------
    fig, ax : Figure, Axes
        The figure and its axes.
    legend : str
        Location of the legend (matplotlib ``loc``).
    fontsize : float, optional
        Font size of the legend [pt] (matplotlib's default if None).
    **props
        Axes properties (``xlabel``, ``ylabel``, ``title``, ``aspect``, ...).

    Returns
    -------
    Figure
        ``fig``.
    """
    ax.set(**props)
    ax.grid(True, alpha=0.3)
    ax.legend(loc=cast(Any, legend), fontsize=fontsize)  # matplotlib types loc as a Literal
    fig.tight_layout()
    return fig


def _finish_wheel_panels(fig: Figure, axes: Sequence[Axes], title: str) -> Figure:
    """Finish a four-panel figure of the wheels: legend and title on top, time below."""
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig


_WHEEL_NAMES = ("1 rear right", "2 front right", "3 front left", "4 rear left")


def _mark_failure(ax: Axes, r: RunResult, color: str = "r") -> None:
    t = r.metrics.diverged_at_s
    if t is not None:
        ax.axvline(t, color=color, ls=":", lw=1)


def _label(r: RunResult) -> str:
    m = r.metrics
    verdict = "stable" if m.stable else f"unstable at {m.diverged_at_s:.2f} s"
    return f"{r.stack} ({verdict})"


def plot_trace(results: Sequence[RunResult], title: str | None = None) -> Figure:
    """Trace of G against the reference path (Figs. 12 and 16)."""
    fig, ax = plt.subplots(figsize=(6.5, 6))
    r0 = results[0]
    ax.plot(r0["ref_x"], r0["ref_y"], "k--", lw=1.2, label="reference")
    for i, r in enumerate(results):
        ax.plot(r["x"], r["y"], color=f"C{i}", lw=1.6, label=_label(r))
        ax.plot(r["x"][-1], r["y"][-1], "o", color=f"C{i}", ms=4)
    return finish_axes(fig, ax, fontsize=8, xlabel="x [m]", ylabel="y [m]", aspect="equal",
                       title=title or f"Trace of the rover: {r0.scenario.name}")


def plot_heading(results: Sequence[RunResult]) -> Figure:
    """Heading against the desired heading (Figs. 13 and 17)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    r0 = results[0]
    ax.plot(r0["t"], np.degrees(r0["ref_psi"]), "k--", lw=1.2, label=r"reference $\psi^*$")
    for i, r in enumerate(results):
        ax.plot(r["t"], np.degrees(r["psi"]), color=f"C{i}", lw=1.5, label=_label(r))
        if "ctrl_psi_tilde" in r.columns and len(results) == 1:
            ax.plot(r["t"], np.degrees(np.unwrap(r["ctrl_psi_tilde"])), color=f"C{i}",
                    ls=":", lw=1, label=r"desired $\tilde\psi$ (Eq. 10)")
        _mark_failure(ax, r, f"C{i}")
    return finish_axes(fig, ax, fontsize=8, xlabel="t [s]", ylabel="heading [deg]",
                       title="Rover direction and desired heading")


def plot_speed(results: Sequence[RunResult]) -> Figure:
    """Forward speed against the reference speed (Figs. 14 and 18)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    r0 = results[0]
    ax.plot(r0["t"], r0["ref_v"], "k--", lw=1.2, label="reference $v^*$")
    for i, r in enumerate(results):
        ax.plot(r["t"], r["vx"], color=f"C{i}", lw=1.5, label=_label(r))
        _mark_failure(ax, r, f"C{i}")
    ax.axhline(0.0, color="k", lw=0.6)
    return finish_axes(fig, ax, fontsize=8, xlabel="t [s]", ylabel="forward speed $v_x$ [m/s]",
                       title="Rover velocity")


def plot_cross_track(results: Sequence[RunResult]) -> Figure:
    """Signed cross-track error d against time, with the 1 m stability corridor."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, r in enumerate(results):
        ax.plot(r["t"], r["cross_track"], color=f"C{i}", lw=1.5, label=_label(r))
        _mark_failure(ax, r, f"C{i}")
    lim = StabilityCriterion().max_cross_track_m
    ax.axhspan(-lim, lim, color="0.9", zorder=0)
    return finish_axes(fig, ax, fontsize=8, xlabel="t [s]",
                       ylabel="cross-track error d [m] (> 0 left)", title="Distance to the path")


def plot_slips(r: RunResult) -> Figure:
    """Slip rates and desired slips of the four wheels (Fig. 15)."""
    fig, axes = plt.subplots(4, 1, figsize=(7, 7.5), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(r["t"], r[f"slip_{i + 1}"], color="C0", lw=1.2, label="slip s")
        key = f"ctrl_s_ref_{i + 1}"
        if key in r.columns and np.isfinite(r[key]).any():
            ax.plot(r["t"], r[key], color="C1", lw=1, ls="--", label="desired s*")
        ax.set_ylim(-1.05, 1.05)
        ax.set_ylabel(f"wheel {_WHEEL_NAMES[i]}", fontsize=8)
        ax.grid(True, alpha=0.3)
        _mark_failure(ax, r)
    return _finish_wheel_panels(fig, axes, f"Slip rates: {r.stack}")


def plot_torques(r: RunResult) -> Figure:
    """Motor torques of the four wheels, with the torque limit."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(4):
        ax.plot(r["t"], r[f"torque_{i + 1}"], lw=1.1, label=f"wheel {_WHEEL_NAMES[i]}")
    lim = build_vehicle(r.scenario).torque_limit
    for sgn in (1, -1):
        ax.axhline(sgn * lim, color="0.5", ls="--", lw=1)
    return finish_axes(fig, ax, fontsize=8, xlabel="t [s]", ylabel="torque [N m]",
                       title=f"Wheel torques: {r.stack}")


def plot_allocation(r: RunResult) -> Figure:
    """Allocated drawbar pulls DP* against the per-wheel bounds."""
    fig, axes = plt.subplots(4, 1, figsize=(7, 7.5), sharex=True)
    for i, ax in enumerate(axes):
        w = i + 1
        if f"ctrl_DP_{w}" in r.columns:
            ax.plot(r["t"], r[f"ctrl_DP_{w}"], color="C0", lw=1.2, label="DP* allocated")
        if f"ctrl_lower_{w}" in r.columns:
            ax.plot(r["t"], r[f"ctrl_lower_{w}"], color="C3", lw=0.9, ls="--", label="bounds")
            ax.plot(r["t"], r[f"ctrl_upper_{w}"], color="C3", lw=0.9, ls="--")
        ax.plot(r["t"], r[f"force_x_{w}"], color="C2", lw=0.8, alpha=0.8, label="DP actual")
        ax.set_ylabel(f"wheel {w} [N]", fontsize=8)
        ax.grid(True, alpha=0.3)
    return _finish_wheel_panels(fig, axes, f"Allocation against its bounds: {r.stack}")


def _slug(stack: str) -> str:
    return stack.replace("/", "_")


def save_run_figures(r: RunResult, out: Path) -> list[Path]:
    """Write the figures of one run to ``out`` (PNG)."""
    out = Path(out)
    return [
        save_figure(plot_trace([r]), out / "trace.png"),
        save_figure(plot_heading([r]), out / "heading.png"),
        save_figure(plot_speed([r]), out / "speed.png"),
        save_figure(plot_cross_track([r]), out / "cross_track.png"),
        save_figure(plot_slips(r), out / "slips.png"),
        save_figure(plot_torques(r), out / "torques.png"),
        save_figure(plot_allocation(r), out / "allocation.png"),
    ]


def save_comparison_figures(results: Sequence[RunResult], out: Path) -> list[Path]:
    """Write the overlay figures of several stacks on one scenario (PNG)."""
    out = Path(out)
    return [
        save_figure(plot_trace(results), out / "compare_trace.png"),
        save_figure(plot_heading(results), out / "compare_heading.png"),
        save_figure(plot_speed(results), out / "compare_speed.png"),
        save_figure(plot_cross_track(results), out / "compare_cross_track.png"),
    ]
