"""``bo-optuna``: Gaussian-process Bayesian optimisation with Optuna's ``GPSampler`` (ask/tell).

Why: Optuna is maintained, its GP (PyTorch, log-EI, priors on the kernel) is fitted far faster than
scikit-optimize's in 24 dimensions, feasibility enters as a black-box constraint (log constrained EI),
and batches of running trials get q-log-EI.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from exo_gym.validation import boolean, integer

from .common.base import MAX_BATCH, Agent, feasible_of, require
from .common.start_point import initial_point, x0_option


class OptunaBO(Agent):
    """GP-BO (``optuna.samplers.GPSampler``) maximising the reward over [low, high]^d.

    Each action is one ``study.ask`` trial with parameters ``a0 ... a{d-1}``; ``tell`` sets the
    constraint ``feasible`` (0 if feasible, 1 if not, when ``constraints``) and the reward.

    :param seed: the sampler's seed (its random start sampler gets the same)
    :param budget: planned trials (unused)
    :param n_startup_trials: random trials before the GP is used
    :param batch_size: trials per ``ask`` on a single env (asked before telling: q-batch EI), in [1, ``MAX_BATCH``]
    :param deterministic_objective: fix the GP's noise at its minimum (for a noise-free env)
    :param constraints: pass feasibility to the sampler as a constraint
    :param x0: (d,) the first trial (enqueued), default (None) the box centre (the passive gait);
        ``False`` skips it
    """

    name = "bo-optuna"
    version = "1"
    library = "optuna"

    def __init__(
        self,
        *,
        seed: int | None = None,
        budget: int | None = None,
        n_startup_trials: int = 10,
        batch_size: int = 1,
        deterministic_objective: bool = False,
        constraints: bool = True,
        x0: np.ndarray | bool | None = None,
    ) -> None:
        super().__init__(seed=seed, budget=budget)
        self._optuna = require("optuna", self.name, "optuna torch==2.13.0")
        require("torch", self.name, "torch==2.13.0")  # GPSampler's GP
        self.n_startup_trials = integer("n_startup_trials", n_startup_trials, low=1)
        self._batch_size = integer("batch_size", batch_size, low=1, high=MAX_BATCH)
        self.deterministic_objective = boolean("deterministic_objective", deterministic_objective)
        self.constraints = boolean("constraints", constraints)
        self.x0 = x0_option(x0)
        self.study: Any = None

    @property
    def batch_size(self) -> int:
        return self._batch_size

    @property
    def options(self) -> dict[str, Any]:
        return {
            "n_startup_trials": self.n_startup_trials,
            "batch_size": self._batch_size,
            "deterministic_objective": self.deterministic_objective,
            "constraints": self.constraints,
            "x0": self.x0 if isinstance(self.x0, bool) else self.x0.tolist(),
        }

    def _setup(self, batch_size: int | None) -> None:
        optuna = self._optuna
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        sampler = optuna.samplers.GPSampler(
            seed=self.seed,
            n_startup_trials=self.n_startup_trials,
            deterministic_objective=self.deterministic_objective,
            warn_independent_sampling=False,
        )
        self.study = optuna.create_study(direction="maximize", sampler=sampler)
        low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
        self._names = [f"a{i}" for i in range(self.dim)]
        self._dists = {
            k: optuna.distributions.FloatDistribution(float(lo), float(hi)) for k, lo, hi in zip(self._names, low, high)
        }
        first = initial_point(self.x0, low, high)
        if first is not None:
            self.study.enqueue_trial({k: float(v) for k, v in zip(self._names, first)})
        self._trials: list[Any] = []
        self._best: tuple[float, np.ndarray] | None = None

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        out = []
        for _ in range(n):
            trial = self.study.ask(self._dists)
            self._trials.append(trial)
            out.append(np.array([trial.params[k] for k in self._names], dtype=float))
        return out

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        for a, r, info in zip(actions, rewards, infos):
            trial = self._trials.pop(0)
            feasible = feasible_of(info)
            if self.constraints:
                trial.set_constraint("feasible", 0.0 if feasible else 1.0)
            self.study.tell(trial, float(r))
            if feasible and (self._best is None or r > self._best[0]):
                self._best = (r, a.copy())

    def _recommend(self) -> np.ndarray:
        if self._best is None:
            return (self.action_space.low.astype(float) + self.action_space.high.astype(float)) / 2
        return self._best[1]
