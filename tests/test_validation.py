"""The shared checks of inputs: a stack's measurement check and the bounds check of every
parameter (qprover.measurement.checked_wheel_speeds, qprover.validation.check_range)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qprover.errors import ParameterError
from qprover.measurement import Measurement, checked_wheel_speeds
from qprover.validation import check_finite, check_range, four


def _m(**over: object) -> Measurement:
    values: dict[str, object] = dict(t=0.5, x=1.0, y=-2.0, psi=0.3, vx=0.4, vy=0.01,
                                     yaw_rate=0.1, wheel_speeds=[4.0, 4.1, 3.9, 4.0])
    values.update(over)
    return Measurement(**values)  # type: ignore[arg-type]


def test_a_finite_measurement_gives_its_wheel_speeds() -> None:
    w = checked_wheel_speeds(_m(), "stack")
    assert w.dtype == np.float64 and w.shape == (4,) and w.flags.c_contiguous
    np.testing.assert_array_equal(w, [4.0, 4.1, 3.9, 4.0])


def test_finite_values_whose_sum_overflows_are_accepted() -> None:
    """The check sums the eleven numbers once; finite ones whose sum overflows (far
    positions, say) are not a sensor's NaN and pass."""
    w = checked_wheel_speeds(_m(x=1.5e308, y=1.5e308), "stack")
    np.testing.assert_array_equal(w, [4.0, 4.1, 3.9, 4.0])


@pytest.mark.parametrize(("field", "value"), [
    ("t", math.nan), ("x", math.inf), ("y", -math.inf), ("psi", math.nan),
    ("vx", math.nan), ("vy", math.inf), ("yaw_rate", math.nan),
])
def test_a_non_finite_field_is_named(field: str, value: float) -> None:
    with pytest.raises(ParameterError, match=rf"stack: measurement at t = .* has {field} = "
                                             rf"{value!r}: expected finite values"):
        checked_wheel_speeds(_m(**{field: value}), "stack")


def test_non_finite_wheel_speeds_and_several_fields_are_named() -> None:
    with pytest.raises(ParameterError, match=r"measurement\.wheel_speeds = \[4\.0, inf, "
                                             r"3\.9, 4\.0\]: expected 4 finite"):
        checked_wheel_speeds(_m(vx=math.nan, wheel_speeds=[4.0, math.inf, 3.9, 4.0]), "s")
    with pytest.raises(ParameterError, match=r"has vx = nan, yaw_rate = inf: expected"):
        checked_wheel_speeds(_m(vx=math.nan, yaw_rate=math.inf), "s")
    # a float64 array of wheel speeds is checked here, with the fields
    speeds = np.array([4.0, math.nan, 3.9, 4.0])
    with pytest.raises(ParameterError, match=r"has vx = nan, wheel_speeds = \[4\.0, nan, "):
        checked_wheel_speeds(_m(vx=math.nan, wheel_speeds=speeds), "s")
    # two infinities of opposite sign, whose sum is NaN, are both named
    with pytest.raises(ParameterError, match=r"has x = inf, y = -inf"):
        checked_wheel_speeds(_m(x=math.inf, y=-math.inf), "s")


@pytest.mark.parametrize(("bound", "at", "inside", "outside"), [
    ("gt", 1.0, 1.0 + 1e-12, 1.0),
    ("ge", 1.0, 1.0, 1.0 - 1e-12),
    ("lt", 1.0, 1.0 - 1e-12, 1.0),
    ("le", 1.0, 1.0, 1.0 + 1e-12),
])
def test_check_range_bounds_are_open_or_closed_as_named(bound: str, at: float,
                                                        inside: float, outside: float) -> None:
    """gt and lt are open (the bound itself is refused), ge and le closed."""
    assert check_range("Part", "field", inside, **{bound: at}, unit="m") == inside
    sign = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}[bound]
    with pytest.raises(ParameterError, match=rf"Part\.field = {outside!r} is out of range: "
                                             rf"expected field {sign} 1 \[m\]"):
        check_range("Part", "field", outside, **{bound: at}, unit="m")


def test_check_range_names_every_bound_and_refuses_non_finite_values() -> None:
    with pytest.raises(ParameterError, match=r"expected x > 0 and x <= 2$"):
        check_range("P", "x", 3.0, gt=0.0, le=2.0)
    with pytest.raises(ParameterError, match=r"P\.x"):
        check_range("P", "x", math.nan, gt=0.0)


@pytest.mark.parametrize("value", ["1.0", b"1", "nan", True, False, np.bool_(True), None,
                                   [1.0], "1e3"])
def test_text_booleans_and_non_numbers_are_not_real_numbers(value: object) -> None:
    """float() reads "1.0" and True as numbers; a parameter check must not, or a quoted
    number in a scenario file or a flag where a number belongs passes silently."""
    with pytest.raises(ParameterError, match=r"^Part\.field = .* is not a real number: "
                                             r"expected a finite float$"):
        check_finite("Part", "field", value)


@pytest.mark.parametrize("value", [2, 2.5, np.float64(2.5), np.float32(2.5), np.int64(2),
                                   np.array(2.5)])
def test_python_and_numpy_numbers_are_real_numbers(value: object) -> None:
    x = check_finite("Part", "field", value)
    assert type(x) is float and x == float(value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [["1", "2", "3", "4"], [True, False, True, False],
                                   np.array([1, 0, 1, 0], dtype=bool), [1.0, 2.0, 3.0, None],
                                   [1.0, 2.0, 3.0], "1234"])
def test_four_refuses_text_booleans_and_wrong_shapes(value: object) -> None:
    with pytest.raises(ParameterError, match=r"^w = .*: expected 4 finite real numbers$"):
        four(value, "w")


def test_four_converts_integers_and_passes_a_float64_array_as_it_is() -> None:
    np.testing.assert_array_equal(four([1, 2, 3, 4], "w"), [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(four(np.arange(4, dtype=np.int32), "w"), [0, 1, 2, 3])
    a = np.array([1.0, 2.0, 3.0, 4.0])
    assert four(a, "w") is a


def test_an_options_table_is_a_new_dict_or_a_named_error() -> None:
    from types import MappingProxyType

    from qprover.validation import options_table

    given = {"weights": (1.0, 4.0)}
    out = options_table("Part", "table", given)
    assert out == given and out is not given
    assert options_table("Part", "table", None) == {}
    assert options_table("Part", "table", MappingProxyType(given)) == given
    for bad in ("weights", 3, [("weights", 1.0)]):
        with pytest.raises(ParameterError, match=r"^Part\.table = .*: expected a dict of "
                                                 r"options \(or None\)$"):
            options_table("Part", "table", bad)


@pytest.mark.parametrize("value", ["abc", ["1.0", "2.0"], [True, False], None, [[1.0], [1.0, 2.0]],
                                   {"a": 1}])
def test_as_finite_array_refuses_what_is_not_real_numbers(value: object) -> None:
    """numpy converts text of digits and booleans to floats, and raises a bare ValueError
    on other text: the check names the input instead."""
    from qprover.validation import as_finite_array

    with pytest.raises(ParameterError, match=r"^x = .*: expected real numbers$"):
        as_finite_array("x", value)


def test_as_finite_array_takes_numbers() -> None:
    from qprover.validation import as_finite_array

    np.testing.assert_array_equal(as_finite_array("x", [1, 2.5]), [1.0, 2.5])
    a = np.array([0.5, 1.5])
    assert as_finite_array("x", a) is a  # a float64 array passes as it is
    assert as_finite_array("x", 3).dtype == np.float64


def test_check_choice_takes_a_choice_and_names_anything_else() -> None:
    from qprover.validation import check_choice

    assert check_choice("Part", "mode", "fast", ("fast", "slow")) == "fast"
    with pytest.raises(ParameterError, match=r"^Part\.mode = 'fsat' \(did you mean 'fast'\?\): "
                                             r"expected one of \('fast', 'slow'\)$"):
        check_choice("Part", "mode", "fsat", ("fast", "slow"))
    for bad in (["fast"], {"fast": 1}, None, 1.0):  # a list or a table cannot be hashed
        with pytest.raises(ParameterError, match=r"^Part\.mode = .*: expected 'fast' or "
                                                 r"'slow'$"):
            check_choice("Part", "mode", bad, ("fast", "slow"), "'fast' or 'slow'")
