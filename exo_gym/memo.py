"""The package's one in-process memoisation layer: results computed once per key and process.

Every memo is a :class:`Memo`, registered by name, so :func:`clear_memos` empties them all (after
changing something a memo cannot see, or to measure a cold start). What is memoised: the nominal
gait of a task (:func:`exo_gym.gait.nominal_gait`, which also keeps a verified copy on disk, see
:mod:`exo_gym.caching`) and the passive trial of a task (:func:`exo_gym.trial.passive_trial`).
Keys are hashable descriptions of everything the value depends on (the task's parameters, gains,
options); values are returned as stored, so a memo holds immutable results or the caller copies.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

from .errors import ArgumentError

__all__ = ["Memo", "clear_memos", "memos"]

V = TypeVar("V")

_REGISTRY: dict[str, Memo] = {}


class Memo(Generic[V]):
    """Values by key, computed once per process; a mapping (``in``, ``[]``, ``len``, ``clear``).

    :param name: what it holds, unique in the package (``memos()`` lists them)
    """

    def __init__(self, name: str) -> None:
        if name in _REGISTRY:
            raise ArgumentError(f"a memo named {name!r} exists already")
        self.name = name
        self._values: dict[Hashable, V] = {}
        _REGISTRY[name] = self

    def get(self, key: Hashable, compute: Callable[[], V]) -> V:
        """The value of ``key``, computed by ``compute()`` the first time (an exception stores nothing)."""
        if key not in self._values:
            self._values[key] = compute()
        return self._values[key]

    def __contains__(self, key: object) -> bool:
        return key in self._values

    def __getitem__(self, key: Hashable) -> V:
        return self._values[key]

    def __setitem__(self, key: Hashable, value: V) -> None:
        self._values[key] = value

    def __len__(self) -> int:
        return len(self._values)

    def clear(self) -> None:
        self._values.clear()

    def __repr__(self) -> str:
        return f"Memo({self.name!r}, {len(self)} entries)"


def memos() -> dict[str, Memo]:
    """Every memo of the package by name (a copy of the registry)."""
    return dict(_REGISTRY)


def clear_memos() -> None:
    """Empty every memo (the disk cache of gaits stays: :mod:`exo_gym.caching` says how to move it)."""
    for memo in _REGISTRY.values():
        memo.clear()
