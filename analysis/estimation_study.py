"""The soil estimator's study: identifiability numbers and the figures of
``docs/estimation.md``.

Run: ``.venv/bin/python -m analysis.estimation_study [--out docs/figures/estimation]``.

1. The sensitivity matrix of the measured outputs (F_t at the slips visited, R_r) to the
   logarithms of (n, k_c, k_phi, c, tan phi, K), its singular values and rank, for the
   excitations of the docs' table.
2. A straight on LETE sand (prior: the paper's sand) with the issue's noisy sensors:
   the estimated traction curve against the true one (with a 2-sigma band), and F_tmax
   and R_r against time with their 2-sigma bands.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from planar_sim.plots import save_figure
from planar_sim.runner import run_scenario
from planar_sim.scenario import load_scenario
from qprover.estimation import Contact, contact_of, rank_report, sensitivity
from qprover.terramechanics import Soil, get_preset
from qprover.vehicle import VehicleParams

V = VehicleParams.paper()
NOISE = ["sensors.encoders.sigma=0.05", "sensors.encoders.quantum=0.01",
         "sensors.ground_velocity.sigma=0.02", "sensors.yaw_rate.sigma=0.005"]
EXCITATIONS = {
    "one load, |s| <= 0.01 (rolling, linear regime)": (np.linspace(0.002, 0.01, 6), [1.0]),
    "one load, cruise s in [0.08, 0.15]": (np.linspace(0.08, 0.15, 6), [1.0]),
    "one load, s in [0.05, 0.9] (acceleration, bends)": (np.linspace(0.05, 0.9, 12), [1.0]),
    "loads 0.6-1.4 F_n (load transfer), s in [0.05, 0.9]": (
        np.linspace(0.05, 0.9, 12), [0.6, 0.8, 1.0, 1.2, 1.4]),
}


def identifiability(soil: Soil) -> list[tuple[str, list[float], int]]:
    """(excitation, singular values relative to the largest, rank at 1e-6)."""
    out = []
    for label, (slips, loads) in EXCITATIONS.items():
        S = sensitivity(soil, V.wheel, [float(x) for x in slips],
                        [f * V.normal_load for f in loads])
        sv, rank = rank_report(S)
        out.append((label, (sv / sv[0]).tolist(), rank))
    return out


def figures(out: Path, soil_name: str = "lete-sand", seed: int = 1) -> list[Path]:
    """The two figures of ``docs/estimation.md``."""
    sc = load_scenario("straight", ["duration_s=9.0", f'terrain.soil.preset="{soil_name}"',
                                    'estimate.preset="paper-dry-sand"', f"seed={seed}", *NOISE])
    r = run_scenario(sc, "adaptive/qp")
    truth = contact_of(get_preset(soil_name), V)
    prior = contact_of(Soil.paper_dry_sand(), V)
    est = Contact(float(r["ctrl_est_F_m"][-1]), float(r["ctrl_est_l_over_K"][-1]),
                  float(r["ctrl_est_R_r"][-1]))
    u = r.estimation["soil_estimate_uncertainty"] if r.estimation else None
    s = np.linspace(0.0, 1.0, 201)
    paths = []
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(s, [truth.traction(x) for x in s], "k-", lw=2, label=f"true ({soil_name})")
    ax.plot(s, [est.traction(x) for x in s], "C0--", lw=2, label="estimate at 9 s")
    ax.plot(s, [prior.traction(x) for x in s], "C3:", lw=1.5, label="prior (paper's sand)")
    if u is not None:
        rng = np.random.default_rng(0)
        sa, sb, rho = u["F_m_rel"], u["l_over_K_rel"], u["corr"]
        cov = np.array([[sa * sa, rho * sa * sb], [rho * sa * sb, sb * sb]])
        draws = rng.multivariate_normal([0.0, 0.0], cov, 400)
        curves = np.array([[Contact(est.F_m * math.exp(a), est.l_over_K * math.exp(b),
                                    est.R_r).traction(x) for x in s] for a, b in draws])
        lo, hi = np.percentile(curves, [2.5, 97.5], axis=0)
        ax.fill_between(s, lo, hi, color="C0", alpha=0.25, label="95 % band")
    ax.set(xlabel="slip s [-]", ylabel="F_t at the static load [N]",
           title="Estimated traction curve, noisy sensors")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    paths.append(save_figure(fig, out / "traction_curve.png", dpi=120))

    t = r["t"]
    ft, sd, rr = r["ctrl_est_F_tmax"], r["ctrl_est_F_tmax_std"], r["ctrl_est_R_r"]
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    axes[0].plot(t, ft, "C0", label="estimate")
    axes[0].fill_between(t, ft - 2 * sd, ft + 2 * sd, color="C0", alpha=0.25,
                         label="2-sigma band")
    axes[0].axhline(truth.F_tmax, color="k", lw=1.5, label="true")
    axes[0].set(ylabel="F_tmax [N]", ylim=(0.0, 1.5 * max(truth.F_tmax, prior.F_tmax)))
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"Estimate against time ({soil_name}, prior the paper's sand)")
    axes[1].plot(t, rr, "C1", label="estimate")
    axes[1].axhline(truth.R_r, color="k", lw=1.5, label="true")
    axes[1].set(xlabel="t [s]", ylabel="R_r [N]")
    axes[1].legend(loc="upper right", fontsize=8)
    for a in axes:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    paths.append(save_figure(fig, out / "estimate_vs_time.png", dpi=120))
    return paths


def main(argv: list[str] | None = None) -> int:
    """The study's command line (``--out DIR``); returns the exit code."""
    from .study_cli import study_parser

    ap = study_parser(__doc__)
    ap.add_argument("--out", default="docs/figures/estimation")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in ("paper-dry-sand", "lete-sand"):
        print(f"identifiability on {name} (singular values / largest, rank):")
        soil = get_preset(name)
        for label, sv, rank in identifiability(soil):
            print(f"  {label}: rank {rank}; " + ", ".join(f"{x:.1e}" for x in sv))
    for p in figures(out):
        print("wrote", p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
