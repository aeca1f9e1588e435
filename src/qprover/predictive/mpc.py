"""The receding-horizon QP of the predictive stacks: an LTV-MPC on one persistent OSQP
workspace, in a sparse or a condensed form.

At each solve, from the measured state ``x_0`` and a nominal input sequence ``ubar``
(the previous plan, shifted), the nominal trajectory ``xbar`` is rolled out on the
prediction model (:mod:`qprover.predictive.model`) and each step is linearised,
``dx_{k+1} = A_k dx_k + B_k du_k`` (:func:`linearise`). The QP in the deviations is

.. math::

    \\min \\sum_{k=1}^{N} f_k \\left(q_d e_{d,k}^2 + q_\\psi e_{\\psi,k}^2
    + q_v e_{v,k}^2 + q_s e_{s,k}^2\\right)
    + \\sum_{k=0}^{N-1} \\left(r_F \\lVert u_k \\rVert^2
    + r_\\Delta \\lVert u_k - u_{k-1} \\rVert^2\\right)

subject to the linearised dynamics, ``dx_0 = 0`` and ``lower - ubar_k <= du_k <=
upper - ubar_k`` (the traction layer's bounds on each side's pull, within what the slip
cap gives), with ``u_k = ubar_k + du_k`` and ``u_{-1}`` the pulls applied last. The
errors are linearised about the nominal: ``e_d = dbar + n . (dX, dY)`` (n the path's left
normal at the nominal foot point, dbar its signed distance), ``e_psi = wrap(psibar -
psi_path) + dpsi``, ``e_v = ubar + du - v*``, ``e_s = sbar - s* + t . (dX, dY)`` (the
lag along the path behind the reference point, t the tangent); ``f_k = 1`` except
``f_N`` (the terminal factor).

* **sparse** (:func:`fill_sparse`): the variables are ``(dx_0 .. dx_N, du_0 ..
  du_{N-1})`` and the dynamics are equality rows; the pattern is fixed
  (:class:`SparseStructure`).
* **condensed** (:func:`fill_condensed`): the states are eliminated, ``dx_k = S_k du``,
  and only the inputs remain, with box constraints; the Hessian is dense.

Either way the values are refreshed in place by compiled kernels and OSQP is updated and
warm-started (``docs/control.md`` gives the measured comparison).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..angles import wrap_angle
from ..compiled import jit, put
from ..trajectory.path_kernel import ProfileRow, project_local, speed_law
from .model import EPS_U, EPS_X, IX_PSI, IX_U, IX_X, IX_Y, NU, NX, step_jacobians

__all__ = [
    "DEFAULT_OSQP",
    "FORMULATIONS",
    "CondensedStructure",
    "SparseStructure",
    "fill_condensed",
    "fill_sparse",
    "linearise",
    "state_pattern",
]

Array = NDArray[np.float64]
IArray = NDArray[np.int64]

#: OSQP settings of the MPC workspace.
DEFAULT_OSQP: dict[str, Any] = {
    "eps_abs": 1e-3,  # 1e-4 gave the same closed loop with a p99 solve three times longer
    "eps_rel": 1e-3,
    "polishing": False,
    "scaling": 2,  # Ruiz passes; OSQP's 10 made the KKT update twice as long, no better
    "warm_starting": True,
    "adaptive_rho": True,
    "adaptive_rho_interval": 25,  # a fixed interval: OSQP's default (0) times the setup,
    "check_termination": 10,  # which makes the iterates depend on the machine's load
    "max_iter": 1000,
    "verbose": False,
}

#: The QP forms.
FORMULATIONS = ("condensed", "sparse")

#: Rows of ``wts`` in :func:`linearise`.
W_D, W_PSI, W_V, W_S, W_F, W_DU, W_TERM, W_PLAN, W_ALAT = range(9)
#: Number of cost outputs per node (e_d, e_psi, e_v, e_s).
N_OUT = 4


@jit
def linearise(
    prm: Array, geo: Array, h: float, n_sub: int, x0: Array, ubar: Array, sigma: Array,
    wts: Array, t0: float, s0: float, segs: Array, knots: Array, ends: Array, gl: Array,
    profile: Array, xs: Array, As: Array, Bs: Array, nodes: Array,
) -> int:
    """Roll out from ``x0`` with the nominal inputs ``ubar`` (N, 2), linearise each step
    (``As`` (N, 12, 12), ``Bs`` (N, 12, 2)) and project the nominal on the path.

    ``wts`` = (q_d, q_psi, q_v, q_s, r_F, r_Delta, terminal factor, speed planning flag,
    lateral acceleration limit [m/s^2]). ``nodes`` (N + 1, 9) receives per node the foot
    point's arc position, the signed distance, the path heading, the curvature, the speed
    reference, then the four errors (e_d, e_psi, e_v, e_s) of the nominal, e_s the
    along-track lag behind the reference point (foot point's arc position minus the
    reference's). Returns the number
    of projections that needed a grid scan.
    """
    N = ubar.shape[0]
    xs[0, :] = x0
    for k in range(N):
        step_jacobians(prm, geo, h, n_sub, xs[k], ubar[k], sigma, EPS_X, EPS_U, xs[k + 1],
                       As[k], Bs[k])
    s = s0
    scans = 0
    wb = profile[ProfileRow.WINDOW_BACK]
    wa = profile[ProfileRow.WINDOW_AHEAD]
    plan = wts[W_PLAN] > 0.5
    for k in range(N + 1):
        s, d, _, _, psi_p, kap, scanned = project_local(
            segs, knots, ends, gl, xs[k, IX_X], xs[k, IX_Y], s, s - wb, s + wa)
        if scanned:
            scans += 1
        v_ref, s_ref, _ = speed_law(profile, t0 + k * h)
        if plan and kap != 0.0:
            v_cap = math.sqrt(wts[W_ALAT] / abs(kap))
            if v_cap < v_ref:
                v_ref = v_cap
        e_psi = wrap_angle(xs[k, IX_PSI] - psi_p)
        put(nodes[k], 0, (s, d, psi_p, kap, v_ref, d, e_psi, xs[k, IX_U] - v_ref, s - s_ref))
    return scans


def state_pattern() -> tuple[IArray, IArray]:
    """The structural non-zeros (i, j) of A_k: X and Y enter only themselves, psi only
    the pose; the velocities, the patch displacements and the rim speeds enter every
    state."""
    rows: list[int] = []
    cols: list[int] = []
    for j in range(NX):
        if j in (IX_X, IX_Y):
            its = [j]
        elif j == IX_PSI:
            its = [IX_X, IX_Y, IX_PSI]
        else:
            its = list(range(NX))
        rows += its
        cols += [j] * len(its)
    return np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64)


def _csc(rows: IArray, cols: IArray, m: int, n: int) -> tuple[IArray, sp.csc_matrix]:
    """A CSC matrix of the pattern and the permutation from pattern order to its data."""
    ids = np.arange(1, rows.size + 1, dtype=float)
    mat = sp.coo_matrix((ids, (rows, cols)), shape=(m, n)).tocsc()
    mat.sort_indices()
    if mat.nnz != rows.size:
        raise AssertionError("duplicate entries in a QP pattern")
    return mat.data.astype(np.int64) - 1, mat


class _QPStructure:
    """The fixed part of a horizon QP: its sizes and the CSC patterns of P and A, with the
    permutations from a fill kernel's value order to OSQP's CSC data.

    Attributes
    ----------
    N : int
        Number of steps of the horizon.
    n, m : int
        Variables and constraint rows of the QP.
    off_u : int
        Index of the first input variable.
    P, A : scipy.sparse.csc_matrix
        The patterns (upper triangle of P).
    P_perm, A_perm : ndarray of int64
        Position in the CSC data of each value the fill kernel writes, in its order.
    nP, nA : int
        Stored entries of P and A.

    ``p_entries`` and ``a_entries`` are the (rows, columns) integer arrays of the
    entries of P and A, in the fill kernel's order.
    """

    form = ""

    def __init__(self, N: int, n: int, m: int, off_u: int, p_entries: tuple[Any, Any],
                 a_entries: tuple[Any, Any]) -> None:
        self.N = N
        self.n = n
        self.m = m
        self.off_u = off_u
        self.P_perm, self.P = _csc(*p_entries, n, n)
        self.A_perm, self.A = _csc(*a_entries, m, n)
        self.nP = self.P.nnz
        self.nA = self.A.nnz


class SparseStructure(_QPStructure):
    """The fixed sparsity of the sparse horizon QP and the maps from the kernel's value
    order (:func:`fill_sparse`) to OSQP's CSC data.

    Parameters
    ----------
    N : int
        Number of steps of the horizon.
    """

    form = "sparse"

    def __init__(self, N: int) -> None:
        n = (N + 1) * NX + N * NU
        off_u = (N + 1) * NX
        self.pi, self.pj = state_pattern()
        rows: list[int] = []
        cols: list[int] = []
        for k in range(1, N + 1):  # per node: XX, XY, YY, psi psi, u u
            X, Y = k * NX + IX_X, k * NX + IX_Y
            rows += [X, X, Y, k * NX + IX_PSI, k * NX + IX_U]
            cols += [X, Y, Y, k * NX + IX_PSI, k * NX + IX_U]
        for k in range(N):  # input diagonals
            for i in range(NU):
                rows.append(off_u + k * NU + i)
                cols.append(off_u + k * NU + i)
        for k in range(1, N):  # rate couplings (k - 1, k)
            for i in range(NU):
                rows.append(off_u + (k - 1) * NU + i)
                cols.append(off_u + k * NU + i)
        p_entries = (np.array(rows), np.array(cols))
        rows = list(range(NX))
        cols = list(range(NX))
        for k in range(N):
            base = (k + 1) * NX
            rows += [base + i for i in range(NX)]
            cols += [(k + 1) * NX + i for i in range(NX)]
            rows += [base + int(i) for i in self.pi]
            cols += [k * NX + int(j) for j in self.pj]
            for j in range(NU):
                rows += [base + i for i in range(NX)]
                cols += [off_u + k * NU + j] * NX
        for k in range(N):
            for i in range(NU):
                rows.append(off_u + k * NU + i)
                cols.append(off_u + k * NU + i)
        super().__init__(N, n, n, off_u, p_entries, (np.array(rows), np.array(cols)))


class CondensedStructure(_QPStructure):
    """The condensed horizon QP: the N * 2 input deviations, a dense Hessian (upper
    triangle, column by column: the order of :func:`fill_condensed`) and box rows
    (Parameters: as :class:`SparseStructure`).
    """

    form = "condensed"

    def __init__(self, N: int) -> None:
        n = N * NU
        rows = np.concatenate([np.arange(c + 1) for c in range(n)]).astype(np.int64)
        cols = np.concatenate([np.full(c + 1, c) for c in range(n)]).astype(np.int64)
        super().__init__(N, n, n, 0, (rows, cols), (np.arange(n), np.arange(n)))


@jit
def _input_terms(ubar: Array, dp_prev: Array, wts: Array, q: Array, off: int) -> None:
    """The gradient of the input terms (size and rate) at the nominal into ``q[off:]``."""
    N = ubar.shape[0]
    r_f = wts[W_F]
    r_du = wts[W_DU]
    for k in range(N):
        for i in range(NU):
            c = off + k * NU + i
            q[c] += 2.0 * r_f * ubar[k, i]
            prev = dp_prev[i] if k == 0 else ubar[k - 1, i]
            g = 2.0 * r_du * (ubar[k, i] - prev)
            q[c] += g
            if k > 0:
                q[c - NU] -= g


@jit
def _box(ubar: Array, lower: Array, upper: Array, lo: Array, hi: Array, off: int) -> None:
    N = ubar.shape[0]
    for k in range(N):
        for i in range(NU):
            lo[off + k * NU + i] = lower[i] - ubar[k, i]
            hi[off + k * NU + i] = upper[i] - ubar[k, i]


@jit
def fill_sparse(As: Array, Bs: Array, nodes: Array, ubar: Array, lower: Array, upper: Array,
                dp_prev: Array, wts: Array, pi: IArray, pj: IArray, Pv: Array, q: Array,
                Av: Array, lo: Array, hi: Array) -> None:
    """The sparse QP's values in the order of :class:`SparseStructure`."""
    N = ubar.shape[0]
    off = (N + 1) * NX
    a = NX  # dx_0 = 0: an identity block
    Av[:NX] = 1.0
    lo[: off] = 0.0
    hi[: off] = 0.0
    for k in range(N):
        Av[a:a + NX] = 1.0
        a += NX
        for e in range(pi.shape[0]):
            Av[a] = -As[k, pi[e], pj[e]]
            a += 1
        for j in range(NU):
            for i in range(NX):
                Av[a] = -Bs[k, i, j]
                a += 1
    Av[a:a + N * NU] = 1.0
    _box(ubar, lower, upper, lo, hi, off)
    q[:] = 0.0
    p = 0
    for k in range(1, N + 1):
        f = wts[W_TERM] if k == N else 1.0
        psi_p = nodes[k, 2]
        nX = -math.sin(psi_p)
        nY = math.cos(psi_p)
        cd = 2.0 * f * wts[W_D]
        cs = 2.0 * f * wts[W_S]
        Pv[p] = cd * nX * nX + cs * nY * nY
        Pv[p + 1] = cd * nX * nY - cs * nY * nX
        Pv[p + 2] = cd * nY * nY + cs * nX * nX
        Pv[p + 3] = 2.0 * f * wts[W_PSI]
        Pv[p + 4] = 2.0 * f * wts[W_V]
        p += 5
        q[k * NX + IX_X] = cd * nodes[k, 5] * nX + cs * nodes[k, 8] * nY
        q[k * NX + IX_Y] = cd * nodes[k, 5] * nY - cs * nodes[k, 8] * nX
        q[k * NX + IX_PSI] = 2.0 * f * wts[W_PSI] * nodes[k, 6]
        q[k * NX + IX_U] = 2.0 * f * wts[W_V] * nodes[k, 7]
    r_f = wts[W_F]
    r_du = wts[W_DU]
    for k in range(N):
        Pv[p:p + NU] = 2.0 * r_f + 2.0 * r_du + (2.0 * r_du if k < N - 1 else 0.0)
        p += NU
    n_rate = (N - 1) * NU
    Pv[p:p + n_rate] = -2.0 * r_du
    _input_terms(ubar, dp_prev, wts, q, off)


@jit
def fill_condensed(As: Array, Bs: Array, nodes: Array, ubar: Array, lower: Array,
                   upper: Array, dp_prev: Array, wts: Array, S: Array, G: Array, H: Array,
                   Pv: Array, q: Array, lo: Array, hi: Array) -> None:
    """The condensed QP: ``dx_k = S_k du`` (``S`` (12, 2N) work array), the cost rows
    ``G`` (4, 2N) and the dense Hessian ``H`` (2N, 2N) work array; ``Pv`` its upper
    triangle column by column (:class:`CondensedStructure`)."""
    N = ubar.shape[0]
    n = N * NU
    S[:, :] = 0.0
    H[:, :] = 0.0
    q[:] = 0.0
    tmp = np.empty((NX, n))
    for k in range(N):
        # S_{k+1} = A_k S_k + B_k E_k (only the first k blocks of S_k are non-zero).
        m = k * NU
        A = As[k]
        for i in range(NX):
            for c in range(m):
                acc = 0.0
                for j in range(NX):
                    acc += A[i, j] * S[j, c]
                tmp[i, c] = acc
        for i in range(NX):
            for c in range(m):
                S[i, c] = tmp[i, c]
            for j in range(NU):
                S[i, m + j] = Bs[k, i, j]
        m += NU
        kk = k + 1
        f = wts[W_TERM] if kk == N else 1.0
        psi_p = nodes[kk, 2]
        nX = -math.sin(psi_p)
        nY = math.cos(psi_p)
        for c in range(m):
            G[0, c] = nX * S[IX_X, c] + nY * S[IX_Y, c]
            G[1, c] = S[IX_PSI, c]
            G[2, c] = S[IX_U, c]
            G[3, c] = nY * S[IX_X, c] - nX * S[IX_Y, c]  # the tangent (cos, sin psi_p)
        for o in range(N_OUT):
            wo = 2.0 * f * wts[o]  # W_D, W_PSI, W_V, W_S are rows 0-3
            e0 = nodes[kk, 5 + o]
            for c in range(m):
                g = wo * G[o, c]
                q[c] += g * e0
                for r in range(c + 1):
                    H[r, c] += g * G[o, r]
    r_f = wts[W_F]
    r_du = wts[W_DU]
    for k in range(N):
        for i in range(NU):
            c = k * NU + i
            H[c, c] += 2.0 * r_f + 2.0 * r_du + (2.0 * r_du if k < N - 1 else 0.0)
            if k > 0:
                H[c - NU, c] -= 2.0 * r_du
    _input_terms(ubar, dp_prev, wts, q, 0)
    p = 0
    for c in range(n):
        for r in range(c + 1):
            Pv[p] = H[r, c]
            p += 1
    _box(ubar, lower, upper, lo, hi, 0)
