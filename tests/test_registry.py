"""The one registry type behind allocators, references, stack families and back ends."""

from __future__ import annotations

import pytest

from qprover import allocation, control, trajectory
from qprover.allocation.backends import BACKENDS
from qprover.errors import ParameterError, QproverError
from qprover.registry import Registry, did_you_mean, option_names, passes_options_to_base


def test_lookup_names_the_kind_and_the_choices() -> None:
    reg = Registry("widget", {"a": int, "b": float})
    assert reg.names() == ["a", "b"] and reg.lookup("b") is float
    with pytest.raises(ParameterError,
                       match=r"widget 'c' is unknown: expected one of \['a', 'b'\]"):
        reg.lookup("c")


@pytest.mark.parametrize(("call", "said"), [
    (lambda: trajectory.get("cirle"), "reference 'cirle' is unknown (did you mean 'circle'?)"),
    (lambda: allocation.get("qpp"), "allocator 'qpp' is unknown (did you mean 'qp'?)"),
    (lambda: control.get("model-basd/qp"),
     "stack 'model-basd/qp' is unknown (did you mean 'model-based/qp'?)"),
    (lambda: control.get("model-based/pniv"),
     "allocator 'pniv' is unknown (did you mean 'pinv'?)"),
])
def test_a_misspelt_name_gets_the_closest_one(call, said) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ParameterError) as info:
        call()
    assert said in str(info.value) and "expected one of [" in str(info.value)


def test_a_misspelt_soil_or_scenario_gets_the_closest_one() -> None:
    from planar_sim.scenario import ScenarioError, load_scenario
    from qprover.terramechanics import get_preset

    with pytest.raises(ParameterError, match=r"'lete-snd' is unknown \(did you mean "
                                             r"'lete-sand'\?\): expected one of"):
        get_preset("lete-snd")
    with pytest.raises(ScenarioError, match=r"scenario 'paper-right-bnd' is unknown \(did you "
                                            r"mean 'paper-right-bend'\?\): expected a file"):
        load_scenario("paper-right-bnd")
    with pytest.raises(ScenarioError, match=r"unknown soil preset 'lete-snd' \(did you mean "
                                            r"'lete-sand'\?\)"):
        load_scenario("straight", ['terrain.soil.preset="lete-snd"'])


def test_build_turns_a_bad_option_into_a_named_error() -> None:
    reg = Registry("widget", {"int": int})
    assert reg.build("int", "7") == 7
    with pytest.raises(ParameterError, match=r"widget 'int': bad option\(s\) \['colour'\]"):
        reg.build("int", "7", colour="red")


def test_the_bad_option_is_named_among_good_ones() -> None:
    """Of several options, the one the stack does not take is named, with the closest one
    it takes and the list of them; when the factory's signature cannot tell (it takes
    ``**options``) and its error does not name an option given, every option is listed."""
    from qprover import control

    with pytest.raises(ParameterError, match=r"^stack 'model-based/qp' takes no option "
                       r"'colour': expected some of \['allocator_options', 'gains', .*"
                       r"'static_band'\]$"):
        control.get("model-based/qp", s_max=0.8, slip_kp=300.0, colour="red")
    with pytest.raises(ParameterError, match=r"^stack 'predictive/qp' takes no option "
                       r"'horizon' \(did you mean 'horizon_s'\?\), 'plan_hld' \(did you "
                       r"mean 'plan_hold'\?\): expected"):
        control.get("predictive/qp", horizon=1.0, plan_hld="ramp")
    with pytest.raises(ParameterError, match=r"^allocator 'qp' takes no option 'wieghts' "
                       r"\(did you mean 'weights'\?\): expected some of \['backend', "):
        allocation.get("qp", wieghts=[1.0, 4.0])

    def deep(**kw: object) -> None:
        raise TypeError("inner() got an unexpected keyword argument 'x'")

    reg = Registry("widget", {"deep": deep})
    with pytest.raises(ParameterError, match=r"bad option\(s\) \['a', 'b'\]"):
        reg.build("deep", b=1, a=2)


def test_a_type_error_inside_a_factory_whose_options_are_known_is_not_an_option_error(
) -> None:
    """Options are checked against the signature before the call; a TypeError from inside
    a factory that takes the options given is a fault of its own and comes out as it is
    (it used to be reported as a bad option, naming every option given)."""
    def broken(vehicle: object, *, weights: object = None) -> None:
        raise TypeError("unsupported operand type(s) for +: 'NoneType' and 'int'")

    reg = Registry("widget", {"broken": broken})
    with pytest.raises(TypeError, match="unsupported operand") as info:
        reg.build("broken", None, weights=1)
    assert not isinstance(info.value, ParameterError)
    with pytest.raises(ParameterError, match=r"widget 'broken' takes no option 'vehicle'"):
        reg.build("broken", None, vehicle=2)  # the positional argument is not an option


def test_option_names_follow_a_constructor_that_passes_its_options_on() -> None:
    """A class's options are its ``__init__``'s keywords, and, where it marks its
    ``**options`` as passed to its base (``PASSES_OPTIONS_TO_BASE``), its base's; an
    unmarked ``**options`` cannot tell (it may go anywhere: a path family's go to its
    parameter dataclass, not to its base); a class may declare its options itself."""
    class Base:
        def __init__(self, a: int, *, b: int = 0) -> None: ...

    @passes_options_to_base
    class Child(Base):
        def __init__(self, a: int, *, c: int = 0, **options: object) -> None: ...

    class Marked(Base):  # the decorator's attribute, set by hand
        PASSES_OPTIONS_TO_BASE = True

        def __init__(self, a: int, *, e: int = 0, **options: object) -> None: ...

    class Unmarked(Base):
        def __init__(self, a: int, *, c: int = 0, **options: object) -> None: ...

    class Sealed(Base):
        def __init__(self, a: int, *, d: int = 0) -> None: ...

    class Declared(Base):
        @classmethod
        def declared_options(cls) -> frozenset[str]:
            return frozenset({"x"})

        def __init__(self, **options: object) -> None: ...

    def fn(x: int, y: int = 0, *args: int, z: int = 0) -> None: ...

    def loose(x: int, **options: object) -> None: ...

    assert option_names(Base) == {"a", "b"}
    assert option_names(Child) == {"a", "b", "c"} and Child.PASSES_OPTIONS_TO_BASE is True
    assert option_names(Marked) == {"a", "b", "e"}
    assert option_names(Unmarked) is None
    assert option_names(Sealed) == {"a", "d"}  # does not pass on: Base's b is not its
    assert option_names(Declared) == {"x"}
    assert option_names(fn) == {"x", "y", "z"}
    assert option_names(loose) is None
    assert option_names(int) is None  # no signature of its own to read


def test_a_path_family_takes_its_parameters_fields() -> None:
    """A family's ``**params`` are its parameter dataclass's fields (not its base
    ``PathReference``'s path, profile and windows), through the registry too."""
    from dataclasses import fields

    for name in trajectory.available():
        cls = trajectory.REGISTRY[name]
        assert trajectory.REGISTRY.options_of(name) == {f.name for f in fields(cls.PARAMS)}
    assert trajectory.REGISTRY.build("circle", radius=3.0).params.radius == 3.0
    with pytest.raises(ParameterError, match=r"^reference 'circle' takes no option 'radiuss' "
                                             r"\(did you mean 'radius'\?\)"):
        trajectory.REGISTRY.build("circle", radiuss=3.0)
    with pytest.raises(ParameterError, match=r"^CircleParams has no parameter 'radiuss' "
                                             r"\(did you mean 'radius'\?\): expected some"):
        trajectory.get("circle", radiuss=3.0)


def test_options_of_every_stack_and_allocator() -> None:
    """The families built on the model-based stack take its options and their own; the
    baseline only the trajectory controller's; the vehicle, soil, reference and allocator
    are never options (get sets them)."""
    base = control.options_of("baseline")
    assert base == {"gains", "heading", "rate_hz", "integrator_hold"}
    mb = control.options_of("model-based/qp")
    assert base < mb and {"s_max", "slip_kp", "low_speed", "allocator_options"} <= mb
    ad, pr = control.options_of("adaptive/pinv"), control.options_of("predictive/qp")
    assert mb < ad and {"estimator_options", "rebuild_hz", "excitation"} <= ad
    assert mb < pr and {"horizon_s", "plan_hold", "osqp_settings"} <= pr
    assert not (ad - mb) & (pr - mb)
    for name in control.available():
        assert not {"vehicle", "soil", "reference", "allocator"} & control.options_of(name)
    assert allocation.options_of("pinv") == allocation.options_of("closed-form") == set()
    assert allocation.options_of("qp-exact") == {"weights", "regularization"}
    assert {"weights", "backend", "backend_options"} <= allocation.options_of("qp")
    with pytest.raises(ParameterError, match="stack 'model-based' is unknown"):
        control.options_of("model-based")
    with pytest.raises(ParameterError, match="allocator 'nope' is unknown"):
        allocation.options_of("nope")


def test_did_you_mean_offers_a_close_name_or_nothing() -> None:
    assert did_you_mean("plan_hld", ["plan_hold", "horizon_s"]) == " (did you mean 'plan_hold'?)"
    assert did_you_mean("colour", ["plan_hold", "horizon_s"]) == ""
    # one edit in five letters or more: offered; an unrelated name of a like shape: not
    for typo, name in (("wieghts", "weights"), ("abcde", "abcdf"), ("abcd", "abcde"),
                       ("bacde", "abcde"), ("rate", "rate_hz"), ("s_mx", "s_max")):
        assert did_you_mean(typo, [name, "horizon_s"]) == f" (did you mean {name!r}?)"
    assert did_you_mean("not_a_setting", ["warm_starting", "max_iter"]) == ""
    # the one name a short form begins (three letters or more)
    assert did_you_mean("mem", ["memory", "functions", "api"]) == " (did you mean 'memory'?)"
    assert did_you_mean("me", ["memory", "functions", "api"]) == ""
    assert did_you_mean("eps", ["eps_abs", "eps_rel"]) == ""  # two begin with it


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
    with pytest.raises(ParameterError, match=r"allocator 'qp' takes no option 'colour'"):
        allocation.get("qp", colour="red")


def test_a_family_added_from_outside_that_does_not_say_its_options_still_builds(
        monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A stack family registered from outside, whose class takes ``**options`` without
    saying where they go, has no readable options (None); ``get`` then passes its options
    on unchecked, its own TypeError naming a bad one, and the scenario runner leaves its
    ``[controller.options]`` to it."""
    from planar_sim.runner import check_stack_options
    from planar_sim.scenario import load_scenario
    from qprover.control import BaselineStack, StackFamily
    from qprover.errors import OptionError

    class Loose(BaselineStack):
        def __init__(self, vehicle=None, reference=None, **options):  # type: ignore[no-untyped-def]
            extra = options.pop("extra", None)
            super().__init__(vehicle, reference, **options)
            self.extra = extra

    def factory(vehicle, soil, reference, allocator, **options):  # type: ignore[no-untyped-def]
        return Loose(vehicle, reference, **options)

    monkeypatch.setitem(control.REGISTRY, "loose", StackFamily(factory, False, Loose))
    assert "loose" in control.available()
    assert control.options_of("loose") is None and control.family_options()["loose"] is None
    assert control.get("loose", extra=3, rate_hz=500.0).extra == 3
    with pytest.raises(OptionError) as info:
        control.get("loose", colour="red")
    assert info.value.names == ("colour",)
    sc = load_scenario("straight", ["controller.options.extra=3"])
    check_stack_options(sc, "loose")  # not checked: the family does not say
    with pytest.raises(QproverError, match=r"controller\.options\.extra is not an option of"):
        check_stack_options(sc, "model-based/qp")  # no family that says takes it
