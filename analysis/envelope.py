r"""The achievable envelope (issue 16): the offline optimum of a bend on the controller's
planar model, and the achievable region over the small stability map.

For one bend (a ``right-bend`` reference at a cruise speed and a minimum radius) and one
soil, :func:`solve_bend` solves the offline optimal control problem on the controller's
planar model with its force envelope, with perfect foresight:

* **state** (path frame): arc position s [m], signed distance d [m] (> 0 left), heading
  relative to the path e_psi [rad], body velocity u, w [m/s], yaw rate r [rad/s], the four
  lateral patch displacements d_l [m] and the rim speeds W = R omega [m/s] of the right
  and of the left wheels;
* **inputs**: the motor torques of the right and of the left wheels [N m] (the two wheels
  of a side get the same torque), piecewise constant, ``|Gamma| <= T_max``;
* **dynamics**: those of :mod:`qprover.predictive.model` (the plant's wheel and body
  laws, ``docs/theory.md``) with the wheel spin itself, ``J dW/dt = R (Gamma - R F_t(s))``,
  in place of the slip servo: Eq. 1 corrected, Eq. 5 (odd), Eq. 3 with R_r on the side of
  travel, the lateral relaxation and Eq. 6 corrected; the path frame adds ``s' = (u cos
  e_psi - w sin e_psi) / (1 - kappa d)``, ``d' = u sin e_psi + w cos e_psi``, ``e_psi' = r
  - kappa s'``;
* **smoothing** (so that IPOPT sees twice-differentiable functions): every ``|x|`` is
  ``sqrt(x^2 + eps^2)`` and every ``sign(x)`` is ``x / sqrt(x^2 + eps^2)`` (eps = 1e-3 in
  the unit of x), ``max(a, b) = (a + b + |a - b|) / 2`` with that ``|.|`` (the slip's
  denominator and the rolling speed), the side of R_r is ``tanh(v / 0.05 m/s)``; the
  plant's clip of the slip to [-1, 1] is a constraint ``|s| <= 1`` at every collocation
  point (beyond it the smoothed Eq. 5 would give more than F_tmax), and the plastic limit
  of d_l (5 d_ls) is left out: beyond it Eq. 6 is saturated to within 0.7 %, and an
  unclipped d_l only relaxes later (``d_l_max_over_d_ls`` in each record);
* **manoeuvre**: from steady straight running at the cruise speed on the path, 0.3 s
  before the bend, to 2 s after it; the rover must keep the reference's pace, ``s(t) >=
  s*(t) - lag_max`` (lag_max = 1 m: a rover that stalls or gives up speed to hold the
  path falls behind and violates it), and ``|e_psi| <= pi / 2``;
* **objective**: ``max_t |d| ^ 2 T + int d^2 dt`` (the largest cross-track error first,
  then the rms) plus a small penalty on torque steps;
* **transcription**: direct collocation, Radau of degree 3, on intervals of at most
  0.05 s (150 at most), CasADi's Opti with IPOPT (MUMPS).

The point is *achievable* when IPOPT converges and the optimum's largest cross-track
error is within the 1 m corridor. IPOPT is a local solver: an achievable verdict is a
certificate (a trajectory of the model that does it), a failed solve is evidence, not a
proof, of the contrary.

Run it::

    .venv/bin/python -m analysis.envelope --map results/map-predictive \
        --spec docs/figures/predictive/map-small.toml --out docs/figures/predictive

which solves the paper's bend and every point of the map's grid (paper's sand), writes
``envelope.json`` (one record per point), ``map_achievable.png`` (the map's verdicts per
stack with the achievable region outlined) and ``bend_overlay.png`` (the optimum's path on
the paper's bend next to the stacks'), and prints, per stack, the share of achievable
points on which it is stable.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from qprover.terramechanics import SLIP_SPEED_FLOOR, ContactModel, ContactPatch, Soil
from qprover.trajectory import RightBend
from qprover.vehicle import VehicleParams

__all__ = ["EnvelopeResult", "achievable_shares", "planar_dynamics", "plot_achievable",
           "solve_bend"]

EnvelopeResult = dict[str, Any]

_EPS = 1e-3


def _casadi() -> Any:
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - the extra is missing
        raise ImportError('analysis.envelope needs casadi: pip install "qprover[envelope]"'
                          ) from exc
    return casadi


def planar_dynamics(vehicle: VehicleParams, patch: ContactPatch,
                    kappa: Callable[[Any], Any]) -> tuple[Any, Any]:
    """The smoothed planar model of the offline optimum, as CasADi functions.

    The dynamics of the module docstring (the wheel spin and the body, Eqs. 1, 3, 5 and
    6 corrected, the lateral relaxation by ``max(|R omega|, |v_x|)``, in the path frame
    of curvature ``kappa(s)``), written symbolically because IPOPT needs them so; the
    compiled kernels of :mod:`qprover.physics` are the same equations unsmoothed, and
    ``tests/test_envelope.py`` checks the two against each other where the smoothing is
    negligible.

    Parameters
    ----------
    vehicle : VehicleParams
        The rover.
    patch : ContactPatch
        The contact of each wheel at its static load (F_m, l/K, R_r, l, mu_ls F_n, d_ls).
    kappa : callable
        Curvature [1/m] of the path at arc length s [m], on CasADi symbols.

    Returns
    -------
    (casadi.Function, casadi.Function)
        ``f(x, u)``, the time derivative of the 12 states for the two side torques
        [N m], and ``slip(x)``, the right and the left slips [-].
    """
    ca = _casadi()
    v, p = vehicle, patch
    m_tot = v.total_mass
    iz = v.yaw_inertia
    R = v.radius
    J = v.J
    a = v.a
    b = v.b
    f_m = p.F_m
    lk = p.l_over_K
    rr = p.R_r
    L = p.l
    mu_fn = p.mu_ls * p.Fn
    d_ls = p.d_ls
    floor = SLIP_SPEED_FLOOR
    xs_w = [-a, a, a, -a]  # wheel x positions, wheels 1-4
    side = [0, 0, 1, 1]

    def sabs(x: Any, eps: float = _EPS) -> Any:
        return ca.sqrt(x * x + eps * eps)

    def smax(x: Any, y: Any, eps: float = _EPS) -> Any:
        return 0.5 * (x + y + sabs(x - y, eps))

    def traction(s: Any) -> Any:
        y = s * lk
        ay = sabs(y)
        g = 1.0 - (1.0 - ca.exp(-ay)) / ay
        return f_m * g * y / ay

    X = ca.SX.sym("x", 12)
    U = ca.SX.sym("u", 2)
    s_, d_, e_, u_, w_, r_ = (X[i] for i in range(6))
    dl = [X[6 + i] for i in range(4)]
    W = [X[10], X[11]]
    dp = []
    dW = []
    for j in range(2):
        vx = u_ + r_ * b if j == 0 else u_ - r_ * b
        den = smax(smax(sabs(W[j]), sabs(vx)), floor)
        sl = (W[j] - vx) / den
        ft = traction(sl)
        dW.append(R * (U[j] - R * ft) / J)
        dp.append(ft - ca.tanh(vx / 0.05) * rr)
    fy = 0
    mz = 2.0 * b * (dp[0] - dp[1])
    ddl = []
    for i in range(4):
        j = side[i]
        vx = u_ + r_ * b if j == 0 else u_ - r_ * b
        vy = w_ + r_ * xs_w[i]
        v_roll = smax(sabs(W[j]), sabs(vx))
        ddl.append(vy - v_roll / L * dl[i])
        ad = sabs(dl[i], 1e-6)
        fl = -(dl[i] / ad) * mu_fn * (1.0 - ca.exp(-ad / d_ls))
        fy += fl
        mz += xs_w[i] * fl
    k = kappa(s_)
    sdot = (u_ * ca.cos(e_) - w_ * ca.sin(e_)) / (1.0 - k * d_)
    f = ca.vertcat(
        sdot,
        u_ * ca.sin(e_) + w_ * ca.cos(e_),
        r_ - k * sdot,
        2.0 * (dp[0] + dp[1]) / m_tot + r_ * w_,
        fy / m_tot - r_ * u_,
        mz / iz,
        *ddl,
        *dW,
    )
    F = ca.Function("f", [X, U], [f])
    slip_fn = ca.Function("slip", [X], [ca.vertcat(*[
        (W[j] - (u_ + r_ * b if j == 0 else u_ - r_ * b))
        / smax(smax(sabs(W[j]), sabs(u_ + r_ * b if j == 0 else u_ - r_ * b)), floor)
        for j in range(2)])])

    return F, slip_fn


def solve_bend(
    cruise_speed: float,
    radius: float,
    soil: Soil | None = None,
    vehicle: VehicleParams | None = None,
    *,
    accel: float = 1.0,
    clothoid_length: float = 0.3,
    before_s: float = 0.3,
    after_s: float = 2.0,
    lag_max: float = 1.0,
    max_dt: float = 0.05,
    max_intervals: int = 150,
    max_iter: int = 1500,
) -> EnvelopeResult:
    """The offline optimum of one bend (module docstring): a record with the verdict,
    the optimum's largest and rms cross-track error [m] over the window, IPOPT's status,
    the solve time and the optimal trajectory (``t``, ``s``, ``d``, ``x``, ``y``)."""
    ca = _casadi()
    v = vehicle or VehicleParams.paper()
    soil = soil or Soil.paper_dry_sand()
    p = ContactModel(soil, v.wheel).patch(v.normal_load)
    vc = float(cruise_speed)
    lead_in = vc * vc / (2.0 * accel) + vc * 0.33
    run_out = vc * (after_s + 2.0) + 1.0
    ref = RightBend(cruise_speed=vc, radius=radius, accel=accel, lead_in=lead_in,
                    clothoid_length=clothoid_length, run_out=run_out)
    s_b0 = lead_in
    s_b1 = ref.length - run_out
    t0 = ref.time_at(s_b0) - before_s
    t1 = ref.time_at(s_b1) + after_s
    T = t1 - t0
    n_int = min(max_intervals, max(10, math.ceil(T / max_dt)))
    h = T / n_int
    s_start = float(ref.sample(t0).s_arc)
    # curvature along the path, exact for straights, clothoids and arcs (piecewise linear)
    grid = np.linspace(s_start - 1.0, s_start + vc * T + 3.0, 4000)
    kap = np.array([ref.path.pose(float(s))[3] for s in grid])
    kappa = ca.interpolant("kappa", "linear", [grid], kap)

    F, slip_fn = planar_dynamics(v, p, kappa)
    d_ls = p.d_ls
    R = v.radius
    rr = p.R_r

    # Radau collocation, degree 3
    deg = 3
    tau = np.append(0.0, ca.collocation_points(deg, "radau"))
    C = np.zeros((deg + 1, deg + 1))
    D = np.zeros(deg + 1)
    for j in range(deg + 1):
        coeff = np.poly1d([1.0])
        for r in range(deg + 1):
            if r != j:
                coeff *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
        D[j] = coeff(1.0)
        pder = np.polyder(coeff)
        for r in range(deg + 1):
            C[j, r] = pder(tau[r])

    opti = ca.Opti()
    Xk = opti.variable(12, n_int + 1)
    Xc = [opti.variable(12, deg) for _ in range(n_int)]
    Uk = opti.variable(2, n_int)
    tmax = opti.variable()
    scale = np.array([1.0, 0.1, 0.1, 1.0, 0.1, 1.0, d_ls, d_ls, d_ls, d_ls, 1.0, 1.0])
    cost = 0
    # initial state: on the path, straight, steady at the cruise speed
    opti.subject_to(Xk[0:10, 0] == np.array([s_start, 0, 0, vc, 0, 0, 0, 0, 0, 0]))
    w_roll = vc * 1.05
    for kk in range(n_int):
        xk = Xk[:, kk]
        xe = D[0] * xk
        for j in range(1, deg + 1):
            xp = C[0, j] * xk
            for r in range(deg):
                xp = xp + C[r + 1, j] * Xc[kk][:, r]
            fj = F(Xc[kk][:, j - 1], Uk[:, kk])
            opti.subject_to((h * fj - xp) / scale == 0)
            opti.subject_to(opti.bounded(-1.0, slip_fn(Xc[kk][:, j - 1]), 1.0))
            xe = xe + D[j] * Xc[kk][:, j - 1]
            dj = Xc[kk][1, j - 1]
            cost += h * (1.0 / deg) * dj * dj
        opti.subject_to((Xk[:, kk + 1] - xe) / scale == 0)
        tk = t0 + (kk + 1) * h
        s_ref = float(ref.sample(tk).s_arc)
        opti.subject_to(Xk[0, kk + 1] >= s_ref - lag_max)
        opti.subject_to(opti.bounded(-tmax, Xk[1, kk + 1], tmax))
        opti.subject_to(opti.bounded(-math.pi / 2, Xk[2, kk + 1], math.pi / 2))
        if kk > 0:
            du = Uk[:, kk] - Uk[:, kk - 1]
            cost += 1e-4 * ca.sumsqr(du)
    opti.subject_to(opti.bounded(-v.torque_limit, Uk, v.torque_limit))
    opti.subject_to(tmax >= 0)
    opti.minimize(tmax * tmax * T + cost)
    # initial guess: the reference
    for kk in range(n_int + 1):
        tk = t0 + kk * h
        rp = ref.sample(tk)
        kap_k = ref.path.pose(float(rp.s_arc))[3]
        guess = [rp.s_arc, 0, 0, vc, 0, vc * kap_k, 0, 0, 0, 0, w_roll, w_roll]
        opti.set_initial(Xk[:, kk], guess)
        if kk < n_int:
            opti.set_initial(Xc[kk], np.tile(np.array(guess)[:, None], (1, deg)))
    opti.set_initial(Uk, R * (rr + 1.0))
    opti.set_initial(tmax, 0.1)
    opti.solver("ipopt", {"print_time": False},
                {"print_level": 0, "max_iter": max_iter, "tol": 1e-6,
                 "acceptable_tol": 1e-4, "sb": "yes"})
    t_start = time.perf_counter()
    try:
        sol = opti.solve()
        stats = sol.stats()
        xv = np.asarray(sol.value(Xk))
        uv = np.asarray(sol.value(Uk))
        ok = bool(stats["success"])
        status = str(stats["return_status"])
    except RuntimeError:
        stats = opti.stats()
        xv = np.asarray(opti.debug.value(Xk))
        uv = np.asarray(opti.debug.value(Uk))
        ok = False
        status = str(stats.get("return_status", "failed"))
    wall = time.perf_counter() - t_start
    tt = t0 + h * np.arange(n_int + 1)
    dd = xv[1]
    ss = xv[0]
    poses = np.array([ref.path.pose(float(si)) for si in ss])
    px = poses[:, 0] - np.sin(poses[:, 2]) * dd
    py = poses[:, 1] + np.cos(poses[:, 2]) * dd
    slips = np.array([np.asarray(slip_fn(xv[:, i])).ravel() for i in range(n_int + 1)])
    lag = np.array([float(ref.sample(float(t)).s_arc) for t in tt]) - ss
    max_d = float(np.max(np.abs(dd)))
    return {
        "cruise_speed_mps": vc, "radius_m": float(radius), "soil": soil.name
        if hasattr(soil, "name") else "soil",
        "solved": ok, "status": status, "achievable": bool(ok and max_d <= 1.0),
        "max_cross_track_m": max_d, "rms_cross_track_m": float(np.sqrt(np.mean(dd * dd))),
        "final_lag_m": float(lag[-1]), "max_lag_m": float(np.max(lag)),
        "slip_max": float(np.max(np.abs(slips))),
        "d_l_max_over_d_ls": float(np.max(np.abs(xv[6:10]))) / d_ls,
        "torque_max_Nm": float(np.max(np.abs(uv))), "window_s": [t0, t1],
        "intervals": n_int, "wall_s": wall, "iterations": int(stats.get("iter_count", -1)),
        "t": tt.tolist(), "s": ss.tolist(), "d": dd.tolist(), "x": px.tolist(),
        "y": py.tolist(),
    }


def achievable_shares(env: list[EnvelopeResult], table: Any) -> dict[str, dict[str, Any]]:
    """Per stack of the map's table (``map.parquet`` as a DataFrame): how many of the
    achievable points it is stable on, and the share."""
    ach = {(round(e["cruise_speed_mps"], 6), round(e["radius_m"], 6)) for e in env
           if e["achievable"]}
    out: dict[str, dict[str, Any]] = {}
    for stack, g in table.groupby("stack"):
        pts = [(round(float(r.cruise_speed_mps), 6), round(float(r.radius_m), 6), bool(r.stable))
               for r in g.itertuples()]
        on = [st for (vv, rr, st) in pts if (vv, rr) in ach]
        out[str(stack)] = {"achievable_points": len(on), "stable_on_achievable": int(sum(on)),
                           "share": (sum(on) / len(on)) if on else math.nan,
                           "stable_points": int(sum(st for *_, st in pts)),
                           "points": len(pts)}
    return out


def _short(failure: Any) -> str:
    """A cell label for a failure of the map."""
    text = str(failure or "unstable")
    for key, label in (("stall", "stall"), ("cross-track", "off path"),
                       ("runaway", "runaway"), ("heading", "heading")):
        if key in text:
            return label
    return text[:10]


def plot_achievable(env: list[EnvelopeResult], table: Any, path: Path) -> Path:
    """The map's verdicts per stack (one panel each: stable cells filled) with the
    offline optimum's achievable region outlined."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    speeds = sorted({round(e["cruise_speed_mps"], 6) for e in env})
    radii = sorted({round(e["radius_m"], 6) for e in env})
    ach = {(round(e["cruise_speed_mps"], 6), round(e["radius_m"], 6)): e["achievable"]
           for e in env}
    stacks = sorted(table["stack"].unique())
    fig, axes = plt.subplots(1, len(stacks), figsize=(4.2 * len(stacks), 3.8), squeeze=False)
    for ax, stack in zip(axes[0], stacks, strict=True):
        g = table[table["stack"] == stack]
        for r in g.itertuples():
            i = speeds.index(round(float(r.cruise_speed_mps), 6))
            j = radii.index(round(float(r.radius_m), 6))
            color = "#4caf50" if bool(r.stable) else "#e57373"
            ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, color=color, alpha=0.8))
            label = "stable" if bool(r.stable) else _short(r.failure)
            ax.text(i, j, label, ha="center", va="center", fontsize=7)
        for (vv, rr), ok in ach.items():  # outline of the achievable cells
            if not ok:
                continue
            i, j = speeds.index(vv), radii.index(rr)
            for di, dj, x0, y0, x1, y1 in ((-1, 0, -.5, -.5, -.5, .5), (1, 0, .5, -.5, .5, .5),
                                           (0, -1, -.5, -.5, .5, -.5), (0, 1, -.5, .5, .5, .5)):
                nb = (speeds[i + di] if 0 <= i + di < len(speeds) else None,
                      radii[j + dj] if 0 <= j + dj < len(radii) else None)
                if not ach.get(nb, False):
                    ax.plot([i + x0, i + x1], [j + y0, j + y1], "k-", lw=2.5)
        ax.set_xticks(range(len(speeds)), [f"{s:g}" for s in speeds])
        ax.set_yticks(range(len(radii)), [f"{r:g}" for r in radii])
        ax.set_xlim(-0.5, len(speeds) - 0.5)
        ax.set_ylim(-0.5, len(radii) - 0.5)
        ax.set_xlabel("cruise speed [m/s]")
        ax.set_ylabel("minimum radius [m]")
        ax.set_title(f"{stack}\n(black outline: achievable, offline optimum)", fontsize=9)
    fig.tight_layout()
    from planar_sim.plots import save_figure

    return save_figure(fig, path, dpi=110)


def plot_bend_overlay(opt: EnvelopeResult, runs: dict[str, Any], path: Path) -> Path:
    """The paper's bend: the path, each stack's trace and the offline optimum's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 5.0))
    first = next(iter(runs.values()))
    ax.plot(first["ref_x"], first["ref_y"], "k--", lw=1, label="path")
    for name, r in runs.items():
        ax.plot(r["x"], r["y"], lw=1.5, label=name)
    ax.plot(opt["x"], opt["y"], "k-", lw=2.0, alpha=0.6, label="offline optimum")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8)
    ax.set_title("paper's bend: stacks and the offline optimum")
    fig.tight_layout()
    from planar_sim.plots import save_figure

    return save_figure(fig, path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    """Solve the paper's bend and the map's grid; write the records and the figures."""
    from .study_cli import study_parser

    ap = study_parser(__doc__)
    ap.add_argument("--map", type=Path, default=None, help="a stability map's output dir")
    ap.add_argument("--spec", type=Path, default=Path("docs/figures/predictive/map-small.toml"))
    ap.add_argument("--out", type=Path, default=Path("docs/figures/predictive"))
    ap.add_argument("--bend-only", action="store_true")
    ap.add_argument("--overlay-only", action="store_true",
                    help="only the bend overlay, from OUT/bend_optimum.json")
    ap.add_argument("--pace", type=str, default=None,
                    help="comma-separated lag budgets [m]: the paper's bend at each, into "
                         "OUT/bend_pace.json")
    ap.add_argument("--replot", action="store_true",
                    help="only the map figure and shares, from OUT/envelope.json and --map")
    args = ap.parse_args(argv)
    from planar_sim.runner import write_text_atomic

    args.out.mkdir(parents=True, exist_ok=True)
    if args.pace:
        rows = []
        for lag in (float(x) for x in args.pace.split(",")):
            e = solve_bend(1.7, 0.54, lag_max=lag)
            rec = {k: x for k, x in e.items() if k not in ("t", "s", "d", "x", "y")}
            rec["lag_max_m"] = lag
            rows.append(rec)
            print(f"lag <= {lag:g} m: {e['status']}, max |d| {e['max_cross_track_m']:.3f} m, "
                  f"rms {e['rms_cross_track_m']:.3f} m", flush=True)
        write_text_atomic(args.out / "bend_pace.json", json.dumps(rows, indent=1) + "\n")
        return 0
    if args.replot:
        import pandas as pd

        saved = json.loads((args.out / "envelope.json").read_text(encoding="utf-8"))
        grid = [e for e in saved["records"] if e["case"] == "map"]
        table = pd.read_parquet(args.map / "map.parquet")
        table = table[table["soil"] == "paper-dry-sand"]
        saved["shares"] = achievable_shares(grid, table)
        plot_achievable(grid, table, args.out / "map_achievable.png")
        write_text_atomic(args.out / "envelope.json", json.dumps(saved, indent=1) + "\n")
        return 0
    if args.overlay_only:
        overlay(json.loads((args.out / "bend_optimum.json").read_text(encoding="utf-8")),
                args.out / "bend_overlay.png")
        return 0
    records: list[EnvelopeResult] = []
    bend = solve_bend(1.7, 0.54)
    bend["case"] = "paper-right-bend"
    records.append(bend)
    print(f"paper's bend: {bend['status']}, max |d| {bend['max_cross_track_m']:.3f} m, "
          f"rms {bend['rms_cross_track_m']:.3f} m, lag {bend['final_lag_m']:.2f} m, "
          f"{bend['wall_s']:.1f} s", flush=True)
    if not args.bend_only:
        from analysis.stability_map import load_spec

        spec, _, _ = load_spec(args.spec)
        for vv in spec.grid.axis("cruise_speed"):
            for rr in spec.grid.axis("radius"):
                e = solve_bend(vv, rr)
                e["case"] = "map"
                records.append(e)
                print(f"v = {vv:g} m/s, R = {rr:g} m: {e['status']}, achievable "
                      f"{e['achievable']}, max |d| {e['max_cross_track_m']:.3f} m, "
                      f"{e['wall_s']:.1f} s", flush=True)
    summary: dict[str, Any] = {"records": [{k: x for k, x in e.items()
                                            if k not in ("t", "s", "d", "x", "y")}
                                           for e in records]}
    if args.map is not None and not args.bend_only:
        import pandas as pd

        table = pd.read_parquet(args.map / "map.parquet")
        table = table[table["soil"] == "paper-dry-sand"]
        grid = [e for e in records if e["case"] == "map"]
        summary["shares"] = achievable_shares(grid, table)
        plot_achievable(grid, table, args.out / "map_achievable.png")
        for stack, sh in summary["shares"].items():
            print(f"{stack}: stable on {sh['stable_on_achievable']}/{sh['achievable_points']} "
                  f"achievable points ({sh['share']:.0%}); {sh['stable_points']}/"
                  f"{sh['points']} stable in all", flush=True)
    write_text_atomic(args.out / "envelope.json", json.dumps(summary, indent=1) + "\n")
    write_text_atomic(args.out / "bend_optimum.json", json.dumps(bend) + "\n")
    overlay(bend, args.out / "bend_overlay.png")
    return 0


def overlay(bend: EnvelopeResult, path: Path,
            stacks: tuple[str, ...] = ("model-based/qp", "predictive/qp")) -> Path:
    """Run the stacks on the paper's bend and plot them with the optimum
    (:func:`plot_bend_overlay`)."""
    from planar_sim.runner import run_scenario
    from planar_sim.scenario import load_scenario

    sc = load_scenario("paper-right-bend")
    runs = {}
    for stack in stacks:
        r = run_scenario(sc, stack)
        runs[stack] = {k: r[k] for k in ("x", "y", "ref_x", "ref_y")}
    return plot_bend_overlay(bend, runs, path)


if __name__ == "__main__":
    raise SystemExit(main())
