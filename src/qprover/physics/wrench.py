"""The wheel-to-body maps of the allocation (Eqs. 17-20), each once: the matrices of
Eqs. 17 and 18 and, as compiled kernels, the lateral moment and the Eq. 20 split.

Wheels are numbered 1 rear right, 2 front right, 3 front left, 4 rear left, at
``(-a, -b)``, ``(+a, -b)``, ``(+a, +b)``, ``(-a, +b)`` in the body frame (x forward,
y left), and the moment about G is ``M = sum(x_i F_y,i - y_i F_x,i)`` (``docs/theory.md``,
*Conventions*). Callers: the allocation problem and its compiled cells, the
pseudo-inverse allocators, the model-based stack's fallback and the baseline stack.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..compiled import jit

__all__ = ["eq20_split", "lateral_map", "lateral_moment", "traction_map"]


def traction_map(b: float) -> NDArray[np.float64]:
    """``A_t`` (Eq. 17): the (2, 4) map from the wheels' longitudinal forces [N] to
    ``(F_X [N], M_psi [N m])``, ``[[1, 1, 1, 1], [b, b, -b, -b]]`` for the half track b [m]
    (wheels 1, 2 on the right, at y = -b, push the nose left)."""
    return np.array([[1.0, 1.0, 1.0, 1.0], [b, b, -b, -b]])


def lateral_map(a: float) -> NDArray[np.float64]:
    """``A_l`` (Eq. 18 as corrected, ``docs/theory.md``): the (2, 4) map from the wheels'
    lateral forces [N] to ``(F_X [N], M_psi [N m])``, ``[[0, 0, 0, 0], [-a, a, a, -a]]``
    for the half wheelbase a [m]. The paper prints it as a second ``A_t``; its moment
    row is :func:`lateral_moment`."""
    return np.array([[0.0, 0.0, 0.0, 0.0], [-a, a, a, -a]])


@jit
def lateral_moment(a: float, f1: float, f2: float, f3: float, f4: float) -> float:
    """The yaw moment of the lateral forces ``(A_l F_l)_psi`` [N m] (Eq. 18 as corrected).

    ``A_l = [[0, 0, 0, 0], [-a, a, a, -a]]``: ``a (F_l2 + F_l3 - F_l1 - F_l4)``, with the
    half wheelbase a [m] and the lateral forces F_l,i [N]. Eq. 19 subtracts it from the
    desired moment: ``t_psi = M* - A_l F_l``.
    """
    return a * (f2 + f3 - f1 - f4)


@jit
def eq20_split(t_x: float, t_psi: float, b: float) -> tuple[float, float]:
    """Eq. 20: ``A_t^+ t`` as the right and left wheels' share [N].

    ``A_t^+ = 1/(4b) [[b, 1], [b, 1], [b, -1], [b, -1]]``, so wheels 1 and 2 (right)
    get ``t_X / 4 + t_psi / (4 b)`` and wheels 3 and 4 (left) ``t_X / 4 - t_psi / (4 b)``,
    for the force t_X [N], the moment t_psi [N m] and the half track b [m].
    """
    base = 0.25 * t_x
    diff = 0.25 * t_psi / b
    return base + diff, base - diff
