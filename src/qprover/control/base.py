"""The controller protocol that the closed-loop host calls.

A controller stack maps a sensor :class:`~qprover.measurement.Measurement` to the four
motor torques [N m]. It runs at its own rate (default 1 kHz); the host calls
:meth:`Controller.step` once per control period and holds the torques in between.
After each step, :attr:`Controller.diagnostics` holds what the stack computed (the
desired wrench, the allocation, desired slips, ...) for logging.

The host logs every stack one way: through the two logging members of
:class:`LoggedController`, ``LOG_FIELDS`` (the names of the logged values) and
``log_into(row, start)`` (which writes them into ``row[start:]`` of a float64 array).
The built-in stacks have both (:class:`~qprover.control.stack.StackBase`, compiled for
the model-based stacks). A controller with only :attr:`Controller.diagnostics` gets
them from :func:`as_logged`, which wraps it in a :class:`DiagnosticsLog`.

A host may also run many periods of a built-in stack in one compiled call of its own
(the simulator's runner does, ``planar_sim.compiled_loop``). It asks the stack's
``loop_plan()`` for a :class:`LoopPlan` (None: run every period through :meth:`step`),
hands back what its periods changed with ``record_loop(...)``, and finishes with
``finish_period(t, measurement, code)`` a period that stopped after its first layer, or
with ``finish_tail(t, measurement, code)`` one whose tail handed the rest back
(:class:`~qprover.control.stack.StackBase`, ``ModelBasedStack``, ``AdaptiveStack``).
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ..measurement import Measurement

__all__ = ["Controller", "DiagnosticsLog", "LoggedController", "LoopPlan", "as_logged"]


class LoopPlan(NamedTuple):
    """What a host's compiled loop needs to run a stack's periods itself
    (``StackBase.loop_plan``).

    ``args`` is the stack's fused period's argument struct (``control.period``: a
    ``PeriodArgs``, an ``AdaptiveArgs`` or a ``BaselineArgs``); ``pinv`` .. ``low_speed`` are
    :func:`~qprover.control.period.stack_period`'s (the baseline's: ``True, False, 0,
    False, -inf``); then the stack's ``integrator_hold``, its "saturated" flag and
    fallback count now, and the projector's arc position [m].
    """

    args: Any
    pinv: bool
    hot: bool
    walk: int
    exhaustive: bool
    low_speed: float
    hold: bool
    saturated: bool
    fallbacks: int
    s_proj: float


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


@runtime_checkable
class LoggedController(Controller, Protocol):
    """A :class:`Controller` with the two logging members the host calls at every step."""

    #: Names of the logged values, in the order :meth:`log_into` writes them (valid
    #: after the first :meth:`step`).
    LOG_FIELDS: tuple[str, ...]

    def log_into(self, row: NDArray[np.float64], start: int) -> None:
        """Write the last step's values into ``row[start : start + len(LOG_FIELDS)]``."""
        ...


class DiagnosticsLog:
    """The logging members for a controller that has only ``diagnostics``.

    Its fields are the scalar entries of the first step's diagnostics and its (4,)
    arrays as ``name_1 .. name_4`` (entries named ``torques`` or listed in ``skip`` are
    left out); later steps are written in the same order.

    Parameters
    ----------
    controller : Controller
        The wrapped controller; ``name``, ``rate_hz``, ``reset``, ``step`` and
        ``diagnostics`` are passed through.
    skip : iterable of str
        Diagnostics keys not to log (non-numeric entries are never logged).
    """

    def __init__(self, controller: Controller, skip: tuple[str, ...] = ()) -> None:
        self.controller = controller
        self._skip = frozenset(skip) | {"torques"}
        self._keys: list[tuple[str, bool]] | None = None
        self._fields: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The wrapped controller's name."""
        return self.controller.name

    @property
    def rate_hz(self) -> float:
        """The wrapped controller's rate [Hz]."""
        return self.controller.rate_hz

    @property
    def diagnostics(self) -> dict[str, Any]:
        """The wrapped controller's diagnostics."""
        return self.controller.diagnostics

    def reset(self) -> None:
        """Reset the wrapped controller."""
        self.controller.reset()

    def step(self, t: float, measurement: Measurement) -> NDArray[np.float64]:
        """The wrapped controller's step."""
        return self.controller.step(t, measurement)

    @property
    def LOG_FIELDS(self) -> tuple[str, ...]:
        """The logged fields, from the diagnostics at the first call (after a step)."""
        if self._keys is None:
            keys: list[tuple[str, bool]] = []
            fields: list[str] = []
            for key, v in self.controller.diagnostics.items():
                if key in self._skip:
                    continue
                if isinstance(v, np.ndarray) and v.shape == (4,):
                    keys.append((key, True))
                    fields += [f"{key}_{i}" for i in range(1, 5)]
                elif isinstance(v, bool | int | float | np.floating | np.integer):
                    keys.append((key, False))
                    fields.append(key)
            self._keys = keys
            self._fields = tuple(fields)
        return self._fields

    def log_into(self, row: NDArray[np.float64], start: int) -> None:
        """Write the diagnostics' logged values into ``row[start:]``."""
        if self._keys is None:
            self.LOG_FIELDS  # noqa: B018 - fixes the keys
        diag = self.controller.diagnostics
        j = start
        for key, is_vec in self._keys or ():
            v = diag[key]
            if is_vec:
                row[j:j + 4] = v
                j += 4
            else:
                row[j] = float(v)
                j += 1


def as_logged(controller: Controller, skip: tuple[str, ...] = ()) -> LoggedController:
    """``controller`` itself when it has ``LOG_FIELDS`` and ``log_into``, else a
    :class:`DiagnosticsLog` around it (``skip``: diagnostics keys not to log)."""
    if callable(getattr(controller, "log_into", None)) and hasattr(controller, "LOG_FIELDS"):
        return controller  # type: ignore[return-value]
    return DiagnosticsLog(controller, skip)  # type: ignore[return-value]
