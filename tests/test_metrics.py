"""Metrics on synthetic logs whose answers are known by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qprover.errors import ParameterError
from qprover.metrics import StabilityCriterion, compute_metrics, wrap_angle


def _log(n: int = 1001, dt: float = 0.01, **over: object) -> dict[str, object]:
    t = np.arange(n) * dt
    v = np.full(n, 1.0)
    base: dict[str, object] = dict(
        t=t,
        x=t * 1.0,
        y=np.zeros(n),
        cross_track=np.zeros(n),
        heading_error=np.zeros(n),
        path_speed=v,
        ref_speed=v,
        ref_x_final=float(t[-1]),
        ref_y_final=0.0,
        slips=np.full((n, 4), 0.1),
        rim_speeds=np.full((n, 4), 1.1),
        vx=v,
        torques=np.full((n, 4), 0.5),
        wheel_speeds=np.full((n, 4), 11.0),
        allocation_time_s=np.full(n, 5e-6),
        fallback=np.zeros(n, bool),
        saturated=np.zeros(n, bool),
        wall_time_s=1.0,
    )
    base.update(over)
    return base


def test_perfect_tracking_is_stable() -> None:
    m = compute_metrics(**_log())  # type: ignore[arg-type]
    assert m.stable and m.recovered and m.diverged_at_s is None
    assert m.rms_cross_track_m == 0.0 and m.final_position_error_m == 0.0
    # energy: 4 wheels * |0.5 * 11| W over 1001 samples of 10 ms
    assert m.energy_J == pytest.approx(4 * 5.5 * 1001 * 0.01)
    assert m.allocation_time_us_median == pytest.approx(5.0)
    assert m.realtime_factor == pytest.approx(10.01)


def test_rms_and_max_cross_track() -> None:
    n = 1000
    d = np.where(np.arange(n) % 2 == 0, 0.3, -0.3)
    m = compute_metrics(**_log(n, cross_track=d))  # type: ignore[arg-type]
    assert m.rms_cross_track_m == pytest.approx(0.3)
    assert m.max_cross_track_m == pytest.approx(0.3)
    assert m.stable  # within 1 m


def test_leaving_the_corridor_fails_at_the_right_time() -> None:
    n = 1001
    d = np.zeros(n)
    d[500:] = 1.5
    m = compute_metrics(**_log(n, cross_track=d))  # type: ignore[arg-type]
    assert not m.stable and m.diverged_at_s == pytest.approx(5.0)
    assert "cross-track" in (m.failure or "")
    assert not m.recovered


def test_stall_needs_more_than_a_second() -> None:
    n = 1001
    ps = np.ones(n)
    ps[200:290] = 0.0  # 0.9 s stall: tolerated
    assert compute_metrics(**_log(n, path_speed=ps)).stable  # type: ignore[arg-type]
    ps[200:320] = 0.0  # 1.2 s stall
    m = compute_metrics(**_log(n, path_speed=ps))  # type: ignore[arg-type]
    assert not m.stable and "stalled" in (m.failure or "")
    assert m.diverged_at_s == pytest.approx(3.0)


def test_runaway_detected_from_rim_speed_even_with_capped_slip() -> None:
    n = 1001
    rim = np.full((n, 4), 1.1)
    rim[700:, 2] = 25.0  # one wheel at 25 m/s (> 20 v*) while its slip reads a capped 0.9
    m = compute_metrics(**_log(n, rim_speeds=rim, slips=np.full((n, 4), 0.9)))  # type: ignore[arg-type]
    assert not m.stable and "runaway" in (m.failure or "")
    assert m.slip_saturated_fraction == 0.0


def test_heading_error_wrapped() -> None:
    n = 101
    he = np.full(n, 2 * math.pi + 0.1)  # one turn plus 0.1 rad
    m = compute_metrics(**_log(n, heading_error=he))  # type: ignore[arg-type]
    assert m.max_heading_error_rad == pytest.approx(0.1)
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)


def test_partial_run_is_never_stable_and_negative_speed_counted() -> None:
    n = 101
    vx = np.ones(n)
    vx[:10] = -0.2
    m = compute_metrics(**_log(n, vx=vx), partial=True)  # type: ignore[arg-type]
    assert not m.stable and m.partial
    assert m.negative_speed_time_s == pytest.approx(0.1)


def test_torque_change_by_hand() -> None:
    """Two steps of 2 N m on one wheel over 3 steps x 4 wheels; constant torques give 0
    (a log has at least two samples)."""
    tq = np.zeros((4, 4))
    tq[2, 1] = 2.0  # up at step 2, down at step 3
    m = compute_metrics(**_log(4, torques=tq, wheel_speeds=np.zeros((4, 4))))  # type: ignore[arg-type]
    assert m.torque_change_rms_Nm == pytest.approx(math.sqrt(8.0 / 12.0))
    assert compute_metrics(**_log()).torque_change_rms_Nm == 0.0  # type: ignore[arg-type]


def test_mpc_fallback_count_is_passed_through_and_checked() -> None:
    assert compute_metrics(**_log()).mpc_fallback_count == 0  # type: ignore[arg-type]
    m = compute_metrics(**_log(), mpc_fallback_count=np.int64(3))  # type: ignore[arg-type]
    assert m.mpc_fallback_count == 3 and type(m.mpc_fallback_count) is int
    assert m.to_dict()["mpc_fallback_count"] == 3
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(ParameterError, match=r"mpc_fallback_count = .*expected an int >= 0"):
            compute_metrics(**_log(), mpc_fallback_count=bad)  # type: ignore[arg-type]


def test_mpc_active_fraction_by_hand_and_checked() -> None:
    """3 of 8 periods under the plan; None without a plan; a wrong shape or a NaN is named."""
    assert compute_metrics(**_log(8)).mpc_active_fraction is None  # type: ignore[arg-type]
    active = np.array([0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    m = compute_metrics(**_log(8), mpc_active=active)  # type: ignore[arg-type]
    assert m.mpc_active_fraction == 3 / 8 and m.to_dict()["mpc_active_fraction"] == 3 / 8
    with pytest.raises(ParameterError, match=r"mpc_active has shape \(7,\)"):
        compute_metrics(**_log(8), mpc_active=active[:7])  # type: ignore[arg-type]
    active[2] = np.nan
    with pytest.raises(ParameterError, match="mpc_active"):
        compute_metrics(**_log(8), mpc_active=active)  # type: ignore[arg-type]


def test_criterion_validation() -> None:
    with pytest.raises(ValueError, match="max_cross_track_m"):
        StabilityCriterion(max_cross_track_m=-1.0)


def _first_sustained_loop(mask, t, hold):  # the definition, sample by sample
    start = None
    for i in range(mask.size):
        if mask[i]:
            if start is None:
                start = float(t[i])
            if t[i] - start >= hold:
                return i
        else:
            start = None
    return None


@settings(max_examples=300, deadline=None)
@given(bits=st.lists(st.booleans(), min_size=1, max_size=300),
       dt=st.sampled_from([1e-3, 0.01, 0.1]), hold=st.floats(0.0, 0.5))
def test_first_sustained_is_its_sample_by_sample_definition(bits, dt, hold):
    from qprover.metrics import _first_sustained

    mask = np.array(bits)
    t = np.arange(mask.size) * dt
    assert _first_sustained(mask, t, hold) == _first_sustained_loop(mask, t, hold)


# ---------------------------------------------------------------------------------------
# Every metric against docs/metrics.md, written sample by sample
# ---------------------------------------------------------------------------------------


def _wrap_ref(a: float) -> float:
    """(-pi, pi] by math.remainder (not the library's np.mod)."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w <= -math.pi else w


def _reference(log: dict, crit: StabilityCriterion, partial: bool) -> dict:
    """The definitions of docs/metrics.md, one sample at a time."""
    t = list(log["t"])
    n = len(t)
    dt = float(np.median(np.diff(t)))
    d = list(log["cross_track"])
    he = [abs(_wrap_ref(h)) for h in log["heading_error"]]
    slips, rim = log["slips"], log["rim_speeds"]
    tq, om = log["torques"], log["wheel_speeds"]
    at = sorted(1e6 * a for a in log["allocation_time_s"] if math.isfinite(a))
    v_peak = max(log["ref_speed"])
    limit = max(crit.runaway_rim_speed_factor * v_peak, crit.runaway_rim_speed_floor_mps)
    fails: dict[int, set[str]] = {}
    start = None
    for k in range(n):
        why = set()
        if abs(d[k]) > crit.max_cross_track_m:
            why.add("cross-track")
        if he[k] > crit.max_heading_error_rad:
            why.add("heading")
        if max(abs(r) for r in rim[k]) > limit:
            why.add("runaway")
        if log["path_speed"][k] < crit.stall_speed_mps < log["ref_speed"][k]:
            start = k if start is None else start
            if t[k] - t[start] >= crit.stall_time_s:
                why.add("stalled")
        else:
            start = None
        if partial and k == n - 1:
            why.add("stopped early")
        if why:
            fails.setdefault(k, why)
    first = min(fails) if fails else None
    return dict(
        rms_cross_track_m=math.sqrt(sum(x * x for x in d) / n),
        max_cross_track_m=max(abs(x) for x in d),
        rms_heading_error_rad=math.sqrt(sum(x * x for x in he) / n),
        max_heading_error_rad=max(he),
        final_position_error_m=math.hypot(log["x"][-1] - log["ref_x_final"],
                                          log["y"][-1] - log["ref_y_final"]),
        slip_saturated_fraction=sum(any(abs(s) >= 0.95 for s in row) for row in slips) / n,
        negative_speed_time_s=sum(v < 0.0 for v in log["vx"]) * dt,
        energy_J=sum(abs(g * w) for row_g, row_w in zip(tq, om, strict=True)
                     for g, w in zip(row_g, row_w, strict=True)) * dt,
        torque_change_rms_Nm=math.sqrt(
            sum((tq[k][i] - tq[k - 1][i]) ** 2 for k in range(1, n) for i in range(4))
            / (4 * (n - 1))),
        allocation_time_us_median=float(np.median(at)) if at else 0.0,
        fallback_count=sum(bool(f) for f in log["fallback"]),
        saturated_fraction=sum(bool(f) for f in log["saturated"]) / n,
        max_rim_speed_mps=max(abs(r) for row in rim for r in row),
        stable=first is None,
        diverged_at_s=None if first is None else t[first],
        reasons=set() if first is None else fails[first],
        recovered=abs(d[-1]) < crit.recover_cross_track_m and he[-1] < crit.recover_heading_rad,
        duration_s=t[-1] - t[0] + dt,
        realtime_factor=(t[-1] - t[0] + dt) / log["wall_time_s"],
    )


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 240),
       dt=st.sampled_from([1e-3, 0.01, 0.125]), wild=st.floats(0.0, 1.0),
       partial=st.booleans())
def test_every_metric_is_its_documented_definition(seed, n, dt, wild, partial):
    """A random log (excursions out of the corridor, headings past 90 deg and several
    turns, stalls, runaway wheels, slips about 0.95, reversing, untimed allocations):
    every metric equals docs/metrics.md's definition computed sample by sample, and the
    failure is one of the criteria violated at the first violating sample."""
    rng = np.random.default_rng(seed)
    t = 3.0 + np.arange(n) * dt
    ref_v = rng.uniform(0.0, 2.0, n) * (rng.random(n) > 0.1)
    path_v = np.where(rng.random(n) < wild, 0.0, ref_v)
    log = _log(
        n, dt,
        t=t, x=rng.normal(0.0, 3.0, n), y=rng.normal(0.0, 3.0, n),
        cross_track=rng.normal(0.0, 0.2 + 1.2 * wild, n),
        heading_error=rng.normal(0.0, 0.3 + 6.0 * wild, n),
        path_speed=path_v, ref_speed=ref_v,
        ref_x_final=float(rng.normal()), ref_y_final=float(rng.normal()),
        slips=np.clip(rng.normal(0.5, 0.4, (n, 4)), -1.0, 1.0),
        rim_speeds=rng.normal(0.0, 2.0 + 40.0 * wild, (n, 4)),
        vx=rng.normal(0.5, 0.6, n),
        torques=rng.normal(0.0, 3.0, (n, 4)), wheel_speeds=rng.normal(0.0, 15.0, (n, 4)),
        allocation_time_s=np.where(rng.random(n) < 0.3, math.nan, rng.uniform(1e-6, 1e-4, n)),
        fallback=rng.random(n) < 0.05, saturated=rng.random(n) < 0.4,
        wall_time_s=float(rng.uniform(0.01, 5.0)),
    )
    crit = StabilityCriterion(stall_time_s=float(rng.choice([0.25, 1.0])))
    m = compute_metrics(**log, partial=partial, criterion=crit)  # type: ignore[arg-type]
    ref = _reference(log, crit, partial)
    reasons = ref.pop("reasons")
    for key, want in ref.items():
        got = getattr(m, key)
        if isinstance(want, float):
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12), key
        else:
            assert got == want, key
    at = np.asarray(log["allocation_time_s"]) * 1e6
    at = at[np.isfinite(at)]
    assert m.allocation_time_us_p99 == (float(np.percentile(at, 99)) if at.size else 0.0)
    assert m.partial is partial
    if m.failure is None:
        assert not reasons
    else:
        label = ("cross-track" if m.failure.startswith("cross-track") else
                 "heading" if m.failure.startswith("heading") else
                 "runaway" if m.failure.startswith("wheel runaway") else
                 "stalled" if m.failure.startswith("stalled") else
                 "stopped early" if m.failure == "run stopped early" else m.failure)
        assert label in reasons


def test_the_default_criterion_is_the_documented_one() -> None:
    """docs/metrics.md's thresholds: 1 m, 90 deg, 0.1 m/s for 1 s, max(20 v*_peak, 5 m/s),
    and recovery within 0.25 m and 20 deg."""
    c = StabilityCriterion()
    assert (c.max_cross_track_m, c.max_heading_error_rad) == (1.0, math.pi / 2)
    assert (c.stall_speed_mps, c.stall_time_s) == (0.1, 1.0)
    assert (c.runaway_rim_speed_factor, c.runaway_rim_speed_floor_mps) == (20.0, 5.0)
    assert (c.recover_cross_track_m, c.recover_heading_rad) == (0.25, math.radians(20.0))


_DT = 0.125  # exact in binary: the stall's span is exact


@pytest.mark.parametrize(("over", "stable"), [
    ({"cross_track": 1.0}, True),  # |d| <= 1 m holds at the bound
    ({"cross_track": -1.0 - 1e-9}, False),
    ({"heading_error": math.pi / 2}, True),
    ({"heading_error": -math.pi / 2 - 1e-9}, False),
    ({"rim_speeds": 20.0}, True),  # the runaway bound 20 v*_peak (v* = 1 m/s) holds
    ({"rim_speeds": -20.0 - 1e-9}, False),
    ({"rim_speeds": 5.0, "ref_speed": 0.1}, True),  # the floor, 5 m/s > 20 * 0.1
    ({"rim_speeds": 5.0 + 1e-9, "ref_speed": 0.1}, False),
    ({"path_speed": 0.1}, True),  # not slower than 0.1 m/s: not stalled
    ({"path_speed": 0.0, "ref_speed": 0.1}, True),  # the reference not faster than that
    ({"path_speed": 0.0999, "ref_speed": 0.1001}, False),
])
def test_each_criterion_at_its_bound(over: dict, stable: bool) -> None:
    """Each threshold on both sides of its bound: the bounds themselves are stable
    (docs/metrics.md: within, below, not slower). A constant log of 2 s."""
    n = 17
    log = _log(n, _DT, ref_x_final=2.0)
    for key, value in over.items():
        shape = np.shape(log[key])
        log[key] = np.full(shape, value)
    m = compute_metrics(**log)  # type: ignore[arg-type]
    assert m.stable is stable
    assert (m.diverged_at_s is None) is stable
    if not stable and "path_speed" not in over:
        assert m.diverged_at_s == 0.0


@pytest.mark.parametrize(("stalled_samples", "fails_at"), [(8, None), (9, 2.0), (12, 2.0)])
def test_a_stall_fails_once_it_has_lasted_the_stall_time(stalled_samples, fails_at):
    """Stalled from t = 1 s on 8 samples of 0.125 s spans 0.875 s: tolerated; 9 span
    1.0 s, the stall time: the run fails at the sample that completes it (t = 2 s)."""
    n = 40
    ps = np.ones(n)
    ps[8:8 + stalled_samples] = 0.0
    m = compute_metrics(**_log(n, _DT, path_speed=ps))  # type: ignore[arg-type]
    assert m.diverged_at_s == fails_at
    assert (m.failure is None) is (fails_at is None)


@pytest.mark.parametrize(("d_end", "he_end", "recovered"), [
    (0.2499, math.radians(19.99), True),
    (0.25, 0.0, False),  # within 0.25 m: strictly
    (0.0, math.radians(20.0) + 1e-12, False),
    (-0.2499, -math.radians(19.99), True),
    (0.0, math.pi / 2, False),  # with a criterion of 90 deg (exact through the wrap)
])
def test_recovery_is_read_at_the_last_sample(d_end, he_end, recovered):
    crit = StabilityCriterion(recover_heading_rad=math.pi / 2) if he_end == math.pi / 2 else None
    n = 17
    d = np.full(n, 1.5)  # out of the corridor all along ...
    he = np.zeros(n)
    d[-1], he[-1] = d_end, he_end  # ... and back at the end, or not
    m = compute_metrics(**_log(n, _DT, cross_track=d, heading_error=he),  # type: ignore[arg-type]
                        criterion=crit)
    assert not m.stable
    assert m.recovered is recovered


def test_the_counting_metrics_at_their_bounds() -> None:
    """|s| = 0.95 counts as saturated, v_x = 0 is not a negative speed, a zero wall
    time gives an infinite realtime factor, and one wheel's log is a log."""
    n = 8
    s = np.zeros((n, 4))
    s[:2, 3] = -0.95
    s[2, 0] = 0.9499999
    vx = np.zeros(n)
    vx[5] = -1e-12
    m = compute_metrics(**_log(n, 0.125, slips=s, vx=vx, wall_time_s=0.0))  # type: ignore[arg-type]
    assert m.slip_saturated_fraction == 2 / n
    assert m.negative_speed_time_s == 0.125
    assert m.realtime_factor == math.inf
    one = {k: np.asarray(_log(n, 0.125)[k])[:, :1]
           for k in ("slips", "rim_speeds", "torques", "wheel_speeds")}
    m1 = compute_metrics(**_log(n, 0.125, **one))  # type: ignore[arg-type]
    assert m1.energy_J == pytest.approx(0.5 * 11.0 * n * 0.125, rel=1e-12)


def test_two_samples_are_enough_and_the_duration_counts_the_last_period() -> None:
    m = compute_metrics(**_log(2, 0.01))  # type: ignore[arg-type]
    assert m.duration_s == pytest.approx(0.02, rel=1e-12)
    with pytest.raises(ParameterError, match="t has 1 samples: expected at least 2"):
        compute_metrics(**_log(1, 0.01))  # type: ignore[arg-type]


@pytest.mark.parametrize(("over", "match"), [
    ({"cross_track": np.zeros(9)}, r"cross_track has shape \(9,\): expected \(10,\)"),
    ({"slips": np.zeros(10)}, r"slips has shape \(10,\): expected \(10, wheels\)"),
    ({"torques": np.zeros((10, 3))}, r"torques \(10, 3\) and wheel_speeds \(10, 4\)"),
    ({"fallback": np.zeros(11, bool)}, r"fallback has shape \(11,\)"),
    ({"heading_error": np.r_[np.zeros(6), math.nan, np.zeros(3)]},
     r"heading_error is not finite at sample 6 \(t = 0.06 s\)"),
    ({"rim_speeds": np.r_[np.zeros((2, 4)), [[0, 0, math.inf, 0]], np.zeros((7, 4))]},
     r"rim_speeds is not finite at sample 2"),
    ({"t": np.r_[np.arange(5) * 0.01, np.arange(5) * 0.01]},
     r"t is not increasing at sample 5 \(t = 0 s after 0.04 s\)"),
    ({"t": np.r_[0.0, 0.01, 0.01, np.arange(3, 10) * 0.01]},
     r"t is not increasing at sample 2 \(t = 0.01 s after 0.01 s\)"),
    ({"ref_x_final": math.nan}, r"ref_x_final = nan is not finite"),
    ({"wall_time_s": -1.0}, r"wall_time_s = -1.0 is out of range"),
    ({"criterion": "strict"}, r"criterion = 'strict': expected a StabilityCriterion"),
])
def test_a_bad_log_is_named(over: dict, match: str) -> None:
    """The field, what it holds and what was expected; never a NaN metric. The
    allocation times alone may be NaN (steps with no allocation)."""
    log = _log(10, 0.01)
    crit = over.pop("criterion", None)
    log.update(over)
    with pytest.raises(ParameterError, match=match):
        compute_metrics(**log, criterion=crit)  # type: ignore[arg-type]
    log = _log(10, 0.01, allocation_time_s=np.full(10, math.nan))
    assert compute_metrics(**log).allocation_time_us_median == 0.0  # type: ignore[arg-type]
