"""Wong-Reece against the paper's Bekker/Janosi model: curves, a table, the quadrature study.

Run: ``python -m analysis.wong_reece_curves --out docs/figures/wong_reece``. Writes

* ``models.png``: DP(s), T(s), sinkage z(s) and traction F_t(s) of both models on the
  paper's sand and two of Wong's soils (LETE sand, Rubicon sandy loam), paper wheel,
  Fn = 44.145 N;
* ``convergence.png``: the error of the compiled quadrature against node count, with
  and without the power map, against an independent ``scipy.integrate.quad``;
* ``limits.png``: the two closed-form / literature checks (Bekker's compaction
  resistance in the theta_m = 0 limit; the curves for Ishigami et al.'s parameter set);
* ``wong_reece.json``: every number quoted in ``docs/wong-reece.md``.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from planar_sim.plots import save_figure
from qprover.physics import wong_reece as k
from qprover.terramechanics import ContactModel, Soil, Wheel, WongReece, get_preset

FN = 44.145  # [N], the paper's Eq. 21 load per wheel
SOILS: dict[str, Soil] = {
    "paper-dry-sand": Soil.paper_dry_sand(),
    "lete-sand": get_preset("lete-sand"),
    "rubicon-sandy-loam": get_preset("rubicon-sandy-loam"),
}
SLIPS_TABLE = (-1.0, -0.5, -0.1, 0.0, 0.1, 0.2, 0.5, 0.9)


def compare_models(wheel: Wheel, slips: np.ndarray) -> dict[str, Any]:
    """Both models on the three soils: curves and a table."""
    out: dict[str, Any] = {}
    for name, soil in SOILS.items():
        cm = ContactModel(soil, wheel)
        wr = WongReece(soil, wheel)
        patch = cm.patch(FN)
        sols = [wr.solve(float(s), FN) for s in slips]
        bj_ft = np.array([cm.traction(float(s), FN) for s in slips])
        curves = {
            "s": slips.tolist(),
            "bj_dp": (bj_ft - patch.R_r).tolist(),
            "bj_T": (bj_ft * wheel.radius).tolist(),
            "bj_ft": bj_ft.tolist(),
            "bj_z": [patch.z] * len(slips),
            "wr_dp": [x.drawbar_pull for x in sols],
            "wr_T": [x.torque for x in sols],
            "wr_ft": [x.traction for x in sols],
            "wr_z": [x.sinkage for x in sols],
        }
        rows = []
        for s in SLIPS_TABLE:
            x = wr.solve(s, FN)
            ft = cm.traction(s, FN)
            rows.append(dict(
                s=s, bj_dp=ft - patch.R_r, wr_dp=x.drawbar_pull, bj_ft=ft, wr_ft=x.traction,
                bj_T=ft * wheel.radius, wr_T=x.torque, bj_z=patch.z, wr_z=x.sinkage,
                wr_theta1=x.entry_angle, wr_fy_max=x.lateral_capacity,
            ))
        free = wr.solve(0.0, FN)

        def torque(s: float, wr: WongReece = wr) -> float:
            return wr.solve(s, FN).torque

        def dp(s: float, wr: WongReece = wr) -> float:
            return wr.solve(s, FN).drawbar_pull

        def bj_dp(s: float, cm: ContactModel = cm, rr: float = patch.R_r) -> float:
            return float(cm.traction(s, FN)) - rr

        # the slip at which the wheel rolls free (T = 0) and the one at DP = 0
        out[name] = dict(
            curves=curves,
            table=rows,
            max_load_wr_s0=wr.max_load(0.0),
            bj=dict(z=patch.z, l=patch.l, R_r=patch.R_r, F_m=patch.F_m, F_tmax=patch.F_tmax,
                    lateral_max=patch.mu_ls * FN),
            wr_s0=dict(z=free.sinkage, theta1=free.entry_angle, dp=free.drawbar_pull,
                       resistance=free.resistance, thrust=free.thrust, torque=free.torque,
                       fy_max=free.lateral_capacity),
            rr_ratio=-free.drawbar_pull / patch.R_r,
            resistance_ratio=free.resistance / patch.R_r,
            wr_free_rolling_slip=_root(torque, -0.5, 0.0),
            wr_zero_dp_slip=_root(dp, 0.0, 0.99),
            bj_zero_dp_slip=_root(bj_dp, 0.0, 1.0),
            wr_dp_max=sols[-1].drawbar_pull,
            bj_dp_max=patch.F_tmax - patch.R_r,
        )
    return out


def _root(f: Any, a: float, b: float) -> float | None:
    from scipy.optimize import brentq

    fa, fb = f(a), f(b)
    if fa * fb > 0:
        return None
    return float(brentq(f, a, b, xtol=1e-10))


def convergence(wheel: Wheel) -> dict[str, Any]:
    """Worst error of the integrals against scipy.quad over presets, slips and depths."""
    soils = dict(SOILS)
    soils["heavy-clay-wes-25 (n = 0.13)"] = get_preset("heavy-clay-wes-25")
    soils["clayey-soil-thailand-38"] = get_preset("clayey-soil-thailand-38")
    cases = []
    for soil in soils.values():
        wr = WongReece(soil, wheel)
        for s in (-1.0, -0.3, 0.0, 0.1, 0.5, 0.99):
            Fn = min(FN, 0.4 * wr.max_load(s))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ref = wr.reference(s, Fn)
            cases.append((wr, s, ref))
    nodes = (4, 6, 8, 10, 12, 16, 24, 32)
    res: dict[str, Any] = {"nodes": list(nodes)}
    for q in (1.0, 2.0, 3.0):
        errs = []
        for m in nodes:
            us, ws = k.gauss_nodes(m)
            worst = 0.0
            for wr, s, ref in cases:
                p = wr.params.copy()
                p[k.WR_Q] = q
                W, _dW, DP, T, *_ = k.wr_integrals(s, ref["entry_angle"], p, us, ws)
                scale = ref["vertical_force"]
                worst = max(worst, abs(W - ref["vertical_force"]) / scale,
                            abs(DP - ref["drawbar_pull"]) / scale,
                            abs(T - ref["torque"]) / (scale * wheel.radius))
            errs.append(worst)
        res[f"q={q:g}"] = errs
    return res


def bekker_limit(wheel: Wheel) -> dict[str, Any]:
    """theta_m = theta2 = 0: R_s equals Bekker's b k_eq z^(n+1)/(n+1) at the WR sinkage."""
    rows = []
    for name, soil in SOILS.items():
        wr = WongReece(soil, wheel, a0=0.0, a1=0.0)
        keq = soil.k_c / wheel.width + soil.k_phi
        for Fn in (10.0, 20.0, 44.145, 80.0):
            x = wr.solve(0.2, Fn)
            rc = wheel.width * keq * x.sinkage ** (soil.n + 1) / (soil.n + 1)
            rows.append(dict(soil=name, Fn=Fn, z=x.sinkage, R_s=x.resistance, bekker=rc,
                             rel_err=x.resistance / rc - 1.0))
    return {"rows": rows}


def ishigami_curve() -> dict[str, Any]:
    """Ishigami et al. (2007) Toyoura-sand parameter set, longitudinal curves (model only).

    Parameters as quoted from Ishigami et al. 2007 by third-party code (not checked
    against the paper; no measured points are compared): r = 0.09 m, b = 0.11 m,
    W = 64.68 N, c = 0.8 kPa, phi = 37.2 deg, k_c = 1.37e3, k_phi = 8.14e5, n = 1.0,
    a0 = 0.40, a1 = 0.15, k_x = 0.036 m at zero slip angle.
    """
    soil = Soil.from_bekker(n=1.0, k_c=1.37e3, k_phi=8.14e5, c=800.0, phi=math.radians(37.2),
                            K=0.036)
    wheel = Wheel(radius=0.09, width=0.11)
    wr = WongReece(soil, wheel)
    cm = ContactModel(soil, wheel)
    W = 64.68
    s = np.linspace(0.0, 0.9, 19)
    return dict(
        s=s.tolist(),
        wr_dp_over_W=[wr.solve(float(x), W).drawbar_pull / W for x in s],
        wr_T=[wr.solve(float(x), W).torque for x in s],
        bj_dp_over_W=[(cm.traction(float(x), W) - cm.rolling_resistance(W)) / W for x in s],
        wr_z_s0=wr.solve(0.0, W).sinkage,
    )


def timing(wheel: Wheel) -> dict[str, float]:
    """Per-call time of the plant kernel, warm-started, on the paper's sand [us]."""
    wr = WongReece(SOILS["paper-dry-sand"], wheel)
    p = wr.params.copy()
    p[k.WR_TOL] = 1e-8
    z = k.wr_wheel_forces(0.2, FN, -1.0, p)[0]
    n = 20000
    slips = 0.2 + 1e-4 * np.sin(np.arange(n) * 0.01)
    t0 = time.perf_counter()
    for s in slips:
        z = k.wr_wheel_forces(float(s), FN, z, p)[0]
    return {"wr_wheel_forces_warm_us": (time.perf_counter() - t0) / n * 1e6}


def _style(ax: Any, xlabel: str, ylabel: str, title: str, grid_which: str = "major") -> None:
    """The axes of one panel: its labels, a 9-point title, an 8-point legend, a light grid."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which=grid_which)


def _save(fig: Any, path: Path) -> None:
    """Write a figure (90 dpi, tight layout) and free it."""
    fig.tight_layout()
    save_figure(fig, path, dpi=90)


def plot_models(data: dict[str, Any], path: Path) -> None:
    fig, axes = plt.subplots(len(SOILS), 4, figsize=(14, 3.0 * len(SOILS)), sharex=True)
    for row, (name, d) in enumerate(data.items()):
        c = d["curves"]
        s = np.array(c["s"])
        panels = [("DP [N]", "dp", 1.0), ("T [N m]", "T", 1.0), ("z [mm]", "z", 1e3),
                  ("F_t [N]", "ft", 1.0)]
        for col, (label, key, f) in enumerate(panels):
            ax = axes[row, col]
            ax.plot(s, np.array(c["bj_" + key]) * f, "C0-", label="Bekker/Janosi (paper)")
            ax.plot(s, np.array(c["wr_" + key]) * f, "C3-", label="Wong-Reece")
            ax.axvline(0.0, color="0.8", lw=0.8)
            ax.axhline(0.0, color="0.8", lw=0.8)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(label.split(" ")[0])
            if row == len(SOILS) - 1:
                ax.set_xlabel("slip s [-]")
        axes[row, 0].text(0.02, 0.92, name, transform=axes[row, 0].transAxes, fontsize=9,
                          va="top")
    axes[0, 0].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"Paper wheel (R = 0.10 m, b = 0.06 m), Fn = {FN} N")
    _save(fig, path)


def plot_convergence(conv: dict[str, Any], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, style in (("q=1", "o-"), ("q=2", "s-"), ("q=3", "^-")):
        ax.semilogy(conv["nodes"], conv[key], style, label=f"power map {key}"
                    + (" (none)" if key == "q=1" else ""))
    ax.axvline(k.WR_NODES, color="0.5", ls="--", lw=0.8, label=f"WR_NODES = {k.WR_NODES}")
    _style(ax, "Gauss-Legendre nodes per interval", "worst error / W (W, DP, T/R)",
           "Quadrature against scipy.quad (5 soils, s in [-1, 1])", grid_which="both")
    _save(fig, path)


def plot_limits(bek: dict[str, Any], ish: dict[str, Any], path: Path) -> None:
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for name in SOILS:
        rows = [r for r in bek["rows"] if r["soil"] == name]
        a1.plot([r["z"] * 1e3 for r in rows], [r["bekker"] for r in rows], "k-", lw=0.8)
        a1.plot([r["z"] * 1e3 for r in rows], [r["R_s"] for r in rows], "o", label=name)
    _style(a1, "sinkage z [mm]", "compaction resistance [N]",
           "theta_m = theta2 = 0: R b int sigma sin (dots)\n"
           "vs Bekker b k_eq z^(n+1)/(n+1) (lines)")
    a2.plot(ish["s"], ish["wr_dp_over_W"], "C3-", label="Wong-Reece (this model)")
    a2.plot(ish["s"], ish["bj_dp_over_W"], "C0-", label="Bekker/Janosi (paper's model)")
    _style(a2, "slip s [-]", "DP / W [-]",
           "Ishigami et al. 2007 Toyoura-sand parameters, W = 64.68 N\n"
           "(model curves only: no measured points available here)")
    _save(fig, path)


def main(argv: list[str] | None = None) -> None:
    from .study_cli import study_parser

    ap = study_parser(__doc__)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/wong_reece"))
    args = ap.parse_args(argv)
    from planar_sim.runner import write_text_atomic

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    wheel = Wheel.paper()
    slips = np.round(np.concatenate([np.linspace(-1.0, 0.0, 21), np.linspace(0.02, 0.98, 25)]),
                     6)
    data = compare_models(wheel, slips)
    conv = convergence(wheel)
    bek = bekker_limit(wheel)
    ish = ishigami_curve()
    plot_models(data, out / "models.png")
    plot_convergence(conv, out / "convergence.png")
    plot_limits(bek, ish, out / "limits.png")
    summary = {
        "command": "python -m analysis.wong_reece_curves --out docs/figures/wong_reece",
        "Fn": FN,
        "wheel": dict(radius=wheel.radius, width=wheel.width),
        "nodes_per_interval": k.WR_NODES,
        "map_power": k.WR_MAP_POWER,
        "soils": {n: {kk: v for kk, v in d.items() if kk != "curves"} for n, d in data.items()},
        "curves": {n: d["curves"] for n, d in data.items()},
        "convergence": conv,
        "bekker_limit": bek,
        "ishigami_2007_parameters": ish,
        "timing": timing(wheel),
    }
    write_text_atomic(out / "wong_reece.json", json.dumps(summary, indent=1))
    for name, d in data.items():
        print(f"{name}: z_bj = {d['bj']['z'] * 1e3:.3f} mm, z_wr(0) = "
              f"{d['wr_s0']['z'] * 1e3:.3f} mm, R_r = {d['bj']['R_r']:.3f} N, "
              f"-DP_wr(0) = {-d['wr_s0']['dp']:.3f} N (x{d['rr_ratio']:.3f}), "
              f"DP=0 at s_bj = {d['bj_zero_dp_slip']}, s_wr = {d['wr_zero_dp_slip']}")
    print("convergence:", {kk: [f"{e:.1e}" for e in v] for kk, v in conv.items() if kk != "nodes"})
    print("timing:", summary["timing"])


if __name__ == "__main__":
    main()
