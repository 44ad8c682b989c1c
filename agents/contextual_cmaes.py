"""``ccmaes``: contextual policy search, CMA-ES over a linear map from a task's features to its action.

The policy is ``a(o) = clip(b + W z(o))``: ``o`` the task's observation (the env's feature vector,
:data:`exo_gym.tasks.FEATURES` scaled to [-1, 1]), ``z(o)`` its coordinates on the leading principal
components of the training tasks' standardised features (whitened: unit variance over those tasks),
``b`` (d,) the bias (started at ``x0``) and ``W`` (d, p) the weights (started at 0, so the first
policy is one set for all). pycma's CMA-ES searches ``theta = [b, W]`` by ask/tell.

How it trains through the one-trial-at-a-time contract of a contextual agent (``ask(1, obs)`` for a
task drawn by the env, as the transfer track's ``TaskSetEnv(mode="sample")`` presents its training
tasks):

1. *Scouting*: the first ``scout_trials`` trials walk ``x0`` on whatever tasks come. The distinct
   observations seen fix the feature transform (features that never varied are dropped, as ``cbo``
   does, and at most ``n_components`` principal components are kept). Given the training tasks'
   observations (``contexts``), the agent needs no scouting: the transform is theirs, and every
   generation walks all of them (a task missed while scouting joins later, and restarts the search
   for the best candidate).
2. *Generations*: the agent chooses which candidate walks each incoming task, so that every candidate
   of a generation walks every task known at its start (common random numbers: the candidates are
   compared on the same tasks, as the one-set objective compares its candidates). A trial goes to a
   candidate with the fewest trials on its task (then the fewest trials, then the first); the
   generation ends when every candidate has walked every known task, or after ``3 x popsize x tasks``
   trials. A candidate's fitness is the mean over its tasks of ``mean reward on the task - the
   generation's mean reward on it`` (with every task walked by every candidate this ranks as the mean
   reward over the tasks does); actions clipped to the box add ``1e-3 x`` the distance clipped (ties
   broken towards the box). A task first seen during a generation joins from the next one.

``recommend(obs)`` maps ``obs`` by the best candidate (``recommend="best"``: of highest mean reward
over the tasks, among the candidates that walked every task of their generation; the tasks' set
growing starts the comparison afresh), or by the distribution mean (``"mean"``, pycma's
``xfavorite``, which no trial has walked: on the real env's non-convex feasible set the mean of
feasible candidates can be infeasible): the action for a held-out task.
With one task (constant observation) the map is the bias only: plain CMA-ES on the action.

Cost: a generation takes at least ``popsize x K`` trials on K training tasks (as a generation of the
one-set CMA-ES, whose candidates walk every task), and with the tasks drawn at random about 1.5 times
that (measured: 1.4-1.6 on 3-5 toy tasks), over ``n = d (1 + p)`` parameters instead of d (strategy 3,
p = 2: n = 12, pycma's popsize 11). So at the transfer track's contextual budget (``budget x K``
trials) it runs about ``budget / (1.5 popsize)`` generations, and needs more than the one set to
converge; ``popsize`` and ``n_components`` trade that off.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from exo_gym.errors import ArgumentError, StateError
from exo_gym.validation import integer, one_of, real, real_array

from .cmaes import cma_options
from .common.base import MAX_BATCH, MAX_SIGMA0, Agent, require

__all__ = ["ContextualCMAES"]

#: Fitness added per unit of distance an action was clipped by (ties broken towards the box).
_OUTSIDE_SLOPE = 1e-3
#: Principal components explaining less than this share of the features' variance are dropped.
_MIN_VARIANCE_SHARE = 1e-3
#: A generation ends after this many trials per candidate and known task, walked or not.
_MAX_TRIALS_FACTOR = 3
#: Features whose spread over the scouted tasks is below this are constant (dropped).
_MIN_SPREAD = 1e-9


def _key(obs: np.ndarray) -> bytes:
    """A task's identity: its observation at the env's float32 precision."""
    return np.asarray(obs, dtype=np.float32).tobytes()


class ContextualCMAES(Agent):
    """CMA-ES over ``theta = [b (d,), W (d, p)]`` of the policy ``a = clip(b + W z(obs))``.

    :param seed: seed of the sampler (a numpy Generator passed to pycma as ``randn``)
    :param budget: planned trials (unused: the runner stops)
    :param popsize: candidates per generation (default pycma's ``4 + 3 ln n``, n = d (1 + p)), in
        [2, ``MAX_BATCH``] (10 000)
    :param sigma0: initial step size of theta: of the bias in action units, of a weight in action
        units per standard deviation of a component over the training tasks; in (0, ``MAX_SIGMA0``] (2)
    :param x0: (d,) the bias' start (the one set before any learning), default the box centre
    :param scout_trials: trials of ``x0`` before the search (they fix the feature transform); unused
        with ``contexts``
    :param contexts: (K, k) the training tasks' observations (e.g. ``TaskSetEnv.obs_of(i)`` of each),
        or None to learn them by scouting
    :param n_components: leading principal components of the features kept (p); None: all of rank > 0
    :param recommend: "best" (the best candidate walked on every task) or "mean" (the distribution mean)
    :param options: extra ``cma.CMAOptions`` (e.g. ``{"CMA_diagonal": True}``); popsize and the random
        source are set by this class
    """

    name = "ccmaes"
    version = "1"
    library = "cma"
    contextual = True

    def __init__(
        self,
        *,
        seed: int | None = None,
        budget: int | None = None,
        popsize: int | None = None,
        sigma0: float = 0.3,
        x0: np.ndarray | None = None,
        scout_trials: int = 8,
        contexts: np.ndarray | None = None,
        n_components: int | None = 2,
        recommend: str = "best",
        options: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(seed=seed, budget=budget)
        self._cma = require("cma", self.name, "cma")
        self._popsize_opt = None if popsize is None else integer("popsize", popsize, low=2, high=MAX_BATCH)
        self.sigma0 = real("sigma0", sigma0, low=0.0, high=MAX_SIGMA0, low_open=True)
        self.x0 = None if x0 is None else real_array("x0", x0)
        self.scout_trials = integer("scout_trials", scout_trials, low=1)
        self.contexts = None if contexts is None else real_array("contexts", contexts)
        if self.contexts is not None and (self.contexts.ndim != 2 or len(self.contexts) == 0):
            raise ArgumentError(f"contexts must be a (K, k) array of K >= 1 observations, got shape {self.contexts.shape}")
        self.n_components = None if n_components is None else integer("n_components", n_components, low=0)
        self._recommend_mode = one_of("recommend", recommend, ["best", "mean"])
        options = cma_options(self._cma, options)
        self.cma_options = options
        self.es: Any = None

    @property
    def options(self) -> dict[str, Any]:
        return {
            "popsize": self._popsize_opt,
            "sigma0": self.sigma0,
            "x0": None if self.x0 is None else self.x0.tolist(),
            "scout_trials": self.scout_trials,
            "contexts": None if self.contexts is None else self.contexts.tolist(),
            "n_components": self.n_components,
            "recommend": self._recommend_mode,
            "options": self.cma_options,
        }

    # -- setup and the feature map ----------------------------------------------------------------
    def _setup(self, batch_size: int | None) -> None:
        low, high = self._bounds()
        x0 = (low + high) / 2 if self.x0 is None else self.x0
        if x0.shape != (self.dim,) or np.any(x0 < low) or np.any(x0 > high):
            raise ArgumentError(f"x0 must be a ({self.dim},) point inside the action box, got {x0!r}")
        self._x0 = x0
        self._default_obs = None if self.observation is None else np.asarray(self.observation, float).reshape(-1)
        self.es = None
        self._asked: list[tuple[int, np.ndarray]] = []  # per pending ask: (candidate, or -1 scouting; obs)
        self._scouted: list[np.ndarray] = []  # the observations of the told scouting trials
        self._seen: dict[bytes, np.ndarray] = {}  # every task observed, by its observation's bytes
        self._tasks: list[bytes] = []  # the tasks every candidate of this generation walks
        self._generation: list[np.ndarray] = []
        self._assigned: list[dict[bytes, int]] = []  # per candidate: trials asked per task (pending included)
        self._results: list[list[tuple[bytes, float, float]]] = []  # per candidate: (task, reward, clipped)
        self._n_asked = 0  # trials asked in this generation
        self.n_generations = 0
        self._best: tuple[float, np.ndarray, frozenset[bytes]] | None = None  # mean reward, theta, its tasks
        # the feature transform, fixed when scouting ends
        self._cols = np.zeros(0, dtype=int)
        self._mu = self._sd = np.zeros(0)
        self._proj = np.zeros((0, 0))
        self.n_features_used = 0
        if self.contexts is not None:
            if self.observation_space is not None and self.contexts.shape[1:] != self.observation_space.shape:
                raise ArgumentError(f"contexts must hold observations of shape {self.observation_space.shape}, "
                                    f"got shape {self.contexts.shape[1:]}")
            for o in self.contexts:
                self._seen.setdefault(_key(o), o.copy())
            self._scouted = [o.copy() for o in self.contexts]
            self._start_search()

    @property
    def batch_size(self) -> int:
        return 1

    @property
    def n_components_used(self) -> int:
        """p, the components the map uses (0 before the search starts or with a single task)."""
        return int(self._proj.shape[1])

    def _z(self, obs: np.ndarray) -> np.ndarray:
        """(p,) whitened component coordinates of one observation."""
        obs = np.asarray(obs, dtype=float).reshape(-1)
        return ((obs[self._cols] - self._mu) / self._sd) @ self._proj

    def _fit_transform(self) -> None:
        """Feature columns, standardisation and whitened principal axes from the distinct scouted tasks."""
        F = np.array(list({_key(o): o for o in self._scouted}.values()), dtype=float)  # (K, k), each task once
        spread = F.max(axis=0) - F.min(axis=0)
        self._cols = np.flatnonzero(spread > _MIN_SPREAD)
        self.n_features_used = int(self._cols.size)
        if self._cols.size == 0:
            self._mu = self._sd = np.zeros(0)
            self._proj = np.zeros((0, 0))
            return
        S = F[:, self._cols]
        self._mu, self._sd = S.mean(axis=0), S.std(axis=0)
        S = (S - self._mu) / self._sd
        _, sv, vt = np.linalg.svd(S, full_matrices=False)
        var = sv**2 / len(F)  # variance of each component over the tasks
        keep = np.flatnonzero(var > _MIN_VARIANCE_SHARE * var.sum())
        if self.n_components is not None:
            keep = keep[: self.n_components]
        self._proj = vt[keep].T / np.sqrt(var[keep])  # (k_used, p): unit variance per component

    def _start_search(self) -> None:
        self._fit_transform()
        d, p = self.dim, self.n_components_used
        n = d * (1 + p)
        self._popsize = self._popsize_opt or int(4 + 3 * np.log(n))
        gen = self._rng()
        opts = {
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            **self.cma_options,
            "popsize": self._popsize,
            "seed": np.nan,  # leave numpy.random alone: samples come from randn below
            "randn": lambda *shape: gen.standard_normal(shape),
        }
        theta0 = np.concatenate([self._x0, np.zeros(d * p)])
        self.es = self._cma.CMAEvolutionStrategy(theta0.tolist(), self.sigma0, opts)

    def _policy(self, theta: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The unclipped action (d,) of parameters ``theta`` for ``obs``."""
        d, p = self.dim, self.n_components_used
        b, W = theta[:d], theta[d:].reshape(d, p)
        return b + W @ self._z(obs) if p else b.copy()

    # -- the contract -----------------------------------------------------------------------------
    def _obs_rows(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        if obs is None:
            if self._default_obs is None:
                raise ArgumentError("agent 'ccmaes' needs the trials' observations: ask(n, obs)")
            return [self._default_obs.copy() for _ in range(n)]
        return [np.asarray(o, dtype=float).reshape(-1) for o in np.asarray(obs)]

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        out = []
        low, high = self._bounds()
        for o in self._obs_rows(n, obs):
            key = _key(o)
            self._seen.setdefault(key, o)
            if self.es is None:
                if len(self._asked) + len(self._scouted) >= self.scout_trials:
                    raise StateError("agent 'ccmaes': tell the scouting trials before asking more")
                self._asked.append((-1, o))
                out.append(self._x0.copy())
                continue
            if not self._generation:
                self._new_generation()
            if self._covered(pending=True) or self._n_asked >= self._max_trials():
                raise StateError("agent 'ccmaes': tell this generation's trials before asking more")
            i = min(range(self._popsize), key=lambda c: (self._assigned[c].get(key, 0),
                                                          sum(self._assigned[c].values()), c))
            self._assigned[i][key] = self._assigned[i].get(key, 0) + 1
            self._asked.append((i, o))
            self._n_asked += 1
            out.append(np.clip(self._policy(self._generation[i], o), low, high))
        return out

    def _new_generation(self) -> None:
        self._generation = [np.asarray(x, dtype=float) for x in self.es.ask()]
        self._tasks = list(self._seen)
        self._assigned = [{} for _ in self._generation]
        self._results = [[] for _ in self._generation]
        self._n_asked = 0

    def _max_trials(self) -> int:
        return _MAX_TRIALS_FACTOR * self._popsize * len(self._tasks)

    def _covered(self, *, pending: bool) -> bool:
        """Every candidate has walked (``pending``: been asked for) every task of the generation."""
        if pending:
            return all(c.get(k, 0) > 0 for c in self._assigned for k in self._tasks)
        return all({k for k, _, _ in res} >= set(self._tasks) for res in self._results)

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        low, high = self._bounds()
        for r in rewards:
            i, o = self._asked.pop(0)
            if i < 0:
                self._scouted.append(o)
                if len(self._scouted) == self.scout_trials:
                    self._start_search()
                continue
            raw = self._policy(self._generation[i], o)
            clipped = float(np.linalg.norm(raw - np.clip(raw, low, high)))
            self._results[i].append((_key(o), float(r), clipped))
            if not self._asked and (self._covered(pending=False) or self._n_asked >= self._max_trials()):
                self._end_generation()

    def _end_generation(self) -> None:
        """Score the candidates against the generation's per-task mean rewards; tell pycma."""
        by_task: dict[bytes, list[float]] = {}
        for res in self._results:
            for k, r, _ in res:
                by_task.setdefault(k, []).append(r)
        base = {k: float(np.mean(v)) for k, v in by_task.items()}
        fitness = []
        tasks = frozenset(self._tasks)
        if self._best is not None and self._best[2] != tasks:
            self._best = None  # more tasks: earlier scores are not comparable
        for theta, res in zip(self._generation, self._results):
            per_task: dict[bytes, list[float]] = {}
            for k, r, _ in res:
                per_task.setdefault(k, []).append(r)
            gain = float(np.mean([np.mean(v) - base[k] for k, v in per_task.items()])) if per_task else 0.0
            clipped = float(np.mean([c for _, _, c in res])) if res else 0.0
            fitness.append(-gain + _OUTSIDE_SLOPE * clipped)
            if tasks <= set(per_task):
                score = float(np.mean([np.mean(per_task[k]) for k in self._tasks]))
                if self._best is None or score > self._best[0]:
                    self._best = (score, theta.copy(), tasks)
        self.es.tell([x.tolist() for x in self._generation], fitness)
        self._generation, self._assigned, self._results = [], [], []
        self.n_generations += 1

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.action_space.low.astype(float), self.action_space.high.astype(float)

    @property
    def theta(self) -> np.ndarray:
        """The search's current mean ``[b, W.ravel()]`` (d (1 + p),); ``[x0]`` before the search."""
        self._check_setup()
        if self.es is None:
            return self._x0.copy()
        return np.asarray(self.es.result.xfavorite, dtype=float)

    def _recommend(self) -> np.ndarray:
        if self._default_obs is None:
            raise ArgumentError("agent 'ccmaes' recommends for a task: recommend(obs)")
        return self._recommend_for(self._default_obs)

    def _recommend_for(self, obs: np.ndarray) -> np.ndarray:
        """The best (or the mean) policy's action for the task observed as ``obs`` (``x0`` before the search)."""
        if self.es is None:
            return self._x0.copy()
        if self._recommend_mode == "best" and self._best is not None:
            return np.clip(self._policy(self._best[1], obs), *self._bounds())
        return np.clip(self._policy(self.theta, obs), *self._bounds())
