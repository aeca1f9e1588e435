"""The wheel-to-body maps of the allocation (Eqs. 17-20), each once, as compiled kernels.

Wheels are numbered 1 rear right, 2 front right, 3 front left, 4 rear left, at
``(-a, -b)``, ``(+a, -b)``, ``(+a, +b)``, ``(-a, +b)`` in the body frame (x forward,
y left), and the moment about G is ``M = sum(x_i F_y,i - y_i F_x,i)`` (``docs/theory.md``,
*Conventions*). Callers: the allocation problem and its compiled cells, the
pseudo-inverse allocators, the model-based stack's fallback and the baseline stack.
"""

from __future__ import annotations

from ..compiled import jit

__all__ = ["eq20_split", "lateral_moment"]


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
