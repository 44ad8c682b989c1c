"""``cmaes``: pycma's CMA-ES by ask/tell, with the paper's Algorithm 1 as an option.

Why pycma: the reference implementation by CMA-ES's author, maintained, with box bounds (a smooth
boundary transform), and ask/tell that lets the caller batch the population over a vector env.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from exo_gym.errors import ArgumentError
from exo_gym.validation import boolean, integer, mapping, positive, real, real_array

from .common.base import MAX_BATCH, MAX_SIGMA0, Agent, feasible_of, require


def cma_options(cma: Any, options: Any) -> dict[str, Any]:
    """``options`` as a dict of pycma options, checked: names of ``cma.CMAOptions()`` (case-insensitive, as
    pycma reads them), none of those the agents set themselves (bounds, popsize, seed, randn)."""
    options = mapping("options", options)
    known = {k.lower() for k in cma.CMAOptions()}
    unknown = sorted(k for k in options if k.lower() not in known)
    if unknown:
        raise ArgumentError(f"options: unknown CMA-ES option(s) {unknown} (the names of cma.CMAOptions())")
    reserved = {"bounds", "popsize", "seed", "randn"} & set(options)
    if reserved:
        raise ArgumentError(f"options {sorted(reserved)} are set by the agent; use its keyword arguments")
    return options


class CMAES(Agent):
    """CMA-ES on [low, high]^d (``cma.CMAEvolutionStrategy``), minimising ``-reward``.

    Infeasible trials are scored ``-reward + infeasible_slope * |x - anchor|`` (anchor: the best
    feasible action so far, else ``x0``); the env's penalty is already graded, the slope only breaks
    ties, so pycma never sees flat fitness.

    Algorithm 1 (``algorithm1=True``, single env only): after each generation the new mean is evaluated
    (one extra trial). If its gait is feasible (stable), the generation is accepted and the agent asks
    the env to make that gait the warm start (``warm_start_commit``); else the CMA state goes back to
    before the generation and the generation is sampled anew ("i = i - chi"). Every trial, also of
    repeated generations and the means, counts against the budget.

    :param seed: seed of the sampler (a numpy Generator passed to pycma as ``randn``; the global
        ``numpy.random`` state is left alone)
    :param budget: planned trials (unused: the runner stops)
    :param popsize: population size lambda (default pycma's ``4 + 3 ln d``, rounded up to a multiple
        of a vector env's ``num_envs``), in [2, ``MAX_BATCH``] (10 000)
    :param sigma0: initial step size, in action units (the box is [-1, 1], so 0.3 spans about a third),
        in (0, ``MAX_SIGMA0``] (2, the box's width)
    :param x0: (d,) initial mean, default the box centre (action 0, the passive gait)
    :param algorithm1: the paper's accept-only-stable-means rule
    :param max_repeats: Algorithm 1: accept a generation anyway after this many repeats (None: never)
    :param infeasible_slope: tie-breaking slope of the infeasible score
    :param recommend: "best" (best feasible evaluated action) or "mean" (the distribution mean)
    :param options: extra ``cma.CMAOptions`` (e.g. ``{"CMA_diagonal": True}``); bounds, popsize and
        the random source are set by this class
    """

    name = "cmaes"
    version = "1"
    library = "cma"

    def __init__(
        self,
        *,
        seed: int | None = None,
        budget: int | None = None,
        popsize: int | None = None,
        sigma0: float = 0.3,
        x0: np.ndarray | None = None,
        algorithm1: bool = False,
        max_repeats: int | None = None,
        infeasible_slope: float = 1e-3,
        recommend: str = "best",
        options: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(seed=seed, budget=budget)
        self._cma = require("cma", self.name, "cma")
        if recommend not in ("best", "mean"):
            raise ArgumentError(f"recommend must be 'best' or 'mean', got {recommend!r}")
        options = cma_options(self._cma, options)
        self._popsize_opt = None if popsize is None else integer("popsize", popsize, low=2, high=MAX_BATCH)
        self.sigma0 = real("sigma0", sigma0, low=0.0, high=MAX_SIGMA0, low_open=True)
        self.x0 = None if x0 is None else real_array("x0", x0)
        self.algorithm1 = boolean("algorithm1", algorithm1)
        self.max_repeats = None if max_repeats is None else integer("max_repeats", max_repeats, low=0)
        self.infeasible_slope = positive("infeasible_slope", infeasible_slope, zero=True)
        self._recommend_mode = recommend
        self.cma_options = options
        self.es: Any = None

    @property
    def options(self) -> dict[str, Any]:
        return {
            "popsize": self._popsize_opt,
            "sigma0": self.sigma0,
            "x0": None if self.x0 is None else self.x0.tolist(),
            "algorithm1": self.algorithm1,
            "max_repeats": self.max_repeats,
            "infeasible_slope": self.infeasible_slope,
            "recommend": self._recommend_mode,
            "options": self.cma_options,
        }

    @property
    def popsize(self) -> int:
        self._check_setup()
        return self._popsize

    @property
    def batch_size(self) -> int:
        if self.es is None:
            return self._popsize_opt or 1
        if self._mean_phase:
            return 1
        return max(1, self._popsize - self._next)

    def _setup(self, batch_size: int | None) -> None:
        d = self.dim
        low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
        if self.algorithm1 and batch_size not in (None, 1):
            raise ArgumentError("cmaes algorithm1 evaluates each generation's mean alone: use a single env")
        popsize = self._popsize_opt or int(4 + 3 * np.log(d))
        if batch_size is not None and popsize % batch_size:
            if self._popsize_opt is not None:
                raise ArgumentError(f"popsize {popsize} is not a multiple of the batch size (num_envs) {batch_size}")
            popsize = batch_size * -(-popsize // batch_size)
        self._popsize = popsize
        x0 = (low + high) / 2 if self.x0 is None else self.x0
        if x0.shape != (d,) or np.any(x0 < low) or np.any(x0 > high):
            raise ArgumentError(f"x0 must be a ({d},) point inside the action box, got {x0!r}")
        self._x0 = x0
        gen = self._rng()
        opts = {
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            **self.cma_options,
            "bounds": [low.tolist(), high.tolist()],
            "popsize": popsize,
            "seed": np.nan,  # leave numpy.random alone: samples come from randn below
            "randn": lambda *shape: gen.standard_normal(shape),
        }
        self.es = self._cma.CMAEvolutionStrategy(x0.tolist(), self.sigma0, opts)
        self._generation: list[np.ndarray] = []
        self._fitness: list[float] = []
        self._next = 0
        self._mean_phase = False
        self._snapshot: Any = None
        self._best: tuple[float, np.ndarray] | None = None
        self.n_generations = 0
        self.n_repeats = 0
        self._repeats_now = 0
        self.accepted_means: list[np.ndarray] = []

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        if self._mean_phase:
            if n != 1 or self._pending:
                raise ArgumentError("cmaes algorithm1: the generation's mean is asked alone (ask(1)) after its tell")
            return [self._mean.copy()]
        if self._next == 0 and not self._generation:
            self._generation = [np.asarray(x, dtype=float) for x in self.es.ask()]
        if self._next + n > self._popsize:
            raise ArgumentError(
                f"ask({n}): only {self._popsize - self._next} actions of this CMA-ES generation remain; "
                "tell them before asking more (or ask in multiples of the population size)"
            )
        out = self._generation[self._next : self._next + n]
        self._next += n
        return [x.copy() for x in out]

    def _score(self, a: np.ndarray, reward: float, feasible: bool) -> float:
        if feasible:
            return -reward
        anchor = self._x0 if self._best is None else self._best[1]
        return -reward + self.infeasible_slope * float(np.linalg.norm(a - anchor))

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        for a, r, info in zip(actions, rewards, infos):
            feasible = feasible_of(info)
            if self._mean_phase:
                self._end_mean_phase(feasible)
            else:
                self._fitness.append(self._score(a, r, feasible))
                if len(self._fitness) == self._popsize:
                    self._end_generation()
            if feasible and (self._best is None or r > self._best[0]):
                self._best = (r, a.copy())

    def _end_generation(self) -> None:
        if self.algorithm1:
            self._snapshot = copy.deepcopy(self.es)
        self.es.tell([x.tolist() for x in self._generation], self._fitness)
        self._generation, self._fitness, self._next = [], [], 0
        if self.algorithm1:
            self._mean = np.clip(np.asarray(self.es.result.xfavorite, dtype=float), *self._bounds())
            self._mean_phase = True
        else:
            self.n_generations += 1

    def _end_mean_phase(self, feasible: bool) -> None:
        self._mean_phase = False
        if feasible or (self.max_repeats is not None and self._repeats_now >= self.max_repeats):
            self.n_generations += 1
            self._repeats_now = 0
            if feasible:
                self.accepted_means.append(self._mean.copy())
                self.warm_start_commit = True
        else:
            self.es = self._snapshot
            self.n_repeats += 1
            self._repeats_now += 1
        self._snapshot = None

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.action_space.low.astype(float), self.action_space.high.astype(float)

    def _recommend(self) -> np.ndarray:
        if self._recommend_mode == "best" and self._best is not None:
            return self._best[1]
        if self.algorithm1 and self.accepted_means:
            return self.accepted_means[-1]
        return np.clip(np.asarray(self.es.result.xfavorite, dtype=float), *self._bounds())
