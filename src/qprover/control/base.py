"""The controller protocol that the closed-loop host calls.

A controller stack maps a sensor :class:`~qprover.measurement.Measurement` to the four
motor torques [N m]. It runs at its own rate (default 1 kHz); the host calls
:meth:`Controller.step` once per control period and holds the torques in between.
After each step, :attr:`Controller.diagnostics` holds what the stack computed (the
desired wrench, the allocation, desired slips, ...) for logging.

Two optional members make logging cheaper; the host uses them when present. A stack
with ``LOG_FIELDS`` (names) and ``log_values()`` (the same values as floats, in that
order) is logged without building its diagnostics dict at every step; with
``log_into(row, start)`` too, which writes those values into ``row[start:]`` of a
float64 array, the host builds no row list at all (the built-in stacks have all
three; :class:`~qprover.control.stack.StackBase`).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ..measurement import Measurement

__all__ = ["Controller"]


@runtime_checkable
class Controller(Protocol):
    """A controller stack: sensors in, four motor torques out."""

    name: str
    rate_hz: float

    def reset(self) -> None:
        """Clear every integrator and memory, as at t = 0."""
        ...

    def step(self, t: float, measurement: Measurement) -> NDArray[np.float64]:
        """Return the four motor torques [N m] for this control period."""
        ...

    @property
    def diagnostics(self) -> dict[str, Any]:
        """What the last step computed, as plain floats and (4,) arrays, for the log."""
        ...
