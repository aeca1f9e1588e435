"""The stall recovery's rule: when, and how much, the low-speed allocator acts.

A model-based stack with ``low_speed_allocator_options`` allocates with a second
allocator (by default a forward-force priority) while the rover is nearly stopped
although its reference moves: the stall in a tight bend, where the rover cannot pivot
(``docs/control.md``). This module holds that rule once; the stacks, the compiled period
and the studies that read a run's log all use it.

The recovery's weight w in [0, 1] mixes the two allocations,
``DP* = (1 - w) DP*_main + w DP*_slow``:

- ``blend = 0`` (the default; the rule of the earlier releases): w = 1 while
  ``|vx| < low_speed < v_ref``, else 0. The allocator switches.
- ``blend > 0`` [m/s]: a band of that width below ``low_speed``. While
  ``|vx| < low_speed < v_ref``, w = min(1, (low_speed - |vx|) / blend), else 0: w = 1
  below ``low_speed - blend`` and falls linearly to 0 at ``low_speed``.

Where the recovery acts does not depend on ``blend``: the compiled period
(:func:`~qprover.control.period.stack_period`) hands every period with
``|vx| < low_speed < v_ref`` to the Python layers, which compute the weight here.

Both allocations lie in the box ``lower <= DP <= upper``, so their mix does too; its
wrench is the same mix of the two allocations' wrenches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..validation import check_range

__all__ = ["StallRecovery"]


@dataclass(frozen=True)
class StallRecovery:
    """When the low-speed allocator acts, and with which weight.

    Parameters
    ----------
    low_speed : float
        Speed [m/s] below which the recovery acts; > 0.
    blend : float
        Width [m/s] of the band below ``low_speed`` over which the weight grows from 0 to
        1 (default 0: the allocator switches at ``low_speed``); at most ``low_speed``.
    """

    low_speed: float
    blend: float = 0.0

    def __post_init__(self) -> None:
        check_range("StallRecovery", "low_speed", self.low_speed, gt=0.0, unit="m/s")
        check_range("StallRecovery", "blend", self.blend, ge=0.0, unit="m/s")
        if self.blend > self.low_speed:
            raise ParameterError(
                f"StallRecovery.blend = {self.blend!r} m/s: expected at most low_speed "
                f"= {self.low_speed!r} m/s (the band lies below low_speed, at speeds >= 0)")

    def weight(self, vx: float, v_ref: float) -> float:
        """The weight w [-] of the low-speed allocation at forward speed ``vx`` [m/s] with
        the reference's speed ``v_ref`` [m/s] (module docstring)."""
        speed = abs(vx)
        if not speed < self.low_speed < v_ref:
            return 0.0
        if self.blend == 0.0:
            return 1.0
        return min(1.0, (self.low_speed - speed) / self.blend)

    def weights(self, vx: ArrayLike, v_ref: ArrayLike) -> NDArray[np.float64]:
        """:meth:`weight` over arrays (e.g. a log's ``meas_vx`` and ``ctrl_v_ref``)."""
        return np.asarray(np.vectorize(self.weight, otypes=[float])(vx, v_ref), dtype=float)
