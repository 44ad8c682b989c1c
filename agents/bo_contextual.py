"""``cbo``: contextual Bayesian optimisation with BoTorch (a GP over action x task features).

Why BoTorch: maintained (Meta), built on the torch already installed (``pip install botorch`` pulls
gpytorch and linear_operator but no other torch), and its ``optimize_acqf`` fixes input columns
(``fixed_features``), which is exactly "optimise the acquisition over the parameters with the task
fixed". The GP is ``SingleTaskGP`` on ``(action, context)`` with standardised rewards; the acquisition
is UCB (contextual GP-UCB, Krause & Ong 2011): unlike expected improvement it needs no incumbent per
context, so it is defined for a task never seen.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from exo_gym.errors import ArgumentError
from exo_gym.validation import boolean, integer, positive, real

from .common.base import Agent, feasible_of, require


class ContextualBO(Agent):
    """GP-UCB over ``[action (d,), context (k,)]``; ``ask(n, obs)`` optimises the action for each obs.

    Context features are scaled to [0, 1] by the range seen in the told observations; features that
    never varied are dropped (nothing can be learnt about them), so a held-out task that differs only
    in such a feature gets the same recommendation.

    :param seed: seed of the initial Sobol points and of torch inside ask/recommend
    :param budget: planned trials (unused: the runner stops)
    :param n_initial_points: trials by scrambled Sobol before the GP is used
    :param beta: UCB's exploration weight (mean + sqrt(beta) sd)
    :param reward_floor: rewards below it are told as it (infeasible penalties would dominate the GP); < 0
        (the env's rewards are <= 0, -1 the passive gait: a floor >= 0 would tell every trial as the floor)
    :param num_restarts: L-BFGS restarts of the acquisition optimisation
    :param raw_samples: random points that seed the restarts
    :param refit_growth: the GP's hyperparameters are fitted (marginal likelihood, L-BFGS) when the told
        trials have grown by this fraction since the last fit (at least one trial); in between the GP is
        conditioned on the new trials with the last fitted hyperparameters. 0: fitted at every step;
        0.2: about ``log(n / n0) / log 1.2`` fits over a run, every step early, rarely late. A context
        range that grew (a task told for the first time widens the scaled inputs) always refits too, but
        the growth is counted from the last fit made for growth: a widening while the tasks are first seen
        does not push the growth fits later, where each costs the cube of the trials told (version 2;
        version 1 counted from any fit, so a widening at n trials moved a fit to 6 n at growth 5).
    :param fit_from_last: start each hyperparameter fit from the last fitted values (False: from
        gpytorch's defaults); L-BFGS then ends at about the same optimum in fewer iterations
    :param update_every: the GP takes in the told trials once at least this many are new (and the
        hyperparameter schedule above is checked then); the asks in between share one posterior, so
        ``update_every`` asks are one batch of candidates, one per asked task (the transfer track's
        ``full`` preset: about one per training task). 1: after every trial. ``recommend`` always uses
        every told trial.
    """

    name = "cbo"
    version = "2"
    library = "botorch"
    contextual = True

    def __init__(
        self,
        *,
        seed: int | None = None,
        budget: int | None = None,
        n_initial_points: int = 10,
        beta: float = 2.0,
        reward_floor: float = -1.5,
        num_restarts: int = 2,
        raw_samples: int = 64,
        refit_growth: float = 0.0,
        fit_from_last: bool = False,
        update_every: int = 1,
    ) -> None:
        super().__init__(seed=seed, budget=budget)
        require("botorch", self.name, "botorch (after torch==2.13.0)")
        self.n_initial_points = integer("n_initial_points", n_initial_points, low=1)
        self.beta = positive("beta", beta, zero=True)
        self.reward_floor = real("reward_floor", reward_floor, high=0.0, high_open=True)
        self.num_restarts = integer("num_restarts", num_restarts, low=1)
        self.raw_samples = integer("raw_samples", raw_samples, low=1)
        self.refit_growth = positive("refit_growth", refit_growth, zero=True)
        self.fit_from_last = boolean("fit_from_last", fit_from_last)
        self.update_every = integer("update_every", update_every, low=1)

    @property
    def options(self) -> dict[str, Any]:
        return {"n_initial_points": self.n_initial_points, "beta": self.beta, "reward_floor": self.reward_floor,
                "num_restarts": self.num_restarts, "raw_samples": self.raw_samples, "refit_growth": self.refit_growth,
                "fit_from_last": self.fit_from_last, "update_every": self.update_every}

    def _setup(self, batch_size: int | None) -> None:
        from scipy.stats import qmc

        if self.observation is None and self.observation_space is None:
            raise ArgumentError("agent 'cbo' needs the observation space or the task's observation")
        self._sobol = qmc.Sobol(self.dim, scramble=True, seed=self._rng())
        self._default_obs = None if self.observation is None else np.asarray(self.observation, dtype=float).reshape(-1)
        self._asked_obs: list[np.ndarray] = []
        self._X: list[np.ndarray] = []
        self._C: list[np.ndarray] = []
        self._y: list[float] = []
        self._model: Any = None
        self._n_fitted = -1  # trials the model holds
        self._n_hyper = -1  # trials at the last growth fit of its hyperparameters (see refit_growth)
        self.n_hyperparameter_fits = 0

    # -- the GP -------------------------------------------------------------------------------------
    def _context(self, obs: np.ndarray) -> np.ndarray:
        """Scaled context (the varying features only) of one observation."""
        return (np.asarray(obs, dtype=float)[self._cols] - self._lo) / self._span

    def _fit(self, *, every_trial: bool = False) -> Any:
        """The GP on the told trials: the current one while fewer than ``update_every`` are new (``every_trial``:
        while none is)."""
        if self._model is not None and len(self._y) - self._n_fitted < (1 if every_trial else self.update_every):
            return self._model
        import torch
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskGP
        from botorch.models.transforms import Standardize
        from gpytorch.mlls import ExactMarginalLogLikelihood

        C = np.array(self._C)
        span = C.max(axis=0) - C.min(axis=0)
        cols = np.flatnonzero(span > 1e-9)
        lo, span = C.min(axis=0)[cols], span[cols]
        grown = self._model is None or len(self._y) >= self._n_hyper * (1.0 + self.refit_growth)
        refit = grown or not (np.array_equal(cols, self._cols) and np.array_equal(lo, self._lo)
                              and np.array_equal(span, self._span))
        self._cols, self._lo, self._span = cols, lo, span
        low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
        X = (np.array(self._X) - low) / (high - low)
        Z = np.hstack([X, np.array([self._context(c) for c in self._C]).reshape(len(X), -1)])
        y = np.maximum(np.array(self._y), self.reward_floor)[:, None]
        torch.manual_seed(0 if self.seed is None else self.seed)
        gp = SingleTaskGP(torch.tensor(Z, dtype=torch.float64), torch.tensor(y, dtype=torch.float64),
                          outcome_transform=Standardize(m=1))
        same_inputs = self._model is not None and self._model.train_inputs[0].shape[-1] == Z.shape[1]
        if same_inputs and (self.fit_from_last or not refit):
            # the last fitted hyperparameters (the outcome scaling is the new data's); a new context column refits
            for part in ("likelihood", "mean_module", "covar_module"):
                getattr(gp, part).load_state_dict(getattr(self._model, part).state_dict())
        if refit:
            fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
            if grown:  # the growth schedule counts from growth fits only (see refit_growth)
                self._n_hyper = len(self._y)
            self.n_hyperparameter_fits += 1
        else:
            gp.eval()
        self._model, self._n_fitted = gp, len(self._y)
        return gp

    def _best_action(self, obs: np.ndarray, acquisition: str) -> np.ndarray:
        import torch
        from botorch.acquisition import PosteriorMean, UpperConfidenceBound
        from botorch.optim import optimize_acqf

        gp = self._fit(every_trial=acquisition == "mean")
        d, c = self.dim, self._context(obs)
        acq = UpperConfidenceBound(gp, beta=self.beta) if acquisition == "ucb" else PosteriorMean(gp)
        bounds = torch.zeros(2, d + len(c), dtype=torch.float64)
        bounds[1] = 1.0
        torch.manual_seed((0 if self.seed is None else self.seed) + len(self._y))
        x, _ = optimize_acqf(acq, bounds=bounds, q=1, num_restarts=self.num_restarts, raw_samples=self.raw_samples,
                             fixed_features={d + i: float(v) for i, v in enumerate(c)})
        u = x.detach().numpy().reshape(-1)[:d]
        low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
        return low + np.clip(u, 0.0, 1.0) * (high - low)

    # -- the contract -------------------------------------------------------------------------------
    def _obs_rows(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        if obs is None:
            if self._default_obs is None:
                raise ArgumentError("agent 'cbo' needs the trials' observations: ask(n, obs)")
            return [self._default_obs.copy() for _ in range(n)]
        return [np.asarray(o, dtype=float).reshape(-1) for o in np.asarray(obs)]

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        rows = self._obs_rows(n, obs)
        out = []
        low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
        for o in rows:
            if len(self._y) + len(self._asked_obs) < self.n_initial_points or len(self._y) < 2:
                a = low + self._sobol.random(1)[0] * (high - low)
            else:
                a = self._best_action(o, "ucb")
            self._asked_obs.append(o)
            out.append(a)
        return out

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        for a, r, info in zip(actions, rewards, infos):
            self._X.append(np.asarray(a, dtype=float))
            self._C.append(self._asked_obs.pop(0))
            self._y.append(float(r) if feasible_of(info) else min(float(r), self.reward_floor))

    def _recommend(self) -> np.ndarray:
        if self._default_obs is None:
            raise ArgumentError("agent 'cbo' recommends for a task: recommend(obs)")
        return self._recommend_for(self._default_obs)

    def _recommend_for(self, obs: np.ndarray) -> np.ndarray:
        """The action of highest posterior mean for the task ``obs`` (the centre before any data)."""
        if len(self._y) < 2:
            low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
            return (low + high) / 2
        return self._best_action(obs, "mean")
