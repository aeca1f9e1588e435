"""Wong-Reece rigid-wheel model: stress distributions integrated over the contact angle.

Compiled scalar kernels, no validation (the public API :mod:`qprover.wong_reece`
validates). The equations are those of issue 13, stated in ``docs/wong-reece.md``:
theta is measured from the vertical at the wheel's bottom, positive towards the front;
``theta1 = arccos(1 - z/R)`` is the entry angle, ``theta_m = kappa theta1`` with
``kappa = a0 + a1 s`` (clamped to [0, 1]) the angle of the largest normal stress and
``theta2 = -lambda theta1`` the exit angle.

Quadrature
----------
Both intervals are integrated by Gauss-Legendre after a change of variable that maps
the interval onto u in [0, 1] with the point where sigma vanishes at u = 0:

* front, ``[theta_m, theta1]``: ``theta = theta1 (1 - (1 - kappa) u^q)``;
* rear, ``[theta2, theta_m]``: ``theta = theta1 (-lambda + (kappa + lambda) u^q)``.

Near its zero, sigma behaves as ``(distance)^n``; with the power map the integrand
behaves as ``u^(q (n + 1) - 1)`` times a smooth function, which Gauss-Legendre resolves
far better than the raw ``(distance)^n`` (whose derivative is infinite for n < 1). The
same map makes the rear stress at node u equal to the front stress at node u (the
issue's rear law maps ``[theta2, theta_m]`` linearly onto ``[theta_m, theta1]``), so one
power evaluation serves both intervals. Every angle is ``theta1`` times a function of u
alone, so ``dW/dtheta1`` is integrated in the same pass (analytic, for the Newton solve
of the sinkage).

Parameter array
---------------
:func:`wr_params` builds the flat float64 array that every kernel takes; its layout is
given by :class:`WRPrm` (a :class:`~qprover.compiled.Layout`; the ``WR_*`` names are
the same rows), used by the builder and the kernels alike.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..compiled import Layout, jit
from .bekker_janosi import lateral_force

if TYPE_CHECKING:  # duck-typed at run time: the kernels take plain numbers
    from ..soil import Soil, Wheel

__all__ = [
    "WR_A0",
    "WR_A1",
    "WR_B",
    "WR_C",
    "WR_FN_FLOOR",
    "WR_K",
    "WR_KEQ",
    "WR_KRN",
    "WR_KY",
    "WR_LAMBDA",
    "WR_MAXIT",
    "WR_N",
    "WR_NODES",
    "WR_Q",
    "WR_R",
    "WR_SIZE",
    "WR_SLIP_STEP",
    "WR_STATUS_NOT_CONVERGED",
    "WR_STATUS_OK",
    "WR_STATUS_SUNK",
    "WR_TANPHI",
    "WR_TOL",
    "WRPrm",
    "gauss_nodes",
    "wr_integrals",
    "wr_lateral_force",
    "wr_params",
    "wr_solve",
    "wr_wheel_forces",
    "wr_wheel_slopes",
]

# -- layout of the parameter array ---------------------------------------------------


class WRPrm(Layout):
    """The rows of the Wong-Reece parameter array (:func:`wr_params` fills them)."""

    R = 0  # wheel radius R [m]
    B = 1  # wheel width b [m]
    N = 2  # sinkage exponent n [-]
    KEQ = 3  # k_eq = k_c / b + k_phi [N/m^(n+2)]
    KRN = 4  # k_eq R^n [N/m^2]: the stress scale
    C = 5  # cohesion c [Pa]
    TANPHI = 6  # tan(phi) [-]
    K = 7  # longitudinal shear modulus K [m]
    A0 = 8  # a0 of theta_m = (a0 + a1 s) theta1 [-]
    A1 = 9  # a1 [-]
    LAMBDA = 10  # rear ratio lambda, theta2 = -lambda theta1 [-]
    KY = 11  # lateral shear modulus K_y [m]
    Q = 12  # exponent q of the quadrature's power map [-]
    TOL = 13  # relative tolerance of the sinkage solve |W - Fn| <= tol Fn [-]
    MAXIT = 14  # iteration cap of the sinkage solve [-]


# Flat names of the rows (the same integers), for callers that index by constant.
WR_R = WRPrm.R
WR_B = WRPrm.B
WR_N = WRPrm.N
WR_KEQ = WRPrm.KEQ
WR_KRN = WRPrm.KRN
WR_C = WRPrm.C
WR_TANPHI = WRPrm.TANPHI
WR_K = WRPrm.K
WR_A0 = WRPrm.A0
WR_A1 = WRPrm.A1
WR_LAMBDA = WRPrm.LAMBDA
WR_KY = WRPrm.KY
WR_Q = WRPrm.Q
WR_TOL = WRPrm.TOL
WR_MAXIT = WRPrm.MAXIT
WR_SIZE = len(WRPrm)  #: length of the array

#: Gauss-Legendre nodes per interval (chosen by the convergence test, docs/wong-reece.md).
WR_NODES = 10
#: Default exponent of the power map u -> u^q.
WR_MAP_POWER = 3.0
#: In skid, each side of the shear reversal theta0 is integrated in one panel when it is
#: at most this many times the shear's layer there (K over the rate of |j|), else in
#: panels graded away from theta0; the other interval likewise toward theta_m when the
#: layer reaches it (docs/wong-reece.md).
LAYER_PANELS = 16.0

#: Loads at or below this [N] are out of contact (everything 0): a sinkage of about
#: 1e-15 m or less, below which the quadrature's angles underflow.
WR_FN_FLOOR = 1e-9

#: Solve status: converged to tolerance.
WR_STATUS_OK = 0
#: Solve status: the iteration cap was reached (the best iterate is returned).
WR_STATUS_NOT_CONVERGED = 1
#: Solve status: W(theta1 = pi/2) < Fn, the wheel sinks past its radius (z = R returned).
WR_STATUS_SUNK = 2

_HALF_PI = 0.5 * math.pi


def gauss_nodes(m: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Legendre nodes and weights on [0, 1] (``m`` of each).

    Parameters
    ----------
    m : int
        Node count, ``m >= 1``.

    Returns
    -------
    (ndarray, ndarray)
        Nodes u in (0, 1) [-] and weights summing to 1 [-].
    """
    x, w = np.polynomial.legendre.leggauss(int(m))
    return np.ascontiguousarray(0.5 * (x + 1.0)), np.ascontiguousarray(0.5 * w)


_GL_U, _GL_W = gauss_nodes(WR_NODES)


def wr_params(
    soil: Soil,
    wheel: Wheel,
    *,
    a0: float,
    a1: float,
    rear_ratio: float,
    K_y: float,
    tol: float,
    q: float = WR_MAP_POWER,
    maxit: int = 40,
) -> NDArray[np.float64]:
    """Build the flat parameter array of the kernels (no validation).

    The model's options have no defaults here: :class:`qprover.wong_reece.WongReece`
    holds them and validates them, and every caller (the library, the plant's wheel
    rows, the tests) builds its array through it or names each option.

    Parameters
    ----------
    soil : Soil
        Terrain; uses n [-], k_c [N/m^(n+1)], k_phi [N/m^(n+2)], c [Pa], phi [rad] and
        the shear modulus K [m].
    wheel : Wheel
        Radius R [m] and width b [m].
    a0, a1 : float
        Coefficients of ``theta_m = (a0 + a1 s) theta1`` [-].
    rear_ratio : float
        lambda of ``theta2 = -lambda theta1`` [-].
    K_y : float
        Lateral shear modulus [m].
    tol : float
        Relative tolerance of the sinkage solve [-].
    q : float
        Exponent of the quadrature's power map [-].
    maxit : int
        Iteration cap of the sinkage solve.

    Returns
    -------
    ndarray
        ``(WR_SIZE,)`` float64, laid out by :class:`WRPrm`.
    """
    R, b, n = wheel.radius, wheel.width, soil.n
    k_eq = soil.k_c / b + soil.k_phi
    return WRPrm.pack(
        r=R, b=b, n=n, keq=k_eq, krn=k_eq * R**n, c=soil.c, tanphi=math.tan(soil.phi),
        k=soil.K, a0=a0, a1=a1, **{"lambda": rear_ratio}, ky=K_y, q=q, tol=tol,
        maxit=maxit,
    )


@jit
def _shear(
    sig: float, dsig: float, g: float, th1: float, s1: float, c1: float, th: float,
    sth: float, cth: float, rho: float, locked: bool, R: float, c: float, t: float,
    K: float,
) -> tuple[float, float]:
    """Shear stress tau [Pa] at theta = g theta1 and d tau / d theta1 [Pa/rad].

    ``j = R [(theta1 - theta) - rho (sin theta1 - sin theta)]`` with ``rho = v/(R w)``
    (``1 - s`` driving, ``1/(1 + s)`` skidding); ``tau = sign(j) (c + sigma tan phi)
    (1 - exp(-|j|/K))``; a locked wheel (``rho`` infinite) has the saturated
    ``tau = -(c + sigma tan phi)``.
    """
    cap = c + sig * t
    if locked:
        return -cap, -t * dsig
    j = R * ((th1 - th) - rho * (s1 - sth))
    dj = R * ((1.0 - g) - rho * (c1 - g * cth))
    e = math.exp(-abs(j) / K)
    frac = 1.0 - e
    if j < 0.0:
        frac = -frac
    return cap * frac, t * dsig * frac + cap * e * dj / K


@jit
def _shear_reversal(th1: float, th2: float, rho: float, s1: float, c1: float) -> float:
    """The angle theta0 in (theta2, theta1) where j changes sign (skid, rho cos theta1 < 1).

    With ``d = theta1 - theta``, ``f(d) = d - rho (sin theta1 - sin(theta1 - d))`` rises
    from 0 (slope ``1 - rho cos theta1 > 0``) to its maximum at
    ``d* = theta1 - arccos(1/rho)`` and then falls; its root beyond ``d*`` is found by
    Newton's method kept inside a shrinking bracket. Returns ``th2`` - 1 when j does
    not change sign inside the contact.
    """
    lo = th1 - math.acos(1.0 / rho)
    hi = th1 - th2
    if hi - (rho * (s1 - math.sin(th1 - hi))) >= 0.0:
        return th2 - 1.0
    d = hi
    for _ in range(60):
        f = d - rho * (s1 - math.sin(th1 - d))
        if f > 0.0:
            lo = d
        else:
            hi = d
        fp = 1.0 - rho * math.cos(th1 - d)
        nd = d - f / fp if fp < 0.0 else 0.5 * (lo + hi)
        if not (lo < nd < hi):
            nd = 0.5 * (lo + hi)
        if abs(nd - d) <= 1e-15 * th1 or hi - lo <= 1e-15 * th1:
            d = nd
            break
        d = nd
    return th1 - d


#: The six sums of an interval the node does not touch.
_NO_SUMS = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@jit
def _node_sums(
    h: float, sig: float, dsig: float, cap: float, g: float, th: float, sn: float,
    cs: float, th1: float, s1: float, c1: float, rho: float, locked: bool, R: float,
    c: float, t: float, K: float,
) -> tuple[float, float, float, float, float, float]:
    """One interval's node (weight ``h``, angle ``th = theta1 g``, its sine and cosine):
    its terms of W, dW/dtheta1, H, R_s, T and Fy."""
    tau, dtau = _shear(sig, dsig, g, th1, s1, c1, th, sn, cs, rho, locked, R, c, t, K)
    return (h * (sig * cs + tau * sn),
            h * (dsig * cs - sig * sn * g + dtau * sn + tau * cs * g),
            h * tau * cs, h * sig * sn, h * tau, h * cap)


@jit
def _node(
    u: float, wt: float, do_front: bool, do_rear: bool, th1: float, s1: float, c1: float,
    fk: float, rk: float, lam: float, q: float, n: float, krn: float, c: float, t: float,
    K: float, R: float, rho: float, locked: bool,
) -> tuple[float, float, float, float, float, float]:
    """Contributions of the quadrature node u (weight wt) to the six sums (W, dW, H, R_s,
    T, Fy) of the front interval, the rear interval or both (which share sigma)."""
    v = u**q
    dv = wt * q * v / u  # weight times dv/du
    # front angle theta_f = theta1 - 2B, A = theta1 - B (half-angle identities)
    B = 0.5 * th1 * fk * v
    sB = math.sin(B)
    cB = math.cos(B)
    sA = s1 * cB - c1 * sB
    cA = c1 * cB + s1 * sB
    sf = sA * cB - cA * sB
    cf = cA * cB + sA * sB
    D = 2.0 * sA * sB  # cos(theta_f) - cos(theta1) >= 0
    gf = 1.0 - fk * v
    if D > 0.0 and th1 * sA > 0.0:
        sig = krn * math.exp(n * math.log(D))
        bsb = B / sB if B > 1e-8 else 1.0
        ratio = cA / sA + bsb * sf / (th1 * sA)  # (sin th1 - g sin th_f) / D
        dsig = n * sig * ratio
    else:
        sig = 0.0
        dsig = 0.0
    cap = c + sig * t
    front = _NO_SUMS
    hf = fk * dv
    if do_front and hf > 0.0:
        front = _node_sums(hf, sig, dsig, cap, gf, th1 * gf, sf, cf, th1, s1, c1, rho,
                           locked, R, c, t, K)
    # rear interval: the same sigma as the front node (linear map of the law)
    rear = _NO_SUMS
    hr = rk * dv
    if do_rear and hr > 0.0:
        gr = -lam + rk * v
        thr = th1 * gr
        rear = _node_sums(hr, sig, dsig, cap, gr, thr, math.sin(thr), math.cos(thr), th1,
                          s1, c1, rho, locked, R, c, t, K)
    return (front[0] + rear[0], front[1] + rear[1], front[2] + rear[2],
            front[3] + rear[3], front[4] + rear[4], front[5] + rear[5])


@jit
def _panel(
    sums: tuple[float, float, float, float, float, float], lo: float, hi: float,
    do_front: bool, do_rear: bool, us: NDArray[np.float64], ws: NDArray[np.float64],
    th1: float, s1: float, c1: float, fk: float, rk: float, lam: float, q: float,
    n: float, krn: float, c: float, t: float, K: float, R: float, rho: float, locked: bool,
) -> tuple[float, float, float, float, float, float]:
    """``sums`` plus the Gauss-Legendre rule on ``[lo, hi]`` of the mapped variable u,
    for the front interval, the rear interval or both (:func:`_node`)."""
    W, dW, H, Rs, T, Fy = sums
    for i in range(us.shape[0]):
        a = _node(lo + (hi - lo) * us[i], (hi - lo) * ws[i], do_front, do_rear, th1, s1, c1,
                  fk, rk, lam, q, n, krn, c, t, K, R, rho, locked)
        W += a[0]
        dW += a[1]
        H += a[2]
        Rs += a[3]
        T += a[4]
        Fy += a[5]
    return W, dW, H, Rs, T, Fy


@jit
def _graded(
    sums: tuple[float, float, float, float, float, float], lo: float, hi: float,
    toward_hi: bool, du: float, front: bool, us: NDArray[np.float64], ws: NDArray[np.float64],
    th1: float, s1: float, c1: float, fk: float, rk: float, lam: float, q: float,
    n: float, krn: float, c: float, t: float, K: float, R: float, rho: float, locked: bool,
) -> tuple[float, float, float, float, float, float]:
    """``sums`` plus the rule on ``[lo, hi]`` for one interval (front or rear): one panel
    when the interval is at most :data:`LAYER_PANELS` times ``du`` (the shear's layer at
    the end ``hi`` if ``toward_hi``, else at ``lo``), else panels 2 du, 4 du, ... wide
    from that end, the last one to the other end (no sliver narrower than the panel
    before it)."""
    if hi - lo <= LAYER_PANELS * du:
        return _panel(sums, lo, hi, front, not front, us, ws, th1, s1, c1, fk, rk, lam, q, n,
                      krn, c, t, K, R, rho, locked)
    w = 0.0
    step = 2.0 * du
    while w < hi - lo:
        w1 = min(w + step, hi - lo)
        if w1 > hi - lo - step:  # do not leave a sliver
            w1 = hi - lo
        a, b = (hi - w1, hi - w) if toward_hi else (lo + w, lo + w1)
        sums = _panel(sums, a, b, front, not front, us, ws, th1, s1, c1, fk, rk, lam, q, n,
                      krn, c, t, K, R, rho, locked)
        w = w1
        step *= 2.0
    return sums


@jit
def wr_integrals(
    s: float, th1: float, p: NDArray[np.float64], us: NDArray[np.float64],
    ws: NDArray[np.float64],
) -> tuple[float, float, float, float, float, float, float, float]:
    """The contact integrals at slip s and entry angle theta1 (one quadrature pass).

    Parameters
    ----------
    s : float
        Slip [-] in [-1, 1]: ``(R w - v)/(R w)`` driving (s >= 0), ``R w / v - 1``
        skidding (s < 0), -1 for a locked wheel.
    th1 : float
        Entry angle theta1 [rad] in (0, pi/2].
    p : ndarray
        Parameter array (:func:`wr_params`).
    us, ws : ndarray
        Gauss-Legendre nodes and weights on [0, 1] (:func:`gauss_nodes`).

    Returns
    -------
    tuple of float
        ``(W [N], dW/dtheta1 [N/rad], DP [N], T [N m], H [N], R_s [N], Fy_max [N],
        theta_m [rad])``: vertical force, its slope, drawbar pull ``H - R_s``, torque,
        thrust ``R b int tau cos``, soil resistance ``R b int sigma sin``, lateral
        capacity ``R b int (c + sigma tan phi)``, angle of the largest normal stress.
    """
    R = p[WR_R]
    n = p[WR_N]
    krn = p[WR_KRN]
    c = p[WR_C]
    t = p[WR_TANPHI]
    K = p[WR_K]
    lam = p[WR_LAMBDA]
    q = p[WR_Q]
    kappa = p[WR_A0] + p[WR_A1] * s
    if kappa < 0.0:
        kappa = 0.0
    elif kappa > 1.0:
        kappa = 1.0
    locked = False
    if s >= 0.0:
        rho = 1.0 - s
    elif s > -1.0 + 1e-12:
        rho = 1.0 / (1.0 + s)
    else:
        rho = 0.0
        locked = True
    s1 = math.sin(th1)
    c1 = math.cos(th1)
    fk = 1.0 - kappa
    rk = kappa + lam
    # Skid with rho cos(theta1) < 1: j changes sign at theta0 inside the contact and
    # tau (C1 there, not C2) is integrated on both sides of it (u0 splits the interval).
    u0f = 2.0
    u0r = 2.0
    du0 = 1.0  # the shear's layer at theta0, in u of the interval holding theta0
    dend = 1.0  # theta0's distance plus its layer, in u of the other interval at theta_m
    if not locked and rho * c1 < 1.0 and rho > 1.0:
        th0 = _shear_reversal(th1, -lam * th1, rho, s1, c1)
        if th0 > -lam * th1:
            # |j| grows from 0 at theta0 at the rate R |rho cos theta0 - 1| [m/rad]: tau
            # mobilises within K / that rate of theta0 on either side.
            dth = K / (R * abs(rho * math.cos(th0) - 1.0) + 1e-300)
            thm = kappa * th1
            if th0 >= thm:
                u0f = ((1.0 - th0 / th1) / fk) ** (1.0 / q)
                du0 = dth / (th1 * fk * q * u0f ** (q - 1.0) + 1e-300)
                dend = (th0 - thm + dth) / (th1 * rk * q + 1e-300)
            else:
                u0r = ((th0 / th1 + lam) / rk) ** (1.0 / q)
                du0 = dth / (th1 * rk * q * u0r ** (q - 1.0) + 1e-300)
                dend = (thm - th0 + dth) / (th1 * fk * q + 1e-300)
    if u0f > 1.0 and u0r > 1.0:  # one sigma per node for both intervals
        sums = _panel(_NO_SUMS, 0.0, 1.0, True, True, us, ws, th1, s1, c1, fk, rk, lam, q,
                      n, krn, c, t, K, R, rho, locked)
    else:
        sums = _NO_SUMS
        for part in range(4):
            front = part < 2
            u0 = u0f if front else u0r
            if u0 > 1.0:  # theta0 is in the other interval: grade toward theta_m (u = 1)
                if part % 2 == 1:
                    continue
                sums = _graded(sums, 0.0, 1.0, True, dend, front, us, ws, th1, s1, c1, fk,
                               rk, lam, q, n, krn, c, t, K, R, rho, locked)
            elif part % 2 == 0:  # [0, u0]: grade toward u0
                sums = _graded(sums, 0.0, u0, True, du0, front, us, ws, th1, s1, c1, fk,
                               rk, lam, q, n, krn, c, t, K, R, rho, locked)
            else:  # [u0, 1]: grade away from u0
                sums = _graded(sums, u0, 1.0, False, du0, front, us, ws, th1, s1, c1, fk,
                               rk, lam, q, n, krn, c, t, K, R, rho, locked)
    W, dW, H, Rs, T, Fy = sums
    Rb = R * p[WR_B] * th1
    W *= Rb
    H *= Rb
    Rs *= Rb
    Fy *= Rb
    dW = W / th1 + Rb * dW
    T *= R * Rb
    return W, dW, H - Rs, T, H, Rs, Fy, kappa * th1


@jit
def _initial_angle(Fn: float, p: NDArray[np.float64]) -> float:
    """Cold start: theta1 from the flat-plate estimate.

    ``Fn = (3 - n)/3 b k_eq sqrt(2R) z^(n + 1/2)`` (the paper's Eq. 2 with ``k_eq``).
    """
    R = p[WR_R]
    n = p[WR_N]
    f = max(3.0 - n, 0.5) / 3.0 * p[WR_B] * p[WR_KEQ] * math.sqrt(2.0 * R)
    z = (Fn / f) ** (1.0 / (n + 0.5))
    if z >= R:
        return _HALF_PI
    return math.acos(1.0 - z / R)


@jit
def wr_solve(
    s: float, Fn: float, th_guess: float, p: NDArray[np.float64], us: NDArray[np.float64],
    ws: NDArray[np.float64],
) -> tuple[float, float, float, float, float, float, float, float, float, int, int]:
    """Solve W(theta1) = Fn for the entry angle and return the forces there.

    Newton's method on theta1 with the analytic slope, inside a bracket that starts as
    [0, pi/2] and shrinks with every evaluation; a step that leaves the bracket is
    replaced by bisection (the end pi/2 is tried once, to detect a wheel that sinks
    past its radius). Stops when ``|W - Fn| <= tol Fn``; the forces returned are those
    of the last evaluation, so W is consistent with them.

    Parameters
    ----------
    s : float
        Slip [-] in [-1, 1].
    Fn : float
        Normal load [N], >= 0 (``<= WR_FN_FLOOR``: out of contact, everything 0).
    th_guess : float
        Warm start theta1 [rad]; <= 0 or NaN for a cold start.
    p, us, ws : ndarray
        Parameter array, quadrature nodes and weights.

    Returns
    -------
    tuple
        ``(theta1 [rad], W [N], DP [N], T [N m], H [N], R_s [N], Fy_max [N],
        theta_m [rad], dW/dtheta1 [N/rad], iterations, status)``.
    """
    if not Fn > WR_FN_FLOOR:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, WR_STATUS_OK
    tol = p[WR_TOL] * Fn
    maxit = int(p[WR_MAXIT])
    th = th_guess
    if not (th > 0.0):
        th = _initial_angle(Fn, p)
    elif th > _HALF_PI:
        th = _HALF_PI
    lo = 0.0
    hi = _HALF_PI
    tried_hi = False
    W = dW = DP = T = H = Rs = Fy = thm = 0.0
    it = 0
    status = WR_STATUS_NOT_CONVERGED
    while it < maxit:
        it += 1
        W, dW, DP, T, H, Rs, Fy, thm = wr_integrals(s, th, p, us, ws)
        F = W - Fn
        if abs(F) <= tol:
            status = WR_STATUS_OK
            break
        if th >= _HALF_PI:
            tried_hi = True
        if F < 0.0:
            lo = th
            if tried_hi and th >= _HALF_PI:
                status = WR_STATUS_SUNK
                break
        else:
            hi = th
        nxt = th - F / dW if dW > 0.0 else -1.0
        if not (lo < nxt < hi):
            if hi >= _HALF_PI and not tried_hi and nxt >= hi:
                nxt = _HALF_PI
            else:
                nxt = 0.5 * (lo + hi)
        if hi - lo <= 4e-16 * hi:
            break
        th = nxt
    return th, W, DP, T, H, Rs, Fy, thm, dW, it, status


@jit
def _entry_angle_guess(z_guess: float, R: float) -> float:
    """The warm start of :func:`wr_solve` from a previous sinkage z_guess [m]: theta1 =
    arccos(1 - z/R) [rad] (pi/2 past the axle), or -1 (a cold start) if z_guess <= 0."""
    if not z_guess > 0.0:
        return -1.0
    x = 1.0 - z_guess / R
    return math.acos(x) if x > 0.0 else _HALF_PI


@jit
def wr_wheel_forces(
    s: float, Fn: float, z_guess: float, p: NDArray[np.float64]
) -> tuple[float, float, float, float, float, float, int]:
    """The plant's entry point: sinkage and forces of one wheel, warm-started.

    Parameters
    ----------
    s : float
        Slip [-] in [-1, 1] (the plant's slip rate).
    Fn : float
        Normal load [N] (<= 0: out of contact, everything 0).
    z_guess : float
        Previous sinkage [m] as the warm start (<= 0: cold start).
    p : ndarray
        Parameter array (:func:`wr_params`); the plant should use a tolerance near
        1e-8 (``WR_TOL``).

    Returns
    -------
    tuple
        ``(z [m], DP [N], T [N m], W [N], R_s [N], Fy_max [N], status)``: sinkage,
        drawbar pull, torque, the vertical force reached (the check of W = Fn), the
        soil resistance part of DP (``DP = H - R_s``), the lateral capacity and the
        solve status (``WR_STATUS_*``). Uses ``WR_NODES`` nodes per interval.
    """
    R = p[WR_R]
    th, W, DP, T, _H, Rs, Fy, _thm, _dW, _it, status = wr_solve(
        s, Fn, _entry_angle_guess(z_guess, R), p, _GL_U, _GL_W)
    return R * (1.0 - math.cos(th)), DP, T, W, Rs, Fy, status


#: Slip step [-] of :func:`wr_wheel_slopes`' one-sided differences.
WR_SLIP_STEP = 1e-4


@jit
def wr_wheel_slopes(
    s: float, Fn: float, z_guess: float, p: NDArray[np.float64]
) -> tuple[float, float, float, float, float, float, float]:
    """The plant's wheel: :func:`wr_wheel_forces` and the slopes its implicit step needs.

    Returns ``(z [m], H [N], R_s [N], T [N m], dT/ds [N m], dH/ds [N], Fy_max [N])``:
    the sinkage, the thrust ``H = DP + R_s``, the soil resistance, the torque, the
    partial slopes of T and H in s at the solved sinkage (one more quadrature pass at
    ``s +- WR_SLIP_STEP``, one-sided) and the lateral capacity. The slopes hold the
    sinkage fixed: they serve as the Jacobian of a linearly implicit step, where an
    approximate Jacobian keeps the step consistent.
    """
    R = p[WR_R]
    th, _W, _DP, T, H, Rs, Fy, _thm, _dW, _it, _st = wr_solve(
        s, Fn, _entry_angle_guess(z_guess, R), p, _GL_U, _GL_W)
    z = R * (1.0 - math.cos(th))
    if not Fn > WR_FN_FLOOR:
        return z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    ds = WR_SLIP_STEP if s <= 1.0 - WR_SLIP_STEP else -WR_SLIP_STEP
    _W2, _dW2, _DP2, T2, H2, _Rs2, _Fy2, _thm2 = wr_integrals(s + ds, th, p, _GL_U, _GL_W)
    return z, H, Rs, T, (T2 - T) / ds, (H2 - H) / ds, Fy


@jit
def wr_lateral_force(d_l: float, fy_max: float, K_y: float) -> float:
    """Lateral force [N] of a contact with lateral patch displacement d_l [m].

    ``F_y = -sign(d_l) Fy_max (1 - exp(-|d_l| / K_y))``: the Wong-Reece lateral capacity
    ``Fy_max = R b int (c + sigma tan phi) dtheta`` [N] mobilised by the displacement
    state the plant already carries (Ishigami et al. 2007's lateral shear law with the
    residence-time displacement replaced by a relaxing state, ``docs/wong-reece.md``).
    """
    return lateral_force(d_l, fy_max, K_y)  # Eq. 6's law with the Wong-Reece capacity
