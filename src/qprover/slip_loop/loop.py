"""The slip PI (Fig. 9) and the open loop L = C G, continuous or sampled.

The servo of Fig. 9 is ``Gamma = kp e + ki integral(e)``, ``e = s* - s``. At the control
rate it runs as a sample-and-hold loop: s is sampled every ``period`` and the torque held
until the next sample. :class:`SampleHold` models that hold in one of two ways:

* ``method="c2d"``: exact discrete-time analysis. The plant is discretised with a
  zero-order hold (``control.c2d(G, T, "zoh")``) and the PI is discrete,
  ``C(z) = kp + ki T z / (z - 1)`` (``integrator="backward"``: the integral includes the
  current error) or ``kp + ki T / (z - 1)`` (``"forward"``).
* ``method="pade"``: continuous-time analysis with the hold's mean delay T/2 replaced by
  a Padé approximant of order ``pade_order`` (``control.pade``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import control

from .._validation import check_range
from ..errors import ParameterError
from .plant import OperatingPoint, minimal_plant

__all__ = [
    "PIGains",
    "SampleHold",
    "loop_transfer",
    "pi_controller",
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
Integrator = Literal["backward", "forward"]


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
    integrator : {"backward", "forward"}
        Discretisation of the PI's integral (``method="c2d"``).
    """

    period: float
    method: Method = "c2d"
    pade_order: int = 3
    integrator: Integrator = "backward"

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "period",
            check_range("SampleHold", "period", self.period, gt=0.0, le=1.0, unit="s"),
        )
        if self.method not in ("c2d", "pade"):
            raise ParameterError(
                f"SampleHold.method = {self.method!r}: expected 'c2d' or 'pade'"
            )
        if self.integrator not in ("backward", "forward"):
            raise ParameterError(
                f"SampleHold.integrator = {self.integrator!r}: expected 'backward' or 'forward'"
            )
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
        """Short description, e.g. ``"c2d 1000 Hz"`` or ``"pade3 1000 Hz"``."""
        m = "c2d" if self.method == "c2d" else f"pade{self.pade_order}"
        return f"{m} {self.rate_hz:g} Hz"


def sampling_label(sampling: SampleHold | None) -> str:
    """``"continuous"`` for no hold, else :attr:`SampleHold.label`."""
    return "continuous" if sampling is None else sampling.label


def _check_sampling(sampling: SampleHold | None) -> None:
    if sampling is not None and not isinstance(sampling, SampleHold):
        raise ParameterError(f"sampling = {sampling!r}: expected a SampleHold or None")


def pi_controller(
    gains: PIGains, sampling: SampleHold | None = None
) -> control.TransferFunction:
    """The slip PI as a transfer function from slip error [-] to torque [N m].

    Continuous ``C(s) = kp + ki / s`` (also for ``method="pade"``, where the delay sits in
    the plant); discrete for ``method="c2d"`` (see the module docstring).
    """
    if not isinstance(gains, PIGains):
        raise ParameterError(f"gains = {gains!r}: expected a PIGains")
    _check_sampling(sampling)
    kp, ki = gains.kp, gains.ki
    if sampling is None or sampling.method == "pade":
        return control.tf([kp, ki], [1.0, 0.0])
    T = sampling.period
    if sampling.integrator == "backward":
        return control.tf([kp + ki * T, -kp], [1.0, -1.0], T)
    return control.tf([kp, ki * T - kp], [1.0, -1.0], T)


def sampled_plant(
    op: OperatingPoint, sampling: SampleHold | None = None
) -> control.TransferFunction:
    """The plant G seen by the PI: continuous, ZOH-discretised, or with a Padé delay."""
    _check_sampling(sampling)
    G = minimal_plant(op)
    if sampling is None:
        return G
    if sampling.method == "c2d":
        return control.c2d(G, sampling.period, "zoh")
    num, den = control.pade(sampling.period / 2.0, sampling.pade_order)
    return G * control.tf(num, den)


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
    if not isinstance(op, OperatingPoint):
        raise ParameterError(f"op = {op!r}: expected an OperatingPoint")
    return pi_controller(gains, sampling) * sampled_plant(op, sampling)
