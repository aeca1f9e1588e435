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

from ..angles import wrap_angle
from ..compiled import Layout, jit, put
from ..physics import (
    ROLL_MAX,
    eq20_split,
    invert_shear_fraction,
    janosi_traction,
    lateral_force,
    relax_lateral,
    rolling_speed,
    slip,
    slip_partials,
)
from ..trajectory.path_kernel import ProfileRow, path_pose, project_local, speed_law

__all__ = [
    "SERVO_ROWS",
    "TRACTION_ROWS",
    "ServoRow",
    "SlipPIPrm",
    "TrackingOut",
    "TrackingPrm",
    "TractionPrm",
    "TractionRow",
    "baseline_torques",
    "hermite_slip",
    "slip_pi",
    "slip_targets",
    "stack_front",
    "stack_log",
    "tracking_law",
    "tracking_step",
    "traction_update",
    "travel_sign",
    "wheel_slips",
    "wheel_torques",
]

Array = NDArray[np.float64]

class TractionRow(Layout):
    """The rows of :attr:`TractionControl.state
    <qprover.control.traction.TractionControl.state>`, a (8, 4) block (one column per
    wheel): the first seven in the order of :func:`traction_update`'s arguments."""

    D_L = 0  # lateral patch displacement estimates [m]
    F_L = 1  # lateral force estimates [N]
    SIGMA = 2  # side of the rolling resistance [-]
    LOWER = 3  # drawbar-pull bounds [N]
    UPPER = 4
    V_X = 5  # wheel-centre forward speeds [m/s]
    DP_PREV = 6  # the last commanded DP* [N]
    S_REF = 7  # desired slips [-]


class ServoRow(Layout):
    """The rows of :attr:`SlipPI.state <qprover.control.slip_servo.SlipPI.state>`, a
    (4, 4) block in the order of :func:`slip_pi`'s state arguments."""

    INTEGRAL = 0  # the PI's integral [N m]
    S = 1  # measured slips [-]
    TORQUE = 2  # commanded torques [N m]
    SATURATED = 3  # 1.0 where the torque was clipped


#: The attribute names of :class:`TractionRow`'s rows on ``TractionControl``.
TRACTION_ROWS = ("d_l", "F_l", "sigma", "lower", "upper", "v_x", "dp_prev", "s_ref")
#: The attribute names of :class:`ServoRow`'s rows on ``SlipPI`` (``saturated``:
#: ``SlipPI._sat``).
SERVO_ROWS = ("integral", "s", "torque", "saturated")


class TractionPrm(Layout):
    """The constants of :func:`traction_update` (:meth:`TractionControl.kernel_args
    <qprover.control.traction.TractionControl.kernel_args>` fills them)."""

    DT = 0  # control period [s]
    R = 1  # wheel radius [m]
    L = 2  # relaxation length: the patch's contact length l [m] (inf: no relaxation)
    FORCE_CAP = 3  # traction bound min(F_tmax, torque limit / R) [N]
    R_R = 4  # rolling resistance R_r [N]
    SIGN_SPEED = 5  # speed over which R_r changes side [m/s]
    MU_FN = 6  # Eq. 6 saturation mu_ls F_n [N]
    DL_MAX = 7  # plastic limit of d_l [m] (inf when disabled)
    D_LS = 8  # lateral shear modulus d_ls [m]
    INV_BAND = 9  # 1 / static band [1/N]


class SlipPIPrm(Layout):
    """The constants of :func:`slip_pi` (:meth:`SlipPI.kernel_constants
    <qprover.control.slip_servo.SlipPI.kernel_constants>` fills them)."""

    R = 0  # wheel radius [m]
    KP = 1  # proportional gain [N m]
    KI_DT = 2  # integral gain times the period [N m]
    TORQUE_LIMIT = 3  # [N m]
    FLOOR = 4  # slip speed floor [m/s]
    IMPLICIT = 5  # 1.0: linearly implicit PI, 0.0: forward
    G0 = 6  # dt R / J [s/(kg m)]
    F_M = 7  # the estimated patch's F_m [N] (0: no traction term)
    L_OVER_K = 8  # the estimated patch's l / K [-]


class TrackingPrm(Layout):
    """The gains of :func:`tracking_law` (:class:`~qprover.control.tracking.TrajectoryController`
    fills them from its :class:`~qprover.control.tracking.TrackingGains`)."""

    K_PX = 0
    K_IX = 1
    K_PPSI = 2
    K_IPSI = 3
    K_DPSI = 4
    K_F = 5
    INT_E_V_MAX = 6  # [m]
    INT_E_PSI_MAX = 7  # [rad s]
    DT = 8  # [s]
    PATH_HEADING = 9  # 1.0: path heading, 0.0: time heading


class TrackingOut(Layout):
    """The in/out block of :func:`tracking_law`: the integrators on entry, then the
    step's values (:attr:`TrajectoryController.values
    <qprover.control.tracking.TrajectoryController.values>`)."""

    INT_E_V = 0  # [m]
    INT_E_PSI = 1  # [rad s]
    F_X = 2  # [N] (Eq. 11)
    M_PSI = 3  # [N m] (Eq. 12)
    E_V = 4  # [m/s] (Eq. 8)
    E_PSI = 5  # [rad] (Eq. 9)
    E_PSI_DOT = 6  # [rad/s]
    D = 7  # signed distance [m]
    PSI_TILDE = 8  # [rad] (Eq. 10)
    V_REF = 9  # [m/s]
    S_ARC = 10  # [m]


@jit
def wheel_slips(vx: float, yaw_rate: float, wheel_speeds: Array, R: float, ys: Array,
                floor: float, v_x: Array, s: Array) -> None:
    """Wheel-centre forward speeds ``v_x,i = vx - r y_i`` [m/s] and the measured slips
    (Eq. 1 corrected, :func:`~qprover.physics.slip`), into ``v_x`` and ``s``."""
    for i in range(4):
        v = vx - yaw_rate * ys[i]
        v_x[i] = v
        s[i] = slip(v, R * wheel_speeds[i], floor)


@jit
def travel_sign(v_x: float, dp_prev: float, sign_speed: float, inv_band: float) -> float:
    """The side sigma in [-1, 1] on which R_r acts for a wheel at forward speed v_x
    [m/s]: ``v_x / sign_speed`` clipped, and near rest blended with the side of the last
    commanded drawbar pull dp_prev [N] over the static band (``inv_band`` = 1 / band
    [1/N]) (:mod:`qprover.control.traction`)."""
    r = v_x / sign_speed
    if r >= 1.0:
        return 1.0
    if r <= -1.0:
        return -1.0
    q = dp_prev * inv_band
    q = 1.0 if q > 1.0 else (-1.0 if q < -1.0 else q)
    return r + (1.0 - abs(r)) * q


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

    ``geo`` (2, 4): wheel x_i, y_i [m]; ``prm``: :class:`TractionPrm`. Writes d_l [m]
    (implicit relaxation, :func:`~qprover.physics.relax_lateral`), F_l [N] (Eq. 6
    corrected, :func:`~qprover.physics.lateral_force`), sigma, lower, upper [N] and the
    wheel-centre forward speeds v_x [m/s].
    """
    dt = prm[TractionPrm.DT]
    R = prm[TractionPrm.R]
    L = prm[TractionPrm.L]
    cap = prm[TractionPrm.FORCE_CAP]
    Rr = prm[TractionPrm.R_R]
    ss = prm[TractionPrm.SIGN_SPEED]
    mu_fn = prm[TractionPrm.MU_FN]
    dl_max = prm[TractionPrm.DL_MAX]
    d_ls = prm[TractionPrm.D_LS]
    inv_band = prm[TractionPrm.INV_BAND]
    for i in range(4):
        vxi = vx - yaw_rate * geo[1, i]  # wheel-centre forward speed [m/s]
        v_x[i] = vxi
        v_lat = vy + yaw_rate * geo[0, i]  # wheel-centre lateral speed [m/s]
        v_roll = rolling_speed(ROLL_MAX, R * wheel_speeds[i], vxi, v_lat)
        d = relax_lateral(d_l[i], dt, v_lat, v_roll, L, dl_max)
        d_l[i] = d
        F_l[i] = lateral_force(d, mu_fn, d_ls)
        s = travel_sign(vxi, dp_prev[i], ss, inv_band)
        sigma[i] = s
        lower[i] = -cap - s * Rr
        upper[i] = cap - s * Rr


@jit
def slip_table_knots(f_tmax: float, F_m: float, l_over_K: float, knots_s: Array,
                     knots_ds: Array) -> None:
    """The knots of :class:`~qprover.control.traction.SlipTable` in one call: at the
    tractions ``F_t = i h`` (``h = F_tmax / pieces``, ``pieces = len(knots_s) - 1``) the
    slip of Eq. 5 inverted (``ContactPatch.slip_for_traction``, the same operations)
    and, at every knot, ``h / (dF_t/ds)``; the last knot is s = 1."""
    pieces = knots_s.shape[0] - 1
    h = f_tmax / pieces
    for i in range(pieces):
        a = i * h
        if a >= f_tmax:
            knots_s[i] = 1.0 if a > 0.0 else 0.0
        else:
            knots_s[i] = invert_shear_fraction(a / F_m, l_over_K) / l_over_K
    knots_s[pieces] = 1.0
    for i in range(pieces + 1):
        knots_ds[i] = h / janosi_traction(knots_s[i], F_m, l_over_K)[1]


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
    dp: Array, sigma: Array, Rr: float, s_max: float, f_max: float, inv_h: float,
    knots_s: Array, knots_ds: Array, dp_prev: Array, s_ref: Array,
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

    ``prm``: :class:`SlipPIPrm`. The measured slip is Eq. 1 (corrected,
    :func:`~qprover.physics.slip_partials`); the implicit PI linearises the wheel's spin
    through ``|ds/d(R omega)|`` and the estimated patch's traction (Eq. 5,
    :func:`~qprover.physics.janosi_traction`). Writes the integrators [N m], the
    measured slips, the torques [N m] and the saturation flags (1.0 / 0.0).
    """
    R = prm[SlipPIPrm.R]
    kp = prm[SlipPIPrm.KP]
    kidt = prm[SlipPIPrm.KI_DT]
    lim = prm[SlipPIPrm.TORQUE_LIMIT]
    floor = prm[SlipPIPrm.FLOOR]
    implicit = prm[SlipPIPrm.IMPLICIT] != 0.0
    g0 = prm[SlipPIPrm.G0]
    fm = prm[SlipPIPrm.F_M]
    lk = prm[SlipPIPrm.L_OVER_K]
    for i in range(4):
        s, dsd, _ = slip_partials(v_x[i], R * wheel_speeds[i], floor)
        s_meas[i] = s
        e = s_ref[i] - s
        integ = integral[i]
        if implicit:
            # K_p g with g = dt |ds/domega| / J (0 where the slip is clipped): the
            # magnitude keeps the implicit denominator 1 + K_p g positive.
            kg = kp * g0 * abs(dsd)
            ft = janosi_traction(s, fm, lk)[0]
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
def tracking_law(
    mpsi: float, mvx: float, mvy: float, myaw: float, hold: bool, v_ref: float,
    r_psi: float, r_k: float, p_psi: float, p_k: float, d: float, s_arc: float,
    gains: Array, out: Array,
) -> None:
    """Eqs. 8-12: the desired wrench from the measured heading and velocities.

    The reference point gives the speed ``v_ref`` [m/s], heading ``r_psi`` [rad] and
    curvature ``r_k`` [1/m]; the projection of the measured position gives the path
    heading ``p_psi`` [rad] and curvature ``p_k`` [1/m] at the foot point, the signed
    distance ``d`` [m] and the arc position ``s_arc`` [m]. ``gains``:
    :class:`TrackingPrm`; ``out``: :class:`TrackingOut` (the integrators on entry).
    The one implementation of the law: the compiled step and the interpreted
    :meth:`TrajectoryController.step <qprover.control.tracking.TrajectoryController.step>`
    both call it.
    """
    c = math.cos(mpsi)
    s_ = math.sin(mpsi)
    vwx = mvx * c - mvy * s_  # world velocity of G [m/s]
    vwy = mvx * s_ + mvy * c
    cp = math.cos(p_psi)
    sp = math.sin(p_psi)
    d_dot = -vwx * sp + vwy * cp  # v_w . N
    if gains[TrackingPrm.PATH_HEADING] != 0.0:
        psi_ref = p_psi
        den = 1.0 - p_k * d
        if den < 0.1:
            den = 0.1  # beyond the centre of curvature: keep the rate finite
        psi_ref_dot = p_k * (vwx * cp + vwy * sp) / den
    else:
        psi_ref = r_psi
        psi_ref_dot = r_k * v_ref
    k_f = gains[TrackingPrm.K_F]
    kd = k_f * d
    psi_tilde = psi_ref - math.atan(kd)  # Eq. 10
    psi_tilde_dot = psi_ref_dot - k_f * d_dot / (1.0 + kd * kd)
    e_psi = wrap_angle(psi_tilde - mpsi)  # Eq. 9, wrapped to (-pi, pi]
    e_psi_dot = psi_tilde_dot - myaw
    e_v = v_ref - mvx  # Eq. 8
    dt = 0.0 if hold else gains[TrackingPrm.DT]
    iv = out[TrackingOut.INT_E_V] + e_v * dt
    lim = gains[TrackingPrm.INT_E_V_MAX]
    iv = lim if iv > lim else (-lim if iv < -lim else iv)
    ip = out[TrackingOut.INT_E_PSI] + e_psi * dt
    lim = gains[TrackingPrm.INT_E_PSI_MAX]
    ip = lim if ip > lim else (-lim if ip < -lim else ip)
    f_x = gains[TrackingPrm.K_PX] * e_v + gains[TrackingPrm.K_IX] * iv  # Eq. 11
    m_psi = (gains[TrackingPrm.K_PPSI] * e_psi  # Eq. 12
             + gains[TrackingPrm.K_IPSI] * ip
             + gains[TrackingPrm.K_DPSI] * e_psi_dot)
    put(out, TrackingOut.INT_E_V,
        (iv, ip, f_x, m_psi, e_v, e_psi, e_psi_dot, d, psi_tilde, v_ref, s_arc))


@jit
def tracking_step(
    t: float, mx: float, my: float, mpsi: float, mvx: float, mvy: float, myaw: float,
    hold: bool, s_proj: float, gains: Array, profile: Array, segs: Array, knots: Array,
    ends: Array, gl: Array, out: Array,
) -> tuple[float, bool]:
    """:meth:`TrajectoryController.step <qprover.control.tracking.TrajectoryController.step>`
    on a compiled :class:`~qprover.trajectory.reference.PathReference`.

    The reference point (speed profile and path pose), the local projection of the
    measured position from arc position ``s_proj``, then :func:`tracking_law`
    (``gains``: :class:`TrackingPrm`; ``out``: :class:`TrackingOut`; ``profile``:
    :class:`~qprover.trajectory.reference.CompiledReference`). Returns the new arc
    position and whether the projection needed its grid scan.
    """
    v_ref, s_ref, _ = speed_law(profile, t)  # PathReference.sample
    _, _, r_psi, r_k = path_pose(segs, knots, ends, gl, s_ref)
    s_arc, d, _, _, p_psi, p_k, scanned = project_local(  # PathReference.project
        segs, knots, ends, gl, mx, my, s_proj, s_proj - profile[ProfileRow.WINDOW_BACK],
        s_proj + profile[ProfileRow.WINDOW_AHEAD]
    )
    tracking_law(mpsi, mvx, mvy, myaw, hold, v_ref, r_psi, r_k, p_psi, p_k, d, s_arc,
                 gains, out)
    return s_arc, scanned


@jit
def stack_front(
    t: float, mx: float, my: float, mpsi: float, mvx: float, mvy: float, myaw: float,
    hold: bool, s_proj: float, gains: Array, profile: Array, segs: Array, knots: Array,
    ends: Array, gl: Array, out: Array, wheel_speeds: Array, geo: Array, prm: Array,
    traction: Array,
) -> tuple[float, bool]:
    """:func:`tracking_step` then :func:`traction_update` on the rows of the traction
    block ``traction`` (:data:`TRACTION_ROWS`) in one call (the model-based stack's
    layers above the allocation); returns what :func:`tracking_step` returns."""
    s_arc, scanned = tracking_step(t, mx, my, mpsi, mvx, mvy, myaw, hold, s_proj, gains,
                                   profile, segs, knots, ends, gl, out)
    T = TractionRow
    traction_update(mvx, mvy, myaw, wheel_speeds, geo, prm, traction[T.D_L],
                    traction[T.F_L], traction[T.SIGMA], traction[T.LOWER], traction[T.UPPER],
                    traction[T.V_X], traction[T.DP_PREV])
    return s_arc, scanned


@jit
def baseline_torques(f_x: float, m_psi: float, b: float, R: float, limit: float, dp: Array,
                     torques: Array) -> bool:
    """The baseline's layer below F* (Section IV-A): DP* = A_t^+ F* (Eq. 22, with the
    closed form of Eq. 20: wheels 1-2 the right share, 3-4 the left) into ``dp`` [N],
    then ``Gamma = R DP*`` (Eq. 23) clipped at ``+-limit`` [N m] into ``torques``, for the
    half track b [m] and the wheel radius R [m]; returns whether a torque was clipped."""
    right, left = eq20_split(f_x, m_psi, b)
    dp[0] = right
    dp[1] = right
    dp[2] = left
    dp[3] = left
    sat = False
    for i in range(4):
        g = R * dp[i]  # Eq. 23
        if g > limit:
            g = limit
            sat = True
        elif g < -limit:
            g = -limit
            sat = True
        torques[i] = g
    return sat


@jit
def wheel_torques(
    dp: Array, traction: Array, Rr: float, s_max: float, f_max: float, inv_h: float,
    knots_s: Array, knots_ds: Array, wheel_speeds: Array, pi_prm: Array, servo: Array,
) -> bool:
    """:func:`slip_targets` then :func:`slip_pi` in one call (the model-based stack's
    layer below the allocation), on the rows of the traction block ``traction``
    (:data:`TRACTION_ROWS`) and of the slip servo's block ``servo``
    (:data:`SERVO_ROWS`); returns "capped"."""
    T = TractionRow
    S = ServoRow
    capped = slip_targets(dp, traction[T.SIGMA], Rr, s_max, f_max, inv_h, knots_s, knots_ds,
                          traction[T.DP_PREV], traction[T.S_REF])
    slip_pi(traction[T.S_REF], traction[T.V_X], wheel_speeds, pi_prm, servo[S.INTEGRAL],
            servo[S.S], servo[S.TORQUE], servo[S.SATURATED])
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
