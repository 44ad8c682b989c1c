"""The track interface: what every benchmark track (optimisers, hil, transfer) gives the driver.

A track plans its **units** of work from its config and the store (what is not done yet), says how to run
one unit in a worker, records each unit's outcome in the store, and reports a store. :func:`.driver.run_track`
runs any track over any :class:`~.executor.Executor`; the tracks are :class:`.optimisers.OptimiserTrack`
(also the hil track, with a :class:`.hil.HilConfig`) and :class:`.transfer.TransferTrack`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from .store import Store

__all__ = ["Summary", "Track", "Unit"]


class Unit(Protocol):
    """A unit of work: an optimiser or hil cell (one run), or a transfer unit (a run or a batch of walks)."""

    @property
    def key(self) -> str:
        """Its label, unique in its store."""
        ...


class Track(Protocol):
    """What :func:`.driver.run_track` needs of a track."""

    #: "optimisers", "hil" or "transfer"
    name: str
    #: how many planning phases (the transfer track plans its second phase from the first one's results)
    phases: int

    def check(self) -> None:
        """Check the settings against the agents' and the env's signatures before anything is stored."""

    def prepare(self, store: Store) -> None:
        """Register the first phase's units before the invocation is recorded (a refused setting changes nothing)."""

    def run_record(self) -> dict[str, Any]:
        """``preset`` and ``config`` of the invocation's ``invocations`` row."""

    def plan(self, store: Store, invocation_id: int, phase: int) -> tuple[list[Any], int]:
        """(the units of ``phase`` (1, 2, ...) still to run, longest first; how many units it has in all)."""

    def call(self, unit: Any, sink: tuple[str, str]) -> tuple[Callable[..., dict[str, Any]], tuple]:
        """``(fn, args)``: ``fn(*args)`` runs the unit in a worker (reading its stored trials now)."""

    def finish(self, store: Store, invocation_id: int, unit: Any, outcome: Mapping[str, Any]) -> None:
        """Record a unit's outcome."""

    def crashed(self, unit: Any, exc: BaseException) -> dict[str, Any]:
        """The outcome of a unit that raised outside its own error handling, or lost its worker too often."""

    def on_item(self, store: Store, item: tuple) -> None:
        """Store one Dask queue message (a trial, or an agent time)."""

    def progress(self, store: Store, units: Sequence[Any]) -> tuple[int, int, float | None]:
        """(trials stored, trials planned, best feasible reduction) of the phase."""

    def interrupted(self, store: Store, units: Sequence[Any], finished: set[str]) -> None:
        """Mark the units of an interrupted phase that did not finish."""


@dataclass
class Summary:
    """What :func:`.driver.run_track` did (counted in units and trials)."""

    out: Path
    invocation_id: int
    track: str
    n_units: int
    n_done: int
    n_already_done: int
    n_new_trials: int
    n_replayed: int
    n_retried: int
    wall_time: float
    status: str
    failed: list[tuple[str, str]] = field(default_factory=list)
