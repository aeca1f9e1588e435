"""Controller stacks: the trajectory controller (Eqs. 8-12) and what lies below F*.

Stacks are built by name::

    from qprover import control
    ctrl = control.get("model-based/qp", vehicle, soil, reference, s_max=0.9)
    torques = ctrl.step(t, measurement)

* ``"baseline"``: Eqs. 22-23, ``Gamma = R A_t^+ F*``, no contact model (Section IV-A).
* ``"model-based/<allocator>"``: Section III with any allocator of
  :func:`qprover.allocation.available` (``pinv``, ``closed-form``, ``qp``, ...).

Adding a stack is one module with a class satisfying
:class:`~qprover.control.base.Controller` and one line in :data:`REGISTRY`; the class's
constructor keywords are its options (:func:`options_of`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from .. import allocation
from ..errors import ParameterError
from ..registry import Registry, build_checked, did_you_mean, option_names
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
    "family_options",
    "get",
    "options_of",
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
    #: The class the factory builds: its constructor's keywords are the family's
    #: options (:func:`options_of`).
    stack_class: type[StackBase]


#: family -> its entry. Adding a stack family is one module and one line here.
REGISTRY: Registry[StackFamily] = Registry("stack family", {
    "baseline": StackFamily(_baseline, False, BaselineStack),
    "model-based": StackFamily(_per_allocator(ModelBasedStack), True, ModelBasedStack),
    "adaptive": StackFamily(_per_allocator(AdaptiveStack), True, AdaptiveStack),
    "predictive": StackFamily(_per_allocator(PredictiveStack), True, PredictiveStack),
})

#: What :func:`get` sets itself: the three parts and the allocator (from the name).
_NOT_OPTIONS = frozenset({"vehicle", "soil", "reference", "allocator"})


def available() -> list[str]:
    """Names of the stacks: each family's name, or ``family/<a>`` for every allocator."""
    out: list[str] = []
    for family, entry in REGISTRY.items():
        if entry.per_allocator:
            out += [f"{family}/{a}" for a in allocation.available()]
        else:
            out.append(family)
    return out


def _entry(name: str) -> StackFamily:
    """The registry entry of the stack ``name``, its allocator's name checked."""
    family, _, allocator = name.partition("/")
    entry = REGISTRY.get(family)
    if entry is None or (entry.per_allocator and not allocator):
        raise ParameterError(f"stack {name!r} is unknown{did_you_mean(name, available())}: "
                             f"expected one of {available()}")
    if entry.per_allocator and allocator not in allocation.available():
        raise ParameterError(
            f"stack {name!r}: allocator {allocator!r} is unknown"
            f"{did_you_mean(allocator, allocation.available())}: expected one of "
            f"{allocation.available()}")
    return entry


def family_options() -> dict[str, frozenset[str] | None]:
    """Each stack family's options (:func:`options_of`), by family name; None for a
    family whose class does not say what it takes."""
    out: dict[str, frozenset[str] | None] = {}
    for family, entry in REGISTRY.items():
        names = option_names(entry.stack_class)
        out[family] = None if names is None else names - _NOT_OPTIONS
    return out


def options_of(name: str) -> frozenset[str] | None:
    """The keyword options the stack ``name`` takes (:func:`get`'s ``**options``).

    They are its class's constructor keywords (:func:`qprover.registry.option_names`),
    without the vehicle, the soil, the reference and the allocator, which :func:`get`
    sets. A tool that gives one set of options to several stacks (``qprover compare``)
    asks this which of them a stack takes, before it builds any. None for a family added
    from outside whose class takes ``**options`` without saying where they go (then
    :func:`get` passes the options on unchecked).

    Raises
    ------
    ParameterError
        For an unknown stack name.
    """
    _entry(name)  # an unknown name, or allocator, raises
    return family_options()[name.partition("/")[0]]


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
        Keyword options of the stack's class (:class:`BaselineStack`,
        :class:`ModelBasedStack`, ...; :func:`options_of` lists them); unknown ones
        raise before anything is built.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the valid names); for an option the
        stack does not take, the subclass :class:`~qprover.errors.OptionError`, which
        names it in ``names`` (the message gives the closest option the stack takes,
        where one is close, and lists them all).
    """
    return build_checked(f"stack {name!r}", _entry(name).factory, options_of(name), vehicle,
                         soil, reference, name.partition("/")[2], **options)
