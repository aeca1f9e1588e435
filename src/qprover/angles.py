"""Angle wrapping: the project's one rule, angles [rad] to (-pi, pi] (pi stays pi, -pi
becomes pi), for the compiled kernels, the controller's Python side and the metrics.

``wrap_angle`` is a plain Python function that numba inlines into the kernels that call
it (``register_jitable``); ``wrap_angles`` is the same rule on arrays, element by element
(``tests/test_angles.py`` checks that they agree bit for bit). An angle already in the
interval comes back unchanged, to the bit: the closed loops are sensitive to the last
bit of the heading error (the predictive stack's OSQP iterates carry it on).
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable
from numpy.typing import ArrayLike, NDArray

__all__ = ["wrap_angle", "wrap_angles"]

_TWO_PI = 2.0 * math.pi


@register_jitable(inline="always")
def wrap_angle(angle: float) -> float:
    """Wrap an angle [rad] to (-pi, pi] (pi maps to pi, -pi to pi); an angle already in
    the interval is returned as it is, to the bit."""
    if -math.pi < angle <= math.pi:
        return angle
    return math.pi - (math.pi - angle) % _TWO_PI


def wrap_angles(a: ArrayLike) -> NDArray[np.float64]:
    """:func:`wrap_angle` of every element of ``a`` [rad], as a float array."""
    x = np.asarray(a, dtype=float)
    inside = (x > -np.pi) & (x <= np.pi)
    return np.where(inside, x, np.pi - np.mod(np.pi - x, _TWO_PI))
