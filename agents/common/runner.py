"""``run(agent, env, budget)``: drive an agent against an env and keep the whole history.

One evaluation is one episode of the one-step env: ``reset`` then one ``step``. With a single env the
runner asks the agent for its preferred batch (:attr:`Agent.batch_size`, e.g. the CMA-ES population)
and evaluates it trial by trial; with a vector env (``autoreset_mode=SAME_STEP``) one ask of
``num_envs`` actions is one batched ``step``.
"""

from __future__ import annotations

import math
import time
import traceback
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from exo_gym._validation import integer

from .base import Agent, feasible_of

__all__ = ["AgentRunWarning", "Evaluation", "RunError", "RunResult", "run"]


class AgentRunWarning(UserWarning):
    """A run stopped on an exception (the result's ``error`` has the traceback)."""


@dataclass(frozen=True, eq=False)
class Evaluation:
    """One walking trial of a run.

    :param index: 0-based evaluation number
    :param batch: the ask/tell round it belongs to
    :param action: (d,) the evaluated action (the env's dtype)
    :param params: physical parameters by name (``info["params"]``)
    :param reward: -J/J_passive (passive gait -1; infeasible < -1)
    :param feasible: ``info["feasible"]``
    :param reason: ``info["reason"]`` (why infeasible)
    :param eval_time: wall time of the trial [s] (a batched step's time is shared equally)
    :param agent_time: the agent's ask + tell time of its batch, shared equally [s]
    :param best_reward: best feasible reward so far, this one included (nan before the first)
    :param info: the env's whole info dict
    """

    index: int
    batch: int
    action: np.ndarray
    params: dict[str, float]
    reward: float
    feasible: bool
    reason: str
    eval_time: float
    agent_time: float
    best_reward: float
    info: dict[str, Any] = field(repr=False)


@dataclass(frozen=True)
class RunError:
    """An exception that stopped a run.

    :param source: "agent" (ask, tell, recommend, setup) or "env" (reset, step)
    :param stage: the call that raised
    :param type: the exception's class name
    :param message: ``str(exception)``
    :param traceback: the formatted traceback
    :param n_evaluations: evaluations done before it
    """

    source: Literal["agent", "env"]
    stage: str
    type: str
    message: str
    traceback: str
    n_evaluations: int


@dataclass(frozen=True, eq=False)
class RunResult:
    """What a run produced; ``history`` holds every evaluation, also of interrupted or failed runs.

    :param agent: the agent's provenance (name, versions, seed, options)
    :param env_id: the env's registered id, if any
    :param seed: the run's seed
    :param budget: the planned number of evaluations
    :param history: the evaluations in order
    :param recommendation: (d,) the agent's recommended action at the end (None if it failed)
    :param interrupted: a KeyboardInterrupt ended the run early
    :param error: the exception that ended the run early, if any
    :param warm_start_commits: evaluation indices whose gait became the warm start (Algorithms 1, 2)
    :param wall_time: whole run [s]
    """

    agent: dict[str, Any]
    env_id: str | None
    seed: int | None
    budget: int
    history: tuple[Evaluation, ...]
    recommendation: np.ndarray | None
    interrupted: bool
    error: RunError | None
    warm_start_commits: tuple[int, ...]
    wall_time: float

    @property
    def n_evaluations(self) -> int:
        return len(self.history)

    @property
    def completed(self) -> bool:
        """The whole budget ran, with no interrupt or error."""
        return not self.interrupted and self.error is None and len(self.history) >= self.budget

    @property
    def rewards(self) -> np.ndarray:
        """(n,) rewards in evaluation order."""
        return np.array([e.reward for e in self.history], dtype=float)

    @property
    def actions(self) -> np.ndarray:
        """(n, d) actions in evaluation order."""
        return np.array([e.action for e in self.history], dtype=float)

    @property
    def feasible(self) -> np.ndarray:
        """(n,) feasibility flags."""
        return np.array([e.feasible for e in self.history], dtype=bool)

    @property
    def best(self) -> Evaluation | None:
        """The feasible evaluation of highest reward (the first of equals), or None."""
        feasible = [e for e in self.history if e.feasible]
        return max(feasible, key=lambda e: e.reward) if feasible else None

    @property
    def best_so_far(self) -> np.ndarray:
        """(n,) best feasible reward after each evaluation (nan before the first feasible)."""
        return np.array([e.best_reward for e in self.history], dtype=float)

    @property
    def agent_time(self) -> float:
        """Total ask + tell time of the agent [s]."""
        return float(sum(e.agent_time for e in self.history))

    @property
    def eval_time(self) -> float:
        """Total trial time [s]."""
        return float(sum(e.eval_time for e in self.history))

    def to_rows(self) -> list[dict[str, Any]]:
        """One plain row per evaluation with the run's descriptors (for tables and plots)."""
        rows = []
        for e in self.history:
            row: dict[str, Any] = {
                "agent": self.agent["agent"],
                "agent_version": self.agent["agent_version"],
                "env_id": self.env_id,
                "seed": self.seed,
                "index": e.index,
                "batch": e.batch,
                "reward": e.reward,
                "best_reward": e.best_reward,
                "feasible": e.feasible,
                "reason": e.reason,
                "eval_time": e.eval_time,
                "agent_time": e.agent_time,
                "action": [float(x) for x in e.action],
            }
            row.update({f"param.{k}": v for k, v in e.params.items()})
            rows.append(row)
        return rows


class _Stop(Exception):
    def __init__(self, error: RunError, exc: BaseException) -> None:
        self.error, self.exc = error, exc


def _guard(source: Literal["agent", "env"], stage: str, n_done: int, fn: Callable[..., Any], *args: Any) -> Any:
    try:
        return fn(*args)
    except (KeyboardInterrupt, _Stop):
        raise
    except Exception as exc:
        err = RunError(source, stage, type(exc).__name__, str(exc), traceback.format_exc(), n_done)
        raise _Stop(err, exc) from exc


def run(
    agent: Agent,
    env: gym.Env | gym.vector.VectorEnv,
    budget: int | None = None,
    seed: int | None = None,
    *,
    on_error: Literal["warn", "raise"] = "warn",
    callback: Callable[[Evaluation], None] | None = None,
) -> RunResult:
    """Optimise the env's action with ``agent`` for ``budget`` evaluations.

    :param agent: a fresh or used agent; ``agent.setup`` is called here, so every run starts afresh
    :param env: a one-step env, or a vector env of them with ``autoreset_mode=SAME_STEP``
    :param budget: number of evaluations (default ``agent.budget``); a multiple of ``num_envs`` for a
        vector env
    :param seed: seeds the agent and the env's first ``reset`` (default ``agent.seed``)
    :param on_error: an exception of the agent or the env ends the run and is recorded in
        ``result.error`` with its traceback; "warn" also warns (:class:`AgentRunWarning`), "raise"
        re-raises it
    :param callback: called with each :class:`Evaluation` as it completes
    :return: the :class:`RunResult`; a KeyboardInterrupt returns what was done (``interrupted=True``)
    """
    if not isinstance(agent, Agent):
        raise TypeError(f"run needs an agents.Agent, got {type(agent).__name__}")
    if on_error not in ("warn", "raise"):
        raise ValueError(f"on_error must be 'warn' or 'raise', got {on_error!r}")
    budget = agent.budget if budget is None else budget
    if budget is None:
        raise ValueError("run needs a budget (number of evaluations): pass budget= or give the agent one")
    budget = integer("budget", budget, low=1)
    seed = agent.seed if seed is None else seed
    vector = isinstance(env, gym.vector.VectorEnv)
    num_envs = int(env.num_envs) if vector else 1
    if vector:
        mode = getattr(env, "autoreset_mode", None) or env.metadata.get("autoreset_mode")
        if mode != gym.vector.AutoresetMode.SAME_STEP:
            raise ValueError(
                f"a vector env must use autoreset_mode=SAME_STEP (one step = one batch of trials), got {mode!r}: "
                'pass vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP} to make_vec'
            )
        if budget % num_envs:
            raise ValueError(f"budget {budget} is not a multiple of the vector env's num_envs {num_envs}")
    action_space = env.single_action_space if vector else env.action_space
    observation_space = env.single_observation_space if vector else env.observation_space
    spec = getattr(env, "spec", None)
    env_id = getattr(spec, "id", None)

    history: list[Evaluation] = []
    commits: list[int] = []
    error: RunError | None = None
    interrupted = False
    recommendation: np.ndarray | None = None
    best = math.nan
    untold: tuple[list[np.ndarray], list[float], list[dict[str, Any]]] = ([], [], [])
    warned_commit = False
    t_start = time.perf_counter()

    def record(action: np.ndarray, reward: float, info: Mapping[str, Any], batch: int, t_eval: float, t_agent: float):
        nonlocal best
        info = dict(info)
        feasible = feasible_of(info)
        reward = float(reward)
        if feasible and (math.isnan(best) or reward > best):
            best = reward
        ev = Evaluation(
            index=len(history),
            batch=batch,
            action=np.array(action),
            params={str(k): float(v) for k, v in dict(info.get("params", {})).items()},
            reward=reward,
            feasible=feasible,
            reason=str(info.get("reason", "")),
            eval_time=t_eval,
            agent_time=t_agent,
            best_reward=best,
            info=info,
        )
        history.append(ev)
        untold[0].append(np.asarray(action, dtype=float))
        untold[1].append(reward)
        untold[2].append(info)
        if callback is not None:
            callback(ev)

    def tell_untold() -> float:
        """Tell the recorded, not yet told evaluations; the agent's time [s]."""
        if not untold[0]:
            return 0.0
        t0 = time.perf_counter()
        args = (list(untold[0]), list(untold[1]), list(untold[2]))
        for lst in untold:
            lst.clear()
        _guard("agent", "tell", len(history), agent.tell, *args)
        return time.perf_counter() - t0

    def commit_warm_start() -> None:
        nonlocal warned_commit
        if not agent.warm_start_commit:
            return
        hook = None if vector else getattr(env.unwrapped, "commit_warm_start", None)
        if hook is None:
            if not warned_commit:
                warned_commit = True
                where = "a vector env" if vector else f"{type(env.unwrapped).__name__} has no commit_warm_start()"
                warnings.warn(
                    f"agent {agent.name!r} asks for warm-start updates (Algorithm 1/2 rule) but {where}; "
                    "the env's own warm_start setting decides",
                    AgentRunWarning,
                    stacklevel=3,
                )
            return
        _guard("env", "commit_warm_start", len(history), hook)
        commits.append(len(history) - 1)

    try:
        try:
            obs, _ = _guard("env", "reset", 0, lambda: env.reset(seed=seed))
            t0 = time.perf_counter()
            _guard(
                "agent",
                "setup",
                0,
                lambda: agent.setup(
                    action_space,
                    observation_space,
                    observation=np.asarray(obs[0] if vector else obs),
                    seed=seed,
                    budget=budget,
                    batch_size=num_envs if vector else None,
                ),
            )
            t_setup = time.perf_counter() - t0
            batch = 0
            while len(history) < budget:
                # a contextual agent is asked one trial at a time: each reset may bring another task
                n = num_envs if vector else 1 if agent.contextual else max(1, min(agent.batch_size, budget - len(history)))
                obs_batch = np.asarray(obs) if vector else np.repeat(np.asarray(obs)[None], n, axis=0)
                t0 = time.perf_counter()
                actions = _guard("agent", "ask", len(history), agent.ask, n, obs_batch)
                t_ask = time.perf_counter() - t0 + (t_setup if batch == 0 else 0.0)
                evaluated = [np.asarray(a, dtype=action_space.dtype) for a in actions]
                if vector:
                    t0 = time.perf_counter()
                    obs, rewards, terms, truncs, infos = _guard(
                        "env", "step", len(history), env.step, np.stack(evaluated)
                    )
                    t_eval = (time.perf_counter() - t0) / n
                    if not np.all(np.logical_or(terms, truncs)):
                        raise _one_step_error(len(history))
                    step_infos = infos.get("final_info", infos)
                    for i, a in enumerate(evaluated):
                        record(a, rewards[i], _unbatch(step_infos, i), batch, t_eval, t_ask / n)
                else:
                    for a in evaluated:
                        t0 = time.perf_counter()
                        # adaptive sampling: the agent's evaluation time of this trial, if the env measures
                        # (on the noise-free model every evaluation is exact, so there is no time to choose)
                        seconds = getattr(agent, "next_evaluation_time", None)
                        set_time = getattr(env.unwrapped, "set_evaluation_time", None)
                        if seconds is not None and set_time is not None and getattr(env.unwrapped, "measurement", None):
                            _guard("env", "set_evaluation_time", len(history), set_time, seconds)
                        _, reward, term, trunc, info = _guard("env", "step", len(history), env.step, a)
                        if not (term or trunc):
                            raise _one_step_error(len(history))
                        obs, _ = _guard("env", "reset", len(history), env.reset)
                        record(a, reward, info, batch, time.perf_counter() - t0, t_ask / n)
                t_tell = tell_untold()
                if t_tell:
                    share = t_tell / n
                    for k in range(len(history) - n, len(history)):
                        history[k] = _replace_time(history[k], history[k].agent_time + share)
                commit_warm_start()
                batch += 1
        except KeyboardInterrupt:
            interrupted = True
            try:
                tell_untold()
            except KeyboardInterrupt:
                pass
        recommendation = _guard("agent", "recommend", len(history), agent.recommend)
    except _Stop as stop:
        error = stop.error
        if on_error == "raise":
            raise stop.exc
        warnings.warn(
            f"run of agent {agent.name!r} stopped after {error.n_evaluations} evaluations: {error.source} "
            f"{error.stage} raised {error.type}: {error.message} (result.error.traceback has the traceback)",
            AgentRunWarning,
            stacklevel=2,
        )
    return RunResult(
        agent=agent.provenance(),
        env_id=env_id,
        seed=seed,
        budget=budget,
        history=tuple(history),
        recommendation=recommendation,
        interrupted=interrupted,
        error=error,
        warm_start_commits=tuple(commits),
        wall_time=time.perf_counter() - t_start,
    )


def _one_step_error(n_done: int) -> _Stop:
    msg = "the episode did not end after one step; agents.run needs one-step episodes (one step = one trial)"
    exc = RuntimeError(msg)
    return _Stop(RunError("env", "step", "RuntimeError", msg, "", n_done), exc)


def _replace_time(ev: Evaluation, agent_time: float) -> Evaluation:
    import dataclasses

    return dataclasses.replace(ev, agent_time=agent_time)


def _unbatch(infos: Mapping[str, Any], i: int) -> dict[str, Any]:
    """Sub-env ``i``'s info from a vector env's dict of arrays (masks ``_key``), as Python scalars."""
    out: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        mask = infos.get("_" + key)
        if mask is not None and not bool(mask[i]):
            continue
        if isinstance(value, Mapping):
            out[key] = _unbatch(value, i)
        else:
            out[key] = _scalar(value[i])
    return out


def _scalar(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    return x
