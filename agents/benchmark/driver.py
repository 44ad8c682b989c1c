"""Run a track into a results folder: lock the folder, record the invocation, run the units over an executor.

``run_track(config, out, workers=..., scheduler=...)`` is the one way every track runs (the config's type
picks the track, :func:`track_for`; ``workers`` and ``scheduler`` the executor, :func:`.executor.make_executor`). It holds the folder's bench lock
(:mod:`.lock`), marks a dead ``running`` invocation ``interrupted``, lets the track register its units (a
refused setting stops here, before the invocation is recorded), records the invocation with its provenance,
loads the compiled simulator once in this process (so the one-time compile is said and kept out of the ETA,
:mod:`.progress`), then runs each phase's units not yet done. Killed or interrupted units resume by replay
when the same command runs again (:mod:`.replay`).
"""

from __future__ import annotations

import logging
import os
import platform
import socket
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from exo_gym.errors import ArgumentTypeError, ExoGymWarning

from .config import OptimiserConfig, TrackConfig
from .executor import Executor, InProcessExecutor, LostWorker, make_executor
from .lock import bench_lock
from .progress import COMPILE_NOTICE, STARTING, ProgressBar, compiled, warm_up
from .provenance import env_spec, git_commit, package_versions
from .store import Store, StoreError, store_file
from .track import Summary, Track

__all__ = ["MixedVersionsWarning", "run_track", "track_for"]

logger = logging.getLogger(__name__)


class MixedVersionsWarning(ExoGymWarning):
    """A store resumed by another exo_gym version than the one that wrote its earlier trials."""


def track_for(config: TrackConfig) -> Track:
    """The track of a config: :class:`.hil.HilConfig` -> hil, :class:`.transfer.TransferConfig` -> transfer,
    :class:`.config.OptimiserConfig` -> optimisers."""
    from .hil import HilConfig
    from .optimisers import OptimiserTrack
    from .transfer import TransferConfig, TransferTrack

    if isinstance(config, TransferConfig):
        return TransferTrack(config)
    if isinstance(config, HilConfig):
        return OptimiserTrack(config, name="hil")
    if isinstance(config, OptimiserConfig):
        return OptimiserTrack(config)
    raise ArgumentTypeError(f"config must be a track's config (OptimiserConfig, HilConfig, TransferConfig), got "
                            f"{type(config).__name__}")


def run_track(config: TrackConfig, out: str | os.PathLike[str], *, workers: int | None = None,
              scheduler: Any = None, progress: bool = True, command: str = "",
              on_outcome: Callable[[Mapping[str, Any]], None] | None = None,
              on_ready: Callable[[], None] | None = None) -> Summary:
    """Run every unit of ``config``'s track not yet done in ``out``'s store (resuming unfinished ones).

    :param workers: 1: in this process; more: local worker processes (default: the CPU count)
    :param scheduler: a Dask scheduler address (``"tcp://host:port"``) or a ``distributed.Client`` (then
        ``workers`` is ignored)
    :param progress: a tqdm bar of trials stored, the best reduction so far, the units done
    :param command: the command line, for the invocation's row
    :param on_outcome: called with each finished unit's outcome (``status``, ``error``, ``pid``, counts, ...)
    :param on_ready: called once the back-end is up (Dask connected), the folder locked and the invocation
        recorded, before any unit runs (the command line prints what it runs there)
    :raises ArgumentError: an agent or env keyword no signature takes, or units whose stored trials conflict
        with the settings; nothing is run
    :raises StoreError: the store is unusable or refuses a write (disk full: the run stops, the rows stay
        consistent); :class:`~.lock.BenchLockedError` when another bench holds the folder
    :raises SchedulerError: the Dask scheduler cannot be reached
    :raises KeyboardInterrupt: SIGINT (or SIGTERM via the command line): the running units are stopped and
        marked ``interrupted``, and so is the invocation
    """
    t_start = time.perf_counter()
    track = track_for(config)
    simulated = _simulated(config.env_id)
    executor = make_executor(workers, scheduler, warm=simulated)
    track.check()  # a typo in agent_kwargs / env_kwargs stops here, before anything is stored
    with executor:  # Dask connects here, before anything is stored
        path = store_file(out, create=True)
        with bench_lock(path.parent):
            store = Store(path)
            try:
                return _run_locked(track, store, Path(out), executor, progress, command, t_start, on_outcome,
                                   on_ready, simulated)
            finally:
                store.close()


def _run_locked(track: Track, store: Store, out: Path, executor: Executor, progress: bool, command: str,
                t_start: float, on_outcome: Callable[[Mapping[str, Any]], None] | None,
                on_ready: Callable[[], None] | None, simulated: bool) -> Summary:
    store.mark_stale_invocations()  # we hold the folder's lock: a 'running' invocation is a dead one
    track.prepare(store)  # refuses changed settings or a shrunk budget before the invocation is recorded
    record = track.run_record()
    versions = package_versions()
    _warn_mixed_versions(store.invocations(), versions["exo_gym"], out)
    invocation_id = store.start_invocation(
        command=command, preset=record["preset"], config=record["config"], versions=versions,
        env_spec=env_spec(record["env_id"]), git_commit=git_commit(), host=socket.gethostname(),
        python=platform.python_version(),
    )
    summary = Summary(out=out, invocation_id=invocation_id, track=track.name, n_units=0, n_done=0, n_already_done=0,
                      n_new_trials=0, n_replayed=0, n_retried=0, wall_time=0.0, status="done")
    status = "failed"  # an error (store, settings) fails the invocation; an interrupt marks it below
    warmed = not simulated  # an env that does not use the simulator (a test's) needs no warm-up
    try:
        if on_ready is not None:
            on_ready()
        for phase in range(1, track.phases + 1):
            todo, n_units = track.plan(store, invocation_id, phase)
            summary.n_units += n_units
            summary.n_already_done += n_units - len(todo)
            if not todo:
                continue
            warm = not warmed and (isinstance(executor, InProcessExecutor) or (not _remote(executor) and not compiled()))
            _run_phase(track, store, invocation_id, executor, todo, progress, summary, on_outcome, warm)
            warmed = warmed or warm
        summary.n_done += summary.n_already_done
        status = "done" if summary.n_done == summary.n_units and not summary.failed else "incomplete"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    finally:
        try:  # best effort: after a write error (disk full) this may fail too, and the first error counts
            store.finish_invocation(invocation_id, status)
        except StoreError:
            if status not in ("failed", "interrupted"):
                raise
    summary.status = status
    summary.wall_time = time.perf_counter() - t_start
    return summary


def _simulated(env_id: str) -> bool:
    """Whether the env is one of exo_gym's (whose simulator the workers load first)."""
    return env_id.rpartition(":")[2].startswith("exo_gym/")


def _remote(executor: Executor) -> bool:
    from .executor import DaskExecutor

    return isinstance(executor, DaskExecutor)


def _run_phase(track: Track, store: Store, invocation_id: int, executor: Executor, todo: Sequence[Any], progress: bool,
               summary: Summary, on_outcome: Callable[[Mapping[str, Any]], None] | None, warm: bool) -> None:
    """Run one phase's units under a progress bar; ``warm``: load (or compile) the simulator here first."""
    n, total, _ = track.progress(store, todo)
    waiting = "waiting for the first unit to end" if isinstance(executor, InProcessExecutor) else STARTING
    bar = ProgressBar(total, n, progress, desc=f"bench {track.name}", status=COMPILE_NOTICE if warm and not compiled()
                      else waiting)
    finished: set[str] = set()

    def on_done(unit: Any, outcome: Mapping[str, Any]) -> None:
        track.finish(store, invocation_id, unit, outcome)
        finished.add(unit.key)
        if outcome["status"] == "done":
            summary.n_done += 1
        else:
            summary.failed.append((unit.key, str(outcome.get("error"))))
        summary.n_new_trials += int(outcome.get("n_live", 0))
        summary.n_replayed += int(outcome.get("n_replayed", 0))
        if on_outcome is not None:
            on_outcome(outcome)

    def on_tick() -> None:
        n, _, best = track.progress(store, todo)
        bar.update(n, best, len(finished), len(todo))

    def on_lost(lost: LostWorker) -> None:
        summary.n_retried += 1
        store.note_retry(invocation_id, lost.key, lost.describe())

    store.set_invocation_workers(invocation_id, max(1, min(executor.workers, len(todo))) if executor.workers else 0)
    try:
        if warm:  # the one-time compile here, before the workers start: said by the bar, outside its ETA
            warm_up()
            bar.set_status(waiting)
        executor.run(todo, lambda u: u.key, track.call, str(store.path), on_done=on_done, on_crash=track.crashed,
                     on_item=lambda item: track.on_item(store, item), on_tick=on_tick, on_lost=on_lost,
                     on_status=bar.set_status)
    except KeyboardInterrupt:
        track.interrupted(store, todo, finished)
        raise
    finally:
        bar.close()
    if _remote(executor):
        store.set_invocation_workers(invocation_id, executor.workers)


def _warn_mixed_versions(runs: Sequence[Mapping[str, Any]], now: str | None, out: Any) -> None:
    """Warn when earlier invocations in the store ran another exo_gym: its trials then mix two simulators
    (each invocation's versions stay in the report's provenance)."""
    earlier = {str((r.get("versions") or {}).get("exo_gym")) for r in runs} - {"None", str(now)}
    if earlier:
        warnings.warn(
            f"{out}: earlier runs in this store used exo_gym {', '.join(sorted(earlier))}; new trials come from "
            f"exo_gym {now} (a trial's figures may differ between versions: start a new --out to compare)",
            MixedVersionsWarning, stacklevel=4,
        )
