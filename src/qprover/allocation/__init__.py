"""Force allocation: from the desired body wrench F* to the four wheel drawbar pulls.

Allocators are looked up by name in :data:`REGISTRY`, in the manner of qpsolvers'
solver table::

    from qprover import allocation
    alloc = allocation.get("qp", weights=(1.0, 1.0 / 0.23), backend="osqp")
    res = alloc.allocate(wrench, lateral, lower, upper)

Adding an allocator is one module with a class satisfying
:class:`~qprover.allocation.base.Allocator` and one line in :data:`REGISTRY`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..registry import Registry
from ..vehicle import VehicleParams
from .base import AllocationResult, Allocator
from .exact import SaturatedQPExact
from .pseudo_inverse import ClosedFormAllocator, PseudoInverseAllocator
from .qp import SaturatedQP

__all__ = [
    "REGISTRY",
    "AllocationResult",
    "Allocator",
    "ClosedFormAllocator",
    "PseudoInverseAllocator",
    "SaturatedQP",
    "SaturatedQPExact",
    "available",
    "get",
    "options_of",
]

#: name -> factory(vehicle, **options) returning an Allocator.
REGISTRY: Registry[Callable[..., Allocator]] = Registry("allocator", {
    "pinv": PseudoInverseAllocator,
    "closed-form": ClosedFormAllocator,
    "qp": SaturatedQP,
    "qp-exact": SaturatedQPExact,
})


def available() -> list[str]:
    """Names of the registered allocators."""
    return REGISTRY.names()


def options_of(name: str) -> frozenset[str] | None:
    """The keyword options of the allocator ``name`` (:func:`get`'s ``**options``): its
    constructor's keywords but the vehicle; None for an allocator added from outside
    whose constructor takes ``**options`` without saying where they go.

    Raises
    ------
    ParameterError
        For an unknown name.
    """
    return REGISTRY.options_of(name, 1)


def get(name: str, vehicle: VehicleParams | None = None, **options: Any) -> Allocator:
    """Build the allocator ``name`` for one vehicle's geometry.

    Parameters
    ----------
    name : str
        A key of :data:`REGISTRY` (see :func:`available`).
    vehicle : VehicleParams, optional
        The geometry (a, b); default :meth:`VehicleParams.paper`.
    **options
        Passed to the allocator's constructor; unknown options raise.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the valid ones) or an unknown option.
    """
    REGISTRY.lookup(name)  # an unknown name before the default vehicle is built
    vehicle = vehicle if vehicle is not None else VehicleParams.paper()
    return REGISTRY.build(name, vehicle, **options)  # type: ignore[no-any-return]
