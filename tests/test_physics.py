"""The physics kernels, each tested once: compiled against its interpreted form (bit for
bit), and against an independent form (a closed form, a finite difference, the matrix
of the paper, a hand value)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from qprover import physics
from qprover.terramechanics import Soil, Wheel
from qprover.vehicle import VehicleParams

speed = st.floats(-5.0, 5.0, allow_nan=False)
floor = st.floats(1e-3, 0.2)
slip_value = st.floats(-1.0, 1.0)


def _same(kernel, *args):  # type: ignore[no-untyped-def]
    """The compiled kernel's value, after checking it equals the interpreted form."""
    got = kernel(*args)
    assert got == getattr(kernel, "py_func", kernel)(*args)  # (NUMBA_DISABLE_JIT: itself)
    return got


# -- Eq. 1 ---------------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(v=speed, rw=speed, f=floor)
def test_slip_is_the_corrected_eq1(v: float, rw: float, f: float) -> None:
    s = _same(physics.slip, v, rw, f)
    ref = min(1.0, max(-1.0, (rw - v) / max(abs(rw), abs(v), f)))  # docs/theory.md
    assert s == pytest.approx(ref, rel=1e-15, abs=1e-15)
    s2, _, _ = _same(physics.slip_partials, v, rw, f)
    assert s2 == pytest.approx(s, rel=1e-15, abs=1e-15)
    # odd under (v, R w) -> (-v, -R w), and of the sign of R w - v
    assert physics.slip(-v, -rw, f) == pytest.approx(-s, abs=1e-15)
    assert s == 0.0 or math.copysign(1.0, s) == math.copysign(1.0, rw - v)


@settings(max_examples=300, deadline=None)
@given(v=speed, rw=speed, f=floor)
def test_slip_partials_match_a_finite_difference(v: float, rw: float, f: float) -> None:
    s, ds_drw, ds_dv = physics.slip_partials(v, rw, f)
    h = 1e-7
    # away from the kinks (|R w| = |v|, the floor, the clip) the partials are smooth
    margin = 10 * h
    a, b = abs(rw), abs(v)
    if (abs(a - b) < margin or abs(max(a, b) - f) < margin or abs(abs(s) - 1.0) < 1e-6
            or (min(a, b) < margin and max(a, b) < f + margin)):
        return
    d_rw = (physics.slip(v, rw + h, f) - physics.slip(v, rw - h, f)) / (2 * h)
    d_v = (physics.slip(v + h, rw, f) - physics.slip(v - h, rw, f)) / (2 * h)
    assert ds_drw == pytest.approx(d_rw, rel=1e-5, abs=1e-6)
    assert ds_dv == pytest.approx(d_v, rel=1e-5, abs=1e-6)


def test_slip_hand_values() -> None:
    assert physics.slip(1.0, 1.25, 0.05) == pytest.approx(0.2)  # 1 - v / (R w)
    assert physics.slip(1.25, 1.0, 0.05) == pytest.approx(-0.2)  # R w / v - 1
    assert physics.slip(0.0, 0.0, 0.05) == 0.0  # regularised at rest
    assert physics.slip(0.0, 0.01, 0.05) == pytest.approx(0.2)  # (R w - v) / floor
    assert physics.slip(1.0, -1.0, 0.05) == -1.0  # clipped


def test_slip_partials_at_pure_spin_and_locked_wheel() -> None:
    # s = +-1 exactly is inside the closed range, not clipped: the partials are the
    # formula's (one-sided: the side that stays in [-1, 1]), not the clip's zeros.
    # Pure spin from rest (v = 0, R w = 1.2): s = 1 - v / (R w).
    assert physics.slip_partials(0.0, 1.2, 0.05) == (1.0, 0.0, -1.0 / 1.2)
    # Locked wheel (R w = 0, v = 0.8): s = R w / |v| - 1.
    assert physics.slip_partials(0.8, 0.0, 0.05) == (-1.0, 1.0 / 0.8, 0.0)
    # Beyond them the clip holds s and zeroes the partials.
    assert physics.slip_partials(-0.1, 1.2, 0.05) == (1.0, 0.0, 0.0)
    assert physics.slip_partials(0.8, -0.1, 0.05) == (-1.0, 0.0, 0.0)


# -- Eqs. 2-5 -----------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(z=st.floats(1e-5, 0.09), n=st.floats(0.2, 1.5), kc=st.floats(0.0, 1e5),
       kphi=st.floats(1e4, 6e6), width=st.floats(0.02, 0.3))
def test_bekker_kernels_against_the_closed_forms(z: float, n: float, kc: float, kphi: float,
                                                 width: float) -> None:
    D = 0.2
    fn = _same(physics.bekker_normal_force, z, D, width, n, kc, kphi)
    rr = _same(physics.compaction_resistance, z, D, width, n, kc, kphi)
    l = _same(physics.contact_length, z, D)
    assert l == pytest.approx(math.sqrt(D * z - z * z), rel=1e-14)
    r = min(width, l)
    k = kc / r + kphi
    assert fn == pytest.approx(width * k * (3 - n) * math.sqrt(D) * z ** (n + 0.5) / 3,
                               rel=1e-12)  # Eq. 2
    assert rr == pytest.approx(width * k * z ** (n + 1) / (n + 1), rel=1e-12)  # Eq. 4
    # no contact at and above the surface (z = 0 would divide by r = l(0) = 0)
    for z0 in (0.0, -1e-3):
        assert physics.bekker_normal_force(z0, D, width, n, kc, kphi) == 0.0
        assert physics.compaction_resistance(z0, D, width, n, kc, kphi) == 0.0
        assert physics.contact_length(z0, D) == 0.0
    assert physics.contact_length(D, D) == 0.0  # sunk to the axle's far side: no chord


def _shear_fraction_reference(x: float) -> tuple[float, float]:
    """g(x) = 1 - (1 - e^-x) / x and g'(x) = (1 - e^-x - x e^-x) / x^2 in 60-digit
    decimal arithmetic: free of the cancellation that the float forms suffer near 0."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 60
        X = Decimal(x)
        e = (-X).exp()
        return float(1 - (1 - e) / X), float((1 - e - X * e) / (X * X))


@pytest.mark.parametrize("x", [1e-12, 1e-8, 1e-5, 1e-4, 5e-4, 9.99e-4, 1e-3, 1.001e-3,
                               2e-3, 1e-2, 0.1, 1.0, 10.0, 40.0])
def test_shear_fraction_against_exact_arithmetic(x: float) -> None:
    # Below SERIES_X the Taylor series is exact to a few ulps (its truncation is
    # x^4/360 for g and x^4/72 for g'); above it the expm1 form loses up to about
    # 1.4e-13 relative just past the threshold, to cancellation (docs/results.md).
    g, gd = _same(physics.shear_fraction, x)
    ref_g, ref_gd = _shear_fraction_reference(x)
    series = x < physics.SERIES_X
    assert g == pytest.approx(ref_g, rel=5e-15 if series else 2e-13)
    assert gd == pytest.approx(ref_gd, rel=3e-14 if series else 2e-13)


@settings(max_examples=300, deadline=None)
@given(s=slip_value, fm=st.floats(0.0, 200.0), lk=st.floats(0.01, 40.0))
def test_janosi_traction_is_odd_bounded_and_its_slope_matches(s: float, fm: float,
                                                              lk: float) -> None:
    ft, dft = _same(physics.janosi_traction, s, fm, lk)
    assert physics.janosi_traction(-s, fm, lk)[0] == -ft  # odd (exactly)
    assert abs(ft) <= fm * (1.0 + 1e-15)
    x = abs(s) * lk
    if x > 1e-2:  # Eq. 5 in exp form (the series branch is checked in test_compiled_core)
        closed = math.copysign(fm * (1.0 - (1.0 - math.exp(-x)) / x), s)
        assert ft == pytest.approx(closed, rel=1e-12, abs=1e-12)
    h = 1e-6
    if h < abs(s) < 1.0 - h:
        fd = (physics.janosi_traction(s + h, fm, lk)[0]
              - physics.janosi_traction(s - h, fm, lk)[0]) / (2 * h)
        assert dft == pytest.approx(fd, rel=1e-5, abs=1e-6 * max(fm, 1.0))


@settings(max_examples=300, deadline=None)
@given(x=st.floats(0.0, 40.0), frac=st.floats(0.0, 0.999))
def test_inverse_shear_fraction_round_trips(x: float, frac: float) -> None:
    g_max = physics.shear_fraction(x)[0]
    f = frac * g_max
    xi = _same(physics.invert_shear_fraction, f, x)
    assert 0.0 <= xi <= x
    assert physics.shear_fraction(xi)[0] == pytest.approx(f, rel=1e-11, abs=1e-15)


def test_max_shear_force_hand_value() -> None:
    s = Soil.paper_dry_sand()
    got = _same(physics.max_shear_force, 0.04, 0.06, s.c, s.phi, 44.145)
    assert got == pytest.approx(0.04 * 0.06 * 1150.0 + 44.145 * math.tan(math.radians(31.5)))


# -- Eq. 6 and the relaxation ---------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(d=st.floats(-0.2, 0.2), mu_fn=st.floats(0.0, 100.0), dls=st.floats(1e-3, 0.05))
@example(d=1e-6, mu_fn=1.0, dls=0.0078125)  # found by a fresh-clone run
def test_lateral_force_opposes_the_displacement_and_saturates(d: float, mu_fn: float,
                                                              dls: float) -> None:
    f = _same(physics.lateral_force, d, mu_fn, dls)
    assert physics.lateral_force(-d, mu_fn, dls) == -f
    assert abs(f) <= mu_fn
    assert f * d <= 0.0
    x = abs(d) / dls
    # the exp form where it is accurate, its first-order series where it cancels
    mag = (mu_fn * (1.0 - math.exp(-x)) if x > 1e-3  # its series where exp cancels:
           else mu_fn * x * (1.0 - x / 2.0 * (1.0 - x / 3.0 * (1.0 - x / 4.0))))
    assert f == pytest.approx(-math.copysign(1.0, d) * mag, rel=1e-9, abs=1e-300)


@settings(max_examples=200, deadline=None)
@given(d=st.floats(-0.05, 0.05), v_lat=speed, v_roll=st.floats(0.0, 5.0),
       L=st.floats(1e-3, 0.1), d_max=st.floats(1e-3, 0.1))
def test_relaxation_is_the_implicit_euler_step(d: float, v_lat: float, v_roll: float,
                                                L: float, d_max: float) -> None:
    h = 1e-3
    got = _same(physics.relax_lateral, d, h, v_lat, v_roll, L, d_max)
    # implicit Euler of d' = v_lat - (v_roll / L) d: d1 = d + h (v_lat - v_roll d1 / L)
    d1 = min(d_max, max(-d_max, (d + h * v_lat) / (1.0 + h * v_roll / L)))
    assert got == pytest.approx(d1, rel=1e-14, abs=1e-18)
    assert abs(got) <= d_max


def test_rolling_speed_laws() -> None:
    assert physics.rolling_speed(physics.ROLL_MAX, -0.3, 0.5, 0.4) == 0.5
    assert physics.rolling_speed(physics.ROLL_MAX, 0.1, -0.5, 0.0) == 0.5  # in reverse: |v_x|
    assert physics.rolling_speed(physics.ROLL_RIM, -0.3, 0.5, 0.4) == 0.3
    assert physics.rolling_speed(physics.ROLL_GROUND, -0.3, 0.3, 0.4) == pytest.approx(0.5)
    for law in (physics.ROLL_MAX, physics.ROLL_RIM, physics.ROLL_GROUND):
        assert (physics.rolling_speed(law, 0.7, -0.2, 0.1)
                == _same(physics.rolling_speed, law, 0.7, -0.2, 0.1))


# -- Eqs. 18-20 ---------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(fl=st.lists(st.floats(-50.0, 50.0), min_size=4, max_size=4),
       t=st.tuples(st.floats(-100.0, 100.0), st.floats(-50.0, 50.0)))
def test_wrench_maps_against_the_paper_matrices(fl: list[float], t: tuple[float, float]
                                                ) -> None:
    v = VehicleParams.paper()
    m = _same(physics.lateral_moment, v.a, *fl)
    assert m == pytest.approx((v.A_l @ np.array(fl))[1], rel=1e-12, abs=1e-12)  # Eq. 18
    right, left = _same(physics.eq20_split, t[0], t[1], v.b)
    x = np.linalg.pinv(v.A_t) @ np.array(t)  # Eq. 19's numeric pseudo-inverse
    np.testing.assert_allclose([right, right, left, left], x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v.A_t @ x, t, rtol=1e-12, atol=1e-10)  # it is exact


def test_the_matrices_of_eqs_17_and_18_are_written_once() -> None:
    # The paper's Eq. 17 and the corrected Eq. 18, written out by hand for a = 0.35 m,
    # b = 0.23 m; the vehicle's and the allocation problem's maps are those of
    # physics.wrench (one implementation), and A_l's moment row is lateral_moment's.
    from qprover.allocation.problem import AllocationQP

    v = VehicleParams.paper()
    assert (v.a, v.b) == (0.35, 0.23)
    a_t = np.array([[1.0, 1.0, 1.0, 1.0], [0.23, 0.23, -0.23, -0.23]])
    a_l = np.array([[0.0, 0.0, 0.0, 0.0], [-0.35, 0.35, 0.35, -0.35]])
    qp = AllocationQP.for_vehicle(v)
    for got_t, got_l in ((v.A_t, v.A_l), (qp.A_t, qp.A_l),
                         (physics.traction_map(v.b), physics.lateral_map(v.a))):
        assert np.array_equal(got_t, a_t) and np.array_equal(got_l, a_l)
    fl = np.array([1.0, -2.0, 4.0, 8.0])
    assert physics.lateral_moment(v.a, *fl) == pytest.approx((a_l @ fl)[1], rel=1e-15)
    assert (a_l @ fl)[1] == pytest.approx(0.35 * (-2.0 + 4.0 - 1.0 - 8.0), rel=1e-15)


def test_contact_model_uses_the_kernels() -> None:
    """The public API's numbers are the kernels' (one implementation)."""
    from qprover.terramechanics import ContactModel

    cm = ContactModel(Soil.paper_dry_sand(), Wheel.paper())
    p = cm.patch(44.145)
    assert p.traction(0.3) == physics.janosi_traction(0.3, p.F_m, p.l_over_K)[0]
    assert p.lateral_force(0.004) == physics.lateral_force(0.004, p.mu_ls * p.Fn, p.d_ls)
    assert p.R_r == physics.compaction_resistance(p.z, 0.2, 0.06, 0.705, 6940.0, 505800.0)
