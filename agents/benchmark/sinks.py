"""Where a unit's trials go as they end: the SQLite file itself (this process and local workers) or a Dask
queue that the client drains into the file (Dask workers may be on other machines).

A sink is named by ``("store", path)`` or ``("queue", name)`` (:mod:`.executor`); :func:`cell_sink` and
:class:`TransferSink` open one in the worker. Trials replayed from the store (index < ``n_prior``) are
stored already and not sent again.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from exo_gym.errors import ArgumentError

__all__ = ["CellQueueSink", "CellStoreSink", "TransferSink", "cell_sink"]


class CellStoreSink:
    """A cell's rows in the SQLite file (an :class:`~agents.common.callbacks.TrialSink`)."""

    def __init__(self, path: str, row: Callable[[Any], dict[str, Any]], unit_id: int, n_prior: int) -> None:
        from .store import Store

        self.store = Store(path, create=False)
        self.row, self.unit_id, self.n_prior = row, unit_id, n_prior

    def write(self, trial: Any) -> None:
        if trial.index >= self.n_prior:
            self.store.add_trial(self.row(trial))

    def add_agent_time(self, trials: Sequence[Any], seconds: float) -> None:
        live = [e.index for e in trials if e.index >= self.n_prior]
        if live and seconds > 0:
            self.store.add_agent_time(self.unit_id, live, seconds / len(trials))

    def close(self) -> None:
        self.store.close()


class CellQueueSink:
    """A cell's rows sent through a Dask queue to the client, the store's only writer (an :class:`~agents.common.callbacks.TrialSink`)."""

    def __init__(self, name: str, row: Callable[[Any], dict[str, Any]], unit_id: int, n_prior: int) -> None:
        from distributed import Queue

        self.queue = Queue(name)
        self.row, self.unit_id, self.n_prior = row, unit_id, n_prior

    def write(self, trial: Any) -> None:
        if trial.index >= self.n_prior:
            self.queue.put(("trial", self.row(trial)))

    def add_agent_time(self, trials: Sequence[Any], seconds: float) -> None:
        live = [e.index for e in trials if e.index >= self.n_prior]
        if live and seconds > 0:
            self.queue.put(("time", self.unit_id, live, seconds / len(trials)))

    def close(self) -> None:
        pass


def cell_sink(sink: tuple[str, str], row: Callable[[Any], dict[str, Any]], unit_id: int,
              n_prior: int) -> CellStoreSink | CellQueueSink:
    """The sink ``("store", path)`` or ``("queue", name)`` of one cell."""
    kind, where = sink
    if kind == "store":
        return CellStoreSink(where, row, unit_id, n_prior)
    if kind == "queue":
        return CellQueueSink(where, row, unit_id, n_prior)
    raise ArgumentError(f"sink must be ('store', path) or ('queue', name), got {sink!r}")


class TransferSink:
    """A transfer unit's trials: into the SQLite file, or as ``("trial", row)`` messages through a Dask queue."""

    def __init__(self, sink: tuple[str, str]) -> None:
        kind, where = sink
        if kind not in ("store", "queue"):
            raise ArgumentError(f"sink must be ('store', path) or ('queue', name), got {sink!r}")
        self.store: Any = None
        self.queue: Any = None
        if kind == "store":
            from .store import Store

            self.store = Store(where, create=False)
        else:
            from distributed import Queue

            self.queue = Queue(where)

    def write(self, unit_id: int, idx: int, row: dict[str, Any]) -> None:
        row = {**row, "unit_id": unit_id, "idx": idx}
        if self.store is not None:
            self.store.add_trial(row)
        else:
            self.queue.put(("trial", row))

    def close(self) -> None:
        if self.store is not None:
            self.store.close()
