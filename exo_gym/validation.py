"""Checks of user input shared by the env, the trial and the strategies.

Each check takes the argument's name (as the user wrote it) and its value and returns the value in
canonical form (``float``, ``int``, ``bool``, a float64 array) or raises: :class:`~exo_gym.errors.ArgumentTypeError` (a :class:`TypeError`) when the
value is of the wrong kind (a string, a bool where a number is due, a complex number, a dict, a
generator, a datetime or structured array, ...), :class:`~exo_gym.errors.ArgumentError` (a :class:`ValueError`) when its kind is right but its
value is not (NaN, out of range, wrong shape, too large for a float). The messages start with the
argument's name.

Real numbers are Python ints and floats and numpy integers and floats of any width (and 0-d arrays
of them); bools, ``numpy.bool_`` and ``numpy.timedelta64`` are not numbers here.
"""

from __future__ import annotations

import math
import numbers
import reprlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError, ArgumentTypeError

__all__ = ["boolean", "count", "integer", "mapping", "one_of", "positive", "real", "real_array", "real_pair", "show"]

_KINDS = {
    "b": "booleans",
    "c": "complex numbers",
    "U": "strings",
    "S": "bytes",
    "M": "datetimes",
    "m": "timedeltas",
    "V": "structured or void records",
    "O": "Python objects",
}
_MAX_NDIM = 32


def show(value: Any) -> str:
    """A short repr of a user's value (never fails, never long)."""
    try:
        return reprlib.repr(value)
    except Exception:  # a hostile __repr__, or an int beyond Python's str-conversion limit
        return f"<{type(value).__name__}>"


def count(n: int, noun: str, plural: str | None = None) -> str:
    """``n`` and ``noun`` for a printed line: "1 task", "3 tasks" (``plural``: the plural when not noun + "s")."""
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_, np.timedelta64))


def _bounds_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    left = "-inf" if low is None else f"{low:g}"
    right = "inf" if high is None else f"{high:g}"
    return f"{'(' if low_open or low is None else '['}{left}, {right}{')' if high_open or high is None else ']'}"


def _scalar(name: str, value: Any) -> float:
    """A finite-or-not float of a real number, or TypeError/ValueError naming ``name``."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        if value.dtype.kind not in "iuf":
            kind = _KINDS.get(value.dtype.kind, value.dtype)
            raise ArgumentTypeError(f"{name} must be a real number, got a 0-d array of {kind}")
        value = value[()]
    if not _is_real(value):
        raise ArgumentTypeError(
            f"{name} must be a real number (int or float of any numpy kind), got {type(value).__name__} {show(value)}"
        )
    try:
        return float(value)
    except OverflowError:
        raise ArgumentError(f"{name} is too large to be a float: {show(value)}") from None


def real(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """A finite real number as ``float``, optionally within ``[low, high]`` (ends open on request)."""
    out = _scalar(name, value)
    if not math.isfinite(out):
        raise ArgumentError(f"{name} must be finite, got {out}")
    below = low is not None and (out <= low if low_open else out < low)
    above = high is not None and (out >= high if high_open else out > high)
    if below or above:
        raise ArgumentError(f"{name} must be in {_bounds_text(low, high, low_open, high_open)}, got {out:g}")
    return out


def positive(name: str, value: Any, *, zero: bool = False) -> float:
    """A finite real number > 0 (>= 0 with ``zero``) as ``float``."""
    out = _scalar(name, value)
    if not math.isfinite(out) or out < 0.0 or (out == 0.0 and not zero):
        raise ArgumentError(f"{name} must be a finite {'number >= 0' if zero else 'positive number'}, got {show(value)}")
    return out


def integer(name: str, value: Any, *, low: int | None = None, high: int | None = None) -> int:
    """An integer (Python or numpy, not bool) as ``int``, optionally within ``[low, high]``."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_, np.timedelta64)):
        raise ArgumentTypeError(f"{name} must be an integer, got {type(value).__name__} {show(value)}")
    out = int(value)
    if (low is not None and out < low) or (high is not None and out > high):
        where = f"in [{low}, {high}]" if low is not None and high is not None else f">= {low}" if high is None else f"<= {high}"
        raise ArgumentError(f"{name} must be an integer {where}, got {show(out)}")
    return out


def boolean(name: str, value: Any) -> bool:
    """A bool (Python or ``numpy.bool_``) as ``bool``; strings, ints and None are refused."""
    if not isinstance(value, (bool, np.bool_)):
        raise ArgumentTypeError(f"{name} must be True or False, got {type(value).__name__} {show(value)}")
    return bool(value)


def mapping(name: str, value: Any) -> dict[str, Any]:
    """A copy of a mapping (a dict) with string keys; None gives an empty dict."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ArgumentTypeError(f"{name} must be a dict, got {type(value).__name__} {show(value)}")
    bad = [k for k in value if not isinstance(k, str)]
    if bad:
        raise ArgumentTypeError(f"{name} keys must be strings, got {show(bad)}")
    return dict(value)


def one_of(name: str, value: Any, choices: Sequence[Any]) -> Any:
    """The choice equal to ``value`` and of its type (so ``1`` is not ``True``), else ValueError."""
    for choice in choices:
        if isinstance(value, type(choice)) and isinstance(choice, bool) == isinstance(value, bool) and value == choice:
            return choice
    raise ArgumentError(f"{name} must be one of {list(choices)}, got {show(value)}")


def real_pair(name: str, value: Any, low: float, high: float) -> tuple[float, float]:
    """``(a, b)``: two finite reals with ``low <= a <= b <= high`` (a tuple, list or array of two)."""
    if isinstance(value, np.ndarray):
        items = list(value) if value.shape == (2,) else None
    elif isinstance(value, (tuple, list)):
        items = list(value) if len(value) == 2 else None
    else:
        raise ArgumentTypeError(f"{name} must be a (low, high) pair of numbers, got {type(value).__name__} {show(value)}")
    if items is None:
        raise ArgumentError(f"{name} must be a (low, high) pair of two numbers, got {show(value)}")
    a = real(f"{name}[0]", items[0], low=low, high=high)
    b = real(f"{name}[1]", items[1], low=low, high=high)
    if a > b:
        raise ArgumentError(f"{name} must have low <= high, got {(a, b)}")
    return a, b


def _nested(name: str, value: Any, depth: int) -> Any:
    """A nested list/tuple of real numbers (or real arrays) as nested lists of floats."""
    if isinstance(value, (list, tuple)):
        if depth >= _MAX_NDIM:
            raise ArgumentError(f"{name} is nested too deeply for an array")
        return [_nested(f"{name}[{i}]", v, depth + 1) for i, v in enumerate(value)]
    if isinstance(value, np.ndarray) and value.ndim > 0:
        return _array(name, value).tolist()
    return _scalar(name, value)


def _array(name: str, value: Any) -> NDArray[np.float64]:
    """A float64 array of any array-like of real numbers (no shape or finiteness check)."""
    if isinstance(value, (str, bytes, bytearray)):
        raise ArgumentTypeError(f"{name} must be an array of real numbers, got a {type(value).__name__} {show(value)}")
    if isinstance(value, (list, tuple)):
        nested = _nested(name, value, 0)
        try:
            return np.asarray(nested, dtype=np.float64)
        except ValueError:
            raise ArgumentError(f"{name} is ragged (its rows differ in length): {show(value)}") from None
    if _is_real(value):
        return np.asarray(_scalar(name, value), dtype=np.float64)
    if not isinstance(value, np.ndarray) and not (hasattr(value, "__array__") or hasattr(value, "__array_interface__")):
        raise ArgumentTypeError(f"{name} must be an array of real numbers (ndarray, list or tuple), got {type(value).__name__}")
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        kind = _KINDS.get(arr.dtype.kind, arr.dtype)
        raise ArgumentTypeError(f"{name} must hold real numbers, got an array of {kind} (dtype {arr.dtype})")
    with np.errstate(over="ignore"):  # a long double beyond float64 becomes inf, refused by the finite check
        return arr.astype(np.float64)


def real_array(
    name: str, value: Any, shape: tuple[int, ...] | None = None, *, finite: bool = True
) -> NDArray[np.float64]:
    """A float64 copy of an array of real numbers, of ``shape`` (a number passes for shape ``(1,)``)
    and finite unless ``finite=False``."""
    arr = _array(name, value)
    if shape is not None:
        if arr.ndim == 0 and shape == (1,):
            arr = arr.reshape(1)
        if arr.shape != shape:
            raise ArgumentError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr.ravel()))
        raise ArgumentError(f"{name} must be finite, got non-finite entries at flat indices {bad.tolist()[:10]}")
    return arr
