"""The soil estimator on the Wong-Reece plant: the effective contact it finds, and what
that does to the adaptive stacks.

The estimator fits the paper's wheel model (Eq. 5 for the traction seen by the wheel's
spin, R_r for the body) to the rover's own sensors. On the Wong-Reece plant that model
is wrong in its structure, not only in its numbers. This study measures three things:

1. the Wong-Reece wheel's torque (as a force, T / R) and drawbar pull against slip at
   the static load, next to the paper's model on the same soil: where the torque is
   zero (a towed wheel) and how it differs between driving and braking; and how well
   curves of Eq. 5's family (odd, shifted to the towed slip, with a braking branch)
   take that shape;
2. the batch fit (:func:`qprover.estimation.fit_log`, the online estimator's oracle)
   of the log of ``model-based/qp`` over segments of the run: what effective contact
   the data of each phase give;
3. the closed loop: ``model-based/qp`` (the true soil, fixed) against ``adaptive/qp``
   (the same soil as prior, estimated online), and the online estimate against time.

Writes ``estimation.json`` and ``estimation.png``::

    .venv/bin/python -m analysis.wong_reece_estimation --out docs/figures/wong_reece/estimation
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from planar_sim.runner import RunResult, build_soil, run_scenario, write_text_atomic
from planar_sim.scenario import load_scenario
from qprover.estimation import Contact, SoilEstimator, contact_of, fit_log
from qprover.physics import janosi_traction
from qprover.terramechanics import Soil, WongReece
from qprover.vehicle import VehicleParams

__all__ = ["WongReeceEstimation", "estimation_plot", "shape_fits", "torque_curve",
           "wong_reece_estimation"]

SCENARIO = "paper-right-bend-wong-reece"
#: Segments [s] of the run that the batch fit is applied to: before the bend, the bend
#: and its exit, the straight after it, the whole run.
SEGMENTS = ((0.0, 2.5), (2.5, 4.5), (4.5, 6.5), (0.0, 8.0))
SLIPS = (-0.6, -0.3, -0.1, 0.0, 0.1, 0.2, 0.4, 0.6, 0.9, 1.0)


def torque_curve(soil: Soil, vehicle: VehicleParams,
                 slips: tuple[float, ...] = SLIPS) -> dict[str, Any]:
    """The Wong-Reece wheel against the paper's model at the static load (SI units).

    Returns the slips, the Wong-Reece ``T / R`` [N] and drawbar pull [N], the paper's
    traction ``F_t`` [N] (its ``T / R``) and drawbar pull ``F_t - R_r`` [N] (forward
    travel: R_r opposes the travel whatever the slip's sign), and the slip at which the
    Wong-Reece torque is zero (a towed wheel; the paper's is 0). At zero slip the
    Wong-Reece shear displacement ``j = R [(theta1 - theta) - (sin theta1 - sin theta)]``
    is positive over the patch (an arc is longer than the ground it crosses), so a towed
    wheel skids."""
    wr = WongReece(soil, vehicle.wheel)
    c = contact_of(soil, vehicle)
    Fn, R = vehicle.normal_load, vehicle.radius
    s = np.asarray(slips, dtype=float)
    t_wr = np.array([wr.torque(float(x), Fn) / R for x in s])
    dp_wr = np.array([wr.drawbar_pull(float(x), Fn) for x in s])
    ft = np.array([c.traction(float(x)) for x in s])
    towed = float(brentq(lambda x: float(wr.torque(x, Fn)), -0.5, 0.5, xtol=1e-10))
    return {"slip": s.tolist(), "wong_reece_T_over_R_N": t_wr.tolist(),
            "wong_reece_DP_N": dp_wr.tolist(), "paper_F_t_N": ft.tolist(),
            "paper_DP_N": (ft - c.R_r).tolist(), "paper_R_r_N": c.R_r,
            "wong_reece_zero_torque_slip": towed,
            "wong_reece_T_over_R_at_zero_slip_N": float(wr.torque(0.0, Fn) / R)}


#: Eq. 5's traction [N] over an array of slips: the physics kernel, vectorised.
_EQ5 = np.vectorize(lambda s, F_m, l_over_K: janosi_traction(s, F_m, l_over_K)[0],
                    otypes=[float])


def _eq5(s: NDArray[np.float64], F_m: float, l_over_K: float) -> NDArray[np.float64]:
    """Eq. 5, odd in s (:func:`qprover.physics.janosi_traction`)."""
    return np.asarray(_EQ5(s, F_m, l_over_K))


def shape_fits(soil: Soil, vehicle: VehicleParams,
               slips: NDArray[np.float64] | None = None) -> list[dict[str, Any]]:
    """How well curves of Eq. 5's family take the Wong-Reece torque curve's shape.

    Least squares on ``T / R`` [N] of the Wong-Reece wheel at the static load, over the
    driving side (s in [0, 1]) and over s in [-0.6, 1], of three curves: Eq. 5 as the
    paper writes it (odd in s); Eq. 5 about a shifted origin s0 (``F(s - s0)``, s0
    fitted: the towed wheel's slip); and, over the whole range, the shifted curve with
    its own (F_m, l/K) on each side of s0 (driving, braking). Each fit starts from the
    soil's own contact. Returns, per curve and range, the rms error [N] and the fitted
    parameters (a branch that the data make linear has F_m large and l/K small)."""
    from scipy.optimize import least_squares

    s_all = np.linspace(-0.6, 1.0, 33) if slips is None else np.asarray(slips, dtype=float)
    wr = WongReece(soil, vehicle.wheel)
    y_all = np.array([wr.torque(float(x), vehicle.normal_load) / vehicle.radius
                      for x in s_all])
    c = contact_of(soil, vehicle)
    p0 = [math.log(c.F_m), math.log(c.l_over_K)]

    def odd(p: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
        return _eq5(s, math.exp(p[0]), math.exp(p[1]))

    def shifted(p: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
        return _eq5(s - p[2], math.exp(p[0]), math.exp(p[1]))

    def two_branches(p: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.where(s >= p[4], _eq5(s - p[4], math.exp(p[0]), math.exp(p[1])),
                        _eq5(s - p[4], math.exp(p[2]), math.exp(p[3])))

    curves = (("odd (Eq. 5)", odd, p0), ("shifted to s0", shifted, [*p0, 0.0]),
              ("shifted, driving and braking branches", two_branches, [*p0, *p0, 0.0]))
    out = []
    for label, keep, n in (("driving, s in [0, 1]", s_all >= 0.0, 2),  # no braking data
                           ("s in [-0.6, 1]", np.ones_like(s_all, dtype=bool), 3)):
        s, y = s_all[keep], y_all[keep]
        for name, f, start in curves[:n]:
            sol = least_squares(lambda p, f=f, s=s, y=y: f(p, s) - y, start)
            params = {"F_m_N": math.exp(sol.x[0]), "l_over_K": math.exp(sol.x[1])}
            if len(sol.x) == 3:
                params["s0"] = float(sol.x[2])
            if len(sol.x) == 5:
                params.update(braking_F_m_N=math.exp(sol.x[2]),
                              braking_l_over_K=math.exp(sol.x[3]), s0=float(sol.x[4]))
            out.append({"range": label, "curve": name,
                        "rms_N": float(np.sqrt(np.mean(sol.fun**2))), **params})
    return out


@dataclass(frozen=True)
class WongReeceEstimation:
    """What :func:`wong_reece_estimation` measured (SI units).

    Attributes
    ----------
    curve : dict
        :func:`torque_curve` on the scenario's soil.
    shapes : list of dict
        :func:`shape_fits` on the scenario's soil.
    prior : Contact
        The estimator's prior: the scenario's soil in the paper's model.
    fits : list of dict
        Per segment of :data:`SEGMENTS`: ``t0``, ``t1`` [s], the batch fit's contact,
        ``F_tmax`` [N], samples, cost per sample, and whether F_m sits at its upper bound.
    runs : dict
        Per stack: stable, failure time [s], rms and max cross-track [m], energy [J].
    t : ndarray
        Time of the adaptive run [s].
    estimate : dict of ndarray
        The adaptive run's ``ctrl_est_F_m``, ``ctrl_est_l_over_K``, ``ctrl_est_F_tmax``.
    at_bound_s : float
        Time [s] the online estimate of F_m spent at its upper bound.
    first_at_bound_s : float or None
        When [s] the online estimate of F_m first reached its upper bound (None: never).
    """

    curve: dict[str, Any]
    shapes: list[dict[str, Any]]
    prior: Contact
    fits: list[dict[str, Any]]
    runs: dict[str, dict[str, Any]]
    t: NDArray[np.float64]
    estimate: dict[str, NDArray[np.float64]]
    at_bound_s: float
    first_at_bound_s: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the time series left out)."""
        return {"scenario": SCENARIO, "curve": self.curve, "shape_fits": self.shapes,
                "prior": {"F_m": self.prior.F_m, "l_over_K": self.prior.l_over_K,
                          "R_r": self.prior.R_r, "F_tmax": self.prior.F_tmax},
                "batch_fits": self.fits, "runs": self.runs,
                "online_F_m_at_upper_bound_s": self.at_bound_s,
                "online_F_m_first_at_upper_bound_s": self.first_at_bound_s}


def _run_summary(res: RunResult) -> dict[str, Any]:
    m = res.metrics
    return {"stable": bool(m.stable), "failure": m.failure, "fails_at_s": m.diverged_at_s,
            "rms_cross_track_m": m.rms_cross_track_m, "max_cross_track_m": m.max_cross_track_m,
            "energy_J": m.energy_J}


def wong_reece_estimation(scenario: str = SCENARIO) -> WongReeceEstimation:
    """Run the study (two closed-loop runs and four batch fits; about a minute)."""
    v = VehicleParams.paper()
    sc = load_scenario(scenario)
    soil = build_soil(sc.terrain.soil, "terrain.soil")
    prior = build_soil(sc.estimate, "estimate") if sc.estimate is not None else soil
    fixed = run_scenario(sc, "model-based/qp")
    adaptive = run_scenario(sc, "adaptive/qp")
    df = fixed.to_pandas()
    f_hi = SoilEstimator(v, prior).bounds["F_m"][1]
    fits = []
    for t0, t1 in SEGMENTS:
        seg = df[(df["t"] >= t0) & (df["t"] < t1)]
        f = fit_log(seg, v, prior, prior_weight=1.0)
        c = f.contact
        fits.append({"t0": t0, "t1": t1, "F_m_N": c.F_m, "l_over_K": c.l_over_K,
                     "R_r_N": c.R_r, "F_tmax_N": c.F_tmax, "samples": f.samples,
                     "cost_per_sample": f.cost / max(f.samples, 1),
                     "F_m_at_upper_bound": bool(c.F_m >= f_hi * (1.0 - 1e-9))})
    t = np.asarray(adaptive["t"], dtype=float)
    est = {k: np.asarray(adaptive[f"ctrl_est_{k}"], dtype=float)
           for k in ("F_m", "l_over_K", "F_tmax")}
    dt = float(np.median(np.diff(t)))
    at_upper = est["F_m"] >= f_hi * (1.0 - 1e-9)
    at_bound = float(np.count_nonzero(at_upper) * dt)
    first = float(t[np.argmax(at_upper)]) if at_upper.any() else None
    return WongReeceEstimation(
        curve=torque_curve(soil, v), shapes=shape_fits(soil, v), prior=contact_of(prior, v),
        fits=fits,
        runs={"model-based/qp": _run_summary(fixed), "adaptive/qp": _run_summary(adaptive)},
        t=t, estimate=est, at_bound_s=at_bound, first_at_bound_s=first)


def estimation_plot(data: WongReeceEstimation) -> Any:
    """The figure: torque against slip (Wong-Reece, the prior, the batch fits) and the
    online estimate against time."""
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    s = np.linspace(-0.7, 1.0, 171)
    soil_curve = data.curve
    a.plot(soil_curve["slip"], soil_curve["wong_reece_T_over_R_N"], "ko-", ms=4,
           label="Wong-Reece plant, T / R")
    a.plot(s, [data.prior.traction(float(x)) for x in s], "k:", lw=1.5,
           label="paper's model, F_t (the prior)")
    for k, f in enumerate(data.fits):
        c = Contact(f["F_m_N"], f["l_over_K"], f["R_r_N"])
        a.plot(s, [c.traction(float(x)) for x in s], f"C{k}-", lw=1.2,
               label=f"batch fit, {f['t0']:g}-{f['t1']:g} s")
    a.axhline(0.0, color="0.6", lw=0.8)
    a.axvline(0.0, color="0.6", lw=0.8)
    a.set_xlabel("slip s [-]")
    a.set_ylabel("torque / R [N]")
    a.legend(fontsize=8)
    a.grid(True, alpha=0.3)
    b.plot(data.t, data.estimate["F_tmax"], "C0-", label="online F_tmax [N]")
    b.plot(data.t, data.estimate["F_m"] / 5.0, "C1--", label="online F_m / 5 [N]")
    b.axhline(data.prior.F_tmax, color="k", ls=":", lw=1, label="prior F_tmax")
    fail = data.runs["adaptive/qp"]["fails_at_s"]
    if fail is not None:
        b.axvline(fail, color="C3", lw=1, label="adaptive/qp leaves the corridor")
    b.set_xlabel("t [s]")
    b.set_ylabel("[N]")
    b.legend(fontsize=8)
    b.grid(True, alpha=0.3)
    fig.suptitle(f"The soil estimator on the Wong-Reece plant ({SCENARIO})")
    fig.tight_layout()
    return fig


def main(out: Path, scenario: str = SCENARIO) -> int:
    """Run the study and write ``estimation.json`` and ``estimation.png`` into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    from planar_sim.plots import save_figure

    data = wong_reece_estimation(scenario)
    record = data.to_dict()
    write_text_atomic(out / "estimation.json", json.dumps(record, indent=2))
    save_figure(estimation_plot(data), out / "estimation.png", dpi=110)
    print(json.dumps(record, indent=1))
    return 0


def cli(argv: list[str] | None = None) -> int:
    """The study's command line (``--out``, ``--scenario``)."""
    from .study_cli import study_parser

    ap = study_parser(__doc__)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/wong_reece/estimation"))
    ap.add_argument("--scenario", default=SCENARIO)
    a = ap.parse_args(argv)
    return main(a.out, a.scenario)


if __name__ == "__main__":
    raise SystemExit(cli())
