"""The one registry type behind allocators, references, stack families and back ends."""

from __future__ import annotations

import pytest

from qprover import allocation, control, trajectory
from qprover.allocation.backends import BACKENDS
from qprover.errors import ParameterError
from qprover.registry import Registry


def test_lookup_names_the_kind_and_the_choices() -> None:
    reg = Registry("widget", {"a": int, "b": float})
    assert reg.names() == ["a", "b"] and reg.lookup("b") is float
    with pytest.raises(ParameterError,
                       match=r"widget 'c' is unknown: expected one of \['a', 'b'\]"):
        reg.lookup("c")


def test_build_turns_a_bad_option_into_a_named_error() -> None:
    reg = Registry("widget", {"int": int})
    assert reg.build("int", "7") == 7
    with pytest.raises(ParameterError, match=r"widget 'int': bad option\(s\) \['colour'\]"):
        reg.build("int", "7", colour="red")


def test_adding_an_entry_is_one_line() -> None:
    reg = Registry("widget", {})
    reg["new"] = str
    assert reg.names() == ["new"] and reg.build("new", 3) == "3"


def test_every_registry_of_the_package_is_one() -> None:
    for reg, kind in ((allocation.REGISTRY, "allocator"), (trajectory.REGISTRY, "reference"),
                      (control.REGISTRY, "stack family"), (BACKENDS, "backend")):
        assert isinstance(reg, Registry) and reg.kind == kind
    assert allocation.available() == ["pinv", "closed-form", "qp", "qp-exact"]
    with pytest.raises(ParameterError, match="allocator 'nope' is unknown"):
        allocation.get("nope")
    with pytest.raises(ParameterError, match="reference 'nope' is unknown"):
        trajectory.get("nope")
    with pytest.raises(ParameterError, match=r"allocator 'qp': bad option\(s\) \['colour'\]"):
        allocation.get("qp", colour="red")
