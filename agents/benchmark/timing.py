"""Wall time lost to waiting: the share of the workers' time in which they ran no unit.

For one ``bench`` invocation on ``W`` workers that took ``T`` seconds of wall time, the available worker
time is ``W T``; the busy time is the sum of its units' run times (:meth:`.store.Store.unit_spans`, each
clipped to the invocation's window). The idle share is ``(W T - busy) / (W T)``: pool start, the
workers' warm-up, a tail of one long run while the other worker has nothing left, and the driver's
own work all count as idle. Over several invocations the worker-seconds are summed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from exo_gym.errors import ArgumentError
from exo_gym.validation import count

__all__ = ["IdleTime", "idle_line", "idle_share", "idle_text", "store_idle"]


def idle_share(workers: int, wall: float, busy: Iterable[float]) -> float:
    """``(workers * wall - sum(busy)) / (workers * wall)``, in [0, 1].

    :param workers: worker processes (or Dask threads), >= 1
    :param wall: the invocation's wall time [s], > 0
    :param busy: each unit's run time in the invocation [s], each >= 0
    :raises ArgumentError: workers < 1, wall <= 0, a negative busy time, or more busy time than available
        (more units ran at once than ``workers``: the worker count is wrong)
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ArgumentError(f"workers must be an integer >= 1, got {workers!r}")
    if not wall > 0:
        raise ArgumentError(f"wall must be > 0 s, got {wall!r}")
    times = [float(b) for b in busy]
    if any(not b >= 0 for b in times):
        raise ArgumentError(f"busy times must be >= 0 s, got {times}")
    available = workers * wall
    used = sum(times)
    if used > available * (1 + 1e-9):
        raise ArgumentError(f"busy time {used:.3f} s exceeds {workers} workers x {wall:.3f} s: the worker count is wrong")
    return max(0.0, (available - used) / available)


@dataclass(frozen=True)
class IdleTime:
    """Worker time of the invocations that recorded it: ``available = sum(workers * wall)`` and ``busy``
    [s]; ``n_invocations`` counted, ``n_unrecorded`` skipped (not recorded: a store upgraded from before the record; invocations still running)."""

    available: float
    busy: float
    n_invocations: int
    n_unrecorded: int

    @property
    def share(self) -> float | None:
        """The idle share (None: nothing recorded)."""
        return None if self.available <= 0 else max(0.0, (self.available - self.busy) / self.available)


def store_idle(invocations: Sequence[Mapping[str, Any]], spans: Sequence[Mapping[str, Any]]) -> IdleTime:
    """The idle time of a store's invocations (``Store.invocations()`` rows, ``Store.unit_spans()`` rows).

    An invocation counts when it has ``workers``, ``started`` and ``finished`` and ran at least one unit;
    the others are counted in ``n_unrecorded``.
    """
    by_invocation: dict[int, list[Mapping[str, Any]]] = {}
    for s in spans:
        by_invocation.setdefault(int(s["invocation_id"]), []).append(s)
    available = busy = 0.0
    n = skipped = 0
    for r in invocations:
        mine = by_invocation.get(int(r["invocation_id"]), [])
        workers, t0, t1 = r.get("workers"), r.get("started"), r.get("finished")
        if not mine or not workers or t0 is None or t1 is None or t1 <= t0:
            skipped += 1
            continue
        used = [max(0.0, min(t1, s["finished"]) - max(t0, s["started"])) for s in mine]
        available += int(workers) * (t1 - t0)
        busy += sum(used)
        n += 1
    return IdleTime(available=available, busy=busy, n_invocations=n, n_unrecorded=skipped)


def idle_line(idle: IdleTime) -> str:
    """One line for the report's headline and its time section."""
    if idle.share is None:
        return "idle workers: not recorded (a store written before exo_gym recorded when each unit ran)"
    extra = f"; {count(idle.n_unrecorded, 'invocation')} without a record left out" if idle.n_unrecorded else ""
    return (f"idle workers: {100 * idle.share:.1f} % of the worker time ({idle.busy / 60:.1f} of "
            f"{idle.available / 60:.1f} worker-min busy, {count(idle.n_invocations, 'invocation')}{extra})")


def idle_text(idle: IdleTime) -> str:
    """The report's paragraph on idle workers (Markdown)."""
    return (idle_line(idle).capitalize() + ". Idle share = (workers x wall - sum of the units' wall times) / "
            "(workers x wall) per `exo-gym bench` invocation, summed over invocations: pool start, worker "
            "warm-up and workers waiting for the last long unit all count as idle.\n")
