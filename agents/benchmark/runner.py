"""Run the benchmark's cells (agent x strategy x seed) in local processes or on a Dask cluster.

Each cell is one :func:`agents.run` on a fresh env and a fresh agent, in a worker process. Its
evaluations are committed to the store one by one as the trials end (:mod:`.store`).

**Resume by replay.** Optimisers are stateful, so a cell that was killed mid-way restarts with a fresh
agent, seeded as before, whose first asks are answered from the store instead of the simulator:
:class:`ReplayEnv` checks that every asked action equals the stored one (an agent that is not
deterministic given its seed and history, or changed settings, stops the cell with
:class:`ReplayMismatchError` rather than mixing two runs), returns the stored reward and info, and
simulates only the evaluations that are missing. No finished evaluation is repeated or lost; the
rows' primary key ``(cell_id, idx)`` makes a repeat impossible rather than unlikely. Limits: a cell
whose agent uses the warm-start rule (``algorithm1``/``algorithm2``) or an env with ``warm_start=True``
cannot be resumed mid-way (the env's start state is not stored) and says so; with ``noise > 0`` the
resumed trials draw other noise than an uninterrupted run would.

**Parallel model.** Cells are independent tasks of an existing engine, nothing home-made:
``concurrent.futures.ProcessPoolExecutor`` (spawn context, each worker loads the numba cache once)
by default, or ``distributed.Client(scheduler)`` for a Dask cluster. Local workers write to the
SQLite file themselves (WAL mode, one short transaction per evaluation) through the runner's sink
protocol (:class:`agents.TrialSink`) and die (SIGTERM) as soon as the main process dies; Dask workers may
be on other machines, so they send each row through a ``distributed.Queue`` to the client, which is the
only writer. The client reads the stored rows of a cell and ships them with
the task, so the workers never need the file.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import platform
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
import uuid
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from exo_gym.errors import ExoGymError, ExoGymWarning
from exo_gym.protocols import ExperimentEnv

from .config import BenchConfig, CellSpec
from .lock import bench_lock
from .schedule import expected_cost, longest_first
from .settings import check_settings, registered_spec
from .store import Store, StoreError, StoreWriteError, finite_or_none, store_file

__all__ = ["BenchSummary", "ReplayEnv", "ReplayMismatchError", "run_benchmark", "run_cell"]

_VERSIONED = (
    "exo_gym", "numpy", "scipy", "numba", "gymnasium", "cma", "scikit-optimize", "scikit-learn", "optuna", "torch",
    "stable-baselines3", "dask", "distributed", "tqdm", "matplotlib",
)


class ReplayMismatchError(ExoGymError, RuntimeError):
    """On resume, the fresh agent asked another action than the stored run did (not deterministic)."""


class ReplayEnv(gym.Wrapper):
    """Answer the first ``len(prior)`` steps from stored evaluations, simulate the rest.

    :param env: the cell's env
    :param prior: stored rows in index order (``action``, ``reward``, ``info``)
    :param atol: tolerance of the action check (the env's float32 actions are stored exactly)
    """

    def __init__(self, env: gym.Env, prior: Sequence[Mapping[str, Any]], atol: float = 1e-6) -> None:
        super().__init__(env)
        self.prior = list(prior)
        self.atol = atol
        self.n_replayed = 0
        self.n_live = 0
        self._obs: Any = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = obs
        return obs, info

    def step(self, action):
        i = self.n_replayed
        if i < len(self.prior):
            row = self.prior[i]
            a = np.asarray(action, dtype=float).reshape(-1)
            stored = np.asarray(row["action"], dtype=float)
            if a.shape != stored.shape or not np.allclose(a, stored, rtol=0.0, atol=self.atol):
                raise ReplayMismatchError(
                    f"resume: evaluation {i} asked action {np.round(a, 6).tolist()} but the stored run evaluated "
                    f"{np.round(stored, 6).tolist()}; the agent is not deterministic given its seed and history "
                    "(or its settings changed), so the cell cannot be resumed by replay: delete its rows or use "
                    "another --out folder"
                )
            self.n_replayed += 1
            if isinstance(self.env.unwrapped, ExperimentEnv) and "participant_level" in row["info"]:
                self.env.unwrapped.restore_experiment(row["info"])  # the participant's state after the stored trial (human-in-the-loop)
            return self._obs, float(row["reward"]), True, False, dict(row["info"])
        self.n_live += 1
        return self.env.step(action)


# -- one cell, in a worker ------------------------------------------------------------------------------


class _StoreSink:
    """The cell's rows in the SQLite file (a :class:`agents.TrialSink`); replayed evaluations are stored already."""

    def __init__(self, path: str, row: Callable[[Any], dict[str, Any]], cell_id: int, n_prior: int) -> None:
        self.store = Store(path, create=False)
        self.row, self.cell_id, self.n_prior = row, cell_id, n_prior

    def write(self, evaluation: Any) -> None:
        if evaluation.index >= self.n_prior:
            self.store.add_evaluation(self.row(evaluation))

    def add_agent_time(self, evaluations: Sequence[Any], seconds: float) -> None:
        live = [e.index for e in evaluations if e.index >= self.n_prior]
        if live and seconds > 0:
            self.store.add_agent_time(self.cell_id, live, seconds / len(evaluations))

    def close(self) -> None:
        self.store.close()


class _QueueSink:
    """The cell's rows sent through a Dask queue to the client, the store's only writer (a :class:`agents.TrialSink`)."""

    def __init__(self, name: str, row: Callable[[Any], dict[str, Any]], cell_id: int, n_prior: int) -> None:
        from distributed import Queue

        self.queue = Queue(name)
        self.row, self.cell_id, self.n_prior = row, cell_id, n_prior

    def write(self, evaluation: Any) -> None:
        if evaluation.index >= self.n_prior:
            self.queue.put(("eval", self.row(evaluation)))

    def add_agent_time(self, evaluations: Sequence[Any], seconds: float) -> None:
        live = [e.index for e in evaluations if e.index >= self.n_prior]
        if live and seconds > 0:
            self.queue.put(("time", self.cell_id, live, seconds / len(evaluations)))

    def close(self) -> None:
        pass


def run_cell(
    spec: CellSpec,
    cell_id: int,
    run_id: int,
    prior: Sequence[Mapping[str, Any]],
    sink: tuple[str, str],
) -> dict[str, Any]:
    """Run (or finish) one cell; every new evaluation goes to ``sink`` as it ends.

    :param prior: the cell's stored rows, replayed before anything is simulated
    :param sink: ``("store", path)`` (write to the SQLite file) or ``("queue", name)`` (a Dask queue)
    :return: the outcome (status, error, provenance, counts and times)
    """
    import agents
    import exo_gym  # noqa: F401  (registers the env ids)

    t0, started = time.perf_counter(), time.time()
    prior = sorted(prior, key=lambda r: r["idx"])[: spec.budget]
    if [r["idx"] for r in prior] != list(range(len(prior))):
        raise RuntimeError(f"{spec.label}: the stored evaluations are not 0..{len(prior) - 1} (a gap): cannot replay")
    n_prior = len(prior)
    if n_prior and spec.env_kwargs.get("warm_start"):
        raise RuntimeError(f"{spec.label}: an env with warm_start=True cannot be resumed mid-way (start state not stored)")
    agent = agents.make(spec.agent.partition("@")[0], **dict(spec.agent_kwargs))  # "cmaes@60s": a labelled cmaes
    if n_prior and agent.warm_start_commit:
        raise RuntimeError(
            f"{spec.label}: the agent moves the warm start (Algorithm 1/2) during the replayed evaluations; the "
            "env's start state is not stored, so this cell cannot be resumed mid-way"
        )
    out = _make_sink(sink, lambda ev: evaluation_row(spec, cell_id, run_id, ev, agent.version), cell_id, n_prior)
    env = ReplayEnv(gym.make(spec.env_id, strategy=spec.strategy, **dict(spec.env_kwargs)), prior)
    try:
        result = agents.run(agent, env, budget=spec.budget, seed=spec.seed, on_error="warn", sink=out)
    finally:
        env.close()
        out.close()
    if result.error is not None:
        status, error = "failed", f"{result.error.source} {result.error.stage}: {result.error.type}: {result.error.message}"
    elif result.interrupted:
        status, error = "pending", "interrupted"
    else:
        status, error = "done", None
    best = result.best
    return {
        "cell_id": cell_id,
        "label": spec.label,
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "status": status,
        "error": error,
        "traceback": result.error.traceback if result.error is not None else None,
        "provenance": result.agent,
        "n_prior": n_prior,
        "n_replayed": env.n_replayed,
        "n_live": env.n_live,
        "n_total": result.n_evaluations,
        "wall_time": time.perf_counter() - t0,
        "started": started,
        "finished": time.time(),
        "best_reward": None if best is None else best.reward,
    }


def evaluation_row(spec: CellSpec, cell_id: int, run_id: int, ev: Any, agent_version: str) -> dict[str, Any]:
    """The store row of an :class:`agents.Evaluation`."""
    info = ev.info
    return {
        "cell_id": cell_id,
        "idx": int(ev.index),
        "agent": spec.agent,
        "agent_version": str(agent_version),
        "strategy": spec.strategy,
        "seed": int(spec.seed),
        "batch": int(ev.batch),
        "action": [float(x) for x in np.asarray(ev.action).reshape(-1)],
        "params": {k: float(v) for k, v in ev.params.items()},
        "reward": float(ev.reward),
        "best_reward": finite_or_none(ev.best_reward),
        "cost": finite_or_none(info.get("cost")),
        "reduction": finite_or_none(info.get("reduction")),
        "feasible": int(bool(ev.feasible)),
        "reason": str(ev.reason),
        "metabolic_cost": finite_or_none(info.get("metabolic_cost"), missing=-1.0),
        "passive_metabolic_cost": finite_or_none(info.get("passive_metabolic_cost"), missing=-1.0),
        "eval_time": float(ev.eval_time),
        "agent_time": float(ev.agent_time),
        "wall_clock": time.time(),
        "run_id": int(run_id),
        "info": info,
    }


def _make_sink(sink: tuple[str, str], row: Callable[[Any], dict[str, Any]], cell_id: int,
               n_prior: int) -> _StoreSink | _QueueSink:
    kind, where = sink
    if kind == "store":
        return _StoreSink(where, row, cell_id, n_prior)
    if kind == "queue":
        return _QueueSink(where, row, cell_id, n_prior)
    raise ValueError(f"unknown sink {sink!r}")


def warm_worker(parent_pid: int | None = None) -> None:
    """A worker process's start: load the compiled simulator (numba cache) and the passive gait once.

    :param parent_pid: the process that must stay alive: the worker then dies on SIGTERM (the default action,
        set explicitly) and gets SIGTERM once it is orphaned (the main process was killed), so it writes nothing
        more; a kill mid-transaction leaves no partial row (SQLite rolls it back)
    """
    if parent_pid is not None:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        _sigterm_when_orphaned(parent_pid)
    from exo_gym.strategies import get_strategy
    from exo_gym.trial import evaluate
    from exo_gym.trial_config import TrialConfig

    s = get_strategy(3)
    evaluate(s, s.default, config=TrialConfig(n_steps=1, stability=False))


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _sigterm_when_orphaned(parent_pid: int) -> None:
    """Have the kernel send this process SIGTERM when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``: no
    thread, no polling); elsewhere a daemon thread checks the parent once a second."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ok = ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
        except (OSError, AttributeError):
            ok = False
        if ok:
            if os.getppid() != parent_pid:  # orphaned before the request took effect
                os.kill(os.getpid(), signal.SIGTERM)
            return
    threading.Thread(target=_poll_parent, args=(parent_pid,), name="exo-gym-orphan-watch", daemon=True).start()


def _poll_parent(parent_pid: int, period: float = 1.0) -> None:
    while os.getppid() == parent_pid:
        time.sleep(period)
    os.kill(os.getpid(), signal.SIGTERM)


# -- the driver -------------------------------------------------------------------------------------------


@dataclass
class BenchSummary:
    """What :func:`run_benchmark` did."""

    out: Path
    run_id: int
    n_cells: int
    n_done: int
    n_failed: int
    n_already_done: int
    n_new_evaluations: int
    n_replayed: int
    wall_time: float
    status: str
    failed: list[tuple[str, str]] = field(default_factory=list)


def run_benchmark(
    config: BenchConfig,
    out: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: Any = None,
    progress: bool = True,
    command: str = "",
    on_outcome: Callable[[dict[str, Any]], None] | None = None,
) -> BenchSummary:
    """Run every cell of ``config`` not yet done in ``out``'s store (resuming unfinished ones).

    :param workers: local worker processes (default: the CPU count); ignored with ``scheduler``
    :param scheduler: a Dask scheduler address (``"tcp://host:port"``) or a ``distributed.Client``
    :param progress: tqdm bar of evaluations done, best reduction so far, time left
    :param command: the command line, for the run's metadata
    :param on_outcome: called with each finished cell's outcome dict
    :raises ValueError: an agent or env keyword no signature takes, or cells whose stored trials conflict
        with the settings (other settings, a budget below the stored trials); nothing is run
    :raises StoreError: the store is unusable or refuses a write (disk full: the run stops, the rows stay
        consistent); :class:`~.lock.BenchLockedError` when another bench holds the folder
    :raises KeyboardInterrupt: SIGINT (or SIGTERM via the CLI): the workers are terminated, the run and its
        unfinished cells are marked ``interrupted``
    """
    t_start = time.perf_counter()
    check_settings(config)  # a typo in agent_kwargs / env_kwargs stops here, before anything is stored
    path = store_file(out, create=True)
    with bench_lock(path.parent):
        store = Store(path)
        try:
            return _run_locked(config, store, out, workers, scheduler, progress, command, on_outcome, t_start)
        finally:
            store.close()


def _run_locked(config: BenchConfig, store: Store, out, workers, scheduler, progress: bool, command: str,
                on_outcome, t_start: float) -> BenchSummary:
    store.mark_stale_runs()  # we hold the folder's lock: a 'running' invocation is a dead one
    specs = config.cells()
    cell_ids = store.ensure_cells(  # refuses changed settings or a shrunk budget before the run is recorded
        [dict(agent=s.agent, strategy=s.strategy, seed=s.seed, budget=s.budget, agent_kwargs=s.agent_kwargs,
              env_kwargs=s.env_kwargs, env_id=s.env_id) for s in specs], None)
    versions = package_versions()
    _warn_mixed_versions(store.runs(), versions["exo_gym"], out)
    run_id = store.start_run(
        command=command, preset=config.preset, config=config.as_dict(), versions=versions,
        env_spec=env_spec(config.env_id), git_commit=git_commit(), host=socket.gethostname(),
        python=platform.python_version(),
    )
    todo: list[tuple[CellSpec, int, list[dict[str, Any]]]] = []
    already = 0
    cells_now = {c["cell_id"]: c for c in store.cells()}
    for spec, cid in zip(specs, cell_ids):
        prior = store.evaluations(cid)
        if cells_now[cid]["status"] == "done" and len(prior) >= spec.budget:
            already += 1
            continue
        if len(prior) >= spec.budget:  # killed after its last trial: nothing left to simulate
            store.set_cell(cid, status="done", run_id=run_id)
            already += 1
            continue
        todo.append((spec, cid, prior))
    todo = longest_first(todo, lambda t: expected_cost(t[0], done=len(t[2])))  # LPT: the long GP runs first
    total = sum(s.budget for s in specs)
    bar = _bar(total, store.progress(cell_ids)[0], progress)
    outcomes: list[dict[str, Any]] = []
    status = "done"
    try:
        if todo:
            if scheduler is not None:
                outcomes = _run_dask(todo, store, run_id, scheduler, cell_ids, bar, on_outcome)
            else:
                outcomes = _run_local(todo, store, run_id, workers, cell_ids, bar, on_outcome)
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    except StoreError:
        status = "failed"
        raise
    finally:
        bar.close()
        failed = [(o["label"], o["error"]) for o in outcomes if o["status"] == "failed"]
        n_done = sum(o["status"] == "done" for o in outcomes)
        if status == "done" and (failed or n_done < len(todo)):
            status = "incomplete"
        try:  # best effort: after a write error (disk full) these may fail too, and the first error counts
            if status == "interrupted":
                finished = {o["cell_id"] for o in outcomes}
                for _, cid, _ in todo:
                    if cid not in finished:
                        store.set_cell(cid, status="interrupted", error="interrupted (SIGINT/SIGTERM)")
            store.finish_run(run_id, status)
        except StoreError:
            if status not in ("failed", "interrupted"):
                raise
    return BenchSummary(
        out=Path(out), run_id=run_id, n_cells=len(cell_ids), n_done=n_done + already, n_failed=len(failed),
        n_already_done=already, n_new_evaluations=sum(o.get("n_live", 0) for o in outcomes),
        n_replayed=sum(o.get("n_replayed", 0) for o in outcomes), wall_time=time.perf_counter() - t_start,
        status=status, failed=failed,
    )


class MixedVersionsWarning(ExoGymWarning):
    """A store resumed by another exo_gym version than the one that wrote its earlier trials."""


def _warn_mixed_versions(runs: Sequence[Mapping[str, Any]], now: str | None, out: Any) -> None:
    """Warn when earlier invocations in the store ran another exo_gym: its trials then mix two simulators
    (each invocation's versions stay in the report's provenance)."""
    earlier = {str((r.get("versions") or {}).get("exo_gym")) for r in runs} - {"None", str(now)}
    if earlier:
        warnings.warn(
            f"{out}: earlier runs in this store used exo_gym {', '.join(sorted(earlier))}; new trials come from "
            f"exo_gym {now} (a trial's figures may differ between versions: start a new --out to compare)",
            MixedVersionsWarning, stacklevel=3,
        )


def _finish(store: Store, run_id: int, outcome: dict[str, Any], on_outcome) -> None:
    store.set_cell(outcome["cell_id"], status=outcome["status"], error=outcome["error"],
                   provenance=outcome.get("provenance"), wall_time=outcome.get("wall_time"), run_id=run_id)
    if outcome.get("started") is not None:
        store.add_cell_span(outcome["cell_id"], run_id, outcome["started"], outcome["finished"])
    if on_outcome is not None:
        on_outcome(outcome)


def _crashed(spec: CellSpec, cid: int, exc: BaseException) -> dict[str, Any]:
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return {"cell_id": cid, "label": spec.label, "status": "failed", "error": f"{type(exc).__name__}: {exc}",
            "traceback": tb, "provenance": None, "n_live": 0, "n_replayed": 0, "wall_time": None}


def _run_local(todo, store: Store, run_id: int, workers: int | None, cell_ids, bar, on_outcome) -> list[dict]:
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(todo)))
    store.set_run_workers(run_id, n_workers)
    ctx = multiprocessing.get_context("spawn")
    outcomes = []
    before = set(multiprocessing.active_children())
    pool = cf.ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=warm_worker,
                                  initargs=(os.getpid(),))
    try:
        futures = {
            pool.submit(run_cell, spec, cid, run_id, prior, ("store", str(store.path))): (spec, cid)
            for spec, cid, prior in todo
        }
        pending = set(futures)
        while pending:
            done, pending = cf.wait(pending, timeout=0.5, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                spec, cid = futures[fut]
                try:
                    outcome = fut.result()
                except StoreWriteError:  # the store cannot take more rows (disk full, ...): stop everything
                    raise
                except Exception as exc:  # noqa: BLE001  (a crash outside agents.run: bad settings, dead worker)
                    outcome = _crashed(spec, cid, exc)
                outcomes.append(outcome)
                _finish(store, run_id, outcome, on_outcome)
            _update_bar(bar, *store.progress(cell_ids), len(outcomes), len(todo))
    except BaseException:
        # SIGINT/SIGTERM or a write error: cancel what has not started and stop the running cells now (a
        # worker killed mid-transaction leaves no partial row: SQLite rolls it back)
        pool.shutdown(wait=False, cancel_futures=True)
        workers_now = [p for p in multiprocessing.active_children() if p not in before]
        for proc in workers_now:
            proc.terminate()
        for proc in workers_now:
            proc.join(5)
        raise
    pool.shutdown(wait=True)
    return outcomes


def run_on_dask(
    scheduler: Any,
    name: str,
    submit: Callable[[Any, str], dict[Any, Any]],
    on_item: Callable[[tuple], None],
    on_done: Callable[[Any, Any], None],
    on_crash: Callable[[Any, BaseException], Any],
    on_client: Callable[[Any], None] | None = None,
    on_tick: Callable[[], None] | None = None,
) -> None:
    """Run tasks on a Dask cluster whose workers send their rows through one ``distributed.Queue`` to this
    process, the store's only writer (the optimiser benchmark's cells and the transfer track's jobs).

    :param scheduler: a ``distributed.Client`` or a scheduler address (then a client is opened and closed here)
    :param name: the queue's name prefix
    :param submit: ``submit(client, queue_name)`` submits the tasks: ``{future: tag}``
    :param on_item: handles one queue message (the workers' ``queue.put`` items), in order
    :param on_done: ``on_done(tag, outcome)`` for each finished task, after all its messages were handled;
        ``outcome`` is the task's return value, or ``on_crash(tag, exc)`` if it raised or its worker died
    :param on_client: called once with the client, after the workers are warmed
    :param on_tick: called after each round of the polling loop (a progress bar)
    :raises BaseException: SIGINT/SIGTERM or an error in a handler, after cancelling the tasks
    """
    try:
        from distributed import Client, Queue
    except ImportError as exc:  # pragma: no cover - the cluster extra
        raise ImportError('--scheduler needs Dask distributed: pip install "exo_gym[cluster]"') from exc
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    futures: dict = {}
    try:
        queue = Queue(f"{name}-{uuid.uuid4().hex}", client=client)
        client.run(warm_worker)
        if on_client is not None:
            on_client(client)
        futures = submit(client, queue.name)

        def drain() -> int:
            items = queue.get(batch=True)
            for item in items:
                on_item(item)
            return len(items)

        pending = dict(futures)
        while pending:
            n = drain()
            finished = [f for f in pending if f.done()]
            if finished:
                drain()  # a task's puts complete before it returns: its rows are all in the queue now
            for fut in finished:
                tag = pending.pop(fut)
                try:
                    outcome = fut.result()
                except Exception as exc:  # noqa: BLE001  (the task raised or its worker died)
                    outcome = on_crash(tag, exc)
                on_done(tag, outcome)
            if on_tick is not None:
                on_tick()
            if not n and not finished:
                time.sleep(0.2)
    except BaseException:
        if futures:  # SIGINT/SIGTERM or a write error: the cluster stops the tasks too
            client.cancel(list(futures))
        raise
    finally:
        if own:
            client.close()


def _run_dask(todo, store: Store, run_id: int, scheduler: Any, cell_ids, bar, on_outcome) -> list[dict]:
    outcomes: list[dict] = []

    def submit(client: Any, queue: str) -> dict:
        return {  # a higher priority runs first: todo's order, longest first
            client.submit(run_cell, spec, cid, run_id, prior, ("queue", queue), pure=False,
                          key=f"exo-gym-cell-{cid}-{uuid.uuid4().hex[:8]}", priority=len(todo) - k): (spec, cid)
            for k, (spec, cid, prior) in enumerate(todo)
        }

    def on_item(item: tuple) -> None:
        if item[0] == "eval":
            # a task the cluster re-ran after losing a worker sends rows already stored: keep the first
            store.add_evaluation(item[1], on_duplicate="ignore")
        else:
            store.add_agent_time(item[1], item[2], item[3])

    def on_done(_tag: Any, outcome: dict) -> None:
        outcomes.append(outcome)
        _finish(store, run_id, outcome, on_outcome)

    run_on_dask(scheduler, f"exo-gym-{run_id}", submit, on_item, on_done, lambda tag, exc: _crashed(*tag, exc),
                on_client=lambda client: store.set_run_workers(run_id, sum(client.nthreads().values())),
                on_tick=lambda: _update_bar(bar, *store.progress(cell_ids), len(outcomes), len(todo)))
    return outcomes


def _bar(total: int, initial: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="eval", desc="bench", disable=not enabled, dynamic_ncols=True,
                smoothing=0.05)


def _update_bar(bar, n: int, best: float | None, cells_done: int, cells: int) -> None:
    if n > bar.n:
        bar.update(n - bar.n)
    best_s = "-" if best is None or not math.isfinite(best) else f"{100 * best:.1f}%"
    bar.set_postfix_str(f"best reduction {best_s}, cells {cells_done}/{cells}", refresh=False)


# -- provenance ----------------------------------------------------------------------------------------


def package_versions() -> dict[str, str | None]:
    """Versions of the packages a result depends on (None: not installed), and Python's."""
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for dist in _VERSIONED:
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = None
    import agents
    import exo_gym

    out["agents"] = agents.__version__
    out["exo_gym"] = exo_gym.__version__  # the code that ran, installed or not
    return out


def env_spec(env_id: str) -> dict[str, Any]:
    spec = registered_spec(env_id)
    return {"id": spec.id, "entry_point": str(spec.entry_point), "kwargs": dict(spec.kwargs),
            "max_episode_steps": spec.max_episode_steps, "version": spec.version}


#: The stored commit of a run from a folder that is not a git checkout (e.g. a non-editable install).
UNKNOWN_COMMIT = "unknown (not a git checkout)"


def git_commit(root: Path | None = None) -> str:
    """The checkout's commit (``+dirty`` with local changes), or ``unknown (...)`` saying why not.

    :param root: the source folder, default the one this package runs from (a non-editable install has no
        checkout: its version is in :func:`package_versions`)
    """
    root = Path(__file__).resolve().parents[2] if root is None else root
    if not (root / ".git").exists():
        return UNKNOWN_COMMIT
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (git failed)"
    return head + ("+dirty" if dirty else "")
