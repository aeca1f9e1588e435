"""What the rover's sensors report to the controller at one control step.

The simulator (``planar_sim``) produces it, the controller stacks consume it; it lives
in the library so that the controller never imports the simulator.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["Measurement"]


class Measurement(NamedTuple):
    """One sample of the rover's sensors (immutable).

    A named tuple: it is built once per control step, and a frozen dataclass costs
    more to construct. Build it with keywords, as a dataclass.

    Attributes
    ----------
    t : float
        Time of the sample [s].
    x, y : float
        Position of the centre of mass G in the world frame [m] (localisation).
    psi : float
        Heading, counter-clockwise from the world x axis [rad].
    vx, vy : float
        Ground velocity of G in the body frame [m/s] (Doppler radar, Section III-C).
    yaw_rate : float
        Yaw rate [rad/s] (gyro), positive counter-clockwise.
    wheel_speeds : ndarray, shape (4,)
        Wheel spin rates omega_i [rad/s] (encoders), wheels 1-4 of ``docs/theory.md``.
    """

    t: float
    x: float
    y: float
    psi: float
    vx: float
    vy: float
    yaw_rate: float
    wheel_speeds: NDArray[np.float64]
