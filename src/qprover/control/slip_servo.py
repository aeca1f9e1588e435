"""The slip servo of Section III-E (Fig. 9): one PI controller per wheel on the slip error.

``e_i = s*_i - s_i`` and ``Gamma_i = K_p e_i + K_i int e_i`` (Table I: K_p = 300,
K_i = 1000), saturated at the motor torque limit. There is no derivative term: the slip
rate is a discontinuous function of (v, R omega) (Fig. 3), as the paper argues.

The measured slip uses the corrected Eq. 1 (``docs/theory.md``, *Slip rate*)
(:func:`~qprover.terramechanics.slip_scalar`) with the encoder's rim speed ``R omega_i``
and the wheel centre's forward ground speed ``v_x,i = vx - r y_i`` (body velocity plus
yaw rate times the wheel position).

Discretisation (``discretisation=``):

``"forward"``
    The PI literally, sampled at the control rate with a zero-order hold. Its loop gain
    per sample is about ``R K_p dt ds/domega / J``, with ``ds/domega = R / v`` near
    s = 0: ``R^2 K_p dt / (J v)`` = 2.9 / v [m/s] with Table I at 1 kHz. Above 2, below
    about 1.5 m/s, the sampled loop is unstable and limit-cycles (``docs/stability.md``).
``"implicit"`` (default)
    The proportional term acts on the slip predicted at the end of the period rather
    than the sampled one: ``Gamma = K_p (s* - s_next) + I`` with the linearised wheel
    ``s_next = s + g (Gamma - R F_t_hat(s))``, ``g = dt (ds/domega) / J``, solved for
    Gamma::

        Gamma = (K_p (s* - s) + K_p g R F_t_hat(s) + I) / (1 + K_p g)

    (backward Euler on the wheel's spin equation, linearly implicit). ``ds/domega`` is
    the exact derivative of the slip formula at the measured (v, R omega): ``R / |v|``
    when the ground is faster, ``R |v| / (R omega)^2`` when the rim is, ``R / floor``
    under the speed floor and 0 where s is clipped; ``F_t_hat`` is the estimated
    traction (Eq. 5) when a :class:`~qprover.terramechanics.ContactPatch` is given, 0
    otherwise. The loop gain per sample becomes ``K_p g / (1 + K_p g) < 1`` at every
    speed; for slow sampling or fast wheels (``K_p g -> 0``) it is the forward PI.
    At equilibrium (s = s*, Gamma = R F_t) the integrator holds the same torque in both
    forms.

Anti-windup: conditional integration (clamping). The integrator does not integrate
while the output is saturated and the error would push it further into saturation, and
its state is kept within the torque limit. So after a long saturation the output leaves
the limit as soon as the error changes sign, with no wound-up overshoot.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..rebuild import Rebuilt
from ..terramechanics import SLIP_SPEED_FLOOR, ContactPatch
from ..validation import check_choice, check_range, four
from . import kernels

__all__ = ["SlipPI"]

DISCRETISATIONS = ("forward", "implicit")


_KP = int(kernels.SlipPIPrm.KP)
_KI_DT = int(kernels.SlipPIPrm.KI_DT)
_F_M = int(kernels.SlipPIPrm.F_M)
_L_OVER_K = int(kernels.SlipPIPrm.L_OVER_K)


class SlipPI(Rebuilt):
    """Four PI slip controllers with clamping anti-windup and torque saturation.

    Parameters
    ----------
    kp : float
        Proportional gain [N m] per unit slip (Table I: 300).
    ki : float
        Integral gain [N m/s] per unit slip (Table I: 1000).
    torque_limit : float
        Motor torque limit [N m]; the output is clipped to +-torque_limit.
    rate_hz : float
        Sample rate [Hz].
    discretisation : str
        ``"implicit"`` (default) or ``"forward"`` (module docstring).
    radius : float
        Wheel radius R [m] (implicit form and slip measurement).
    inertia : float
        Wheel spin inertia J [kg m^2] (implicit form).
    patch : ContactPatch, optional
        The estimated contact, for the traction term of the implicit form.
    floor : float
        Speed floor of the slip denominator [m/s].

    Attributes
    ----------
    integral : ndarray, shape (4,)
        Integrator states [N m] (the integral term K_i int e); assigning a sequence of
        four numbers sets them.
    s : ndarray, shape (4,)
        The last measured slips [-].
    torque : ndarray, shape (4,)
        The last torques [N m].
    saturated : list of bool
        Whether each wheel's torque was clipped on the last step.
    state : ndarray, shape (4, 4)
        The integrators, slips, torques and saturation flags (1.0 / 0.0) as the rows of
        one block, in the order of :data:`qprover.control.kernels.SERVO_ROWS` (the
        ``integral``, ``s`` and ``torque`` arrays are views of their rows).

    Notes
    -----
    The arrays are refreshed in place by :meth:`step` (compiled,
    :mod:`qprover.control.kernels`): copy them to keep a value. ``kp`` and ``ki`` may
    be changed between steps (gain scheduling).
    """

    def __init__(
        self,
        kp: float = 300.0,
        ki: float = 1000.0,
        torque_limit: float = 5.0,
        *,
        rate_hz: float = 1000.0,
        discretisation: str = "implicit",
        radius: float = 0.10,
        inertia: float = 1.03e-2,
        patch: ContactPatch | None = None,
        floor: float = SLIP_SPEED_FLOOR,
    ) -> None:
        o = "SlipPI"
        self.kp = check_range(o, "kp", kp, ge=0.0, unit="N m")
        self.ki = check_range(o, "ki", ki, ge=0.0, unit="N m/s")
        self.torque_limit = check_range(o, "torque_limit", torque_limit, gt=0.0, unit="N m")
        self.rate_hz = check_range(o, "rate_hz", rate_hz, gt=0.0, le=1e7, unit="Hz")
        self.discretisation = check_choice(o, "discretisation", discretisation,
                                           DISCRETISATIONS)
        self.radius = check_range(o, "radius", radius, gt=0.0, unit="m")
        self.inertia = check_range(o, "inertia", inertia, gt=0.0, unit="kg m^2")
        self.floor = check_range(o, "floor", floor, gt=0.0, unit="m/s")
        self._dt = 1.0 / self.rate_hz
        self._implicit = discretisation == "implicit"
        # g = dt * (ds/domega) / J = _g0 * (ds/d(R omega)) with ds/domega = R ds/d(R omega).
        self._g0 = self._dt * self.radius / self.inertia
        # The constants of kernels.slip_pi, in its order (K_p and K_i dt are refreshed
        # from kp and ki at every step).
        self._prm = kernels.SlipPIPrm.pack(
            r=self.radius, kp=self.kp, ki_dt=self.ki * self._dt,
            torque_limit=self.torque_limit, floor=self.floor,
            implicit=1.0 if self._implicit else 0.0, g0=self._g0, f_m=0.0, l_over_k=0.0)
        self.use_patch(patch)  # checks it; its F_m and l/K rows
        # Rows of one (4, 4) block (kernels.ServoRow), one array for the fused kernels.
        self.state = np.zeros((len(kernels.ServoRow), 4))
        S = kernels.ServoRow
        self._integral, self.s = self.state[S.INTEGRAL], self.state[S.S]
        self.torque, self._sat = self.state[S.TORQUE], self.state[S.SATURATED]
        self.reset()

    def use_patch(self, patch: ContactPatch | None) -> None:
        """Take ``patch`` as the contact of the servo's model-based gain (its F_m [N]
        and l/K; None: no model), in place."""
        if patch is not None and not isinstance(patch, ContactPatch):
            raise ParameterError(f"SlipPI.patch = {patch!r}: expected a ContactPatch or None")
        self.patch = patch
        self._prm[_F_M] = patch.F_m if patch is not None else 0.0
        self._prm[_L_OVER_K] = patch.l_over_K if patch is not None else 0.0

    def kernel_constants(self) -> NDArray[np.float64]:
        """The constants of :func:`~qprover.control.kernels.slip_pi`, with the current
        ``kp`` and ``ki`` (gain scheduling may change them between steps)."""
        prm = self._prm
        prm[_KP] = self.kp
        prm[_KI_DT] = self.ki * self._dt
        return prm

    @property
    def integral(self) -> NDArray[np.float64]:
        """Integrator states [N m] (a (4,) array, refreshed in place by :meth:`step`)."""
        return self._integral

    @integral.setter
    def integral(self, value: ArrayLike) -> None:
        self._integral[:] = four(value, "SlipPI.integral")

    @property
    def saturated(self) -> list[bool]:
        """Whether each wheel's torque was clipped on the last step."""
        return [bool(x) for x in self._sat]

    def reset(self) -> None:
        """Zero the integrators and the last-step values."""
        self._integral[:] = 0.0
        self.s[:] = 0.0
        self.torque[:] = 0.0
        self._sat[:] = 0.0

    def step(
        self, s_ref: ArrayLike, v_x: ArrayLike, wheel_speeds: ArrayLike
    ) -> NDArray[np.float64]:
        """One sample: desired slips (4,), wheel-centre forward speeds (4,) [m/s] and
        encoder speeds (4,) [rad/s] to torques (4,) [N m] (the :attr:`torque` array,
        refreshed in place)."""
        prm = self.kernel_constants()
        kernels.slip_pi(
            four(s_ref, "s_ref"), four(v_x, "v_x"),
            four(wheel_speeds, "wheel_speeds"), prm, self._integral, self.s,
            self.torque, self._sat,
        )
        return self.torque
