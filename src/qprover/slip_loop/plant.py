"""The linearised wheel-slip plant: motor torque [N m] -> slip rate [-].

Model (straight-line motion, one wheel carrying the quarter mass, ``docs/stability.md``)::

    J  d(omega)/dt = Gamma - R F_t(s)              wheel spin (theory.md)
    m_q dv/dt      = F_t(s) - R_r sign(v)          body, drawbar pull (Eq. 3)
    s = (R omega - v) / max(|R omega|, |v|, floor) slip rate (Eq. 1 as corrected)

with ``m_q = (m_c + 4 m_r) / 4`` [kg] and the normal load ``F_n`` of Eq. 21. The operating
point (v0, s0) is not an equilibrium: the vehicle accelerates. The slip is stationary at
the *slip-stationary torque* (``OperatingPoint.torque``), and the linear model describes
small deviations about that trajectory, frozen at v0 (the speed changes on the time scale
of the body, ``m_q v0 / F_t``, far slower than the slip loop).

Because s is homogeneous of degree 0 in (omega, v), the Jacobian has rank one: the
2-state model has a pole at 0 (the speed mode, along which the slip does not change),
which is unobservable from the slip. Its transfer function is first order,
``G(s) = b / (s + p)``: see :func:`minimal_plant`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import control
import numpy as np

from ..errors import ParameterError
from ..physics import slip_partials
from ..terramechanics import SLIP_SPEED_FLOOR, ContactModel, ContactPatch, Soil, Wheel
from ..validation import check_range
from ..vehicle import VehicleParams

__all__ = [
    "V0_RANGE",
    "OperatingPoint",
    "minimal_plant",
    "operating_point",
    "plant",
]

#: Forward speeds accepted by the linearisation [m/s] (inclusive bounds).
V0_RANGE = (0.01, 10.0)


@lru_cache(maxsize=256)
def _patch(soil: Soil, wheel: Wheel, Fn: float) -> ContactPatch:
    return ContactModel(soil, wheel).patch(Fn)


@dataclass(frozen=True)
class OperatingPoint:
    """One linearisation point of the slip loop, with every derived constant (SI units).

    Built by :func:`operating_point`; do not construct by hand.

    Attributes
    ----------
    v0 : float
        Forward speed of the wheel centre [m/s].
    s0 : float
        Slip rate [-].
    R_omega0 : float
        Rim speed R omega0 that gives s0 at v0 [m/s].
    omega0 : float
        Wheel spin rate [rad/s].
    Fn : float
        Normal load per wheel (Eq. 21) [N].
    m_q : float
        Quarter mass ``(m_c + 4 m_r) / 4`` [kg].
    J : float
        Wheel spin inertia [kg m^2].
    R : float
        Wheel radius [m].
    traction : float
        F_t(s0) (Eq. 5) [N].
    rolling_resistance : float
        R_r (Eq. 4) [N].
    slope : float
        k = dF_t/ds at s0 [N].
    ds_domega : float
        Partial derivative of the slip rate with respect to omega [s/rad].
    ds_dv : float
        Partial derivative of the slip rate with respect to v [s/m].
    floored : bool
        True when the slip denominator sits at the speed floor (``max(|R w|, v) <
        floor``): the slip formula is then the project's regularisation, not Eq. 1.
    torque : float
        Slip-stationary torque Gamma0 [N m]: the torque at which ds/dt = 0.
    acceleration : float
        dv/dt of the body at (v0, s0) [m/s^2].
    pole : float
        p [rad/s]: the plant's only observable pole is at -p.
    gain : float
        b = (ds/domega) / J [1/(N m s)]: the high-frequency gain of G(s) = b / (s + p).
    """

    v0: float
    s0: float
    R_omega0: float
    omega0: float
    Fn: float
    m_q: float
    J: float
    R: float
    traction: float
    rolling_resistance: float
    slope: float
    ds_domega: float
    ds_dv: float
    floored: bool
    torque: float
    acceleration: float
    pole: float
    gain: float

    @property
    def dc_gain(self) -> float:
        """Static gain b / p of torque to slip [1/(N m)]."""
        return self.gain / self.pole

    @property
    def regime(self) -> str:
        """``"driving"`` (s0 >= 0) or ``"braking"`` (s0 < 0)."""
        return "driving" if self.s0 >= 0.0 else "braking"


def _rim_speed(v0: float, s0: float, floor: float) -> tuple[float, bool]:
    """Rim speed R omega [m/s] with slip_ratio(v0, R omega) = s0, and whether floored."""
    if s0 >= 0.0:
        rw = v0 / (1.0 - s0)  # driving, s = 1 - v / (R w)
        if rw >= floor:
            return rw, False
    elif v0 >= floor:
        return v0 * (1.0 + s0), False  # braking, s = R w / v - 1
    return v0 + s0 * floor, True  # both speeds below the floor: s = (R w - v) / floor


def _slip_partials(v0: float, rw: float, R: float, floor: float) -> tuple[float, float]:
    """(ds/domega [s/rad], ds/dv [s/m]) of the corrected Eq. 1 at (v0, R omega = rw):
    :func:`qprover.physics.slip_partials`, with ds/domega = R ds/d(R omega)."""
    _, ds_drw, ds_dv = slip_partials(v0, rw, floor)
    return R * ds_drw, ds_dv


def _check_inputs(vehicle: VehicleParams, soil: Soil, v0: float, s0: float, floor: float
                  ) -> tuple[float, float, float]:
    if not isinstance(vehicle, VehicleParams):
        raise ParameterError(
            f"vehicle = {vehicle!r}: expected a qprover.vehicle.VehicleParams"
        )
    if not isinstance(soil, Soil):
        raise ParameterError(f"soil = {soil!r}: expected a qprover.terramechanics.Soil")
    v = check_range("slip_loop", "v0", v0, ge=V0_RANGE[0], le=V0_RANGE[1], unit="m/s")
    s = check_range("slip_loop", "s0", s0, gt=-1.0, lt=1.0, unit="-")
    f = check_range("slip_loop", "floor", floor, gt=0.0, le=SLIP_SPEED_FLOOR, unit="m/s")
    return v, s, f


def operating_point(
    vehicle: VehicleParams,
    soil: Soil,
    v0: float,
    s0: float,
    *,
    floor: float = SLIP_SPEED_FLOOR,
) -> OperatingPoint:
    """Linearisation constants of the slip loop at forward speed v0 and slip s0.

    Parameters
    ----------
    vehicle : VehicleParams
        Mass, wheel inertia and wheel geometry.
    soil : Soil
        Terrain; the contact is evaluated at F_n of Eq. 21.
    v0 : float
        Forward speed [m/s], ``0.01 <= v0 <= 10``.
    s0 : float
        Slip rate [-], ``-1 < s0 < 1``: driving for s0 > 0, braking for s0 < 0.
    floor : float
        Speed floor of the slip denominator [m/s], as in
        :func:`~qprover.terramechanics.slip_ratio`.

    Returns
    -------
    OperatingPoint

    Raises
    ------
    ParameterError
        For a value out of range, naming it.
    """
    v0, s0, floor = _check_inputs(vehicle, soil, v0, s0, floor)
    R, J = vehicle.radius, vehicle.J
    m_q = vehicle.total_mass / 4.0
    Fn = vehicle.normal_load  # Eq. 21
    patch = _patch(soil, vehicle.wheel, Fn)
    rw, floored = _rim_speed(v0, s0, floor)
    c_w, c_v = _slip_partials(v0, rw, R, floor)
    k = patch.traction_slope(s0)  # dF_t/ds (Eq. 5)
    Ft = patch.traction(s0)
    R_r = patch.R_r  # Eq. 4, opposes the travel (v0 > 0)
    accel = (Ft - R_r) / m_q  # Eq. 3 on the quarter mass
    # ds/dt = c_w (Gamma - R Ft) / J + c_v accel = 0  ->  slip-stationary torque
    torque = R * Ft - J * c_v * accel / c_w
    pole = k * (R * c_w / J - c_v / m_q)
    return OperatingPoint(
        v0=v0,
        s0=s0,
        R_omega0=rw,
        omega0=rw / R,
        Fn=Fn,
        m_q=m_q,
        J=J,
        R=R,
        traction=Ft,
        rolling_resistance=R_r,
        slope=k,
        ds_domega=c_w,
        ds_dv=c_v,
        floored=floored,
        torque=torque,
        acceleration=accel,
        pole=pole,
        gain=c_w / J,
    )


def _as_point(
    vehicle: VehicleParams | OperatingPoint, soil: Soil | None, v0: float | None,
    s0: float | None, floor: float,
) -> OperatingPoint:
    if isinstance(vehicle, OperatingPoint):
        if soil is not None or v0 is not None or s0 is not None:
            raise ParameterError(
                "pass either an OperatingPoint alone or (vehicle, soil, v0, s0), not both"
            )
        return vehicle
    if soil is None or v0 is None or s0 is None:
        raise ParameterError("soil, v0 and s0 are required with a VehicleParams")
    return operating_point(vehicle, soil, v0, s0, floor=floor)


def plant(
    vehicle: VehicleParams | OperatingPoint,
    soil: Soil | None = None,
    v0: float | None = None,
    s0: float | None = None,
    *,
    floor: float = SLIP_SPEED_FLOOR,
) -> control.StateSpace:
    """The linearised slip plant as a 2-state python-control state-space model.

    States ``x = (omega [rad/s], v [m/s])``, input ``torque`` [N m], output ``slip`` [-]::

        A = k [[-R c_w / J, -R c_v / J],
               [ c_w / m_q,  c_v / m_q]],   B = [[1 / J], [0]],
        C = [[c_w, c_v]],                   D = [[0]]

    with ``k = dF_t/ds`` at s0, ``c_w = ds/domega`` and ``c_v = ds/dv`` (see
    :class:`OperatingPoint`). Its eigenvalues are 0 (the unobservable speed mode) and
    ``-p``.

    Parameters
    ----------
    vehicle : VehicleParams or OperatingPoint
        The vehicle, or an operating point from :func:`operating_point` (then leave
        soil, v0 and s0 out).
    soil : Soil
        Terrain.
    v0 : float
        Forward speed [m/s], ``0.01 <= v0 <= 10``.
    s0 : float
        Slip rate [-], ``-1 < s0 < 1``.
    floor : float
        Speed floor of the slip denominator [m/s].

    Returns
    -------
    control.StateSpace
        Continuous-time, from torque [N m] to slip [-].
    """
    op = _as_point(vehicle, soil, v0, s0, floor)
    k, R, J, m = op.slope, op.R, op.J, op.m_q
    c_w, c_v = op.ds_domega, op.ds_dv
    A = k * np.array([[-R * c_w / J, -R * c_v / J], [c_w / m, c_v / m]])
    B = np.array([[1.0 / J], [0.0]])
    C = np.array([[c_w, c_v]])
    D = np.zeros((1, 1))
    return control.ss(
        A, B, C, D, inputs=["torque"], outputs=["slip"], states=["omega", "v"]
    )


def minimal_plant(
    vehicle: VehicleParams | OperatingPoint,
    soil: Soil | None = None,
    v0: float | None = None,
    s0: float | None = None,
    *,
    floor: float = SLIP_SPEED_FLOOR,
) -> control.TransferFunction:
    """The observable part of :func:`plant`: ``G(s) = b / (s + p)`` from torque to slip.

    ``b = c_w / J`` and ``p = k (R c_w / J - c_v / m_q)`` (``docs/stability.md``). It has
    the frequency response of :func:`plant` at every frequency; the loop analyses use it
    because the 2-state model's unobservable pole at 0 would read as a marginally stable
    closed loop.

    Parameters are as in :func:`plant`.

    Returns
    -------
    control.TransferFunction
        Continuous-time, first order.
    """
    op = _as_point(vehicle, soil, v0, s0, floor)
    if not (math.isfinite(op.pole) and op.pole > 0.0):
        raise ParameterError(
            f"slip plant pole p = {op.pole!r} at v0={op.v0:g}, s0={op.s0:g}: expected p > 0"
        )
    return control.tf(
        [op.gain], [1.0, op.pole], inputs="torque", outputs="slip")
