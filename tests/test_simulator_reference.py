"""The simulator against an independent continuous-time model integrated by solve_ivp.

The reference below writes the plant's equations again (rigid body in the body frame,
wheel spin, slip, drawbar pull, lateral relaxation) and integrates them with a stiff
solver at tight tolerances. It uses qprover's ContactPatch only for the soil curves
F_t(s), R_r and F_l(d_l); it does not call any of the simulator's code.

Tolerances (stated per test) are tighter than the issue's example (1 %, 2 cm), so
that they discriminate: at dt = 1 ms the simulator stays within about 0.05 % and 1 mm
of the reference over 3 s; at dt = 10 ms it would miss them (0.45 %, 8 mm). Speeds
within 0.2 % of the reference (2 mm/s absolute at low speed), positions within 5 mm,
heading within 2 mrad. Rim speeds R omega within 0.5 % (5 mm/s floor): a first-order
scheme lags a wheel spinning up at 27 rad/s^2 by one step, h R domega/dt = 2.7 mm/s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from planar_sim import OneWheelSimulator, Simulator
from qprover.terramechanics import SLIP_SPEED_FLOOR, ContactModel, Soil
from qprover.vehicle import VehicleParams

VEH = VehicleParams.paper()
SAND = Soil.paper_dry_sand()
PATCH = ContactModel(SAND, VEH.wheel).patch(VEH.normal_load)
POS = VEH.wheel_positions
DT = 1e-3


def _slip(v: float, rw: float) -> float:
    """Eq. 1 as corrected in docs/theory.md, with the 0.05 m/s denominator floor."""
    s = (rw - v) / max(abs(rw), abs(v), SLIP_SPEED_FLOOR)
    return min(1.0, max(-1.0, s))


def _reference_rhs(torques: tuple[float, ...]):
    M, Iz, R, J = VEH.total_mass, VEH.yaw_inertia, VEH.radius, VEH.J
    p = PATCH

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        _x, _y, psi, u, w, r = y[:6]
        om = y[6:10]
        dl = y[10:14]
        FX = FY = MZ = 0.0
        dom = [0.0] * 4
        ddl = [0.0] * 4
        for i in range(4):
            xi, yi = POS[i]
            vx = u - r * yi
            vy = w + r * xi
            s = _slip(vx, R * om[i])
            ft = p.traction(s)
            dp = ft - math.copysign(p.R_r, vx)  # Eq. 3, R_r opposing the travel
            fl = p.lateral_force(dl[i])  # Eq. 6 corrected
            dom[i] = (torques[i] - R * ft) / J
            v_roll = max(abs(R * om[i]), abs(vx))
            ddl[i] = vy - v_roll / p.l * dl[i]
            FX += dp
            FY += fl
            MZ += xi * fl - yi * dp
        c, s_ = math.cos(psi), math.sin(psi)
        return [
            u * c - w * s_,
            u * s_ + w * c,
            r,
            FX / M + r * w,
            FY / M - r * u,
            MZ / Iz,
            *dom,
            *ddl,
        ]

    return rhs


def _reference(torques, v0: float, t_end: float, events=None):
    om0 = v0 / VEH.radius
    y0 = [0.0, 0.0, 0.0, v0, 0.0, 0.0, om0, om0, om0, om0, 0.0, 0.0, 0.0, 0.0]
    return solve_ivp(
        _reference_rhs(torques),
        (0.0, t_end),
        y0,
        method="Radau",
        rtol=1e-9,
        atol=1e-11,
        dense_output=True,
        events=events,
    )


def _simulate(torques, v0: float, t_end: float, **kw):
    sim = Simulator(VEH, SAND, DT, **kw)
    om0 = v0 / VEH.radius
    sim.reset(vx=v0, wheel_speeds=(om0, om0, om0, om0))
    n = round(t_end / DT)
    rows = []
    for _ in range(n):
        sim.step(torques)
        st = sim.state
        rows.append((st.t, st.x, st.y, st.psi, st.vx, st.vy, st.yaw_rate, *st.wheel_speeds))
    return np.array(rows)


def _compare(sim: np.ndarray, ref, speed_rel=0.002, speed_abs=0.002, pos=0.005, psi=0.002):
    t = sim[:, 0]
    yr = ref.sol(t)
    # Positions [m] and heading [rad].
    err_pos = np.hypot(sim[:, 1] - yr[0], sim[:, 2] - yr[1]).max()
    err_psi = np.abs(sim[:, 3] - yr[2]).max()
    # Body-frame speeds [m/s] and rim speeds R omega [m/s].
    ref_speed = np.hypot(yr[3], yr[4])
    tol = np.maximum(speed_rel * ref_speed, speed_abs)
    err_u = np.abs(sim[:, 4] - yr[3]) / tol
    err_w = np.abs(sim[:, 5] - yr[4]) / tol
    rim_tol = np.maximum(0.005 * ref_speed, 0.005)
    err_rim = np.abs(VEH.radius * (sim[:, 7:11] - yr[6:10].T)).max(axis=1) / rim_tol
    assert err_pos < pos, f"position error {err_pos:.4g} m >= {pos} m"
    assert err_psi < psi, f"heading error {err_psi:.4g} rad >= {psi} rad"
    assert err_u.max() < 1.0, f"vx error {err_u.max():.3g} x tolerance"
    assert err_w.max() < 1.0, f"vy error {err_w.max():.3g} x tolerance"
    assert err_rim.max() < 1.0, f"rim speed error {err_rim.max():.3g} x tolerance"
    return err_pos, err_psi


def test_straight_acceleration_matches_reference() -> None:
    """(a) From 1 m/s under four equal torques of 1.2 N m, 3 s.

    Tolerances: speeds within 0.2 % (2 mm/s floor), position within 5 mm.
    """
    tq = (1.2, 1.2, 1.2, 1.2)
    ref = _reference(tq, 1.0, 3.0)
    assert ref.success
    sim = _simulate(tq, 1.0, 3.0)
    _compare(sim, ref)
    assert sim[-1, 4] > 2.0  # it did accelerate (about 1 m/s^2)


def test_differential_turn_matches_reference() -> None:
    """(b) From 1 m/s, right wheels 1.5 N m, left wheels 0.5 N m (a left turn), 3 s.

    Tolerances: speeds within 0.2 % (2 mm/s floor), position within 5 mm, heading
    within 2 mrad.
    """
    tq = (1.5, 1.5, 0.5, 0.5)
    ref = _reference(tq, 1.0, 3.0)
    assert ref.success
    sim = _simulate(tq, 1.0, 3.0)
    _compare(sim, ref)
    assert sim[-1, 3] > 0.5  # it did turn left by a good angle [rad]


def test_coast_down_matches_reference() -> None:
    """(c) Zero torque from 1 m/s: the speed profile and the stopping point and time.

    The reference stops at the event u = 0 (where R_r's sign would flip). Tolerances:
    speed within 2 mm/s, position within 2 mm, stop time within 5 ms.
    """

    def stopped(_t, y):
        return y[3] - 1e-9

    stopped.terminal = True  # type: ignore[attr-defined]
    tq = (0.0, 0.0, 0.0, 0.0)
    ref = _reference(tq, 1.0, 2.0, events=stopped)
    assert ref.status == 1  # the event fired
    t_stop = float(ref.t_events[0][0])
    x_stop = float(ref.y_events[0][0][0])
    sim = _simulate(tq, 1.0, 2.0)
    before = sim[:, 0] < t_stop - 0.005
    _compare(sim[before], ref, speed_rel=0.0, speed_abs=0.002, pos=0.002)
    stop_idx = int(np.argmax(sim[:, 4] < 1e-3))
    assert abs(sim[stop_idx, 0] - t_stop) < 0.005
    assert abs(sim[-1, 1] - x_stop) < 0.002
    assert abs(sim[-1, 4]) < 1e-9  # and it stays stopped


@pytest.mark.parametrize("torque", [0.8, 2.0])
def test_one_wheel_matches_reference(torque: float) -> None:
    """One wheel carrying M/4 from 0.5 m/s, 2 s: speed within 0.2 % (2 mm/s floor),
    position within 5 mm."""
    m = VEH.total_mass / 4.0
    R, J = VEH.radius, VEH.J
    p = PATCH

    def rhs(_t, y):
        _, v, om = y
        s = _slip(v, R * om)
        ft = p.traction(s)
        return [v, (ft - math.copysign(p.R_r, v)) / m, (torque - R * ft) / J]

    ref = solve_ivp(rhs, (0.0, 2.0), [0.0, 0.5, 5.0], method="Radau", rtol=1e-9,
                    atol=1e-11, dense_output=True)
    one = OneWheelSimulator(VEH, SAND, DT)
    one.reset(v=0.5, omega=5.0)
    t, x, v, om = [], [], [], []
    for _ in range(2000):
        one.step(torque)
        st = one.state
        t.append(st.t)
        x.append(st.x)
        v.append(st.v)
        om.append(st.omega)
    yr = ref.sol(np.array(t))
    tol = np.maximum(0.002 * np.abs(yr[1]), 0.002)
    assert np.max(np.abs(np.array(v) - yr[1]) / tol) < 1.0
    assert np.max(np.abs(np.array(x) - yr[0])) < 0.005
    rim_tol = np.maximum(0.005 * np.abs(R * yr[2]), 0.005)
    assert np.max(np.abs(R * (np.array(om) - yr[2])) / rim_tol) < 1.0
