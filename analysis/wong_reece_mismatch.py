"""Where the controller's soil model is wrong on the Wong-Reece plant: slip, sinkage, lateral.

Runs one stack (default ``model-based/qp``) on a scenario (default ``paper-right-bend``)
with the plant on ``terrain.model = "wong-reece"`` while the controller keeps the paper's
model and its ``[estimate]`` soil, then compares, along the run, what the controller's
model predicts at the plant's true state with what the plant does:

* longitudinal: the plant's drawbar pull against the paper's ``DP(s) = F_t(s) - R_r`` at
  the wheel's true slip (Eqs. 3-5 with the estimate), and the allocation's DP* against
  the drawbar pull the plant then gave;
* sinkage: the Wong-Reece sinkage at the wheel's slip against the controller's static
  sinkage (Eq. 2);
* lateral: the plant's lateral force against the controller's estimate F_l_hat.

Writes ``mismatch.json`` and ``mismatch.png``::

    .venv/bin/python -m analysis.wong_reece_mismatch --out docs/figures/wong_reece/mismatch
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from planar_sim.runner import build_soil, run_scenario, write_text_atomic
from planar_sim.scenario import load_scenario
from qprover.terramechanics import ContactModel, WongReece
from qprover.vehicle import VehicleParams

W = (1, 2, 3, 4)
SLIP_BINS = (-1.0, -0.2, -0.05, 0.05, 0.2, 0.4, 0.6, 0.8, 1.0)


def _stats(err: np.ndarray) -> dict[str, float]:
    return {"mean": float(np.mean(err)), "rms": float(np.sqrt(np.mean(err**2))),
            "p95_abs": float(np.percentile(np.abs(err), 95))}


def mismatch(scenario: str = "paper-right-bend", stack: str = "model-based/qp",
             overrides: tuple[str, ...] = ()) -> dict[str, Any]:
    """Run ``stack`` on the Wong-Reece plant and return the model errors (SI units)."""
    sc = load_scenario(scenario, [*overrides, "terrain.model='wong-reece'"])
    res = run_scenario(sc, stack)
    df = res.to_pandas()
    v = VehicleParams.paper()
    true_soil = build_soil(sc.terrain.soil, "terrain.soil")
    est_soil = build_soil(sc.estimate, "estimate") if sc.estimate is not None else true_soil
    patch = ContactModel(est_soil, v.wheel).patch(v.normal_load)  # the controller's model
    wr = WongReece(true_soil, v.wheel)
    moving = df["vx"].to_numpy() > 0.1  # forward travel: R_r opposes it
    s = np.concatenate([df[f"slip_{i}"].to_numpy()[moving] for i in W])
    dp_plant = np.concatenate([df[f"force_x_{i}"].to_numpy()[moving] for i in W])
    dp_model = np.array([patch.traction(float(x)) for x in s]) - patch.R_r
    dp_star = np.concatenate([df[f"ctrl_DP_{i}"].to_numpy()[moving] for i in W])
    fl_plant = np.concatenate([df[f"force_y_{i}"].to_numpy()[moving] for i in W])
    fl_hat = np.concatenate([df[f"ctrl_F_l_{i}"].to_numpy()[moving] for i in W])
    # Sinkage on a subsample (a solve each): the plant's at the wheel's slip.
    pick = np.linspace(0, len(s) - 1, min(400, len(s))).astype(int)
    z_plant = np.array([wr.solve(float(s[k]), v.normal_load).sinkage for k in pick])
    by_slip = []
    for lo, hi in itertools.pairwise(SLIP_BINS):
        sel = (s >= lo) & (s < hi)
        if sel.sum() < 10:
            continue
        by_slip.append({"slip": [lo, hi], "samples": int(sel.sum()),
                        "dp_plant_minus_model_N": _stats(dp_plant[sel] - dp_model[sel])})
    return {
        "scenario": scenario, "stack": stack, "plant": "wong-reece",
        "stable": bool(res.metrics.stable), "failure": res.metrics.failure,
        "rms_cross_track_m": res.metrics.rms_cross_track_m,
        "samples": len(s),
        "slip": {"median": float(np.median(s)), "p95": float(np.percentile(s, 95))},
        "longitudinal": {
            "dp_plant_minus_model_N": _stats(dp_plant - dp_model),
            "dp_plant_minus_desired_N": _stats(dp_plant - dp_star),
            "by_slip": by_slip,
        },
        "sinkage": {"controller_static_m": patch.z,
                    "plant_median_m": float(np.median(z_plant)),
                    "plant_range_m": [float(z_plant.min()), float(z_plant.max())]},
        "lateral": {"f_plant_minus_estimate_N": _stats(fl_plant - fl_hat),
                    "plant_abs_p95_N": float(np.percentile(np.abs(fl_plant), 95)),
                    "estimate_abs_p95_N": float(np.percentile(np.abs(fl_hat), 95))},
        "_series": {"s": s, "dp_plant": dp_plant, "dp_model": dp_model,
                    "fl_plant": fl_plant, "fl_hat": fl_hat},
    }


def mismatch_plot(data: dict[str, Any]) -> Any:
    """The figure of :func:`mismatch`: DP against slip (plant and the controller's
    model), and the lateral force against its estimate."""
    import matplotlib.pyplot as plt

    ser = data["_series"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(ser["s"], ser["dp_plant"], ".", ms=1, alpha=0.3, label="plant (Wong-Reece)")
    order = np.argsort(ser["s"])
    a.plot(ser["s"][order], ser["dp_model"][order], "k-", lw=1.5,
           label="controller's model, Eqs. 3-5")
    a.set_xlabel("slip s [-]")
    a.set_ylabel("drawbar pull [N]")
    a.legend()
    a.grid(True, alpha=0.3)
    b.plot(ser["fl_hat"], ser["fl_plant"], ".", ms=1, alpha=0.3)
    lim = float(max(np.abs(ser["fl_hat"]).max(), np.abs(ser["fl_plant"]).max()))
    b.plot([-lim, lim], [-lim, lim], "k--", lw=1)
    b.set_xlabel("controller's estimate F_l_hat [N]")
    b.set_ylabel("plant's lateral force [N]")
    b.grid(True, alpha=0.3)
    fig.suptitle(f"{data['stack']} on {data['scenario']}, Wong-Reece plant")
    fig.tight_layout()
    return fig


def main(out: Path, scenario: str, stack: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from planar_sim.plots import save_figure

    data = mismatch(scenario, stack)
    fig = mismatch_plot(data)
    record = {k: v for k, v in data.items() if not k.startswith("_")}
    write_text_atomic(out / "mismatch.json", json.dumps(record, indent=2))
    save_figure(fig, out / "mismatch.png", dpi=110)
    print(json.dumps({k: record[k] for k in ("stable", "longitudinal", "sinkage", "lateral")},
                     indent=1)[:3000])


def cli(argv: list[str] | None = None) -> int:
    """The study's command line (``--out``, ``--scenario``, ``--stack``)."""
    from .study_cli import study_parser

    ap = study_parser(__doc__)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/wong_reece/mismatch"))
    ap.add_argument("--scenario", default="paper-right-bend")
    ap.add_argument("--stack", default="model-based/qp")
    a = ap.parse_args(argv)
    main(a.out, a.scenario, a.stack)
    return 0


if __name__ == "__main__":
    raise SystemExit(cli())
