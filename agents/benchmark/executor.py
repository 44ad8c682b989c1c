"""Run a track's units of work: in this process, in local worker processes, or on a Dask cluster.

One interface, three back-ends (:func:`make_executor` picks one):

* :class:`InProcessExecutor` (``workers=1``, and the tests): each unit runs here, in order; nothing is spawned.
* :class:`LocalExecutor` (``workers>1``): ``concurrent.futures.ProcessPoolExecutor`` (spawn context; each
  worker loads the compiled simulator once, :mod:`.worker`). Workers write their trials to the SQLite file
  themselves. **A lost worker** (SIGKILL, the OOM killer) breaks the pool: the executor replaces it (a new
  pool), and every unit that was running reruns from the store (its committed trials are replayed, the
  rest simulated); the unit whose worker died is charged one retry, and fails after ``max_retries``.
* :class:`DaskExecutor` (``scheduler=``): Dask tasks whose workers send each trial through a
  ``distributed.Queue`` to this process, the store's only writer. A lost Dask worker's task is rerun by
  the scheduler itself (its ``distributed.scheduler.allowed-failures``, default 3), then fails with
  ``KilledWorker``; the rows a rerun sends again are already stored and kept once.

The caller (:mod:`.driver`) gives, per unit, ``call(unit, sink) -> (function, args)``, evaluated at each
(re)submission so a rerun reads the unit's stored trials afresh; ``sink`` is ``("store", path)`` or
``("queue", name)``. The function runs in a worker (or here) and returns the unit's outcome dict.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import re
import signal
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from exo_gym.errors import ArgumentError, ExoGymError

from .worker import init_worker, run_reported

if sys.version_info >= (3, 11):
    from typing import Self
else:  # pragma: no cover - Python 3.10
    from typing_extensions import Self

__all__ = ["MAX_RETRIES", "WORKERS_COMPILE_NOTICE", "DaskExecutor", "Executor", "InProcessExecutor", "LocalExecutor",
           "LostWorker", "SchedulerError", "WorkerLostError", "make_executor"]

logger = logging.getLogger(__name__)

U = TypeVar("U")
Sink = tuple[str, str]
Call = Callable[[U, Sink], tuple[Callable[..., dict[str, Any]], tuple]]
_UNSAFE = re.compile(r"[^\w.-]+")  # what a Dask task key should not hold
#: A Dask scheduler address: ``[scheme://]host[:port]``, scheme one of Dask's network transports,
#: host a name, an IPv4 or a bracketed IPv6 address.
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss|ucx)://)?(?:[\w.-]+|\[[0-9A-Fa-f:.]+\])(?::\d{1,5})?$")
#: Reruns of a unit whose local worker was lost before the unit fails.
MAX_RETRIES = 2
#: What a Dask bench says while a worker without the compiled simulator in its cache compiles it.
WORKERS_COMPILE_NOTICE = "the Dask workers compile the simulator once, about 30 s"


class WorkerLostError(ExoGymError, RuntimeError):
    """A unit's worker died (SIGKILL, out of memory) more often than the executor reruns it."""


class SchedulerError(ExoGymError, ConnectionError):
    """The Dask scheduler cannot be reached (the message names its address)."""


@dataclass(frozen=True)
class LostWorker(Generic[U]):
    """A unit whose local worker died: ``retry`` of ``max_retries`` (``retry > max_retries``: it fails)."""

    unit: U
    key: str
    pid: int
    exitcode: int | None
    retry: int
    max_retries: int

    def describe(self) -> str:
        how = f"signal {signal.Signals(-self.exitcode).name}" if self.exitcode and self.exitcode < 0 else (
            f"exit status {self.exitcode}")
        if self.retry > self.max_retries:
            return f"{self.key}: its worker (pid {self.pid}) died ({how}) {self.retry} times: the unit failed"
        return (f"{self.key}: its worker (pid {self.pid}) died ({how}); worker replaced, the unit reruns from "
                f"its stored trials (retry {self.retry} of {self.max_retries})")


class Executor:
    """Runs units; see the module docstring. ``workers`` is what the ``invocations`` table records. Use it as a context
    manager (``with executor:``): a Dask executor connects on entry, before anything is stored."""

    workers: int = 1

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def run(self, units: Sequence[U], key: Callable[[U], str], call: Call, store_path: str, *,
            on_done: Callable[[U, dict[str, Any]], None],
            on_crash: Callable[[U, BaseException], dict[str, Any]],
            on_item: Callable[[tuple], None] | None = None,
            on_tick: Callable[[], None] | None = None,
            on_lost: Callable[[LostWorker], None] | None = None,
            on_status: Callable[[str], None] | None = None) -> None:
        """Run every unit (in the given order: the first ones start first); ``on_done(unit, outcome)`` in this
        process as each ends (``outcome`` from ``on_crash(unit, exc)`` if it raised or was lost).

        :param key: a unit's unique label (its store key)
        :param call: ``call(unit, sink) -> (fn, args)``; ``fn(*args)`` runs the unit
        :param store_path: the SQLite file the workers (or this process) write to
        :param on_item: a queue message of a Dask worker (``("eval", row)``, ...), handled in order
        :param on_tick: called every half second or so (a progress bar)
        :param on_lost: a unit's local worker died (logged in any case)
        :param on_status: what the workers do before the first trials, when this executor knows better than
            "starting workers" (Dask workers compiling the simulator: :data:`WORKERS_COMPILE_NOTICE`)
        :raises KeyboardInterrupt: SIGINT/SIGTERM (via the command line): the running units are stopped
        """
        raise NotImplementedError


class InProcessExecutor(Executor):
    """Each unit in this process, one after the other."""

    workers = 1

    def run(self, units, key, call, store_path, *, on_done, on_crash, on_item=None, on_tick=None, on_lost=None,
            on_status=None):
        for unit in units:
            fn, args = call(unit, ("store", store_path))
            try:
                outcome = fn(*args)
            except ExoGymError as exc:
                if _stops_everything(exc):
                    raise
                outcome = on_crash(unit, exc)
            except Exception as exc:  # noqa: BLE001  (a crash outside the unit's own error handling)
                outcome = on_crash(unit, exc)
            on_done(unit, outcome)
            if on_tick is not None:
                on_tick()


def _stops_everything(exc: BaseException) -> bool:
    """A store that refuses writes (disk full, ...) stops the whole bench, not one unit."""
    from .store import StoreWriteError

    return isinstance(exc, StoreWriteError)


class LocalExecutor(Executor):
    """Units in ``workers`` local processes (spawn), a lost worker replaced (see the module docstring)."""

    def __init__(self, workers: int, max_retries: int = MAX_RETRIES, warm: bool = True) -> None:
        self.workers = workers
        self.max_retries = max_retries
        self.warm = warm

    def run(self, units, key, call, store_path, *, on_done, on_crash, on_item=None, on_tick=None, on_lost=None,
            on_status=None):
        queue = list(units)
        retries: dict[str, int] = {}
        blind = 0  # pool losses with no unit to blame (a worker dying in its warm-up)
        ctx = multiprocessing.get_context("spawn")
        before = set(multiprocessing.active_children())
        while queue:
            started = ctx.SimpleQueue()
            pool = cf.ProcessPoolExecutor(max_workers=max(1, min(self.workers, len(queue))), mp_context=ctx,
                                          initializer=init_worker, initargs=(os.getpid(), started, self.warm))
            running: dict[str, int] = {}  # unit key -> worker pid
            procs: dict[int, Any] = {}
            broken = False
            finished: set[str] = set()
            try:
                futures = {pool.submit(run_reported, key(u), *call(u, ("store", store_path))): u for u in queue}
                pending = set(futures)
                while pending:
                    done, pending = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
                    procs.update({p.pid: p for p in multiprocessing.active_children() if p not in before})
                    while not started.empty():
                        k, pid = started.get()
                        running[k] = pid
                    for fut in done:
                        unit = futures[fut]
                        try:
                            outcome = fut.result()
                        except cf.process.BrokenProcessPool:
                            broken = True
                            continue
                        except ExoGymError as exc:
                            if _stops_everything(exc):
                                raise
                            outcome = on_crash(unit, exc)
                        except Exception as exc:  # noqa: BLE001  (a crash outside the unit's own error handling)
                            outcome = on_crash(unit, exc)
                        finished.add(key(unit))
                        running.pop(key(unit), None)
                        on_done(unit, outcome)
                    if on_tick is not None:
                        on_tick()
            except BaseException:
                # SIGINT/SIGTERM or a write error: cancel what has not started and stop the running units now
                pool.shutdown(wait=False, cancel_futures=True)
                _stop(multiprocessing.active_children(), before)
                raise
            pool.shutdown(wait=True)
            if not broken:
                return
            while not started.empty():
                k, pid = started.get()
                running[k] = pid
            queue = [u for u in queue if key(u) not in finished]
            blamed = False
            for unit in list(queue):
                k = key(unit)
                pid = running.get(k)
                if pid is None:
                    continue
                code = procs[pid].exitcode if pid in procs else None
                if code == -signal.SIGTERM:
                    continue  # stopped by the pool when another worker died: rerun, not charged
                blamed = True
                retries[k] = retries.get(k, 0) + 1
                lost = LostWorker(unit, k, pid, code, retries[k], self.max_retries)
                logger.warning(lost.describe())
                if on_lost is not None:
                    on_lost(lost)
                if retries[k] > self.max_retries:
                    queue.remove(unit)
                    on_done(unit, on_crash(unit, WorkerLostError(lost.describe())))
            if not blamed:
                blind += 1
                if blind > self.max_retries:
                    error = WorkerLostError(f"the worker pool lost a worker {blind} times before any unit started")
                    for unit in queue:
                        on_done(unit, on_crash(unit, error))
                    return


def _stop(children: Sequence[Any], before: set) -> None:
    workers = [p for p in children if p not in before]
    for proc in workers:
        proc.terminate()
    for proc in workers:
        proc.join(5)


class DaskExecutor(Executor):
    """Units as Dask tasks on ``scheduler`` (an address ``tcp://host:port`` or a ``distributed.Client``)."""

    def __init__(self, scheduler: Any, timeout: float = 10.0, warm: bool = True) -> None:
        """:raises ArgumentError: ``scheduler`` is a string that is not a ``[tcp|tls|ws|wss|ucx://]host[:port]``
        address (checked here, before anything connects or is stored)"""
        if isinstance(scheduler, str) and not _ADDRESS.match(scheduler):
            raise ArgumentError(f"scheduler must be a Dask scheduler address [tcp|tls|ws|wss|ucx://]host[:port] "
                                f"(e.g. tcp://127.0.0.1:8786), got {scheduler!r}")
        self.scheduler = scheduler
        self.warm = warm
        self.timeout = timeout
        self.workers = 0
        self._client: Any = None
        self._own = False

    def __enter__(self) -> Self:
        """Connect to the scheduler (a given ``Client`` is used as is).

        :raises SchedulerError: it cannot be reached within ``timeout`` seconds
        """
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - the cluster extra
            raise ExoGymError('--scheduler needs Dask distributed: pip install "exo_gym[cluster]"') from exc
        if isinstance(self.scheduler, Client):
            self._client, self._own = self.scheduler, False
            return self
        try:
            self._client, self._own = Client(self.scheduler, timeout=self.timeout), True
        except (OSError, TimeoutError) as exc:
            raise SchedulerError(f"cannot reach the Dask scheduler {self.scheduler} within {self.timeout:g} s: "
                                 f"{exc}") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._own:
            self._client.close()
        self._client, self._own = None, False

    def run(self, units, key, call, store_path, *, on_done, on_crash, on_item=None, on_tick=None, on_lost=None,
            on_status=None):
        from distributed import Queue

        from .progress import STARTING, compiled
        from .worker import warm_simulator

        client = self._client
        if client is None:
            raise ExoGymError("a DaskExecutor runs inside `with executor:` (it connects there)")
        futures: dict = {}
        try:
            queue = Queue(f"exo-gym-{uuid.uuid4().hex}", client=client)
            if self.warm:
                compiling = on_status is not None and not all(client.run(compiled).values())
                if compiling:  # each worker without the kernels in its cache compiles them now
                    on_status(WORKERS_COMPILE_NOTICE)
                client.run(warm_simulator)
                if compiling:
                    on_status(STARTING)
            self.workers = sum(client.nthreads().values())
            futures = {  # a higher priority runs first: the units' order
                client.submit(fn, *args, pure=False, key=f"exo-gym-{_UNSAFE.sub('_', key(u))}-{uuid.uuid4().hex[:8]}",
                              priority=len(units) - k): u
                for k, u in enumerate(units)
                for fn, args in [call(u, ("queue", queue.name))]
            }

            def drain() -> int:
                items = queue.get(batch=True)
                for item in items:
                    if on_item is not None:
                        on_item(item)
                return len(items)

            pending = dict(futures)
            while pending:
                n = drain()
                finished = [f for f in pending if f.done()]
                if finished:
                    drain()  # a task's puts complete before it returns: its rows are all in the queue now
                for fut in finished:
                    unit = pending.pop(fut)
                    try:
                        outcome = fut.result()
                    except Exception as exc:  # noqa: BLE001  (the task raised, or its worker died too often)
                        outcome = on_crash(unit, exc)
                    on_done(unit, outcome)
                if on_tick is not None:
                    on_tick()
                if not n and not finished:
                    time.sleep(0.2)
        except BaseException:
            if futures:  # SIGINT/SIGTERM or a write error: the cluster stops the tasks too
                client.cancel(list(futures))
            raise


def make_executor(workers: int | None = None, scheduler: Any = None, warm: bool = True) -> Executor:
    """The back-end for ``--workers`` / ``--scheduler``: Dask with a scheduler, else in-process for one worker,
    else local processes (default: the CPU count).

    :param warm: workers load the simulator when they start (False: the units' env does not use it)
    """
    if scheduler is not None:
        return DaskExecutor(scheduler, warm=warm)
    n = workers or os.cpu_count() or 1
    return InProcessExecutor() if n == 1 else LocalExecutor(n, warm=warm)
