"""Errors raised by the simulator."""

from __future__ import annotations

from typing import Any

from qprover.errors import QproverError

__all__ = ["SimulationError"]


class SimulationError(QproverError, RuntimeError):
    """The simulated state diverged (NaN, inf or beyond a sanity bound).

    The simulator raises it instead of returning garbage, before committing the bad
    step; the simulator itself is left at the last good state.

    Attributes
    ----------
    last_state : object
        Snapshot of the last good state (a :class:`planar_sim.SimState` or
        :class:`planar_sim.OneWheelState`), taken just before the step that diverged.
    """

    def __init__(self, message: str, last_state: Any) -> None:
        super().__init__(message)
        self.last_state = last_state
