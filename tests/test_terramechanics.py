"""Wheel-soil model (Eqs. 1-6): properties, hand-derived values and an external check."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _strategies import soil_space, wheel_space
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from qprover.errors import ParameterError
from qprover.terramechanics import (
    SLIP_SPEED_FLOOR,
    ContactModel,
    Soil,
    Wheel,
    get_preset,
    preset_names,
    slip_ratio,
)

PAPER_FN = (14.0 + 4 * 1.0) * 9.81 / 4  # Eq. 21 [N]


@pytest.fixture(scope="module")
def paper() -> ContactModel:
    return ContactModel(Soil.paper_dry_sand(), Wheel.paper())


# A wide but realistic space of soils and wheels.
soils = soil_space(n=(0.2, 1.5), k_c=(0.0, 1e5), k_phi=(1e5, 6e6), c=(0.0, 1e4),
                   phi_deg=(10, 45), K=(0.002, 0.05))
wheels = wheel_space(radius=(0.05, 0.5), width=(0.03, 0.4))
loads = st.floats(1.0, 400.0)


def _model_or_skip(soil: Soil, wheel: Wheel, fn: float) -> ContactModel:
    cm = ContactModel(soil, wheel)
    # The load must not sink the wheel beyond its radius on this soil.
    assume(fn <= cm.normal_force(wheel.radius))
    return cm


# ---------------------------------------------------------------------------- sinkage


@settings(max_examples=300, deadline=None)
@given(soil=soils, wheel=wheels, fn=loads)
def test_sinkage_inverts_eq2(soil: Soil, wheel: Wheel, fn: float) -> None:
    cm = _model_or_skip(soil, wheel, fn)
    z = cm.sinkage(fn)
    assert 0.0 < z <= wheel.radius
    assert cm.normal_force(z) == pytest.approx(fn, rel=1e-9)



@settings(max_examples=60, deadline=None)
@given(soil=soils, wheel=wheels, fn=st.floats(1e-4, 1.0))
def test_zero_and_light_loads(soil: Soil, wheel: Wheel, fn: float) -> None:
    """A zero load is a valid load (no sinkage, no resistance, scalar and array alike);
    a light one still inverts Eq. 2 (the zero-load shortcut must not reach it)."""
    cm = _model_or_skip(soil, wheel, fn)
    assert cm.sinkage(0.0) == 0.0
    assert cm.rolling_resistance(0.0) == 0.0
    zs = cm.sinkage(np.array([0.0, fn]))
    assert zs[0] == 0.0 and zs[1] == cm.sinkage(fn) > 0.0
    assert cm.normal_force(zs[1]) == pytest.approx(fn, rel=1e-9)
    np.testing.assert_array_equal(cm.rolling_resistance(np.array([0.0, fn]))[:1], [0.0])



def test_contact_length_is_the_chord_from_the_surface_to_the_axle() -> None:
    """l(z) = sqrt(D z - z^2) for 0 <= z <= R, by hand: 0 at the surface, R at the axle,
    the same through the array and scalar forms; outside [0, R] an error."""
    cm = ContactModel(Soil.paper_dry_sand(), Wheel.paper())
    R, D = cm.wheel.radius, cm.wheel.diameter
    z = np.array([0.0, 1e-6, 0.01, 0.5 * R, R])
    np.testing.assert_allclose(cm.contact_length(z), np.sqrt(D * z - z * z), rtol=1e-15,
                               atol=0.0)
    assert cm.contact_length(0.0) == 0.0
    assert cm.contact_length(R) == pytest.approx(R, rel=1e-15)
    for bad in (-1e-9, R * (1 + 1e-9)):
        with pytest.raises(ParameterError, match="sinkage 0 <= z <= R"):
            cm.contact_length(bad)


@pytest.mark.parametrize("phi", [math.pi / 2, 1.6, 3.0])
def test_a_friction_angle_of_90_degrees_or_more_is_refused(phi: float) -> None:
    with pytest.raises(ParameterError, match="phi"):
        Soil.paper_dry_sand().replace(phi=phi)
    with pytest.raises(ParameterError, match="phi"):
        Soil.paper_dry_sand().override(phi=phi)


@settings(max_examples=150, deadline=None)
@given(soil=soils, wheel=wheels, f1=loads, f2=loads)
def test_sinkage_and_resistance_increase_with_load(
    soil: Soil, wheel: Wheel, f1: float, f2: float
) -> None:
    lo, hi = sorted((f1, f2))
    assume(hi - lo > 1e-6 * hi)
    cm = _model_or_skip(soil, wheel, hi)
    assert cm.sinkage(lo) < cm.sinkage(hi)
    assert cm.rolling_resistance(lo) < cm.rolling_resistance(hi)
    assert cm.max_traction(lo) < cm.max_traction(hi)


# ---------------------------------------------------------------------------- traction


@settings(max_examples=300, deadline=None)
@given(soil=soils, wheel=wheels, fn=loads, s=st.floats(-1.0, 1.0))
def test_traction_is_odd_bounded_and_finite(soil: Soil, wheel: Wheel, fn: float, s: float) -> None:
    cm = _model_or_skip(soil, wheel, fn)
    ft = cm.traction(s, fn)
    assert math.isfinite(ft)
    assert cm.traction(-s, fn) == -ft
    assert abs(ft) <= cm.max_traction(fn) * (1 + 1e-12)
    assert ft == 0.0 or math.copysign(1.0, ft) == math.copysign(1.0, s)


@settings(max_examples=200, deadline=None)
@given(soil=soils, wheel=wheels, fn=loads, s1=st.floats(-1.0, 1.0), s2=st.floats(-1.0, 1.0))
def test_traction_non_decreasing(soil: Soil, wheel: Wheel, fn: float, s1: float, s2: float) -> None:
    cm = _model_or_skip(soil, wheel, fn)
    lo, hi = sorted((s1, s2))
    assert cm.traction(lo, fn) <= cm.traction(hi, fn)


def test_traction_zero_and_continuous_through_zero(paper: ContactModel) -> None:
    assert paper.traction(0.0, PAPER_FN) == 0.0
    # The series branch (x < 1e-3) and the closed form agree across the switch, and the
    # slope at 0 is F_m l / (2 K) (derivative of the series F_m x / 2).
    p = paper.patch(PAPER_FN)
    slope0 = p.F_m * p.l_over_K / 2.0
    for s in (1e-12, 1e-8, 1e-6):
        assert paper.traction(s, PAPER_FN) == pytest.approx(slope0 * s, rel=1e-5)
    s_switch = 1e-3 / p.l_over_K
    below = paper.traction(s_switch * (1 - 1e-9), PAPER_FN)
    above = paper.traction(s_switch * (1 + 1e-9), PAPER_FN)
    assert above - below == pytest.approx(slope0 * s_switch * 2e-9, rel=1e-2, abs=1e-13)
    # Dense grid through zero: no jump larger than slope * step.
    s = np.linspace(-1e-3, 1e-3, 20001)
    ft = paper.traction(s, PAPER_FN)
    assert np.max(np.abs(np.diff(ft))) <= slope0 * (s[1] - s[0]) * 1.001


def test_traction_vectorised_matches_scalar(paper: ContactModel) -> None:
    s = np.linspace(-1, 1, 41).reshape(41, 1)
    fn = np.array([[10.0, PAPER_FN, 80.0]])
    grid = paper.traction(s, fn)
    assert grid.shape == (41, 3)
    assert grid[7, 2] == paper.traction(float(s[7, 0]), 80.0)


# ---------------------------------------------------------------------------- inversion


@settings(max_examples=300, deadline=None)
@given(soil=soils, wheel=wheels, fn=loads, frac=st.floats(-1.0, 1.0))
def test_slip_for_traction_round_trip(soil: Soil, wheel: Wheel, fn: float, frac: float) -> None:
    cm = _model_or_skip(soil, wheel, fn)
    p = cm.patch(fn)
    target = frac * p.F_tmax
    s = cm.slip_for_traction(target, fn)
    assert -1.0 <= s <= 1.0
    assert abs(cm.traction(s, fn) - target) <= 1e-9 * p.F_m


@settings(max_examples=100, deadline=None)
@given(frac=st.floats(1.0, 10.0), sign=st.sampled_from([-1.0, 1.0]))
def test_slip_for_traction_saturates_beyond_ftmax(
    paper: ContactModel, frac: float, sign: float
) -> None:
    ftmax = paper.max_traction(PAPER_FN)
    assert paper.slip_for_traction(sign * frac * ftmax, PAPER_FN) == sign


# ---------------------------------------------------------------------------- slip ratio

speeds = st.floats(-20.0, 20.0, allow_subnormal=True)


@settings(max_examples=500, deadline=None)
@given(v=speeds, rw=speeds)
def test_slip_ratio_properties(v: float, rw: float) -> None:
    s = slip_ratio(v, rw)
    assert math.isfinite(s) and -1.0 <= s <= 1.0
    assert slip_ratio(-v, -rw) == -s
    if rw > v:
        assert s > 0.0
    elif rw < v:
        assert s < 0.0
    else:
        assert s == 0.0


@settings(max_examples=300, deadline=None)
@given(v=speeds, rw=speeds)
def test_slip_ratio_exact_above_floor(v: float, rw: float) -> None:
    assume(max(abs(v), abs(rw)) >= SLIP_SPEED_FLOOR)
    exact = (rw - v) / max(abs(rw), abs(v))
    assert slip_ratio(v, rw) == pytest.approx(min(max(exact, -1.0), 1.0), abs=1e-15)
    # Eq. 1's first branch where it applies (driving, R w >= v > 0).
    if rw >= v > 0:
        assert slip_ratio(v, rw) == pytest.approx(1.0 - v / rw, abs=1e-15)
    if v > rw > 0:
        assert slip_ratio(v, rw) == pytest.approx(rw / v - 1.0, abs=1e-15)


def test_slip_ratio_at_rest_and_continuous() -> None:
    assert slip_ratio(0.0, 0.0) == 0.0
    # Continuity: a fine grid around the origin has no jump beyond the Lipschitz bound
    # 2 / floor per unit speed.
    g = np.linspace(-0.1, 0.1, 401)
    v, rw = np.meshgrid(g, g)
    s = slip_ratio(v, rw)
    step = g[1] - g[0]
    lip = 2.0 / SLIP_SPEED_FLOOR * step
    assert np.max(np.abs(np.diff(s, axis=0))) <= lip + 1e-12
    assert np.max(np.abs(np.diff(s, axis=1))) <= lip + 1e-12
    assert s.shape == v.shape


def test_slip_ratio_locked_wheel_skids() -> None:
    # The printed Eq. 1 skid branch would give +1 (full traction) for a locked wheel
    # moving forward; the corrected formula gives -1 (braking).
    assert slip_ratio(1.0, 0.0) == -1.0
    assert slip_ratio(0.0, 1.0) == 1.0  # spinning in place: full drive slip


# ---------------------------------------------------------------------------- lateral force


@settings(max_examples=300, deadline=None)
@given(d=st.floats(-0.5, 0.5), fn=loads)
def test_lateral_force_opposes_and_is_bounded(paper: ContactModel, d: float, fn: float) -> None:
    soil = paper.soil
    f = paper.lateral_force(d, fn)
    assert abs(f) <= soil.mu_ls * fn
    assert f * d <= 0.0
    assert paper.lateral_force(-d, fn) == -f
    # The fast float kernel agrees with the vectorised API.
    assert paper.patch(PAPER_FN).lateral_force(d) == pytest.approx(
        paper.lateral_force(d, PAPER_FN), rel=1e-14, abs=1e-15
    )


def test_lateral_force_eq6_corrected_value(paper: ContactModel) -> None:
    soil = paper.soil
    d = soil.d_ls  # one modulus: 1 - e^-1 of the saturated force
    assert paper.lateral_force(d, PAPER_FN) == pytest.approx(
        -soil.mu_ls * (1 - math.exp(-1)) * PAPER_FN, rel=1e-14
    )


# ---------------------------------------------------------------------------- hand values


def test_paper_sand_hand_derivation(paper: ContactModel) -> None:
    """Table I by hand.

    F_n = (14 + 4) 9.81 / 4 = 44.145 N. With l < w_w = 0.06 m, r = l = sqrt(D z - z^2)
    and Eq. 2 reads F_n(z) = (1/3) w (k_c / l + k_phi)(3 - n) sqrt(D) z^((2n+1)/2).
    Evaluate it at z = 8.436890 mm:
        l = sqrt(0.2 * 0.00843689 - 0.00843689^2) = 0.0402020 m (< 0.06, so r = l),
        k_c / l + k_phi = 6940 / 0.040202 + 505800 = 678 429.6 N/m^(n+2) (approx),
        z^1.205 = exp(1.205 ln 0.00843689) = 3.1617e-3,
        F_n = 0.02 * 678 429.6 * 2.295 * 0.447214 * 3.1617e-3 = 44.145 N.
    Eq. 4: R_r = w z^(n+1) / (n+1) (k_c / r + k_phi)
              = 0.06 * 0.00843689^1.705 / 1.705 * 678 429.6 = 6.951 N.
    Eq. 5: F_m = l w c + F_n tan(phi) = 0.040202 * 0.06 * 1150 + 44.145 tan(31.5 deg)
              = 2.7739 + 27.0521 = 29.826 N;
           x1 = l / K = 0.040202 / 0.0115 = 3.49582,
           F_tmax = F_m (1 - (1 - e^-x1) / x1) = 29.826 (1 - 0.96967 / 3.49582) = 21.553 N.
    """
    fn = paper.patch(PAPER_FN)
    assert fn.Fn == pytest.approx(44.145, abs=1e-12)
    assert fn.z == pytest.approx(0.00843689, rel=1e-6)
    assert fn.l == pytest.approx(0.0402020, rel=1e-5)
    assert fn.r == fn.l
    z = fn.z
    l = math.sqrt(0.2 * z - z * z)
    k = 6940 / l + 505800
    assert 0.02 * k * (3 - 0.705) * math.sqrt(0.2) * z**1.205 == pytest.approx(44.145, rel=1e-9)
    assert fn.R_r == pytest.approx(0.06 * z**1.705 / 1.705 * k, rel=1e-12)
    assert fn.R_r == pytest.approx(6.951, abs=5e-4)
    assert fn.F_m == pytest.approx(l * 0.06 * 1150 + 44.145 * math.tan(math.radians(31.5)))
    assert fn.F_m == pytest.approx(29.826, abs=5e-4)
    x1 = l / 0.0115
    assert fn.F_tmax == pytest.approx(fn.F_m * (1 - (1 - math.exp(-x1)) / x1), rel=1e-14)
    assert fn.F_tmax == pytest.approx(21.553, abs=5e-4)
    assert fn.dp_max == pytest.approx(14.601, abs=1e-3)
    # Drawbar pull at s = 0 is -R_r (Eq. 3 in forward travel).
    assert paper.drawbar_pull(0.0, PAPER_FN) == pytest.approx(-fn.R_r)


# ---------------------------------------------------------------------------- external check


@settings(max_examples=200, deadline=None)
@given(
    kc=st.floats(0.0, 5e4),
    kphi=st.floats(2e5, 5e6),
    fn=st.floats(5.0, 300.0),
    radius=st.floats(0.1, 0.5),
    width=st.floats(0.02, 0.08),
)
def test_bekker_closed_form_n1(
    kc: float, kphi: float, fn: float, radius: float, width: float
) -> None:
    """Bekker's classic compaction resistance for n = 1,
    R_c = 0.8585 (W^4 / ((k_c + w k_phi) D^2))^(1/3), valid where r = w (l >= w).

    It follows from Eq. 2 and Eq. 4 with n = 1 and r = w independently of this code:
    W = (2/3) k' sqrt(D) z^(3/2) with k' = k_c + w k_phi, so z = (3 W / (2 k' sqrt D))^(2/3)
    and R_c = k' z^2 / 2 = (1/2)(3/2)^(4/3) W^(4/3) k'^(-1/3) D^(-2/3), (1/2)(3/2)^(4/3) =
    0.85856. Where l >= w the model's r is exactly w, so only the printed constant's four
    digits limit the agreement.
    """
    soil = Soil.from_bekker(n=1.0, k_c=kc, k_phi=kphi, c=0.0, phi=0.5, K=0.01)
    wheel = Wheel(radius=radius, width=width)
    cm = ContactModel(soil, wheel)
    assume(fn <= cm.normal_force(radius))
    p = cm.patch(fn)
    assume(p.l >= width * 1.001)  # r = w: Bekker's plate size is the width
    D = 2 * radius
    rc = 0.8585 * (fn**4 / ((kc + width * kphi) * D**2)) ** (1 / 3)
    assert p.R_r == pytest.approx(rc, rel=1e-4)
    exact_constant = 0.5 * 1.5 ** (4 / 3)
    assert p.R_r == pytest.approx(rc * exact_constant / 0.8585, rel=1e-9)


# ---------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n", 0.0),
        ("n", float("nan")),
        ("k_c", -1.0),
        ("k_phi", 0.0),
        ("c", -5.0),
        ("phi", 0.0),
        ("phi", math.pi / 2),
        ("K", 0.0),
        ("mu_ls", -0.1),
        ("d_ls", 0.0),
        ("K", float("inf")),
    ],
)
def test_soil_validation_names_field(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=rf"Soil\.{field} = "):
        Soil.paper_dry_sand().replace(**{field: value})


def test_wheel_validation() -> None:
    with pytest.raises(ParameterError, match=r"Wheel\.radius"):
        Wheel(radius=-0.1, width=0.06)
    with pytest.raises(ParameterError, match=r"Wheel\.width"):
        Wheel(radius=0.1, width=float("nan"))


@pytest.mark.parametrize(
    "call",
    [
        lambda cm: cm.traction(1.5, PAPER_FN),
        lambda cm: cm.traction(float("nan"), PAPER_FN),
        lambda cm: cm.traction(0.5, -1.0),
        lambda cm: cm.sinkage(-3.0),
        lambda cm: cm.sinkage(float("inf")),
        lambda cm: cm.rolling_resistance(np.array([10.0, np.nan])),
        lambda cm: cm.slip_for_traction(float("nan"), PAPER_FN),
        lambda cm: cm.lateral_force(float("nan"), PAPER_FN),
        lambda cm: cm.contact_length(0.5),
        lambda cm: cm.sinkage(1e9),
    ],
)
def test_bad_input_raises(paper: ContactModel, call) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError):
        call(paper)


def test_slip_ratio_bad_input() -> None:
    with pytest.raises(ValueError, match="v ="):
        slip_ratio(float("nan"), 1.0)
    with pytest.raises(ValueError, match="floor"):
        slip_ratio(1.0, 1.0, floor=0.0)


# ---------------------------------------------------------------------------- presets


@pytest.mark.parametrize("name", preset_names())
def test_presets_valid_and_documented(name: str) -> None:
    soil = get_preset(name)
    assert soil.mu_ls == pytest.approx(math.tan(soil.phi))
    assert soil.d_ls == soil.K


def test_preset_unknown_lists_names() -> None:
    with pytest.raises(ValueError, match="paper-dry-sand"):
        get_preset("moon-dust")


def test_wong_dry_sand_units() -> None:
    # Wong Table 2.3, dry sand (LLL): n = 1.1, k_c = 0.99 kN/m^(n+1), k_phi = 1528.43
    # kN/m^(n+2), c = 1.04 kPa, phi = 28 deg, stored in SI.
    s = get_preset("dry-sand-lll")
    assert (s.n, s.k_c, s.k_phi, s.c) == pytest.approx((1.1, 990.0, 1528430.0, 1040.0))
    assert s.phi == pytest.approx(math.radians(28.0))



# Wong, Theory of Ground Vehicles, Table 2.3: (n, k_c [kN/m^(n+1)], k_phi [kN/m^(n+2)],
# c [kPa], phi [deg]), typed again here from two public transcriptions of the table made
# independently of this package (they agree on every row below). The package's table
# had the lean clay at 32 % wrong until a mutation run showed that no test read it.
WONG_TABLE_2_3 = {
    "dry-sand-lll": (1.1, 0.99, 1528.43, 1.04, 28.0),
    "sandy-loam-lll-15": (0.7, 5.27, 1515.04, 1.72, 29.0),
    "sandy-loam-lll-22": (0.2, 2.56, 43.12, 1.38, 38.0),
    "sandy-loam-michigan-11": (0.9, 52.53, 1127.97, 4.83, 20.0),
    "sandy-loam-michigan-23": (0.4, 11.42, 808.96, 9.65, 35.0),
    "clayey-soil-thailand-38": (0.5, 13.19, 692.15, 4.14, 13.0),
    "clayey-soil-thailand-55": (0.7, 16.03, 1262.53, 2.07, 10.0),
    "heavy-clay-wes-25": (0.13, 12.70, 1555.95, 68.95, 34.0),
    "heavy-clay-wes-40": (0.11, 1.84, 103.27, 20.69, 6.0),
    "lean-clay-wes-22": (0.2, 16.43, 1724.69, 68.95, 20.0),
    "lean-clay-wes-32": (0.15, 1.52, 119.61, 13.79, 11.0),
    "lete-sand": (0.79, 102.0, 5301.0, 1.3, 31.1),
    "upland-sandy-loam": (1.10, 74.6, 2080.0, 3.3, 33.7),
    "rubicon-sandy-loam": (0.66, 6.9, 752.0, 3.7, 29.8),
    "north-gower-clayey-loam": (0.73, 41.6, 2471.0, 6.1, 26.6),
    "grenville-loam": (1.01, 0.06, 5880.0, 3.1, 29.8),
    "snow-us": (1.6, 4.37, 196.72, 1.03, 19.7),
    "snow-sweden": (1.44, 10.55, 66.08, 6.0, 20.7),
}
K_BY_PRESET = {"dry-sand-lll": 0.0115, "lete-sand": 0.0115, "snow-us": 0.04,
               "snow-sweden": 0.04}


def test_every_wong_preset_is_table_2_3_in_si() -> None:
    assert set(preset_names()) == {"paper-dry-sand", *WONG_TABLE_2_3}
    for name, (n, k_c, k_phi, c, phi_deg) in WONG_TABLE_2_3.items():
        soil = get_preset(name)
        got = (soil.n, soil.k_c, soil.k_phi, soil.c, soil.phi)
        want = (n, 1e3 * k_c, 1e3 * k_phi, 1e3 * c, math.radians(phi_deg))
        assert got == pytest.approx(want, rel=1e-12), name
        family = "clay" if "clay" in name else "loam"
        K = K_BY_PRESET.get(name, 0.006 if family == "clay" else 0.025)
        assert soil.K == K, name


# -- Soil.override: the lateral law of Eq. 6 follows phi and K -----------------------

_SOILS = soil_space(n=(0.3, 1.2), k_c=(0.0, 1e5), k_phi=(1e4, 5e6), c=(0.0, 5e3),
                    phi_deg=(15.0, 45.0), K=(0.003, 0.05))


@given(_SOILS, st.floats(0.2, 1.2), st.floats(0.002, 0.08))
def test_override_keeps_a_from_bekker_soil_one(soil: Soil, phi: float, K: float) -> None:
    """mu_ls = tan(phi) and d_ls = K still hold (to rounding) after phi and K change."""
    out = soil.override(phi=phi, K=K)
    assert out.mu_ls == pytest.approx(math.tan(phi), rel=1e-14)
    assert out.d_ls == pytest.approx(K, rel=1e-14)
    assert (out.n, out.k_c, out.k_phi, out.c) == (soil.n, soil.k_c, soil.k_phi, soil.c)
    assert (out.phi, out.K) == (phi, K)


@given(_SOILS, st.floats(0.2, 1.2), st.floats(0.002, 0.08), st.floats(0.1, 3.0),
       st.floats(0.1, 3.0))
def test_override_keeps_the_lateral_ratios(soil: Soil, phi: float, K: float, rm: float,
                                           rd: float) -> None:
    """A soil whose lateral law is not tan(phi), K keeps its ratios; given fields win."""
    base = soil.replace(mu_ls=rm * math.tan(soil.phi), d_ls=rd * soil.K)
    out = base.override(phi=phi, K=K)
    assert out.mu_ls / math.tan(phi) == pytest.approx(rm, rel=1e-13)
    assert out.d_ls / K == pytest.approx(rd, rel=1e-13)
    given_too = base.override(phi=phi, K=K, mu_ls=0.25, d_ls=0.004)
    assert (given_too.mu_ls, given_too.d_ls) == (0.25, 0.004)
    assert base.override(c=123.0) == base.replace(c=123.0)  # no phi, no K: a replace
    assert base.replace(phi=phi).mu_ls == base.mu_ls  # replace changes the named field alone


@pytest.mark.parametrize(("changes", "field"), [({"phi": 0.0}, "phi"), ({"K": -1.0}, "K"),
                                                ({"phi": float("nan")}, "phi"),
                                                ({"K": 0.01, "nope": 1.0}, "nope")])
def test_override_names_a_bad_field(changes: dict[str, float], field: str) -> None:
    with pytest.raises(ParameterError, match=field):
        Soil.paper_dry_sand().override(**changes)


@pytest.mark.parametrize("load", ["44.145", None, True, [44.145], math.nan, -1.0])
def test_a_patch_of_a_load_that_is_not_one_is_refused(load: object) -> None:
    """ContactModel.patch reads a float as it is (the cached fast path); anything else
    must be a finite real number: text, None, a boolean or a list used to escape as a
    TypeError, or pass as a number ("44.145")."""
    cm = ContactModel(Soil.paper_dry_sand(), Wheel.paper())
    with pytest.raises(ParameterError, match=r"Fn"):
        cm.patch(load)  # type: ignore[arg-type]
    assert cm.patch(44) is cm.patch(44.0)  # an int is a load, cached as its float
