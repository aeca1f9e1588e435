"""Hypothesis streams of allocation requests, shared by the tests/test_allocation*.py files.

A request is (wrench, lateral, lower, upper) as lists of floats. The bounds are the
traction-control ones, ``-F_tmax - R_r <= DP <= F_tmax - R_r`` (about -28.6 / +14.6 N on
the paper's sand), drawn per side or per wheel, sometimes tightened by a motor torque
limit (|F_t| <= T / R), sometimes degenerate (lower == upper on a wheel). Two requests
in three are attainable (built from an interior point of the box, so the
pseudo-inverse is feasible); one in three is drawn from wrenches up to 120 N and
40 N m and kept only if the pseudo-inverse leaves the box ("saturating"). A few put
the pseudo-inverse exactly on a bound (ties).

This module's own tests check the strategy: both kinds occur, and the saturating kind
really saturates.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from qprover.vehicle import VehicleParams

VEHICLE = VehicleParams.paper()
A, B, R = VEHICLE.a, VEHICLE.b, VEHICLE.radius

Request = tuple[list[float], list[float], list[float], list[float]]

_f = st.floats


def pinv_sides(t_x: float, t_psi: float, b: float = B) -> tuple[float, float]:
    """Eq. 20 per side: the right- and left-wheel drawbar pull of the pseudo-inverse."""
    return 0.25 * t_x + 0.25 * t_psi / b, 0.25 * t_x - 0.25 * t_psi / b


def lateral_moment(lat: list[float], a: float = A) -> float:
    """``(A_l F_l)_psi = a (-F1 + F2 + F3 - F4)`` [N m] (Eq. 18 corrected)."""
    return a * (-lat[0] + lat[1] + lat[2] - lat[3])


@st.composite
def bounds(draw: st.DrawFn) -> tuple[list[float], list[float]]:
    """Per-wheel (lower, upper) [N] from a soil's F_tmax and R_r, maybe torque-limited."""
    layout = draw(st.sampled_from(["shared", "per-side", "per-wheel"]))
    n = {"shared": 1, "per-side": 2, "per-wheel": 4}[layout]
    f_tmax = [draw(_f(5.0, 30.0)) for _ in range(n)]
    r_r = [draw(_f(0.0, 0.9)) * f for f in f_tmax]  # R_r < F_tmax
    idx = {"shared": [0, 0, 0, 0], "per-side": [0, 0, 1, 1], "per-wheel": [0, 1, 2, 3]}[layout]
    lo = [-f_tmax[i] - r_r[i] for i in idx]
    hi = [f_tmax[i] - r_r[i] for i in idx]
    if draw(st.booleans()):  # motor torque limit T [N m] on F_t = DP + R_r
        t_over_r = draw(_f(1.0, 5.0)) / R
        lo = [max(lo[k], -t_over_r - r_r[idx[k]]) for k in range(4)]
        hi = [min(hi[k], t_over_r - r_r[idx[k]]) for k in range(4)]
    if draw(st.integers(0, 9)) == 0:  # a degenerate wheel: lower == upper
        k = draw(st.integers(0, 3))
        lo[k] = hi[k] = draw(_f(lo[k], hi[k]))
    return lo, hi


@st.composite
def requests(draw: st.DrawFn, kind: str | None = None) -> Request:
    """One request; ``kind`` forces "free", "sat" or "tie" (default: 2:1:small mix)."""
    lo, hi = draw(bounds())
    lat = [draw(_f(-25.0, 25.0)) for _ in range(4)]
    m_lat = lateral_moment(lat)
    if kind is None:
        kind = draw(st.sampled_from(["free"] * 6 + ["sat"] * 3 + ["tie"]))
    if kind == "free":
        lo_r, hi_r = max(lo[0], lo[1]), min(hi[0], hi[1])
        lo_l, hi_l = max(lo[2], lo[3]), min(hi[2], hi[3])
        assume(lo_r < hi_r and lo_l < hi_l)
        r = draw(_f(0.0, 1.0)) * 0.9 * (hi_r - lo_r) + lo_r + 0.05 * (hi_r - lo_r)
        left = draw(_f(0.0, 1.0)) * 0.9 * (hi_l - lo_l) + lo_l + 0.05 * (hi_l - lo_l)
        wrench = [2.0 * (r + left), 2.0 * B * (r - left) + m_lat]
    elif kind == "sat":
        wrench = [draw(_f(-120.0, 120.0)), draw(_f(-40.0, 40.0))]
        r, left = pinv_sides(wrench[0], wrench[1] - m_lat)
        assume(any(x < lo[k] or x > hi[k] for k, x in enumerate([r, r, left, left])))
    else:  # tie: the pseudo-inverse puts one side exactly on one of its bounds
        k = draw(st.integers(0, 3))
        side_value = draw(st.sampled_from([lo[k], hi[k]]))
        other = draw(_f(-40.0, 40.0))
        r, left = (side_value, other) if k < 2 else (other, side_value)
        wrench = [2.0 * (r + left), 2.0 * B * (r - left) + m_lat]
    return wrench, lat, lo, hi


def is_pinv_feasible(req: Request) -> bool:
    """Whether the pseudo-inverse of ``req`` lies inside its box."""
    wrench, lat, lo, hi = req
    r, left = pinv_sides(wrench[0], wrench[1] - lateral_moment(lat))
    x = np.array([r, r, left, left])
    return bool(np.all(x >= np.array(lo)) and np.all(x <= np.array(hi)))


@settings(max_examples=100, suppress_health_check=[HealthCheck.filter_too_much])
@given(requests(kind="free"))
def test_free_requests_are_attainable(req: Request) -> None:
    assert is_pinv_feasible(req)


@settings(max_examples=100, suppress_health_check=[HealthCheck.filter_too_much])
@given(requests(kind="sat"))
def test_saturating_requests_leave_the_box(req: Request) -> None:
    assert not is_pinv_feasible(req)


@settings(max_examples=100)
@given(bounds())
def test_bounds_are_finite_and_ordered(b: tuple) -> None:
    lo, hi = b
    assert all(lo_k <= hi_k for lo_k, hi_k in zip(lo, hi, strict=True))
    assert all(np.isfinite(lo)) and all(np.isfinite(hi))
