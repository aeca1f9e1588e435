"""The wheels of the plant: their own states and the wheel-soil law, for n wheels.

:class:`WheelSet` holds each wheel's spin rate and lateral patch displacement, the
per-wheel constants of its :class:`qprover.terramechanics.ContactPatch`, and advances
them one sub-step through the compiled :mod:`planar_sim.wheel_kernel`. The four-wheel
:class:`planar_sim.Simulator` and the one-wheel :class:`planar_sim.OneWheelSimulator`
both use it, so that both integrate the same law. Internal to ``planar_sim``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, overload

import numpy as np
from numpy.typing import NDArray

from qprover.physics import ROLL_GROUND, ROLL_MAX, ROLL_RIM
from qprover.physics.wong_reece import WRPrm
from qprover.terramechanics import ContactPatch, Soil, Wheel, WongReece

from .layout import (
    MODEL_BEKKER_JANOSI,
    WHEEL_CONST_COLUMNS,
    WheelConst,
    WheelPrm,
    WheelState,
)
from .wheel_kernel import advance_wheels

__all__ = [
    "RELAXATION_CODES",
    "STICK_FACTOR",
    "WONG_REECE_TOL",
    "RelaxationLaw",
    "WheelSet",
    "wong_reece_row",
]

#: Safety factor of the rolling-resistance stick law: in the stuck regime the
#: wheel-centre velocity shrinks by at least this factor per sub-step, never reverses.
STICK_FACTOR = 0.5

#: Rolling speed of the lateral relaxation law (the ``lateral_relaxation`` option).
RelaxationLaw = Literal["max", "rim", "ground"]
#: The kernel's code of each law (``prm``'s relaxation law entry).
RELAXATION_CODES = {"max": ROLL_MAX, "rim": ROLL_RIM, "ground": ROLL_GROUND}


class _StateRow:
    """One row of :attr:`WheelSet.st`, read as an attribute (a view, one value a wheel)."""

    def __init__(self, row: WheelState, doc: str) -> None:
        self.row = int(row)
        self.__doc__ = doc

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> _StateRow: ...
    @overload
    def __get__(self, obj: WheelSet, owner: type | None = None) -> NDArray[np.float64]: ...

    def __get__(self, obj: WheelSet | None,
                owner: type | None = None) -> NDArray[np.float64] | _StateRow:
        return self if obj is None else obj.st[self.row]


class WheelSet:
    """The wheels' own states (spin, patch displacement) and the wheel-soil law.

    :meth:`advance` evaluates one sub-step of every wheel from the body's velocity and
    writes the results to a scratch array; :meth:`commit` swaps it in once the caller
    has checked them. Used with four wheels by :class:`Simulator` and with one by
    :class:`OneWheelSimulator`, so that both integrate the same law. The arithmetic is
    the compiled :func:`planar_sim.wheel_kernel.advance_wheels`.

    Per wheel i, with the contact-point velocity (v_x, v_y) in the body frame, the rim
    speed ``R omega`` and the sub-step h:

    * Eq. 1 (corrected): ``s = (R omega - v_x) / max(|R omega|, |v_x|, floor)``,
      clipped to [-1, 1] (``qprover.terramechanics.slip_ratio``);
    * Eq. 5: ``F_t(s)`` and its slope ``dF_t/ds`` (evaluated together, one ``expm1``);
    * spin ``J domega/dt = Gamma - R F_t``, linearly implicit:
      ``d_omega = h (Gamma - R F_t) / (J + h R k)``, ``k = dF_t/ds ds/domega >= 0``; the
      traction applied to the body is the same linearised ``F_t + k d_omega``, clipped
      to ``+-F_tmax``;
    * Eqs. 3-4: ``DP = F_t + F_rr``, ``F_rr = -clip(F_t + m_s v_x / h, -R_r, R_r)``
      (rolling resistance as an implicit Coulomb stick law);
    * lateral: ``d_l <- (d_l + h v_y) / (1 + h V_roll / L)``, clipped to
      ``+-cap d_ls``, then Eq. 6 (corrected) ``F_l(d_l)``.

    Attributes
    ----------
    st : ndarray, shape (5, n)
        The current wheel states, rows omega [rad/s], d_l [m], and the traction F_t,
        drawbar pull DP and lateral force F_l [N] applied over the last sub-step.
    consts : ndarray, shape (n, 10)
        Each wheel's :meth:`constants` (set with :meth:`set_constants`).
    """

    __slots__ = ("L_fixed", "cap", "consts", "geo", "prm", "st", "st_n")

    def __init__(
        self,
        px: list[float],
        py: list[float],
        *,
        R: float,
        J: float,
        h: float,
        floor: float,
        m_stick: float,
        relax_law: int,
        L_fixed: float | None,
        cap: float,
        rim_limit: float,
        model: int = MODEL_BEKKER_JANOSI,
    ) -> None:
        n = len(px)
        self.geo = np.array([px, py], dtype=float)  # wheel positions, body frame [m]
        self.prm = WheelPrm.pack(h=h, r=R, j=J, floor=floor, c_stick=m_stick / h,
                                 relax_law=float(relax_law), rim_limit=rim_limit,
                                 model=float(model))
        self.L_fixed = L_fixed  # relaxation length [m], None: the contact length l
        self.cap = cap  # |d_l| <= cap * d_ls
        self.consts = np.zeros((n, WHEEL_CONST_COLUMNS))
        self.st = np.zeros((len(WheelState), n))
        self.st_n = np.zeros((len(WheelState), n))  # scratch

    omega = _StateRow(WheelState.OMEGA, "Spin rates [rad/s].")
    dl = _StateRow(WheelState.D_L, "Lateral patch displacements [m].")
    ft = _StateRow(WheelState.F_T, "Traction applied over the last sub-step [N].")
    fx = _StateRow(WheelState.DP, "Drawbar pull applied over the last sub-step [N].")
    fy = _StateRow(WheelState.F_L, "Lateral force applied over the last sub-step [N].")

    def reset(self, omega: Sequence[float], dl: Sequence[float]) -> None:
        self.st[:] = 0.0
        self.st_n[:] = 0.0
        self.st[WheelState.OMEGA] = omega
        self.st[WheelState.D_L] = dl

    def set_constants(self, i: int, c: tuple[float, ...]) -> None:
        """Give wheel i the constants ``c`` (a :meth:`constants` tuple)."""
        self.consts[i] = c

    @property
    def model(self) -> int:
        """The wheel-soil model code (``planar_sim.layout.MODEL_*``)."""
        return int(self.prm[WheelPrm.MODEL])

    def constants(self, p: ContactPatch, wong_reece: NDArray[np.float64] | None = None
                  ) -> tuple[float, ...]:
        """The per-(soil, load) constants :meth:`advance` unpacks for one wheel.

        The row of :class:`~planar_sim.layout.WheelConst`, with L the relaxation length
        (the contact length l unless fixed) and ``d_l max = cap d_ls``, then the soil's
        Wong-Reece parameters ``wong_reece`` (:func:`wong_reece_row`; zeros when None).
        """
        L = p.l if self.L_fixed is None else self.L_fixed
        head = WheelConst.pack(
            l_over_k=p.l_over_K, f_m=p.F_m, f_tmax=p.F_tmax, r_r=p.R_r, l=L,
            dl_max=self.cap * p.d_ls, mu_fn=p.mu_ls * p.Fn, d_ls=p.d_ls, z=p.z, fn=p.Fn,
            wr0=0.0,
        )[:WheelConst.WR0]
        tail = np.zeros(len(WRPrm)) if wong_reece is None else wong_reece
        return tuple(np.concatenate([head, tail]).tolist())

    def advance(
        self, u: float, w: float, r: float, gam: tuple[float, ...]
    ) -> tuple[float, float, float, str]:
        """One sub-step of every wheel; return (F_X, F_Y, M_z, problem).

        ``(u, w)`` is G's velocity in the body frame [m/s], ``r`` the yaw rate [rad/s],
        ``gam`` the motor torques [N m] (a tuple of floats). F_X, F_Y [N] and M_z [N m]
        are the resultant of the wheel forces on the body, in the body frame and about
        G. ``problem`` is empty, or says which wheel's rim speed left the bound (or
        became NaN).
        """
        FX, FY, MZ, bad = advance_wheels(
            self.consts, self.geo, self.prm, u, w, r, gam, self.st, self.st_n
        )
        if bad < 0:
            return FX, FY, MZ, ""
        rim = abs(self.prm[WheelPrm.R] * self.st_n[WheelState.OMEGA, bad])
        return FX, FY, MZ, f"wheel {bad + 1} rim speed |R omega| = {rim:.6g} m/s"

    def commit(self) -> None:
        """Swap the last :meth:`advance` results in as the current state."""
        self.st, self.st_n = self.st_n, self.st


#: Relative tolerance of the plant's Wong-Reece sinkage solve (warm-started each
#: sub-step; ``docs/simulator.md``).
WONG_REECE_TOL = 1e-8


def wong_reece_row(soil: Soil, wheel: Wheel) -> NDArray[np.float64]:
    """The Wong-Reece parameters of ``soil`` under ``wheel`` for a wheel's ``consts``
    row: those of :class:`qprover.terramechanics.WongReece` with its defaults (validated
    there) and the plant's sinkage tolerance :data:`WONG_REECE_TOL`."""
    return WongReece(soil, wheel, tol=WONG_REECE_TOL).params.copy()
