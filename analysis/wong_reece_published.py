"""A published drawbar-pull, torque and sinkage curve against the Wong-Reece model.

The curve is the smooth rigid wheel of Ding et al. (2011) on the planetary soil
simulant of the Harbin Institute of Technology single-wheel testbed (:data:`DING2011`):

    L. Ding, H. Gao, Z. Deng, K. Nagatani, K. Yoshida, *Experimental study and analysis on
    driving wheels' performance for planetary exploration rovers moving in deformable
    soil*, Journal of Terramechanics 48(1) (2011) 27-45, doi:10.1016/j.jterra.2010.08.001.
    Fig. 9 (the lug height h = 0 curves at W = 80 N); soil parameters of Table 2.

Provenance, stated because the paper's figures could not be read here: the measured
points are a third-party digitisation of that figure (RoverDevKit,
``data/validation/single_wheel_experiments.csv``, status ``digitised_approx``, read to
about +-1 N), and the soil parameters are Table 2 as quoted by two repositories
(RoverDevKit ``data/soil_simulants.csv``; Colorado School of Mines RoSE Lab,
``rosey_terramechanics_octave.m``), with k_c, k_phi, c and phi confirmed by a third
(MarsSim's Table I, the same soil bin). ``docs/wong-reece.md`` gives the comparison.

:func:`published_response` computes the data (the model at the measured slips and on a
dense grid, and the errors), :func:`plot_published` draws it, :func:`main` writes
``published.json`` and ``published.png``. Run::

    .venv/bin/python -m analysis.wong_reece_published --out docs/figures/wong_reece
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planar_sim.runner import write_text_atomic
from qprover.terramechanics import ContactModel, Soil, Wheel, WongReece

__all__ = [
    "DING2011",
    "ModelVariant",
    "PublishedComparison",
    "PublishedCurve",
    "main",
    "plot_published",
    "published_response",
]


@dataclass(frozen=True)
class PublishedCurve:
    """Measured single-wheel points of a publication, with the soil and the wheel.

    Attributes
    ----------
    name : str
        Short identifier.
    citation : str
        The source and its figure.
    provenance : str
        Where the numbers here were taken from.
    soil : Soil
        Bekker-Wong-Janosi parameters of the test soil.
    wheel : Wheel
        The rigid wheel (radius, width [m]).
    load : float
        Vertical load W [N].
    slip : tuple of float
        Slips s [-] of the points, ``s = (R omega - v) / (R omega)``.
    drawbar_pull : tuple of float
        Measured DP [N].
    torque : tuple of float
        Measured wheel torque T [N m].
    sinkage : tuple of float
        Measured sinkage z [m].
    read_error : float
        Reading error of the digitised DP [N].
    """

    name: str
    citation: str
    provenance: str
    soil: Soil
    wheel: Wheel
    load: float
    slip: tuple[float, ...]
    drawbar_pull: tuple[float, ...]
    torque: tuple[float, ...]
    sinkage: tuple[float, ...]
    read_error: float


#: Ding et al. (2011), Fig. 9, the smooth wheel (h = 0) at W = 80 N; soil of Table 2:
#: n = 1.10 (plate test), k_c = 15.6 kPa/m^(n-1), k_phi = 2407.4 kPa/m^n, c = 0.25 kPa,
#: phi = 31.9 deg, K = 9.7-13.1 mm (here the middle, 11 mm).
DING2011 = PublishedCurve(
    name="ding2011-smooth-80N",
    citation=("Ding, Gao, Deng, Nagatani, Yoshida (2011), J. Terramechanics 48(1):27-45, "
              "Fig. 9 (smooth wheel h = 0, W = 80 N); soil: Table 2"),
    provenance=("points: RoverDevKit data/validation/single_wheel_experiments.csv "
                "(digitised_approx, about +-1 N); soil: Table 2 as quoted by RoverDevKit "
                "data/soil_simulants.csv and RoSE Lab rosey_terramechanics_octave.m"),
    soil=Soil.from_bekker(n=1.10, k_c=15.6e3, k_phi=2407.4e3, c=250.0,
                          phi=math.radians(31.9), K=0.011),
    wheel=Wheel(radius=0.15735, width=0.165),
    load=80.0,
    slip=(0.0, 0.1, 0.2, 0.3, 0.4, 0.6),
    drawbar_pull=(-6.5, 11.0, 14.5, 15.0, 15.0, 15.0),
    torque=(0.0, 3.0, 4.2, 4.8, 5.0, 5.3),
    sinkage=(0.0050, 0.0055, 0.0075, 0.0100, 0.0125, 0.0175),
    read_error=1.0,
)


@dataclass(frozen=True)
class ModelVariant:
    """One Wong-Reece setting compared with the points.

    Attributes
    ----------
    label : str
        Legend text.
    a0, a1 : float
        ``theta_m = (a0 + a1 s) theta1`` [-].
    n : float or None
        Sinkage exponent [-]; None keeps the curve's soil.
    K : float or None
        Shear modulus [m]; None keeps the curve's soil.
    """

    label: str
    a0: float = 0.4
    a1: float = 0.15
    n: float | None = None
    K: float | None = None


#: The variants drawn: the project's defaults, the other end of Table 2's K range, the
#: wheel-fitted exponent of the same testbed (n0 = 0.895, MarsSim), and Ding's own
#: maximum-stress law (c1 = 0.5, c2 = -0.3, quoted by the RoSE Lab code).
VARIANTS: tuple[ModelVariant, ...] = (
    ModelVariant("Wong-Reece, a0 0.40 a1 0.15 (defaults)"),
    ModelVariant("Wong-Reece, K = 13.1 mm", K=0.0131),
    ModelVariant("Wong-Reece, n = 0.895", n=0.895),
    ModelVariant("Wong-Reece, a0 0.5 a1 -0.3 (Ding's law)", a0=0.5, a1=-0.3),
)


@dataclass
class PublishedComparison:
    """The points of a :class:`PublishedCurve` and the models at them.

    Attributes
    ----------
    curve : PublishedCurve
        The points.
    grid : ndarray
        Dense slip grid [-] for the model curves.
    models : dict
        Per variant label: ``dp``, ``torque``, ``sinkage`` on ``grid`` and ``at_points``
        (the same at the measured slips), and the errors ``rmse_dp_N``,
        ``rmse_torque_Nm``, ``rmse_sinkage_m``, ``max_abs_dp_N``.
    bekker_janosi : dict
        The paper's model on the same soil and wheel: ``dp = F_t(s) - R_r`` and
        ``traction_torque = R F_t`` on ``grid``, and ``rmse_dp_N`` at the points.
    """

    curve: PublishedCurve
    grid: NDArray[np.float64]
    models: dict[str, dict[str, Any]] = field(default_factory=dict)
    bekker_janosi: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the curve's points and every model's errors and values."""
        c = self.curve
        return {
            "curve": {"name": c.name, "citation": c.citation, "provenance": c.provenance,
                      "soil": {k: getattr(c.soil, k) for k in ("n", "k_c", "k_phi", "c",
                                                               "phi", "K")},
                      "wheel": {"radius": c.wheel.radius, "width": c.wheel.width},
                      "load_N": c.load, "slip": list(c.slip),
                      "drawbar_pull_N": list(c.drawbar_pull), "torque_Nm": list(c.torque),
                      "sinkage_m": list(c.sinkage), "read_error_N": c.read_error},
            "grid": self.grid.tolist(),
            "models": {k: _listed(v) for k, v in self.models.items()},
            "bekker_janosi": _listed(self.bekker_janosi),
        }


def _listed(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (_listed(v) if isinstance(v, dict)
                else v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


def _rmse(a: NDArray[np.float64], b: Sequence[float]) -> float:
    return float(np.sqrt(np.mean((a - np.asarray(b)) ** 2)))


def _solve(wr: WongReece, slips: NDArray[np.float64], W: float) -> dict[str, NDArray[np.float64]]:
    sol = [wr.solve(float(s), W) for s in slips]
    return {"dp": np.array([x.drawbar_pull for x in sol]),
            "torque": np.array([x.torque for x in sol]),
            "sinkage": np.array([x.sinkage for x in sol])}


def published_response(
    curve: PublishedCurve = DING2011,
    variants: Sequence[ModelVariant] = VARIANTS,
    grid: NDArray[np.float64] | None = None,
) -> PublishedComparison:
    """The Wong-Reece model (each variant) and the paper's model against ``curve``.

    Parameters
    ----------
    curve : PublishedCurve
        The measured points (default :data:`DING2011`).
    variants : sequence of ModelVariant
        The Wong-Reece settings (default :data:`VARIANTS`).
    grid : ndarray, optional
        Slips of the model curves (default 0 to 0.7 in steps of 0.01).
    """
    g = np.linspace(0.0, 0.7, 71) if grid is None else np.asarray(grid, dtype=float)
    pts = np.asarray(curve.slip)
    out = PublishedComparison(curve, g)
    for v in variants:
        soil = curve.soil.replace(**{k: x for k, x in (("n", v.n), ("K", v.K))
                                     if x is not None})
        wr = WongReece(soil, curve.wheel, a0=v.a0, a1=v.a1)
        at = _solve(wr, pts, curve.load)
        out.models[v.label] = {
            **_solve(wr, g, curve.load), "at_points": at,
            "rmse_dp_N": _rmse(at["dp"], curve.drawbar_pull),
            "max_abs_dp_N": float(np.max(np.abs(at["dp"] - np.asarray(curve.drawbar_pull)))),
            "rmse_torque_Nm": _rmse(at["torque"], curve.torque),
            "rmse_sinkage_m": _rmse(at["sinkage"], curve.sinkage),
        }
    cm = ContactModel(curve.soil, curve.wheel)
    rr = cm.rolling_resistance(curve.load)

    def bj_dp(s: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([cm.traction(float(x), curve.load) for x in s]) - rr

    dp_grid = bj_dp(g)
    out.bekker_janosi = {
        "dp": dp_grid,
        "traction_torque": curve.wheel.radius * (dp_grid + rr),
        "rolling_resistance_N": rr,
        "rmse_dp_N": _rmse(bj_dp(pts), curve.drawbar_pull),
    }
    return out


def plot_published(comp: PublishedComparison, path: Path) -> Path:
    """DP, torque and sinkage against slip: the points and every model curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from planar_sim.plots import save_figure

    c = comp.curve
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.0))
    s = np.asarray(c.slip)
    ax[0].errorbar(s, c.drawbar_pull, yerr=c.read_error, fmt="ko", capsize=3,
                   label="Ding et al. 2011, Fig. 9 (digitised)")
    ax[1].plot(s, c.torque, "ko", label="measured")
    ax[2].plot(s, 1e3 * np.asarray(c.sinkage), "ko", label="measured")
    for label, m in comp.models.items():
        ax[0].plot(comp.grid, m["dp"], label=f"{label}: rmse {m['rmse_dp_N']:.1f} N")
        ax[1].plot(comp.grid, m["torque"], label=label)
        ax[2].plot(comp.grid, 1e3 * m["sinkage"], label=label)
    bj = comp.bekker_janosi
    ax[0].plot(comp.grid, bj["dp"], "k--",
               label=f"paper's model F_t - R_r: rmse {bj['rmse_dp_N']:.1f} N")
    ax[1].plot(comp.grid, bj["traction_torque"], "k--", label="paper's model R F_t")
    for a, yl in zip(ax, ("drawbar pull DP [N]", "torque T [N m]", "sinkage z [mm]"),
                     strict=True):
        a.set_xlabel("slip s [-]")
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    ax[1].legend(fontsize=7)
    fig.suptitle(f"{c.citation}; W = {c.load:g} N, R = {c.wheel.radius} m, "
                 f"b = {c.wheel.width} m", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)


def main(argv: Sequence[str] | None = None) -> int:
    """Write ``published.json`` and ``published.png`` into ``--out``."""
    from .study_cli import study_parser

    ap = study_parser(__doc__)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/wong_reece"))
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    comp = published_response()
    write_text_atomic(a.out / "published.json", json.dumps(comp.to_dict(), indent=1) + "\n")
    plot_published(comp, a.out / "published.png")
    for label, m in comp.models.items():
        print(f"{label}: DP rmse {m['rmse_dp_N']:.2f} N (max {m['max_abs_dp_N']:.2f} N), "
              f"T rmse {m['rmse_torque_Nm']:.2f} N m, z rmse "
              f"{1e3 * m['rmse_sinkage_m']:.1f} mm")
    print(f"paper's model: DP rmse {comp.bekker_janosi['rmse_dp_N']:.2f} N")
    print(f"wrote {a.out}/published.json, published.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
