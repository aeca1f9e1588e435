"""The estimator's compiled kernels: the windowed wheel-spin and body equations, the
moving-horizon fit and the slip table of a new contact.

Every wheel-soil equation is a kernel of :mod:`qprover.physics` (Eq. 1 :func:`slip`,
Eq. 5 :func:`janosi_traction` / :func:`shear_fraction`, its inverse
:func:`invert_shear_fraction`); this module only integrates the measurements over
windows and fits (``docs/estimation.md``).

Array layouts (each row named once, :class:`~qprover.compiled.Layout`):

``prm`` (:class:`EstPrm`)
    the estimator's constants: rates, vehicle, noise levels, prior, bounds;
``acc`` (:class:`EstAcc`)
    the open window's sums and the current estimate with its covariance;
``ring`` (horizon, :data:`RING_COLS`)
    the closed windows of the horizon, one row each (:class:`RingCol`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..compiled import Layout, jit, put
from ..physics import janosi_traction, shear_fraction, slip

__all__ = ["EstAcc", "EstPrm", "RingCol", "accumulate", "body_fit", "solve", "traction_samples"]

Array = NDArray[np.float64]


class EstPrm(Layout):
    """Constants of :func:`accumulate` and :func:`solve`."""

    TC = 0  # control period [s]
    WIN_N = 1  # samples per window [-]
    R = 2  # wheel radius [m]
    J = 3  # wheel spin inertia [kg m^2]
    M = 4  # total mass [kg]
    FLOOR = 5  # slip speed floor [m/s]
    Y1 = 6  # wheel lateral positions y_i [m]
    Y2 = 7
    Y3 = 8
    Y4 = 9
    SIGN_SPEED = 10  # speed over which R_r changes side [m/s]
    V_MIN = 11  # least wheel speed for a traction sample [m/s]
    S_MIN = 12  # least |mean slip| for a traction sample [-]
    SIGMA_W = 13  # encoder noise [rad/s]
    SIGMA_V = 14  # Doppler noise [m/s]
    SIGMA_MODEL = 15  # model noise of a window's mean traction [N]
    FN = 16  # static normal load [N]
    LNFM_LO = 17  # bounds of ln F_m [ln N]
    LNFM_HI = 18
    LNLAM_LO = 19  # bounds of ln(l/K)
    LNLAM_HI = 20
    RR_LO = 21  # bounds of R_r [N]
    RR_HI = 22
    LNFM0 = 23  # prior means
    LNLAM0 = 24
    RR0 = 25
    SIG_LNFM0 = 26  # prior standard deviations (ln F_m, ln l/K, R_r [N])
    SIG_LNLAM0 = 27
    SIG_RR0 = 28
    LM_ITERS = 29  # Levenberg-Marquardt iterations per solve
    FROZEN = 30  # 1.0: never update the estimate
    FORGET = 31  # directional forgetting factor of the arrival cost per dropped window
    CHANGE_CHI = 32  # chi^2 per degree of freedom beyond which the soil changed


class EstAcc(Layout):
    """The open window and the estimate (:func:`accumulate` updates it in place)."""

    T_PREV = 0  # time of the last sample [s] (NaN: none)
    N = 1  # samples in the open window
    U0 = 2  # forward speed at the window's start [m/s]
    W0_1 = 3  # wheel speeds at the window's start [rad/s]
    W0_2 = 4
    W0_3 = 5
    W0_4 = 6
    TAU_1 = 7  # sums of the commanded torques [N m]
    TAU_2 = 8
    TAU_3 = 9
    TAU_4 = 10
    S_1 = 11  # sums of the measured slips [-]
    S_2 = 12
    S_3 = 13
    S_4 = 14
    SPD_1 = 15  # sums of max(|v_x,i|, |R omega_i|) [m/s]
    SPD_2 = 16
    SPD_3 = 17
    SPD_4 = 18
    RW = 19  # sum of r * vy [m/s^2]
    SIG = 20  # sum of the mean travel sign of the four wheels [-]
    LNFM = 21  # the estimate: ln F_m, ln(l/K), R_r [N]
    LNLAM = 22
    RR = 23
    P11 = 24  # covariance of (ln F_m, ln l/K)
    P12 = 25
    P22 = 26
    VRR = 27  # variance of R_r [N^2]
    HEAD = 28  # next ring row
    COUNT = 29  # rows filled
    SOLVES = 30  # solves so far
    NEW = 31  # 1.0 when the estimate moved since the flag was cleared
    NDATA = 32  # traction samples in the last solve
    HA11 = 33  # arrival cost: information of the windows that left the horizon
    HA12 = 34
    HA22 = 35
    CA_A = 36  # arrival cost: its centre (ln F_m, ln l/K)
    CA_B = 37
    HD11 = 38  # information of the horizon's data at the last solve
    HD12 = 39
    HD22 = 40
    CHI = 41  # chi^2 per degree of freedom of the last fit
    CHANGES = 42  # soil changes detected (arrival cost forgotten)


class RingCol(Layout):
    """Columns of a ring row: one closed window."""

    Y1 = 0  # mean traction of wheel i from the spin equation [N]
    Y2 = 1
    Y3 = 2
    Y4 = 3
    S1 = 4  # mean measured slip [-]
    S2 = 5
    S3 = 6
    S4 = 7
    V1 = 8  # mean wheel speed max(|v_x,i|, |R omega_i|) [m/s]
    V2 = 9
    V3 = 10
    V4 = 11
    T = 12  # window length [s]
    YB = 13  # body equation: sum of F_t minus M du, integrated [N s]
    SB = 14  # integral of the mean travel sign [s]


RING_COLS = len(RingCol)

#: A window enters the body equation (R_r) when its mean travel sign is beyond this:
#: every wheel clearly moving, so that R_r acts in full (not the static stick law).
BODY_MOVING = 0.95


@jit
def _travel(v: float, sign_speed: float) -> float:
    q = v / sign_speed
    return 1.0 if q > 1.0 else (-1.0 if q < -1.0 else q)


@jit
def _start(acc: Array, vx: float, w: Array) -> None:
    acc[EstAcc.N] = 0.0
    acc[EstAcc.U0] = vx
    for i in range(4):
        acc[EstAcc.W0_1 + i] = w[i]
        acc[EstAcc.TAU_1 + i] = 0.0
        acc[EstAcc.S_1 + i] = 0.0
        acc[EstAcc.SPD_1 + i] = 0.0
    acc[EstAcc.RW] = 0.0
    acc[EstAcc.SIG] = 0.0


@jit
def _close(prm: Array, acc: Array, ring: Array, vx: float, w: Array) -> bool:
    """Close the open window at the sample (vx, w); store it if it carries excitation
    (the window it replaces, when the horizon is full, goes to the arrival cost)."""
    n = acc[EstAcc.N]
    if n < 1.0:
        return False
    Tc = prm[EstPrm.TC]
    T = n * Tc
    R = prm[EstPrm.R]
    J = prm[EstPrm.J]
    M = prm[EstPrm.M]
    useful = False
    ysum = 0.0
    ys = np.empty(4)
    for i in range(4):
        # Wheel spin, integrated: int F_t dt = (int Gamma dt - J (w_end - w_start)) / R.
        y = (acc[EstAcc.TAU_1 + i] * Tc - J * (w[i] - acc[EstAcc.W0_1 + i])) / R
        ys[i] = y
        ysum += y
        if (acc[EstAcc.SPD_1 + i] / n >= prm[EstPrm.V_MIN]
                and abs(acc[EstAcc.S_1 + i] / n) >= prm[EstPrm.S_MIN]):
            useful = True
    sb = acc[EstAcc.SIG] * Tc
    if abs(sb) > BODY_MOVING * T:
        useful = True
    if not useful:
        return False  # no excitation: the window is not stored, the estimate holds
    row = int(acc[EstAcc.HEAD])
    rows = ring.shape[0]
    if acc[EstAcc.COUNT] >= rows:
        _drop(prm, acc, ring, row)
    for i in range(4):
        ring[row, RingCol.Y1 + i] = ys[i] / T
        ring[row, RingCol.S1 + i] = acc[EstAcc.S_1 + i] / n
        ring[row, RingCol.V1 + i] = acc[EstAcc.SPD_1 + i] / n
    # Body, integrated: M (du - int r vy dt) = int sum DP dt = int sum F_t dt - 4 R_r int sigma.
    ring[row, RingCol.T] = T
    ring[row, RingCol.YB] = ysum - M * (vx - acc[EstAcc.U0]) + M * acc[EstAcc.RW] * Tc
    ring[row, RingCol.SB] = sb
    acc[EstAcc.HEAD] = float((row + 1) % rows)
    if acc[EstAcc.COUNT] < rows:
        acc[EstAcc.COUNT] += 1.0
    return True


@jit
def solve(prm: Array, acc: Array, ring: Array) -> bool:
    """Fit (ln F_m, ln l/K) by damped Gauss-Newton and R_r by linear least squares over
    the stored windows, each with the prior as a regulariser; clip to the bounds.
    Return True when the estimate was updated."""
    count = int(acc[EstAcc.COUNT])
    if count == 0:
        return False
    # -- R_r: linear, the Doppler noise telescopes over consecutive windows ---------------
    rr = acc[EstAcc.RR]
    vrr = acc[EstAcc.VRR]
    updated = False
    moving, rd, var_d = body_fit(prm, ring, count)
    if moving:
        s0 = prm[EstPrm.SIG_RR0]
        w0 = 1.0 / (s0 * s0)
        wd = 1.0 / var_d
        r_new = (rd * wd + prm[EstPrm.RR0] * w0) / (wd + w0)
        v_new = 1.0 / (wd + w0)
        if math.isfinite(r_new) and math.isfinite(v_new):
            rr = min(max(r_new, prm[EstPrm.RR_LO]), prm[EstPrm.RR_HI])
            vrr = v_new
            updated = True
    # -- traction: ln F_m, ln l/K by Levenberg-Marquardt, warm-started ------------------
    a = acc[EstAcc.LNFM]
    b = acc[EstAcc.LNLAM]
    nmax = 4 * count
    yv = np.empty(nmax)
    sv_ = np.empty(nmax)
    wv = np.empty(nmax)
    nd = traction_samples(prm, ring, count, math.exp(a), math.exp(b), yv, sv_, wv)
    acc[EstAcc.NDATA] = float(nd)
    if nd < 3:
        return _commit(acc, updated, rr, vrr)
    i1 = 1.0 / prm[EstPrm.SIG_LNFM0] ** 2
    i2 = 1.0 / prm[EstPrm.SIG_LNLAM0] ** 2
    for attempt in range(2):
        # The prior (fixed, weak) plus the arrival cost (the windows that left the
        # horizon, linearised, with directional forgetting): one quadratic (q, a0, b0).
        ha11 = acc[EstAcc.HA11]
        ha12 = acc[EstAcc.HA12]
        ha22 = acc[EstAcc.HA22]
        q11 = i1 + ha11
        q12 = ha12
        q22 = i2 + ha22
        r1 = i1 * prm[EstPrm.LNFM0] + ha11 * acc[EstAcc.CA_A] + ha12 * acc[EstAcc.CA_B]
        r2 = i2 * prm[EstPrm.LNLAM0] + ha12 * acc[EstAcc.CA_A] + ha22 * acc[EstAcc.CA_B]
        qdet = q11 * q22 - q12 * q12
        a0 = (q22 * r1 - q12 * r2) / qdet
        b0 = (q11 * r2 - q12 * r1) / qdet
        a, b, cost, h11, h12, h22 = _levenberg_marquardt(
            prm, acc[EstAcc.LNFM], acc[EstAcc.LNLAM], yv, sv_, wv, nd, a0, b0, q11, q12, q22)
        det = h11 * h22 - h12 * h12
        if not (det > 0.0 and math.isfinite(a) and math.isfinite(b)):
            break
        da = a - a0
        db = b - b0
        chi = cost - (q11 * da * da + 2.0 * q12 * da * db + q22 * db * db)
        chi_dof = chi / max(nd - 2, 1)
        if attempt == 0 and chi_dof > prm[EstPrm.CHANGE_CHI] and ha11 + ha22 > 0.0:
            # The horizon disagrees with what left it: the soil changed. Forget the
            # arrival cost and refit on the horizon alone.
            acc[EstAcc.HA11] = 0.0
            acc[EstAcc.HA12] = 0.0
            acc[EstAcc.HA22] = 0.0
            acc[EstAcc.CHANGES] += 1.0
            continue
        # chi^2 of the data per degree of freedom scales the covariance (>= 1)
        scale = max(1.0, chi_dof)
        acc[EstAcc.LNFM] = a
        acc[EstAcc.LNLAM] = b
        acc[EstAcc.P11] = scale * h22 / det
        acc[EstAcc.P12] = -scale * h12 / det
        acc[EstAcc.P22] = scale * h11 / det
        acc[EstAcc.HD11] = h11 - q11
        acc[EstAcc.HD12] = h12 - q12
        acc[EstAcc.HD22] = h22 - q22
        acc[EstAcc.CHI] = chi_dof
        updated = True
        break
    return _commit(acc, updated, rr, vrr)


@jit
def body_fit(prm: Array, ring: Array, count: int) -> tuple[bool, float, float]:
    """R_r from the body equation of the first ``count`` ring rows, by linear least
    squares over the windows that move: (any moved, R_r [N], its variance [N^2]).

    The variance is that of the sum of the windows' YB: the Doppler noise of the
    end-point speeds telescopes over consecutive windows (2 M^2 sigma_v^2), plus the
    encoders' and the model noise."""
    R = prm[EstPrm.R]
    J = prm[EstPrm.J]
    M = prm[EstPrm.M]
    sw = prm[EstPrm.SIGMA_W]
    sv = prm[EstPrm.SIGMA_V]
    num = 0.0
    den = 0.0
    tsum2 = 0.0
    for k in range(count):
        sb = ring[k, RingCol.SB]
        T = ring[k, RingCol.T]
        if abs(sb) > BODY_MOVING * T:
            num += ring[k, RingCol.YB] * sb / T
            den += sb * sb / T
            tsum2 += T * T
    if not den > 0.0:
        return False, 0.0, 0.0
    var_yb = (2.0 * (M * sv) ** 2 + 8.0 * (J * sw / R) ** 2
              + 4.0 * prm[EstPrm.SIGMA_MODEL] ** 2 * tsum2)
    return True, num / (4.0 * den), var_yb / (16.0 * den * den)


@jit
def traction_samples(prm: Array, ring: Array, count: int, fm: float, lam: float,
                     yv: Array, sv: Array, wv: Array) -> int:
    """Fill ``yv``, ``sv``, ``wv`` (length >= 4 count) with the traction samples of the
    first ``count`` ring rows (:func:`_sample`: mean traction [N], mean slip, weight
    [1/N^2] with the slip noise through the slope at (fm, lam)); return how many."""
    nd = 0
    for k in range(count):
        for i in range(4):
            ok, y, s, w = _sample(prm, ring, k, i, fm, lam)
            if ok:
                yv[nd] = y
                sv[nd] = s
                wv[nd] = w
                nd += 1
    return nd


@jit
def _commit(acc: Array, updated: bool, rr: float, vrr: float) -> bool:
    if updated:
        acc[EstAcc.RR] = rr
        acc[EstAcc.VRR] = vrr
        acc[EstAcc.SOLVES] += 1.0
        acc[EstAcc.NEW] = 1.0
    return updated


@jit
def _levenberg_marquardt(
    prm: Array, a: float, b: float, yv: Array, sv_: Array, wv: Array, nd: int, a0: float,
    b0: float, q11: float, q12: float, q22: float,
) -> tuple[float, float, float, float, float, float]:
    """Damped Gauss-Newton on (ln F_m, ln l/K) from (a, b): the data (yv, sv_, wv) and
    the quadratic (q, centre a0, b0). Return (a, b, cost, the Gauss-Newton Hessian)."""
    mu = -1.0
    cost = _cost(a, b, yv, sv_, wv, nd, a0, b0, q11, q12, q22)
    h11 = 0.0
    h12 = 0.0
    h22 = 0.0
    for _ in range(int(prm[EstPrm.LM_ITERS])):
        fm = math.exp(a)
        lam = math.exp(b)
        g1 = q11 * (a - a0) + q12 * (b - b0)
        g2 = q12 * (a - a0) + q22 * (b - b0)
        h11 = q11
        h12 = q12
        h22 = q22
        for j in range(nd):
            s = sv_[j]
            sg = 1.0 if s >= 0.0 else -1.0
            x = abs(s) * lam
            g, gd = shear_fraction(x)
            r = yv[j] - sg * fm * g
            ja = -sg * fm * g
            jb = -sg * fm * gd * x
            wj = wv[j]
            g1 += wj * ja * r
            g2 += wj * jb * r
            h11 += wj * ja * ja
            h12 += wj * ja * jb
            h22 += wj * jb * jb
        if mu < 0.0:
            mu = 1e-3 * (h11 + h22)
        accepted = False
        for _try in range(8):
            d11 = h11 + mu
            d22 = h22 + mu
            det = d11 * d22 - h12 * h12
            if not det > 0.0:
                mu *= 10.0
                continue
            da = -(d22 * g1 - h12 * g2) / det
            db = -(d11 * g2 - h12 * g1) / det
            an = min(max(a + da, prm[EstPrm.LNFM_LO]), prm[EstPrm.LNFM_HI])
            bn = min(max(b + db, prm[EstPrm.LNLAM_LO]), prm[EstPrm.LNLAM_HI])
            cn = _cost(an, bn, yv, sv_, wv, nd, a0, b0, q11, q12, q22)
            if cn <= cost:
                a, b, cost = an, bn, cn
                mu = max(mu * 0.3, 1e-12)
                accepted = True
                break
            mu *= 10.0
        if not accepted:
            break
    return a, b, cost, h11, h12, h22




@jit
def _drop(prm: Array, acc: Array, ring: Array, row: int) -> None:
    """Move the window ``row`` (about to leave the horizon) into the arrival cost: its
    Gauss-Newton information at the current estimate, after forgetting the arrival's
    information along the direction the horizon's data excite (Kulhavy's directional
    forgetting), so that a direction the data no longer excite is not forgotten."""
    a = acc[EstAcc.LNFM]
    b = acc[EstAcc.LNLAM]
    h11 = acc[EstAcc.HA11]
    h12 = acc[EstAcc.HA12]
    h22 = acc[EstAcc.HA22]
    # the dominant eigenvector u of the data information
    d11 = acc[EstAcc.HD11]
    d12 = acc[EstAcc.HD12]
    d22 = acc[EstAcc.HD22]
    m = 0.5 * (d11 + d22)
    dd = math.sqrt(0.25 * (d11 - d22) ** 2 + d12 * d12)
    l1 = m + dd
    u1 = d12
    u2 = l1 - d11
    if abs(u1) + abs(u2) < 1e-12 * (abs(l1) + 1e-300):
        u1 = l1 - d22
        u2 = d12
    nu = math.sqrt(u1 * u1 + u2 * u2)
    if nu == 0.0 and l1 > 0.0:
        # isotropic data (d11 = d22, d12 = 0): every direction is dominant; take x
        u1 = 1.0
        nu = 1.0
    if nu > 0.0 and l1 > 0.0:
        u1 /= nu
        u2 /= nu
        hu1 = h11 * u1 + h12 * u2
        hu2 = h12 * u1 + h22 * u2
        uhu = u1 * hu1 + u2 * hu2
        if uhu > 0.0:
            f = (1.0 - prm[EstPrm.FORGET]) / uhu
            h11 -= f * hu1 * hu1
            h12 -= f * hu1 * hu2
            h22 -= f * hu2 * hu2
    fm = math.exp(a)
    lam = math.exp(b)
    for i in range(4):
        ok, _y, s, w = _sample(prm, ring, row, i, fm, lam)
        if ok:
            sg = 1.0 if s >= 0.0 else -1.0
            x = abs(s) * lam
            g, gd = shear_fraction(x)
            ja = sg * fm * g
            jb = sg * fm * gd * x
            h11 += w * ja * ja
            h12 += w * ja * jb
            h22 += w * jb * jb
    put(acc, EstAcc.HA11, (h11, h12, h22, a, b))  # HA11, HA12, HA22, CA_A, CA_B


@jit
def _sample(prm: Array, ring: Array, k: int, i: int, fm: float,
            lam: float) -> tuple[bool, float, float, float]:
    """Wheel i of window k as a traction sample: (usable, mean traction [N], mean slip,
    weight [1/N^2]) with the slip noise propagated through the slope at (fm, lam)."""
    s = ring[k, RingCol.S1 + i]
    v = ring[k, RingCol.V1 + i]
    if not (v >= prm[EstPrm.V_MIN] and abs(s) >= prm[EstPrm.S_MIN]):
        return False, 0.0, 0.0, 0.0
    R = prm[EstPrm.R]
    sw = prm[EstPrm.SIGMA_W]
    sv = prm[EstPrm.SIGMA_V]
    T = ring[k, RingCol.T]
    var_y = 2.0 * (prm[EstPrm.J] * sw / (R * T)) ** 2 + prm[EstPrm.SIGMA_MODEL] ** 2
    slope = janosi_traction(s, fm, lam)[1]
    ss = math.sqrt(sv * sv + (R * sw) ** 2) / max(v, prm[EstPrm.FLOOR]) / math.sqrt(
        T / prm[EstPrm.TC])
    return True, ring[k, RingCol.Y1 + i], s, 1.0 / (var_y + (slope * ss) ** 2)


@jit
def _cost(a: float, b: float, yv: Array, sv: Array, wv: Array, nd: int, a0: float,
          b0: float, q11: float, q12: float, q22: float) -> float:
    fm = math.exp(a)
    lam = math.exp(b)
    da = a - a0
    db = b - b0
    c = q11 * da * da + 2.0 * q12 * da * db + q22 * db * db
    for j in range(nd):
        s = sv[j]
        r = yv[j] - janosi_traction(s, fm, lam)[0]
        c += wv[j] * r * r
    return c


@jit
def accumulate(prm: Array, acc: Array, ring: Array, t: float, vx: float, vy: float,
               r: float, w: Array, tau: Array) -> int:
    """One control sample: the measurement (t, vx, vy, r, w) and the torques ``tau``
    commanded for the coming period. Return -1 for a non-finite input (nothing
    changed), 1 when a window closed and the estimate was updated, else 0."""
    ok = math.isfinite(t) and math.isfinite(vx) and math.isfinite(vy) and math.isfinite(r)
    for i in range(4):
        ok = ok and math.isfinite(w[i]) and math.isfinite(tau[i])
    if not ok:
        return -1
    Tc = prm[EstPrm.TC]
    tp = acc[EstAcc.T_PREV]
    code = 0
    if not (tp == tp and abs(t - tp - Tc) <= 0.5 * Tc):
        _start(acc, vx, w)  # first sample, or a gap in time: a fresh window
    elif acc[EstAcc.N] >= prm[EstPrm.WIN_N]:
        if _close(prm, acc, ring, vx, w) and prm[EstPrm.FROZEN] == 0.0:
            if solve(prm, acc, ring):
                code = 1
        _start(acc, vx, w)
    R = prm[EstPrm.R]
    floor = prm[EstPrm.FLOOR]
    ss = prm[EstPrm.SIGN_SPEED]
    sig = 0.0
    for i in range(4):
        v = vx - r * prm[EstPrm.Y1 + i]  # wheel-centre forward speed [m/s]
        rw = R * w[i]
        acc[EstAcc.TAU_1 + i] += tau[i]
        acc[EstAcc.S_1 + i] += slip(v, rw, floor)  # Eq. 1 corrected
        av = abs(v)
        arw = abs(rw)
        acc[EstAcc.SPD_1 + i] += av if av > arw else arw
        sig += _travel(v, ss)
    acc[EstAcc.SIG] += 0.25 * sig
    acc[EstAcc.RW] += r * vy
    acc[EstAcc.N] += 1.0
    acc[EstAcc.T_PREV] = t
    return code
