"""``ppo``, ``sac``, ``td3``: stable-baselines3 on the one-step env, driven by ask/tell.

How RL fits ask/tell: the agent owns an SB3 model but never calls ``learn()``. ``ask`` samples
actions from the current policy (SB3's own exploration: PPO's Gaussian, SAC's squashed Gaussian,
TD3's deterministic actor plus Gaussian action noise, and uniform actions during
``learning_starts``); ``tell`` puts each trial into SB3's rollout buffer (PPO) or replay buffer
(SAC, TD3) as a terminal transition and calls the algorithm's own ``train()`` when SB3 would (PPO:
when the rollout is full; SAC/TD3: every ``train_freq`` trials after ``learning_starts``). So
:func:`~agents.common.runner.run` stays the driver, each trial is one episode, the history has the same shape as
every other agent's, and interrupting or failing leaves no thread behind. ``recommend()`` is the
policy's deterministic action for the task's observation; ``recommend(obs)`` for another task's.

One-step episodes make RL a contextual bandit: every transition is terminal, so the return is the
reward. Hence ``gamma=0`` (the target is the reward, no bootstrapping from the next state), small
networks, and frequent small updates instead of long rollouts.
"""

from __future__ import annotations

import copy
import inspect
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from exo_gym.errors import ArgumentError, StateError
from exo_gym.validation import integer, mapping, positive, real

from .common.base import MAX_BATCH, Agent, require


class _TaskEnv(gym.Env):
    """The spaces of the real env for SB3's constructor; SB3 never steps it (the runner does)."""

    def __init__(self, observation_space: gym.spaces.Space, action_space: gym.spaces.Box, obs: np.ndarray) -> None:
        self.observation_space, self.action_space, self._obs = observation_space, action_space, obs

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        return self._obs.copy(), {}

    def step(self, action):
        raise StateError("this env only carries the spaces; agents.run evaluates the actions")


#: Bounds of the numeric SB3 hyperparameters, checked when the agent is made (SB3 itself checks
#: some only in its constructor, at setup, with an AssertionError): (integer?, low, high, low open).
#: Sizes are in trials (one-step episodes) and at most ``MAX_BATCH`` except ``buffer_size``
#: (10**6, a replay buffer SB3 allocates whole); ``learning_rate`` may also be a schedule (callable),
#: SAC's ``ent_coef`` a string (``"auto"``, SB3 checks it).
_BOUNDS: dict[str, tuple[bool, float, float, bool]] = {
    "learning_rate": (False, 0.0, 1.0, True),
    "n_steps": (True, 2, MAX_BATCH, False),
    "batch_size": (True, 1, MAX_BATCH, False),
    "n_epochs": (True, 1, 1000, False),
    "gamma": (False, 0.0, 1.0, False),
    "gae_lambda": (False, 0.0, 1.0, False),
    "ent_coef": (False, 0.0, 1e3, False),
    "vf_coef": (False, 0.0, 1e3, False),
    "max_grad_norm": (False, 0.0, 1e6, True),
    "learning_starts": (True, 0, MAX_BATCH, False),
    "train_freq": (True, 1, MAX_BATCH, False),
    "gradient_steps": (True, 1, MAX_BATCH, False),
    "buffer_size": (True, 1, 10**6, False),
    "tau": (False, 0.0, 1.0, True),
    "policy_delay": (True, 1, MAX_BATCH, False),
    "target_policy_noise": (False, 0.0, 10.0, False),
    "target_noise_clip": (False, 0.0, 10.0, False),
}


def _check_hyperparam(algo: str, key: str, value: Any) -> None:
    """Raise :class:`ArgumentError` / ``ArgumentTypeError`` naming ``hyperparams[key]`` if out of ``_BOUNDS``."""
    if key not in _BOUNDS or (key == "learning_rate" and callable(value)) or (key == "ent_coef" and isinstance(value, str)):
        return
    is_int, low, high, low_open = _BOUNDS[key]
    name = f"hyperparams[{key!r}]"
    if is_int:
        integer(name, value, low=int(low) + (algo == "PPO" and key == "batch_size"), high=int(high))
    else:
        real(name, value, low=low, high=high, low_open=low_open)


class _SB3Agent(Agent):
    """Common part of the SB3 agents.

    :param seed: SB3's seed (torch, numpy and Python global seeds and the action space, SB3's convention)
    :param budget: planned trials (the replay buffer is sized to it)
    :param hyperparams: SB3 constructor keyword arguments overriding this agent's defaults
        (``DEFAULTS``), e.g. ``{"learning_rate": 1e-3, "policy_kwargs": {"net_arch": [32, 32]}}``.
        Numeric ones are bounded when the agent is made: ``learning_rate`` in (0, 1] (or a
        schedule), ``gamma``, ``gae_lambda`` in [0, 1], ``tau`` in (0, 1]; ``n_steps`` in [2, 10 000],
        ``batch_size`` in [1, 10 000] (PPO: [2, 10 000]), ``n_epochs`` in [1, 1000],
        ``learning_starts`` in [0, 10 000], ``train_freq``, ``gradient_steps``, ``policy_delay`` in
        [1, 10 000] (integers, in trials), ``buffer_size`` in [1, 10**6]; ``ent_coef``,
        ``vf_coef`` in [0, 1000], ``max_grad_norm`` in (0, 10**6], ``target_policy_noise``,
        ``target_noise_clip`` in [0, 10]; SAC's ``ent_coef`` may be ``"auto"``.
    """

    library = "stable_baselines3"
    contextual = True
    algo: ClassVar[str] = ""
    DEFAULTS: ClassVar[dict[str, Any]] = {}

    def __init__(
        self, *, seed: int | None = None, budget: int | None = None, hyperparams: dict[str, Any] | None = None
    ) -> None:
        super().__init__(seed=seed, budget=budget)
        require("torch", self.name, "torch==2.13.0 (first), then stable-baselines3")
        self._sb3 = require("stable_baselines3", self.name, "stable-baselines3 (after torch==2.13.0)")
        hyperparams = mapping("hyperparams", hyperparams)
        for key in ("env", "seed", "verbose", "device", "tensorboard_log", "_init_setup_model"):
            if key in hyperparams:
                raise ArgumentError(f"hyperparams[{key!r}] is set by the agent")
        known = set(inspect.signature(getattr(self._sb3, self.algo)).parameters)
        unknown = sorted(k for k in hyperparams if k not in known)
        if unknown:
            raise ArgumentError(f"hyperparams: unknown {self.algo} argument(s) {unknown}; known: {sorted(known)}")
        for key, value in hyperparams.items():
            _check_hyperparam(self.algo, key, value)
        # a deep copy: SB3 writes into policy_kwargs, which must not reach the class defaults
        self.hyperparams = copy.deepcopy({**self.DEFAULTS, **hyperparams})
        self.model: Any = None

    @property
    def options(self) -> dict[str, Any]:
        return {"hyperparams": self.hyperparams}

    def _setup(self, batch_size: int | None) -> None:
        if not isinstance(self.observation_space, gym.spaces.Box):
            raise ArgumentError(f"agent {self.name!r} needs the env's Box observation space, got {self.observation_space!r}")
        if self.observation is None:
            raise ArgumentError(f"agent {self.name!r} needs the task's observation: setup(..., observation=obs)")
        from stable_baselines3.common.logger import Logger

        obs = np.asarray(self.observation, dtype=self.observation_space.dtype)
        env = _TaskEnv(self.observation_space, self.action_space, obs)
        cls = getattr(self._sb3, self.algo)
        kwargs = self._constructor_kwargs()
        self.model = cls("MlpPolicy", env, seed=self.seed, verbose=0, device="cpu", **kwargs)
        self.model.set_logger(Logger(folder=None, output_formats=[]))
        self._task_obs = obs
        self._asked: list[tuple[np.ndarray, Any]] = []

    def _constructor_kwargs(self) -> dict[str, Any]:
        return dict(self.hyperparams)

    def _obs_batch(self, n: int, obs: np.ndarray | None) -> np.ndarray:
        if obs is None:
            return np.repeat(self._task_obs[None], n, axis=0)
        return np.asarray(obs, dtype=self.observation_space.dtype).reshape(n, *self.observation_space.shape)

    def _recommend(self) -> np.ndarray:
        return self._recommend_for(self._task_obs)

    def _recommend_for(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=self.observation_space.dtype).reshape(self.observation_space.shape)
        action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action, dtype=float)


class PPOAgent(_SB3Agent):
    """PPO (``stable_baselines3.PPO``), one rollout = ``n_steps`` trials.

    Defaults for one-step episodes: ``n_steps=16`` (an update every 16 trials, not 2048),
    ``batch_size=8``, ``n_epochs=10``; ``gamma=0`` and ``gae_lambda=1`` (the advantage is
    ``reward - V(obs)``: every transition is terminal); ``learning_rate=1e-3``, ``ent_coef=0``;
    ``policy_kwargs`` ``net_arch=[32, 32]`` and ``log_std_init=-0.5`` (initial action std 0.6 on the
    [-1, 1] box instead of 1, which would mostly sample the box's corners after clipping).
    ``ask(n)`` of more actions than the rollout has left samples them all from the current policy; the
    overflow starts the next rollout with slightly stale log-probabilities (PPO's clipping bounds that).
    """

    name = "ppo"
    version = "1"
    algo = "PPO"
    DEFAULTS: ClassVar[dict[str, Any]] = {
        "n_steps": 16,
        "batch_size": 8,
        "n_epochs": 10,
        "gamma": 0.0,
        "gae_lambda": 1.0,
        "learning_rate": 1e-3,
        "ent_coef": 0.0,
        "policy_kwargs": {"net_arch": [32, 32], "log_std_init": -0.5},
    }

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        import torch as th
        from stable_baselines3.common.utils import obs_as_tensor

        obs = self._obs_batch(n, obs)
        policy = self.model.policy
        policy.set_training_mode(False)
        with th.no_grad():
            actions, values, log_probs = policy(obs_as_tensor(obs, self.model.device))
        actions = actions.cpu().numpy()
        for i in range(n):
            self._asked.append((obs[i], (actions[i].copy(), values[i : i + 1].clone(), log_probs[i : i + 1].clone())))
        return list(np.clip(actions, self.action_space.low, self.action_space.high).astype(float))

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        import torch as th

        buf = self.model.rollout_buffer
        for r in rewards:
            obs, (raw, value, log_prob) = self._asked.pop(0)
            buf.add(obs[None], raw[None], np.array([r], dtype=np.float32), np.array([True]), value, log_prob)
            self.model.num_timesteps += 1
            if buf.full:
                buf.compute_returns_and_advantage(last_values=th.zeros(1), dones=np.ones(1))
                self.model.train()
                buf.reset()


class _OffPolicyAgent(_SB3Agent):
    def _setup(self, batch_size: int | None) -> None:
        super()._setup(batch_size)
        self.learning_starts = int(self.model.learning_starts)
        self.train_every = int(self._train_freq)
        self._since_train = 0

    def _constructor_kwargs(self) -> dict[str, Any]:
        kwargs = dict(self.hyperparams)
        self._train_freq = kwargs.pop("train_freq", 1)
        kwargs.setdefault("buffer_size", max(1000, 2 * (self.budget or 0)))
        return kwargs

    def _noise(self) -> np.ndarray | None:
        return None

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        obs = self._obs_batch(n, obs)
        start = self.n_told + len(self._asked)
        out = []
        for i in range(n):
            if start + i < self.learning_starts:
                scaled = self.model.policy.scale_action(np.asarray(self.model.action_space.sample()))
            else:
                self.model.policy.set_training_mode(False)
                action, _ = self.model.predict(obs[i], deterministic=False)
                scaled = self.model.policy.scale_action(np.asarray(action))
                noise = self._noise()
                if noise is not None:
                    scaled = np.clip(scaled + noise, -1.0, 1.0)
            self._asked.append((obs[i], scaled.copy()))
            out.append(np.asarray(self.model.policy.unscale_action(scaled), dtype=float))
        return out

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        buf = self.model.replay_buffer
        for r in rewards:
            obs, scaled = self._asked.pop(0)
            buf.add(obs[None], obs[None], scaled[None], np.array([r], dtype=np.float32), np.array([True]), [{}])
            self.model.num_timesteps += 1
            self._since_train += 1
            if self.model.num_timesteps > self.learning_starts and self._since_train >= self.train_every:
                self._since_train = 0
                self.model.train(gradient_steps=self.model.gradient_steps, batch_size=self.model.batch_size)


class SACAgent(_OffPolicyAgent):
    """SAC (``stable_baselines3.SAC``).

    Defaults for one-step episodes: ``gamma=0`` (the critic's target is the reward: no bootstrapping),
    ``learning_starts=10`` uniform random trials (not 100), ``train_freq=1`` trial (= 1 episode)
    with ``gradient_steps=2``, ``batch_size=32`` (sampled with replacement from the few stored
    trials), ``learning_rate=1e-3``, ``net_arch=[64, 64]``; entropy coefficient learned ("auto").
    """

    name = "sac"
    version = "1"
    algo = "SAC"
    DEFAULTS: ClassVar[dict[str, Any]] = {
        "gamma": 0.0,
        "learning_starts": 10,
        "train_freq": 1,
        "gradient_steps": 2,
        "batch_size": 32,
        "learning_rate": 1e-3,
        "policy_kwargs": {"net_arch": [64, 64]},
    }


class TD3Agent(_OffPolicyAgent):
    """TD3 (``stable_baselines3.TD3``) with Gaussian exploration noise on the actor's action.

    Defaults for one-step episodes: as SAC (``gamma=0``, ``learning_starts=10``, ``train_freq=1``
    trial, ``gradient_steps=2``, ``batch_size=32``, ``learning_rate=1e-3``, ``net_arch=[64, 64]``),
    ``policy_delay=2``, and exploration noise N(0, ``action_noise_sigma``^2) with
    ``action_noise_sigma=0.2`` (in [-1, 1] action units; drawn from ``numpy.random.default_rng(seed)``).

    :param action_noise_sigma: std of the exploration noise (extra keyword of this agent)
    """

    name = "td3"
    version = "1"
    algo = "TD3"
    DEFAULTS: ClassVar[dict[str, Any]] = {**SACAgent.DEFAULTS, "policy_delay": 2}

    def __init__(
        self,
        *,
        seed: int | None = None,
        budget: int | None = None,
        hyperparams: dict[str, Any] | None = None,
        action_noise_sigma: float = 0.2,
    ) -> None:
        action_noise_sigma = positive("action_noise_sigma", action_noise_sigma, zero=True)
        if "action_noise" in (hyperparams or {}):
            raise ArgumentError("set TD3's exploration noise with action_noise_sigma")
        super().__init__(seed=seed, budget=budget, hyperparams=hyperparams)
        self.action_noise_sigma = action_noise_sigma

    @property
    def options(self) -> dict[str, Any]:
        return {**super().options, "action_noise_sigma": self.action_noise_sigma}

    def _setup(self, batch_size: int | None) -> None:
        super()._setup(batch_size)
        self._noise_rng = self._rng(stream=1)

    def _noise(self) -> np.ndarray | None:
        if self.action_noise_sigma == 0:
            return None
        return self.action_noise_sigma * self._noise_rng.standard_normal(self.dim)
