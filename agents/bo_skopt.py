"""``bo``: Gaussian-process Bayesian optimisation with scikit-optimize's ``Optimizer`` (ask/tell).

scikit-optimize is unmaintained (0.10.2, 2024). With the versions installed here (numpy 2.x,
scikit-learn 1.9) the path this agent uses works without warnings and is tested: ``Optimizer`` with
``base_estimator="GP"``, ``acq_func`` "gp_hedge" or "EI", ``acq_optimizer`` "lbfgs" or "sampling",
``initial_point_generator="random"``, ``ask(n_points, strategy="cl_min"|"cl_mean"|"cl_max")`` and
``tell``. Nothing else of the library (``gp_minimize``, ``BayesSearchCV``, plots, other estimators) is
used. Its GP is refitted on every tell (cubic in the number of points; ``ask(n)`` refits once per extra
point for the constant liar), so it gets slow in high dimension: see ``bo-optuna``. The GP is skopt's
own, with one addition that changes no proposal: it remembers its prediction on the candidate set,
which gp_hedge's three acquisitions would otherwise each compute again.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from exo_gym.errors import AgentError, ArgumentError
from exo_gym.validation import boolean, integer, real

from .common.base import MAX_BATCH, Agent, feasible_of, require
from .common.start_point import initial_point, x0_option

ACQ_FUNCS = ("gp_hedge", "EI")
ACQ_OPTIMIZERS = ("lbfgs", "sampling")
BATCH_STRATEGIES = ("cl_min", "cl_mean", "cl_max")


_MEMO_GP: type | None = None


def _memo_gp_class() -> type:
    """skopt's ``GaussianProcessRegressor``, remembering its last prediction on a many-row array.

    Each tell, skopt draws ``n_points`` candidates (10000) and evaluates every acquisition of the gp_hedge
    portfolio (EI, PI, LCB) on them; each asks the same fitted GP for the mean and std of the same array,
    and at 150 points that prediction takes ~0.6 s. The second and third get the first's result (a copy;
    kept only while the array is unchanged and the GP is not refitted), so the proposals are exactly
    skopt's. One-row predictions (the L-BFGS refinement) are not kept."""
    global _MEMO_GP
    if _MEMO_GP is None:
        from skopt.learning import GaussianProcessRegressor

        class MemoGaussianProcessRegressor(GaussianProcessRegressor):
            def fit(self, X: Any, y: Any) -> Any:
                self._memo = None
                return super().fit(X, y)

            def predict(self, X: Any, return_std: bool = False, return_cov: bool = False,
                        return_mean_grad: bool = False, return_std_grad: bool = False) -> Any:
                flags = (return_std, return_cov, return_mean_grad, return_std_grad)
                memo = getattr(self, "_memo", None)
                many = isinstance(X, np.ndarray) and X.ndim == 2 and X.shape[0] > 1
                if many and memo is not None and memo[1] == flags and memo[0].shape == X.shape \
                        and np.array_equal(memo[0], X):
                    return _copy_prediction(memo[2])
                out = super().predict(X, return_std=return_std, return_cov=return_cov,
                                      return_mean_grad=return_mean_grad, return_std_grad=return_std_grad)
                if many:
                    self._memo = (X.copy(), flags, _copy_prediction(out))
                return out

        _MEMO_GP = MemoGaussianProcessRegressor
    return _MEMO_GP


def _copy_prediction(out: Any) -> Any:
    return tuple(np.array(a, copy=True) for a in out) if isinstance(out, tuple) else np.array(out, copy=True)


class SkoptBO(Agent):
    """GP-BO (``skopt.Optimizer``) minimising ``-reward`` over [low, high]^d.

    Algorithm 2 (``algorithm2=True``, one point per ask, single env): after each trial, if it is
    feasible and the best so far (``y_n = f_min`` and the gait stable), the agent asks the env to make
    its gait the warm start of the following trials (``warm_start_commit``).

    :param seed: ``random_state`` of the optimiser (initial points, acquisition optimiser, GP restarts)
    :param budget: planned trials (unused)
    :param n_initial_points: random points before the GP is used
    :param acq_func: "gp_hedge" (portfolio of EI, PI, LCB) or "EI"
    :param acq_optimizer: "lbfgs" (skopt's default for a GP) or "sampling" (cheaper)
    :param batch_size: points per ``ask`` on a single env (constant-liar batches when > 1), in [1, ``MAX_BATCH``]
    :param batch_strategy: the constant liar, "cl_min", "cl_mean" or "cl_max"
    :param algorithm2: the paper's warm-start rule
    :param x0: (d,) the first point evaluated (Algorithm 2's ``f_min = f(X)``), default (None) the box
        centre (action 0, the passive gait); ``False`` skips it. It counts as one of the ``n_initial_points``.
    :param gp_restarts: restarts of the GP's hyperparameter fit (``GaussianProcessRegressor``'s
        ``n_restarts_optimizer``) on skopt's own GP kernel; None (default) is skopt's ``"GP"`` as it
        builds it (2 restarts), 0 fits once from the previous defaults (faster)
    :param gp_warm_start: start each tell's hyperparameter fit from the previous tell's fitted kernel
        (amplitude, length scales and noise) instead of skopt's initial ones; the fit's L-BFGS then
        converges in a few iterations (50x faster at 150 points in 24-D). Random restarts, if any, still
        search the whole box.
    :param options: extra ``skopt.Optimizer`` keyword arguments (``acq_func_kwargs``,
        ``acq_optimizer_kwargs`` such as ``{"n_points": 10000, "n_restarts_optimizer": 5}``, ``n_jobs``)
    :param reward_floor: rewards below it are told to the GP as the floor (None: as they are). The
        env's graded penalties for infeasible trials (-1.25 .. -5) span far more than the feasible
        rewards (about -1.1 .. -0.5); left as they are, they dominate the GP's fit and hide the
        small improvements near the passive gait. < 0: the env's rewards are <= 0, so a floor >= 0 would
        tell every trial as the floor.
    """

    name = "bo"
    version = "2"  # 2: ask() for one point (1 asked ask(1): a refitted copy), the memo GP
    library = "skopt"

    def __init__(
        self,
        *,
        seed: int | None = None,
        budget: int | None = None,
        n_initial_points: int = 10,
        acq_func: str = "gp_hedge",
        acq_optimizer: str = "lbfgs",
        batch_size: int = 1,
        batch_strategy: str = "cl_min",
        algorithm2: bool = False,
        x0: np.ndarray | bool | None = None,
        gp_restarts: int | None = None,
        gp_warm_start: bool = False,
        options: dict[str, Any] | None = None,
        reward_floor: float | None = -1.5,
    ) -> None:
        super().__init__(seed=seed, budget=budget)
        self._skopt = require("skopt", self.name, "scikit-optimize")
        self.reward_floor = None if reward_floor is None else real("reward_floor", reward_floor, high=0.0, high_open=True)
        n_initial_points = integer("n_initial_points", n_initial_points, low=1)
        if acq_func not in ACQ_FUNCS:
            raise ArgumentError(f"acq_func must be one of {ACQ_FUNCS} (the tested ones), got {acq_func!r}")
        if acq_optimizer not in ACQ_OPTIMIZERS:
            raise ArgumentError(f"acq_optimizer must be one of {ACQ_OPTIMIZERS}, got {acq_optimizer!r}")
        batch_size = integer("batch_size", batch_size, low=1, high=MAX_BATCH)
        if batch_strategy not in BATCH_STRATEGIES:
            raise ArgumentError(f"batch_strategy must be one of {BATCH_STRATEGIES}, got {batch_strategy!r}")
        if algorithm2 and batch_size != 1:
            raise ArgumentError("bo algorithm2 evaluates one point at a time: batch_size must be 1")
        allowed = {"acq_func_kwargs", "acq_optimizer_kwargs", "n_jobs"}
        if set(options or {}) - allowed:
            raise ArgumentError(f"options may only hold {sorted(allowed)}, got {sorted(options)}")
        self.gp_restarts = None if gp_restarts is None else integer("gp_restarts", gp_restarts, low=0)
        if not isinstance(gp_warm_start, (bool, np.bool_)):
            raise ArgumentError(f"gp_warm_start must be True or False, got {gp_warm_start!r}")
        self.gp_warm_start = bool(gp_warm_start)
        self.n_initial_points = n_initial_points
        self.acq_func = acq_func
        self.acq_optimizer = acq_optimizer
        self._batch_size = batch_size
        self.batch_strategy = batch_strategy
        self.algorithm2 = boolean("algorithm2", algorithm2)
        self.skopt_options = dict(options or {})
        self.x0 = x0_option(x0)
        self.optimizer: Any = None

    @property
    def batch_size(self) -> int:
        return self._batch_size

    @property
    def options(self) -> dict[str, Any]:
        return {
            "n_initial_points": self.n_initial_points,
            "acq_func": self.acq_func,
            "acq_optimizer": self.acq_optimizer,
            "batch_size": self._batch_size,
            "batch_strategy": self.batch_strategy,
            "algorithm2": self.algorithm2,
            "gp_restarts": self.gp_restarts,
            "gp_warm_start": self.gp_warm_start,
            "x0": self.x0 if isinstance(self.x0, bool) else self.x0.tolist(),
            "options": self.skopt_options,
            "reward_floor": self.reward_floor,
        }

    def _setup(self, batch_size: int | None) -> None:
        if self.algorithm2 and batch_size not in (None, 1):
            raise ArgumentError("bo algorithm2 evaluates one point at a time: use a single env")
        low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
        dimensions = [(float(lo), float(hi)) for lo, hi in zip(low, high)]
        estimator: Any = "GP"
        if self.gp_restarts is not None:  # skopt's GP (kernel, noise, normalize_y) with other restarts
            from skopt.utils import cook_estimator

            estimator = cook_estimator("GP", space=dimensions, random_state=self.seed,
                                       n_restarts_optimizer=self.gp_restarts)
        self.optimizer = self._skopt.Optimizer(
            dimensions=dimensions,
            base_estimator=estimator,
            acq_func=self.acq_func,
            acq_optimizer=self.acq_optimizer,
            n_initial_points=self.n_initial_points,
            initial_point_generator="random",
            random_state=self.seed,
            **self.skopt_options,
        )
        # the same GP, remembering its prediction on the candidate set (swapped in after construction, so
        # skopt draws the GP's random_state from its own generator exactly as for "GP")
        gp = self.optimizer.base_estimator_
        self.optimizer.base_estimator_ = _memo_gp_class()(**gp.get_params(deep=False))
        self._first = initial_point(self.x0, low, high)
        self._best: tuple[float, np.ndarray] | None = None
        self.tell_times: list[float] = []

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        if self._first is not None:
            first, self._first = self._first, None
            return [first] + (self._ask(n - 1, obs) if n > 1 else [])
        with warnings.catch_warnings():
            # skopt warns when it proposes a point it has already evaluated (a converged GP): harmless.
            warnings.filterwarnings("ignore", message="The objective has been evaluated at point")
            # ask() for one point: skopt's ask(1) would refit a copy of the GP and tell it a lie, twice
            # the work of the tell, and propose from the copy's random stream
            xs = [self.optimizer.ask()] if n == 1 else self.optimizer.ask(n, strategy=self.batch_strategy)
        return [np.asarray(x, dtype=float) for x in xs]

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        import time

        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="The objective has been evaluated at point")
            told = rewards if self.reward_floor is None else [max(r, self.reward_floor) for r in rewards]
            self.optimizer.tell([a.tolist() for a in actions], [-r for r in told])
            if self.gp_warm_start and self.optimizer.models:
                self._warm_start_from(self.optimizer.models[-1])
        self.tell_times.append(time.perf_counter() - t0)
        new_best = False
        for a, r, info in zip(actions, rewards, infos):
            if feasible_of(info) and (self._best is None or r > self._best[0]):
                self._best = (r, a.copy())
                new_best = True
        self.warm_start_commit = self.algorithm2 and new_best

    def _warm_start_from(self, model: Any) -> None:
        """Make the fitted kernel of ``model`` (with its noise level) the next fit's starting point.

        skopt's GP fits ``kernel + WhiteKernel`` and then zeroes the white noise in ``kernel_`` (keeping
        it as ``noise_``) for prediction; the start point puts the fitted noise back."""
        # skopt's own kernel classes: its GP recognises only its Sum and WhiteKernel as the noise term
        from skopt.learning.gaussian_process.kernels import Sum, WhiteKernel

        fitted = model.kernel_
        if not (isinstance(fitted, Sum) and isinstance(fitted.k2, WhiteKernel) and model.noise_ is not None):
            raise AgentError(f"gp_warm_start expects skopt's GP kernel (k + WhiteKernel), got {type(fitted)}")
        start = Sum(fitted.k1.clone_with_theta(fitted.k1.theta),
                    WhiteKernel(noise_level=float(model.noise_), noise_level_bounds=fitted.k2.noise_level_bounds))
        self.optimizer.base_estimator_.set_params(kernel=start)

    def _recommend(self) -> np.ndarray:
        if self._best is None:
            return (self.action_space.low.astype(float) + self.action_space.high.astype(float)) / 2
        return self._best[1]
