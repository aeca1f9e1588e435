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


def test_the_bad_option_is_named_among_good_ones() -> None:
    """Of several options, the one the factory does not take is named; when the error
    does not name one of them (it came from deeper down), every option is listed."""
    from qprover import control

    with pytest.raises(ParameterError, match=r"stack 'model-based/qp': bad option\(s\) "
                       r"\['colour'\]: .*unexpected keyword argument 'colour'"):
        control.get("model-based/qp", s_max=0.8, slip_kp=300.0, colour="red")

    def deep(**kw: object) -> None:
        raise TypeError("inner() got an unexpected keyword argument 'x'")

    reg = Registry("widget", {"deep": deep})
    with pytest.raises(ParameterError, match=r"bad option\(s\) \['a', 'b'\]"):
        reg.build("deep", b=1, a=2)


def test_a_refused_option_is_an_option_error_that_names_it_and_pickles() -> None:
    """The refusal is an :class:`OptionError` (a ParameterError) whose ``names`` are the
    refused options, and they survive a pickle (a dask worker's error comes back so)."""
    import pickle

    from qprover import control
    from qprover.errors import OptionError

    with pytest.raises(OptionError) as info:
        control.get("baseline", low_speed=0.3)
    assert info.value.names == ("low_speed",)
    back = pickle.loads(pickle.dumps(info.value))
    assert type(back) is OptionError and back.names == ("low_speed",)
    assert str(back) == str(info.value)

    def deep(**kw: object) -> None:
        raise TypeError("inner() got an unexpected keyword argument 'x'")

    with pytest.raises(OptionError) as deeper:
        Registry("widget", {"deep": deep}).build("deep", b=1, a=2)
    assert deeper.value.names == ("a", "b")  # none named: every option given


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
