"""The plant's sub-step on the memory body (``body_access="memory"``) in two compiled
calls around pymunk's ``cpSpaceStep``.

:class:`~planar_sim.simulator.Simulator` steps the plant in three parts: the wheels
and the checks (:func:`~planar_sim.wheel_kernel.plant_substep`), pymunk's step of the
body, and the body's reading in the body frame. With the memory handle
(:class:`~planar_sim.body.ChipmunkMemoryBody`) the body's force, torque and state are
floats in the ``cpBody`` struct, so the first part can write the force there itself
(:func:`wheels_and_drive`) and the third can read and rotate the state in the same
kernel (:func:`read_body_frame`). Same kernels, same arithmetic: the tests require the
trajectories of the three body handles to be the same bit for bit
(``tests/test_compiled_core.py``), and the other two take the layered path.

The arrays that stay fixed for a run travel in one :class:`SubstepArgs` (a numba
StructRef: one argument for five arrays); the wheel state and its scratch, which the
wheel set swaps at each sub-step, are passed apart.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref
from numpy.typing import NDArray

from qprover.compiled import jit

from .body import view_drive, view_read
from .wheel_kernel import plant_substep

__all__ = ["FUSED_SUBSTEP", "SUBSTEP_FIELDS", "SubstepArgs", "read_body_frame", "substep_args",
           "wheels_and_drive"]

#: The fields of :class:`SubstepArgs`: the wheel set's constants, geometry and
#: parameters (``WheelSet.consts``, ``geo``, ``prm``), the body's constants
#: (``layout.BodyPrm``) and the cpBody memory view (not ``view``: numba's arrays have
#: a method of that name).
#: Whether the memory handle takes this path: not under ``NUMBA_DISABLE_JIT`` (a
#: StructRef needs the compiler), where it takes the layered one.
FUSED_SUBSTEP = not getattr(numba.config, "DISABLE_JIT", False)

SUBSTEP_FIELDS = ("consts", "geo", "prm", "body", "body_view")


@structref.register
class SubstepArgsType(types.StructRef):
    """numba's type of :class:`SubstepArgs`."""

    def preprocess_fields(self, fields: Any) -> tuple[tuple[str, Any], ...]:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class SubstepArgs(structref.StructRefProxy):
    """The fixed arguments of :func:`wheels_and_drive` and :func:`read_body_frame`, by
    name (:data:`SUBSTEP_FIELDS`): references to the simulator's own arrays."""


structref.define_proxy(SubstepArgs, SubstepArgsType, list(SUBSTEP_FIELDS))


def substep_args(consts: NDArray[np.float64], geo: NDArray[np.float64],
                 prm: NDArray[np.float64], body: NDArray[np.float64],
                 view: NDArray[np.float64]) -> SubstepArgs:
    """A :class:`SubstepArgs` of C-contiguous float64 arrays (held, not copied).

    Raises
    ------
    ValueError
        When an array is not C-contiguous float64.
    """
    arrays = {"consts": consts, "geo": geo, "prm": prm, "body": body, "body_view": view}
    for name, a in arrays.items():
        if a.dtype != np.float64 or not a.flags.c_contiguous:
            raise ValueError(f"substep_args: {name} is not a C-contiguous float64 array")
    return _new_substep_args(consts, geo, prm, body, view)  # type: ignore[no-any-return]


@jit
def _new_substep_args(consts: Any, geo: Any, prm: Any, body: Any, view: Any) -> Any:
    """:class:`SubstepArgs` made in a cached kernel (the proxy's own constructor is
    compiled anew in every process)."""
    return SubstepArgs(consts, geo, prm, body, view)


@jit
def wheels_and_drive(
    a: Any, u: float, w: float, r: float, c: float, sn: float, gam: tuple[float, ...],
    st: NDArray[np.float64], st_new: NDArray[np.float64],
) -> tuple[float, float, float, int]:
    """:func:`~planar_sim.wheel_kernel.plant_substep`, then, if the state is good, the
    world-frame force [N] and moment [N m] into the body's memory
    (:func:`~planar_sim.body.view_drive`). Returns ``(M_z, a_x, a_y, bad)`` as
    ``plant_substep`` does (``bad`` -1: good; else nothing was written)."""
    fxw, fyw, mz, ax, ay, bad = plant_substep(a.consts, a.geo, a.prm, a.body, u, w, r, c, sn,
                                              gam, st, st_new)
    if bad < 0:
        view_drive(a.body_view, fxw, fyw, mz)
    return mz, ax, ay, bad


@jit
def read_body_frame(a: Any) -> tuple[tuple[float, float, float, float, float, float],
                                      tuple[float, float]]:
    """The body after pymunk's step: ``((X, Y, psi, u, w, r), (cos psi, sin psi))``, with
    (u, w) G's velocity in the body frame [m/s] (``Simulator._store_body``'s rotation,
    the same arithmetic)."""
    X, Y, psi, vxw, vyw, r = view_read(a.body_view)
    c = math.cos(psi)
    sn = math.sin(psi)
    return (X, Y, psi, c * vxw + sn * vyw, c * vyw - sn * vxw, r), (c, sn)
