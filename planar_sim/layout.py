"""Named rows of the arrays the plant hands to its compiled kernels.

Each array is filled in one place and read in another (the caller in
:mod:`planar_sim.simulator`, the kernel in :mod:`planar_sim.wheel_kernel`); both use
these names, so that the order lives here alone. The wheel arrays' layouts (``consts``,
``prm``, ``st``) are given in :mod:`planar_sim.wheel_kernel`.

``body`` (:data:`BODY_SIZE`,) of ``wheel_kernel.plant_substep``
    :data:`BODY_H` the sub-step h [s], :data:`BODY_M` the mass M [kg], :data:`BODY_IZ`
    the yaw inertia I_z [kg m^2], :data:`BODY_V2_MAX` the square of the body-speed bound
    [m^2/s^2], :data:`BODY_R_MAX` the yaw-rate bound [rad/s].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BODY_FIELDS",
    "BODY_H",
    "BODY_IZ",
    "BODY_M",
    "BODY_R_MAX",
    "BODY_SIZE",
    "BODY_V2_MAX",
    "body_array",
]

BODY_H = 0
BODY_M = 1
BODY_IZ = 2
BODY_V2_MAX = 3
BODY_R_MAX = 4
BODY_SIZE = 5
#: The ``body`` entries' names, in order.
BODY_FIELDS: tuple[str, ...] = ("h", "M", "I_z", "v2_max", "r_max")


def body_array(h: float, M: float, I_z: float, v2_max: float, r_max: float) -> NDArray[np.float64]:
    """``plant_substep``'s ``body`` array from its named entries."""
    body = np.empty(BODY_SIZE)
    body[BODY_H] = h
    body[BODY_M] = M
    body[BODY_IZ] = I_z
    body[BODY_V2_MAX] = v2_max
    body[BODY_R_MAX] = r_max
    return body
