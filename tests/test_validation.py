"""The shared input checks: real numbers of any numpy kind pass, everything else gets a named error."""

import math
from fractions import Fraction

import numpy as np
import pytest

from exo_gym.validation import boolean, count, integer, one_of, positive, real, real_array, real_pair

REALS = [3, 2.5, np.float16(0.5), np.float32(0.1), np.float64(0.2), np.int8(-3), np.uint64(7), np.array(0.25),
         Fraction(1, 4)]
NOT_REALS = [True, np.bool_(False), "0.5", b"1", 1 + 2j, np.complex64(1), None, [0.5], {"a": 1}, np.timedelta64(1),
             np.datetime64(1, "s"), np.array("1")]


@pytest.mark.parametrize("value", REALS, ids=repr)
def test_real_accepts_every_numpy_kind(value):
    out = real("x", value)
    assert type(out) is float and out == pytest.approx(float(value))


@pytest.mark.parametrize("value", NOT_REALS, ids=repr)
def test_real_refuses_non_numbers_with_a_type_error_naming_the_argument(value):
    with pytest.raises(TypeError, match=r"^noise must be a real number"):
        real("noise", value)


@pytest.mark.parametrize("value", [math.nan, math.inf, -np.inf, np.float32("nan")])
def test_real_refuses_non_finite(value):
    with pytest.raises(ValueError, match="^u_max must be finite"):
        real("u_max", value)


def test_real_overflow_is_a_value_error():
    with pytest.raises(ValueError, match="^slope is too large to be a float"):
        real("slope", 10**400)
    with pytest.raises(ValueError, match="^slope is too large"):
        real("slope", -(10**5000))  # beyond Python's int-to-str limit: the message still forms


def test_real_bounds_closed_and_open():
    assert real("s", 0.0, low=0.0, high=1.0) == 0.0 and real("s", 1.0, low=0.0, high=1.0) == 1.0
    with pytest.raises(ValueError, match=r"^noise must be in \[0, 0.5\), got 0.5"):
        real("noise", 0.5, low=0.0, high=0.5, high_open=True)
    with pytest.raises(ValueError, match=r"must be in \(0, inf\)"):
        real("u_max", 0, low=0.0, low_open=True)
    with pytest.raises(ValueError, match=r"must be in \[0, 1\], got -0.1"):
        real("share", -0.1, low=0.0, high=1.0)


@pytest.mark.parametrize("value", REALS, ids=repr)
def test_positive_accepts_every_numpy_kind(value):
    out = positive("x", abs(value) if not isinstance(value, np.ndarray) else value)
    assert type(out) is float and out > 0


@pytest.mark.parametrize("value", NOT_REALS, ids=repr)
def test_positive_refuses_non_numbers_with_a_type_error(value):
    with pytest.raises(TypeError, match=r"^eta must be a real number"):
        positive("eta", value)


def test_positive_zero_and_negative():
    assert positive("g", 1e-300) == 1e-300 and positive("inertia", 0, zero=True) == 0.0
    for bad in (0, 0.0, -1e-12, -np.float32(2), math.nan, math.inf):
        with pytest.raises(ValueError, match=r"^g must be a finite positive number, got"):
            positive("g", bad)
    for bad in (-1e-12, -3, math.nan, -math.inf):
        with pytest.raises(ValueError, match=r"^inertia must be a finite number >= 0, got"):
            positive("inertia", bad, zero=True)


def test_integer():
    assert integer("n", np.int16(5), low=1, high=100) == 5 and integer("n", np.array(3)) == 3
    for bad in (True, np.bool_(True), 5.0, "5", np.timedelta64(5), None):
        with pytest.raises(TypeError, match="^n_steps must be an integer"):
            integer("n_steps", bad)
    for bad in (0, 101, 10**400):
        with pytest.raises(ValueError, match=r"^n_steps must be an integer in \[1, 100\]"):
            integer("n_steps", bad, low=1, high=100)


def test_boolean():
    assert boolean("b", True) is True and boolean("b", np.bool_(False)) is False
    for bad in ("no", "False", 0, 1, None, np.array([True])):
        with pytest.raises(TypeError, match="^warm_start must be True or False"):
            boolean("warm_start", bad)


def test_one_of():
    assert one_of("render_mode", np.str_("human"), ["human", None]) == "human"
    assert one_of("render_mode", None, ["human", None]) is None
    for bad in ("video", 1, True, ["human"], np.array(["human"])):
        with pytest.raises(ValueError, match=r"^render_mode must be one of \['human', None\]"):
            one_of("render_mode", bad, ["human", None])
    with pytest.raises(ValueError):
        one_of("k", True, [1])  # a bool is not the integer 1


def test_real_pair():
    assert real_pair("d", (0.1, np.float32(0.2)), 0.0, 1.0) == pytest.approx((0.1, 0.2))
    assert real_pair("d", np.array([0.3, 0.3]), 0.0, 1.0) == (0.3, 0.3)
    for bad in (0.5, "ab", None, {0.1, 0.2}):
        with pytest.raises(TypeError, match=r"^d must be a \(low, high\) pair"):
            real_pair("d", bad, 0.0, 1.0)
    for bad in ((0.1,), (0.1, 0.2, 0.3), np.zeros((2, 2))):
        with pytest.raises(ValueError, match=r"^d must be a \(low, high\) pair of two numbers"):
            real_pair("d", bad, 0.0, 1.0)
    with pytest.raises(ValueError, match=r"^d must have low <= high"):
        real_pair("d", (0.5, 0.2), 0.0, 1.0)
    with pytest.raises(ValueError, match=r"^d\[1\] must be in \[0, 1\]"):
        real_pair("d", (0.5, 2.0), 0.0, 1.0)
    with pytest.raises(TypeError, match=r"^d\[0\] must be a real number"):
        real_pair("d", ("0.1", 0.2), 0.0, 1.0)


@pytest.mark.parametrize(
    "value",
    [[1, 0], (0.5, -2), np.array([1, 2], np.int8), np.array([0.5, 0.25], np.float16), [np.float32(1), np.uint8(2)],
     [np.array(1.0), 2]],
    ids=repr,
)
def test_real_array_accepts_real_arrays(value):
    out = real_array("action", value, (2,))
    assert out.dtype == np.float64 and out.shape == (2,)
    np.testing.assert_array_equal(out, np.asarray(value, dtype=np.float64))


def test_real_array_scalar_for_shape_one_and_a_copy():
    np.testing.assert_array_equal(real_array("a", np.float32(0.5), (1,)), [0.5])
    np.testing.assert_array_equal(real_array("a", 2, (1,)), [2.0])
    with pytest.raises(ValueError, match=r"^a must have shape \(2,\), got shape \(\)"):
        real_array("a", 0.5, (2,))
    src = np.zeros(2)
    real_array("a", src, (2,))[0] = 1.0
    assert src[0] == 0.0


@pytest.mark.parametrize(
    "value, kind",
    [
        ("01", "array of real numbers"),
        (["0.5", "0.5"], r"action\[0\] must be a real number"),
        ([True, 0.5], r"action\[0\] must be a real number"),
        (np.array([True, False]), "booleans"),
        (np.array([1 + 1j, 0]), "complex numbers"),
        (np.array(["1", "2"]), "strings"),
        (np.array([b"1", b"2"]), "bytes"),
        (np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"), "datetimes"),
        (np.array([1, 2], dtype="timedelta64[s]"), "timedeltas"),
        (np.zeros(2, dtype=[("a", "f8")]), "structured"),
        (np.array([0.5, 0.5], dtype=object), "Python objects"),
        ({"a": 1, "b": 2}, "got dict"),
        ((x for x in (0.5, 0.5)), "got generator"),
        ({0.5, 0.25}, "got set"),
        (None, "got NoneType"),
        ([None, 0.5], r"action\[0\] must be a real number"),
        ([0.5, 1j], r"action\[1\] must be a real number"),
    ],
    ids=lambda v: type(v).__name__,
)
def test_real_array_refuses_other_kinds_with_type_error(value, kind):
    with pytest.raises(TypeError, match=kind):
        real_array("action", value, (2,))


def test_real_array_value_errors():
    with pytest.raises(ValueError, match=r"^action\[0\] is too large to be a float"):
        real_array("action", [10**400, 0, 0, 0], (4,))
    with pytest.raises(ValueError, match="^action must be finite, got non-finite entries at flat indices \\[1\\]"):
        real_array("action", [0.0, np.nan], (2,))
    with pytest.raises(ValueError, match="^action must be finite"):
        real_array("action", np.array([np.inf, 0], np.float16), (2,))
    with pytest.raises(ValueError, match="ragged"):
        real_array("action", [[1, 2], [3]])
    with pytest.raises(ValueError, match="nested too deeply"):
        deep: list = [0.5]
        for _ in range(100):
            deep = [deep]
        real_array("action", deep)
    assert np.isnan(real_array("x", [np.nan], finite=False)[0])


def test_count_is_singular_for_one():
    assert [count(n, "task") for n in (0, 1, 2)] == ["0 tasks", "1 task", "2 tasks"]
    assert count(1, "strategy", "strategies") == "1 strategy" and count(3, "strategy", "strategies") == "3 strategies"
