"""Figures of the slip-loop analysis: Bode, Nyquist and margin maps.

Each function takes data (:class:`~qprover.slip_loop.LoopResponse`,
:class:`~qprover.slip_loop.MarginMap`) and returns a :class:`matplotlib.figure.Figure`
built without pyplot, so it works under any backend (save it with ``fig.savefig``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ParameterError
from .margins import MAP_FIELDS, MarginMap
from .response import LoopResponse

__all__ = ["bode_plot", "margin_map_plot", "nyquist_plot"]

_FIELD_LABELS = {
    "gm": "gain margin [-]",
    "gm_db": "gain margin [dB]",
    "pm_deg": "phase margin [deg]",
    "wc": "crossover [rad/s]",
    "ms": "Ms = max|S| [-]",
    "bandwidth": "bandwidth (-3 dB of T) [rad/s]",
    "stable": "stable",
}
_LOG_FIELDS = {"wc", "bandwidth", "gm", "ms"}


def _figure(**kw: Any) -> Any:
    from matplotlib.figure import Figure

    return Figure(**kw)


def _check_responses(responses: Sequence[LoopResponse] | LoopResponse) -> list[LoopResponse]:
    rs = [responses] if isinstance(responses, LoopResponse) else list(responses)
    if not rs or not all(isinstance(r, LoopResponse) for r in rs):
        raise ParameterError("responses: expected one or more LoopResponse objects")
    return rs


def bode_plot(
    responses: Sequence[LoopResponse] | LoopResponse, *, title: str | None = None
) -> Any:
    """Bode plot of L (magnitude, phase) and |S|, |T| of one or more loops.

    Marks each loop's gain crossover and, for a discrete loop, its Nyquist frequency.

    Returns
    -------
    matplotlib.figure.Figure
    """
    rs = _check_responses(responses)
    fig = _figure(figsize=(8.0, 9.0), layout="constrained")
    ax_m, ax_p, ax_s = fig.subplots(3, 1, sharex=True)
    for i, r in enumerate(rs):
        c = f"C{i % 10}"
        ax_m.semilogx(r.omega, r.magnitude_db, color=c, label=r.label)
        ax_p.semilogx(r.omega, r.phase_deg, color=c)
        ax_s.semilogx(r.omega, 20 * np.log10(np.abs(r.S)), color=c)
        ax_s.semilogx(r.omega, 20 * np.log10(np.abs(r.T)), color=c, ls="--")
        wc = r.margins.wc
        if wc is not None:
            for ax in (ax_m, ax_p):
                ax.axvline(wc, color=c, lw=0.7, ls=":")
        if r.dt > 0.0:
            for ax in (ax_m, ax_p, ax_s):
                ax.axvline(math.pi / r.dt, color=c, lw=0.7, ls="-.")
    ax_m.axhline(0.0, color="k", lw=0.6)
    ax_p.axhline(-180.0, color="k", lw=0.6)
    ax_s.axhline(-3.0, color="k", lw=0.6)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("arg L [deg]")
    ax_s.set_ylabel("|S| (solid), |T| (dashed) [dB]")
    ax_s.set_xlabel("frequency [rad/s]")
    ax_m.legend(fontsize="x-small", loc="lower left")
    for ax in (ax_m, ax_p, ax_s):
        ax.grid(True, which="both", alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def nyquist_plot(
    responses: Sequence[LoopResponse] | LoopResponse,
    *,
    title: str | None = None,
    extent: float = 3.0,
) -> Any:
    """Nyquist plot of one or more loops near the critical point -1.

    Positive frequencies solid, their mirror dashed; the unit circle and, per loop, the
    circle of radius 1 / Ms around -1 that the curve touches.

    Parameters
    ----------
    extent : float
        Half-width of the window around -1 (axis units, > 0).

    Returns
    -------
    matplotlib.figure.Figure
    """
    rs = _check_responses(responses)
    if not (extent > 0.0 and math.isfinite(extent)):
        raise ParameterError(f"extent = {extent!r}: expected a finite value > 0")
    fig = _figure(figsize=(7.0, 7.0), layout="constrained")
    ax = fig.subplots()
    t = np.linspace(0.0, 2.0 * math.pi, 400)
    ax.plot(np.cos(t), np.sin(t), color="0.6", lw=0.7)
    for i, r in enumerate(rs):
        c = f"C{i % 10}"
        ax.plot(r.L.real, r.L.imag, color=c, label=r.label)
        ax.plot(r.L.real, -r.L.imag, color=c, ls="--", lw=0.8)
        ms = r.margins.ms
        if math.isfinite(ms) and ms > 0.0:
            ax.plot(-1.0 + np.cos(t) / ms, np.sin(t) / ms, color=c, lw=0.6, ls=":")
    ax.plot([-1.0], [0.0], "k+", ms=12)
    ax.set_xlim(-1.0 - extent, -1.0 + extent)
    ax.set_ylim(-extent, extent)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L")
    ax.set_ylabel("Im L")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="x-small", loc="upper left")
    if title:
        fig.suptitle(title)
    return fig


def margin_map_plot(
    mmap: MarginMap,
    *,
    fields: Sequence[str] = ("pm_deg", "gm_db", "ms", "wc", "bandwidth"),
    title: str | None = None,
) -> Any:
    """Heat maps of margins over (s0, v0), one panel per field.

    Grey cells: undefined or infinite (e.g. no phase crossover); a black x marks an
    unstable closed loop.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(mmap, MarginMap):
        raise ParameterError(f"mmap = {mmap!r}: expected a MarginMap")
    fl = list(fields)
    bad = [f for f in fl if f not in MAP_FIELDS]
    if not fl or bad:
        raise ParameterError(f"fields {bad or fl!r}: expected some of {MAP_FIELDS}")
    from matplotlib.colors import LogNorm

    ncol = min(3, len(fl))
    nrow = math.ceil(len(fl) / ncol)
    fig = _figure(figsize=(4.8 * ncol, 3.9 * nrow))
    fig.subplots_adjust(left=0.06, right=0.97, bottom=0.08, top=0.9, wspace=0.45, hspace=0.45)
    axes = np.atleast_1d(fig.subplots(nrow, ncol)).ravel()
    s0 = np.asarray(mmap.s0)
    v0 = np.asarray(mmap.v0)
    unstable = ~mmap.field("stable").filled(0.0).astype(bool)
    si, vi = np.meshgrid(np.arange(s0.size), np.arange(v0.size))
    for ax, name in zip(axes, fl, strict=False):
        data = mmap.field(name)
        norm = None
        if name in _LOG_FIELDS and data.count() and float(data.min()) > 0.0:
            norm = LogNorm(vmin=float(data.min()), vmax=float(data.max()))
        ax.set_facecolor("0.8")
        im = ax.pcolormesh(np.arange(s0.size + 1) - 0.5, np.arange(v0.size + 1) - 0.5, data,
                           norm=norm, shading="flat", cmap="viridis")
        fig.colorbar(im, ax=ax, label=_FIELD_LABELS[name])
        if unstable.any():
            ax.plot(si[unstable], vi[unstable], "kx", ms=5)
        ax.set_xticks(np.arange(s0.size)[:: max(1, s0.size // 7)])
        ax.set_xticklabels([f"{x:.2g}" for x in s0[:: max(1, s0.size // 7)]])
        ax.set_yticks(np.arange(v0.size))
        ax.set_yticklabels([f"{x:g}" for x in v0])
        ax.set_xlabel("s0 [-]")
        ax.set_ylabel("v0 [m/s]")
        ax.set_title(_FIELD_LABELS[name], fontsize="small")
    for ax in axes[len(fl):]:
        ax.set_visible(False)
    fig.suptitle(
        title or f"slip PI kp={mmap.gains.kp:g}, ki={mmap.gains.ki:g} ({mmap.sampling}); "
        "x = unstable"
    )
    return fig
