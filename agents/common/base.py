"""The agent contract: an ask/tell optimiser over the env's action box [-1, 1]^d.

The caller owns the loop (pycma / scikit-optimize / Optuna / Nevergrad style)::

    agent.setup(env.action_space, env.observation_space, seed=0, budget=40)
    while ...:
        actions = agent.ask(n)                      # list of n (d,) arrays in the action box
        rewards, infos = evaluate(actions)          # higher is better; -1 is the passive gait
        agent.tell(actions, rewards, infos)
    agent.recommend()                               # (d,) the agent's best guess
    agent.recommend(obs)                            # a contextual agent's guess for another task (k,)

:func:`~agents.common.runner.run` is that loop with timing, history and error handling. A plugin fills in
``_setup``, ``_ask``, ``_tell`` and ``_recommend``; the public methods check the contract.
"""

from __future__ import annotations

import math
import sys
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from threadpoolctl import ThreadpoolController

from exo_gym.errors import AgentError, ArgumentError, MissingDependencyError, StateError
from exo_gym.validation import integer

if sys.version_info >= (3, 11):
    from typing import Self
else:  # pragma: no cover - Python 3.10
    from typing_extensions import Self

__all__ = ["Agent", "MissingDependencyError"]

#: Largest ``batch_size`` (actions per ``ask``) and CMA-ES ``popsize`` an agent accepts: a
#: generation or batch is held in memory and evaluated before the next, and a benchmark budget
#: is hundreds of trials, so more than this is a typo (``10**9`` would allocate 8 d GB).
MAX_BATCH = 10_000
#: Largest CMA-ES ``sigma0`` in action units: the action box [-1, 1] is 2 wide, so a larger
#: initial step only samples the box's bounds.
MAX_SIGMA0 = 2.0


def require(module: str, agent: str, pip: str) -> Any:
    """Import ``module`` or raise :class:`~exo_gym.errors.MissingDependencyError` naming the agent and the pip line."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(f"agent {agent!r} needs {module!r}: pip install {pip}") from exc


class Agent(ABC):
    """An optimiser of the one-step episode's action, behind ask/tell.

    :param seed: seed of every random source of the agent (overridden by ``setup(seed=...)``)
    :param budget: planned number of trials (overridden by ``setup(budget=...)``); some agents
        size themselves from it, none stops at it (the runner does)

    Subclasses set ``name`` (their entry-point name, see :mod:`agents.common.registry`), ``version``
    (of the plugin, for provenance) and ``library`` (the module whose ``__version__`` is recorded).
    """

    name: ClassVar[str] = "agent"
    version: ClassVar[str] = "1"
    library: ClassVar[str | None] = None
    #: True for agents that map the observation to an action (``ask(n, obs)``, ``recommend(obs)``).
    contextual: ClassVar[bool] = False
    #: BLAS/OpenMP/torch threads inside ``setup``, ``ask``, ``tell`` and ``recommend`` (see
    #: :class:`limit_threads`); None leaves the libraries' defaults. An instance may override it.
    threads: int | None = 1

    def __init__(self, *, seed: int | None = None, budget: int | None = None) -> None:
        self.seed = None if seed is None else integer("seed", seed, low=0)
        self.budget = None if budget is None else integer("budget", budget, low=1)
        self.action_space: gym.spaces.Box | None = None
        self.observation_space: gym.spaces.Space | None = None
        self.observation: np.ndarray | None = None
        #: Set by ``_tell``: the last told trial's converged gait should become the warm start
        #: of the following trials (Algorithms 1 and 2 of the paper); the runner passes it to the env.
        self.warm_start_commit = False
        #: The evaluation time [s] this agent wants for its next trial (adaptive sampling), or None for the
        #: env's; the runner passes it to an :class:`exo_gym.protocols.ExperimentEnv` with a timed measurement.
        self.next_evaluation_time: float | None = None
        self._pending: list[np.ndarray] = []
        self.n_told = 0

    # -- the contract -----------------------------------------------------------------------------
    @property
    def dim(self) -> int:
        """d, the number of shaping parameters."""
        self._check_setup()
        return int(self.action_space.shape[0])

    @property
    def batch_size(self) -> int:
        """The number of actions this agent prefers per ``ask`` (the population size for CMA-ES)."""
        return 1

    @property
    def options(self) -> dict[str, Any]:
        """The agent's settings, for provenance (override to add them)."""
        return {}

    def setup(
        self,
        action_space: gym.spaces.Box,
        observation_space: gym.spaces.Space | None = None,
        *,
        observation: np.ndarray | None = None,
        seed: int | None = None,
        budget: int | None = None,
        batch_size: int | None = None,
    ) -> Agent:
        """Bind the agent to a task and start a fresh optimisation (any earlier state is dropped).

        :param action_space: float Box (d,) with finite bounds (the env's is [-1, 1]^d)
        :param observation_space: the env's observation space (RL agents need it)
        :param observation: the task's observation (k,), for RL agents' ``ask`` and ``recommend``
        :param seed: overrides the constructor's seed
        :param budget: overrides the constructor's budget
        :param batch_size: the batch size the caller will ask for (a vector env's ``num_envs``), or None
        """
        if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
            raise ArgumentError(f"agent {self.name!r} needs a 1-D Box action space, got {action_space!r}")
        if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
            raise ArgumentError(f"agent {self.name!r} needs finite action bounds, got {action_space!r}")
        if seed is not None:
            self.seed = integer("seed", seed, low=0)
        if budget is not None:
            self.budget = integer("budget", budget, low=1)
        if batch_size is not None:
            batch_size = integer("batch_size", batch_size, low=1)
        self.action_space = action_space
        self.observation_space = observation_space
        self.observation = None if observation is None else np.asarray(observation)
        self.warm_start_commit = False
        self.next_evaluation_time = None
        self._pending = []
        self.n_told = 0
        with limit_threads(self.threads):
            self._setup(batch_size)
        return self

    def ask(self, n: int | None = None, obs: np.ndarray | None = None) -> list[np.ndarray]:
        """The next ``n`` actions to evaluate (default :attr:`batch_size`).

        :param n: number of actions
        :param obs: (n, k) observations of the trials they are for (RL agents), default the task's
        :return: n float64 arrays (d,) inside the action box
        """
        self._check_setup()
        n = self.batch_size if n is None else integer("n", n, low=1)
        if obs is not None:
            obs = np.asarray(obs)
            if obs.shape[0] != n:
                raise ArgumentError(f"ask({n}) got observations of shape {obs.shape}; expected ({n}, ...)")
        with limit_threads(self.threads):
            actions = self._ask(n, obs)
        low, high = self.action_space.low.astype(float), self.action_space.high.astype(float)
        if len(actions) != n:
            raise AgentError(f"agent {self.name!r} returned {len(actions)} actions for ask({n})")
        out = []
        for a in actions:
            a = np.asarray(a, dtype=float).reshape(-1)
            if a.shape != (self.dim,) or not np.all(np.isfinite(a)):
                raise AgentError(f"agent {self.name!r} asked a non-finite or mis-shaped action {a!r}")
            out.append(np.clip(a, low, high))
        self._pending.extend(x.copy() for x in out)
        return out

    def tell(
        self,
        actions: Sequence[np.ndarray],
        rewards: Sequence[float],
        infos: Sequence[Mapping[str, Any]] | None = None,
    ) -> None:
        """Report the rewards of asked actions, oldest first (a prefix of the pending asks).

        :param actions: the asked actions, in the order they were asked
        :param rewards: their finite rewards (higher is better)
        :param infos: their env infos (``feasible`` is read; default all feasible)
        """
        self._check_setup()
        actions = [np.asarray(a, dtype=float).reshape(-1) for a in actions]
        rewards = [float(r) for r in rewards]
        infos = [{} for _ in actions] if infos is None else [dict(i) for i in infos]
        if not (len(actions) == len(rewards) == len(infos)):
            raise ArgumentError(
                f"tell got {len(actions)} actions, {len(rewards)} rewards and {len(infos)} infos; they must match"
            )
        if len(actions) > len(self._pending):
            raise ArgumentError(f"tell got {len(actions)} results but only {len(self._pending)} actions are pending")
        for k, (a, p) in enumerate(zip(actions, self._pending)):
            if a.shape != p.shape or not np.allclose(a, p, rtol=0.0, atol=1e-6):
                raise ArgumentError(f"tell: action {k} is not the pending asked action (tell in ask order)")
        for k, r in enumerate(rewards):
            if not math.isfinite(r):
                raise ArgumentError(f"tell: reward {k} is {r}; rewards must be finite (graded penalties)")
        told = self._pending[: len(actions)]
        del self._pending[: len(actions)]
        self.warm_start_commit = False
        with limit_threads(self.threads):
            self._tell(told, rewards, infos)
        self.n_told += len(told)

    def recommend(self, obs: np.ndarray | None = None) -> np.ndarray:
        """The agent's best guess of the optimal action, (d,) float64 inside the box.

        :param obs: (k,) the observation of the task to recommend for (a contextual agent maps it to
            an action; any other agent's one recommendation serves every task); default the task's
        """
        self._check_setup()
        with limit_threads(self.threads):
            if obs is None:
                a = self._recommend()
            else:
                obs = np.asarray(obs, dtype=float).reshape(-1)
                if not np.all(np.isfinite(obs)):
                    raise ArgumentError(f"recommend: obs must be finite, got {obs.tolist()}")
                a = self._recommend_for(obs)
            a = np.asarray(a, dtype=float).reshape(-1)
        return np.clip(a, self.action_space.low, self.action_space.high)

    def provenance(self) -> dict[str, Any]:
        """Name, plugin version, library and its version, seed and options: enough to redo a run."""
        lib_version = None
        if self.library is not None:
            import importlib

            try:
                lib_version = getattr(importlib.import_module(self.library), "__version__", None)
            except ImportError:
                pass
        return {
            "agent": self.name,
            "agent_version": self.version,
            "library": self.library,
            "library_version": lib_version,
            "seed": self.seed,
            "budget": self.budget,
            "options": self.options,
        }

    # -- for plugins ------------------------------------------------------------------------------
    @abstractmethod
    def _setup(self, batch_size: int | None) -> None:
        """Create the optimiser for ``self.action_space``, seeded by ``self.seed``."""

    @abstractmethod
    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        """n actions (d,)."""

    @abstractmethod
    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        """Learn from evaluated actions (the oldest pending ones)."""

    @abstractmethod
    def _recommend(self) -> np.ndarray:
        """The best guess (d,)."""

    def _recommend_for(self, obs: np.ndarray) -> np.ndarray:
        """The best guess (d,) for a task observed as ``obs`` (k,); contextual agents override it."""
        return self._recommend()

    def _check_setup(self) -> None:
        if self.action_space is None:
            raise StateError(f"agent {self.name!r} is not set up: call setup(action_space, ...) or agents.run")

    def _rng(self, stream: int = 0) -> np.random.Generator:
        """A numpy Generator from ``self.seed`` (None: fresh entropy); ``stream`` separates uses."""
        return np.random.default_rng(None if self.seed is None else [self.seed, stream])

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"{type(self).__name__}(seed={self.seed!r}, budget={self.budget!r}{', ' if opts else ''}{opts})"


def feasible_of(info: Mapping[str, Any]) -> bool:
    """The env's ``info["feasible"]`` (True when absent)."""
    return bool(info.get("feasible", True))


_controller: tuple[int, ThreadpoolController] | None = None


def _threadpools() -> ThreadpoolController:
    """threadpoolctl's controller of the loaded BLAS/OpenMP libraries, rescanned only when a module was imported
    since (building one scans every loaded shared library: about 3 ms; a native library arrives with a module)."""
    global _controller
    if _controller is None or _controller[0] != len(sys.modules):
        _controller = (len(sys.modules), ThreadpoolController())
    return _controller[1]


class limit_threads:
    """Context manager: at most ``n`` BLAS/OpenMP threads (threadpoolctl) and torch threads inside.

    The optimisers' matrices are small, so one thread is fastest and leaves the cores to the
    simulator (on the project's 2-core machine skopt's GP step was 4-7x slower with the default
    thread count while trials ran beside it). ``n=None`` changes nothing. The libraries' controller
    is cached (``_threadpools``), so entering costs microseconds, not a rescan.
    """

    def __init__(self, n: int | None) -> None:
        self.n = n
        self._ctx: Any = None
        self._torch_threads: int | None = None

    def __enter__(self) -> Self:
        if self.n is None:
            return self
        self._ctx = _threadpools().limit(limits=self.n)
        torch = sys.modules.get("torch")
        if torch is not None:
            self._torch_threads = torch.get_num_threads()
            torch.set_num_threads(self.n)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._ctx is not None:
            self._ctx.restore_original_limits()
        if self._torch_threads is not None:
            sys.modules["torch"].set_num_threads(self._torch_threads)
