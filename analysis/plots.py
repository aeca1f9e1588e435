"""Figures of the studies: data in, :class:`matplotlib.figure.Figure` out (no pyplot).

* :func:`fig10_plot`: the Fig. 10 step response, nonlinear against linear, with a zoom
  on t = 0+.
* :func:`stability_heatmap`: one (stack, soil) cell of the stability map.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from qprover.errors import ParameterError

if TYPE_CHECKING:
    import pandas as pd

    from .fig10 import Fig10Study

__all__ = ["fig10_plot", "stability_heatmap"]

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def _figure(**kw: Any) -> Any:
    from matplotlib.figure import Figure

    return Figure(**kw)


def fig10_plot(study: Fig10Study, *, zoom_s: float = 0.03) -> Any:
    """Fig. 10: the slip step response, nonlinear and linear, with a zoom on t = 0+.

    Parameters
    ----------
    study : Fig10Study
        From :func:`analysis.fig10.fig10_study`.
    zoom_s : float
        Length of the zoom on the start [s].

    Returns
    -------
    matplotlib.figure.Figure
        Four panels: the whole response; the slip error on a log scale; the slip over
        the first ``zoom_s`` (measured, with the speed floor, and exact); the speeds and
        torque over the same window.
    """
    from .fig10 import Fig10Study

    if not isinstance(study, Fig10Study):
        raise ParameterError(f"study = {study!r}: expected a Fig10Study")
    fig = _figure(figsize=(9.0, 13.0), layout="constrained")
    ax_a, ax_e, ax_b, ax_c = fig.subplots(4, 1)
    s_ref = study.responses[0].s_ref
    t_end = float(study.responses[0].t[-1])
    ax_a.step([-0.05 * t_end, 0.0, t_end], [0.0, s_ref, s_ref], where="post", color="k",
              ls="--", lw=1.0, label=f"desired s* = {s_ref:g}")
    for i, r in enumerate(study.responses):
        ax_a.plot(r.t, r.slip, color=_COLOURS[i % 5], lw=1.6, label=r.label)
    for j, p in enumerate(study.predictions):
        ax_a.plot(p.t, p.slip, color=str(0.15 + 0.25 * j), lw=1.0, ls=":", label=p.label)
    g = study.responses[0].gains
    ax_a.set(xlabel="t [s]", ylabel="slip s [-]",
             title=f"Fig. 10: slip step from rest, Kp = {g.kp:g}, Ki = {g.ki:g}, "
                   f"{study.responses[0].rate_hz:g} Hz")
    ax_a.set_ylim(-0.05, 1.05)
    ax_a.grid(True, alpha=0.3)
    ax_a.legend(fontsize=8, loc="lower right")

    for i, r in enumerate(study.responses):
        ax_e.semilogy(r.t, np.abs(r.s_ref - r.slip), color=_COLOURS[i % 5], lw=1.6,
                      label=r.label)
    for j, p in enumerate(study.predictions):
        ax_e.semilogy(p.t, np.abs(p.s0 - p.slip), color=str(0.15 + 0.25 * j), lw=1.0,
                      ls=":", label=f"{p.label}, slow pole {p.slow_pole:.3f} rad/s")
    t0, t1 = study.tail_window
    ax_e.axvspan(t0, t1, color="k", alpha=0.05, label="window of the tail-rate fit")
    ax_e.set(xlabel="t [s]", ylabel="|s* - s| [-]",
             title="slip error: the tail decays at the slow closed-loop pole")
    ax_e.set_ylim(1e-4, 1.0)
    ax_e.grid(True, which="both", alpha=0.3)
    ax_e.legend(fontsize=7, loc="upper right")

    for i, (r, st) in enumerate(zip(study.responses, study.starts, strict=True)):
        w = r.t <= zoom_s
        c = _COLOURS[i % 5]
        ax_b.plot(r.t[w] * 1e3, r.slip[w], color=c, marker=".", lw=1.4,
                  label=f"{r.label}: measured (floor {r.floor:g} m/s)")
        ax_b.plot(r.t[w] * 1e3, r.slip_exact[w], color=c, marker="x", ls="--", lw=0.9,
                  label=f"{r.label}: exact (no floor)")
        if st.t_leave_floor is not None:
            ax_b.axvline(st.t_leave_floor * 1e3, color=c, lw=0.7, alpha=0.6)
        ax_c.plot(r.t[w] * 1e3, r.rim_speed[w], color=c, lw=1.4, label=f"R omega, {r.label}")
        ax_c.plot(r.t[w] * 1e3, r.v[w], color=c, lw=1.0, ls="--", label=f"v, {r.label}")
    ax_b.axhline(s_ref, color="k", ls="--", lw=0.8)
    ax_b.set(xlabel="t [ms]", ylabel="slip s [-]",
             title="t = 0+: the exact slip jumps (Fig. 3); vertical lines: both speeds "
                   "above the floor")
    ax_b.set_ylim(-1.05, 1.05)
    ax_b.grid(True, alpha=0.3)
    ax_b.legend(fontsize=7, loc="lower right")
    ax_c.axhline(study.responses[0].floor, color="k", lw=0.8, ls=":",
                 label="slip speed floor")
    ax_c.set(xlabel="t [ms]", ylabel="speed [m/s]")
    ax_c.grid(True, alpha=0.3)
    ax_t = ax_c.twinx()
    for i, r in enumerate(study.responses):
        w = r.t <= zoom_s
        ax_t.step(r.t[w] * 1e3, r.torque[w], where="post", color=_COLOURS[i % 5], lw=0.7,
                  alpha=0.5)
    ax_t.set_ylabel("torque [N m] (thin steps)")
    ax_c.legend(fontsize=7, loc="upper left")
    return fig


def stability_heatmap(
    rows: pd.DataFrame,
    *,
    stack: str,
    soil: str,
    lateral_limit_mps2: float | None = None,
    value: str = "rms_cross_track_m",
) -> Any:
    """Heat map of one (stack, soil) of the stability map.

    Left: the verdict at each (cruise speed, radius) point (stable, unstable with the
    failure, or an error). Right: ``value`` (default the rms cross-track error [m]) of
    each run, hatched where the run was not stable.

    Parameters
    ----------
    rows : pandas.DataFrame
        The map's table (``map.parquet``), at least the rows of this stack and soil.
    stack, soil : str
        The cell to draw.
    lateral_limit_mps2 : float, optional
        Draws the curve ``v^2 / R = lateral_limit_mps2`` [m/s^2] (the soil's grip).
    value : str
        Numeric column of the right panel.

    Returns
    -------
    matplotlib.figure.Figure
    """
    sel = rows[(rows["stack"] == stack) & (rows["soil"] == soil)]
    if sel.empty:
        raise ParameterError(f"no rows for stack {stack!r} and soil {soil!r}")
    if value not in sel.columns:
        raise ParameterError(f"value = {value!r}: not a column of the map")
    speeds = np.array(sorted(set(sel["cruise_speed_mps"].astype(float))))
    radii = np.array(sorted(set(sel["radius_m"].astype(float))))
    verdict = np.full((radii.size, speeds.size), np.nan)
    val = np.full((radii.size, speeds.size), np.nan)
    text = np.full((radii.size, speeds.size), "", dtype=object)
    iv = {v: i for i, v in enumerate(speeds)}
    ir = {r: i for i, r in enumerate(radii)}
    for _, row in sel.iterrows():
        i, j = ir[float(row["radius_m"])], iv[float(row["cruise_speed_mps"])]
        if row["status"] != "ok":
            verdict[i, j] = 0.5
            text[i, j] = "error"
            continue
        verdict[i, j] = 1.0 if bool(row["stable"]) else 0.0
        x = row[value]
        val[i, j] = float(x) if x is not None and np.isfinite(float(x)) else np.nan
        if not row["stable"]:
            f = str(row["failure"] or "")
            short = ("runaway" if "runaway" in f else "stall" if "stall" in f else
                     "d>lim" if "cross-track" in f else "heading" if "heading" in f else
                     "stopped" if "stopped" in f else f[:8])
            at = row["diverged_at_s"]
            text[i, j] = short + (f"\n{float(at):.1f}s" if at is not None and
                                  np.isfinite(float(at)) else "")
    from matplotlib.colors import ListedColormap

    fig = _figure(figsize=(11.0, 4.8), layout="constrained")
    ax_v, ax_x = fig.subplots(1, 2)
    xe, ye = _edges(speeds), _edges(radii)
    cmap = ListedColormap(["#d7301f", "#bdbdbd", "#1a9850"])
    ax_v.pcolormesh(xe, ye, np.ma.masked_invalid(verdict), cmap=cmap, vmin=0.0, vmax=1.0,
                    edgecolors="w", linewidth=0.5)
    for i in range(radii.size):
        for j in range(speeds.size):
            if text[i, j]:
                ax_v.text(speeds[j], radii[i], text[i, j], ha="center", va="center",
                          fontsize=7, color="white")
    n_ok = int(np.sum(verdict == 1.0))
    ax_v.set(title=f"{stack} on {soil}: stable (green) {n_ok}/{verdict.size}",
             xlabel="cruise speed [m/s]", ylabel="minimum radius [m]")
    im = ax_x.pcolormesh(xe, ye, np.ma.masked_invalid(val), cmap="viridis",
                         edgecolors="w", linewidth=0.5)
    for i in range(radii.size):
        for j in range(speeds.size):
            if verdict[i, j] == 0.0:
                ax_x.text(speeds[j], radii[i], "x", ha="center", va="center",
                          fontsize=10, color="white")
    fig.colorbar(im, ax=ax_x, label=value)
    ax_x.set(title=f"{value} (x: not stable)", xlabel="cruise speed [m/s]",
             ylabel="minimum radius [m]")
    for ax in (ax_v, ax_x):
        ax.set_xticks(speeds)
        ax.set_yticks(radii)
        if lateral_limit_mps2 is not None and lateral_limit_mps2 > 0.0:
            vv = np.linspace(xe[0], xe[-1], 200)
            ax.plot(vv, vv * vv / lateral_limit_mps2, color="k", ls="--", lw=1.2)
            ax.set_xlim(xe[0], xe[-1])
            ax.set_ylim(ye[0], ye[-1])
    if lateral_limit_mps2 is not None and lateral_limit_mps2 > 0.0:
        ax_v.plot([], [], color="k", ls="--",
                  label=f"v^2/R = {lateral_limit_mps2:.2g} m/s^2 (mu_ls g)")
        ax_v.legend(fontsize=7, loc="upper left")
    return fig


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around increasing centres: midpoints, extended by half a cell."""
    if c.size == 1:
        h = 0.1 * max(abs(float(c[0])), 1.0)
        return np.array([c[0] - h, c[0] + h], dtype=float)
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])
