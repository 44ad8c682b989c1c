"""Resume by replay: a fresh, seeded agent's first asks are answered from the stored trials of its unit.

Optimisers are stateful, so a unit that was killed mid-way restarts with a fresh agent, seeded as before.
:class:`ReplayEnv` checks that every asked action equals the stored one (an agent that is not deterministic
given its seed and history, or changed settings, stops the unit with :class:`ReplayMismatchError` rather
than mixing two runs), returns the stored reward and info, and simulates only the trials that are missing.
Limits: an agent that moves the warm start (``algorithm1``/``algorithm2``) or an env with
``warm_start=True`` cannot be resumed mid-way (the env's start state is not stored); with measurement noise
the resumed trials draw other noise than an uninterrupted run would.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from exo_gym.errors import ExoGymError
from exo_gym.protocols import ExperimentEnv

__all__ = ["ReplayEnv", "ReplayMismatchError"]


class ReplayMismatchError(ExoGymError, RuntimeError):
    """On resume, the fresh agent asked another action than the stored run did (not deterministic)."""


class ReplayEnv(gym.Wrapper):
    """Answer the first ``len(prior)`` steps from stored trials, simulate the rest.

    :param env: the unit's env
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
        """Reset the wrapped env (its observation is the one a replayed step returns)."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs = obs
        return obs, info

    def step(self, action):
        """The next stored trial if one is left (its action must match, else :class:`ReplayMismatchError`),
        else a live step of the wrapped env."""
        i = self.n_replayed
        if i < len(self.prior):
            row = self.prior[i]
            a = np.asarray(action, dtype=float).reshape(-1)
            stored = np.asarray(row["action"], dtype=float)
            if a.shape != stored.shape or not np.allclose(a, stored, rtol=0.0, atol=self.atol):
                raise ReplayMismatchError(
                    f"resume: trial {i} asked action {np.round(a, 6).tolist()} but the stored run walked "
                    f"{np.round(stored, 6).tolist()}; the agent is not deterministic given its seed and history "
                    "(or its settings changed), so the unit cannot be resumed by replay: delete its rows or use "
                    "another --out folder"
                )
            self.n_replayed += 1
            if isinstance(self.env.unwrapped, ExperimentEnv) and "participant_level" in row["info"]:
                self.env.unwrapped.restore_experiment(row["info"])  # the participant after the stored trial (hil)
            return self._obs, float(row["reward"]), True, False, dict(row["info"])
        self.n_live += 1
        return self.env.step(action)
