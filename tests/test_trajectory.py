"""Reference paths: segment geometry against independent references, the time law,
sample/project agreement for every family, the sign of d and the figure-eight crossing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.special import fresnel

from qprover import trajectory
from qprover.errors import ParameterError
from qprover.trajectory import (
    FigureEight,
    LaneChange,
    PathBuilder,
    Reference,
    RightBend,
    SpeedProfile,
)
from qprover.trajectory.geometry import Arc, Clothoid, Straight

# ---------------------------------------------------------------------------------------
# Segments
# ---------------------------------------------------------------------------------------


def test_clothoid_from_zero_curvature_matches_fresnel_integrals():
    # k(u) = c u: psi = c u^2 / 2, x = sqrt(pi/c) C(u sqrt(c/pi)), y = sqrt(pi/c) S(...).
    L, k1 = 0.8, 2.5
    c = k1 / L
    seg = Clothoid(L, 0.0, k1)
    for u in np.linspace(0.0, L, 37):
        S, C = fresnel(u * math.sqrt(c / math.pi))
        x, y, psi, k = seg.pose(float(u))
        assert x == pytest.approx(math.sqrt(math.pi / c) * C, abs=1e-13)
        assert y == pytest.approx(math.sqrt(math.pi / c) * S, abs=1e-13)
        assert psi == pytest.approx(0.5 * c * u * u, abs=1e-14)
        assert k == pytest.approx(c * u, abs=1e-14)


@settings(max_examples=150, deadline=None)
@given(
    L=st.floats(0.05, 3.0),
    k0=st.floats(-3.0, 3.0),
    k1=st.floats(-3.0, 3.0),
    psi0=st.floats(-4.0, 4.0),
    frac=st.floats(0.0, 1.0),
)
def test_clothoid_position_is_the_integral_of_the_heading(L, k0, k1, psi0, frac):
    seg = Clothoid(L, k0, k1, x0=0.3, y0=-0.2, psi0=psi0)
    u = frac * L
    dk = (k1 - k0) / L

    def heading(v):
        return psi0 + k0 * v + 0.5 * dk * v * v

    ref_x = 0.3 + quad(lambda v: math.cos(heading(v)), 0.0, u, epsabs=1e-13, epsrel=1e-13)[0]
    ref_y = -0.2 + quad(lambda v: math.sin(heading(v)), 0.0, u, epsabs=1e-13, epsrel=1e-13)[0]
    x, y, psi, _ = seg.pose(u)
    assert x == pytest.approx(ref_x, abs=1e-11)
    assert y == pytest.approx(ref_y, abs=1e-11)
    assert psi == pytest.approx(heading(u), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(L=st.floats(0.1, 5.0), k=st.floats(0.05, 5.0), sign=st.sampled_from([-1, 1]),
       psi0=st.floats(-4, 4), frac=st.floats(0, 1))
def test_arc_stays_on_its_circle(L, k, sign, psi0, frac):
    kk = sign * k
    seg = Arc(L, kk, x0=1.0, y0=2.0, psi0=psi0)
    cx = 1.0 - math.sin(psi0) / kk
    cy = 2.0 + math.cos(psi0) / kk
    x, y, psi, kap = seg.pose(frac * L)
    assert math.hypot(x - cx, y - cy) == pytest.approx(1.0 / k, rel=1e-12)
    assert psi == pytest.approx(psi0 + kk * frac * L, abs=1e-12)
    assert kap == kk


def test_straight_segment():
    seg = Straight(2.0, 1.0, 1.0, math.pi / 2)
    x, y, psi, k = seg.pose(1.5)
    assert (x, y, psi, k) == pytest.approx((1.0, 2.5, math.pi / 2, 0.0), abs=1e-15)


@pytest.mark.parametrize("seg", [Straight(2.0), Arc(1.0, 0.5), Clothoid(0.5, 0.0, 1.0)])
def test_a_segment_starts_at_the_origin_along_x_by_default(seg) -> None:  # type: ignore[no-untyped-def]
    """Without a start, every segment starts at (0, 0) heading along +x."""
    assert seg.pose(0.0)[:3] == (0.0, 0.0, 0.0)
    assert (seg.x0, seg.y0, seg.psi0) == (0.0, 0.0, 0.0)


def test_any_positive_length_is_a_segment() -> None:
    """A length need only be above 0 (a 5 cm piece is one), and 0 is refused."""
    for make in (Straight, lambda n: Arc(n, 1.0), lambda n: Clothoid(n, 0.0, 1.0)):
        assert make(0.05).length == 0.05
        with pytest.raises(ParameterError, match="length"):
            make(0.0)


@pytest.mark.parametrize(
    ("seg", "text"),
    [
        (Straight(2.0, 1.0, -1.0, 0.5), "Straight(length=2, x0=1, y0=-1, psi0=0.5)"),
        (Arc(0.7, -2.0, 0.1, 0.2, 1.1), "Arc(length=0.7, curvature=-2, x0=0.1, y0=0.2, psi0=1.1)"),
        (Clothoid(0.3, 0.5, -1.5, 2.0, 0.0, -0.4),
         "Clothoid(length=0.3, k0=0.5, k1=-1.5, x0=2, y0=0, psi0=-0.4)"),
    ],
)
def test_segment_repr_and_end_values_agree_with_its_pose(seg, text):
    assert repr(seg) == text
    k_a = seg.pose(0.0)[3]
    _, _, psi_b, k_b = seg.pose(seg.length)
    assert seg.kappa_start == k_a
    assert seg.kappa_end == pytest.approx(k_b, abs=1e-14)
    assert seg.psi_end == pytest.approx(psi_b, abs=1e-14)


def test_path_builder_is_c1_and_its_derivatives_are_the_tangent_and_curvature():
    path = (
        PathBuilder(0.5, -0.5, 0.3)
        .straight(1.0)
        .clothoid(0.4, 2.0)
        .arc(0.7, 2.0)
        .clothoid(0.4, -1.0)
        .straight(0.5)
        .build()
    )
    h = 1e-6
    for s in np.linspace(h, path.length - h, 400):
        x0, y0, p0, k0 = path.pose(float(s - h))
        x1, y1, p1, k1 = path.pose(float(s + h))
        _, _, psi, k = path.pose(float(s))
        # dp/ds = (cos psi, sin psi), dpsi/ds = curvature (central differences)
        assert (x1 - x0) / (2 * h) == pytest.approx(math.cos(psi), abs=1e-6)
        assert (y1 - y0) / (2 * h) == pytest.approx(math.sin(psi), abs=1e-6)
        if abs(k1 - k0) < 1e-3:  # away from the curvature steps
            assert (p1 - p0) / (2 * h) == pytest.approx(k, abs=1e-6)


def test_path_extends_along_its_end_tangents():
    path = PathBuilder().straight(1.0).arc_angle(math.pi / 2, 1.0).build()
    xe, ye, pe, _ = path.end_pose
    assert (xe, ye, pe) == pytest.approx((2.0, 1.0, math.pi / 2), abs=1e-12)
    assert path.pose(path.length + 2.0) == pytest.approx((2.0, 3.0, math.pi / 2, 0.0), abs=1e-12)
    assert path.pose(-1.5) == pytest.approx((-1.5, 0.0, 0.0, 0.0), abs=1e-12)


def test_path_rejects_a_broken_chain():
    with pytest.raises(ParameterError, match=r"segments\[1\].*not at the end of segment 0"):
        trajectory.Path([Straight(1.0), Straight(1.0, x0=5.0)])


def test_a_chain_is_continuous_to_a_nanometre_and_a_nanoradian() -> None:
    """A gap of 0.5e-9 m or 0.5e-9 rad is a chain; 1.2e-9 of either is a break; and a
    chain need not start along x (the heading test compares headings, not their sum)."""
    trajectory.Path([Straight(1.0), Straight(1.0, x0=1.0 + 0.5e-9)])
    trajectory.Path([Straight(1.0), Straight(1.0, x0=1.0, psi0=0.5e-9)])
    trajectory.Path([Straight(1.0, psi0=0.7), Straight(1.0, x0=math.cos(0.7),
                                                      y0=math.sin(0.7), psi0=0.7)])
    for second in (Straight(1.0, x0=1.0 + 1.2e-9), Straight(1.0, x0=1.0, psi0=1.2e-9)):
        with pytest.raises(ParameterError, match=r"segments\[1\]"):
            trajectory.Path([Straight(1.0), second])


def test_segment_index_and_the_path_ends() -> None:
    """Segments of 1, 2 and 3 m: s below 0 is the first, a segment's start is its own,
    beyond the end the last; the start pose is the first segment's at 0; a path that
    starts on an arc is on the arc just after s = 0, not on its tangent."""
    b = PathBuilder()
    path = b.arc(1.0, 1.0).straight(2.0).arc(3.0, -0.5).build()
    got = [path.segment_index(s) for s in (-1.0, 0.0, 0.999, 1.0, 2.5, 3.0, 5.9, 7.0)]
    assert got == [0, 0, 0, 1, 1, 2, 2, 2]
    assert path.start_pose == (0.0, 0.0, 0.0, 1.0)
    for first in (0.5, 2.0):  # the last segment used is the first one, or another one
        path.pose(first)
        x, y, _psi, k = path.pose(0.05)
        assert (x, y) == pytest.approx((math.sin(0.05), 1.0 - math.cos(0.05)), abs=1e-14)
        assert k == 1.0


def test_path_sample_runs_from_start_to_end() -> None:
    path = PathBuilder().straight(1.0).arc(1.0, 1.0).build()
    two = path.sample(2)
    np.testing.assert_allclose(two, [path.start_pose, path.end_pose], atol=1e-14)
    assert path.sample(11)[0, 0] == 0.0 and path.sample(11)[-1] == pytest.approx(
        path.end_pose, abs=1e-14)
    with pytest.raises(ParameterError):
        path.sample(1)


def test_path_builder_starts_straight_and_turns_by_angle() -> None:
    """The first clothoid starts from curvature 0; arc_angle takes any nonzero angle and
    any positive radius."""
    seg = PathBuilder().clothoid(1.0, 2.0).build().segments[0]
    assert (seg.k0, seg.k1) == (0.0, 2.0)
    small = PathBuilder().arc_angle(0.1, 1.0).build().segments[0]
    assert small.length == pytest.approx(0.1, rel=1e-15)
    tight = PathBuilder().arc_angle(math.pi / 2, 0.05).build().segments[0]
    assert tight.curvature == pytest.approx(20.0, rel=1e-15)
    with pytest.raises(ParameterError, match="nonzero turn"):
        PathBuilder().arc_angle(0.0, 1.0)


def test_figure_eight_bounds() -> None:
    """radius >= 0.5 m and centre_distance > radius (1e-6 relative), at their edges."""
    assert FigureEight(radius=0.5, centre_distance=0.6).params.radius == 0.5
    r = 1.5
    assert FigureEight(radius=r, centre_distance=r * (1.0 + 1.2e-6)).params.radius == r
    assert FigureEight(radius=r, centre_distance=1.2 * r).params.radius == r
    for centre in (r, r * (1.0 + 1e-6)):
        with pytest.raises(ParameterError, match="centre_distance"):
            FigureEight(radius=r, centre_distance=centre)


# ---------------------------------------------------------------------------------------
# Time law
# ---------------------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(v=st.floats(0.1, 5.0), a=st.floats(0.1, 5.0), t=st.floats(0.0, 20.0))
def test_speed_profile_distance_is_the_integral_of_speed(v, a, t):
    p = SpeedProfile(v, a)
    ref = quad(p.speed, 0.0, t, points=[p.ramp_time] if p.ramp_time < t else None,
               epsabs=1e-12, epsrel=1e-12)[0]
    assert p.distance(t) == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert p.time_at(p.distance(t)) == pytest.approx(t, rel=1e-9, abs=1e-9)
    assert 0.0 <= p.speed(t) <= v


def test_speed_profile_acceleration_is_the_ramp_rate_then_zero() -> None:
    """dv*/dt: 0 at rest, the ramp's rate from the first instant of the ramp, 0 in
    cruise (1.7 m/s at 1 m/s^2: the ramp lasts 1.7 s)."""
    p = SpeedProfile(1.7, 1.0)
    assert [p.acceleration(t) for t in (-1.0, 0.0, 0.05, 1.0, 1.69, 1.71, 5.0)] == [
        0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0]


def test_speed_profile_validates():
    with pytest.raises(ParameterError, match="cruise_speed"):
        SpeedProfile(-1.0, 1.0)
    with pytest.raises(ParameterError, match="accel"):
        SpeedProfile(1.0, 0.0)


# ---------------------------------------------------------------------------------------
# The paper's bend
# ---------------------------------------------------------------------------------------


def test_right_bend_is_the_documented_paper_manoeuvre():
    ref = RightBend.paper()
    p = ref.params
    assert (p.cruise_speed, p.accel, p.radius) == (1.7, 1.0, 0.54)
    curv = ref.path.sample(20001)[:, 3]
    assert curv.min() == pytest.approx(-1.0 / 0.54, rel=1e-12)  # minimum radius 0.54 m
    assert curv.max() <= 1e-12  # a right bend only
    _xe, _ye, pe, ke = ref.path.end_pose
    assert pe == pytest.approx(-math.pi / 2, abs=1e-12)  # turned right by 90 deg
    assert ke == 0.0
    bend_end = ref.length - p.run_out
    assert ref.duration - ref.time_at(bend_end) >= 4.0  # >= 4 s of straight after the bend
    assert ref.sample(1.0).v == pytest.approx(1.0)
    assert ref.sample(1.7).v == pytest.approx(1.7)
    assert ref.sample(5.0).v == pytest.approx(1.7)
    assert ref.time_at(p.lead_in) > p.cruise_speed / p.accel  # cruising before the bend


#: The defaults of docs/control.md's table of reference families, typed from it.
DOCUMENTED_DEFAULTS = {
    "right-bend": dict(cruise_speed=1.7, accel=1.0, lead_in=2.0, clothoid_length=0.3,
                       radius=0.54, angle=math.pi / 2, run_out=8.0),
    "straight": dict(cruise_speed=1.0, accel=1.0, length=20.0, heading=0.0),
    "circle": dict(cruise_speed=1.0, radius=2.0, laps=2.0, direction="left"),
    "lane-change": dict(cruise_speed=1.0, offset=1.0, lead_in=3.0, transition=5.0,
                        run_out=5.0),
    "s-curve": dict(cruise_speed=1.0, radius=1.5, angle=math.pi / 2, clothoid_length=0.5,
                    lead_in=3.0, middle=0.0, run_out=5.0),
    "figure-eight": dict(cruise_speed=1.0, radius=1.5, centre_distance=3.0, laps=1),
}


@pytest.mark.parametrize("name", sorted(DOCUMENTED_DEFAULTS))
def test_the_reference_families_have_the_documented_defaults(name: str) -> None:
    p = trajectory.get(name).params
    for field, value in DOCUMENTED_DEFAULTS[name].items():
        assert getattr(p, field) == value, field


def test_the_paper_bend_is_the_documented_timeline() -> None:
    """docs/control.md: a 2 m straight, a 0.3 m clothoid, a 0.548 m arc, a 0.3 m
    clothoid and 8 m of straight (11.148 m); the bend from t = 2.03 s to 2.70 s, the end
    at t = 7.41 s."""
    ref = RightBend.paper()
    lengths = [seg.length for seg in ref.path.segments]
    arc = (math.pi / 2 - 0.3 / 0.54) * 0.54
    assert lengths == pytest.approx([2.0, 0.3, arc, 0.3, 8.0], rel=1e-12)
    assert arc == pytest.approx(0.548, abs=5e-4)
    assert ref.length == pytest.approx(2.0 + 0.3 + arc + 0.3 + 8.0, rel=1e-12)
    assert ref.time_at(2.0) == pytest.approx(2.03, abs=5e-3)
    assert ref.time_at(2.6 + arc) == pytest.approx(2.70, abs=5e-3)
    assert ref.duration == pytest.approx(7.41, abs=5e-3)


@pytest.mark.parametrize("middle", [0.0, 0.05, 0.7])
def test_the_s_curve_turns_left_then_right_by_its_angle(middle: float) -> None:
    """Each bend is a clothoid to +-1/radius, an arc and a clothoid back to 0, turning
    by ``angle``: the heading is +angle between the bends and 0 after them, the arcs'
    curvature +-1/radius, the straights' 0, and the length the sum of the parts."""
    r, angle, cl, lead, out = 1.2, 1.1, 0.4, 2.5, 3.5
    ref = trajectory.get("s-curve", radius=r, angle=angle, clothoid_length=cl,
                         lead_in=lead, middle=middle, run_out=out)
    arc = (angle - cl / r) * r
    bend = 2 * cl + arc
    lengths = [seg.length for seg in ref.path.segments]
    expected = [lead, cl, arc, cl] + ([middle] if middle > 0 else []) + [cl, arc, cl, out]
    assert lengths == pytest.approx(expected, rel=1e-12)
    assert ref.length == pytest.approx(lead + 2 * bend + middle + out, rel=1e-12)
    pose = ref.path.pose
    assert pose(lead + cl + arc / 2)[3] == pytest.approx(1.0 / r, rel=1e-12)
    assert pose(lead + bend)[2] == pytest.approx(angle, abs=1e-12)
    assert pose(lead + bend + middle / 2)[3] == pytest.approx(0.0, abs=1e-12)
    assert pose(lead + bend + middle + cl + arc / 2)[3] == pytest.approx(-1.0 / r, rel=1e-12)
    end = pose(ref.length)
    assert end[2] == pytest.approx(0.0, abs=1e-12) and end[3] == pytest.approx(0.0, abs=1e-12)
    assert pose(ref.length - out / 2)[3] == pytest.approx(0.0, abs=1e-12)


def test_the_s_curve_bounds() -> None:
    """Lengths need only be above 0 (the middle straight may be 0), the angle is at most
    pi and above the clothoids' turn."""
    tiny = dict(clothoid_length=0.01)
    assert trajectory.get("s-curve", radius=0.05, angle=0.5, **tiny).params.radius == 0.05
    assert trajectory.get("s-curve", angle=0.05, **tiny).params.angle == 0.05
    assert trajectory.get("s-curve", angle=math.pi).params.angle == math.pi
    assert trajectory.get("s-curve", **tiny).params.clothoid_length == 0.01
    short = trajectory.get("s-curve", lead_in=0.05, middle=0.05, run_out=0.05)
    assert (short.params.lead_in, short.params.middle, short.params.run_out) == (0.05,) * 3
    for bad in (dict(angle=3.2), dict(angle=0.3), dict(middle=-0.1), dict(radius=0.0)):
        with pytest.raises(ParameterError, match=next(iter(bad))):
            trajectory.get("s-curve", **bad)


@pytest.mark.parametrize(("direction", "sign"), [("left", 1.0), ("right", -1.0)])
def test_a_circle_turns_its_way_round_its_centre(direction: str, sign: float) -> None:
    """Left: counter-clockwise round (0, R); right: clockwise round (0, -R); ``laps``
    turns of 2 pi R each."""
    r, laps = 1.5, 1.25
    ref = trajectory.get("circle", radius=r, laps=laps, direction=direction)
    assert ref.length == pytest.approx(2 * math.pi * r * laps, rel=1e-12)
    x, y, psi, k = ref.path.pose(math.pi * r / 2)  # a quarter lap
    assert (x, y, psi, k) == pytest.approx((r, sign * r, sign * math.pi / 2, sign / r),
                                           rel=1e-12, abs=1e-12)
    for s in np.linspace(0.0, ref.length, 17):
        x, y, _, _ = ref.path.pose(float(s))
        assert math.hypot(x, y - sign * r) == pytest.approx(r, rel=1e-12)


def test_the_circle_bounds() -> None:
    """radius >= 0.5 m, 0 < laps <= 1000."""
    assert trajectory.get("circle", radius=0.5).params.radius == 0.5
    assert trajectory.get("circle", laps=0.05).params.laps == 0.05
    assert trajectory.get("circle", laps=1000.0).params.laps == 1000.0
    for bad in (dict(radius=0.49), dict(laps=0.0), dict(laps=1000.5)):
        with pytest.raises(ParameterError, match=next(iter(bad))):
            trajectory.get("circle", **bad)


def test_a_straight_line_runs_its_length_at_its_heading() -> None:
    """From the origin, ``length`` along ``heading``; 0 < length, -10 < heading < 10 rad."""
    ref = trajectory.get("straight", length=0.05, heading=-9.9)
    assert ref.path.pose(0.05) == pytest.approx(
        (0.05 * math.cos(-9.9), 0.05 * math.sin(-9.9), -9.9, 0.0), rel=1e-12, abs=1e-15)
    assert trajectory.get("straight", heading=9.9).params.heading == 9.9
    for bad in (dict(length=0.0), dict(heading=10.0), dict(heading=-10.0)):
        with pytest.raises(ParameterError, match=next(iter(bad))):
            trajectory.get("straight", **bad)


def test_a_right_bend_without_clothoids_steps_its_curvature() -> None:
    """clothoid_length = 0 gives straight, arc, straight with the curvature stepping to
    -1 / R at the lead-in's end; any positive length gives the two clothoids."""
    ref = RightBend(clothoid_length=0.0, radius=0.5)
    assert len(ref.path.segments) == 3
    assert ref.path.pose(2.0 + 1e-9)[3] == pytest.approx(-2.0, rel=1e-12)
    assert len(RightBend(clothoid_length=0.05).path.segments) == 5


def test_the_bend_and_lane_change_bounds() -> None:
    """Lengths need only be above 0; a right bend turns by less than a full turn; a
    lane change's offset is 0 < |offset| < 0.6 transition and below 1 km."""
    assert RightBend(lead_in=0.05, run_out=0.05).length > 0.1
    assert RightBend(radius=0.05, clothoid_length=0.0).params.radius == 0.05
    with pytest.raises(ParameterError, match="angle"):
        RightBend(angle=6.4)
    assert RightBend(angle=0.05, clothoid_length=0.0).params.angle == 0.05
    assert LaneChange(offset=0.05).params.offset == 0.05
    assert LaneChange(offset=-2.95).params.offset == -2.95
    assert LaneChange(lead_in=0.05, run_out=0.05, offset=0.01, transition=0.05).length > 0.1
    for bad in (dict(offset=3.0), dict(offset=0.0), dict(offset=1200.0, transition=2100.0),
                dict(offset=-1200.0, transition=2100.0)):
        with pytest.raises(ParameterError, match="offset"):
            LaneChange(**bad)
    with pytest.raises(ParameterError, match=r"0\.6 \* transition = 3 m"):
        LaneChange(offset=3.0)


@pytest.mark.parametrize("offset, transition", [(1.0, 5.0), (-0.4, 2.5), (2.9, 8.0)])
def test_a_lane_change_reaches_its_offset_on_any_transition(offset: float,
                                                           transition: float) -> None:
    """The peak curvature found from the four clothoids' offset integral gives the path
    (integrated by its own segments) that offset, parallel, for quarter lengths other
    than 1 m too."""
    ref = LaneChange(offset=offset, transition=transition)
    _x, ye, pe, ke = ref.path.end_pose
    assert ye == pytest.approx(offset, abs=1e-11)
    assert (pe, ke) == (pytest.approx(0.0, abs=1e-12), pytest.approx(0.0, abs=1e-12))
    assert math.copysign(1.0, ref.params.peak_curvature) == math.copysign(1.0, offset)


def test_lane_change_reaches_its_offset_parallel():
    ref = LaneChange(offset=-0.8, transition=4.0)
    _xe, ye, pe, ke = ref.path.end_pose
    assert ye == pytest.approx(-0.8, abs=1e-12)
    assert pe == pytest.approx(0.0, abs=1e-12)
    assert ke == pytest.approx(0.0, abs=1e-12)


def test_figure_eight_closes_on_itself():
    ref = FigureEight(laps=2)
    x, y, psi, _ = ref.path.end_pose
    assert (x, y, psi) == pytest.approx((0.0, 0.0, ref.params.alpha), abs=1e-9)
    lap = ref.params.lap_length
    assert ref.length == pytest.approx(2 * lap, rel=1e-12)
    xm, ym, _, _ = ref.path.pose(lap / 2)
    assert (xm, ym) == pytest.approx((0.0, 0.0), abs=1e-9)  # the crossing


# ---------------------------------------------------------------------------------------
# Every reference: protocol, sample vs project
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", trajectory.available())
def test_sample_and_project_agree(name):
    ref = trajectory.get(name)
    assert isinstance(ref, Reference)
    ref.reset()
    ts = np.arange(0.0, ref.duration + 1.0, 0.01)
    for t in ts:
        p = ref.sample(float(t))
        pr = ref.project(p.x, p.y)
        assert pr.s_arc == pytest.approx(p.s_arc, abs=1e-7), f"t = {t}"
        assert abs(pr.d) < 1e-9
        assert (pr.x, pr.y) == pytest.approx((p.x, p.y), abs=1e-9)
        assert pr.psi == pytest.approx(p.psi, abs=1e-9)
    assert ref.projector.fallbacks == 0


@pytest.mark.parametrize("name", trajectory.available())
def test_a_point_offset_along_the_normal_projects_back_with_signed_d(name):
    ref = trajectory.get(name)
    ref.reset()
    delta = 0.1  # [m], well inside every radius of curvature
    for i, t in enumerate(np.arange(0.0, ref.duration, 0.02)):
        p = ref.sample(float(t))
        off = delta if i % 2 == 0 else -delta
        # left normal N = (-sin psi, cos psi): d > 0 on the left
        pr = ref.project(p.x - off * math.sin(p.psi), p.y + off * math.cos(p.psi))
        assert pr.d == pytest.approx(off, abs=1e-9)
        assert pr.s_arc == pytest.approx(p.s_arc, abs=1e-7)


def test_signed_distance_is_positive_on_the_left():
    ref = trajectory.get("straight")
    assert ref.project(5.0, 0.3).d == pytest.approx(0.3)
    assert ref.project(5.0, -0.3).d == pytest.approx(-0.3)
    circ = trajectory.get("circle", radius=2.0)  # counter-clockwise: centre on the left
    circ.reset()
    assert circ.project(0.0, 0.5).d == pytest.approx(0.5)  # inside the circle: left
    bend = RightBend.paper()  # turning right: the outside of the bend is on the left
    bend.reset()
    s_mid = bend.params.lead_in + 0.3 + 0.27
    for s in np.linspace(0.0, s_mid, 200):
        x, y, psi, k = bend.path.pose(float(s))
        pr = bend.project(x + 0.05 * math.sin(psi), y - 0.05 * math.cos(psi))  # right side
    assert pr.d == pytest.approx(-0.05, abs=1e-9)
    assert k < 0.0


def test_figure_eight_crossing_is_tracked_locally():
    ref = FigureEight()
    lap = ref.params.lap_length
    ref.reset()
    # Drive through both passes of the crossing, 1 cm left of the path.
    s_values = []
    for s in np.arange(0.0, lap + 0.5, 0.005):
        x, y, psi, _ = ref.path.pose(float(s))
        pr = ref.project(x - 0.01 * math.sin(psi), y + 0.01 * math.cos(psi))
        s_values.append(pr.s_arc)
        assert pr.s_arc == pytest.approx(s, abs=1e-7)
        assert pr.d == pytest.approx(0.01, abs=1e-9)
    assert np.all(np.diff(s_values) > 0.0)
    # At the second pass, the crossing point itself projects on the second branch,
    # although the first branch (s = 0) passes through the same point.
    ref.projector.reset(lap / 2 - 0.01)
    pr = ref.project(0.0, 0.0)
    assert pr.s_arc == pytest.approx(lap / 2, abs=1e-7)
    assert pr.psi == pytest.approx(math.pi - ref.params.alpha - 2 * math.pi, abs=1e-9)
    # and a point just off the crossing, on the first pass, stays on the first branch
    ref.projector.reset(0.0)
    pr = ref.project(0.0, 0.02)
    assert abs(pr.s_arc) < 0.05


def test_projection_recovers_from_a_jump_with_the_fallback_scan():
    ref = trajectory.get("s-curve")
    ref.reset()
    x, y, _, _ = ref.path.pose(1.2)  # 1.2 m ahead at once
    pr = ref.project(x, y + 0.01)
    assert pr.s_arc == pytest.approx(1.2, abs=1e-3)


# ---------------------------------------------------------------------------------------
# Registry and validation
# ---------------------------------------------------------------------------------------


def test_registry_lists_every_family():
    assert set(trajectory.available()) == {
        "right-bend", "straight", "circle", "lane-change", "s-curve", "figure-eight"
    }


def test_unknown_reference_and_parameter_raise():
    with pytest.raises(ParameterError, match="expected one of"):
        trajectory.get("spiral")
    with pytest.raises(ParameterError, match="radiuss"):
        trajectory.get("circle", radiuss=2.0)


@pytest.mark.parametrize(
    ("name", "params", "field"),
    [
        ("circle", {"radius": -1.0}, "radius"),
        ("circle", {"direction": "up"}, "direction"),
        ("right-bend", {"angle": 0.1}, "angle"),
        ("lane-change", {"offset": 10.0}, "offset"),
        ("figure-eight", {"centre_distance": 1.0}, "centre_distance"),
        ("figure-eight", {"laps": 1.5}, "laps"),
        ("straight", {"cruise_speed": math.nan}, "cruise_speed"),
    ],
)
def test_bad_parameters_name_the_field(name, params, field):
    with pytest.raises(ParameterError, match=field):
        trajectory.get(name, **params)


# ---------------------------------------------------------------------------------------
# The compiled path and projection against the interpreted reference
# ---------------------------------------------------------------------------------------

from qprover.trajectory.path_kernel import compile_path, path_pose  # noqa: E402
from qprover.trajectory.projection import LocalProjector  # noqa: E402


@pytest.mark.parametrize("name", trajectory.available())
def test_compiled_pose_equals_path_pose(name):
    ref = trajectory.get(name)
    tab = compile_path(ref.path)
    assert tab is not None and ref.projector.compiled
    for s in np.linspace(-1.0, ref.path.length + 1.0, 2001):
        got = path_pose(tab.segs, tab.knots, tab.ends, tab.gl, float(s))
        assert got == pytest.approx(ref.path.pose(float(s)), rel=1e-13, abs=1e-13), s


@pytest.mark.parametrize("name", trajectory.available())
def test_compiled_projection_equals_the_interpreted_one(name):
    """A wandering point (up to 0.6 m off the path, with jumps that force the grid
    scan): both projectors give the same foot points and count the same scans."""
    ref = trajectory.get(name)
    fast = LocalProjector(ref.path)
    slow = LocalProjector(ref.path, compiled=False)
    assert fast.compiled and not slow.compiled
    rng = np.random.default_rng(7)
    n = 3000
    for i, s in enumerate(np.linspace(0.0, ref.path.length, n)):
        x, y, psi, _ = ref.path.pose(float(s))
        off = 0.6 * math.sin(0.013 * i) + 0.05 * rng.standard_normal()
        qx, qy = x - off * math.sin(psi), y + off * math.cos(psi)
        if i % 97 == 0:  # a jump beyond the search window: the grid scan
            fast.reset(float(s) - 0.4)
            slow.reset(float(s) - 0.4)
            qx, qy, _, _ = ref.path.pose(float(s) + 1.2)
        a = fast.project(qx, qy)
        b = slow.project(qx, qy)
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9), (i, a, b)
    assert fast.fallbacks == slow.fallbacks
    assert fast.fallbacks > 0  # the scan was exercised (reset() zeroes the count)


def test_a_path_with_an_unknown_segment_type_is_projected_interpreted():
    class Shifted(Straight):
        """A user segment type: a straight, but not the built-in class."""

    from qprover.trajectory.path import Path

    path = Path([Shifted(5.0)])
    assert compile_path(path) is None
    proj = LocalProjector(path)
    assert not proj.compiled
    assert proj.project(2.0, 0.5).d == pytest.approx(0.5)


@pytest.mark.parametrize("name", ["right-bend", "figure-eight"])
def test_sample_many_and_project_many_equal_successive_calls(name):
    a, b = trajectory.get(name), trajectory.get(name)
    a.reset()
    b.reset()
    ts = np.arange(0.0, a.duration, 0.01)
    rows = a.sample_many(ts)
    assert rows.shape == (ts.size, 7)
    for t, row in zip(ts, rows, strict=True):
        assert tuple(row) == pytest.approx(tuple(b.sample(float(t))), rel=1e-13, abs=1e-13)
    xs = rows[:, 0] + 0.2 * np.sin(ts)
    ys = rows[:, 1] - 0.1 * np.cos(3 * ts)
    feet = a.project_many(xs, ys)
    for x, y, row in zip(xs, ys, feet, strict=True):
        assert tuple(row) == pytest.approx(tuple(b.project(float(x), float(y))), rel=1e-12,
                                           abs=1e-12)
    assert a.projector.arc_position == pytest.approx(b.projector.arc_position)
    with pytest.raises(ParameterError, match="expected as many"):
        a.project_many(xs, ys[:-1])


def test_the_projector_starts_at_the_path_start_with_its_documented_window() -> None:
    """A reference's projector searches 0.5 m behind and 1.5 m ahead of its last arc
    position (the look-ahead the circle's minimum radius is sized against), starts at
    s = 0, and a reset (of the projector, or of the reference) returns it there; any
    positive window is one."""
    ref = trajectory.get("right-bend")
    proj = ref.projector
    assert (proj.window_back, proj.window_ahead, proj.arc_position) == (0.5, 1.5, 0.0)
    ref.project(1.0, 0.1)  # on the 2 m lead-in, along x
    assert proj.arc_position == pytest.approx(1.0, abs=1e-12)
    ref.reset()
    assert proj.arc_position == 0.0
    proj.arc_position = 3.0
    proj.reset()
    assert proj.arc_position == 0.0
    own = LocalProjector(ref.path)  # built alone, the same window
    assert (own.window_back, own.window_ahead) == (0.5, 1.5)
    small = LocalProjector(ref.path, window_back=0.05, window_ahead=0.05)
    assert (small.window_back, small.window_ahead, small.arc_position) == (0.05, 0.05, 0.0)
