"""The slip PI (Fig. 9) and the open loop L = C G, continuous or sampled.

The servo of Fig. 9 is ``Gamma = kp e + ki integral(e)``, ``e = s* - s``. At the control
rate it runs as a sample-and-hold loop: s is sampled every ``period`` T and the torque
held until the next sample. :class:`SampleHold` models that hold in one of two ways:

* ``method="c2d"``: exact discrete-time analysis. The plant is discretised with a
  zero-order hold (``control.c2d(G, T, "zoh")``) and the PI is discrete, with the
  ``discretisation`` of :class:`qprover.control.slip_servo.SlipPI`:

  - ``"forward"``: ``Gamma_k = kp e_k + I_k``, ``I_{k+1} = I_k + ki T e_k``, so
    ``C(z) = kp + ki T / (z - 1)`` (the PI literally, ``SlipPI(discretisation="forward")``);
  - ``"backward"``: the integral includes the current error, ``C(z) = kp + ki T z / (z - 1)``;
  - ``"implicit"``: ``SlipPI``'s default, ``Gamma = (kp e + kg R F_t(s) + I) / (1 + kg)``
    with ``kg = kp T (ds/domega) / J`` and the traction estimate F_t of Eq. 5. Linearised
    at the operating point (kg frozen there, F_t(s) -> k s):
    ``C(z) = [(kp - kg R k) + ki T / (z - 1)] / (1 + kg)``. It depends on the operating
    point, so :func:`pi_controller` needs ``op``.

* ``method="pade"``: continuous-time analysis with the hold's mean delay T/2 replaced by
  a Padé approximant of order ``pade_order`` (``control.pade``); the PI is continuous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import control
import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..validation import check_choice, check_range
from .plant import OperatingPoint

__all__ = [
    "PIGains",
    "SampleHold",
    "loop_transfer",
    "pi_coefficients",
    "pi_controller",
    "plant_coefficients",
    "sampled_plant",
    "sampling_label",
]


@dataclass(frozen=True)
class PIGains:
    """Gains of the slip PI of Fig. 9.

    Parameters
    ----------
    kp : float
        Proportional gain [N m per unit slip], ``kp >= 0``.
    ki : float
        Integral gain [N m / s per unit slip], ``ki > 0``.
    """

    kp: float
    ki: float

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "kp", check_range("PIGains", "kp", self.kp, ge=0.0, unit="N m")
        )
        object.__setattr__(
            self, "ki", check_range("PIGains", "ki", self.ki, gt=0.0, unit="N m/s")
        )

    @classmethod
    def table_i(cls) -> PIGains:
        """Table I of the paper: kp = 300, ki = 1000."""
        return cls(kp=300.0, ki=1000.0)

    @classmethod
    def fig10(cls) -> PIGains:
        """The step response of Fig. 10: kp = ki = 100."""
        return cls(kp=100.0, ki=100.0)

    @property
    def zero(self) -> float:
        """Frequency of the PI zero ki / kp [rad/s] (inf for a pure integrator)."""
        return self.ki / self.kp if self.kp > 0.0 else float("inf")


Method = Literal["c2d", "pade"]
Discretisation = Literal["forward", "backward", "implicit"]
DISCRETISATIONS = ("forward", "backward", "implicit")


@dataclass(frozen=True)
class SampleHold:
    """Sample-and-hold of the slip loop at the control rate.

    Parameters
    ----------
    period : float
        Sampling period T [s], ``0 < T <= 1``.
    method : {"c2d", "pade"}
        Exact discrete analysis, or a Padé approximant of the hold's delay T/2.
    pade_order : int
        Order of the Padé approximant (``method="pade"``), 1 to 10.
    discretisation : {"forward", "backward", "implicit"}
        Discrete form of the PI (``method="c2d"``; module docstring). Default
        ``"forward"``, the PI sampled literally.
    """

    period: float
    method: Method = "c2d"
    pade_order: int = 3
    discretisation: Discretisation = "forward"

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "period",
            check_range("SampleHold", "period", self.period, gt=0.0, le=1.0, unit="s"),
        )
        check_choice("SampleHold", "method", self.method, ("c2d", "pade"), "'c2d' or 'pade'")
        check_choice("SampleHold", "discretisation", self.discretisation, DISCRETISATIONS)
        if not isinstance(self.pade_order, int) or not 1 <= self.pade_order <= 10:
            raise ParameterError(
                f"SampleHold.pade_order = {self.pade_order!r}: expected an int from 1 to 10"
            )

    @classmethod
    def at_rate(cls, rate_hz: float, **options: object) -> SampleHold:
        """A hold at ``rate_hz`` [Hz] (period 1 / rate_hz)."""
        r = check_range("SampleHold", "rate_hz", rate_hz, gt=0.0, unit="Hz")
        return cls(period=1.0 / r, **options)  # type: ignore[arg-type]

    @property
    def rate_hz(self) -> float:
        """Control rate 1 / T [Hz]."""
        return 1.0 / self.period

    @property
    def nyquist(self) -> float:
        """Nyquist frequency pi / T [rad/s]."""
        return 3.141592653589793 / self.period

    @property
    def label(self) -> str:
        """Short description, e.g. ``"c2d-forward 1000 Hz"`` or ``"pade3 1000 Hz"``."""
        m = f"c2d-{self.discretisation}" if self.method == "c2d" else f"pade{self.pade_order}"
        return f"{m} {self.rate_hz:g} Hz"


def sampling_label(sampling: SampleHold | None) -> str:
    """``"continuous"`` for no hold, else :attr:`SampleHold.label`."""
    return "continuous" if sampling is None else sampling.label


def _check_sampling(sampling: SampleHold | None) -> None:
    if sampling is not None and not isinstance(sampling, SampleHold):
        raise ParameterError(f"sampling = {sampling!r}: expected a SampleHold or None")


def pi_coefficients(
    gains: PIGains, sampling: SampleHold | None = None, op: OperatingPoint | None = None
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Numerator and denominator (descending powers of s or z) of the PI (module docstring)."""
    if not isinstance(gains, PIGains):
        raise ParameterError(f"gains = {gains!r}: expected a PIGains")
    _check_sampling(sampling)
    kp, ki = gains.kp, gains.ki
    if sampling is None or sampling.method == "pade":
        return (kp, ki), (1.0, 0.0)  # kp + ki / s (Fig. 9)
    T = sampling.period
    if sampling.discretisation == "forward":
        return (kp, ki * T - kp), (1.0, -1.0)  # kp + ki T / (z - 1)
    if sampling.discretisation == "backward":
        return (kp + ki * T, -kp), (1.0, -1.0)  # kp + ki T z / (z - 1)
    if not isinstance(op, OperatingPoint):
        raise ParameterError(
            f"op = {op!r}: the implicit PI depends on the operating point: expected an "
            "OperatingPoint"
        )
    kg = kp * T * op.ds_domega / op.J  # K_p g, g = T (ds/domega) / J
    kq = kp - kg * op.R * op.slope  # proportional action net of the traction term
    return (kq, ki * T - kq), (1.0 + kg, -(1.0 + kg))


def pi_controller(
    gains: PIGains, sampling: SampleHold | None = None, op: OperatingPoint | None = None
) -> control.TransferFunction:
    """The slip PI as a transfer function from slip error [-] to torque [N m].

    Continuous ``C(s) = kp + ki / s`` (also for ``method="pade"``, where the delay sits in
    the plant); discrete for ``method="c2d"`` (see the module docstring).

    Parameters
    ----------
    gains : PIGains
        The gains.
    sampling : SampleHold, optional
        The hold; None for the continuous PI.
    op : OperatingPoint, optional
        Required by ``discretisation="implicit"``, whose linearisation depends on it.
    """
    num, den = pi_coefficients(gains, sampling, op)
    if sampling is None or sampling.method == "pade":
        return control.tf(list(num), list(den))
    return control.tf(list(num), list(den), sampling.period)


def plant_coefficients(
    op: OperatingPoint, sampling: SampleHold | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator and denominator of the plant the PI sees (descending powers of s or z).

    Continuous ``b / (s + p)``; ZOH-discretised ``g / (z - a)`` with ``a = exp(-p T)``,
    ``g = (b / p)(1 - a)`` (the exact ``c2d(G, T, "zoh")`` of a first-order lag); or
    ``b / (s + p)`` times the Padé approximant of ``exp(-s T / 2)``.
    """
    if not isinstance(op, OperatingPoint):
        raise ParameterError(f"op = {op!r}: expected an OperatingPoint")
    _check_sampling(sampling)
    b, p = op.gain, op.pole
    if not (math.isfinite(p) and p > 0.0):
        raise ParameterError(f"slip plant pole p = {p!r}: expected p > 0")
    if sampling is None:
        return np.array([b]), np.array([1.0, p])
    if sampling.method == "c2d":
        a = math.exp(-p * sampling.period)
        return np.array([b / p * -math.expm1(-p * sampling.period)]), np.array([1.0, -a])
    num, den = control.pade(sampling.period / 2.0, sampling.pade_order)
    return (np.polymul([b], np.asarray(num, dtype=float)),
            np.polymul([1.0, p], np.asarray(den, dtype=float)))


def sampled_plant(
    op: OperatingPoint, sampling: SampleHold | None = None
) -> control.TransferFunction:
    """The plant G seen by the PI: continuous, ZOH-discretised, or with a Padé delay.

    See :func:`plant_coefficients`; the continuous case is
    :func:`~qprover.slip_loop.minimal_plant`.
    """
    num, den = plant_coefficients(op, sampling)
    return _tf(num, den, sampling)


def _tf(num: NDArray[np.floating], den: NDArray[np.floating], sampling: SampleHold | None
        ) -> control.TransferFunction:
    if sampling is not None and sampling.method == "c2d":
        return control.tf(num, den, sampling.period)
    return control.tf(num, den)


def loop_transfer(
    op: OperatingPoint, gains: PIGains, sampling: SampleHold | None = None
) -> control.TransferFunction:
    """Open loop ``L = C G`` of the slip servo at an operating point.

    Parameters
    ----------
    op : OperatingPoint
        From :func:`~qprover.slip_loop.operating_point`.
    gains : PIGains
        The PI gains.
    sampling : SampleHold, optional
        The hold at the control rate; None for the continuous loop.

    Returns
    -------
    control.TransferFunction
        Dimensionless; discrete-time (``dt = T``) for ``method="c2d"``.
    """
    pn, pd = plant_coefficients(op, sampling)
    cn, cd = pi_coefficients(gains, sampling, op)
    return _tf(np.polymul(cn, pn), np.polymul(cd, pd), sampling)
