"""Per-call cost and accuracy of every allocator and QP back end, on one problem stream.

Run: ``.venv/bin/python benchmarks/bench_allocation.py [--n 10000] [--quick]``.

The stream (:func:`make_stream`) has ``n`` requests, a third of them saturating:
per-wheel bounds ``-F_tmax - R_r <= DP <= F_tmax - R_r`` around the paper's sand
(F_tmax 15-28 N, R_r 3-10 N), a third of them different per wheel, a quarter
tightened by a motor torque limit of 1.5-5 N m; lateral forces up to 20 N; wrenches
up to 100 N and 30 N m. Prints, for each allocator / back end: median and p99 per call
[us], the ratio of the cvxpy reference's median to it, and the accuracy against
``qp-exact`` (largest wheel-force error [N], largest delivered-wrench error [N, N m],
largest bound violation [N]) and the fallback count. Then a study of OSQP's settings
(tolerances, polishing, eps, warm start, the KKT certificate) on a random and on a
smooth stream, and the targets of issue 4 with the measured numbers.

The back-end rows run with ``interior_shortcut=False, hot_start=False`` (``DIRECT``),
so that every request reaches the back end (what the targets of issue 4 are about);
one more row shows ``qp`` as the control loop uses it, with its certified guesses
(on this stream of unrelated requests the hot start rarely applies).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import per_call_us

from qprover import allocation
from qprover.allocation.exact import SaturatedQPExact, solve_levels
from qprover.allocation.qp import SaturatedQP
from qprover.physics import lateral_moment
from qprover.vehicle import VehicleParams

#: qp options that send every request to the back end.
DIRECT = {"interior_shortcut": False, "hot_start": False}

Request = tuple[list[float], list[float], list[float], list[float]]

VEHICLE = VehicleParams.paper()
A, B = VEHICLE.a, VEHICLE.b


def _bounds(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    per_wheel = rng.random() < 1.0 / 3.0
    k = 4 if per_wheel else 1
    f_tmax = rng.uniform(15.0, 28.0, k)  # [N]
    r_r = rng.uniform(3.0, 10.0, k)  # [N]
    lo = np.broadcast_to(-f_tmax - r_r, 4).copy()
    hi = np.broadcast_to(f_tmax - r_r, 4).copy()
    if rng.random() < 0.25:  # motor torque limit T / R on F_t, so DP in [-T/R - R_r, T/R - R_r]
        t_over_r = rng.uniform(1.5, 5.0, k) / VEHICLE.radius
        lo = np.maximum(lo, np.broadcast_to(-t_over_r - r_r, 4))
        hi = np.minimum(hi, np.broadcast_to(t_over_r - r_r, 4))
    return lo, hi


def _pinv_sides(t_x: float, t_psi: float) -> tuple[float, float]:
    return 0.25 * t_x + 0.25 * t_psi / B, 0.25 * t_x - 0.25 * t_psi / B


def make_stream(n: int, seed: int = 0) -> list[Request]:
    """``n`` random requests (wrench, lateral, lower, upper), a third of them saturating.

    Unsaturating requests are built from an interior point of the box (so the
    pseudo-inverse is feasible); saturating ones are drawn until the pseudo-inverse
    leaves the box.
    """
    rng = np.random.default_rng(seed)
    out: list[Request] = []
    for _ in range(n):
        lo, hi = _bounds(rng)
        lat = rng.uniform(-20.0, 20.0, 4)
        m_lat = lateral_moment(A, *lat)  # A_l F_l, Eq. 18
        if rng.random() < 1.0 / 3.0:
            while True:
                w = np.array([rng.uniform(-100.0, 100.0), rng.uniform(-30.0, 30.0)])
                r, left = _pinv_sides(w[0], w[1] - m_lat)
                x = np.array([r, r, left, left])
                if np.any(x < lo) or np.any(x > hi):
                    break
        else:
            lo_r, hi_r = max(lo[0], lo[1]), min(hi[0], hi[1])
            lo_l, hi_l = max(lo[2], lo[3]), min(hi[2], hi[3])
            r = rng.uniform(0.95 * lo_r, 0.95 * hi_r) if lo_r < hi_r else 0.5 * (lo_r + hi_r)
            left = rng.uniform(0.95 * lo_l, 0.95 * hi_l) if lo_l < hi_l else 0.5 * (lo_l + hi_l)
            w = np.array([2.0 * (r + left), 2.0 * B * (r - left) + m_lat])
        out.append((w.tolist(), lat.tolist(), lo.tolist(), hi.tolist()))
    return out


def make_wide_stream(n: int, seed: int = 2) -> list[Request]:
    """``n`` requests far from the vehicle's: each wheel's box has its centre in
    [-50, 50] N and its half-width in [0.5, 50] N (so lower < upper, boxes of one side
    that need not overlap), lateral forces in [-20, 20] N, wrenches in [-300, 300] N and
    [-100, 100] N m. What :func:`enumeration_study` walks."""
    rng = np.random.default_rng(seed)
    out: list[Request] = []
    for _ in range(n):
        centre = rng.uniform(-50.0, 50.0, 4)
        half = rng.uniform(0.5, 50.0, 4)
        lat = rng.uniform(-20.0, 20.0, 4)
        w = [float(rng.uniform(-300.0, 300.0)), float(rng.uniform(-100.0, 100.0))]
        out.append((w, lat.tolist(), (centre - half).tolist(), (centre + half).tolist()))
    return out


def cells_visited(alloc: SaturatedQPExact, stream: list[Request]) -> list[int]:
    """The cells ``alloc``'s walk visits on each request of ``stream`` (-1: it cycled
    and the enumeration answered)."""
    p = alloc.problem
    visits = []
    for wrench, lat, lo, hi in stream:
        t_psi = wrench[1] - lateral_moment(A, *lat)  # Eq. 19: M* - A_l F_l
        c_r, c_l = p.side_targets(wrench[0], t_psi)
        visits.append(solve_levels(p.alpha, p.beta, p.regularization, c_r, c_l, lo, hi)[1])
    return visits


#: The weight sets of :func:`enumeration_study`: (force, moment) weights.
ENUMERATION_WEIGHTS = {"neutral": None, "moment (1, 4/b)": (1.0, 4.0 / B),
                       "force (3, 1/b)": (3.0, 1.0 / B)}


def enumeration_study(stream: list[Request]) -> dict[str, tuple[float, int]]:
    """``qp-exact``'s walk on ``stream`` per weight set: the share of requests on which
    it cycles and the 81-cell enumeration answers, and the most cells it visited when
    it did not."""
    out = {}
    for name, weights in ENUMERATION_WEIGHTS.items():
        visits = cells_visited(SaturatedQPExact(VEHICLE, weights=weights), stream)
        enumerated = sum(v == -1 for v in visits)
        out[name] = (enumerated / len(stream), max(v for v in visits if v != -1))
    return out


def make_smooth_stream(n: int, seed: int = 1) -> list[Request]:
    """``n`` slowly varying requests (a 1 kHz control loop through a saturating bend)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    out: list[Request] = []
    lo = [-28.6, -28.6, -28.6, -28.6]
    hi = [14.6, 14.6, 14.6, 14.6]
    for k in range(n):
        fx = 40.0 + 35.0 * math.sin(2.0 * math.pi * 0.4 * t[k]) + rng.normal(0.0, 0.5)
        mz = 18.0 * math.sin(2.0 * math.pi * 0.25 * t[k]) + rng.normal(0.0, 0.2)
        lat = [8.0 * math.sin(2.0 * math.pi * 0.3 * t[k] + p) for p in (0.0, 0.5, 1.0, 1.5)]
        out.append(([fx, mz], lat, lo, hi))
    return out


def accuracy(
    alloc: Any, oracle: SaturatedQPExact, stream: list[Request]
) -> tuple[float, float, float, int, float]:
    """Largest |dx| [N], wrench error, bound violation, fallbacks, saturated fraction."""
    At = np.array(VEHICLE.A_t)
    dx = dw = bv = 0.0
    fallbacks = 0
    sat = 0
    for req in stream:
        r = alloc.allocate(*req)
        ref = oracle.allocate(*req)
        dx = max(dx, float(np.max(np.abs(r.forces - ref.forces))))
        dw = max(dw, float(np.max(np.abs(At @ (r.forces - ref.forces)))))
        lo, hi = np.array(req[2]), np.array(req[3])
        bv = max(bv, float(np.max(np.maximum(lo - r.forces, r.forces - hi))))
        fallbacks += bool(r.fallback)
        sat += bool(ref.saturated)
    return dx, dw, max(bv, 0.0), fallbacks, sat / len(stream)


def allocator_rows(n: int) -> list[tuple[str, Any, int]]:
    """The rows of the table: ``(name, allocator, requests timed)``; the accuracy is
    measured on the first ``min(requests, ACCURACY_REQUESTS)``."""
    small = min(n, 300)
    mid = min(n, 2000)
    rows: list[tuple[str, Any, int]] = [
        ("pinv", allocation.get("pinv"), n),
        ("closed-form", allocation.get("closed-form"), n),
        ("qp-exact", allocation.get("qp-exact"), n),
        ("qp [osqp]", allocation.get("qp", **DIRECT), n),
        ("qp [osqp] + hot start, interior shortcut", allocation.get("qp"), n),
        ("qp [cvxpy, Clarabel]", allocation.get("qp", backend="cvxpy", **DIRECT),
         small),
    ]
    import qpsolvers

    for s in sorted(qpsolvers.available_solvers):
        count = mid if s in ("daqp", "quadprog") else small
        rows.append((f"qp [qpsolvers:{s}]",
                     allocation.get("qp", backend=f"qpsolvers:{s}", **DIRECT),
                     count))
    return rows


#: At most this many requests of a row's stream are checked against ``qp-exact``.
ACCURACY_REQUESTS = 3000


def main(n: int = 10_000, quick: bool = False) -> None:
    stream = make_stream(n)
    oracle = SaturatedQPExact(VEHICLE)
    mid = min(n, 2000)
    rows = allocator_rows(n)

    print(f"stream: {n} requests, saturated fraction (qp-exact) measured below")
    results: dict[str, tuple[float, float]] = {}
    print(
        f"{'allocator':26s} {'N':>6s} {'median[us]':>11s} {'p99[us]':>9s} {'x cvxpy':>9s}"
        f" {'max|dx|[N]':>11s} {'wrench err':>11s} {'bound viol':>11s} {'fallb':>6s}"
    )
    lines = []
    for name, alloc, count in rows:
        med, p99 = per_call_us(alloc.allocate, stream[:count])
        results[name] = (med, p99)
        acc_n = count if quick else min(count, ACCURACY_REQUESTS)
        dx, dw, bv, fb, sat = accuracy(alloc, oracle, stream[:acc_n])
        lines.append((name, count, med, p99, dx, dw, bv, fb))
    ref_med = results["qp [cvxpy, Clarabel]"][0]
    for name, count, med, p99, dx, dw, bv, fb in lines:
        print(
            f"{name:26s} {count:6d} {med:11.2f} {p99:9.2f} {ref_med / med:9.0f}"
            f" {dx:11.1e} {dw:11.1e} {bv:11.1e} {fb:6d}"
        )
    _, _, _, _, sat = accuracy(oracle, oracle, stream)
    print("(pinv/closed-form ignore the bounds: their |dx| is the cost of ignoring them)")
    print(f"saturated fraction of the stream (qp-exact): {sat:.3f}")

    # qp-exact: cells visited per call
    ex = SaturatedQPExact(VEHICLE)
    its = cells_visited(ex, stream)
    hist = {k: its.count(k) for k in sorted(set(its))}
    print(f"qp-exact cells visited per call (-1 = exhaustive): {hist}")
    wide = make_wide_stream(3 * n)
    for name, (share, most) in enumeration_study(wide).items():
        print(f"qp-exact on {len(wide)} wide requests, {name} weights: enumeration on "
              f"{100 * share:.1f} %, the walk visited at most {most} cells")

    # ndarray inputs (what a numpy-based controller passes)
    arr_stream = [tuple(np.array(v) for v in req) for req in stream[:mid]]
    med_a, p99_a = per_call_us(ex.allocate, arr_stream)
    print(f"qp-exact with ndarray inputs: median {med_a:.2f} us, p99 {p99_a:.2f} us")

    # qp's certified guesses on a smooth stream (a control loop's): how often the
    # previous active set or the unconstrained optimum answers without OSQP.
    smooth = make_smooth_stream(mid)
    guessing = SaturatedQP()
    med_s, p99_s = per_call_us(guessing.allocate,
                               [tuple(np.array(v) for v in req) for req in smooth])
    print(f"qp with hot start and interior shortcut, smooth stream as arrays: median "
          f"{med_s:.2f} us, p99 {p99_s:.2f} us; hot start {guessing.hot_starts}, interior "
          f"{guessing.interior}, OSQP {guessing.backend.calls} of {guessing.calls} calls")

    _osqp_study(stream[:mid], smooth)

    q_med = results["qp [osqp]"][0]
    e_med = results["qp-exact"][0]
    print("\ntargets (issue 4):")
    print(
        f"  qp on OSQP median <= 25 us      : {q_med:.2f} us  {'met' if q_med <= 25 else 'MISSED'}"
    )
    print(
        f"  qp-exact median <= 5 us         : {e_med:.2f} us  {'met' if e_med <= 5 else 'MISSED'}"
    )
    print(
        f"  qp >= 50x faster than cvxpy     : {ref_med / q_med:.0f}x  "
        f"{'met' if ref_med / q_med >= 50 else 'MISSED'}"
    )
    print(
        f"  qp-exact >= 200x faster than cvxpy: {ref_med / e_med:.0f}x  "
        f"{'met' if ref_med / e_med >= 200 else 'MISSED'}"
    )


def _osqp_study(random: list[Request], smooth: list[Request]) -> None:
    """Accuracy and time of OSQP under several settings, regularizations and weights."""
    print("\nOSQP settings study (against qp-exact with the same eps and weights):")
    print(
        f"{'eps':>7s} {'weights':8s} {'settings':40s} {'stream':7s} {'median[us]':>10s}"
        f" {'iters':>5s} {'max|dx|[N]':>11s} {'wrench':>9s} {'bound':>9s} {'fallb':>6s}"
        f" {'re-solved':>9s}"
    )
    # Raw OSQP settings: no certificate, no empty-set polish (unless named).
    plain = {"polish_unconstrained": False, "certified": False}
    strict = {"eps_abs": 1e-9, "eps_rel": 1e-9, "warm_starting": False, "rho": 0.3,
              "certified": False}
    cases: list[tuple[float, str, dict[str, Any], str]] = [
        (
            1e-3,
            "neutral",
            {**plain, "eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": False,
             "warm_starting": False, "rho": 0.1},
            "OSQP defaults (tol 1e-3, no polish)",
        ),
        (1e-3, "neutral", {**strict, **plain, "eps_abs": 1e-7, "eps_rel": 1e-7},
         "tol 1e-7, polish"),
        (1e-3, "moment", {**strict, **plain, "eps_abs": 1e-7, "eps_rel": 1e-7},
         "tol 1e-7, polish"),
        (1e-3, "moment", {**strict, **plain}, "tol 1e-9, polish"),
        (1e-3, "neutral", strict, "strict (1e-9, both polishes, cold)"),
        (1e-3, "moment", strict, "strict"),
        (1e-3, "neutral", {**plain, "polish_unconstrained": True},
         "1e-4 rho 3 cold, polish, no certificate"),
        (1e-3, "moment", {**plain, "polish_unconstrained": True},
         "1e-4 rho 3 cold, polish, no certificate"),
        (1e-3, "neutral", {}, "qprover defaults (as above + certificate)"),
        (1e-3, "unit", {}, "qprover defaults"),
        (1e-3, "moment", {}, "qprover defaults"),
        (1e-4, "neutral", {}, "qprover defaults"),
        (1e-6, "neutral", {}, "qprover defaults"),
        (1e-6, "neutral", strict, "strict"),
    ]
    weights = {"neutral": None, "unit": (1.0, 1.0), "moment": (1.0, 4.0 / B)}
    for eps, wname, opts, label in cases:
        for sname, stream in (("random", random), ("smooth", smooth)):
            w = weights[wname]
            def make(w: Any = w, eps: float = eps, opts: dict[str, Any] = opts) -> SaturatedQP:
                return SaturatedQP(VEHICLE, weights=w, regularization=eps, backend_options=opts,
                                   **DIRECT)

            ref = SaturatedQPExact(VEHICLE, weights=w, regularization=eps)
            med, _ = per_call_us(make().allocate, stream)
            alloc = make()
            info = alloc.backend._info  # type: ignore[attr-defined]
            iters = []
            for req in stream:
                alloc.allocate(*req)
                iters.append(info.iter)
            refines = getattr(alloc.backend, "refines", 0)
            alloc = make()
            dx, dw, bv, fb, _ = accuracy(alloc, ref, stream)
            print(
                f"{eps:7.0e} {wname:8s} {label:40s} {sname:7s} {med:10.2f} {np.median(iters):5.0f}"
                f" {dx:11.1e} {dw:9.1e} {bv:9.1e} {fb:6d} {refines:7d}"
            )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="requests in the stream")
    ap.add_argument("--quick", action="store_true", help="accuracy on every timed request")
    args = ap.parse_args()
    t0 = time.perf_counter()
    main(args.n, args.quick)
    print(f"\n(total {time.perf_counter() - t0:.0f} s)")
