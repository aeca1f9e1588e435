"""The paper's baseline stack (Section IV-A, Fig. 11): no contact model.

``F_t* = A_t^+ F*`` (Eq. 22, with Eq. 20's closed form ``A_t^+ = 1/(4b) [[b, 1], [b, 1],
[b, -1], [b, -1]]``) and ``Gamma = R F_t*`` (Eq. 23), clipped at the motor torque limit
(the paper: "the input desired torques are saturated"). Lateral forces and rolling
resistance are ignored (treated as perturbations), the wheel's inertia too; the soil's
limits are not known to it. The trajectory controller is the shared one (Eqs. 8-12).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from ..measurement import Measurement
from ..physics import eq20_split
from ..validation import four
from .stack import StackBase

__all__ = ["BaselineStack"]


class BaselineStack(StackBase):
    """Eqs. 22-23 below the shared trajectory controller.

    Parameters
    ----------
    vehicle : VehicleParams, optional
        The rover (default :meth:`VehicleParams.paper`).
    reference : Reference, optional
        The path (default: the paper's right bend).
    gains : TrackingGains, optional
        Trajectory-controller gains.
    heading : str
        ``"path"`` or ``"time"`` (see :class:`TrajectoryController`).
    rate_hz : float
        Control rate [Hz].
    integrator_hold : bool
        Hold the trajectory integrators while the torques were clipped (default False).
    """

    name = "baseline"

    def _setup_layer(self) -> None:
        """The constants of Eqs. 22-23 (called by :class:`StackBase`'s constructor)."""
        v = self.vehicle
        self._b = v.b
        self._tmax = v.torque_limit
        f = v.torque_limit / v.radius  # the DP a saturated motor gives [N]
        self._lower = [-f] * 4
        self._upper = [f] * 4
        self._status = "solved"

    def step(self, t: float, measurement: Measurement) -> NDArray[np.float64]:
        """Return the four motor torques [N m] (Eqs. 8-12, 22, 23)."""
        m = measurement
        hold = self.integrator_hold and self._saturated  # the previous period's
        F_X, M = self.tracking.step(t, m, self.reference, hold)
        self._wheel_kinematics(m.vx, m.yaw_rate, four(m.wheel_speeds, "wheel_speeds"))
        t1 = time.perf_counter()
        right, left = eq20_split(F_X, M, self._b)  # Eq. 22 with Eq. 20: wheels 1-2, 3-4
        dp = self._dp
        dp[0] = dp[1] = right
        dp[2] = dp[3] = left
        self._alloc_time = time.perf_counter() - t1
        R = self._R
        lim = self._tmax
        tq = self._torques
        sat = False
        for i in range(4):
            g = R * dp[i]  # Eq. 23
            if g > lim:
                g = lim
                sat = True
            elif g < -lim:
                g = -lim
                sat = True
            tq[i] = g
        self._saturated = sat
        self._t = t
        return np.array(tq)
