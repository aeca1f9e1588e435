"""Frequency-response data of slip loops, kept apart from drawing (see ``plots``).

In the manner of python-control's ``*_response`` / ``*_plot`` split: the functions here
return a :class:`LoopResponse` (numbers only), and :mod:`qprover.slip_loop.plots` draws it.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..terramechanics import SLIP_SPEED_FLOOR, Soil
from ..validation import as_finite_array
from ..vehicle import VehicleParams
from ._freq import Rational, frequency_grid
from .loop import PIGains, SampleHold, loop_transfer, sampling_label
from .margins import LoopMargins, loop_margins
from .plant import operating_point

__all__ = ["LoopResponse", "loop_response", "lti_response"]


@dataclass(frozen=True)
class LoopResponse:
    """The frequency response of one open loop and its margins.

    Attributes
    ----------
    label : str
        Legend text.
    omega : ndarray
        Frequencies [rad/s], increasing.
    L : ndarray
        Open-loop response L(j omega) [-], complex.
    margins : LoopMargins
        Margins of the same loop.
    dt : float
        Sampling period [s]; 0 for a continuous loop.
    """

    label: str
    omega: NDArray[np.float64]
    L: NDArray[np.complex128]
    margins: LoopMargins
    dt: float

    @property
    def S(self) -> NDArray[np.complex128]:
        """Sensitivity 1 / (1 + L)."""
        return np.asarray(1.0 / (1.0 + self.L))

    @property
    def T(self) -> NDArray[np.complex128]:
        """Complementary sensitivity L / (1 + L)."""
        return np.asarray(self.L / (1.0 + self.L))

    @property
    def magnitude_db(self) -> NDArray[np.float64]:
        """20 log10 |L| [dB]."""
        return np.asarray(20.0 * np.log10(np.abs(self.L)))

    @property
    def phase_deg(self) -> NDArray[np.float64]:
        """Unwrapped phase of L [deg]."""
        return np.asarray(np.degrees(np.unwrap(np.angle(self.L))))


def lti_response(
    loop: control.LTI, *, label: str = "", omega: NDArray[np.float64] | None = None
) -> LoopResponse:
    """Frequency response and margins of any SISO open loop.

    Parameters
    ----------
    loop : control.LTI
        The open loop (continuous or discrete).
    label : str
        Legend text.
    omega : array, optional
        Frequencies [rad/s]; default the grid of :func:`loop_margins`.
    """
    R = Rational.of(loop)
    w = frequency_grid(R) if omega is None else as_finite_array("omega", omega)
    if w.ndim != 1 or np.any(w <= 0.0):
        raise ParameterError("omega: expected a 1-d array of frequencies > 0 [rad/s]")
    return LoopResponse(
        label=label, omega=w, L=R(w), margins=loop_margins(loop, omega=omega), dt=R.dt
    )


def loop_response(
    vehicle: VehicleParams,
    soil: Soil,
    v0: float,
    s0: float,
    gains: PIGains,
    sampling: SampleHold | None = None,
    *,
    omega: NDArray[np.float64] | None = None,
    label: str | None = None,
    floor: float = SLIP_SPEED_FLOOR,
) -> LoopResponse:
    """Frequency response of the slip PI loop at one operating point.

    Parameters are as in :func:`~qprover.slip_loop.analyze`; ``label`` defaults to the
    operating point, the gains and the sampling.
    """
    op = operating_point(vehicle, soil, v0, s0, floor=floor)
    if label is None:
        label = (
            f"v0={op.v0:g} m/s, s0={op.s0:g}, kp={gains.kp:g}, ki={gains.ki:g}, "
            f"{sampling_label(sampling)}"
        )
    return lti_response(loop_transfer(op, gains, sampling), label=label, omega=omega)
