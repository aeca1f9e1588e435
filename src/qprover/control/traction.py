"""Model-based traction control (Section III-D): the controller's own contact model.

Three jobs, all with the controller's *estimated* soil (which need not be the terrain's),
at the Eq. 21 normal load ``F_n = (m_c + 4 m_r) g / 4``:

1. **Bounds on the drawbar pulls** for the allocator. The soil gives a raw traction
   ``|F_t| <= F_tmax`` (Eq. 5 at s = +-1) and the motor ``|F_t| <= torque_limit / R`` at
   steady state; the rolling resistance R_r (Eq. 4) opposes travel. So per wheel
   ``lower, upper = -+min(F_tmax, torque_limit / R) - sigma R_r``, where sigma in
   [-1, 1] is the side R_r acts on: in forward travel (``v_x,i >= sign_speed``,
   0.05 m/s by default) sigma = 1 and the bounds are the issue's ``-+F_tmax - R_r``; in
   reverse sigma = -1. Near rest, the resistance is static (the simulator's stick law:
   it opposes whatever pushes the wheel, up to R_r), so sigma blends from the travel
   direction to the direction of the last commanded drawbar pull::

       r = clip(v_x,i / sign_speed, -1, 1)
       sigma = r + (1 - |r|) clip(DP*_prev,i / static_band, -1, 1)

   (``static_band`` = 1 N). Without the second term a rover at rest would be asked for
   F_t* = DP* < R_r, which the static resistance absorbs, and would not start until the
   speed integrator had wound up. sigma is continuous in v_x and in DP*.
2. **Lateral force estimate** ``F_l_hat`` (Eq. 6, corrected), the lateral model run on
   the measured velocities. Each wheel keeps its own estimate of the patch's lateral
   displacement d_l [m] with the simulator's relaxation law (``docs/simulator.md``)::

       d(d_l)/dt = v_lat,i - max(|R omega_i|, |v_x,i|) / l * d_l

   ``v_lat,i = vy + r x_i`` and ``v_x,i = vx - r y_i`` are the wheel centre's body-frame
   velocity (r the yaw rate, (x_i, y_i) the wheel position, l the contact length): d_l
   grows with lateral sliding and relaxes as the wheel meets fresh soil, at the rim or
   the ground speed, whichever is larger (relaxing with |R omega| alone locks the
   stack: ``docs/theory.md``, *Known sensitivities of the closed loop*). It is
   integrated by backward (implicit) Euler at the control rate, unconditionally stable:
   ``d_l <- (d_l + dt v_lat) / (1 + dt max(|R omega|, |v_x|) / l)``, then held within
   the simulator's plastic limit ``|d_l| <= lateral_cap d_ls`` (default 5: beyond it
   Eq. 6 is within 0.7 % of saturation and the soil flows, so a long slide does not
   leave a displacement that takes seconds to unwind). Then
   ``F_l_hat,i = ContactPatch.lateral_force(d_l,i)``.
3. **Force to slip**: ``F_t* = DP* + sigma R_r`` (Eq. 3 with R_r opposing travel), then
   ``s* = slip_for_traction(F_t*)`` (Eq. 5 inverted), capped at ``|s*| <= s_max``. The
   inversion is read from a table of 1024 cubic Hermite pieces over [0, F_tmax] built
   once from the exact inverse and its slope (within 1e-9 of the exact inversion on
   every built-in soil, faster than the Newton iteration; tested). The
   default cap 0.9 is deliberate: asking a wheel for s = +-1 asks it to spin (or lock)
   without bound (Fig. 3); a cap of 0.99 made the model-based stack run away on every
   measured gain set (``docs/theory.md``, *Known sensitivities of the closed loop*).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..rebuild import Rebuilt
from ..terramechanics import SLIP_SPEED_FLOOR, ContactModel, ContactPatch, Soil
from ..validation import check_instance, check_range, four
from ..vehicle import VehicleParams
from . import kernels

__all__ = ["DEFAULT_SLIP_CAP", "SlipTable", "TractionControl"]

#: Default cap on the desired slip |s*| [-] (see the module docstring).
DEFAULT_SLIP_CAP = 0.9


class SlipTable:
    """Eq. 5 inverted, ``s(F_t)``, as a cubic Hermite table on [0, F_tmax] (odd in F_t).

    Knots hold the exact inverse (:meth:`ContactPatch.slip_for_traction`) and its slope
    ``1 / (dF_t/ds)``; beyond ``+-F_tmax`` the slip is ``+-1``, as the exact inverse.

    Parameters
    ----------
    patch : ContactPatch
        The contact to invert.
    pieces : int
        Number of Hermite pieces (default 1024).
    """

    __slots__ = ("_f_max", "_inv_h", "knots_ds", "knots_s")
    knots_s: NDArray[np.float64]  # slips at the knots
    knots_ds: NDArray[np.float64]  # ds/dF_t * h at the knots
    _f_max: float  # F_tmax [N]
    _inv_h: float  # 1 / knot spacing [1/N]

    def __init__(self, patch: ContactPatch, pieces: int = 1024) -> None:
        if pieces < 1:
            raise ParameterError(f"SlipTable.pieces = {pieces!r}: expected pieces >= 1")
        self.retabulate(patch, np.empty(pieces + 1), np.empty(pieces + 1))

    def retabulate(self, patch: ContactPatch, knots_s: NDArray[np.float64] | None = None,
                   knots_ds: NDArray[np.float64] | None = None) -> None:
        """Tabulate ``patch`` in place (an adaptive stack's rebuild): into the table's own
        knot arrays, or into ``knots_s`` and ``knots_ds`` (float64, of one length, at
        least 2), which the table then uses; the number of pieces is their length - 1."""
        ks = self.knots_s if knots_s is None else knots_s  # slips at the knots
        kds = self.knots_ds if knots_ds is None else knots_ds  # ds/dF_t * h at the knots
        if ks.shape != kds.shape or ks.ndim != 1 or ks.shape[0] < 2:
            raise ParameterError(f"SlipTable.retabulate: knots of shapes {ks.shape} and "
                                 f"{kds.shape}: expected two (pieces + 1,) arrays, pieces >= 1")
        h = patch.F_tmax / (ks.shape[0] - 1)  # knot spacing [N]
        kernels.slip_table_knots(patch.F_tmax, patch.F_m, patch.l_over_K, ks, kds)
        self._f_max = patch.F_tmax
        self._inv_h = 1.0 / h if h > 0.0 else 0.0
        self.knots_s, self.knots_ds = ks, kds

    def kernel_args(self) -> tuple[float, float, NDArray[np.float64], NDArray[np.float64]]:
        """``(F_tmax [N], 1 / knot spacing [1/N], knots_s, knots_ds)``: the table as
        :func:`~qprover.control.kernels.hermite_slip` and
        :func:`~qprover.control.kernels.slip_targets` take it."""
        return self._f_max, self._inv_h, self.knots_s, self.knots_ds

    def __call__(self, Ft: float) -> float:
        """Slip s in [-1, 1] with F_t(s) = Ft [N]; +-1 beyond +-F_tmax."""
        a = -Ft if Ft < 0.0 else Ft
        if a >= self._f_max:
            return 1.0 if Ft > 0.0 else (-1.0 if Ft < 0.0 else 0.0)
        v = kernels.hermite_slip(a, self._inv_h, self.knots_s, self.knots_ds)
        return v if Ft >= 0.0 else -v


class TractionControl(Rebuilt):
    """Bounds, lateral-force estimate and desired slips from the estimated soil.

    Parameters
    ----------
    vehicle : VehicleParams
        Geometry, wheel, load (Eq. 21) and torque limit.
    soil : Soil
        The controller's estimate of the soil.
    s_max : float
        Cap on the desired slip, ``0 < s_max <= 1`` (default 0.9; 1 is the literal
        inversion of Eq. 5, see the module docstring).
    rate_hz : float
        Control rate [Hz] of the lateral estimate's implicit update.
    sign_speed : float
        Speed [m/s] over which the sign of the wheel's travel ramps from -1 to 1.
    lateral_cap : float
        Plastic limit of the estimated patch displacement, ``|d_l| <= lateral_cap d_ls``
        (``math.inf`` disables it).
    static_band : float
        Drawbar pull [N] over which the static rolling resistance at rest changes side.

    Attributes
    ----------
    patch : ContactPatch
        The estimated contact at the Eq. 21 load (R_r, F_tmax, l, ...).
    force_cap : float
        ``min(F_tmax, torque_limit / R)`` [N], the largest raw traction a wheel gets.
    d_l, F_l : ndarray, shape (4,)
        Lateral displacement estimates [m] and lateral force estimates [N], wheels 1-4.
    v_x, sigma : ndarray, shape (4,)
        Wheel-centre forward speeds [m/s] and regularised travel signs of the last update.
    lower, upper : ndarray, shape (4,)
        The last bounds on DP [N].
    s_ref : ndarray, shape (4,)
        The last desired slips [-].
    dp_prev : ndarray, shape (4,)
        The last commanded drawbar pulls DP* [N].
    capped : bool
        Whether the last :meth:`slip_targets` capped a slip at s_max.
    state : ndarray, shape (8, 4)
        The eight arrays above as the rows of one block, in the order of
        :data:`qprover.control.kernels.TRACTION_ROWS` (each attribute is a view of its
        row).

    Notes
    -----
    The arrays are the controller's own state, refreshed in place by :meth:`update` and
    :meth:`slip_targets` (compiled, :mod:`qprover.control.kernels`): copy them to keep
    a value.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        soil: Soil,
        *,
        s_max: float = DEFAULT_SLIP_CAP,
        rate_hz: float = 1000.0,
        sign_speed: float = SLIP_SPEED_FLOOR,
        lateral_cap: float = 5.0,
        static_band: float = 1.0,
    ) -> None:
        check_instance("TractionControl", "vehicle", vehicle, VehicleParams, "a VehicleParams")
        check_instance("TractionControl", "soil", soil, Soil, "a qprover.terramechanics.Soil")
        self.vehicle = vehicle
        self.soil = soil
        self.s_max = check_range("TractionControl", "s_max", s_max, gt=0.0, le=1.0, unit="-")
        self.rate_hz = check_range("TractionControl", "rate_hz", rate_hz, gt=0.0, le=1e6,
                                   unit="Hz")
        self.sign_speed = check_range("TractionControl", "sign_speed", sign_speed, gt=0.0,
                                      le=1.0, unit="m/s")
        self.lateral_cap = (
            math.inf
            if lateral_cap == math.inf
            else check_range("TractionControl", "lateral_cap", lateral_cap, gt=0.0, unit="-")
        )
        self.static_band = check_range("TractionControl", "static_band", static_band,
                                       gt=0.0, unit="N")
        self.patch: ContactPatch = ContactModel(soil, vehicle.wheel).patch(vehicle.normal_load)
        self.slip_table = SlipTable(self.patch)
        self._geo = np.array(vehicle.wheel_positions, dtype=float).T.copy()  # (2, 4) [m]
        self._prm = np.zeros(len(kernels.TractionPrm))
        self.use_patch(self.patch, soil, retabulate=False)
        # The estimates and outputs: rows of one (8, 4) block (kernels.TRACTION_ROWS), so
        # that the fused kernels of the model-based stack take one array for all eight.
        self.state = np.zeros((len(kernels.TractionRow), 4))
        T = kernels.TractionRow
        self.d_l, self.F_l, self.sigma = self.state[T.D_L], self.state[T.F_L], self.state[T.SIGMA]
        self.lower, self.upper = self.state[T.LOWER], self.state[T.UPPER]
        self.v_x, self.s_ref = self.state[T.V_X], self.state[T.S_REF]
        self.dp_prev = self.state[T.DP_PREV]  # the last commanded DP* [N]
        self.reset()

    def use_patch(self, patch: ContactPatch, soil: Soil, *, retabulate: bool = True
                  ) -> None:
        """Take ``patch`` (of ``soil``) as the contact, in place: the force cap, the
        kernel constants that depend on it and, with ``retabulate``, the slip table
        (:meth:`SlipTable.retabulate` into its own arrays). The bounds and estimates are
        left as they are (the next update recomputes them)."""
        v = self.vehicle
        self.patch, self.soil = patch, soil
        self.force_cap = min(patch.F_tmax, v.torque_limit / v.radius)
        self._prm[:] = kernels.TractionPrm.pack(
            dt=1.0 / self.rate_hz, r=v.radius, l=patch.l if patch.l > 0.0 else math.inf,
            force_cap=self.force_cap, r_r=patch.R_r, sign_speed=self.sign_speed,
            mu_fn=patch.mu_ls * patch.Fn, dl_max=self.lateral_cap * patch.d_ls,
            d_ls=patch.d_ls, inv_band=1.0 / self.static_band)
        if retabulate:
            self.slip_table.retabulate(patch)

    def reset(self) -> None:
        """Zero the lateral displacement estimates."""
        self.d_l[:] = 0.0
        self.F_l[:] = 0.0
        self.sigma[:] = 0.0
        self.v_x[:] = 0.0
        self.dp_prev[:] = 0.0
        Rr = self.patch.R_r
        self.lower[:] = -self.force_cap - Rr
        self.upper[:] = self.force_cap - Rr
        self.s_ref[:] = 0.0
        self.capped = False

    def travel_sign(self, v_x: float, dp_prev: float = 0.0) -> float:
        """The side sigma in [-1, 1] on which R_r acts (module docstring), for a wheel
        at forward speed v_x [m/s] whose last commanded drawbar pull was dp_prev [N]."""
        return kernels.travel_sign(v_x, dp_prev, self.sign_speed, 1.0 / self.static_band)

    def kernel_args(self) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                   NDArray[np.float64]]:
        """``(geo, prm, state)`` of :func:`~qprover.control.kernels.traction_update`:
        the wheel positions (2, 4) [m], the constants
        (:class:`~qprover.control.kernels.TractionPrm`) and the state block
        (:data:`~qprover.control.kernels.TRACTION_ROWS`), updated in place."""
        return self._geo, self._prm, self.state

    def update(
        self, vx: float, vy: float, yaw_rate: float, wheel_speeds: ArrayLike
    ) -> None:
        """Advance the lateral estimates one control period and refresh the bounds.

        Parameters
        ----------
        vx, vy : float
            Body-frame ground velocity of G [m/s].
        yaw_rate : float
            Yaw rate [rad/s].
        wheel_speeds : sequence of 4 floats
            Encoder spin rates [rad/s].
        """
        kernels.traction_update(
            vx, vy, yaw_rate, four(wheel_speeds, "wheel_speeds"),
            self._geo, self._prm, self.d_l, self.F_l, self.sigma, self.lower, self.upper, self.v_x,
            self.dp_prev,
        )

    def slip_targets(self, dp: ArrayLike) -> NDArray[np.float64]:
        """Desired slips s* (4,) for desired drawbar pulls DP* (4,) [N].

        ``F_t* = DP* + sigma R_r``, ``s* = slip_for_traction(F_t*)`` capped at
        ``+-s_max``. Uses the sides sigma of the last :meth:`update`, and remembers DP*
        for the next one. Returns :attr:`s_ref` (refreshed in place).
        """
        f_max, inv_h, knots_s, knots_ds = self.slip_table.kernel_args()
        self.capped = kernels.slip_targets(
            four(dp, "dp"), self.sigma, self.patch.R_r, self.s_max, f_max,
            inv_h, knots_s, knots_ds, self.dp_prev, self.s_ref,
        )
        return self.s_ref

    def slip_for_drawbar_pull(self, dp: float, v_x: float = 1.0) -> float:
        """Desired slip for one wheel's DP* [N] at forward speed v_x [m/s] (capped).

        A stateless version of :meth:`slip_targets` for one wheel (at rest, the static
        resistance is taken on the side of ``dp`` itself).
        """
        s = self.slip_table(dp + self.travel_sign(v_x, dp) * self.patch.R_r)
        return max(-self.s_max, min(self.s_max, s))
