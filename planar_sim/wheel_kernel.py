"""The plant's wheel law, compiled: one sub-step of every wheel in one call.

:func:`advance_wheels` is the per-wheel arithmetic of :class:`planar_sim.simulator._WheelSet`
(the equations are listed there and in ``docs/simulator.md``), written over arrays so
that numba compiles it (:mod:`qprover.compiled`). It reads the wheel states from ``st`` and
writes the new ones to ``st_new``; the caller commits them by swapping the two arrays
once it has checked the step.

Array layout (n wheels):

``consts`` (n, 10)
    per wheel ``(l/K, F_m [N], F_tmax [N], R_r [N], L [m], d_l max [m], -mu_ls F_n [N],
    d_ls [m], z [m], F_n [N])`` (:meth:`_WheelSet.constants`);
``geo`` (2, n)
    wheel positions x_i, y_i in the body frame [m];
``prm`` (7,)
    ``(h [s], R [m], J [kg m^2], slip floor [m/s], m_s / h [kg/s], relaxation law code,
    rim-speed bound [m/s])``;
``st``, ``st_new`` (5, n)
    rows omega [rad/s], d_l [m], F_t [N], DP [N], F_l [N].
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from qprover.compiled import jit
from qprover.terramechanics import shear_fraction_pair

__all__ = ["advance_wheels", "plant_log", "plant_substep"]


@jit
def advance_wheels(
    consts: NDArray[np.float64],
    geo: NDArray[np.float64],
    prm: NDArray[np.float64],
    u: float,
    w: float,
    r: float,
    gam: tuple[float, ...],
    st: NDArray[np.float64],
    st_new: NDArray[np.float64],
) -> tuple[float, float, float, int]:
    """One sub-step of every wheel; return ``(F_X [N], F_Y [N], M_z [N m], bad)``.

    ``(u, w)`` is G's velocity in the body frame [m/s], ``r`` the yaw rate [rad/s] and
    ``gam`` the motor torques [N m]. The forces are the resultant on the body (body
    frame, moment about G). ``bad`` is -1, or the index of the first wheel whose new
    rim speed left the bound or is NaN.
    """
    h = prm[0]
    R = prm[1]
    J = prm[2]
    floor = prm[3]
    c_stick = prm[4]
    relax_law = prm[5]
    rim_limit = prm[6]
    FX = 0.0
    FY = 0.0
    MZ = 0.0
    bad = -1
    for i in range(consts.shape[0]):
        lk = consts[i, 0]
        fm = consts[i, 1]
        fmax = consts[i, 2]
        rr = consts[i, 3]
        L = consts[i, 4]
        dmax = consts[i, 5]
        c_lat = consts[i, 6]
        d_ls = consts[i, 7]
        xi = geo[0, i]
        yi = geo[1, i]
        g = gam[i]
        vx = u - r * yi  # contact-point velocity, body frame [m/s]
        vy = w + r * xi
        om = st[0, i]
        Rw = R * om
        arw = Rw if Rw >= 0.0 else -Rw
        avx = vx if vx >= 0.0 else -vx
        # Eq. 1 (corrected) and ds/d(R omega).
        if arw >= avx and arw > floor:
            den = arw
            dsd = vx / (Rw * arw)
        else:
            den = avx if avx > floor else floor
            dsd = 1.0 / den
        s = (Rw - vx) / den
        if s > 1.0:
            s = 1.0
            dsd = 0.0
        elif s < -1.0:
            s = -1.0
            dsd = 0.0
        # Eq. 5 (odd extension) and its slope, x = |s| l / K: F_t = F_m g(x),
        # dF_t/ds = F_m (l/K) g'(x), g(x) = 1 - (1 - e^-x)/x (series near 0).
        gx, gd = shear_fraction_pair((s if s >= 0.0 else -s) * lk)
        ft = fm * gx if s >= 0.0 else -fm * gx
        k = fm * lk * gd * dsd * R  # dF_t/domega [N s], >= 0
        # Spin, linearly implicit: J domega/dt = Gamma - R F_t.
        d_om = h * (g - R * ft) / (J + h * R * k)
        om1 = om + d_om
        ft += k * d_om
        if ft > fmax:
            ft = fmax
        elif ft < -fmax:
            ft = -fmax
        # Eqs. 3-4: DP = F_t - R_r, R_r by the stick law.
        q = ft + c_stick * vx
        if q > rr:
            fx = ft - rr
        elif q < -rr:
            fx = ft + rr
        else:
            fx = -c_stick * vx
        # Lateral patch displacement (implicit relaxation), then Eq. 6 (corrected).
        rw1 = R * om1
        a_rw = rw1 if rw1 >= 0.0 else -rw1
        if relax_law == 0.0:
            v_roll = a_rw if a_rw > avx else avx
        elif relax_law == 1.0:
            v_roll = a_rw
        else:
            vg = math.sqrt(vx * vx + vy * vy)
            v_roll = a_rw if a_rw > vg else vg
        if L > 0.0:
            d = (st[1, i] + h * vy) / (1.0 + h * v_roll / L)
            if d > dmax:
                d = dmax
            elif d < -dmax:
                d = -dmax
        else:
            d = 0.0  # no contact (zero load): nothing to shear
        # Eq. 6 (corrected): F_l = -sign(d_l) mu_ls F_n (1 - exp(-|d_l| / d_ls)).
        if d > 0.0:
            fy = -(c_lat * math.expm1(-d / d_ls))
        elif d < 0.0:
            fy = c_lat * math.expm1(d / d_ls)
        else:
            fy = 0.0
        if not a_rw < rim_limit and bad < 0:
            bad = i
        st_new[0, i] = om1
        st_new[1, i] = d
        st_new[2, i] = ft
        st_new[3, i] = fx
        st_new[4, i] = fy
        FX += fx
        FY += fy
        MZ += xi * fy - yi * fx  # moment about G
    return FX, FY, MZ, bad


@jit
def plant_substep(
    consts: NDArray[np.float64],
    geo: NDArray[np.float64],
    prm: NDArray[np.float64],
    body: NDArray[np.float64],
    u: float,
    w: float,
    r: float,
    c: float,
    sn: float,
    gam: tuple[float, ...],
    st: NDArray[np.float64],
    st_new: NDArray[np.float64],
) -> tuple[float, float, float, float, float, int]:
    """One sub-step of the four-wheel plant before pymunk's: the wheels and the checks.

    :func:`advance_wheels`, then the body-frame accelerations, the divergence check of
    the body state the sub-step would produce (``body`` = ``(h [s], M [kg], I_z [kg
    m^2], (body speed bound)^2 [m^2/s^2], yaw-rate bound [rad/s])``) and the resultant
    force rotated to the world frame by (c, sn) = (cos psi, sin psi).

    Returns ``(F_x world [N], F_y world [N], M_z [N m], a_x, a_y [m/s^2], bad)`` with
    ``bad`` -1 (good), a wheel index (its rim speed), n (body speed) or n + 1 (yaw rate).
    """
    FX, FY, MZ, bad = advance_wheels(consts, geo, prm, u, w, r, gam, st, st_new)
    h = body[0]
    ax = FX / body[1]
    ay = FY / body[1]
    if bad < 0:
        un = u + h * ax
        wn = w + h * ay
        rn = r + h * MZ / body[2]
        if not un * un + wn * wn < body[3]:
            bad = consts.shape[0]
        elif not abs(rn) < body[4]:
            bad = consts.shape[0] + 1
    return c * FX - sn * FY, sn * FX + c * FY, MZ, ax, ay, bad


@jit
def plant_log(
    st: NDArray[np.float64], geo: NDArray[np.float64], prm: NDArray[np.float64], X: float,
    Y: float, psi: float, u: float, w: float, r: float, row: NDArray[np.float64], start: int,
) -> None:
    """``Simulator.LOG_FIELDS`` into ``row[start:]``: the pose (X, Y [m], psi [rad]), the
    body-frame velocity (u, w [m/s], r [rad/s]), then per wheel block omega, slip, d_l,
    DP, F_l. The slip is Eq. 1 (corrected, ``qprover.terramechanics.slip_scalar``) at
    the body speed u and yaw rate r: ``(R omega - v_x) / max(|R omega|, |v_x|, floor)``
    clipped to [-1, 1], with ``v_x = u - r y_i``."""
    row[start] = X
    row[start + 1] = Y
    row[start + 2] = psi
    row[start + 3] = u
    row[start + 4] = w
    row[start + 5] = r
    n = st.shape[1]
    R = prm[1]
    floor = prm[3]
    b = start + 6
    for i in range(n):
        vx = u - r * geo[1, i]
        rw = R * st[0, i]
        den = max(abs(rw), abs(vx), floor)
        s = (rw - vx) / den
        row[b + i] = st[0, i]
        row[b + n + i] = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
        row[b + 2 * n + i] = st[1, i]
        row[b + 3 * n + i] = st[3, i]
        row[b + 4 * n + i] = st[4, i]
