"""``random``: uniform random search over the action box, the baseline every comparison is normalised to."""

from __future__ import annotations

from typing import Any

import numpy as np

from exo_gym.validation import integer

from .common.base import MAX_BATCH, Agent, feasible_of


class RandomSearch(Agent):
    """Independent uniform samples of [low, high]^d from ``numpy.random.default_rng(seed)``.

    ``recommend()`` is the best feasible action seen (the box centre, the passive gait, before any).

    :param seed: seed of the sampler
    :param budget: planned trials (unused)
    :param batch_size: actions per ``ask`` on a single env, in [1, ``MAX_BATCH``] (10 000)
    """

    name = "random"
    version = "1"
    library = "numpy"

    def __init__(self, *, seed: int | None = None, budget: int | None = None, batch_size: int = 1) -> None:
        super().__init__(seed=seed, budget=budget)
        self._batch_size = integer("batch_size", batch_size, low=1, high=MAX_BATCH)

    @property
    def batch_size(self) -> int:
        return self._batch_size

    @property
    def options(self) -> dict[str, Any]:
        return {"batch_size": self._batch_size}

    def _setup(self, batch_size: int | None) -> None:
        self._gen = self._rng()
        self._best: tuple[float, np.ndarray] | None = None

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
        return list(self._gen.uniform(low, high, size=(n, self.dim)))

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        for a, r, info in zip(actions, rewards, infos):
            if feasible_of(info) and (self._best is None or r > self._best[0]):
                self._best = (r, a.copy())

    def _recommend(self) -> np.ndarray:
        if self._best is None:
            return (self.action_space.low.astype(float) + self.action_space.high.astype(float)) / 2
        return self._best[1]
