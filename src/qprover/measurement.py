"""What the rover's sensors report to the controller at one control step.

The simulator (``planar_sim``) produces it, the controller stacks consume it; it lives
in the library so that the controller never imports the simulator.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError
from .validation import four

__all__ = ["Measurement", "checked_wheel_speeds"]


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


_FIELDS = ("t", "x", "y", "psi", "vx", "vy", "yaw_rate")


def checked_wheel_speeds(m: Measurement, owner: str) -> NDArray[np.float64]:
    """The wheel speeds of ``m`` as a C-contiguous (4,) float64 array, once every field
    of ``m`` is known to be finite.

    A stack calls it first thing in each step: a NaN or an infinity from a sensor would
    otherwise come out as NaN torques (or, through a clip, as finite wrong ones). The
    check is one sum of the eleven numbers and one ``isfinite`` (a NaN or an infinity
    anywhere makes the sum non-finite).

    Raises
    ------
    ParameterError
        Naming ``owner`` and every non-finite field with its value.
    """
    t, x, y, psi, vx, vy, r, speeds = m  # one unpack: the cheapest read of a named tuple
    w = four(speeds, "measurement.wheel_speeds")
    a, b, c, d = w.tolist()
    if math.isfinite(t + x + y + psi + vx + vy + r + a + b + c + d):
        return w
    bad = [f"{name} = {getattr(m, name)!r}" for name in _FIELDS
           if not math.isfinite(getattr(m, name))]
    if not np.isfinite(w).all():  # (a float64 array passes four() as it is)
        bad.append(f"wheel_speeds = {w.tolist()!r}")
    if not bad:  # finite numbers whose sum overflowed (positions near 1e308)
        return w
    raise ParameterError(f"{owner}: measurement at t = {m.t!r} has {', '.join(bad)}: "
                         "expected finite values (a sensor's NaN or infinity)")
