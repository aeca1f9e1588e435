"""Named rows of the arrays the plant hands to its compiled kernels.

Each array is filled in one place and read in another (the caller in
:mod:`planar_sim.simulator`, the kernel in :mod:`planar_sim.wheel_kernel`); both name
its rows through a :class:`qprover.compiled.Layout`, so that the order lives here alone.
The wheel arrays' layouts (``consts``, ``prm``, ``st``) are
:mod:`planar_sim.wheel_kernel`'s ``WheelConst``, ``WheelPrm`` and ``WheelState``.
"""

from __future__ import annotations

from qprover.compiled import Layout

__all__ = ["BodyPrm"]


class BodyPrm(Layout):
    """``body`` of ``wheel_kernel.plant_substep``: the rigid body's constants and the
    divergence bounds (``BodyPrm.pack(h=..., m=..., i_z=..., v2_max=..., r_max=...)``)."""

    H = 0  # sub-step h [s]
    M = 1  # mass M [kg]
    I_Z = 2  # yaw inertia I_z [kg m^2]
    V2_MAX = 3  # square of the body-speed bound [m^2/s^2]
    R_MAX = 4  # yaw-rate bound [rad/s]
