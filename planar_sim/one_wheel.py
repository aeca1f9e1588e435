"""One wheel in straight-line motion: the paper's Fig. 10 rig.

:class:`OneWheelSimulator` is the four-wheel plant's wheel law (the same
:class:`planar_sim.wheel_set.WheelSet`) on a single wheel carrying a quarter of the
vehicle, without pymunk: the carried mass moves as pymunk would move the body.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from qprover.terramechanics import SLIP_SPEED_FLOOR, ContactModel, Soil, slip_ratio
from qprover.validation import check_finite, check_instance, check_range
from qprover.vehicle import GRAVITY, VehicleParams

from .errors import SimulationError
from .layout import WheelState
from .options import (
    SanityLimits,
    check_int,
    check_torque,
    reject_unknown,
)
from .wheel_set import STICK_FACTOR, WheelSet

__all__ = ["OneWheelSimulator", "OneWheelState"]


@dataclass(frozen=True, slots=True)
class OneWheelState:
    """Snapshot of :class:`OneWheelSimulator`.

    Attributes
    ----------
    t : float
        Time [s].
    x : float
        Distance travelled [m].
    v : float
        Speed of the wheel centre [m/s].
    omega : float
        Spin rate [rad/s].
    slip : float
        Slip rate at this state [-] (``slip_ratio(v, R omega)``).
    traction : float
        Raw traction F_t [N] applied over the last sub-step.
    drawbar_pull : float
        Net longitudinal force ``F_t - R_r`` [N] applied over the last sub-step.
    sinkage : float
        Static sinkage [m].
    """

    t: float
    x: float
    v: float
    omega: float
    slip: float
    traction: float
    drawbar_pull: float
    sinkage: float


class OneWheelSimulator:
    """A single wheel carrying a quarter of the vehicle, in straight-line motion.

    The paper's Fig. 10 set-up (a slip step response from rest). The wheel law is the
    four-wheel :class:`Simulator`'s (same spin update, same rolling-resistance stick
    law); the carried mass moves as pymunk moves the body (Chipmunk's order: the
    position with the speed at the start of the sub-step, then the speed with the
    force). No pymunk.

    Parameters
    ----------
    vehicle : VehicleParams
        Wheel radius, spin inertia J, torque limit; the default mass.
    soil : Soil
        The soil.
    dt : float
        Step [s], ``dt > 0`` (default 1 ms).
    mass : float or None
        Carried mass [kg]; default ``(m_c + 4 m_r) / 4``. The normal load is
        ``mass * g`` (Eq. 21 for the default).
    substeps : int
        Sub-steps per step (default 1).
    slip_floor : float
        Speed floor of the slip denominator [m/s].
    limits : SanityLimits
        Divergence bounds (body and rim speeds are used).
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        soil: Soil,
        dt: float = 1e-3,
        *,
        mass: float | None = None,
        substeps: int = 1,
        slip_floor: float = SLIP_SPEED_FLOOR,
        limits: SanityLimits | None = None,
        **unknown: Any,
    ) -> None:
        o = "OneWheelSimulator"
        reject_unknown(
            o, unknown, ("vehicle", "soil", "dt", "mass", "substeps", "slip_floor", "limits")
        )
        check_instance(o, "vehicle", vehicle, VehicleParams, "a VehicleParams")
        check_instance(o, "soil", soil, Soil, "a qprover.terramechanics.Soil")
        self.vehicle = vehicle
        self.soil = soil
        self.dt = check_range(o, "dt", dt, gt=0.0, unit="s")
        self.mass = (
            vehicle.total_mass / 4.0
            if mass is None
            else check_range(o, "mass", mass, gt=0.0, unit="kg")
        )
        self.substeps = check_int(o, "substeps", substeps, 1)
        self.slip_floor = check_range(o, "slip_floor", slip_floor, gt=0.0, unit="m/s")
        limits = SanityLimits() if limits is None else limits
        check_instance(o, "limits", limits, SanityLimits, "a SanityLimits")
        self.limits = limits
        self._h = self.dt / self.substeps
        self.patch = ContactModel(soil, vehicle.wheel).patch(self.mass * GRAVITY)
        self._wheels = WheelSet(
            [0.0],
            [0.0],
            R=vehicle.radius,
            J=vehicle.J,
            h=self._h,
            floor=self.slip_floor,
            m_stick=STICK_FACTOR * self.mass,
            relax_law=0,
            L_fixed=None,
            cap=5.0,
            rim_limit=limits.rim_speed,
        )
        self._consts = [self._wheels.constants(self.patch)]
        self._wheels.set_constants(0, self._consts[0])
        self.reset()

    def reset(
        self,
        *,
        x: float = 0.0,
        v: float = 0.0,
        omega: float = 0.0,
        t: float = 0.0,
        **unknown: Any,
    ) -> None:
        """Put the wheel at position x [m], speed v [m/s], spin omega [rad/s], time t [s]."""
        o = "OneWheelSimulator.reset"
        reject_unknown(o, unknown, ("x", "v", "omega", "t"))
        self._x = check_finite(o, "x", x)
        self._v = check_finite(o, "v", v)
        self._wheels.reset([check_finite(o, "omega", omega)], [0.0])
        self._t0 = check_finite(o, "t", t)
        self._k = 0

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._t0 + self._k * self._h

    def step(self, torque: float) -> None:
        """Advance by dt under the motor torque [N m] (saturated at the torque limit).

        Raises
        ------
        ParameterError
            If ``torque`` is not a finite number.
        SimulationError
            If the state would leave the sanity limits (the wheel stays at the last
            good state, carried by the error).
        """
        g = check_torque(torque)
        lim = self.vehicle.torque_limit
        gam = (lim if g > lim else (-lim if g < -lim else g),)
        h = self._h
        vmax = self.limits.body_speed
        wheels = self._wheels
        for _ in range(self.substeps):
            v = self._v
            fx, _, _, bad = wheels.advance(v, 0.0, 0.0, gam)
            v1 = v + h * fx / self.mass
            if not abs(v1) < vmax:
                bad = bad or f"speed v = {v1:.6g} m/s"
            if bad:
                raise SimulationError(
                    f"the one-wheel simulation diverged after t = {self.t:.6g} s: {bad}",
                    last_state=self.state,
                )
            wheels.commit()
            self._x += h * v  # Chipmunk's order: the position first, with the old speed,
            self._v = v1  # then the speed
            self._k += 1

    @property
    def state(self) -> OneWheelState:
        """Snapshot of the current state."""
        R = self.vehicle.radius
        st = self._wheels.st
        omega, ft, fx = (float(st[WheelState.OMEGA, 0]), float(st[WheelState.F_T, 0]),
                         float(st[WheelState.DP, 0]))
        return OneWheelState(
            t=self.t,
            x=self._x,
            v=self._v,
            omega=omega,
            slip=slip_ratio(self._v, R * omega, floor=self.slip_floor),
            traction=ft,
            drawbar_pull=fx,
            sinkage=self.patch.z,
        )
