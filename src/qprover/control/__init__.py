"""Controller stacks: the trajectory controller (Eqs. 8-12) and what lies below F*.

Stacks are built by name::

    from qprover import control
    ctrl = control.get("model-based/qp", vehicle, soil, reference, s_max=0.9)
    torques = ctrl.step(t, measurement)

* ``"baseline"``: Eqs. 22-23, ``Gamma = R A_t^+ F*``, no contact model (Section IV-A).
* ``"model-based/<allocator>"``: Section III with any allocator of
  :func:`qprover.allocation.available` (``pinv``, ``closed-form``, ``qp``, ...).

Adding a stack is one module with a class satisfying
:class:`~qprover.control.base.Controller` and one line in :data:`REGISTRY`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from .. import allocation
from ..errors import ParameterError
from ..registry import Registry, options_error
from ..terramechanics import Soil
from ..trajectory.base import Reference
from ..vehicle import VehicleParams
from .adaptive import AdaptiveStack
from .base import Controller
from .baseline import BaselineStack
from .model_based import ModelBasedStack
from .predictive import PredictiveStack
from .slip_servo import SlipPI
from .stack import StackBase
from .tracking import TrackingGains, TrajectoryController, wrap_angle
from .traction import DEFAULT_SLIP_CAP, TractionControl

__all__ = [
    "DEFAULT_SLIP_CAP",
    "REGISTRY",
    "AdaptiveStack",
    "BaselineStack",
    "Controller",
    "ModelBasedStack",
    "PredictiveStack",
    "SlipPI",
    "StackBase",
    "StackFamily",
    "TrackingGains",
    "TractionControl",
    "TrajectoryController",
    "available",
    "get",
    "wrap_angle",
]


def _baseline(
    vehicle: VehicleParams | None, soil: Soil | None, reference: Reference | None,
    allocator: str, **options: Any,
) -> StackBase:
    if allocator:
        raise ParameterError(
            f"stack 'baseline/{allocator}': the baseline has no allocator (it is Eq. 22)"
        )
    return BaselineStack(vehicle, reference, **options)  # the soil is unknown to it


def _per_allocator(cls: Callable[..., StackBase]) -> Callable[..., StackBase]:
    """The factory of a family built on an allocator: ``cls(vehicle, soil, reference,
    allocator=..., **options)`` (:func:`get` has checked the allocator's name)."""

    def factory(vehicle: VehicleParams | None, soil: Soil | None,
                reference: Reference | None, allocator: str, **options: Any) -> StackBase:
        return cls(vehicle, soil, reference, allocator=allocator, **options)

    return factory


class StackFamily(NamedTuple):
    """A registry entry: how to build the stacks of one family."""

    #: ``factory(vehicle, soil, reference, allocator, **options)``.
    factory: Callable[..., StackBase]
    #: True: the family's stacks are ``family/<allocator>`` for every allocator of
    #: :func:`qprover.allocation.available`; False: one stack named ``family``.
    per_allocator: bool


#: family -> its entry. Adding a stack family is one module and one line here.
REGISTRY: Registry[StackFamily] = Registry("stack family", {
    "baseline": StackFamily(_baseline, per_allocator=False),
    "model-based": StackFamily(_per_allocator(ModelBasedStack), per_allocator=True),
    "adaptive": StackFamily(_per_allocator(AdaptiveStack), per_allocator=True),
    "predictive": StackFamily(_per_allocator(PredictiveStack), per_allocator=True),
})


def available() -> list[str]:
    """Names of the stacks: each family's name, or ``family/<a>`` for every allocator."""
    out: list[str] = []
    for family, entry in REGISTRY.items():
        if entry.per_allocator:
            out += [f"{family}/{a}" for a in allocation.available()]
        else:
            out.append(family)
    return out


def get(
    name: str,
    vehicle: VehicleParams | None = None,
    soil: Soil | None = None,
    reference: Reference | None = None,
    **options: Any,
) -> StackBase:
    """Build the stack ``name``.

    Parameters
    ----------
    name : str
        ``"baseline"`` or ``"model-based/<allocator>"`` (see :func:`available`).
    vehicle : VehicleParams, optional
        The rover (default :meth:`VehicleParams.paper`).
    soil : Soil, optional
        The controller's soil estimate (model-based stacks; default the paper's sand).
    reference : Reference, optional
        The path (default: the paper's right bend, ``RightBend.paper()``).
    **options
        Keyword options of :class:`BaselineStack` or :class:`ModelBasedStack`
        (gains, heading, rate_hz, s_max, slip_kp, slip_ki, slip_discretisation,
        allocator_options, sign_speed); unknown ones raise.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the valid names); for an option the
        stack does not take, the subclass :class:`~qprover.errors.OptionError`, which
        names it in ``names``.
    """
    family, _, allocator = name.partition("/")
    entry = REGISTRY.get(family)
    if entry is None or (entry.per_allocator and not allocator):
        raise ParameterError(f"stack {name!r} is unknown: expected one of {available()}")
    if entry.per_allocator and allocator not in allocation.available():
        raise ParameterError(
            f"stack {name!r}: allocator {allocator!r} is unknown: expected one of "
            f"{allocation.available()}")
    try:
        return entry.factory(vehicle, soil, reference, allocator, **options)
    except TypeError as exc:
        raise options_error(f"stack {name!r}", options, exc) from exc
