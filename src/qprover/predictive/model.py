"""The prediction model of the predictive stacks: the planar rover with its force envelope.

The state is ``x = (X, Y, psi, u, w, r, q_1 .. q_4, W_R, W_L)``: the pose of G in the
world frame [m, m, rad], the body-frame velocity [m/s, m/s] and yaw rate [rad/s], the
four lateral patch displacements in units of the lateral shear modulus, ``q_i = d_l,i /
d_ls`` [-] (the traction layer's estimate, ``docs/control.md``; scaled so that every
state is of order one), and the rim speeds ``W = R omega`` [m/s] of the right wheels
(1, 2) and of the left wheels (3, 4). The input is the drawbar pull DP* [N] asked of
each right wheel and of each left wheel (``u = (DP*_R, DP*_L)``): on the paper's uniform
soil the two wheels of a side share their speed, their slip and their bounds, and the
neutral allocation gives them the same pull.

One model step of length ``h`` is ``n_sub`` sub-steps of the plant's scheme
(``planar_sim.wheel_kernel``), with the slip servo replaced by an ideal, torque-limited
servo on the rim speed:

* the target slip of a side is the one that gives its traction, ``s* = F_t^-1(DP* +
  sigma R_r)`` (Eq. 5 inverted, :func:`~qprover.physics.invert_shear_fraction`), capped
  at ``s_max``, and its target rim speed ``W*`` follows from the corrected Eq. 1;
* the rim speed approaches ``W*`` with the time constant ``tau`` of the servo,
  ``dW = (W* - W) h / (tau + h)``, when the torque this needs in the plant's linearly
  implicit step, ``R F_t(s) + (J / (R h) + R dF_t/dW) dW``, is within the motor limit,
  and otherwise spins at the limit, ``J dW/dt = R (+-T_max - R F_t(s))`` (linearly
  implicit, as in the plant). The two branches meet at the limit: the step is
  continuous, so its forward-difference Jacobians stay finite there. So a wheel asked
  for a high slip takes time to spin up (about 0.5 s from rolling to s = 0.9 at 1.7 m/s
  on the paper's rover): the lag that the MPC must see;
* the traction is that of the actual slip, ``DP = F_t(s(W, v_x)) - sigma R_r``;
* each patch displacement relaxes as in the plant (:func:`~qprover.physics.relax_lateral`
  with the rolling speed ``max(|W|, |v_x|)``, plastic limit ``d_max``) and its lateral
  force is Eq. 6 corrected (:func:`~qprover.physics.lateral_force`): a wheel that spins
  fast relaxes fast and loses its lateral force;
* the body velocity is advanced by the resultant (``u' = F_X / m + r w``,
  ``w' = F_Y / m - r u``, ``I_z r' = M``), then the pose with the new velocity.

Everything here is a compiled kernel (:func:`qprover.compiled.jit`); the Jacobians of a
step are forward differences (:func:`step_jacobians`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..compiled import Layout, jit
from ..physics import (
    invert_shear_fraction,
    janosi_traction,
    lateral_force,
    relax_lateral,
    slip_partials,
)

__all__ = [
    "EPS_U",
    "EPS_X",
    "NU",
    "NX",
    "ModelPrm",
    "model_step",
    "pack_prm",
    "rim_for_slip",
    "rollout",
    "step_jacobians",
    "target_slip",
    "wheel_slips",
]

Array = NDArray[np.float64]

class ModelPrm(Layout):
    """Rows of the model's constant array ``prm`` (:func:`pack_prm`)."""

    M = 0  # total mass [kg]
    IZ = 1  # yaw inertia [kg m^2]
    R_R = 2  # rolling resistance [N]
    F_M = 3  # maximum shear force [N]
    L_OVER_K = 4  # l / K [-]
    L = 5  # relaxation length [m]
    MU_FN = 6  # mu_ls F_n [N]
    D_LS = 7  # lateral shear modulus [m]
    D_MAX = 8  # plastic limit of d_l [m]
    S_MAX = 9  # slip cap [-]
    FLOOR = 10  # slip denominator floor [m/s]
    RADIUS = 11  # wheel radius [m]
    J = 12  # wheel spin inertia [kg m^2]
    T_MAX = 13  # motor torque limit [N m]
    TAU = 14  # time constant of the ideal slip servo [s]
    B = 15  # half track [m]


def pack_prm(*, m: float, iz: float, r_r: float, f_m: float, l_over_k: float, L: float,
             mu_fn: float, d_ls: float, d_max: float, s_max: float, floor: float,
             radius: float, J: float, t_max: float, tau: float, b: float) -> Array:
    """The constant array of the model kernels (SI units, see :class:`ModelPrm`)."""
    return ModelPrm.pack(m=m, iz=iz, r_r=r_r, f_m=f_m, l_over_k=l_over_k, l=L, mu_fn=mu_fn,
                         d_ls=d_ls, d_max=d_max, s_max=s_max, floor=floor, radius=radius,
                         j=J, t_max=t_max, tau=tau, b=b)


#: State and input sizes.
NX = 12
NU = 2
#: Indices in the state.
IX_X, IX_Y, IX_PSI, IX_U, IX_W, IX_R = 0, 1, 2, 3, 4, 5
IX_Q = 6  # first of the four scaled patch displacements
IX_WR, IX_WL = 10, 11


@jit
def target_slip(prm: Array, dp: float, sigma: float) -> float:
    """The slip [-] whose traction gives the drawbar pull dp [N] (Eq. 5 inverted, capped)."""
    f_m = prm[ModelPrm.F_M]
    lk = prm[ModelPrm.L_OVER_K]
    s_max = prm[ModelPrm.S_MAX]
    ft = dp + sigma * prm[ModelPrm.R_R]
    f = abs(ft) / f_m
    x = invert_shear_fraction(min(f, 0.999999), lk)
    si = min(x / lk, s_max)
    return si if ft >= 0.0 else -si


@jit
def rim_for_slip(v: float, s: float, floor: float) -> float:
    """The rim speed W [m/s] at which a wheel at ground speed v [m/s] has slip s (the
    corrected Eq. 1 inverted; odd in (v, s))."""
    sg = 1.0
    if v < 0.0:
        sg = -1.0
        v = -v
        s = -s
    if s >= 0.0:
        w1 = v / (1.0 - s) if s < 1.0 else math.inf
        return sg * (w1 if w1 > floor else v + s * floor)
    return sg * (v + s * max(v, floor))


@jit
def wheel_slips(prm: Array, dp: Array, sigma: Array, s: Array) -> None:
    """Target slips ``s`` (2,) of the side pulls ``dp`` [N] (sides R, L; ``sigma`` (2,))."""
    for j in range(2):
        s[j] = target_slip(prm, dp[j], sigma[j])


@jit
def model_step(prm: Array, geo: Array, h: float, n_sub: int, x: Array, s_tgt: Array,
               sigma: Array, out: Array) -> None:
    """One model step of length h [s] from state ``x`` towards the side target slips
    ``s_tgt`` (:func:`wheel_slips`), into ``out`` (12,)."""
    m = prm[ModelPrm.M]
    iz = prm[ModelPrm.IZ]
    L = prm[ModelPrm.L]
    mu_fn = prm[ModelPrm.MU_FN]
    d_ls = prm[ModelPrm.D_LS]
    d_max = prm[ModelPrm.D_MAX]
    floor = prm[ModelPrm.FLOOR]
    R = prm[ModelPrm.RADIUS]
    J = prm[ModelPrm.J]
    t_max = prm[ModelPrm.T_MAX]
    tau = prm[ModelPrm.TAU]
    b = prm[ModelPrm.B]
    f_m = prm[ModelPrm.F_M]
    lk = prm[ModelPrm.L_OVER_K]
    rr = prm[ModelPrm.R_R]
    X = x[IX_X]
    Y = x[IX_Y]
    psi = x[IX_PSI]
    u = x[IX_U]
    w = x[IX_W]
    r = x[IX_R]
    q = np.empty(4)
    for i in range(4):
        q[i] = x[IX_Q + i]
    W = np.empty(2)
    W[0] = x[IX_WR]
    W[1] = x[IX_WL]
    dp = np.empty(2)
    hs = h / n_sub
    for _ in range(n_sub):
        for j in range(2):  # the sides: right (y = -b), left (y = +b)
            vx = u + r * b if j == 0 else u - r * b
            sj, dsd, _ = slip_partials(vx, W[j], floor)
            ft, dft = janosi_traction(sj, f_m, lk)
            k = dft * dsd  # dF_t/dW [N s/m]
            w_tgt = rim_for_slip(vx, s_tgt[j], floor)
            dw = (w_tgt - W[j]) * hs / (tau + hs)  # the ideal servo's step
            # The torque that makes the plant's linearly implicit step equal dw:
            # (J / R) dw / hs = g - R (F_t + k dw). With it the two branches meet at the
            # limit, so the step is continuous in the state and the input.
            g_req = R * ft + (J / (R * hs) + R * k) * dw
            if -t_max <= g_req <= t_max:
                W[j] += dw
            else:
                g = t_max if g_req > 0.0 else -t_max
                W[j] += hs * R * (g - R * ft) / (J + hs * R * R * k)
            s1, _, _ = slip_partials(vx, W[j], floor)
            ft1, _ = janosi_traction(s1, f_m, lk)
            dp[j] = ft1 - sigma[j] * rr
        fy = 0.0
        mz = 2.0 * b * (dp[0] - dp[1])
        for i in range(4):
            xi = geo[0, i]
            j = 0 if i < 2 else 1
            vxi = u + r * b if j == 0 else u - r * b
            vyi = w + r * xi
            aw = abs(W[j])
            avx = abs(vxi)
            v_roll = aw if aw > avx else avx
            d = relax_lateral(q[i] * d_ls, hs, vyi, v_roll, L, d_max)
            q[i] = d / d_ls
            fl = lateral_force(d, mu_fn, d_ls)
            fy += fl
            mz += xi * fl
        un = u + hs * (2.0 * (dp[0] + dp[1]) / m + r * w)
        wn = w + hs * (fy / m - r * u)
        r = r + hs * mz / iz
        u = un
        w = wn
        psi += hs * r
        c = math.cos(psi)
        sn = math.sin(psi)
        X += hs * (u * c - w * sn)
        Y += hs * (u * sn + w * c)
    out[IX_X] = X
    out[IX_Y] = Y
    out[IX_PSI] = psi
    out[IX_U] = u
    out[IX_W] = w
    out[IX_R] = r
    for i in range(4):
        out[IX_Q + i] = q[i]
    out[IX_WR] = W[0]
    out[IX_WL] = W[1]


@jit
def rollout(prm: Array, geo: Array, h: float, n_sub: int, x0: Array, dps: Array,
            sigma: Array, xs: Array) -> None:
    """The nominal trajectory: ``xs[0] = x0``, ``xs[k + 1] = step(xs[k], dps[k])`` for the
    (N, 2) side pulls ``dps`` [N]; ``xs`` is (N + 1, 12)."""
    s = np.empty(2)
    xs[0, :] = x0
    for k in range(dps.shape[0]):
        wheel_slips(prm, dps[k], sigma, s)
        model_step(prm, geo, h, n_sub, xs[k], s, sigma, xs[k + 1])


#: Forward-difference increments: per state and for DP [N].
EPS_X = np.array([1e-6, 1e-6, 1e-7, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
EPS_U = 1e-4


@jit
def step_jacobians(prm: Array, geo: Array, h: float, n_sub: int, x: Array, dp: Array,
                   sigma: Array, eps_x: Array, eps_u: float, fx: Array, A: Array,
                   B: Array) -> None:
    """The step at (x, dp) into ``fx`` and its Jacobians ``A`` (12, 12) and ``B`` (12, 2)
    by forward differences (a pull beyond the slip cap has no effect, as in the plant)."""
    s = np.empty(2)
    wheel_slips(prm, dp, sigma, s)
    model_step(prm, geo, h, n_sub, x, s, sigma, fx)
    xp = x.copy()
    tmp = np.empty(NX)
    for j in range(NX):
        if j == IX_X or j == IX_Y:  # the dynamics do not depend on the position
            for i in range(NX):
                A[i, j] = 1.0 if i == j else 0.0
            continue
        e = eps_x[j]
        xp[j] = x[j] + e
        model_step(prm, geo, h, n_sub, xp, s, sigma, tmp)
        for i in range(NX):
            A[i, j] = (tmp[i] - fx[i]) / e
        xp[j] = x[j]
    sp = s.copy()
    for j in range(NU):
        sp[j] = target_slip(prm, dp[j] + eps_u, sigma[j])
        model_step(prm, geo, h, n_sub, x, sp, sigma, tmp)
        for i in range(NX):
            B[i, j] = (tmp[i] - fx[i]) / eps_u
        sp[j] = s[j]
