"""``run(agent, env, budget)``: drive an agent against an env and keep the whole history.

One trial is one episode of the one-step env: ``reset`` then one ``step``. With a single env the
runner asks the agent for its preferred batch (:attr:`Agent.batch_size <agents.common.base.Agent.batch_size>`, e.g. the
CMA-ES population) and evaluates it trial by trial; with a vector env (``autoreset_mode=SAME_STEP``) one ask of
``num_envs`` actions is one batched ``step``.

:class:`Runner` holds one run's state; :func:`run` is ``Runner(...).run()``. Callers plug in through
:class:`~agents.common.callbacks.RunCallback` (watch each trial and tell, stop the run) and
:class:`~agents.common.callbacks.TrialSink` (store each trial as it ends), never by replacing the agent's methods.
"""

from __future__ import annotations

import dataclasses
import math
import time
import traceback
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from exo_gym.errors import ArgumentError, ArgumentTypeError, ExoGymWarning
from exo_gym.measurement import MeasurementModel
from exo_gym.protocols import ExperimentEnv
from exo_gym.validation import integer

from .base import Agent, feasible_of
from .callbacks import CallbackLike, TrialSink, as_callbacks

__all__ = ["AgentRunWarning", "RunError", "RunResult", "Runner", "Trial", "run"]


class AgentRunWarning(ExoGymWarning):
    """A run stopped on an exception (the result's ``error`` has the traceback)."""


@dataclass(frozen=True, eq=False)
class Trial:
    """One walking trial of a run: the agent's record of one env episode, holding the env's ``info``.

    Not the simulation's result: :class:`exo_gym.trial.TrialResult` is what :func:`exo_gym.trial.evaluate`
    returns for one set of shaping parameters under one :class:`exo_gym.trial_config.TrialConfig` (the
    protocol); the env flattens it into ``info``, and this record adds what the run knows (the index, the
    ask/tell round, the action, the timings, the best reward so far).

    :param index: 0-based trial number in the run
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
    :param n_trials: trials done before it
    """

    source: Literal["agent", "env"]
    stage: str
    type: str
    message: str
    traceback: str
    n_trials: int


@dataclass(frozen=True, eq=False)
class RunResult:
    """What a run produced; ``history`` holds every trial, also of interrupted or failed runs.

    :param agent: the agent's provenance (name, versions, seed, options)
    :param env_id: the env's registered id, if any
    :param seed: the run's seed
    :param budget: the planned number of trials
    :param history: the trials in order
    :param recommendation: (d,) the agent's recommended action at the end (None if it failed)
    :param interrupted: a KeyboardInterrupt ended the run early
    :param error: the exception that ended the run early, if any
    :param warm_start_commits: trial indices whose gait became the warm start (Algorithms 1, 2)
    :param wall_time: whole run [s]
    :param stopped: a callback stopped the run early (:meth:`agents.RunCallback.on_trial <agents.common.callbacks.RunCallback.on_trial>` returned True)
    """

    agent: dict[str, Any]
    env_id: str | None
    seed: int | None
    budget: int
    history: tuple[Trial, ...]
    recommendation: np.ndarray | None
    interrupted: bool
    error: RunError | None
    warm_start_commits: tuple[int, ...]
    wall_time: float
    stopped: bool = False

    @property
    def n_trials(self) -> int:
        """The trials done (``len(history)``)."""
        return len(self.history)

    @property
    def completed(self) -> bool:
        """The whole budget ran, with no interrupt or error."""
        return not self.interrupted and self.error is None and len(self.history) >= self.budget

    @property
    def rewards(self) -> np.ndarray:
        """(n,) rewards in trial order."""
        return np.array([e.reward for e in self.history], dtype=float)

    @property
    def actions(self) -> np.ndarray:
        """(n, d) actions in trial order."""
        return np.array([e.action for e in self.history], dtype=float)

    @property
    def feasible(self) -> np.ndarray:
        """(n,) feasibility flags."""
        return np.array([e.feasible for e in self.history], dtype=bool)

    @property
    def best(self) -> Trial | None:
        """The feasible trial of highest reward (the first of equals), or None."""
        feasible = [e for e in self.history if e.feasible]
        return max(feasible, key=lambda e: e.reward) if feasible else None

    @property
    def best_so_far(self) -> np.ndarray:
        """(n,) best feasible reward after each trial (nan before the first feasible)."""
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
        """One plain row per trial with the run's descriptors (for tables and plots)."""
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


class Runner:
    """One run of ``agent`` on ``env``: ask, evaluate, tell until the budget is spent; see :func:`run`.

    :param callbacks: :class:`~agents.common.callbacks.RunCallback` objects (or plain callables of each trial),
        called in order after the sink
    :param sink: a :class:`~agents.common.callbacks.TrialSink` that stores every trial as it ends
    """

    def __init__(
        self,
        agent: Agent,
        env: gym.Env | gym.vector.VectorEnv,
        budget: int | None = None,
        seed: int | None = None,
        *,
        on_error: Literal["warn", "raise"] = "warn",
        callbacks: CallbackLike | None = None,
        sink: TrialSink | None = None,
    ) -> None:
        if not isinstance(agent, Agent):
            raise ArgumentTypeError(f"run needs an agents.Agent, got {type(agent).__name__}")
        if not isinstance(env, (gym.Env, gym.vector.VectorEnv)):
            raise ArgumentTypeError(
                f"env must be a gymnasium.Env (e.g. gym.make('exo_gym/EnergyShaping-v0')) or a "
                f"gymnasium.vector.VectorEnv of them, got {type(env).__name__} {env!r:.60}")
        if on_error not in ("warn", "raise"):
            raise ArgumentError(f"on_error must be 'warn' or 'raise', got {on_error!r}")
        budget = agent.budget if budget is None else budget
        if budget is None:
            raise ArgumentError("run needs a budget (number of trials): pass budget= or give the agent one")
        self.agent, self.env = agent, env
        self.budget = integer("budget", budget, low=1)
        self.seed = agent.seed if seed is None else seed
        self.on_error = on_error
        self.callbacks = as_callbacks(callbacks, sink)
        self.vector = isinstance(env, gym.vector.VectorEnv)
        self.num_envs = int(env.num_envs) if self.vector else 1
        if self.vector:
            mode = getattr(env, "autoreset_mode", None) or env.metadata.get("autoreset_mode")
            if mode != gym.vector.AutoresetMode.SAME_STEP:
                raise ArgumentError(
                    f"a vector env must use autoreset_mode=SAME_STEP (one step = one batch of trials), got {mode!r}: "
                    'pass vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP} to make_vec'
                )
            if self.budget % self.num_envs:
                raise ArgumentError(
                    f"budget {self.budget} is not a multiple of the vector env's num_envs {self.num_envs}")
        self.action_space = env.single_action_space if self.vector else env.action_space
        self.observation_space = env.single_observation_space if self.vector else env.observation_space
        self.env_id: str | None = getattr(getattr(env, "spec", None), "id", None)

    # -- one run ---------------------------------------------------------------------------------------

    def run(self) -> RunResult:
        """Run the whole budget (or until an interrupt, an error or a callback's stop); the :class:`RunResult`."""
        self.history: list[Trial] = []
        self._commits: list[int] = []
        self._untold: list[Trial] = []
        self._best = math.nan
        self._stop_requested = False
        self._warned_commit = False
        error: RunError | None = None
        interrupted = False
        recommendation: np.ndarray | None = None
        t_start = time.perf_counter()
        try:
            try:
                self._loop()
            except KeyboardInterrupt:
                interrupted = True
                try:
                    self._tell_untold()
                except KeyboardInterrupt:
                    pass
            recommendation = _guard("agent", "recommend", len(self.history), self.agent.recommend)
        except _Stop as stop:
            error = stop.error
            if self.on_error == "raise":
                raise stop.exc
            warnings.warn(
                f"run of agent {self.agent.name!r} stopped after {error.n_trials} trials: {error.source} "
                f"{error.stage} raised {error.type}: {error.message} (result.error.traceback has the traceback)",
                AgentRunWarning,
                stacklevel=3,
            )
        result = RunResult(
            agent=self.agent.provenance(),
            env_id=self.env_id,
            seed=self.seed,
            budget=self.budget,
            history=tuple(self.history),
            recommendation=recommendation,
            interrupted=interrupted,
            error=error,
            warm_start_commits=tuple(self._commits),
            wall_time=time.perf_counter() - t_start,
            stopped=self._stop_requested and not interrupted and error is None,
        )
        for cb in self.callbacks:
            cb.on_end(result)
        return result

    def _loop(self) -> None:
        obs, _ = _guard("env", "reset", 0, lambda: self.env.reset(seed=self.seed))
        t0 = time.perf_counter()
        _guard("agent", "setup", 0, lambda: self.agent.setup(
            self.action_space,
            self.observation_space,
            observation=np.asarray(obs[0] if self.vector else obs),
            seed=self.seed,
            budget=self.budget,
            batch_size=self.num_envs if self.vector else None,
        ))
        t_setup = time.perf_counter() - t0
        batch = 0
        while len(self.history) < self.budget and not self._stop_requested:
            n = self._batch_size()
            obs_batch = np.asarray(obs) if self.vector else np.repeat(np.asarray(obs)[None], n, axis=0)
            t0 = time.perf_counter()
            actions = _guard("agent", "ask", len(self.history), self.agent.ask, n, obs_batch)
            t_ask = time.perf_counter() - t0 + (t_setup if batch == 0 else 0.0)
            evaluated = [np.asarray(a, dtype=self.action_space.dtype) for a in actions]
            if self.vector:
                obs = self._step_vector(evaluated, batch, t_ask / n)
            else:
                obs = self._step_each(evaluated, batch, t_ask / n)
            self._tell_untold()
            self._commit_warm_start()
            batch += 1

    def _batch_size(self) -> int:
        if self.vector:
            return self.num_envs
        # a contextual agent is asked one trial at a time: each reset may bring another task
        if self.agent.contextual:
            return 1
        return max(1, min(self.agent.batch_size, self.budget - len(self.history)))

    def _step_vector(self, actions: list[np.ndarray], batch: int, t_ask_each: float) -> Any:
        """One batched step of all ``actions``; the next observations."""
        t0 = time.perf_counter()
        obs, rewards, terms, truncs, infos = _guard("env", "step", len(self.history), self.env.step, np.stack(actions))
        t_eval = (time.perf_counter() - t0) / len(actions)
        if not np.all(np.logical_or(terms, truncs)):
            raise _one_step_error(len(self.history))
        step_infos = infos.get("final_info", infos)
        for i, a in enumerate(actions):
            self._record(a, rewards[i], _unbatch(step_infos, i), batch, t_eval, t_ask_each)
        return obs

    def _step_each(self, actions: list[np.ndarray], batch: int, t_ask_each: float) -> Any:
        """Evaluate ``actions`` one episode each, until done or a callback stops; the next observation."""
        env, unwrapped = self.env, self.env.unwrapped
        obs = None
        for a in actions:
            t0 = time.perf_counter()
            # adaptive sampling: the agent's evaluation time of this trial, if the env measures
            # (on the noise-free model every trial is exact, so there is no time to choose)
            seconds = self.agent.next_evaluation_time
            if seconds is not None and isinstance(unwrapped, ExperimentEnv) and isinstance(unwrapped.measurement, MeasurementModel):
                _guard("env", "set_evaluation_time", len(self.history), unwrapped.set_evaluation_time, seconds)
            _, reward, term, trunc, info = _guard("env", "step", len(self.history), env.step, a)
            if not (term or trunc):
                raise _one_step_error(len(self.history))
            obs, _ = _guard("env", "reset", len(self.history), env.reset)
            self._record(a, reward, info, batch, time.perf_counter() - t0, t_ask_each)
            if self._stop_requested:
                break
        return obs

    def _record(self, action: np.ndarray, reward: float, info: Mapping[str, Any], batch: int, t_eval: float,
                t_agent: float) -> None:
        info = dict(info)
        feasible = feasible_of(info)
        reward = float(reward)
        if feasible and (math.isnan(self._best) or reward > self._best):
            self._best = reward
        trial = Trial(
            index=len(self.history),
            batch=batch,
            action=np.array(action),
            params={str(k): float(v) for k, v in dict(info.get("params", {})).items()},
            reward=reward,
            feasible=feasible,
            reason=str(info.get("reason", "")),
            eval_time=t_eval,
            agent_time=t_agent,
            best_reward=self._best,
            info=info,
        )
        self.history.append(trial)
        self._untold.append(trial)
        for cb in self.callbacks:
            if cb.on_trial(trial) is True:
                self._stop_requested = True

    def _tell_untold(self) -> None:
        """Tell the recorded, not yet told trials; their agent time gets the tell's, shared equally."""
        if not self._untold:
            return
        told, self._untold = self._untold, []
        t0 = time.perf_counter()
        _guard("agent", "tell", len(self.history), self.agent.tell, [np.asarray(e.action, dtype=float) for e in told],
               [e.reward for e in told], [e.info for e in told])
        seconds = time.perf_counter() - t0
        share = seconds / len(told)
        told = [dataclasses.replace(e, agent_time=e.agent_time + share) for e in told]
        self.history[told[0].index:told[-1].index + 1] = told
        for cb in self.callbacks:
            if cb.on_tell(told, seconds) is True:
                self._stop_requested = True

    def _commit_warm_start(self) -> None:
        if not self.agent.warm_start_commit:
            return
        env = None if self.vector else self.env.unwrapped
        if not isinstance(env, ExperimentEnv):
            if not self._warned_commit:
                self._warned_commit = True
                where = "a vector env" if self.vector else f"{type(env).__name__} is not an exo_gym.protocols.ExperimentEnv"
                warnings.warn(
                    f"agent {self.agent.name!r} asks for warm-start updates (Algorithm 1/2 rule) but {where}; "
                    "the env's own warm_start setting decides",
                    AgentRunWarning,
                    stacklevel=4,
                )
            return
        _guard("env", "commit_warm_start", len(self.history), env.commit_warm_start)
        self._commits.append(len(self.history) - 1)


def run(
    agent: Agent,
    env: gym.Env | gym.vector.VectorEnv,
    budget: int | None = None,
    seed: int | None = None,
    *,
    on_error: Literal["warn", "raise"] = "warn",
    callback: CallbackLike | None = None,
    sink: TrialSink | None = None,
) -> RunResult:
    """Optimise the env's action with ``agent`` for ``budget`` trials.

    :param agent: a fresh or used agent; ``agent.setup`` is called here, so every run starts afresh
    :param env: a one-step env, or a vector env of them with ``autoreset_mode=SAME_STEP``
    :param budget: number of trials (default ``agent.budget``); a multiple of ``num_envs`` for a
        vector env
    :param seed: seeds the agent and the env's first ``reset`` (default ``agent.seed``)
    :param on_error: an exception of the agent or the env ends the run and is recorded in
        ``result.error`` with its traceback; "warn" also warns (:class:`AgentRunWarning`), "raise"
        re-raises it
    :param callback: a plain callable, called with each :class:`Trial` as it completes (its return value
        is ignored), or a :class:`~agents.common.callbacks.RunCallback` (which may stop the run), or a sequence of them
    :param sink: a :class:`~agents.common.callbacks.TrialSink` that stores each trial as it completes, and the
        agent's tell time after it
    :return: the :class:`RunResult`; a KeyboardInterrupt returns what was done (``interrupted=True``), a
        callback's stop likewise (``stopped=True``)
    """
    return Runner(agent, env, budget, seed, on_error=on_error, callbacks=callback, sink=sink).run()


def _one_step_error(n_done: int) -> _Stop:
    msg = "the episode did not end after one step; agents.run needs one-step episodes (one step = one trial)"
    exc = RuntimeError(msg)
    return _Stop(RunError("env", "step", "RuntimeError", msg, "", n_done), exc)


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
