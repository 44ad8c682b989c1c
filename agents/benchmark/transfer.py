"""``exo-gym bench --track transfer``: is one parameter set task-invariant? (issue 13)

For each strategy and seed, on a suite's train/held-out split (:func:`exo_gym.tasks.suite`):

1. ``optimum``: CMA-ES on every task (``budget`` trials): the per-task optimum, the oracle.
2. ``matrix``: each task's optimum walked on every task (one trial per pair).
3. ``oneset``: one action for all training tasks by CMA-ES on the mean, the worst task's or the CVaR
   (the mean over the worst ``cvar_alpha`` fraction of the tasks) of the rewards (``budget`` candidates, each walking every training task: ``budget x n_train`` trials), walked on the
   held-out tasks.
4. ``context``: contextual agents (PPO, SAC, contextual BO) trained on the training tasks drawn at random
   (``budget x n_train`` trials, the one-set budget) with the task as observation; ``recommend(obs)`` of
   each held-out task is walked on it (zero-shot).
5. ``adapt``: on each held-out task each of ``adapt_agents`` (CMA-ES, GP-BO) for ``adapt_budget`` trials
   from a cold start (x0 = 0, the passive gait) and from each one-set and contextual prediction (x0 = that
   action). CMA-ES: sigma0 0.3 cold, 0.15 warm; ``bo-optuna``: x0 is its first trial, then
   ``_BO_STARTUP`` random trials before its GP, the same from either start.

Each unit is a *job* in the results folder's SQLite store (tables ``transfer_jobs`` and
``transfer_evaluations``, one row per walking trial, next to the optimiser benchmark's tables). Jobs of
phase 1 (1, 3, 4) run in parallel, then phase 2 (2, the held-out walks, 5), which needs their results:
in local processes (which write their trials to the SQLite file) or on a Dask cluster (whose workers
send each trial through a ``distributed.Queue`` to the client, the only writer, as in :mod:`.runner`).
Resume: run the same command again; done jobs are skipped, a killed one is replayed from
its stored trials into a fresh agent (:class:`.runner.ReplayEnv`) and continued.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import json
import math
import multiprocessing
import os
import platform
import socket
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from exo_gym.tasks import Task, suite
from exo_gym.validation import integer

from .config import ENV_ID
from .store import Store, StoreError, dumps, store_file
from .transfer_tasks import CRITERIA, CVAR_ALPHA, TaskSetEnv, aggregate

__all__ = ["TRANSFER_PRESETS", "TRANSFER_SCHEMA_VERSION", "TransferConfig", "TransferStore", "run_transfer"]

TRANSFER_SCHEMA_VERSION = 1
_TABLES = """
CREATE TABLE IF NOT EXISTS transfer_jobs (
    job_id INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT NOT NULL UNIQUE, phase INTEGER NOT NULL,
    kind TEXT NOT NULL, method TEXT NOT NULL, strategy TEXT NOT NULL, seed INTEGER NOT NULL, task TEXT,
    spec TEXT NOT NULL, status TEXT NOT NULL, result TEXT, error TEXT, wall_time REAL, run_id INTEGER
);
CREATE TABLE IF NOT EXISTS transfer_evaluations (
    job_id INTEGER NOT NULL REFERENCES transfer_jobs (job_id), idx INTEGER NOT NULL, task TEXT,
    action TEXT NOT NULL, reward REAL NOT NULL, feasible INTEGER NOT NULL, reduction REAL, reason TEXT,
    trials INTEGER NOT NULL, eval_time REAL, info TEXT NOT NULL, PRIMARY KEY (job_id, idx)
)
"""
_WARM_SIGMA, _COLD_SIGMA = 0.15, 0.3
_BO_STARTUP = 5  # bo-optuna's random trials after x0 in an adaptation run (its default 10 would eat the budget)
_ADAPT_SEED = 1000  # adaptation runs use other seeds than the oracle's run on the same task


@dataclass(frozen=True)
class TransferConfig:
    """The transfer benchmark's settings.

    :param suite: a suite name of :func:`exo_gym.tasks.suite`
    :param strategies: Table II strategy names
    :param seeds: seeds (each repeats every job)
    :param budget: trials of each per-task CMA-ES run, and candidates of each one-set run
    :param adapt_budget: trials of each adaptation run
    :param context_agents: contextual agents (registered names: ppo, sac, cbo)
    :param criteria: one-set objectives ("mean", "worst", "cvar"; :func:`.transfer_tasks.aggregate`)
    :param cvar_alpha: CVaR's tail fraction in (0, 1]: the mean reward over the worst ``alpha`` of the training
        tasks (0.5: the worst half)
    :param adapt_from: the methods whose held-out actions start an adaptation run (besides the cold start);
        None: every one-set and contextual method
    :param adapt_agents: the optimisers of the adaptation runs ("cmaes", "bo-optuna")
    :param agent_kwargs: per contextual agent, ``agents.make`` keyword arguments
    :param env_kwargs: ``gym.make`` keyword arguments of every task's env
    """

    suite: str
    strategies: tuple[str, ...]
    seeds: tuple[int, ...]
    budget: int
    adapt_budget: int
    context_agents: tuple[str, ...] = ("ppo", "sac", "cbo")
    criteria: tuple[str, ...] = CRITERIA
    cvar_alpha: float = CVAR_ALPHA
    adapt_from: tuple[str, ...] | None = None
    adapt_agents: tuple[str, ...] = ("cmaes", "bo-optuna")
    agent_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_id: str = ENV_ID
    preset: str | None = None

    def __post_init__(self) -> None:
        if not self.strategies or not self.seeds:
            raise ValueError("the transfer benchmark needs at least one strategy and one seed")
        for name in ("budget", "adapt_budget"):
            integer(name, getattr(self, name), low=2)
        bad = [c for c in self.criteria if c not in CRITERIA]
        if bad:
            raise ValueError(f"criteria must be among {CRITERIA}, got {bad}")
        aggregate([0.0], "cvar", self.cvar_alpha)  # validates cvar_alpha
        bad = [a for a in self.adapt_agents if a not in _ADAPT_AGENTS]
        if bad or not self.adapt_agents:
            raise ValueError(f"adapt_agents must be a non-empty subset of {_ADAPT_AGENTS}, got {self.adapt_agents}")
        self.train, self.held_out  # noqa: B018  (validates the suite)

    @property
    def train(self) -> list[Task]:
        return suite(self.suite, "train")

    @property
    def held_out(self) -> list[Task]:
        return suite(self.suite, "held-out")

    def as_dict(self) -> dict[str, Any]:
        return json.loads(dumps(dataclasses.asdict(self)))

    def replace(self, **changes: Any) -> TransferConfig:
        return dataclasses.replace(self, **changes)


_ADAPT_AGENTS = ("cmaes", "bo-optuna")


TRANSFER_PRESETS: dict[str, TransferConfig] = {
    "quick": TransferConfig(suite="slopes-quick", strategies=("3", "6"), seeds=(0,), budget=20, adapt_budget=15,
                            context_agents=("ppo", "sac", "cbo"), adapt_from=("oneset-mean", "cbo"), preset="quick"),
    "full": TransferConfig(suite="slopes", strategies=("3", "5", "6"), seeds=(0, 1, 2), budget=60, adapt_budget=40,
                           preset="full"),
}


# -- the store's transfer tables ------------------------------------------------------------------


class TransferStore:
    """The transfer tables of a results folder's :class:`.store.Store` (meta ``transfer_schema_version``).

    :raises StoreError: the store holds transfer tables of another version (left untouched)
    """

    def __init__(self, path: str | os.PathLike[str], *, create: bool = True, read_only: bool = False) -> None:
        self.store = Store(path, create=create, read_only=read_only)
        self.conn = self.store.conn
        meta = dict(self.conn.execute("SELECT key, value FROM meta"))
        version = meta.get("transfer_schema_version")
        if version is not None and version != str(TRANSFER_SCHEMA_VERSION):
            self.store.close()
            raise StoreError(f"{self.store.path} holds transfer tables of version {version}; this exo_gym reads "
                             f"{TRANSFER_SCHEMA_VERSION}; it was left untouched.")
        if version is None:
            with self.store.transaction():
                for stmt in _TABLES.split(";"):
                    if stmt.strip():
                        self.conn.execute(stmt)
                self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('transfer_schema_version', ?)",
                                  (str(TRANSFER_SCHEMA_VERSION),))

    def close(self) -> None:
        self.store.close()

    def ensure_job(self, job: Job, run_id: int | None) -> int:
        """The job's id, creating it if new. :raises ValueError: the key exists with another spec."""
        spec = dumps(job.spec, sort_keys=True)
        with self.store.transaction():
            row = self.conn.execute("SELECT job_id, spec FROM transfer_jobs WHERE key = ?", (job.key,)).fetchone()
            if row is None:
                cur = self.conn.execute(
                    "INSERT INTO transfer_jobs (key, phase, kind, method, strategy, seed, task, spec, status, run_id) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, 'pending', ?)",
                    (job.key, job.phase, job.kind, job.method, job.strategy, job.seed, job.task, spec, run_id))
                return int(cur.lastrowid)
            if row[1] != spec:
                raise ValueError(f"{self.store.path} holds job {job.key!r} with other settings ({row[1]}; now {spec}): "
                                 "use another --out folder to compare settings")
            return int(row[0])

    def finish_job(self, job_id: int, status: str, result: Any, error: str | None, wall_time: float) -> None:
        with self.store.transaction():
            self.conn.execute("UPDATE transfer_jobs SET status = ?, result = ?, error = ?, "
                              "wall_time = COALESCE(wall_time, 0) + ? WHERE job_id = ?",
                              (status, None if result is None else dumps(result), error, wall_time, job_id))

    def add_evaluation(self, job_id: int, idx: int, row: Mapping[str, Any], *, on_duplicate: str = "error") -> None:
        """Commit one trial of a job. :raises sqlite3.IntegrityError: it exists and ``on_duplicate="error"``
        (``"ignore"`` keeps the stored one)."""
        verb = "INSERT OR IGNORE" if on_duplicate == "ignore" else "INSERT"
        with self.store.transaction():
            self.conn.execute(
                f"{verb} INTO transfer_evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (job_id, idx, row["task"], dumps(row["action"]), row["reward"], int(row["feasible"]),
                 row["reduction"], row["reason"], row["trials"], row["eval_time"], dumps(row["info"])))

    def jobs(self) -> list[dict[str, Any]]:
        cur = self.conn.execute("SELECT * FROM transfer_jobs ORDER BY job_id")
        names = [d[0] for d in cur.description]
        out = []
        for r in cur.fetchall():
            d = dict(zip(names, r))
            d["spec"] = json.loads(d["spec"])
            d["result"] = json.loads(d["result"]) if d["result"] else None
            out.append(d)
        return out

    def evaluations(self, job_id: int) -> list[dict[str, Any]]:
        cur = self.conn.execute("SELECT * FROM transfer_evaluations WHERE job_id = ? ORDER BY idx", (job_id,))
        names = [d[0] for d in cur.description]
        rows = [dict(zip(names, r)) for r in cur.fetchall()]
        for r in rows:
            r["action"], r["info"], r["feasible"] = json.loads(r["action"]), json.loads(r["info"]), bool(r["feasible"])
        return rows


def has_transfer(path: str | os.PathLike[str]) -> bool:
    """Whether a results folder's store holds transfer jobs."""
    try:
        s = Store(path, create=False, read_only=True)
    except FileNotFoundError:
        return False
    try:
        tables = {r[0] for r in s.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        return "transfer_jobs" in tables and bool(s.conn.execute("SELECT COUNT(*) FROM transfer_jobs").fetchone()[0])
    finally:
        s.close()


# -- jobs ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One unit of the transfer benchmark (see the module docstring); ``spec`` is all a worker needs."""

    key: str
    phase: int
    kind: str  # optimum | oneset | context | eval | adapt
    method: str
    strategy: str
    seed: int
    task: str | None
    spec: Mapping[str, Any]


def phase1_jobs(config: TransferConfig) -> list[Job]:
    """Per-task optima (every task), one-set runs and contextual training runs."""
    train, held = config.train, config.held_out
    common = {"env_id": config.env_id, "env_kwargs": dict(config.env_kwargs)}
    jobs = []
    for s in config.strategies:
        for seed in config.seeds:
            for t in train + held:
                jobs.append(Job(f"optimum|s{s}|seed{seed}|{t.name}", 1, "optimum", "cmaes", s, seed, t.name,
                                {**common, "tasks": [t.name], "mode": "sample", "agent": "cmaes",
                                 "agent_kwargs": {"sigma0": _COLD_SIGMA}, "budget": config.budget}))
            for c in config.criteria:
                alpha = {"alpha": config.cvar_alpha} if c == "cvar" else {}
                jobs.append(Job(f"oneset|s{s}|seed{seed}|{c}", 1, "oneset", f"oneset-{c}", s, seed, None,
                                {**common, "tasks": [t.name for t in train], "mode": "all", "criterion": c,
                                 **alpha, "agent": "cmaes", "agent_kwargs": {"sigma0": _COLD_SIGMA},
                                 "budget": config.budget}))
            for a in config.context_agents:
                jobs.append(Job(f"context|s{s}|seed{seed}|{a}", 1, "context", a, s, seed, None,
                                {**common, "tasks": [t.name for t in train], "mode": "sample", "agent": a,
                                 "agent_kwargs": dict(config.agent_kwargs.get(a, {})),
                                 "budget": config.budget * len(train),
                                 "recommend_for": [t.name for t in train + held]}))
    return jobs


def phase2_jobs(config: TransferConfig, results: Mapping[str, Any]) -> list[Job]:
    """Matrix walks, held-out walks of the one-set and contextual actions, adaptation runs.

    :param results: phase-1 job key -> its stored result (``recommendation``, ``recommend_for``)
    """
    train, held = config.train, config.held_out
    tasks = train + held
    common = {"env_id": config.env_id, "env_kwargs": dict(config.env_kwargs)}
    jobs = []
    for s in config.strategies:
        for seed in config.seeds:
            starts: dict[str, dict[str, list[float]]] = {}
            for t in tasks:
                key = f"optimum|s{s}|seed{seed}|{t.name}"
                if key in results:
                    a = results[key]["recommendation"]
                    jobs.append(Job(f"matrix|s{s}|seed{seed}|{t.name}", 2, "eval", "matrix", s, seed, t.name,
                                    {**common, "walks": [(u.name, a) for u in tasks]}))
            for c in config.criteria:
                key = f"oneset|s{s}|seed{seed}|{c}"
                if key in results:
                    a = results[key]["recommendation"]
                    starts[f"oneset-{c}"] = {t.name: a for t in held}
                    jobs.append(Job(f"heldout|s{s}|seed{seed}|oneset-{c}", 2, "eval", f"oneset-{c}", s, seed, None,
                                    {**common, "walks": [(u.name, a) for u in tasks]}))
            for ag in config.context_agents:
                key = f"context|s{s}|seed{seed}|{ag}"
                if key in results:
                    rec = results[key]["recommend_for"]
                    starts[ag] = {t.name: rec[t.name] for t in held}
                    jobs.append(Job(f"heldout|s{s}|seed{seed}|{ag}", 2, "eval", ag, s, seed, None,
                                    {**common, "walks": [(u.name, rec[u.name]) for u in tasks]}))
            for t in held:
                runs = {"cold": None} | {m: v[t.name] for m, v in starts.items()
                                         if config.adapt_from is None or m in config.adapt_from}
                for agent in config.adapt_agents:
                    for m, x0 in runs.items():
                        suffix = "" if agent == "cmaes" else f"|{agent}"  # cmaes keeps its keys of older stores
                        jobs.append(Job(f"adapt|s{s}|seed{seed}|{t.name}|{m}{suffix}", 2, "adapt", m, s, seed, t.name,
                                        {**common, "tasks": [t.name], "mode": "sample", "agent": agent,
                                         "agent_kwargs": _adapt_kwargs(agent, x0), "budget": config.adapt_budget,
                                         "seed": _ADAPT_SEED + seed}))
    return jobs


def _adapt_kwargs(agent: str, x0: Sequence[float] | None) -> dict[str, Any]:
    """An adaptation run's agent settings: a cold start (``x0`` None: the box centre) or from ``x0``."""
    start = {} if x0 is None else {"x0": [float(v) for v in x0]}
    if agent == "cmaes":
        return {"sigma0": _COLD_SIGMA if x0 is None else _WARM_SIGMA} | start
    return {"n_startup_trials": _BO_STARTUP} | start


def _row(task: str, action: Any, reward: float, info: Mapping[str, Any], eval_time: float) -> dict[str, Any]:
    red = info.get("reduction")
    feasible = bool(info.get("feasible", True))
    return {"task": task, "action": [float(x) for x in np.asarray(action).reshape(-1)], "reward": float(reward),
            "feasible": feasible,
            "reduction": float(red) if red is not None and math.isfinite(float(red)) else None,
            "reason": str(info.get("reason", "")), "trials": int(info.get("trials", 1)), "eval_time": eval_time,
            "info": dict(info)}


class _Sink:
    """Where a worker's trials go: ``("store", path)``, the SQLite file itself (local workers), or
    ``("queue", name)``, a Dask queue the client drains into the file (``("eval", row)`` messages, as the
    optimiser benchmark's queue sink sends)."""

    def __init__(self, sink: tuple[str, str]) -> None:
        kind, where = sink
        if kind not in ("store", "queue"):
            raise ValueError(f"sink must be ('store', path) or ('queue', name), got {sink!r}")
        self.store = TransferStore(where, create=False) if kind == "store" else None
        self.queue = None
        if kind == "queue":
            from distributed import Queue

            self.queue = Queue(where)

    def write(self, job_id: int, idx: int, row: dict[str, Any]) -> None:
        if self.store is not None:
            self.store.add_evaluation(job_id, idx, row)
        else:
            self.queue.put(("eval", {**row, "job_id": job_id, "idx": idx}))

    def close(self) -> None:
        if self.store is not None:
            self.store.close()


def run_job(job: Job, job_id: int, prior: Sequence[Mapping[str, Any]], sink: tuple[str, str]) -> dict[str, Any]:
    """Run (or finish) one job in this process; every new trial goes to ``sink`` as it ends.

    :param prior: the job's stored trials (index order), replayed before anything is walked
    :param sink: ``("store", path)`` or ``("queue", name)`` (see :class:`_Sink`)
    :return: the outcome: ``key``, ``job_id``, ``status`` ("done" or "failed"), ``error``, ``result``, ``wall_time``;
        the driver stores it (a failed job is a result with its reason)
    """
    import exo_gym  # noqa: F401  (registers the env ids)

    t0 = time.perf_counter()
    out = _Sink(sink)
    prior = sorted(prior, key=lambda r: r["idx"])
    try:
        if job.kind == "eval":
            result = _run_walks(job, job_id, out, prior)
        else:
            result = _run_agent(job, job_id, out, prior)
        status, error = "done", None
    except Exception as exc:  # noqa: BLE001  (a failed job is a result with its reason)
        result, status, error = None, "failed", f"{type(exc).__name__}: {exc}"
    finally:
        out.close()
    return {"key": job.key, "job_id": job_id, "status": status, "error": error, "result": result,
            "wall_time": time.perf_counter() - t0}


def _run_walks(job: Job, job_id: int, out: _Sink, prior: list[dict]) -> dict:
    import gymnasium as gym

    spec = job.spec
    done = {r["idx"] for r in prior}
    for idx, (task, action) in enumerate(spec["walks"]):
        if idx in done:
            continue
        env = gym.make(spec["env_id"], strategy=job.strategy, **dict(spec["env_kwargs"]), task=task)
        env.reset(seed=job.seed)
        t1 = time.perf_counter()
        _, reward, _, _, info = env.step(np.asarray(action, dtype=np.float32))
        env.close()
        out.write(job_id, idx, _row(task, action, reward, info, time.perf_counter() - t1))
    return {"n": len(spec["walks"])}


def _run_agent(job: Job, job_id: int, out: _Sink, prior: list[dict]) -> dict:
    import agents

    from .runner import ReplayEnv

    spec = job.spec
    seed = int(spec.get("seed", job.seed))
    base = TaskSetEnv(spec["tasks"], spec["mode"], spec.get("criterion", "mean"), env_id=spec["env_id"],
                      alpha=float(spec.get("alpha", CVAR_ALPHA)), env_kwargs={"strategy": job.strategy, **dict(spec["env_kwargs"])})
    kwargs = dict(spec["agent_kwargs"])
    if "x0" in kwargs:
        kwargs["x0"] = np.asarray(kwargs["x0"], dtype=float)
    agent = agents.make(spec["agent"], **kwargs)
    env = ReplayEnv(base, [{"action": r["action"], "reward": r["reward"], "info": r["info"]} for r in prior])
    n_prior = len(prior)

    def callback(ev) -> None:
        if ev.index < n_prior:
            return
        task = ev.info.get("task_name") if spec["mode"] == "sample" else None
        out.write(job_id, ev.index, _row(task, ev.action, ev.reward, ev.info, ev.eval_time))

    result = agents.run(agent, env, budget=int(spec["budget"]), seed=seed, on_error="raise", callback=callback)
    if result.interrupted:
        raise KeyboardInterrupt
    out: dict[str, Any] = {"recommendation": [float(x) for x in result.recommendation],
                           "best_reward": None if result.best is None else result.best.reward,
                           "provenance": result.agent}
    if "recommend_for" in spec:
        out["recommend_for"] = {}
        for t in spec["recommend_for"]:
            task_env = TaskSetEnv([t], "sample", env_id=spec["env_id"],
                                  env_kwargs={"strategy": job.strategy, **dict(spec["env_kwargs"])})
            obs = task_env.obs_of(0)
            task_env.close()
            out["recommend_for"][t] = [float(x) for x in agent.recommend(obs)]
    base.close()
    return out


# -- the driver --------------------------------------------------------------------------------------------


def run_transfer(config: TransferConfig, out: str | os.PathLike[str], *, workers: int | None = None,
                 scheduler: Any = None, progress: bool = True, command: str = "") -> dict[str, Any]:
    """Run every job of ``config`` not yet done in ``out``'s store (phase 1, then phase 2).

    :param workers: local worker processes (default: the CPU count); ignored with ``scheduler``
    :param scheduler: a Dask scheduler address (``"tcp://host:port"``) or a ``distributed.Client``
    :return: ``n_jobs_run``, ``failed`` (key, error), ``status`` ("done" or "incomplete"), ``wall_time`` [s]
    :raises KeyboardInterrupt: SIGINT (or SIGTERM via the CLI): the run is marked ``interrupted``; its
        unfinished jobs stay pending and resume by replay (another error marks it ``failed``)
    :raises StoreError: the store is unusable; :class:`~.lock.BenchLockedError` when another bench (of any
        track) holds the folder
    """
    from .lock import bench_lock

    t_start = time.perf_counter()
    path = store_file(out, create=True)
    with bench_lock(path.parent):
        store = TransferStore(path)
        store.store.mark_stale_runs()  # we hold the folder's lock: a 'running' invocation is a dead one
        return _run_transfer_locked(config, store, workers, scheduler, progress, command, t_start)


def _run_transfer_locked(config: TransferConfig, store: TransferStore, workers: int | None, scheduler: Any,
                         progress: bool, command: str, t_start: float) -> dict[str, Any]:
    from .runner import env_spec, git_commit, package_versions

    run_id = store.store.start_run(
        command=command, preset=f"transfer:{config.preset}", config={"track": "transfer", **config.as_dict()},
        versions=package_versions(), env_spec=_env_spec(config.env_id, env_spec), git_commit=git_commit(),
        host=socket.gethostname(), python=platform.python_version())
    failed: list[tuple[str, str]] = []
    n_run = 0
    run_status = "failed"  # an error (store, settings) stops the run; an interrupt marks it below

    def finish(outcome: dict[str, Any]) -> None:
        store.finish_job(outcome["job_id"], outcome["status"], outcome["result"], outcome["error"],
                         outcome["wall_time"] or 0.0)

    try:
        for phase in (1, 2):
            if phase == 1:
                jobs = phase1_jobs(config)
            else:
                by_key = {j["key"]: j["result"] for j in store.jobs() if j["status"] == "done"}
                jobs = phase2_jobs(config, by_key)
            ids = [store.ensure_job(j, run_id) for j in jobs]
            status = {j["job_id"]: j["status"] for j in store.jobs()}
            todo = [(j, i, store.evaluations(i)) for j, i in zip(jobs, ids) if status[i] != "done"]
            outcomes = _run_jobs(todo, store, workers, scheduler, progress, f"transfer phase {phase}", finish)
            n_run += len(outcomes)
            failed += [(o["key"], o["error"]) for o in outcomes if o["status"] != "done"]
        run_status = "done" if not failed else "incomplete"
    except KeyboardInterrupt:
        run_status = "interrupted"
        raise
    finally:
        store.store.finish_run(run_id, run_status)
        store.close()
    return {"n_jobs_run": n_run, "failed": failed, "status": run_status, "wall_time": time.perf_counter() - t_start}


def _env_spec(env_id: str, spec_of) -> dict[str, Any]:
    """The registered spec of ``env_id``, also of Gymnasium's ``"module:id"`` form (the module registers it)."""
    if ":" in env_id:
        import importlib

        module, _, env_id = env_id.partition(":")
        importlib.import_module(module)
    return spec_of(env_id)


def _crashed(job: Job, job_id: int, exc: BaseException) -> dict[str, Any]:
    """The outcome of a job whose worker raised or died."""
    return {"key": job.key, "job_id": job_id, "status": "failed", "error": f"{type(exc).__name__}: {exc}",
            "result": None, "wall_time": None}


def _run_jobs(todo: Sequence[tuple[Job, int, list[dict]]], store: TransferStore, workers: int | None,
              scheduler: Any, progress: bool, desc: str, finish) -> list[dict]:
    """Run ``todo`` (job, id, its stored trials) locally or on Dask, the slowest first (a short tail);
    ``finish(outcome)`` is called in this process as each job ends."""
    from tqdm.auto import tqdm

    if not todo:
        return []
    order = sorted(todo, key=lambda jip: -_trials(jip[0]))
    bar = tqdm(total=len(order), unit="job", desc=desc, disable=not progress, dynamic_ncols=True)
    outcomes: list[dict] = []

    def done(outcome: dict[str, Any]) -> None:
        finish(outcome)
        outcomes.append(outcome)
        bar.update(1)

    try:
        if scheduler is None:
            _run_local(order, str(store.store.path), workers, done)
        else:
            _run_dask(order, store, scheduler, done)
    finally:
        bar.close()
    return outcomes


def _run_local(order, db: str, workers: int | None, done) -> None:
    from .runner import warm_worker

    n_workers = max(1, min(workers or os.cpu_count() or 1, len(order)))
    ctx = multiprocessing.get_context("spawn")
    before = set(multiprocessing.active_children())
    # a worker dies with this process (SIGTERM when orphaned, runner.warm_worker), writing nothing more
    pool = cf.ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=warm_worker,
                                  initargs=(os.getpid(),))
    try:
        futures = {pool.submit(run_job, j, i, prior, ("store", db)): (j, i) for j, i, prior in order}
        for fut in cf.as_completed(futures):
            try:
                outcome = fut.result()
            except Exception as exc:  # noqa: BLE001  (a dead worker)
                outcome = _crashed(*futures[fut], exc)
            done(outcome)
    except BaseException:
        # SIGINT/SIGTERM: cancel what has not started and stop the running jobs now (a worker killed
        # mid-transaction leaves no partial row: SQLite rolls it back)
        pool.shutdown(wait=False, cancel_futures=True)
        workers_now = [p for p in multiprocessing.active_children() if p not in before]
        for proc in workers_now:
            proc.terminate()
        for proc in workers_now:
            proc.join(5)
        raise
    pool.shutdown(wait=True)


def _run_dask(order, store: TransferStore, scheduler: Any, done) -> None:
    """The jobs as Dask tasks; their trials come back through a ``distributed.Queue`` (this process writes)."""
    from .runner import run_on_dask

    def submit(client: Any, queue: str) -> dict:
        return {client.submit(run_job, j, i, prior, ("queue", queue), pure=False,
                              key=f"exo-gym-transfer-{i}-{uuid.uuid4().hex[:8]}"): (j, i) for j, i, prior in order}

    def on_item(item: tuple) -> None:  # ("eval", row): a task the cluster re-ran sends rows already stored, kept once
        row = item[1]
        store.add_evaluation(row["job_id"], row["idx"], row, on_duplicate="ignore")

    run_on_dask(scheduler, "exo-gym-transfer", submit, on_item, lambda _tag, outcome: done(outcome),
                lambda tag, exc: _crashed(*tag, exc))


def _trials(job: Job) -> int:
    s = job.spec
    if job.kind == "eval":
        return len(s["walks"])
    return int(s["budget"]) * (len(s["tasks"]) if s["mode"] == "all" else 1)
