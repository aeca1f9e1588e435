"""Targets of the online soil estimator and the adaptive stacks (issue 14).

Run: ``.venv/bin/python benchmarks/bench_estimation.py [--quick] [--json PATH]``.

Every run has the issue's noisy sensors (Doppler sigma 0.02 m/s, encoders sigma 0.05 rad/s
quantised at 0.01 rad/s, gyro sigma 0.005 rad/s) and the paper's sand as the prior. The
true soils are presets of Wong's table that the tests and the tuning did not use (the
estimator was tuned on ``rubicon-sandy-loam`` and the tests use it and the paper's sand).

1. **Accuracy** on a straight (1 m/s after a 1 m/s^2 acceleration, 9 s), seeds 1-3: the
   largest relative error of F_t(s) at the static load over s in [0.1, 0.8] after 3 m
   (target 10 %) and at the end (5 %); the error of R_r (15 %).
2. **Bends**: the paper's bend and a bend of radius 1 m at 1.5 m/s; rms cross-track of
   ``adaptive/qp`` (prior the paper's sand) against ``model-based/qp`` given the true
   soil (target: within 20 % + 2 cm) and given the wrong soil (better where that is
   worse than the true soil).
3. **Soil step**: a straight that crosses from one soil onto a patch of another at
   x = 4 m; the distance after the boundary until F_t(s) stays within 10 % (target 2 m).
4. **Cost**: ``adaptive/qp`` against ``model-based/qp`` on the same run, best of N: the
   extra microseconds per control step (target <= 10) and the real-time factor of
   ``adaptive/qp`` (target >= 20x).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from planar_sim.runner import RunResult, build_closed_loop
from planar_sim.scenario import load_scenario
from qprover.estimation import Contact, SoilEstimator, contact_of
from qprover.measurement import Measurement
from qprover.terramechanics import get_preset
from qprover.vehicle import VehicleParams

NOISE = [
    "sensors.encoders.sigma=0.05", "sensors.encoders.quantum=0.01",
    "sensors.ground_velocity.sigma=0.02", "sensors.yaw_rate.sigma=0.005",
]
PRIOR = "paper-dry-sand"
ACCURACY_SOILS = ("lete-sand", "sandy-loam-lll-15", "grenville-loam", "upland-sandy-loam",
                  "clayey-soil-thailand-38", "dry-sand-lll")
BEND_SOILS = ("lete-sand", "grenville-loam", "dry-sand-lll", "upland-sandy-loam")
SLIPS = np.linspace(0.1, 0.8, 29)
V = VehicleParams.paper()


def run(name: str, stack: str, overrides: list[str]) -> RunResult:
    """One scenario run (after the warm-up)."""
    loop = build_closed_loop(load_scenario(name, overrides), stack)
    return loop.run()


def curve_error(c: Contact, truth: Contact) -> float:
    """Largest relative error of F_t(s) over :data:`SLIPS`."""
    return max(abs(c.traction(float(s)) / truth.traction(float(s)) - 1.0) for s in SLIPS)


def contact_at(r: RunResult, k: int) -> Contact:
    """The estimate logged at row k."""
    return Contact(F_m=float(r["ctrl_est_F_m"][k]), l_over_K=float(r["ctrl_est_l_over_K"][k]),
                   R_r=float(r["ctrl_est_R_r"][k]))


def accuracy(soils: tuple[str, ...], seeds: tuple[int, ...]) -> list[dict[str, Any]]:
    """Target 1: the traction curve after 3 m and at the end, R_r at the end."""
    rows = []
    for soil in soils:
        truth = contact_of(get_preset(soil), V)
        for seed in seeds:
            r = run("straight", "adaptive/qp", [
                "duration_s=9.0", f'terrain.soil.preset="{soil}"', f'estimate.preset="{PRIOR}"',
                f"seed={seed}", *NOISE])
            dist = r["x"] - r["x"][0]
            k3 = min(int(np.searchsorted(dist, 3.0)), len(dist) - 1)
            end = contact_at(r, -1)
            row = {"soil": soil, "seed": seed, "status": r.status,
                   "Ft_err_3m": curve_error(contact_at(r, k3), truth),
                   "Ft_err_end": curve_error(end, truth),
                   "Rr_err_end": abs(end.R_r / truth.R_r - 1.0),
                   "t_3m": float(r["t"][k3])}
            rows.append(row)
            print(f"  {soil:24s} seed {seed}: F_t err after 3 m {row['Ft_err_3m']:6.1%}, at "
                  f"9 s {row['Ft_err_end']:6.1%}; R_r err {row['Rr_err_end']:6.1%} "
                  f"[{r.status}]", flush=True)
    return rows


def bends(soils: tuple[str, ...], seed: int = 1) -> list[dict[str, Any]]:
    """Target 2: adaptive/qp against model-based/qp given the true and the wrong soil."""
    cases = {"paper-bend": ("paper-right-bend", []),
             "bend-r1-v1.5": ("paper-right-bend", ["reference.radius=1.0",
                                                   "reference.cruise_speed=1.5"])}
    rows = []
    for label, (name, extra) in cases.items():
        for soil in soils:
            base = [f'terrain.soil.preset="{soil}"', f"seed={seed}", *NOISE, *extra]
            true_r = run(name, "model-based/qp", [*base, f'estimate.preset="{soil}"'])
            wrong_r = run(name, "model-based/qp", [*base, f'estimate.preset="{PRIOR}"'])
            ad_r = run(name, "adaptive/qp", [*base, f'estimate.preset="{PRIOR}"'])
            rms = {k: x.metrics.rms_cross_track_m for k, x in
                   (("true", true_r), ("wrong", wrong_r), ("adaptive", ad_r))}
            status = {k: x.status for k, x in
                      (("true", true_r), ("wrong", wrong_r), ("adaptive", ad_r))}
            within = rms["adaptive"] <= 1.2 * rms["true"] + 0.02
            better = (rms["wrong"] <= rms["true"]) or rms["adaptive"] < rms["wrong"]
            row = {"case": label, "soil": soil, "rms": rms, "status": status,
                   "within_20pc_2cm": bool(within), "better_than_wrong": bool(better)}
            rows.append(row)
            print(f"  {label:13s} {soil:20s}: rms cross-track true {rms['true']:.4f} "
                  f"[{status['true']}], wrong {rms['wrong']:.4f} [{status['wrong']}], "
                  f"adaptive {rms['adaptive']:.4f} [{status['adaptive']}]; within: {within}, "
                  f"better than wrong: {better}", flush=True)
    return rows


def soil_step(first: str, second: str, seed: int = 1) -> dict[str, Any]:
    """Target 3: the distance after a patch boundary (x = 4 m) to track the new soil."""
    x_b = 4.0
    r = run("straight", "adaptive/qp", [
        "duration_s=9.0", f'terrain.soil.preset="{first}"', f'estimate.preset="{PRIOR}"',
        f'terrain.patches=[{{soil = {{preset = "{second}"}}, rectangle = [{x_b}, -5.0, 100.0, '
        f'5.0]}}]', f"seed={seed}", *NOISE])
    truth = contact_of(get_preset(second), V)
    x = r["x"]
    k_b = int(np.searchsorted(x, x_b))
    errs = np.array([curve_error(contact_at(r, k), truth) for k in range(k_b, len(x), 20)])
    xs = x[k_b::20]
    bad = np.nonzero(errs > 0.10)[0]
    if bad.size == 0:
        dist = 0.0
    elif bad[-1] == errs.size - 1:
        dist = float("inf")
    else:
        dist = float(xs[bad[-1] + 1] - x_b)
    out = {"first": first, "second": second, "distance_m": dist,
           "final_err": float(errs[-1]), "status": r.status}
    print(f"  {first} -> {second} at x = {x_b} m: within 10 % after {dist:.2f} m (final "
          f"error {errs[-1]:.1%}) [{r.status}]", flush=True)
    return out


def cost(repeat: int) -> dict[str, Any]:
    """Target 4: the estimator's cost per control step, as a ratio in one process."""
    over = ["duration_s=9.0", f'terrain.soil.preset="{PRIOR}"', *NOISE]
    variants = {"model-based/qp": ("model-based/qp", []),
                "adaptive/qp": ("adaptive/qp", []),
                "adaptive/qp frozen": ("adaptive/qp", ["controller.estimator.frozen=true"])}
    best: dict[str, float] = {}
    rt: dict[str, float] = {}
    for _ in range(repeat):  # interleaved rounds, best of N: the machine's load varies
        for label, (stack, extra) in variants.items():
            loop = build_closed_loop(load_scenario("straight", [*over, *extra]), stack)
            loop.warm_up()
            t0 = time.perf_counter()
            res = loop.run(warm_up=False)
            wall = time.perf_counter() - t0
            if wall < best.get(label, float("inf")):
                best[label] = wall
                rt[label] = res.metrics.realtime_factor
    steps = 9000
    extra_us = (best["adaptive/qp"] - best["model-based/qp"]) / steps * 1e6
    # The estimator alone, replayed on the adaptive run's log: update() for every step
    # plus the stack's rebuilds (count x the cost of one), per control step.
    loop = build_closed_loop(load_scenario("straight", over), "adaptive/qp")
    res = loop.run()
    ctrl: Any = loop.controller
    rebuilds = ctrl.rebuilds  # of the run (the timing below rebuilds again)
    est = SoilEstimator(V, get_preset(PRIOR))
    cols = [res[c] for c in ("t", "meas_vx", "meas_vy", "meas_yaw_rate")]
    w = res.wheels("meas_omega")
    tq = res.wheels("torque")
    ms = [Measurement(t=float(cols[0][k]), x=0.0, y=0.0, psi=0.0, vx=float(cols[1][k]),
                      vy=float(cols[2][k]), yaw_rate=float(cols[3][k]),
                      wheel_speeds=np.ascontiguousarray(w[k])) for k in range(len(w))]
    tqs = [np.ascontiguousarray(x) for x in tq]
    upd = float("inf")
    for _ in range(repeat):
        est.reset()
        t0 = time.perf_counter()
        for m, q in zip(ms, tqs, strict=True):
            est.update(m.t, m, q)
        upd = min(upd, (time.perf_counter() - t0) / len(ms) * 1e6)
    t0 = time.perf_counter()
    for _ in range(50):
        ctrl.apply_soil_estimate()
    rebuild_us = (time.perf_counter() - t0) / 50 * 1e6
    per_step = upd + rebuilds * rebuild_us / len(ms)
    out = {"wall_s": best, "realtime_factor": rt, "extra_us_per_step": extra_us,
           "ratio": best["adaptive/qp"] / best["model-based/qp"],
           "update_us": upd, "rebuilds": rebuilds, "rebuild_us": rebuild_us,
           "estimator_us_per_step": per_step}
    out["frozen_extra_us_per_step"] = (best["adaptive/qp frozen"]
                                       - best["model-based/qp"]) / steps * 1e6
    print(f"  model-based/qp {best['model-based/qp']:.3f} s ({rt['model-based/qp']:.1f}x), "
          f"adaptive/qp {best['adaptive/qp']:.3f} s ({rt['adaptive/qp']:.1f}x): "
          f"+{extra_us:.2f} us per control step (ratio {out['ratio']:.3f}); frozen "
          f"+{out['frozen_extra_us_per_step']:.2f} us", flush=True)
    print(f"  estimator alone: update {upd:.2f} us per step, {rebuilds} rebuilds of "
          f"{rebuild_us:.0f} us: {per_step:.2f} us per control step", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one seed, two soils")
    ap.add_argument("--repeat", type=int, default=3, help="best of N for the cost")
    ap.add_argument("--json", help="write the results to this file")
    ap.add_argument("--only", choices=("accuracy", "bends", "step", "cost"), default=None)
    a = ap.parse_args()
    soils = ACCURACY_SOILS[:2] if a.quick else ACCURACY_SOILS
    seeds = (1,) if a.quick else (1, 2, 3)
    out: dict[str, Any] = {}
    if a.only in (None, "accuracy"):
        print("accuracy (straight, 9 s):")
        out["accuracy"] = accuracy(soils, seeds)
    if a.only in (None, "bends"):
        print("bends:")
        out["bends"] = bends(BEND_SOILS[:1] if a.quick else BEND_SOILS)
    if a.only in (None, "step"):
        print("soil step:")
        out["step"] = [soil_step("dry-sand-lll", "lete-sand"),
                       soil_step("grenville-loam", "dry-sand-lll")]
    if a.only in (None, "cost"):
        print("cost:")
        out["cost"] = cost(a.repeat)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2, default=float)


if __name__ == "__main__":
    main()
