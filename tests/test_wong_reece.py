"""Wong-Reece model (issue 13): against an independent scipy.quad reference, consistency,
the quadrature's convergence, bad input, and compiled kernels equal to their interpreted
forms (run once with NUMBA_DISABLE_JIT=1 too)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _strategies import soil_space, wheel_space
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from qprover.errors import ParameterError
from qprover.physics import wong_reece as k
from qprover.terramechanics import (
    ContactModel,
    Soil,
    Wheel,
    WongReece,
    WongReeceSolution,
    get_preset,
)

SAND = Soil.paper_dry_sand()
WHEEL = Wheel.paper()
FN = 44.145
WR = WongReece(SAND, WHEEL)
SOILS = {
    "paper": SAND,
    "lete-sand": get_preset("lete-sand"),
    "rubicon-sandy-loam": get_preset("rubicon-sandy-loam"),
    "clayey-soil-thailand-38": get_preset("clayey-soil-thailand-38"),
    "heavy-clay-wes-25": get_preset("heavy-clay-wes-25"),
}


def interpreted(kernel):  # type: ignore[no-untyped-def]
    """The interpreted form of a compiled kernel (itself under NUMBA_DISABLE_JIT=1)."""
    return getattr(kernel, "py_func", kernel)


def shear_scale(model: WongReece, sol: WongReeceSolution) -> float:
    """Shear force scale [N]: c times the contact area plus Fn tan(phi)."""
    so, w = model.soil, model.wheel
    area = w.width * w.radius * sol.entry_angle * (1.0 + model.rear_ratio)
    return so.c * area + sol.normal_force * math.tan(so.phi)


# -- against the independent reference -----------------------------------------------

soils = soil_space(n=(0.3, 1.5), k_c=(0.0, 1e5), k_phi=(2e5, 6e6), c=(0.0, 5e3),
                   phi_deg=(15.0, 40.0), K=(0.005, 0.04))
wheels = wheel_space(radius=(0.05, 0.5), width=(0.04, 0.3))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    soil=soils,
    wheel=wheels,
    load=st.floats(0.02, 0.6),
    s=st.one_of(st.floats(0.0, 0.99), st.floats(-1.0, 0.0), st.sampled_from([0.0, -1.0])),
    lam=st.sampled_from([0.0, 0.0, 0.3]),
)
def test_against_quad_reference(
    soil: Soil, wheel: Wheel, load: float, s: float, lam: float
) -> None:
    m = WongReece(soil, wheel, rear_ratio=lam)
    Fn = load * m.max_load(s)
    # In deep skid on a cohesive soil under a small wheel, W at z = R can be negative
    # (the shear's pull down outweighs the normal stress): no load to test there.
    assume(Fn > 0.0)
    sol = m.solve(s, Fn)
    ref = m.reference(s, Fn)
    scale = shear_scale(m, sol)
    assert sol.sinkage == pytest.approx(ref["sinkage"], rel=1e-4)
    assert abs(sol.drawbar_pull - ref["drawbar_pull"]) <= 1e-4 * max(
        abs(ref["drawbar_pull"]), scale
    )
    assert abs(sol.torque - ref["torque"]) <= 1e-4 * max(
        abs(ref["torque"]), scale * wheel.radius
    )
    assert sol.vertical_force == pytest.approx(Fn, rel=1e-9)


@pytest.mark.parametrize("name", list(SOILS))
@pytest.mark.parametrize("s", [-1.0, -0.4, 0.0, 0.15, 0.6, 0.99])
def test_presets_against_reference(name: str, s: float) -> None:
    m = WongReece(SOILS[name], WHEEL)
    Fn = min(FN, 0.5 * m.max_load(s))
    sol, ref = m.solve(s, Fn), m.reference(s, Fn)
    scale = shear_scale(m, sol)
    assert sol.sinkage == pytest.approx(ref["sinkage"], rel=1e-5)
    assert abs(sol.drawbar_pull - ref["drawbar_pull"]) <= 1e-5 * scale
    assert abs(sol.torque - ref["torque"]) <= 1e-5 * scale * WHEEL.radius


# -- the quadrature's node count -----------------------------------------------------


def _integral_error(m: int, q: float) -> float:
    """Worst error of the integrals with m nodes per interval against 64 nodes, q = 3."""
    us, ws = k.gauss_nodes(m)
    u0, w0 = k.gauss_nodes(64)
    worst = 0.0
    for soil in SOILS.values():
        p = WongReece(soil, WHEEL).params.copy()
        p[k.WR_Q] = q
        p0 = p.copy()
        p0[k.WR_Q] = 3.0
        for s in (0.0, 0.1, 0.5, 0.99, -0.3, -1.0):
            for th1 in (0.15, 0.45, 0.8):
                a = k.wr_integrals(s, th1, p, us, ws)
                b = k.wr_integrals(s, th1, p0, u0, w0)
                scale = abs(b[0]) + abs(b[3]) / 0.1
                worst = max(worst, abs(a[0] - b[0]) / scale, abs(a[2] - b[2]) / scale,
                            abs(a[3] - b[3]) / 0.1 / scale)
    return worst


def test_node_count_convergence() -> None:
    """WR_NODES = 10 with the power map q = 3 meets 1e-6 of the force scale on the five
    preset soils (n from 0.13 to 0.79) in driving, skid and locked; without the map
    (q = 1) the same node count misses it by far: the (cos - cos)^n zeros of sigma limit
    it (docs/wong-reece.md has the whole table against scipy.quad). 8 nodes met the
    presets too, but not a deep skid on a soil with K << R (below)."""
    assert k.WR_NODES == 10 and k.WR_MAP_POWER == 3.0
    e = {m: _integral_error(m, 3.0) for m in (6, 10, 16)}
    assert e[10] <= 1e-6
    assert e[16] < e[10] < e[6]
    assert _integral_error(10, 1.0) > 100.0 * e[10]


@pytest.mark.parametrize("n", [0.375, 0.5])
def test_deep_skid_on_a_fine_shear_modulus(n: float) -> None:
    """The cases hypothesis found against 8 nodes (s = -0.875, K = 7.8 mm under a
    0.25 m wheel: the shear mobilises within 0.007 rad of the entry): within 1e-4."""
    soil = Soil.from_bekker(n=n, k_c=0.0, k_phi=200000.0, c=2728.0, phi=0.5, K=0.0078125)
    wr = WongReece(soil, Wheel(radius=0.25, width=0.25))
    fn = 0.5 * wr.max_load(-0.875)
    sol, ref = wr.solve(-0.875, fn), wr.reference(-0.875, fn)
    assert sol.drawbar_pull == pytest.approx(ref["drawbar_pull"], rel=1e-4)
    assert sol.torque == pytest.approx(ref["torque"], rel=1e-4)
    assert sol.sinkage == pytest.approx(ref["sinkage"], rel=1e-4)


@pytest.mark.parametrize(("phi", "K", "s"), [(0.5, 0.005, -0.5), (0.5, 0.0078125, -0.5),
                                            (0.375, 0.0078125, -0.3125)])
def test_deep_sinkage_skid_resolves_the_shear_layer_at_the_reversal(
    phi: float, K: float, s: float
) -> None:
    """The cases hypothesis found against one panel per interval side (R = 0.5 m,
    z/R = 0.63-0.75, K = 5 and 7.8 mm: tau mobilises within 0.02-0.05 rad of the shear
    reversal theta0). One panel left 1.4e-4 on the sinkage and 4.7e-4 on DP at s = -0.5;
    at s = -0.3125, where theta0 lies 0.04 rad below theta_m, 1.5e-4 on DP from the
    front interval. The graded panels (LAYER_PANELS) give 1e-8 or better. The first
    assertion shows that each case has a thin layer."""
    soil = Soil.from_bekker(n=1.0, k_c=0.0, k_phi=200000.0, c=0.0, phi=phi, K=K)
    wr = WongReece(soil, Wheel(radius=0.5, width=0.25))
    fn = 0.5 * wr.max_load(s)
    sol, ref = wr.solve(s, fn), wr.reference(s, fn)
    th1 = ref["entry_angle"]
    p = wr.params
    rho = 1.0 / (1.0 + s)
    th0 = k._shear_reversal(th1, 0.0, rho, math.sin(th1), math.cos(th1))
    layer = p[k.WR_K] / (p[k.WR_R] * abs(rho * math.cos(th0) - 1.0))
    assert layer < 0.05 * th1  # the layer is thin against the contact (1-4 %)
    for got, want in ((sol.sinkage, ref["sinkage"]), (sol.drawbar_pull, ref["drawbar_pull"]),
                      (sol.torque, ref["torque"])):
        assert got == pytest.approx(want, rel=1e-8)


def test_quadrature_at_reference_integrals() -> None:
    """At fixed theta1 the compiled integrals equal scipy.quad's to 1e-6 (paper sand)."""
    m = WongReece(SAND, WHEEL)
    ref = m.reference(0.3, FN)
    th1 = ref["entry_angle"]
    W, _dW, DP, T, _H, Rs, _Fy, thm = k.wr_integrals(0.3, th1, m.params, *k.gauss_nodes(k.WR_NODES))
    assert W == pytest.approx(FN, rel=1e-6)
    assert DP == pytest.approx(ref["drawbar_pull"], abs=1e-6 * FN)
    assert T == pytest.approx(ref["torque"], rel=1e-6)
    assert Rs == pytest.approx(ref["resistance"], rel=1e-6)
    assert thm == pytest.approx((0.4 + 0.15 * 0.3) * th1)


def test_analytic_slope() -> None:
    """dW/dtheta1 of the kernel equals a central difference of W."""
    us, ws = k.gauss_nodes(k.WR_NODES)
    for soil in SOILS.values():
        p = WongReece(soil, WHEEL, rear_ratio=0.2).params
        for s in (-1.0, -0.3, 0.0, 0.4):
            for th1 in (0.2, 0.6):
                h = 1e-6
                fd = (k.wr_integrals(s, th1 + h, p, us, ws)[0]
                      - k.wr_integrals(s, th1 - h, p, us, ws)[0]) / (2 * h)
                assert k.wr_integrals(s, th1, p, us, ws)[1] == pytest.approx(fd, rel=1e-6)


# -- consistency ---------------------------------------------------------------------


@pytest.mark.parametrize("name", list(SOILS))
def test_dp_increasing_and_torque_positive(name: str) -> None:
    m = WongReece(SOILS[name], WHEEL)
    Fn = min(FN, 0.5 * m.max_load(0.0))
    s = np.linspace(0.0, 0.99, 34)
    dp = m.drawbar_pull(s, Fn)
    assert np.all(np.diff(dp) > 0.0)
    assert np.all(m.torque(s, Fn) > 0.0)


@pytest.mark.parametrize("name", list(SOILS))
def test_continuity_at_zero_slip(name: str) -> None:
    m = WongReece(SOILS[name], WHEEL)
    Fn = min(FN, 0.5 * m.max_load(0.0))
    a, b, c = m.solve(-1e-9, Fn), m.solve(0.0, Fn), m.solve(1e-9, Fn)
    scale = shear_scale(m, b)
    scales = {"drawbar_pull": scale, "torque": scale * WHEEL.radius,
              "sinkage": b.sinkage, "lateral_capacity": b.lateral_capacity}
    for x, sc in scales.items():
        va, vb, vc = getattr(a, x), getattr(b, x), getattr(c, x)
        assert abs(va - vb) <= 1e-7 * sc and abs(vc - vb) <= 1e-7 * sc
    # the slopes from both sides agree too (j is C1 in s at 0)
    d_minus = (b.drawbar_pull - m.solve(-1e-4, Fn).drawbar_pull) / 1e-4
    d_plus = (m.solve(1e-4, Fn).drawbar_pull - b.drawbar_pull) / 1e-4
    assert d_minus == pytest.approx(d_plus, rel=2e-2)


def test_skid_and_locked() -> None:
    """Skid brakes monotonically down to the locked wheel, whose shear is saturated."""
    s = np.linspace(-1.0, 0.0, 21)
    dp = WR.drawbar_pull(s, FN)
    assert np.all(np.diff(dp) > 0.0)
    locked = WR.solve(-1.0, FN)
    assert locked.torque < 0.0
    # saturated: T = -R * lateral capacity (the same integral of c + sigma tan phi)
    assert locked.torque == pytest.approx(-WHEEL.radius * locked.lateral_capacity, rel=1e-12)
    assert WR.solve(-1.0 + 1e-13, FN).drawbar_pull == pytest.approx(locked.drawbar_pull)


def test_vertical_equilibrium_and_warm_start() -> None:
    for s in (-1.0, -0.2, 0.0, 0.3, 0.9):
        sol = WR.solve(s, FN)
        assert sol.vertical_force == pytest.approx(FN, rel=1e-9)
        assert sol.sinkage == pytest.approx(WHEEL.radius * (1 - math.cos(sol.entry_angle)))
        p = WR.params.copy()
        p[k.WR_TOL] = 1e-10
        for guess in (0.5 * sol.sinkage, sol.sinkage, 2.0 * sol.sinkage, -1.0):
            z, DP, _T, W, _Rs, _Fy, status = k.wr_wheel_forces(s, FN, guess, p)
            assert status == k.WR_STATUS_OK
            assert W == pytest.approx(FN, rel=1e-10)
            assert z == pytest.approx(sol.sinkage, rel=1e-8)
            assert DP == pytest.approx(sol.drawbar_pull, abs=1e-8 * FN)


def test_zero_load() -> None:
    sol = WR.solve(0.5, 0.0)
    assert sol.sinkage == 0.0 and sol.drawbar_pull == 0.0 and sol.torque == 0.0
    assert k.wr_wheel_forces(0.5, 0.0, 0.01, WR.params)[:3] == (0.0, 0.0, 0.0)


def test_bekker_limit_compaction_resistance() -> None:
    """With theta_m = theta2 = 0 (a0 = a1 = 0), sigma = k_eq z(theta)^n over the whole
    contact and R b int sigma sin dtheta is Bekker's compaction resistance
    b k_eq z^(n+1)/(n+1) exactly (R sin dtheta = -dz)."""
    for soil in SOILS.values():
        m = WongReece(soil, WHEEL, a0=0.0, a1=0.0)
        sol = m.solve(0.2, min(FN, 0.5 * m.max_load(0.2)))
        keq = soil.k_c / WHEEL.width + soil.k_phi
        rc = WHEEL.width * keq * sol.sinkage ** (soil.n + 1) / (soil.n + 1)
        assert sol.resistance == pytest.approx(rc, rel=2e-5)


def test_resistance_against_paper_rr() -> None:
    """At s = 0 on the paper's sand -DP exceeds Eq. 4's R_r (docs/wong-reece.md)."""
    sol = WR.solve(0.0, FN)
    rr = ContactModel(SAND, WHEEL).rolling_resistance(FN)
    assert -sol.drawbar_pull > 0.0
    assert 0.5 < -sol.drawbar_pull / rr < 2.0
    assert sol.resistance > rr


# -- lateral -------------------------------------------------------------------------


def test_lateral_force() -> None:
    sol = WR.solve(0.2, FN)
    ky = SAND.d_ls
    assert WR.lateral_modulus == ky
    assert WR.lateral_force(0.0, 0.2, FN) == 0.0
    f = WR.lateral_force(np.array([-1.0, -ky, ky, 1.0]), 0.2, FN)
    assert f[0] == pytest.approx(sol.lateral_capacity) and f[3] == pytest.approx(
        -sol.lateral_capacity)
    assert f[2] == pytest.approx(-sol.lateral_capacity * (1 - math.exp(-1.0)))
    assert f[1] == -f[2]
    # capacity: the saturated shear, c A + tan(phi) R b int sigma
    assert sol.lateral_capacity > FN * math.tan(SAND.phi) * 0.8
    assert k.wr_lateral_force(0.003, 10.0, 0.01) == interpreted(k.wr_lateral_force)(
        0.003, 10.0, 0.01)


# -- bad input -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "s, Fn, match",
    [
        (0.1, -1.0, "Fn = -1.0"),
        (1.2, FN, "s = 1.2"),
        (-1.01, FN, "s = -1.01"),
        (math.nan, FN, "s = nan"),
        (0.1, math.nan, "Fn = nan"),
        (0.1, math.inf, "Fn = inf"),
        (0.1, 1e5, "sinks the wheel beyond its radius"),
    ],
)
def test_bad_input(s: float, Fn: float, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        WR.solve(s, Fn)
    with pytest.raises(ParameterError, match=match):
        WR.drawbar_pull(np.array([s, 0.0]), Fn)


def test_a_soil_that_carries_no_load_in_deep_skid_says_so() -> None:
    """snow-sweden at s = -1: W <= 0 at every sinkage up to z = R (the skid's shear pulls
    the wheel down), so max_load is negative and no load has an equilibrium; the error
    says that, not "expected Fn <= -16 N". At rest the same soil carries its 44 N."""
    wr = WongReece(get_preset("snow-sweden"), WHEEL)
    assert wr.max_load(-1.0) < 0.0 < wr.max_load(0.0)
    with pytest.raises(ParameterError, match=r"carries no load at this slip \(W at z = R"):
        wr.solve(-1.0, 10.0)
    with pytest.raises(ParameterError, match="beyond its radius"):
        wr.solve(0.0, 10.0 * wr.max_load(0.0))


@pytest.mark.parametrize("s", [-0.5, 0.0, 0.4, 1.0])
def test_max_load_is_the_edge_of_carrying(s: float) -> None:
    """Just below max_load(s) the wheel sinks to nearly its radius (theta1 just under
    pi/2); just above it the solve says the wheel sinks past its radius."""
    w = WR.max_load(s)
    R = WHEEL.radius
    z = WR.solve(s, 0.99 * w).sinkage
    assert 0.8 * R < z < R
    with pytest.raises(ParameterError, match="beyond its radius"):
        WR.solve(s, 1.01 * w)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(a0=1.5), "a0 = 1.5"),
        (dict(a1=-2.0), "a1 = -2.0"),
        (dict(rear_ratio=-0.1), "rear_ratio = -0.1"),
        (dict(rear_ratio=math.nan), "rear_ratio = nan"),
        (dict(lateral_modulus=0.0), "lateral_modulus = 0.0"),
    ],
)
def test_bad_parameters(kw: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        WongReece(SAND, WHEEL, **kw)


def test_bad_types() -> None:
    with pytest.raises(ParameterError, match="soil"):
        WongReece("sand", WHEEL)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="wheel"):
        WongReece(SAND, 0.1)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="scalars"):
        WR.solve(np.array([0.1, 0.2]), FN)  # type: ignore[arg-type]


def test_vectorised_shapes() -> None:
    s = np.linspace(0.0, 0.5, 4)
    Fn = np.array([[20.0], [40.0]])
    assert WR.drawbar_pull(s, Fn).shape == (2, 4)
    assert isinstance(WR.sinkage(0.1, 30.0), float)
    assert WR.traction(0.3, FN) == pytest.approx(WR.torque(0.3, FN) / WHEEL.radius)
    assert WR.solve(0.3, FN).traction == pytest.approx(WR.traction(0.3, FN))


# -- compiled equals interpreted -----------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(s=st.floats(-1.0, 1.0), th1=st.floats(0.01, math.pi / 2), name=st.sampled_from(
    list(SOILS)), lam=st.sampled_from([0.0, 0.25]))
def test_integrals_compiled_equals_interpreted(s: float, th1: float, name: str,
                                               lam: float) -> None:
    p = WongReece(SOILS[name], WHEEL, rear_ratio=lam).params
    us, ws = k.gauss_nodes(k.WR_NODES)
    assert k.wr_integrals(s, th1, p, us, ws) == interpreted(k.wr_integrals)(s, th1, p, us, ws)


@settings(max_examples=40, deadline=None)
@given(s=st.floats(-1.0, 1.0), load=st.floats(0.0, 0.9), guess=st.floats(-1.0, 0.05),
       name=st.sampled_from(list(SOILS)))
def test_solve_compiled_equals_interpreted(s: float, load: float, guess: float,
                                           name: str) -> None:
    m = WongReece(SOILS[name], WHEEL)
    Fn = load * m.max_load(s)
    p = m.params.copy()
    p[k.WR_TOL] = 1e-8
    assert k.wr_wheel_forces(s, Fn, guess, p) == interpreted(k.wr_wheel_forces)(
        s, Fn, guess, p)
    us, ws = k.gauss_nodes(k.WR_NODES)
    assert k.wr_solve(s, Fn, -1.0, p, us, ws) == interpreted(k.wr_solve)(
        s, Fn, -1.0, p, us, ws)
