"""``exo-gym bench --track transfer``: is one parameter set task-invariant? (issue 13)

For each strategy and seed, on a suite's train/held-out split (:mod:`.transfer_tasks`):

1. ``optimum``: CMA-ES on every task (``budget`` trials): the per-task optimum, the oracle.
2. ``matrix``: each task's optimum walked on every task (one trial per pair).
3. ``oneset``: one action for all training tasks by CMA-ES on the mean or the worst task's reward
   (``budget`` candidates, each walking every training task: ``budget x n_train`` trials), walked on the
   held-out tasks.
4. ``context``: contextual agents (PPO, SAC, contextual BO) trained on the training tasks drawn at random
   (``budget x n_train`` trials, the one-set budget) with the task as observation; ``recommend(obs)`` of
   each held-out task is walked on it (zero-shot).
5. ``adapt``: on each held-out task CMA-ES for ``adapt_budget`` trials from a cold start (x0 = 0,
   sigma0 0.3) and from each one-set and contextual prediction (x0 = that action, sigma0 0.15).

Each unit is a *job* in the results folder's SQLite store (tables ``transfer_jobs`` and
``transfer_evaluations``, one row per walking trial, next to the optimiser benchmark's tables). Jobs of
phase 1 (1, 3, 4) run in parallel local processes, then phase 2 (2, the held-out walks, 5), which needs
their results. Resume: run the same command again; done jobs are skipped, a killed one is replayed from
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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from exo_gym._validation import integer

from .config import ENV_ID
from .store import Store, StoreError, dumps
from .transfer_tasks import TaskSetEnv, TaskSpec, suite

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
_ADAPT_SEED = 1000  # adaptation runs use other seeds than the oracle's run on the same task


@dataclass(frozen=True)
class TransferConfig:
    """The transfer benchmark's settings.

    :param suite: a suite name of :func:`.transfer_tasks.suite`
    :param strategies: Table II strategy names
    :param seeds: seeds (each repeats every job)
    :param budget: trials of each per-task CMA-ES run, and candidates of each one-set run
    :param adapt_budget: trials of each adaptation run
    :param context_agents: contextual agents (registered names: ppo, sac, cbo)
    :param criteria: one-set objectives ("mean", "worst")
    :param adapt_from: the methods whose held-out actions start an adaptation run (besides the cold start);
        None: every one-set and contextual method
    :param agent_kwargs: per contextual agent, ``agents.make`` keyword arguments
    :param env_kwargs: ``gym.make`` keyword arguments of every task's env
    """

    suite: str
    strategies: tuple[str, ...]
    seeds: tuple[int, ...]
    budget: int
    adapt_budget: int
    context_agents: tuple[str, ...] = ("ppo", "sac", "cbo")
    criteria: tuple[str, ...] = ("mean", "worst")
    adapt_from: tuple[str, ...] | None = None
    agent_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_id: str = ENV_ID
    preset: str | None = None

    def __post_init__(self) -> None:
        if not self.strategies or not self.seeds:
            raise ValueError("the transfer benchmark needs at least one strategy and one seed")
        for name in ("budget", "adapt_budget"):
            integer(name, getattr(self, name), low=2)
        bad = [c for c in self.criteria if c not in ("mean", "worst")]
        if bad:
            raise ValueError(f"criteria must be 'mean' or 'worst', got {bad}")
        self.train, self.held_out  # noqa: B018  (validates the suite)

    @property
    def train(self) -> list[TaskSpec]:
        return suite(self.suite, "train")

    @property
    def held_out(self) -> list[TaskSpec]:
        return suite(self.suite, "held-out")

    def as_dict(self) -> dict[str, Any]:
        return json.loads(dumps(dataclasses.asdict(self)))

    def replace(self, **changes: Any) -> TransferConfig:
        return dataclasses.replace(self, **changes)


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

    def add_evaluation(self, job_id: int, idx: int, row: Mapping[str, Any]) -> None:
        with self.store.transaction():
            self.conn.execute(
                "INSERT INTO transfer_evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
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
                                {**common, "tasks": [t.as_dict()], "mode": "sample", "agent": "cmaes",
                                 "agent_kwargs": {"sigma0": _COLD_SIGMA}, "budget": config.budget}))
            for c in config.criteria:
                jobs.append(Job(f"oneset|s{s}|seed{seed}|{c}", 1, "oneset", f"oneset-{c}", s, seed, None,
                                {**common, "tasks": [t.as_dict() for t in train], "mode": "all", "criterion": c,
                                 "agent": "cmaes", "agent_kwargs": {"sigma0": _COLD_SIGMA}, "budget": config.budget}))
            for a in config.context_agents:
                jobs.append(Job(f"context|s{s}|seed{seed}|{a}", 1, "context", a, s, seed, None,
                                {**common, "tasks": [t.as_dict() for t in train], "mode": "sample", "agent": a,
                                 "agent_kwargs": dict(config.agent_kwargs.get(a, {})),
                                 "budget": config.budget * len(train),
                                 "recommend_for": [t.as_dict() for t in train + held]}))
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
                                    {**common, "walks": [(u.as_dict(), a) for u in tasks]}))
            for c in config.criteria:
                key = f"oneset|s{s}|seed{seed}|{c}"
                if key in results:
                    a = results[key]["recommendation"]
                    starts[f"oneset-{c}"] = {t.name: a for t in held}
                    jobs.append(Job(f"heldout|s{s}|seed{seed}|oneset-{c}", 2, "eval", f"oneset-{c}", s, seed, None,
                                    {**common, "walks": [(u.as_dict(), a) for u in tasks]}))
            for ag in config.context_agents:
                key = f"context|s{s}|seed{seed}|{ag}"
                if key in results:
                    rec = results[key]["recommend_for"]
                    starts[ag] = {t.name: rec[t.name] for t in held}
                    jobs.append(Job(f"heldout|s{s}|seed{seed}|{ag}", 2, "eval", ag, s, seed, None,
                                    {**common, "walks": [(u.as_dict(), rec[u.name]) for u in tasks]}))
            for t in held:
                runs = {"cold": (None, _COLD_SIGMA)} | {m: (v[t.name], _WARM_SIGMA) for m, v in starts.items()
                                                        if config.adapt_from is None or m in config.adapt_from}
                for m, (x0, sigma0) in runs.items():
                    kwargs = {"sigma0": sigma0} | ({} if x0 is None else {"x0": list(x0)})
                    jobs.append(Job(f"adapt|s{s}|seed{seed}|{t.name}|{m}", 2, "adapt", m, s, seed, t.name,
                                    {**common, "tasks": [t.as_dict()], "mode": "sample", "agent": "cmaes",
                                     "agent_kwargs": kwargs, "budget": config.adapt_budget,
                                     "seed": _ADAPT_SEED + seed}))
    return jobs


def _task(d: Mapping[str, Any]) -> TaskSpec:
    return TaskSpec(d["name"], d["env_kwargs"])


def _row(task: str, action: Any, reward: float, info: Mapping[str, Any], eval_time: float) -> dict[str, Any]:
    red = info.get("reduction")
    feasible = bool(info.get("feasible", True))
    return {"task": task, "action": [float(x) for x in np.asarray(action).reshape(-1)], "reward": float(reward),
            "feasible": feasible,
            "reduction": float(red) if red is not None and math.isfinite(float(red)) else None,
            "reason": str(info.get("reason", "")), "trials": int(info.get("trials", 1)), "eval_time": eval_time,
            "info": dict(info)}


def run_job(job: Job, job_id: int, db: str, parent_pid: int | None = None) -> dict[str, Any]:
    """Run (or finish) one job in this process; every trial is committed to the store as it ends."""
    import exo_gym  # noqa: F401  (registers the env ids)

    t0 = time.perf_counter()
    store = TransferStore(db, create=False)
    prior = store.evaluations(job_id)
    try:
        if job.kind == "eval":
            result = _run_walks(job, job_id, store, prior, parent_pid)
        else:
            result = _run_agent(job, job_id, store, prior, parent_pid)
        status, error = "done", None
    except Exception as exc:  # noqa: BLE001  (a failed job is a result with its reason)
        result, status, error = None, "failed", f"{type(exc).__name__}: {exc}"
    store.finish_job(job_id, status, result, error, time.perf_counter() - t0)
    store.close()
    return {"key": job.key, "status": status, "error": error}


def _check_parent(parent_pid: int | None) -> None:
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(3)  # orphaned by a killed main process: stop before writing anything more


def _run_walks(job: Job, job_id: int, store: TransferStore, prior: list[dict], parent_pid: int | None) -> dict:
    import gymnasium as gym

    spec = job.spec
    done = {r["idx"] for r in prior}
    for idx, (task, action) in enumerate(spec["walks"]):
        if idx in done:
            continue
        t = _task(task)
        env = gym.make(spec["env_id"], strategy=job.strategy, **dict(spec["env_kwargs"]), **dict(t.env_kwargs))
        env.reset(seed=job.seed)
        t1 = time.perf_counter()
        _, reward, _, _, info = env.step(np.asarray(action, dtype=np.float32))
        env.close()
        _check_parent(parent_pid)
        store.add_evaluation(job_id, idx, _row(t.name, action, reward, info, time.perf_counter() - t1))
    return {"n": len(spec["walks"])}


def _run_agent(job: Job, job_id: int, store: TransferStore, prior: list[dict], parent_pid: int | None) -> dict:
    import agents

    from .runner import ReplayEnv

    spec = job.spec
    seed = int(spec.get("seed", job.seed))
    tasks = [_task(t) for t in spec["tasks"]]
    base = TaskSetEnv(tasks, spec["mode"], spec.get("criterion", "mean"), env_id=spec["env_id"],
                      env_kwargs={"strategy": job.strategy, **dict(spec["env_kwargs"])})
    kwargs = dict(spec["agent_kwargs"])
    if "x0" in kwargs:
        kwargs["x0"] = np.asarray(kwargs["x0"], dtype=float)
    agent = agents.make(spec["agent"], **kwargs)
    env = ReplayEnv(base, [{"action": r["action"], "reward": r["reward"], "info": r["info"]} for r in prior])
    n_prior = len(prior)

    def callback(ev) -> None:
        if ev.index < n_prior:
            return
        _check_parent(parent_pid)
        task = ev.info.get("task_name") if spec["mode"] == "sample" else None
        store.add_evaluation(job_id, ev.index, _row(task, ev.action, ev.reward, ev.info, ev.eval_time))

    result = agents.run(agent, env, budget=int(spec["budget"]), seed=seed, on_error="raise", callback=callback)
    if result.interrupted:
        raise KeyboardInterrupt
    out: dict[str, Any] = {"recommendation": [float(x) for x in result.recommendation],
                           "best_reward": None if result.best is None else result.best.reward,
                           "provenance": result.agent}
    if "recommend_for" in spec:
        out["recommend_for"] = {}
        for t in spec["recommend_for"]:
            task_env = TaskSetEnv([_task(t)], "sample", env_id=spec["env_id"],
                                  env_kwargs={"strategy": job.strategy, **dict(spec["env_kwargs"])})
            obs = task_env.obs_of(0)
            task_env.close()
            out["recommend_for"][t["name"]] = [float(x) for x in agent.recommend(obs)]
    base.close()
    return out


# -- the driver --------------------------------------------------------------------------------------------


def run_transfer(config: TransferConfig, out: str | os.PathLike[str], *, workers: int | None = None,
                 progress: bool = True, command: str = "") -> dict[str, Any]:
    """Run every job of ``config`` not yet done in ``out``'s store (phase 1, then phase 2), in parallel local
    processes; returns counts and the status ("done" or "incomplete" with the failed jobs)."""
    from .runner import env_spec, git_commit, package_versions

    t_start = time.perf_counter()
    store = TransferStore(out)
    run_id = store.store.start_run(
        command=command, preset=f"transfer:{config.preset}", config={"track": "transfer", **config.as_dict()},
        versions=package_versions(), env_spec=_env_spec(config.env_id, env_spec), git_commit=git_commit(),
        host=socket.gethostname(), python=platform.python_version())
    failed: list[tuple[str, str]] = []
    n_run = 0
    try:
        for phase in (1, 2):
            if phase == 1:
                jobs = phase1_jobs(config)
            else:
                by_key = {j["key"]: j["result"] for j in store.jobs() if j["status"] == "done"}
                jobs = phase2_jobs(config, by_key)
            ids = [store.ensure_job(j, run_id) for j in jobs]
            status = {j["job_id"]: j["status"] for j in store.jobs()}
            todo = [(j, i) for j, i in zip(jobs, ids) if status[i] != "done"]
            outcomes = _run_pool(todo, str(store.store.path), workers, progress, f"transfer phase {phase}")
            n_run += len(outcomes)
            failed += [(o["key"], o["error"]) for o in outcomes if o["status"] != "done"]
    finally:
        store.store.finish_run(run_id, "done" if not failed else "incomplete")
        store.close()
    return {"n_jobs_run": n_run, "failed": failed, "status": "done" if not failed else "incomplete",
            "wall_time": time.perf_counter() - t_start}


def _env_spec(env_id: str, spec_of) -> dict[str, Any]:
    """The registered spec of ``env_id``, also of Gymnasium's ``"module:id"`` form (the module registers it)."""
    if ":" in env_id:
        import importlib

        module, _, env_id = env_id.partition(":")
        importlib.import_module(module)
    return spec_of(env_id)


def _run_pool(todo: Sequence[tuple[Job, int]], db: str, workers: int | None, progress: bool, desc: str) -> list[dict]:
    from tqdm.auto import tqdm

    from .runner import warm_worker

    if not todo:
        return []
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(todo)))
    # the slowest jobs first (most trials), so that the pool's tail is short
    order = sorted(todo, key=lambda ji: -_trials(ji[0]))
    outcomes = []
    bar = tqdm(total=len(order), unit="job", desc=desc, disable=not progress, dynamic_ncols=True)
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=warm_worker)
    try:
        futures = {pool.submit(run_job, j, i, db, os.getpid()): j for j, i in order}
        for fut in cf.as_completed(futures):
            try:
                outcomes.append(fut.result())
            except Exception as exc:  # noqa: BLE001  (a dead worker)
                outcomes.append({"key": futures[fut].key, "status": "failed", "error": f"{type(exc).__name__}: {exc}"})
            bar.update(1)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        bar.close()
    pool.shutdown(wait=True)
    return outcomes


def _trials(job: Job) -> int:
    s = job.spec
    if job.kind == "eval":
        return len(s["walks"])
    return int(s["budget"]) * (len(s["tasks"]) if s["mode"] == "all" else 1)
