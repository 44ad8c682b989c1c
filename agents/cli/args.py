"""The one place that parses ``exo-gym`` command-line values: argparse ``type=`` callables.

Each callable takes the flag's text and returns the value, or raises :class:`argparse.ArgumentTypeError`
with a message saying what is wrong with it; argparse prefixes the flag's name, and the ``exo-gym``
parser prints that one line and exits with status 2. Integer lists and ranges are bounded and checked
before anything is materialised, so ``--seeds 0-9999999999`` is a one-line error, not a MemoryError.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = [
    "MAX_BUDGET",
    "MAX_INT",
    "MAX_ITEMS",
    "bounded_float",
    "bounded_int",
    "budget",
    "choice_list",
    "existing_file",
    "existing_path",
    "finite_float",
    "float_or_pairs",
    "fraction_list",
    "int_ranges",
    "json_object",
    "name_list",
    "nonnegative_int",
    "out_file",
    "out_folder",
    "positive_float",
    "positive_int",
    "seeds",
    "strategies",
    "strategy_name",
]

#: The largest integer any flag accepts (budgets, workers, seeds, repetitions).
MAX_INT = 10**9
#: The most items an integer list or range may expand to (``--seeds 0-99999`` is refused).
MAX_ITEMS = 10_000


def _error(message: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(message)


def _integer(text: str, what: str = "an integer") -> int:
    token = str(text).strip()
    if not re.fullmatch(r"[+-]?[0-9]+", token):  # ASCII digits: str.isdigit() also takes "²", which int() refuses
        raise _error(f"expected {what}, got {text!r}")
    if len(token.lstrip("+-")) > 12:  # int() of a huge decimal string is slow and pointless
        raise _error(f"{text!r} is out of range (at most {MAX_INT})")
    return int(token)


def bounded_int(lo: int, hi: int = MAX_INT) -> Callable[[str], int]:
    """A ``type=``: an integer in [``lo``, ``hi``]."""

    def parse(text: str) -> int:
        n = _integer(text)
        if not lo <= n <= hi:
            raise _error(f"must be an integer in [{lo}, {hi}], got {text!r}")
        return n

    return parse


#: A ``type=``: an integer in [1, :data:`MAX_INT`].
positive_int = bounded_int(1)
#: A ``type=``: an integer in [0, :data:`MAX_INT`].
nonnegative_int = bounded_int(0)
#: The most walking trials a run may be given (``--budget``).
MAX_BUDGET = 100_000
#: A ``type=``: a number of walking trials, in [1, :data:`MAX_BUDGET`].
budget = bounded_int(1, MAX_BUDGET)


def _items(text: str) -> tuple[str, ...]:
    """The comma-separated items of ``text``, stripped; an empty list or an empty item is refused."""
    items = tuple(t.strip() for t in str(text).split(","))
    if not any(items):
        raise _error(f"expected a comma-separated list, got {text!r}")
    if not all(items):
        raise _error(f"empty item in {text!r}")
    return items


def name_list(text: str) -> tuple[str, ...]:
    """A ``type=``: ``"cmaes,bo"`` -> ``("cmaes", "bo")``; no empty item, no repeated name."""
    items = _items(text)
    repeated = sorted({t for t in items if items.count(t) > 1})
    if repeated:
        raise _error(f"repeated in {text!r}: {', '.join(repeated)}")
    return items


def choice_list(choices: Iterable[str] | Callable[[], Iterable[str]], what: str = "name") -> Callable[[str], tuple[str, ...]]:
    """A ``type=``: a :func:`name_list` of names among ``choices`` (or those a callable returns, read
    when a value is parsed, e.g. the agent registry)."""

    def parse(text: str) -> tuple[str, ...]:
        known = tuple(choices() if callable(choices) else choices)
        names = name_list(text)
        unknown = [n for n in names if n not in known]
        if unknown:
            raise _error(f"unknown {what}{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; "
                         f"known: {', '.join(known)}")
        return names

    return parse


def int_ranges(text: str, lo: int = 0, hi: int = MAX_INT, what: str = "integer",
               max_items: int = MAX_ITEMS) -> tuple[int, ...]:
    """``"0-2,5"`` -> ``(0, 1, 2, 5)``: integers and inclusive ranges ``a-b`` in [``lo``, ``hi``], at most
    ``max_items`` in all, none repeated. The bounds are checked before a range is expanded."""
    article = "an" if what[0] in "aeiou" else "a"
    expected = f"{article} {what} or a range a-b of them"
    spans: list[tuple[int, int]] = []
    for part in _items(text):
        head, sep, tail = part[1:].partition("-")  # a leading sign belongs to the first number
        if sep:
            a, b = _integer(part[0] + head, expected), _integer(tail, expected)
            if b < a:
                raise _error(f"empty range {part!r} in {text!r}")
        else:
            a = b = _integer(part, expected)
        if a < lo or b > hi:
            raise _error(f"{part!r}: {what}s must be in [{lo}, {hi}]")
        spans.append((a, b))
    if sum(b - a + 1 for a, b in spans) > max_items:
        raise _error(f"{text!r} has more than {max_items} {what}s")
    values = [n for a, b in spans for n in range(a, b + 1)]
    if len(set(values)) != len(values):
        raise _error(f"{what}s repeated in {text!r}")
    return tuple(values)


def seeds(text: str) -> tuple[int, ...]:
    """A ``type=``: ``"6"`` -> seeds 0..5; ``"0-5"`` or ``"3,7"`` -> those seeds (at most :data:`MAX_ITEMS`)."""
    token = str(text).strip()
    if re.fullmatch(r"[0-9]+", token):
        n = _integer(token)
        if not 1 <= n <= MAX_ITEMS:
            raise _error(f"a number of seeds must be in [1, {MAX_ITEMS}], got {text!r}")
        return tuple(range(n))
    return int_ranges(text, 0, MAX_INT, "seed")


def strategies(text: str) -> tuple[str, ...]:
    """A ``type=``: ``"2-8"``, ``"3,6"``, ``"2-4,6"`` -> names of registered Table II strategies that have
    free parameters (ranges are of their numbers), none repeated."""
    from exo_gym.strategies import STRATEGIES

    known = [name for name, s in STRATEGIES.items() if s.dim > 0]
    numbers = [int(n) for n in STRATEGIES if n.isdigit()]
    names: list[str] = []
    for part in _items(text):
        if part[0].isdigit():
            names += [str(n) for n in int_ranges(part, 0, max(numbers), "strategy number")]
        else:
            names.append(part)
    for n in names:
        if n not in STRATEGIES:
            raise _error(f"unknown strategy {n!r}; known: {', '.join(known)}")
        if STRATEGIES[n].dim == 0:
            raise _error(f"strategy {n} has no free parameters (nothing to optimise)")
    if len(set(names)) != len(names):
        raise _error(f"strategies repeated in {text!r}")
    return tuple(names)


def strategy_name(text: str) -> str:
    """A ``type=``: the name (number) of a registered Table II strategy, ``"6"``."""
    from exo_gym.strategies import STRATEGIES

    name = str(text).strip()
    if name not in STRATEGIES:
        raise _error(f"unknown strategy {text!r}; known: {', '.join(STRATEGIES)}")
    return name


def finite_float(text: str) -> float:
    """A ``type=``: a finite number (no NaN, no infinity)."""
    try:
        x = float(text)
    except ValueError:
        raise _error(f"expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise _error(f"must be a finite number, got {text!r}")
    return x


def positive_float(text: str) -> float:
    """A ``type=``: a finite number > 0."""
    x = finite_float(text)
    if x <= 0:
        raise _error(f"must be a number > 0, got {text!r}")
    return x


def float_or_pairs(parse: Callable[[str], float]) -> Callable[[str], float | dict[str, float]]:
    """A ``type=``: one number that ``parse`` accepts (``"70"``), or ``NAME=number`` pairs of them
    (``"WBDS01=74.3,WBDS02=68"``)."""

    def parse_pairs(text: str) -> float | dict[str, float]:
        if "=" not in str(text):
            return parse(text)
        out: dict[str, float] = {}
        for part in _items(text):
            key, sep, value = (t.strip() for t in part.partition("="))
            if not sep or not key:
                raise _error(f"expected a number or NAME=number pairs, got {text!r}")
            if key in out:
                raise _error(f"{key} given twice in {text!r}")
            try:
                out[key] = parse(value)
            except argparse.ArgumentTypeError as exc:
                raise _error(f"{key}: {exc}") from None
        return out

    return parse_pairs


def bounded_float(lo: float, hi: float, unit: str = "") -> Callable[[str], float]:
    """A ``type=``: a finite number in (``lo``, ``hi``] (``unit`` names its unit in the message)."""

    def parse(text: str) -> float:
        x = finite_float(text)
        if not lo < x <= hi:
            raise _error(f"must be a number in ({lo:g}, {hi:g}]{' ' + unit if unit else ''}, got {text!r}")
        return x

    return parse


def fraction_list(text: str) -> tuple[float, ...]:
    """A ``type=``: ``"0.05,0.1"`` -> ``(0.05, 0.1)``: fractions in (0, 1] (5 % is 0.05)."""
    out = []
    for part in _items(text):
        x = finite_float(part)
        if not 0.0 < x <= 1.0:
            raise _error(f"{part!r} is not a fraction in (0, 1] (5 % is 0.05)")
        out.append(x)
    return tuple(out)


def json_object(text: str) -> dict[str, Any]:
    """A ``type=``: a JSON object, e.g. ``'{"cmaes": {"popsize": 8}}'`` (no NaN or infinity in it)."""

    def refuse(constant: str) -> None:
        raise _error(f"{constant} is not a JSON number (in {text!r})")

    def finite(token: str) -> float:
        x = float(token)
        if not math.isfinite(x):
            refuse(token)
        return x

    try:
        value = json.loads(text, parse_constant=refuse, parse_float=finite)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, an integer of > 4300 digits, deep nesting
        raise _error(f"not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise _error(f"expected a JSON object {{...}}, got {text!r}")
    return value


def _path(text: str, what: str) -> Path:
    if not str(text).strip():
        raise _error(f"{what} cannot be empty")
    if "\0" in text:
        raise _error(f"{what} cannot hold a NUL character")
    return Path(text)


@contextmanager
def _filesystem(text: str) -> Iterator[None]:
    """An OSError of a check on ``text`` (a name too long, a loop of links) as a one-line refusal."""
    try:
        yield
    except OSError as exc:
        raise _error(f"{text[:200]}: {exc.strerror or exc}") from None


def _writable(path: Path, text: str) -> None:
    """Refuse ``path`` if it cannot be written: it exists read-only, or its nearest existing folder cannot
    take a new entry (read-only, or not a folder)."""
    if path.exists():
        if not os.access(path, os.W_OK | (os.X_OK if path.is_dir() else 0)):
            raise _error(f"cannot write into {text}")
        return
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise _error(f"cannot create {text}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _error(f"cannot create {text}: {parent} is not writable")


def out_folder(text: str) -> Path:
    """A ``type=``: an output folder (created later if missing); empty text, an existing file or a place that
    cannot be written is refused."""
    path = _path(text, "an output folder")
    with _filesystem(text):
        if path.exists() and not path.is_dir():
            raise _error(f"{text} exists and is not a folder")
        _writable(path, text)
    return path


def out_file(text: str) -> Path:
    """A ``type=``: a file to write (its folder is created later if missing); empty text, a folder or a place
    that cannot be written is refused."""
    path = _path(text, "a file name")
    with _filesystem(text):
        if path.is_dir():
            raise _error(f"{text} is a folder, not a file")
        _writable(path, text)
    return path


def existing_file(text: str) -> Path:
    """A ``type=``: a readable file that exists (not a folder)."""
    path = _path(text, "a file name")
    with _filesystem(text):
        if not path.exists():
            raise _error(f"no such file: {text}")
        if not path.is_file():
            raise _error(f"{text} is not a file")
        with open(path, "rb"):
            pass
    return path


def existing_path(text: str) -> Path:
    """A ``type=``: a file or a folder that exists."""
    path = _path(text, "a path")
    with _filesystem(text):
        if not path.exists():
            raise _error(f"no such file or folder: {text}")
    return path
