"""The rover's sensors: what :meth:`planar_sim.Simulator.measure` reports.

Five sensors, each with its own :class:`Noise` (Gaussian noise, a constant bias and a
quantisation step, in the sensor's unit):

- ``encoders``: the four wheel spin rates omega_i [rad/s];
- ``ground_velocity``: G's ground velocity (vx, vy) in the body frame [m/s], a Doppler
  radar as the paper's Section III-C plans;
- ``yaw_rate``: the yaw rate [rad/s] (gyro);
- ``position``: G's position (x, y) in the world frame [m];
- ``heading``: the heading psi [rad], unwrapped (continuous, not folded into (-pi, pi]).

A reading is ``quantise(true + bias + sigma * N(0, 1))`` with
``quantise(u) = q * floor(u / q + 1/2)``, the nearest level with halves rounded up
(no quantisation when ``q = 0``). Each channel of a
sensor (four encoders, two velocity axes, two position axes) draws its own noise with
the same parameters. The draws come from one ``numpy.random.Generator`` in a fixed
order (encoders 1-4, vx, vy, yaw rate, x, y, psi, skipping noiseless sensors), so a
seeded run is repeatable. :meth:`SensorModel.ideal`, the default, reports the exact
state and draws nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from qprover.errors import ParameterError
from qprover.measurement import Measurement
from qprover.validation import check_finite, check_range

__all__ = ["Noise", "SensorModel"]

_tuple_new = tuple.__new__


@dataclass(frozen=True, slots=True)
class Noise:
    """Noise model of one sensor (every value in the sensor's own unit).

    Parameters
    ----------
    sigma : float
        Standard deviation of the additive Gaussian noise, ``sigma >= 0``.
    bias : float
        Constant offset added to every reading.
    quantum : float
        Quantisation step, ``quantum >= 0``; 0 means no quantisation.
    """

    sigma: float = 0.0
    bias: float = 0.0
    quantum: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", check_range("Noise", "sigma", self.sigma, ge=0.0))
        object.__setattr__(self, "bias", check_finite("Noise", "bias", self.bias))
        object.__setattr__(self, "quantum", check_range("Noise", "quantum", self.quantum, ge=0.0))

    @property
    def is_ideal(self) -> bool:
        """True when the sensor reports the exact value."""
        return self.sigma == 0.0 and self.bias == 0.0 and self.quantum == 0.0

    def apply(self, value: float, draw: float = 0.0) -> float:
        """One reading of ``value``, given a standard normal ``draw``."""
        u = value + self.bias + self.sigma * draw
        q = self.quantum
        return q * math.floor(u / q + 0.5) if q > 0.0 else u


_SENSORS = ("encoders", "ground_velocity", "yaw_rate", "position", "heading")
_CHANNELS = {"encoders": 4, "ground_velocity": 2, "yaw_rate": 1, "position": 2, "heading": 1}


@dataclass(frozen=True)
class SensorModel:
    """The noise of each of the rover's sensors.

    Parameters
    ----------
    encoders : Noise
        Wheel encoders [rad/s], applied to each wheel independently.
    ground_velocity : Noise
        Doppler ground-velocity sensor [m/s], body frame, each axis independently.
    yaw_rate : Noise
        Gyro [rad/s].
    position : Noise
        Localisation of G [m], each axis independently.
    heading : Noise
        Heading [rad].

    Examples
    --------
    >>> from planar_sim.sensors import Noise, SensorModel
    >>> model = SensorModel(encoders=Noise(sigma=0.05, quantum=0.01))
    >>> model.is_ideal
    False
    """

    encoders: Noise = field(default_factory=Noise)
    ground_velocity: Noise = field(default_factory=Noise)
    yaw_rate: Noise = field(default_factory=Noise)
    position: Noise = field(default_factory=Noise)
    heading: Noise = field(default_factory=Noise)
    # How many standard normal draws one measurement takes.
    _n_draws: int = field(init=False, repr=False, compare=False, default=0)
    _ideal: bool = field(init=False, repr=False, compare=False, default=True)

    def __post_init__(self) -> None:
        n = 0
        for name in _SENSORS:
            value = getattr(self, name)
            if not isinstance(value, Noise):
                raise ParameterError(
                    f"SensorModel.{name} = {value!r}: expected a planar_sim.sensors.Noise"
                )
            if value.sigma > 0.0:
                n += _CHANNELS[name]
        object.__setattr__(self, "_n_draws", n)
        object.__setattr__(self, "_ideal", all(getattr(self, k).is_ideal for k in _SENSORS))

    @classmethod
    def ideal(cls) -> SensorModel:
        """Perfect sensors: the exact state, no random draws."""
        return cls()

    @property
    def is_ideal(self) -> bool:
        """True when every sensor is ideal."""
        return self._ideal

    def read(
        self,
        rng: np.random.Generator | None,
        t: float,
        x: float,
        y: float,
        psi: float,
        vx: float,
        vy: float,
        yaw_rate: float,
        wheel_speeds: Sequence[float] | NDArray[np.float64],
    ) -> Measurement:
        """One measurement of the true state.

        Parameters
        ----------
        rng : numpy.random.Generator or None
            Source of the Gaussian draws; may be None only for a model without
            Gaussian noise.
        t : float
            Time [s].
        x, y, psi : float
            True pose: position [m] (world frame) and heading [rad].
        vx, vy : float
            True ground velocity of G in the body frame [m/s].
        yaw_rate : float
            True yaw rate [rad/s].
        wheel_speeds : sequence of 4 floats
            True wheel spin rates [rad/s].

        Returns
        -------
        Measurement
            The readings.
        """
        if self._n_draws == 0:
            if self._ideal:  # the hot path: the named tuple without its Python __new__
                return _tuple_new(  # type: ignore[no-any-return]
                    Measurement,
                    (t, x, y, psi, vx, vy, yaw_rate, np.array(wheel_speeds, dtype=float)),
                )
            draws: list[float] = []
        else:
            if rng is None:
                raise ParameterError(
                    "SensorModel.read: rng = None, but the model has Gaussian noise: "
                    "expected a numpy.random.Generator"
                )
            draws = rng.standard_normal(self._n_draws).tolist()
        it = iter(draws)

        def channel(noise: Noise, value: float) -> float:
            return noise.apply(value, next(it) if noise.sigma > 0.0 else 0.0)

        enc = self.encoders
        w = [channel(enc, float(v)) for v in wheel_speeds]
        gv = self.ground_velocity
        m_vx = channel(gv, vx)
        m_vy = channel(gv, vy)
        m_r = channel(self.yaw_rate, yaw_rate)
        pos = self.position
        m_x = channel(pos, x)
        m_y = channel(pos, y)
        m_psi = channel(self.heading, psi)
        return Measurement(
            t=t, x=m_x, y=m_y, psi=m_psi, vx=m_vx, vy=m_vy, yaw_rate=m_r,
            wheel_speeds=np.array(w, dtype=float),
        )

