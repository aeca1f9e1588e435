"""The local projection against a brute-force nearest point, and the compiled speed law
against the speed profile's closed form.

The projection's contract (``qprover/trajectory/projection.py``): the foot point of
(x, y) in the window [lo, hi] around the previous arc position. Newton from that
position finds it while the point is near the path; the grid scan and the safeguarded
refinement find the window's nearest point when Newton cannot (beyond the centre of
curvature, a foot outside the window, a jump). The reference here is independent of
both: the interpreted path's pose (the segment classes) on a 0.5 mm grid of the window,
then SciPy's bounded scalar minimisation of the squared distance around the best node.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from qprover import trajectory
from qprover.trajectory import SpeedProfile
from qprover.trajectory.path_kernel import ProfileRow, local_projection, speed_law, speed_state

NAMES = trajectory.available()
REFS = {name: trajectory.get(name) for name in NAMES}


def _nearest_in_window(path, x: float, y: float, lo: float, hi: float) -> float:
    """The arc position of the window's point nearest (x, y), by brute force."""
    def d2(s: float) -> float:
        px, py, _, _ = path.pose(s)
        return (x - px) ** 2 + (y - py) ** 2

    ss = np.linspace(lo, hi, max(3, math.ceil((hi - lo) / 5e-4) + 1))
    dist = np.array([d2(float(s)) for s in ss])
    i = int(np.argmin(dist))
    a, b = float(ss[max(i - 1, 0)]), float(ss[min(i + 1, ss.size - 1)])
    r = minimize_scalar(d2, bounds=(a, b), method="bounded", options={"xatol": 1e-12})
    best = min((float(r.x), a, b), key=d2)
    return best


def _project(name: str, x: float, y: float, s0: float, lo: float, hi: float):  # type: ignore[no-untyped-def]
    """The compiled projection (the stacks' and the runner's) on the reference's table."""
    ref = REFS[name]
    tab = ref.projector._table
    return local_projection(tab, x, y, s0, lo, hi), ref.path


@settings(max_examples=120, deadline=None)
@given(name=st.sampled_from(NAMES), frac=st.floats(0.0, 1.0), off=st.floats(-0.3, 0.3),
       lag=st.floats(-0.1, 0.1))
def test_newton_finds_the_windows_nearest_point_near_the_path(name, frac, off, lag):
    """A point up to 0.3 m off the path, the previous arc position up to 0.1 m from its
    foot: Newton converges (no scan) to the window's nearest point, d is the signed
    distance to it (> 0 on the left) and the foot is the path's pose there."""
    ref = REFS[name]
    path = ref.path
    s_true = frac * path.length
    x0, y0, psi, _ = path.pose(s_true)
    x, y = x0 - off * math.sin(psi), y0 + off * math.cos(psi)
    s0 = s_true + lag
    lo, hi = s0 - ref.projector.window_back, s0 + ref.projector.window_ahead
    (s, d, px, py, p_psi, k, scanned), _ = _project(name, x, y, s0, lo, hi)
    s_ref = _nearest_in_window(path, x, y, lo, hi)
    assert not scanned
    assert s == pytest.approx(s_ref, abs=2e-7)
    fx, fy, f_psi, fk = path.pose(s)
    assert (px, py) == pytest.approx((fx, fy), abs=1e-9)
    assert p_psi == pytest.approx(f_psi, abs=1e-9)
    assert k == pytest.approx(fk, abs=1e-9)
    assert d == pytest.approx(math.copysign(math.hypot(x - px, y - py), off), abs=1e-9)


@settings(max_examples=80, deadline=None)
@given(theta=st.floats(-math.pi, math.pi), rho=st.floats(0.0, 1.5e-3),
       s0=st.floats(0.5, 20.0))
def test_at_the_centre_of_curvature_the_scan_finds_the_windows_nearest_point(theta, rho,
                                                                             s0):
    """Within 1.5 mm of a circle's centre every point of the arc is nearly as near
    (g' = -1 + k d is above -1e-3): Newton gives up and the scan with its refinement
    returns the window's nearest point, an interior one or a window end."""
    name = "circle"
    ref = REFS[name]
    r = ref.params.radius
    x, y = rho * math.cos(theta), r + rho * math.sin(theta)  # centre (0, r): a left circle
    lo, hi = s0 - 0.5, s0 + 1.5
    (s, d, *_rest, scanned), path = _project(name, x, y, s0, lo, hi)
    assert scanned
    s_ref = _nearest_in_window(path, x, y, lo, hi)

    def dist(sa: float) -> float:
        fx, fy, _, _ = path.pose(sa)
        return math.hypot(x - fx, y - fy)

    # the distance is flat to within 2 rho along the arc: compare the distances, and the
    # positions where the minimum is sharp enough to place
    assert dist(s) == pytest.approx(dist(s_ref), abs=1e-12)
    px, py, psi, _ = path.pose(s)
    # d is the normal component in the foot's frame (the whole distance only where the
    # foot is perpendicular, not at a window end)
    assert d == pytest.approx((y - py) * math.cos(psi) - (x - px) * math.sin(psi), abs=1e-12)
    assert d > 0.0  # inside a left circle: on the left
    if rho > 1e-4:
        assert s == pytest.approx(s_ref, abs=1e-5 * r / rho)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("beyond", [0.2, 0.6])
def test_a_foot_beyond_the_window_projects_on_the_windows_end(name, beyond):
    """The point's foot lies ``beyond`` ahead of the window: Newton leaves the window,
    and the scan and the refinement return the window's nearest point, its end."""
    ref = REFS[name]
    path = ref.path
    lo, hi = 0.5, 2.0
    s_true = hi + beyond
    x0, y0, psi, _ = path.pose(s_true)
    x, y = x0 - 0.05 * math.sin(psi), y0 + 0.05 * math.cos(psi)
    (s, _d, *_rest, scanned), _ = _project(name, x, y, lo, lo, hi)
    s_ref = _nearest_in_window(path, x, y, lo, hi)
    assert scanned
    assert s == pytest.approx(s_ref, abs=1e-9)
    assert s == pytest.approx(hi, abs=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_a_jump_inside_the_window_is_refined_to_the_nearest_point(name):
    """A foot 1.2 m ahead at once, 0.2 m off the path (beyond Newton's 12 clamped steps
    of 0.25 m only when the steps stall): the answer is the window's nearest point to
    the refinement's tolerance, whether Newton or the scan found it."""
    ref = REFS[name]
    path = ref.path
    s0 = 1.0
    lo, hi = s0 - 0.5, s0 + 1.5
    x0, y0, psi, _ = path.pose(s0 + 1.2)
    x, y = x0 + 0.2 * math.sin(psi), y0 - 0.2 * math.cos(psi)
    (s, d, *_rest), _ = _project(name, x, y, s0, lo, hi)
    s_ref = _nearest_in_window(path, x, y, lo, hi)
    assert s == pytest.approx(s_ref, abs=2e-7)
    assert d == pytest.approx(-0.2, abs=1e-6)  # on the right


@settings(max_examples=150, deadline=None)
@given(v=st.floats(0.1, 5.0), a=st.floats(0.1, 5.0), t=st.floats(-1.0, 20.0))
def test_the_compiled_speed_law_is_the_profiles_closed_form(v, a, t):
    """v*(t) = a t and s*(t) = a t^2 / 2 during the ramp, v then s_ramp + v (t - t_ramp)
    at cruise, zero before the start; dv*/dt = a during the ramp only. Against
    SpeedProfile's own methods, and through the profile array's named rows."""
    p = SpeedProfile(v, a)
    vt, st_, at = speed_state(a, v, p.ramp_time, p.ramp_distance, t)
    if t <= 0.0:
        assert (vt, st_, at) == (0.0, 0.0, 0.0)
    elif t < v / a:
        assert vt == pytest.approx(a * t, rel=1e-12)
        assert st_ == pytest.approx(0.5 * a * t * t, rel=1e-12)
        assert at == a
    else:
        assert vt == v
        assert st_ == pytest.approx(0.5 * v * v / a + v * (t - v / a), rel=1e-12)
        assert at == 0.0
    assert vt == pytest.approx(p.speed(max(t, 0.0)), rel=1e-12, abs=1e-15)
    assert st_ == pytest.approx(p.distance(max(t, 0.0)), rel=1e-12, abs=1e-15)
    prof = ProfileRow.pack(accel=a, cruise_speed=v, ramp_time=p.ramp_time,
                           ramp_distance=p.ramp_distance, window_back=0.5, window_ahead=1.5)
    assert speed_law(prof, t) == (vt, st_, at)


@pytest.mark.parametrize("nearer", ["first", "second"])
def test_the_scan_finds_the_nearer_of_two_minima_in_the_window(nearer):
    """A hairpin: 1 m straight, a half turn of radius 0.3 m, 1 m back. A point between
    the straights, 0.29 m from one and 0.31 m from the other, has two local minima of
    the distance in one window of 2.2 m (1.94 m of arc apart), and lies beyond the turn's centre
    of curvature, so Newton from the turn gives up and the scan decides: it must return
    the nearer foot (a scan too coarse to see both would refine into either)."""
    from qprover.trajectory import PathBuilder
    from qprover.trajectory.path_kernel import compile_path

    path = PathBuilder().straight(1.0).arc_angle(math.pi, 0.3).straight(1.0).build()
    tab = compile_path(path)
    assert tab is not None
    # the straights: y = 0 (out, +x) and y = 0.6 (back, -x); the turn's centre (1, 0.3)
    y = 0.29 if nearer == "first" else 0.31
    x = 0.5
    s0 = 1.0 + 0.5 * math.pi * 0.3  # the middle of the turn
    lo, hi = 0.4, 2.6
    s, d, *_rest, scanned = local_projection(tab, x, y, s0, lo, hi)
    s_ref = _nearest_in_window(path, x, y, lo, hi)
    assert scanned
    assert s == pytest.approx(s_ref, abs=1e-9)
    want = 0.5 if nearer == "first" else 1.0 + math.pi * 0.3 + 0.5
    assert s == pytest.approx(want, abs=1e-9)
    assert abs(d) == pytest.approx(0.29, abs=1e-9)
