"""The per-wheel layer of the model-based stack, compiled (:mod:`qprover.compiled`).

Three kernels, one per concept, each the float arithmetic of the class that calls it
(the equations are in those classes' docstrings and in ``docs/control.md``):

* :func:`traction_update`: :meth:`TractionControl.update
  <qprover.control.traction.TractionControl.update>`, the lateral-force estimate
  (implicit relaxation, Eq. 6 corrected) and the drawbar-pull bounds;
* :func:`slip_targets`: :meth:`TractionControl.slip_targets
  <qprover.control.traction.TractionControl.slip_targets>`, Eq. 3 and Eq. 5 inverted
  through the Hermite table, capped at s_max;
* :func:`slip_pi`: :meth:`SlipPI.step <qprover.control.slip_servo.SlipPI.step>`,
  the measured slip (Eq. 1 corrected), the PI (forward or implicit) with clamping
  anti-windup and the torque limit.

They work in place on (4,) float64 arrays that the classes own; the classes check the
inputs' shapes before calling (a kernel does not bounds-check).
``tests/test_compiled_core.py`` checks each against its interpreted form
(``kernel.py_func``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..compiled import jit
from ..validation import four
from ..terramechanics import shear_fraction_pair
from ..trajectory.path_kernel import path_pose, project_local, speed_law

__all__ = [
    "SERVO_ROWS",
    "TRACTION_ROWS",
    "hermite_slip",
    "slip_pi",
    "slip_targets",
    "stack_front",
    "stack_log",
    "tracking_step",
    "traction_update",
    "wheel_torques",
]

Array = NDArray[np.float64]

#: The rows of :attr:`TractionControl.state <qprover.control.traction.TractionControl.state>`,
#: a (8, 4) block: the first seven in the order of :func:`traction_update`'s arguments.
TRACTION_ROWS = ("d_l", "F_l", "sigma", "lower", "upper", "v_x", "dp_prev", "s_ref")
#: The rows of :attr:`SlipPI.state <qprover.control.slip_servo.SlipPI.state>`, a (4, 4)
#: block in the order of :func:`slip_pi`'s state arguments.
SERVO_ROWS = ("integral", "s", "torque", "saturated")


@jit
def traction_update(
    vx: float,
    vy: float,
    yaw_rate: float,
    wheel_speeds: Array,
    geo: Array,
    prm: Array,
    d_l: Array,
    F_l: Array,
    sigma: Array,
    lower: Array,
    upper: Array,
    v_x: Array,
    dp_prev: Array,
) -> None:
    """One control period of the traction layer's estimates, in place.

    ``geo`` (2, 4): wheel x_i, y_i [m]. ``prm``: ``(dt [s], R [m], 1/l [1/m], force
    cap [N], R_r [N], sign speed [m/s], mu_ls F_n [N], d_l max [m], 1/d_ls [1/m],
    1/static band [1/N])``. Writes d_l [m], F_l [N], sigma, lower, upper [N], v_x [m/s].
    """
    dt = prm[0]
    R = prm[1]
    inv_l = prm[2]
    cap = prm[3]
    Rr = prm[4]
    ss = prm[5]
    fmax = prm[6]
    dl_max = prm[7]
    inv_dls = prm[8]
    inv_band = prm[9]
    for i in range(4):
        vxi = vx - yaw_rate * geo[1, i]  # wheel-centre forward speed [m/s]
        v_x[i] = vxi
        v_lat = vy + yaw_rate * geo[0, i]  # wheel-centre lateral speed [m/s]
        rw = abs(R * wheel_speeds[i])
        a = abs(vxi)
        rate = (rw if rw > a else a) * inv_l  # relaxation rate [1/s]
        d = (d_l[i] + dt * v_lat) / (1.0 + dt * rate)  # implicit Euler
        if d > dl_max:
            d = dl_max
        elif d < -dl_max:
            d = -dl_max
        d_l[i] = d
        # Eq. 6 (corrected).
        if d > 0.0:
            F_l[i] = fmax * math.expm1(-d * inv_dls)
        elif d < 0.0:
            F_l[i] = -fmax * math.expm1(d * inv_dls)
        else:
            F_l[i] = 0.0
        r = vxi / ss
        if r >= 1.0:
            s = 1.0
        elif r <= -1.0:
            s = -1.0
        else:  # near rest: blend in the static resistance's side
            q = dp_prev[i] * inv_band
            q = 1.0 if q > 1.0 else (-1.0 if q < -1.0 else q)
            s = r + (1.0 - abs(r)) * q
        sigma[i] = s
        lower[i] = -cap - s * Rr
        upper[i] = cap - s * Rr


@jit
def hermite_slip(a: float, inv_h: float, knots_s: Array, knots_ds: Array) -> float:
    """Eq. 5 inverted by the Hermite table of :class:`~qprover.control.traction.SlipTable`:
    the slip [-] at traction ``0 <= a < F_tmax`` [N] (knots ``knots_s``, slopes times the
    knot spacing ``knots_ds``, ``inv_h`` = 1 / knot spacing [1/N])."""
    n = knots_s.shape[0] - 1
    x = a * inv_h
    j = int(x)
    if j >= n:
        j = n - 1
    t = x - j
    u = 1.0 - t
    return (
        (1.0 + 2.0 * t) * u * u * knots_s[j]
        + t * u * u * knots_ds[j]
        + t * t * (3.0 - 2.0 * t) * knots_s[j + 1]
        - t * t * u * knots_ds[j + 1]
    )


@jit
def slip_targets(
    dp: Array,
    sigma: Array,
    Rr: float,
    s_max: float,
    f_max: float,
    inv_h: float,
    knots_s: Array,
    knots_ds: Array,
    dp_prev: Array,
    s_ref: Array,
) -> bool:
    """Desired slips into ``s_ref`` for drawbar pulls ``dp`` [N]; return "capped".

    ``F_t* = DP* + sigma R_r`` (Eq. 3), ``s* = `` the Hermite table of Eq. 5 inverted
    (knots ``knots_s`` and scaled slopes ``knots_ds`` on [0, f_max], ``inv_h`` = 1 /
    knot spacing [1/N]), capped at +-s_max. Copies ``dp`` into ``dp_prev``.
    """
    capped = False
    for i in range(4):
        dp_prev[i] = dp[i]
        ft = dp[i] + sigma[i] * Rr  # Eq. 3: F_t* = DP* + R_r (opposing travel)
        a = -ft if ft < 0.0 else ft
        v = 1.0 if a >= f_max else hermite_slip(a, inv_h, knots_s, knots_ds)
        if v >= s_max:
            v = s_max
            capped = True
        s_ref[i] = v if ft >= 0.0 else -v
    return capped


@jit
def slip_pi(
    s_ref: Array,
    v_x: Array,
    wheel_speeds: Array,
    prm: Array,
    integral: Array,
    s_meas: Array,
    torque: Array,
    saturated: Array,
) -> None:
    """One sample of the four slip PIs, in place.

    ``prm``: ``(R [m], K_p [N m], K_i dt [N m], torque limit [N m], slip floor [m/s],
    implicit (1.0) or forward (0.0), g0 = dt R / J [s/(kg m)], F_m [N] and l/K of the
    estimated patch (F_m = 0: no traction term))``. Writes the integrators [N m], the
    measured slips, the torques [N m] and the saturation flags (1.0 / 0.0).
    """
    R = prm[0]
    kp = prm[1]
    kidt = prm[2]
    lim = prm[3]
    floor = prm[4]
    implicit = prm[5] != 0.0
    g0 = prm[6]
    fm = prm[7]
    lk = prm[8]
    for i in range(4):
        v = v_x[i]
        rw = R * wheel_speeds[i]
        arw = abs(rw)
        av = abs(v)
        den = arw if arw > av else av
        if den < floor:
            den = floor
        raw = (rw - v) / den  # Eq. 1 (corrected), as slip_scalar
        if raw > 1.0:
            s = 1.0
        elif raw < -1.0:
            s = -1.0
        else:
            s = raw
        s_meas[i] = s
        e = s_ref[i] - s
        integ = integral[i]
        if implicit:
            # ds/d(R omega) of the slip formula at this point (0 where clipped).
            if s != raw:
                dsd = 0.0
            elif arw < floor and av < floor:
                dsd = 1.0 / floor
            elif arw >= av:
                dsd = av / (arw * arw)
            else:
                dsd = 1.0 / av
            kg = kp * g0 * dsd  # K_p g with g = dt (ds/domega) / J
            # Eq. 5 (odd), ContactPatch.traction: F_m (1 - (1 - e^-x) / x), x = |s| l/K.
            gx, _ = shear_fraction_pair((s if s >= 0.0 else -s) * lk)
            ft = fm * gx if s >= 0.0 else -(fm * gx)
            u = (kp * e + kg * R * ft + integ) / (1.0 + kg)
        else:
            u = kp * e + integ
        if u > lim:
            out = lim
            saturated[i] = 1.0
            if e < 0.0:
                integ += kidt * e
        elif u < -lim:
            out = -lim
            saturated[i] = 1.0
            if e > 0.0:
                integ += kidt * e
        else:
            out = u
            saturated[i] = 0.0
            integ += kidt * e
        integral[i] = lim if integ > lim else (-lim if integ < -lim else integ)
        torque[i] = out


@jit
def tracking_step(
    t: float,
    mx: float,
    my: float,
    mpsi: float,
    mvx: float,
    mvy: float,
    myaw: float,
    hold: bool,
    s_proj: float,
    gains: Array,
    profile: Array,
    segs: Array,
    knots: Array,
    ends: Array,
    gl: Array,
    out: Array,
) -> tuple[float, bool]:
    """:meth:`TrajectoryController.step <qprover.control.tracking.TrajectoryController.step>`
    on a compiled :class:`~qprover.trajectory.reference.PathReference`.

    The reference point (speed profile and path pose), the local projection of the
    measured position from arc position ``s_proj`` and Eqs. 8-12. ``gains``:
    ``(k_pX, k_iX, k_ppsi, k_ipsi, k_dpsi, k_f, int_e_v max [m], int_e_psi max
    [rad s], dt [s], path heading (1.0) or time heading (0.0))``; ``profile``:
    :class:`~qprover.trajectory.reference.CompiledReference`. ``out`` holds the
    integrators ``(int_e_v, int_e_psi)`` on entry and returns ``(int_e_v, int_e_psi,
    F_X, M_psi, e_v, e_psi, e_psi_dot, d, psi_tilde, v_ref, s_arc)``. Returns the new
    arc position and whether the projection needed its grid scan.
    """
    # PathReference.sample
    v_ref, s_ref, _ = speed_law(profile, t)
    _, _, r_psi, r_k = path_pose(segs, knots, ends, gl, s_ref)
    # PathReference.project
    s_arc, d, _, _, p_psi, p_k, scanned = project_local(
        segs, knots, ends, gl, mx, my, s_proj, s_proj - profile[4], s_proj + profile[5]
    )
    # Eqs. 8-12, as TrajectoryController.step
    c = math.cos(mpsi)
    s_ = math.sin(mpsi)
    vwx = mvx * c - mvy * s_  # world velocity of G [m/s]
    vwy = mvx * s_ + mvy * c
    cp = math.cos(p_psi)
    sp = math.sin(p_psi)
    d_dot = -vwx * sp + vwy * cp  # v_w . N
    if gains[9] != 0.0:
        psi_ref = p_psi
        den = 1.0 - p_k * d
        if den < 0.1:
            den = 0.1  # beyond the centre of curvature: keep the rate finite
        psi_ref_dot = p_k * (vwx * cp + vwy * sp) / den
    else:
        psi_ref = r_psi
        psi_ref_dot = r_k * v_ref
    k_f = gains[5]
    kd = k_f * d
    psi_tilde = psi_ref - math.atan(kd)  # Eq. 10
    psi_tilde_dot = psi_ref_dot - k_f * d_dot / (1.0 + kd * kd)
    e_psi = math.pi - (math.pi - (psi_tilde - mpsi)) % (2.0 * math.pi)  # Eq. 9, wrapped
    e_psi_dot = psi_tilde_dot - myaw
    e_v = v_ref - mvx  # Eq. 8
    dt = 0.0 if hold else gains[8]
    iv = out[0] + e_v * dt
    lim = gains[6]
    iv = lim if iv > lim else (-lim if iv < -lim else iv)
    ip = out[1] + e_psi * dt
    lim = gains[7]
    ip = lim if ip > lim else (-lim if ip < -lim else ip)
    out[0] = iv
    out[1] = ip
    out[2] = gains[0] * e_v + gains[1] * iv  # Eq. 11
    out[3] = gains[2] * e_psi + gains[3] * ip + gains[4] * e_psi_dot  # Eq. 12
    out[4] = e_v
    out[5] = e_psi
    out[6] = e_psi_dot
    out[7] = d
    out[8] = psi_tilde
    out[9] = v_ref
    out[10] = s_arc
    return s_arc, scanned


@jit
def stack_front(
    t: float,
    mx: float,
    my: float,
    mpsi: float,
    mvx: float,
    mvy: float,
    myaw: float,
    hold: bool,
    s_proj: float,
    gains: Array,
    profile: Array,
    segs: Array,
    knots: Array,
    ends: Array,
    gl: Array,
    out: Array,
    wheel_speeds: Array,
    geo: Array,
    prm: Array,
    traction: Array,
) -> tuple[float, bool]:
    """:func:`tracking_step` then :func:`traction_update` on the rows of the traction
    block ``traction`` (:data:`TRACTION_ROWS`) in one call (the model-based stack's
    layers above the allocation); returns what :func:`tracking_step` returns."""
    s_arc, scanned = tracking_step(t, mx, my, mpsi, mvx, mvy, myaw, hold, s_proj, gains,
                                   profile, segs, knots, ends, gl, out)
    traction_update(mvx, mvy, myaw, wheel_speeds, geo, prm, traction[0], traction[1],
                    traction[2], traction[3], traction[4], traction[5], traction[6])
    return s_arc, scanned


@jit
def wheel_torques(
    dp: Array,
    traction: Array,
    Rr: float,
    s_max: float,
    f_max: float,
    inv_h: float,
    knots_s: Array,
    knots_ds: Array,
    wheel_speeds: Array,
    pi_prm: Array,
    servo: Array,
) -> bool:
    """:func:`slip_targets` then :func:`slip_pi` in one call (the model-based stack's
    layer below the allocation), on the rows of the traction block ``traction``
    (:data:`TRACTION_ROWS`) and of the slip servo's block ``servo``
    (:data:`SERVO_ROWS`); returns "capped"."""
    capped = slip_targets(dp, traction[2], Rr, s_max, f_max, inv_h, knots_s, knots_ds,
                          traction[6], traction[7])
    slip_pi(traction[7], traction[5], wheel_speeds, pi_prm, servo[0], servo[1], servo[2],
            servo[3])
    return capped


@jit
def stack_log(
    tracking: Array,
    dp: Array,
    traction: Array,
    servo: Array,
    flags: tuple[float, float, float, float],
    row: Array,
    start: int,
) -> None:
    """``StackBase.LOG_FIELDS`` into ``row[start:]``: the trajectory controller's values
    (``TrajectoryController.values[2:]``), the six per-wheel blocks (DP*, then F_l,
    lower, upper and s_ref from the traction block, the measured slips from the servo
    block), then ``flags`` = (saturated, fallback, fallback count, allocation time [s])."""
    for j in range(9):
        row[start + j] = tracking[2 + j]
    b = start + 9
    for i in range(4):
        row[b + i] = dp[i]
        row[b + 4 + i] = traction[1, i]
        row[b + 8 + i] = traction[3, i]
        row[b + 12 + i] = traction[4, i]
        row[b + 16 + i] = traction[7, i]
        row[b + 20 + i] = servo[1, i]
    for j in range(4):
        row[b + 24 + j] = flags[j]
