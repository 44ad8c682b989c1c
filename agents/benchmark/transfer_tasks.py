"""The transfer benchmark's objectives over a set of tasks, and the env over a task set.

The tasks and their train / held-out splits are :mod:`exo_gym.tasks`' suites (one registry:
:func:`exo_gym.tasks.suite`, :func:`exo_gym.tasks.register_suite`); here a task is named, and each
env selects it by ``gym.make(..., task=name)``.

:class:`TaskSetEnv` is one env over several tasks: ``mode="all"`` walks one action on every task (one
"episode" of an optimiser that wants one set for all; its reward is the mean, the worst case or the CVaR over the tasks),
``mode="sample"`` walks one task per episode, drawn uniformly by ``reset`` (the contextual agents'
env: the observation is the task's).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from exo_gym.errors import ArgumentError

__all__ = ["CRITERIA", "CVAR_ALPHA", "TaskSetEnv", "aggregate"]


#: The set-for-all objectives of :func:`aggregate`.
CRITERIA = ("mean", "worst", "cvar")
#: CVaR's default tail fraction: the mean reward over the worst half of the tasks.
CVAR_ALPHA = 0.5


def aggregate(rewards: Sequence[float], criterion: str, alpha: float = CVAR_ALPHA) -> float:
    """The set-for-all objective of per-task rewards (higher is better), all tasks weighted equally.

    "mean": their mean; "worst": their minimum; "cvar": the conditional value at risk of the lower tail,
    the mean over the worst ``alpha`` fraction of the tasks (``alpha n`` tasks; a fractional last task is
    weighted by the fraction), so ``alpha = 1`` is the mean and ``alpha -> 0`` the worst case.

    :param rewards: (n,) one reward per task, n >= 1
    :param alpha: CVaR's tail fraction in (0, 1] (used by "cvar" only)
    :raises ValueError: unknown criterion, no rewards, or ``alpha`` outside (0, 1]
    """
    if criterion not in CRITERIA:
        raise ArgumentError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if not (isinstance(alpha, (int, float)) and 0.0 < float(alpha) <= 1.0):
        raise ArgumentError(f"alpha (CVaR's tail fraction) must be in (0, 1], got {alpha!r}")
    r = np.sort(np.asarray(rewards, dtype=float).reshape(-1))
    if r.size == 0:
        raise ArgumentError("rewards must hold at least one task's reward")
    if criterion == "mean":
        return float(r.mean())
    if criterion == "worst":
        return float(r[0])
    k = float(alpha) * r.size  # tasks in the tail
    weights = np.clip(k - np.arange(r.size), 0.0, 1.0)  # 1 for the floor(k) worst, the fraction for the next
    return float(weights @ r / k)


class TaskSetEnv(gym.Env):
    """One one-step env over a set of tasks (each a ``gym.make(env_id, task=name, **env_kwargs)``).

    :param tasks: the tasks' names (at least one; :func:`exo_gym.tasks.get_task` knows them, or the env does)
    :param mode: "all": ``step`` walks the action on every task, reward = ``aggregate(..., criterion)``,
        ``info["walks"]`` = number of tasks walked, ``info["per_task"]`` has each task's reward, feasibility,
        reduction and reason, ``feasible`` is True only if every task walked feasibly, ``reduction`` is the
        mean reduction (an infeasible task counts 0: the user switches the exoskeleton off);
        "sample": ``reset`` draws a task uniformly from ``np_random`` and ``step`` walks it
        (``info["task_name"]`` names it)
    :param criterion: "mean", "worst" or "cvar" (mode "all"; see :func:`aggregate`)
    :param alpha: CVaR's tail fraction (criterion "cvar")
    :param env_id: the env's id; ``env_kwargs`` are passed to every task's env
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, tasks: Sequence[str], mode: str, criterion: str = "mean", *, env_id: str,
                 alpha: float = CVAR_ALPHA, env_kwargs: Mapping[str, Any] | None = None,
                 make: Callable[..., gym.Env] = gym.make) -> None:
        if mode not in ("all", "sample"):
            raise ArgumentError(f"mode must be 'all' or 'sample', got {mode!r}")
        aggregate([0.0], criterion, alpha)  # validates the criterion and alpha
        self.tasks = list(tasks)
        if not self.tasks:
            raise ArgumentError("TaskSetEnv needs at least one task")
        self.mode, self.criterion, self.alpha = mode, criterion, float(alpha)
        self.envs = [make(env_id, **dict(env_kwargs or {}), task=t) for t in self.tasks]
        self.action_space = self.envs[0].action_space
        self.observation_space = self.envs[0].observation_space
        for t, e in zip(self.tasks, self.envs):
            if e.action_space != self.action_space or e.observation_space != self.observation_space:
                raise ArgumentError(f"task {t!r} has other spaces than task {self.tasks[0]!r}")
        self.current = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset every task's env (task i with ``seed + i``; mode "sample" first draws the current task); the
        current task's observation and ``{"task_name": ...}``."""
        super().reset(seed=seed)
        if self.mode == "sample":
            self.current = int(self.np_random.integers(len(self.envs)))
        obs = None
        for i, e in enumerate(self.envs):
            o, _ = e.reset(seed=None if seed is None else seed + i)
            if i == self.current:
                obs = o
        return obs, {"task_name": self.tasks[self.current]}

    def step(self, action):
        """Walk ``action`` on the current task (mode "sample") or on every task (mode "all", see the class)."""
        if self.mode == "sample":
            env = self.envs[self.current]
            obs, reward, term, trunc, info = env.step(action)
            info = dict(info, task_name=self.tasks[self.current], trials=1)
            return obs, float(reward), term, trunc, info
        per_task, rewards = {}, []
        first: dict[str, Any] = {}
        for t, e in zip(self.tasks, self.envs):
            e.reset()
            _, r, _, _, info = e.step(action)
            first = first or dict(info)
            red = info.get("reduction", 0.0)
            feasible = bool(info.get("feasible", True))
            per_task[t] = {"reward": float(r), "feasible": feasible,
                                "reduction": float(red) if feasible and math.isfinite(red) else 0.0,
                                "reason": str(info.get("reason", ""))}
            rewards.append(float(r))
        reasons = [f"{n}: {p['reason']}" for n, p in per_task.items() if not p["feasible"]]
        info = {
            "feasible": not reasons,
            "reason": "; ".join(reasons),
            "reduction": float(np.mean([p["reduction"] for p in per_task.values()])),
            "walks": len(self.tasks),
            "per_task": per_task,
            "params": first.get("params", {}),
        }
        obs = self.envs[self.current].reset()[0]
        return obs, aggregate(rewards, self.criterion, self.alpha), True, False, info

    def obs_of(self, i: int) -> np.ndarray:
        """Task ``i``'s observation (constant for a task)."""
        return np.asarray(self.envs[i].reset()[0])

    def close(self) -> None:
        for e in self.envs:
            e.close()
