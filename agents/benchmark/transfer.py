"""The transfer track (``exo-gym bench transfer``): is one parameter set task-invariant?

For each strategy and seed, on a suite's train/held-out split (:func:`exo_gym.tasks.suite`):

1. ``optimum``: CMA-ES on every task (``oracle_budget`` trials): the per-task optimum, the oracle.
2. ``matrix``: each task's optimum walked on every task (one trial per pair).
3. ``oneset``: one action for all training tasks by CMA-ES on the mean, the worst task's or the CVaR
   (the mean over the worst ``cvar_alpha`` fraction of the tasks) of the rewards (``budget`` candidates,
   each walking every training task: ``budget x n_train`` trials), walked on the held-out tasks.
4. ``context``: contextual agents (PPO, SAC, contextual BO, contextual CMA-ES) trained on the training tasks
   drawn at random (``budget x n_train`` trials, the one-set budget) with the task as observation;
   ``recommend(obs)`` of each held-out task is walked on it (zero-shot). An agent that takes ``contexts``
   (``ccmaes``) is given the training tasks' observations (so it needs no scouting trials).
5. ``adapt``: on each held-out task each of ``adapt_agents`` (CMA-ES, GP-BO) for ``adapt_budget`` trials
   from a cold start (x0 = 0, the passive gait) and from each one-set and contextual prediction (x0 = that
   action). CMA-ES: sigma0 0.3 cold, 0.15 warm; ``bo-optuna``: x0 is its first trial, then
   ``_BO_STARTUP`` random trials before its GP, the same from either start.

Each of these is a **unit** (:class:`TransferUnit`; stored in ``units``, its trials in
``trials``, :mod:`agents.benchmark.store`). Phase 1 (1, 3, 4) runs first, then phase 2 (2, the
held-out walks, 5), which needs their results; :class:`TransferTrack` gives them to the driver
(:func:`.driver.run_track`), which runs them over any executor. Resume: run the same command again; done
units are skipped, a killed one is replayed from its stored trials into a fresh agent (:mod:`.replay`).
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from exo_gym.errors import ArgumentError
from exo_gym.tasks import Task, suite
from exo_gym.validation import integer

from .config import TrackConfig, check_strategies
from .replay import ReplayEnv
from .schedule import cbo_ask_seconds, transfer_unit_cost
from .settings import check_settings
from .sinks import TransferSink
from .store import Store
from .transfer_tasks import CRITERIA, CVAR_ALPHA, TaskSetEnv, aggregate

__all__ = [
    "ADAPT_AGENTS",
    "FULL_CBO",
    "TRANSFER_PRESETS",
    "TransferConfig",
    "TransferTrack",
    "TransferUnit",
    "phase1_units",
    "phase2_units",
    "run_unit",
    "unit_seconds",
    "unit_trials",
]

_WARM_SIGMA, _COLD_SIGMA = 0.15, 0.3
_BO_STARTUP = 5  # bo-optuna's random trials after x0 in an adaptation run (its default 10 would eat the budget)
_ADAPT_SEED = 1000  # adaptation runs use other seeds than the oracle's run on the same task
#: The optimisers an adaptation run may use.
ADAPT_AGENTS = ("cmaes", "bo-optuna")


@dataclass(frozen=True, kw_only=True)
class TransferConfig(TrackConfig):
    """The transfer track's settings (and :class:`~.config.TrackConfig`'s).

    :param suite: a suite name of :func:`exo_gym.tasks.suite`, with a non-empty held-out split
    :param budget: candidates of each one-set run (and per training task, trials of each contextual run)
    :param oracle_budget: trials of each per-task CMA-ES run (the oracle); None: ``budget``
    :param adapt_budget: trials of each adaptation run
    :param context_agents: contextual agents (registered, ``contextual``: ppo, sac, td3, cbo, ccmaes); ``ccmaes``
        runs about ``budget / 16`` generations of its 12-parameter search (strategy 3) at ``budget x n_train``
        trials
    :param criteria: one-set objectives ("mean", "worst", "cvar"; :func:`.transfer_tasks.aggregate`)
    :param cvar_alpha: CVaR's tail fraction in (0, 1]: the mean reward over the worst ``alpha`` of the training
        tasks (0.5: the worst half)
    :param adapt_from: the methods whose held-out actions start an adaptation run (besides the cold start);
        None: every one-set and contextual method
    :param adapt_agents: the optimisers of the adaptation runs (:data:`ADAPT_AGENTS`)
    :param agent_kwargs: per contextual agent, ``agents.make`` keyword arguments
    """

    suite: str
    budget: int
    adapt_budget: int
    oracle_budget: int | None = None
    context_agents: tuple[str, ...] = ("ppo", "sac", "cbo")
    criteria: tuple[str, ...] = CRITERIA
    cvar_alpha: float = CVAR_ALPHA
    adapt_from: tuple[str, ...] | None = None
    adapt_agents: tuple[str, ...] = ADAPT_AGENTS

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("budget", "adapt_budget"):
            integer(name, getattr(self, name), low=2)
        if self.oracle_budget is not None:
            integer("oracle_budget", self.oracle_budget, low=2)
        bad = [c for c in self.criteria if c not in CRITERIA]
        if bad:
            raise ArgumentError(f"criteria must be among {CRITERIA}, got {bad}")
        aggregate([0.0], "cvar", self.cvar_alpha)  # validates cvar_alpha
        bad = [a for a in self.adapt_agents if a not in ADAPT_AGENTS]
        if bad or not self.adapt_agents:
            raise ArgumentError(f"adapt_agents must be a non-empty subset of {ADAPT_AGENTS}, got {self.adapt_agents}")
        if len(set(self.context_agents)) != len(self.context_agents):
            raise ArgumentError(f"context_agents has duplicates: {list(self.context_agents)}")
        unknown = set(self.agent_kwargs) - set(self.context_agents)
        if unknown:
            raise ArgumentError(f"agent_kwargs for agents not among the contextual agents: {sorted(unknown)}")
        check_strategies(self.strategies)
        if not self.train:
            raise ArgumentError(f"suite {self.suite!r} has no training tasks")
        if not self.held_out:
            raise ArgumentError(f"suite {self.suite!r} has no held-out tasks: the transfer track measures transfer "
                                "to held-out tasks (choose a suite with a held-out split)")

    @property
    def agents(self) -> tuple[str, ...]:
        """The contextual agents (what :func:`.settings.check_settings` checks the agent kwargs of)."""
        return self.context_agents

    @property
    def oracle_trials(self) -> int:
        """Trials of each per-task CMA-ES run: ``oracle_budget``, or ``budget`` if that is None."""
        return self.budget if self.oracle_budget is None else self.oracle_budget

    @property
    def train(self) -> list[Task]:
        return suite(self.suite, "train")

    @property
    def held_out(self) -> list[Task]:
        return suite(self.suite, "held-out")


#: ``full``'s cbo settings: the GP updated once per 64 trials (one batch of candidates per round, about one per
#: training task), its hyperparameters refitted from their last values when the data grew sixfold (fits at 10,
#: 74 and 458 told of 2560: a fit at 586 told took over 130 s of CPU, one at 2000 would take about 20 min), and
#: when a task told for the first time widens the range of the task features (early, while the 64 tasks are
#: first drawn; from cbo version 2 on such a refit does not move the growth fits: in version 1 the range of seed
#: 1 of the first run last widened at trial 274, the refit at 330 told moved its third growth fit to 1994 told,
#: about 20 CPU-minutes). Measured
#: (``python tools/transfer_calibrate.py cbo --suite slopes-quick --per-task 15 --seeds 0,1 --oracle-budget 40
#: --variants batch,growth-last,default``; 60 trials, 4 held-out task x seed): cbo's own CPU 49 s per run by
#: default (51 fits), 14 s with ``refit_growth=0.2, fit_from_last=True`` (10 fits), 14 s with ``update_every=4``
#: too (8 fits); zero-shot regret 5.4 +- 2.7, 10.1 +- 5.0 and 4.9 +- 2.8 points (mean +- se): no cost in regret
#: that four cases can resolve. At the ``full`` preset's 2560 trials the default would refit 2550 times, at 17 s
#: (250 told) to 60 s (500 told) a fit (``cbo-costs``): days; these settings, :func:`.schedule.cbo_seconds`.
FULL_CBO = {"refit_growth": 5.0, "fit_from_last": True, "update_every": 64}

TRANSFER_PRESETS: dict[str, TransferConfig] = {
    "quick": TransferConfig(suite="slopes-quick", strategies=("3", "6"), seeds=(0,), budget=20, adapt_budget=15,
                            context_agents=("ppo", "sac", "cbo"), adapt_from=("oneset-mean", "cbo"), preset="quick"),
    "full": TransferConfig(suite="all", strategies=("3",), seeds=(0, 1, 2), budget=40, oracle_budget=80,
                           adapt_budget=30, context_agents=("ppo", "sac", "cbo", "ccmaes"),
                           agent_kwargs={"cbo": FULL_CBO}, adapt_from=("oneset-mean", "cbo"), preset="full"),
}
"""The presets. ``quick``: two uphill-to-downhill slopes held out of four, one seed, minutes. ``full``
(issue 24 §2), within 2 h on 2 cores (``exo-gym bench transfer --estimate``): the ``all`` suite, every task
kind in one split (64 training tasks, the paper's among them, and 21 held-out: each kind's own held-out
tasks), so its one set and its contextual agents face the question the paper's title asks, one set for
every kind of task, and each held-out task's row answers it for its kind; one suite per kind would cost as
many one-set and contextual trials (the same training tasks) and ask only within a kind. Strategy 3 (4
parameters; the issue's measurement), 3 seeds, oracles of 80 trials (``python tools/transfer_calibrate.py
oracle``, 8 tasks, 2 of each kind, seeds 0-2: doubling 80 to 160 trials raises the mean best reduction by
1.4 points on average over the tasks (median 0.4; 7.2 on the hardest, a speed task), against a seed sd of
2.1 points at 80 and 1.3 at 160; 40 to 80 raises it by 2.9; per task the seeds agree ever more closely while
CMA-ES still gains tenths of a point, so 160 would not pass a per-task test either, at twice the cost),
one-set runs of 40 candidates (5 generations), contextual runs of 40 x 64 trials (cbo with :data:`FULL_CBO`), adaptation runs of 30 trials
from the cold start, the mean's one set and cbo (as ``quick``; ccmaes's too would add 13 min)."""


# -- units ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TransferUnit:
    """One unit of the transfer benchmark (see the module docstring); ``spec`` is all a worker needs."""

    key: str
    phase: int
    kind: str  # optimum | oneset | context | eval | adapt
    method: str
    strategy: str
    seed: int
    task: str | None
    spec: Mapping[str, Any]


def phase1_units(config: TransferConfig) -> list[TransferUnit]:
    """Per-task optima (every task), one-set runs and contextual training runs."""
    train, held = config.train, config.held_out
    common = {"env_id": config.env_id, "env_kwargs": dict(config.env_kwargs)}
    units = []
    for s in config.strategies:
        for seed in config.seeds:
            for t in train + held:
                units.append(TransferUnit(f"optimum|s{s}|seed{seed}|{t.name}", 1, "optimum", "cmaes", s, seed, t.name,
                                {**common, "tasks": [t.name], "mode": "sample", "agent": "cmaes",
                                 "agent_kwargs": {"sigma0": _COLD_SIGMA}, "budget": config.oracle_trials}))
            for c in config.criteria:
                alpha = {"alpha": config.cvar_alpha} if c == "cvar" else {}
                units.append(TransferUnit(f"oneset|s{s}|seed{seed}|{c}", 1, "oneset", f"oneset-{c}", s, seed, None,
                                {**common, "tasks": [t.name for t in train], "mode": "all", "criterion": c,
                                 **alpha, "agent": "cmaes", "agent_kwargs": {"sigma0": _COLD_SIGMA},
                                 "budget": config.budget}))
            for a in config.context_agents:
                units.append(TransferUnit(f"context|s{s}|seed{seed}|{a}", 1, "context", a, s, seed, None,
                                {**common, "tasks": [t.name for t in train], "mode": "sample", "agent": a,
                                 "agent_kwargs": dict(config.agent_kwargs.get(a, {})),
                                 "budget": config.budget * len(train),
                                 "recommend_for": [t.name for t in train + held]}))
    return units


def phase2_units(config: TransferConfig, results: Mapping[str, Any]) -> list[TransferUnit]:
    """Matrix walks, held-out walks of the one-set and contextual actions, adaptation runs.

    :param results: phase-1 unit key -> its stored result (``recommendation``, ``recommend_for``)
    """
    train, held = config.train, config.held_out
    tasks = train + held
    common = {"env_id": config.env_id, "env_kwargs": dict(config.env_kwargs)}
    units = []
    for s in config.strategies:
        for seed in config.seeds:
            starts: dict[str, dict[str, list[float]]] = {}
            for t in tasks:
                key = f"optimum|s{s}|seed{seed}|{t.name}"
                if key in results:
                    a = results[key]["recommendation"]
                    units.append(TransferUnit(f"matrix|s{s}|seed{seed}|{t.name}", 2, "eval", "matrix", s, seed, t.name,
                                    {**common, "walks": [(u.name, a) for u in tasks]}))
            for c in config.criteria:
                key = f"oneset|s{s}|seed{seed}|{c}"
                if key in results:
                    a = results[key]["recommendation"]
                    starts[f"oneset-{c}"] = {t.name: a for t in held}
                    units.append(TransferUnit(f"heldout|s{s}|seed{seed}|oneset-{c}", 2, "eval", f"oneset-{c}", s, seed, None,
                                    {**common, "walks": [(u.name, a) for u in tasks]}))
            for ag in config.context_agents:
                key = f"context|s{s}|seed{seed}|{ag}"
                if key in results:
                    rec = results[key]["recommend_for"]
                    starts[ag] = {t.name: rec[t.name] for t in held}
                    units.append(TransferUnit(f"heldout|s{s}|seed{seed}|{ag}", 2, "eval", ag, s, seed, None,
                                    {**common, "walks": [(u.name, rec[u.name]) for u in tasks]}))
            for t in held:
                runs = {"cold": None} | {m: v[t.name] for m, v in starts.items()
                                         if config.adapt_from is None or m in config.adapt_from}
                for agent in config.adapt_agents:
                    for m, x0 in runs.items():
                        suffix = "" if agent == "cmaes" else f"|{agent}"  # cmaes keeps its keys of older stores
                        units.append(TransferUnit(f"adapt|s{s}|seed{seed}|{t.name}|{m}{suffix}", 2, "adapt", m, s, seed, t.name,
                                        {**common, "tasks": [t.name], "mode": "sample", "agent": agent,
                                         "agent_kwargs": _adapt_kwargs(agent, x0), "budget": config.adapt_budget,
                                         "seed": _ADAPT_SEED + seed}))
    return units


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
            "reason": str(info.get("reason", "")), "walks": int(info.get("walks", 1)), "eval_time": eval_time,
            "wall_clock": time.time(), "info": dict(info)}


def run_unit(unit: TransferUnit, unit_id: int, prior: Sequence[Mapping[str, Any]],
             sink: tuple[str, str]) -> dict[str, Any]:
    """Run (or finish) one unit in this process; every new trial goes to ``sink`` as it ends.

    :param prior: the unit's stored trials (index order), replayed before anything is walked
    :param sink: ``("store", path)`` or ``("queue", name)`` (:class:`.sinks.TransferSink`)
    :return: the outcome: ``key``, ``unit_id``, ``status`` ("done" or "failed"), ``error``, ``result``,
        ``wall_time`` [s], ``n_live`` and ``n_replayed`` (trials); a failed unit is a result with its reason
    :raises KeyboardInterrupt: the unit was interrupted (its trials so far are stored)
    """
    import exo_gym  # noqa: F401  (registers the env ids)

    t0 = time.perf_counter()
    out = TransferSink(sink)
    prior = sorted(prior, key=lambda r: r["idx"])
    counts = {"n_live": 0, "n_replayed": 0}
    try:
        if unit.kind == "eval":
            result = _run_walks(unit, unit_id, out, prior, counts)
        else:
            result = _run_agent(unit, unit_id, out, prior, counts)
        status, error = "done", None
    except Exception as exc:  # noqa: BLE001  (a failed unit is a result with its reason)
        result, status, error = None, "failed", f"{type(exc).__name__}: {exc}"
    finally:
        out.close()
    return {"key": unit.key, "unit_id": unit_id, "status": status, "error": error, "result": result,
            "wall_time": time.perf_counter() - t0, **counts}


def _run_walks(unit: TransferUnit, unit_id: int, out: TransferSink, prior: list[dict], counts: dict[str, int]) -> dict:
    import gymnasium as gym

    spec = unit.spec
    done = {r["idx"] for r in prior}
    for idx, (task, action) in enumerate(spec["walks"]):
        if idx in done:
            continue
        env = gym.make(spec["env_id"], strategy=unit.strategy, **dict(spec["env_kwargs"]), task=task)
        env.reset(seed=unit.seed)
        t1 = time.perf_counter()
        _, reward, _, _, info = env.step(np.asarray(action, dtype=np.float32))
        env.close()
        out.write(unit_id, idx, _row(task, action, reward, info, time.perf_counter() - t1))
        counts["n_live"] += 1
    return {"n": len(spec["walks"])}


def _run_agent(unit: TransferUnit, unit_id: int, out: TransferSink, prior: list[dict], counts: dict[str, int]) -> dict:
    import agents

    spec = unit.spec
    seed = int(spec.get("seed", unit.seed))
    base = TaskSetEnv(spec["tasks"], spec["mode"], spec.get("criterion", "mean"), env_id=spec["env_id"],
                      alpha=float(spec.get("alpha", CVAR_ALPHA)),
                      env_kwargs={"strategy": unit.strategy, **dict(spec["env_kwargs"])})
    kwargs = dict(spec["agent_kwargs"])
    if "x0" in kwargs:
        kwargs["x0"] = np.asarray(kwargs["x0"], dtype=float)
    if _takes_contexts(spec["agent"]):
        kwargs["contexts"] = _observations(spec["tasks"], spec, unit.strategy)
    agent = agents.make(spec["agent"], **kwargs)
    env = ReplayEnv(base, [{"action": r["action"], "reward": r["reward"], "info": r["info"]} for r in prior])
    n_prior = len(prior)

    def callback(trial) -> None:
        if trial.index < n_prior:
            return
        task = trial.info.get("task_name") if spec["mode"] == "sample" else None
        out.write(unit_id, trial.index, _row(task, trial.action, trial.reward, trial.info, trial.eval_time))

    result = agents.run(agent, env, budget=int(spec["budget"]), seed=seed, on_error="raise", callback=callback)
    counts["n_live"], counts["n_replayed"] = env.n_live, env.n_replayed
    if result.interrupted:
        raise KeyboardInterrupt(unit.key)
    res: dict[str, Any] = {"recommendation": [float(x) for x in result.recommendation],
                           "best_reward": None if result.best is None else result.best.reward,
                           "provenance": result.agent}
    if "recommend_for" in spec:
        res["recommend_for"] = {}
        for t, obs in zip(spec["recommend_for"], _observations(spec["recommend_for"], spec, unit.strategy)):
            res["recommend_for"][t] = [float(x) for x in agent.recommend(obs)]
    base.close()
    return res


def _observations(tasks: Sequence[str], spec: Mapping[str, Any], strategy: str) -> np.ndarray:
    """(K, k) the observations of the K ``tasks`` on the unit's env (each from a fresh env: the unit's own
    env is not reset)."""
    out = []
    for t in tasks:
        task_env = TaskSetEnv([t], "sample", env_id=spec["env_id"],
                              env_kwargs={"strategy": strategy, **dict(spec["env_kwargs"])})
        out.append(task_env.obs_of(0))
        task_env.close()
    return np.asarray(out)


def _takes_contexts(agent: str) -> bool:
    """Whether the agent's factory takes the training tasks' observations (``contexts=``, as ``ccmaes``)."""
    import inspect

    from agents.common.registry import factory

    return "contexts" in inspect.signature(factory(agent)).parameters


def unit_trials(unit: TransferUnit) -> int:
    """The trials a unit walks (a one-set candidate walks every training task)."""
    s = unit.spec
    if unit.kind == "eval":
        return len(s["walks"])
    return int(s["budget"]) * (len(s["tasks"]) if s["mode"] == "all" else 1)


def unit_seconds(unit: TransferUnit) -> float:
    """Expected seconds of one unit on one core: its walks and its agent's own time
    (:func:`.schedule.transfer_unit_cost`), with a contextual ``cbo``'s recommendation for each task."""
    spec = unit.spec
    if unit.kind == "eval":
        return transfer_unit_cost(None, unit_trials(unit), 0)
    seconds = transfer_unit_cost(spec["agent"], unit_trials(unit), int(spec["budget"]), spec["agent_kwargs"],
                                 unit.strategy, set_walks=spec["mode"] == "all")
    if spec["agent"] == "cbo" and "recommend_for" in spec:  # one posterior-mean optimisation per task
        seconds += len(spec["recommend_for"]) * cbo_ask_seconds(int(spec["budget"]))
    return seconds


# -- the track --------------------------------------------------------------------------------------------


class _Planned:
    """A unit to run and its store id."""

    __slots__ = ("unit", "unit_id")

    def __init__(self, unit: TransferUnit, unit_id: int) -> None:
        self.unit, self.unit_id = unit, unit_id

    @property
    def key(self) -> str:
        return self.unit.key


class TransferTrack:
    """The transfer track over ``config`` (two phases: see the module docstring)."""

    name = "transfer"
    phases = 2

    def __init__(self, config: TransferConfig) -> None:
        self.config = config
        self._store: Store | None = None
        self._ids: list[int] = []
        self._trials = 0

    def check(self) -> None:
        from agents.common.registry import factory

        plain = [a for a in self.config.context_agents if not getattr(factory(a), "contextual", False)]
        if plain:
            raise ArgumentError(f"context_agents: {', '.join(plain)} not contextual (it recommends one action for "
                                "every task); contextual agents: " + ", ".join(_contextual_agents()))
        given = [a for a in self.config.context_agents
                 if _takes_contexts(a) and "contexts" in self.config.agent_kwargs.get(a, {})]
        if given:
            raise ArgumentError(f"agent_kwargs[{given[0]!r}]['contexts'] is set by the track (the training tasks' "
                                "observations)")
        check_settings(self.config)

    def prepare(self, store: Store) -> None:
        self._store = store

    def run_record(self) -> dict[str, Any]:
        return {"preset": f"transfer:{self.config.preset}", "config": {"track": "transfer", **self.config.as_dict()},
                "env_id": self.config.env_id}

    def plan(self, store: Store, invocation_id: int, phase: int) -> tuple[list[_Planned], int]:
        ts = self._store
        if phase == 1:
            units = phase1_units(self.config)
        else:
            units = phase2_units(self.config, {j["key"]: j["result"] for j in ts.units(track=self.name) if j["status"] == "done"})
        self._ids = [ts.ensure_unit(track=self.name, key=u.key, phase=u.phase, kind=u.kind, method=u.method,
                                     strategy=u.strategy, seed=u.seed, task=u.task, spec=u.spec,
                                     invocation_id=invocation_id) for u in units]
        self._trials = sum(unit_trials(u) for u in units)
        status = {j["unit_id"]: j["status"] for j in ts.units(track=self.name)}
        todo = [_Planned(u, i) for u, i in zip(units, self._ids) if status[i] != "done"]
        return sorted(todo, key=lambda p: -unit_seconds(p.unit)), len(units)  # the slowest first: a short tail

    def call(self, planned: _Planned, sink: tuple[str, str]):
        prior = self._store.trials(planned.unit_id)  # read at each (re)submission: a rerun replays them
        return run_unit, (planned.unit, planned.unit_id, prior, sink)

    def finish(self, store: Store, invocation_id: int, planned: _Planned, outcome: Mapping[str, Any]) -> None:
        self._store.finish_unit(planned.unit_id, outcome["status"], outcome["result"], outcome["error"],
                                outcome["wall_time"] or 0.0)

    def crashed(self, planned: _Planned, exc: BaseException) -> dict[str, Any]:
        return {"key": planned.key, "unit_id": planned.unit_id, "status": "failed",
                "error": f"{type(exc).__name__}: {exc}", "result": None, "wall_time": None,
                "traceback": "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))}

    def on_item(self, store: Store, item: tuple) -> None:
        row = item[1]  # ("trial", row): a task the cluster re-ran sends rows already stored, kept once
        self._store.add_trial(row, on_duplicate="ignore")

    def progress(self, store: Store, units: Sequence[_Planned]) -> tuple[int, int, float | None]:
        return self._store.progress(self._ids)[0], self._trials, None

    def interrupted(self, store: Store, units: Sequence[_Planned], finished: set[str]) -> None:
        pass  # an interrupted unit stays pending and resumes by replay


def _contextual_agents() -> list[str]:
    import agents
    from agents.common.registry import factory

    return [a for a in agents.available() if getattr(factory(a), "contextual", False)]
