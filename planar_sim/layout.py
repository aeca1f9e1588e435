"""Named rows of the arrays the plant hands to its compiled kernels.

Each array is filled in one place and read in another (the caller in
:mod:`planar_sim.simulator`, the kernel in :mod:`planar_sim.wheel_kernel`); both name
its rows through a :class:`qprover.compiled.Layout`, so that the order lives here alone.
The wheel arrays (``consts``, ``prm``, ``st``) and the body array are all named here.
"""

from __future__ import annotations

from qprover.compiled import Layout
from qprover.physics.wong_reece import WRPrm

__all__ = [
    "MODEL_BEKKER_JANOSI",
    "MODEL_WONG_REECE",
    "WHEEL_CONST_COLUMNS",
    "WHEEL_MODELS",
    "BodyPrm",
    "WheelConst",
    "WheelPrm",
    "WheelState",
]


class BodyPrm(Layout):
    """``body`` of ``wheel_kernel.plant_substep``: the rigid body's constants and the
    divergence bounds (``BodyPrm.pack(h=..., m=..., i_z=..., v2_max=..., r_max=...)``)."""

    H = 0  # sub-step h [s]
    M = 1  # mass M [kg]
    I_Z = 2  # yaw inertia I_z [kg m^2]
    V2_MAX = 3  # square of the body-speed bound [m^2/s^2]
    R_MAX = 4  # yaw-rate bound [rad/s]


class WheelConst(Layout):
    """One wheel's row of ``consts``: its contact at the current soil and load."""

    L_OVER_K = 0  # l / K [-]
    F_M = 1  # maximum shear force F_m [N] (Eq. 5)
    F_TMAX = 2  # F_t(1) [N]
    R_R = 3  # compaction resistance R_r [N] (Eq. 4)
    L = 4  # relaxation length [m] (the contact length l unless fixed)
    DL_MAX = 5  # plastic limit of d_l [m]
    MU_FN = 6  # Eq. 6 saturation mu_ls F_n [N]
    D_LS = 7  # lateral shear modulus d_ls [m]
    Z = 8  # sinkage [m]
    FN = 9  # normal load [N]
    WR0 = 10  # first of the Wong-Reece parameters (qprover.physics.wong_reece.WRPrm)


#: Columns of one wheel's ``consts`` row: the Bekker-Janosi constants, then the
#: Wong-Reece parameters of its soil (zeros on the Bekker-Janosi plant).
WHEEL_CONST_COLUMNS = int(WheelConst.WR0) + len(WRPrm)


class WheelPrm(Layout):
    """``prm``: the wheel set's constants."""

    H = 0  # physics sub-step [s]
    R = 1  # wheel radius [m]
    J = 2  # wheel spin inertia [kg m^2]
    FLOOR = 3  # slip speed floor [m/s]
    C_STICK = 4  # stick damping m_s / h [kg/s] of the static rolling resistance
    RELAX_LAW = 5  # qprover.physics.ROLL_MAX, ROLL_RIM or ROLL_GROUND
    RIM_LIMIT = 6  # rim-speed bound [m/s]
    MODEL = 7  # the wheel-soil model: MODEL_BEKKER_JANOSI or MODEL_WONG_REECE


class WheelState(Layout):
    """The rows of ``st``: the states (omega, d_l) and the last sub-step's forces."""

    OMEGA = 0  # spin rate [rad/s]
    D_L = 1  # lateral patch displacement [m]
    F_T = 2  # raw traction [N]
    DP = 3  # drawbar pull [N]
    F_L = 4  # lateral force [N]
    Z = 5  # Wong-Reece sinkage [m] (the warm start of the next solve; 0 otherwise)


#: ``WheelPrm.MODEL`` codes, and the scenario names of the models.
MODEL_BEKKER_JANOSI = 0
MODEL_WONG_REECE = 1
WHEEL_MODELS = {"bekker-janosi": MODEL_BEKKER_JANOSI, "wong-reece": MODEL_WONG_REECE}
