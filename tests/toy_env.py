"""A toy stand-in for ``exo_gym/EnergyShaping-v0`` with the same contract, for the agents' tests.

Importing this module registers ``exo_gym_test/Toy-v0``. The cost of an action ``a`` in [-1, 1]^d is a
quadratic bowl ``J(a) = J_p (1 + |a - a*|^2 - |a*|^2)`` with ``J(0) = J_p`` (action 0 is the passive
gait, reward -1) and ``a* = 0.3 (1, -1, 1, -1, ...)``, so the best reward is ``-(1 - 0.09 d)`` for
d <= 4 (-0.64 at d = 4). Trials with ``a[0] > 0.7`` are infeasible ("unstable") and get the graded
penalty ``-1.5 - |a - a*|``. Most uniform random points in 4-D are worse than passive (E|a|^2 = d/3).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from exo_gym.tasks import Task, get_task, register_suite

TOY_ID = "exo_gym_test/Toy-v0"
#: Reward of the best action of the 4-D toy task.
BEST_REWARD_4D = -(1.0 - 0.36)


class ToyEnv(gym.Env):
    """One-step episodes: ``step(action)`` is one whole (toy) walking trial.

    :param dim: number of shaping parameters d
    :param strategy: accepted and recorded, no effect (the real env's kwarg)
    :param warm_start: keep the last stable action as the "converged state" (recorded in ``warm_state``)
    :param noise: relative std of the cost measurement noise, drawn from ``self.np_random``
    :param interrupt_at: raise KeyboardInterrupt at the step with this 0-based index (runner tests)
    :param sleep: seconds to sleep per step (timing tests)
    :param sigkill_at: kill this process with SIGKILL at the step with this 0-based index (lost-worker tests;
        only ever in a worker process)
    :param task: a task variable (transfer tests): shifts the optimum by ``0.2 task`` in every coordinate
        and is observed as ``obs[1] = -0.2 + task``; or the name of a :func:`toy_task` (registered in a
        suite), whose ``meta["toy"]`` is that variable

    It implements :class:`exo_gym.protocols.ExperimentEnv` without a measurement.
    """

    measurement = None

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}
    PASSIVE_COST = 2.0

    def __init__(
        self,
        dim: int = 4,
        strategy: int | str = 3,
        warm_start: bool = False,
        noise: float = 0.0,
        interrupt_at: int | None = None,
        sleep: float = 0.0,
        task: float | str = 0.0,
        sigkill_at: int | None = None,
    ) -> None:
        if int(dim) < 1:
            raise ValueError(f"dim must be >= 1, got {dim!r}")
        self.dim = int(dim)
        self.strategy = strategy
        self.warm_start = bool(warm_start)
        self.noise = float(noise)
        self.interrupt_at = interrupt_at
        self.sleep = float(sleep)
        self.sigkill_at = sigkill_at
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.dim,), np.float32)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.task = float(get_task(task).meta["toy"]) if isinstance(task, str) else float(task)
        self.target = 0.3 * np.array([(-1.0) ** i for i in range(self.dim)]) + 0.2 * self.task
        self.n_steps = 0
        self.warm_state: np.ndarray | None = None
        self.commits: list[np.ndarray] = []
        self._last_stable: np.ndarray | None = None

    def _obs(self) -> np.ndarray:
        return np.array([0.1, -0.2 + self.task, 0.05 * (int(self.strategy) if str(self.strategy).isdigit() else 0)], np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        return self._obs(), {}

    def action_to_params(self, action: np.ndarray) -> np.ndarray:
        return 1.0 + 0.25 * np.asarray(action, dtype=float)

    def evaluate_params(self, x: np.ndarray) -> tuple[float, dict[str, Any]]:
        a = (np.asarray(x, dtype=float) - 1.0) / 0.25
        if a.shape != (self.dim,) or not np.all(np.isfinite(a)):
            raise ValueError(f"params must be a finite ({self.dim},) vector, got shape {a.shape}")
        distance = float(np.linalg.norm(a - self.target))
        feasible = not self.unstable(a)
        j = 1.0 + distance**2 - float(self.target @ self.target)
        if self.noise > 0:
            j *= 1.0 + self.noise * float(self.np_random.standard_normal())
        reward = -j if feasible else -1.5 - distance
        if feasible:
            self._last_stable = a.copy()
            if self.warm_start:
                self.warm_state = a.copy()
        info = {
            "cost": float(j * self.PASSIVE_COST),
            "passive_cost": self.PASSIVE_COST,
            "reduction": float(1.0 - j) if feasible else 0.0,
            "feasible": feasible,
            "reason": "" if feasible else "unstable",
            "max_abs_eigenvalue": 0.5 if feasible else 1.2,
            "period": 0.6,
            "speed": 1.1,
            "step_length": 0.66,
            "max_abs_u": float(np.abs(a).max() * 50.0),
            "saturation_share": 0.0,
            "params": {f"k{i + 1}": float(v) for i, v in enumerate(x)},
        }
        return float(reward), info

    @staticmethod
    def unstable(a: np.ndarray) -> bool:
        """The infeasible region (tests may replace it on an instance)."""
        return bool(a[0] > 0.7)

    def step(self, action):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (self.dim,) or not np.all(np.isfinite(action)) or np.any(np.abs(action) > 1.0):
            raise ValueError(f"action must be a finite ({self.dim},) vector in [-1, 1], got {action!r}")
        if self.sigkill_at is not None and self.n_steps == self.sigkill_at:
            import os
            import signal

            os.kill(os.getpid(), signal.SIGKILL)
        if self.interrupt_at is not None and self.n_steps == self.interrupt_at:
            raise KeyboardInterrupt
        self.n_steps += 1
        if self.sleep:
            import time

            time.sleep(self.sleep)
        reward, info = self.evaluate_params(self.action_to_params(action))
        return self._obs(), reward, True, False, info

    def set_evaluation_time(self, seconds: float) -> None:
        raise ValueError("the toy has no timed measurement")

    def restore_experiment(self, info: Mapping[str, Any]) -> None:
        """Nothing to restore: the toy has no participant."""

    def commit_warm_start(self) -> None:
        """Make the last stable trial's "converged state" the start of the following trials."""
        if self._last_stable is not None:
            self.warm_state = self._last_stable.copy()
            self.commits.append(self._last_stable.copy())


if TOY_ID not in gym.registry:
    gym.register(id=TOY_ID, entry_point=ToyEnv)


@functools.cache
def toy_task(value: float, name: str | None = None) -> Task:
    """A task for the toy env (transfer tests): the shipped ``paper`` task renamed, its toy variable in
    ``meta["toy"]`` (the toy env reads it when given the task's name)."""
    return dataclasses.replace(get_task("paper"), name=name or f"t{value}", kind="toy", meta={"toy": value})


# The toy suites of the transfer tests, registered here so that the track's spawned workers (which import
# this module through the env id "tests.toy_env:exo_gym_test/Toy-v0") know their tasks by name too.
TOY_TRAIN = [toy_task(v) for v in (-0.5, 0.0, 0.5)]
TOY_HELD_OUT = [toy_task(0.25), toy_task(-0.25)]
register_suite("toy-test", TOY_TRAIN + TOY_HELD_OUT, held_out=[t.name for t in TOY_HELD_OUT], overwrite=True)
register_suite("toy-dask", [toy_task(v) for v in (-0.5, 0.5, 0.0)], held_out=["t0.0"], overwrite=True)
register_suite("toy-lo-hi", [toy_task(-0.8, "lo"), toy_task(0.8, "hi")], held_out=0.0, overwrite=True)
