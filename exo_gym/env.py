"""The Gymnasium environment: one walking trial per episode."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from .dynamics import points
from .errors import ArgumentError, ArgumentTypeError, StateError
from .experiment import Experiment
from .gait import GaitNotFoundError, nominal_gait
from .model import BipedParams, HumanGains
from .simulation import SimOptions
from .strategies import Strategy, get_strategy
from .tasks import FEATURES, SPLITS, feature_vector, get_task, observable_features, suite
from .tasks import Task as WalkingTask
from .trial import MAX_STEPS, METHODS, SATURATION, TrialResult, evaluate
from .validation import boolean, integer, one_of, real, real_array, real_pair

__all__ = ["MAX_NOISE", "TASK_RANGES", "EnergyShapingEnv", "Task", "noisy_cost"]

#: The task variables and the range each may be sampled from (``task_distribution``).
TASK_RANGES = {"slope": (0.08, 0.105), "mass_scale": (0.7, 1.4), "leg_scale": (0.85, 1.15)}
_DEFAULT_TASK = {"slope": 0.095, "mass_scale": 1.0, "leg_scale": 1.0}
#: ``noise`` must lie in [0, MAX_NOISE): a relative std of the measured cost of 50 % or more is no measurement.
MAX_NOISE = 0.5


class Task:
    """One walking task: a slope and a subject scaled from MODEL.md's biped.

    Scaling is geometric (masses by ``mass_scale``, lengths by ``leg_scale``, inertias by both) and the
    human's PD gains follow dynamic similarity (``Kp`` by ``mass_scale * leg_scale``, ``Kd`` by
    ``mass_scale * leg_scale**1.5``), so a scaled subject walks the same gait in dimensionless terms.
    """

    def __init__(self, slope: float = 0.095, mass_scale: float = 1.0, leg_scale: float = 1.0) -> None:
        for name, value in (("slope", slope), ("mass_scale", mass_scale), ("leg_scale", leg_scale)):
            lo, hi = TASK_RANGES[name]
            if not lo <= real(name, value) <= hi:
                raise ArgumentError(f"{name} must be a number in [{lo}, {hi}] (the supported tasks), got {value!r}")
        self.slope, self.mass_scale, self.leg_scale = float(slope), float(mass_scale), float(leg_scale)
        self.params = BipedParams().scaled(self.mass_scale, self.leg_scale).replace(slope=self.slope)
        base = HumanGains()
        self.gains = HumanGains(
            kp=base.kp * self.mass_scale * self.leg_scale,
            kd=base.kd * self.mass_scale * self.leg_scale**1.5,
            setpoint=base.setpoint,
        )

    def as_dict(self) -> dict[str, float]:
        return {"slope": self.slope, "mass_scale": self.mass_scale, "leg_scale": self.leg_scale}

    @property
    def name(self) -> str:
        return f"scaled(slope={self.slope}, mass_scale={self.mass_scale}, leg_scale={self.leg_scale})"

    def __repr__(self) -> str:
        return f"Task(slope={self.slope}, mass_scale={self.mass_scale}, leg_scale={self.leg_scale})"


def noisy_cost(cost: float, rel_std: float, rng: np.random.Generator) -> float:
    """One measurement of ``cost`` > 0 with multiplicative log-normal noise of mean ``cost`` and relative
    standard deviation ``rel_std``: ``cost * exp(s z - s^2 / 2)``, ``s^2 = log(1 + rel_std^2)``, z ~ N(0, 1).
    A measured cost is never negative, so a noisy reward never rises above 0."""
    s2 = math.log1p(rel_std * rel_std)
    return float(cost * math.exp(math.sqrt(s2) * rng.standard_normal() - 0.5 * s2))


class EnergyShapingEnv(gym.Env):
    """Tune the exoskeleton's energy-shaping parameters to reduce the human's joint torques.

    One episode is one walking trial (paper §III-C): the action sets the shaping parameters of a
    strategy (Table II), the biped walks under the human PD and law (10) until its gait converges (a
    trial of ``n_steps`` steps, :func:`exo_gym.trial.evaluate` with ``trial_method``), and the reward
    scores the converged step's human torque cost (11) against the passive gait.

    ## Action space
    ``Box(-1, 1, (d,), float32)``, ``d`` = the strategy's number of free parameters (24 for strategy
    6), mapped affinely to their physical bounds (k in [0.75, 1.25], mu in [0.4, 1.6]);
    ``action_to_params`` gives the physical values, ``evaluate_params`` takes them directly. An action
    is an array, list or tuple of real numbers of any numpy kind (a number if ``d`` is 1); finite
    actions outside [-1, 1] are clipped (``info["action_clipped"]``). Anything else raises before the
    trial: TypeError for the wrong kind (strings, bools, complex, dicts, generators, object, datetime or
    structured arrays), ValueError for NaN/inf, ints too large for a float or a wrong shape.
    Strategy 1 has no free parameter and cannot be an environment.

    ## Observation space
    ``Box(-1, 1, (12,), float32)``, constant for a task: its observable features
    (:func:`exo_gym.tasks.observable_features`; ``env.unwrapped.features`` in physical units) mapped
    affinely from [min, max] below to [-1, 1], the same shape for every task. The bounds hold for
    every shipped task and every scaled task of :data:`TASK_RANGES`.

    | index | feature | min | max | unit | meaning |
    |---|---|---|---|---|---|
    | 0 | ``slope`` | -0.2 | 0.3 | rad | ground slope, positive downhill |
    | 1 | ``speed`` | 0.0 | 3.0 | m/s | walking speed of the passive nominal gait |
    | 2 | ``period`` | 0.0 | 2.0 | s | step period of the passive nominal gait |
    | 3 | ``height`` | 1.0 | 2.5 | m | stature (the de Leva male stature of the leg length when unknown) |
    | 4 | ``mass`` | 20.0 | 200.0 | kg | body mass |
    | 5 | ``leg_length`` | 0.4 | 1.4 | m | hip to ankle, ls + lt |
    | 6 | ``thigh_shank_ratio`` | 0.5 | 1.5 | - | lt / ls |
    | 7 | ``leg_mass_fraction`` | 0.1 | 0.7 | - | mass of both legs (feet included) / body mass |
    | 8 | ``weak_ankle`` | 0.0 | 1.0 | - | 1 if an ankle's gains are weakened |
    | 9 | ``weak_knee`` | 0.0 | 1.0 | - | 1 if a knee's gains are weakened |
    | 10 | ``weak_hip`` | 0.0 | 1.0 | - | 1 if the hip's gains are weakened |
    | 11 | ``strength`` | 0.0 | 1.0 | - | the weak joint's gain factor (1 = not weak) |

    ## Rewards
    ``-J / J_passive`` for a feasible trial (the passive gait scores -1, a 30 % torque reduction
    -0.7). An infeasible trial (fell, unstable, M~ not positive definite, saturated) gets the graded
    penalty of :func:`exo_gym.trial.evaluate`, below -1. With ``noise > 0`` a feasible trial's cost is
    measured with log-normal noise of relative std ``noise`` drawn from ``self.np_random`` (a
    human-in-the-loop experiment, :func:`noisy_cost`): the measured cost stays positive, so the reward
    stays negative.

    ## Episode end
    After one step: ``terminated=True``, ``truncated=False``. Step again only after ``reset``.

    ## Info
    ``cost``, ``passive_cost``, ``reduction``, ``feasible``, ``outcome``, ``reason``,
    ``max_abs_eigenvalue``, ``period``, ``speed``, ``step_length``, ``max_abs_u``,
    ``saturation_share``, ``matching_residual``, ``metabolic_cost`` [J/kg/m] and ``metabolic_energy``
    [J] of the scored step, ``passive_metabolic_cost``, ``steps_completed``, ``params`` (physical values by
    name), ``measured_cost``, ``action_clipped``, ``task`` (the task's name), the experiment's ``measurement``,
    ``evaluation_time``, ``experiment_time`` [s] (with no measurement: the trial's simulated walking time),
    ``true_reward``, ``true_reduction``, ``measured_level``, ``measurement_std``, ``participant_level``,
    ``participant_exposure`` [s]; all plain Python types, deterministic, no
    NaN: a cost not measured (the trial fell) is ``inf`` and its reduction ``-inf``, other
    quantities not measured are ``-1.0`` (see ``outcome``).

    ## Arguments
    ``gym.make("exo_gym/EnergyShaping-v0", strategy=6, slope=0.095, mass_scale=1.0, leg_scale=1.0,
    task=None, task_distribution=None, n_steps=10, u_max=50.0, max_saturation_share=0.0, noise=0.0,
    warm_start=False, stability=True, render_mode=None, measurement=None, evaluation_time=None,
    measurement_options=None, trial_method="newton")``

    * ``strategy``: a Table II number or a registered name (or a :class:`Strategy`)
    * ``task``: a :class:`exo_gym.tasks.Task` or a shipped task's name (``exo_gym.tasks.suite``);
      default None: the scaled task of ``slope``, ``mass_scale``, ``leg_scale`` (dimensionally similar
      copies of MODEL.md's biped, so nearly the same task; see the README)
    * ``task_distribution``: None (the task of the kwargs), ``"uniform"`` (every variable of
      :data:`TASK_RANGES`), a dict ``{name: (low, high)}``, a suite name (``"slopes"``, ``"all"``, ...)
      or ``(suite, split)`` with split ``"train"`` or ``"held-out"``; ``reset`` then samples a task
      (uniformly from the suite) from ``self.np_random`` and finds (and caches) its nominal gait
    * ``warm_start``: each trial starts from the last feasible trial's converged state
      (Algorithms 1 and 2) instead of the nominal gait; ``reset(seed=...)`` clears it
    * ``n_steps``: steps walked per trial, an integer in [1, :data:`~exo_gym.trial.MAX_STEPS`] (100)
    * ``noise``: relative standard deviation of the cost measurement, a real in [0, :data:`MAX_NOISE`)
    * ``max_saturation_share``: in [0, 1]; ``warm_start``, ``stability``: bools (``numpy.bool_`` too)
    * ``trial_method``: how a trial finds the step it scores, ``"newton"`` (the limit cycle) or
      ``"fixed"`` (the ``n_steps``-th step), :data:`exo_gym.trial.METHODS`
    * ``measurement``: None (off), ``"metabolic"`` (respirometry) or ``"torque"``: a human-in-the-loop
      measurement (:mod:`exo_gym.experiment`); the reward is then the measured normalised cost,
      ``info["true_reward"]`` / ``info["true_reduction"]`` the noise-free ones
    * ``evaluation_time``: seconds of walking per trial with a measurement; one trial can be given
      another by ``reset(options={"evaluation_time": s})`` or ``set_evaluation_time(s)`` (that trial only)
    * ``measurement_options``: fields of :class:`exo_gym.measurement.MeasurementModel` (noise, estimator,
      adaptation, ...)

    Every argument is checked here, so ``gym.make`` raises (TypeError for the wrong kind, ValueError
    for the wrong value, naming the argument) instead of the first step. Reals may be of any numpy kind.

    ## Version History
    * v0: initial release
    * v0, exo_gym 0.2.0: a trial scores its gait's limit cycle (``trial_method="newton"``, the default;
      rewards move by a median 6e-5 from 0.1.0's); ``trial_method="fixed"`` gives 0.1.0's trial (the
      tenth step of 10)
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["human", "rgb_array"],
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        strategy: Strategy | str | int = 6,
        slope: float = 0.095,
        mass_scale: float = 1.0,
        leg_scale: float = 1.0,
        task: WalkingTask | str | None = None,
        task_distribution: str | tuple[str, str] | dict[str, tuple[float, float]] | None = None,
        n_steps: int = 10,
        u_max: float = SATURATION,
        max_saturation_share: float = 0.0,
        noise: float = 0.0,
        warm_start: bool = False,
        stability: bool = True,
        render_mode: str | None = None,
        measurement: str | None = None,
        evaluation_time: float | None = None,
        measurement_options: dict[str, Any] | None = None,
        trial_method: str = "newton",
    ) -> None:
        self.strategy = get_strategy(strategy)
        if self.strategy.dim == 0:
            raise ArgumentError(f"strategy {self.strategy.name} has no free parameters: evaluate it with exo_gym.trial.evaluate")
        self.render_mode = one_of("render_mode", render_mode, [*self.metadata["render_modes"], None])
        self.n_steps = integer("n_steps", n_steps, low=1, high=MAX_STEPS)
        self.u_max = real("u_max", u_max, low=0.0, low_open=True)
        self.max_saturation_share = real("max_saturation_share", max_saturation_share, low=0.0, high=1.0)
        self.noise = real("noise", noise, low=0.0, high=MAX_NOISE, high_open=True)
        self.warm_start = boolean("warm_start", warm_start)
        self.stability = boolean("stability", stability)
        self.trial_method = one_of("trial_method", trial_method, METHODS)
        self.task_pool = self._pool(task_distribution)
        self.task_ranges = None if self.task_pool is not None else self._ranges(task_distribution)
        scaled = Task(slope, mass_scale, leg_scale)  # validates the old task arguments in any case
        if task is not None:
            if scaled.as_dict() != _DEFAULT_TASK:
                raise ArgumentError("pass either task= or slope/mass_scale/leg_scale, not both")
            if not isinstance(task, (WalkingTask, str)):
                raise ArgumentTypeError(f"task must be an exo_gym.tasks.Task or a task name, got {type(task).__name__}")
            self.task = get_task(task)
        else:
            self.task = self.task_pool[0] if self.task_pool is not None else scaled
        self.options = SimOptions(u_max=self.u_max)
        d = self.strategy.dim
        self.action_space = spaces.Box(-1.0, 1.0, (d,), np.float32)
        self.observation_space = spaces.Box(
            -np.ones(len(FEATURES), np.float32), np.ones(len(FEATURES), np.float32), dtype=np.float32
        )
        self._set_task(self.task)
        self._start: NDArray[np.float64] | None = None
        self._last: TrialResult | None = None
        self._needs_reset = True
        # -- human-in-the-loop measurement (exo_gym.experiment) --
        if measurement is not None and self.noise > 0:
            raise ArgumentError("noise and measurement are two models of the same measurement: give one")
        self.experiment = Experiment(measurement, evaluation_time, measurement_options)

    @staticmethod
    def _pool(dist: object) -> list[WalkingTask] | None:
        """The tasks of a suite (``"name"`` or ``(name, split)``), or None for the other distributions."""
        if isinstance(dist, tuple) and len(dist) == 2 and all(isinstance(d, str) for d in dist):
            name, split = dist
            if split not in SPLITS:
                raise ArgumentError(f"task_distribution split must be one of {SPLITS}, got {split!r}")
        elif isinstance(dist, str) and dist != "uniform":
            name, split = dist, None
        else:
            return None
        try:
            tasks = suite(name, split)
        except ValueError as exc:
            raise ArgumentError(f"task_distribution: {exc}") from None
        if not tasks:
            raise ArgumentError(f"task_distribution {dist!r} has no tasks")
        return tasks

    @staticmethod
    def _ranges(dist: str | dict[str, tuple[float, float]] | None) -> dict[str, tuple[float, float]] | None:
        if dist is None:
            return None
        if isinstance(dist, str) and dist == "uniform":
            return dict(TASK_RANGES)
        expected = (
            "task_distribution must be None, 'uniform', a suite name, (suite, split) or a dict {name: (low, high)}"
        )
        if not isinstance(dist, (str, Mapping)):
            raise ArgumentTypeError(f"{expected}, got {type(dist).__name__}")
        if isinstance(dist, str) or not dist:
            raise ArgumentError(f"{expected}, got {dist!r}")
        out = {}
        for name, rng in dist.items():
            if not isinstance(name, str) or name not in TASK_RANGES:
                raise ArgumentError(f"unknown task variable {name!r} in task_distribution; known: {sorted(TASK_RANGES)}")
            out[name] = real_pair(f"task_distribution[{name!r}]", rng, *TASK_RANGES[name])
        return out

    def _set_task(self, task: Task | WalkingTask) -> None:
        shipped = isinstance(task, WalkingTask)
        try:
            gait = task.gait() if shipped else nominal_gait(task.params, task.gains)
        except GaitNotFoundError as exc:
            raise ArgumentError(f"no passive walking gait for {task}: {exc}") from exc
        self.task = task
        self.nominal = gait
        self._guess = task.state if shipped else None
        features = task.features() if shipped else observable_features(task.params, gait.speed, gait.period)
        self.features = features
        self._obs = feature_vector(features)

    # -- Gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=None if seed is None else integer("seed", seed, low=0))
        if seed is not None:
            self._start = None
            self.experiment.new_participant()
        if options and "evaluation_time" in options:
            self.experiment.set_evaluation_time(options["evaluation_time"])
        task = None
        if self.task_pool is not None:
            task = self.task_pool[int(self.np_random.integers(len(self.task_pool)))]
        elif self.task_ranges is not None:
            values = dict(_DEFAULT_TASK)
            for name, (lo, hi) in self.task_ranges.items():
                values[name] = float(self.np_random.uniform(lo, hi))
            task = Task(**values)
        if task is not None and task.name != self.task.name:
            self._set_task(task)
            self._start = None
        self._needs_reset = False
        return self._obs.copy(), {"task": self.task.name}

    def step(self, action):
        if self._needs_reset:
            raise StateError("one trial per episode: call reset() before step()")
        a = real_array("action", action, self.action_space.shape)
        clipped = bool(np.any(np.abs(a) > 1.0))
        x = self.strategy.from_unit(np.clip(a, -1.0, 1.0))
        reward, info = self._run(x)
        info["action_clipped"] = clipped
        self._needs_reset = True
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), reward, True, False, info

    def action_to_params(self, action) -> NDArray[np.float64]:
        """Physical parameters (d,) of an action in [-1, 1]^d."""
        return self.strategy.from_unit(real_array("action", action, self.action_space.shape))

    def params_to_action(self, x) -> NDArray[np.float32]:
        """The action in [-1, 1]^d of physical parameters x."""
        return self.strategy.to_unit(x).astype(np.float32)

    def evaluate_params(self, x) -> tuple[float, dict[str, Any]]:
        """One trial at physical parameters x (d,) outside the episode loop: (reward, info)."""
        return self._run(self.strategy.check(x))

    def _run(self, x: NDArray[np.float64]) -> tuple[float, dict[str, Any]]:
        r = evaluate(
            self.strategy, x, params=self.task.params, gains=self.task.gains, start=self._start,
            n_steps=self.n_steps, u_max=self.u_max, max_saturation_share=self.max_saturation_share,
            stability=self.stability, options=self.options, guess=self._guess, method=self.trial_method,
        )
        self._last = r
        info = r.as_info()
        measured = r.cost
        reward = r.score
        if r.feasible and self.noise > 0:
            measured = noisy_cost(r.cost, self.noise, self.np_random)
            reward = -measured / r.passive_cost
        if self.warm_start and r.feasible:
            self._start = r.final_state.copy()
        info["measured_cost"] = float(measured) if math.isfinite(measured) else math.inf
        info["task"] = self.task.name
        measured_reward, experiment_info = self.experiment.observe(r, 2 * self.nominal.period, self.np_random)
        info.update(experiment_info)
        if self.experiment.kind is not None:
            reward = measured_reward
        return float(reward), info

    @property
    def measurement(self) -> str | None:
        """What a trial measures: ``"metabolic"``, ``"torque"`` or None (the noise-free model)."""
        return self.experiment.kind

    def set_evaluation_time(self, seconds: float) -> None:
        """Evaluate the next trial only for ``seconds`` s of walking (adaptive sampling).

        :raises ValueError: the env has no measurement, or ``seconds`` is shorter than it needs
        """
        self.experiment.set_evaluation_time(seconds)

    def restore_experiment(self, info: dict[str, Any]) -> None:
        """Put the participant in the state after a stored trial (``info``), as when resuming by replay."""
        self.experiment.restore(info)

    def commit_warm_start(self) -> None:
        """Make the last trial's converged state the start of the following trials, if that trial was
        feasible (the warm-start rule of Algorithms 1 and 2, driven by the agent; ``warm_start=True``
        does it after every feasible trial instead)."""
        if self._last is not None and self._last.feasible:
            self._start = self._last.final_state.copy()

    @property
    def last_trial(self) -> TrialResult | None:
        """The full record of the last trial (time series included)."""
        return self._last

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        frame = self._frame()
        if self.render_mode == "rgb_array":
            return frame
        import matplotlib.pyplot as plt

        if not hasattr(self, "_fig"):
            self._fig, self._ax = plt.subplots()
        self._ax.clear()
        self._ax.imshow(frame)
        self._ax.set_axis_off()
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def _frame(self, width: int = 480, height: int = 320) -> NDArray[np.uint8]:
        """A stick figure of the last trial's converged step (the nominal gait before any trial)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        p = self.task.params
        if self._last is not None and self._last.series["q"].shape[0]:
            qs, phases = self._last.series["q"], self._last.series["phase"]
        else:
            qs, phases = self.nominal.state[None, :8], np.zeros(1)
        fig = Figure(figsize=(width / 80, height / 80), dpi=80)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0, 0, 1, 1))
        s = p.slope
        toe = -p.lf * np.array([np.cos(s), np.sin(s)])
        chain = [0, 1, 2, 3, 4, 5, 6]
        for i in np.linspace(0, len(qs) - 1, min(6, len(qs))).astype(int):
            pts = points(qs[i], p.pack())
            if int(phases[i]) == 2:
                pts = pts + toe  # toe-phase coordinates have the toe at the origin
            shade = 0.2 + 0.8 * i / max(1, len(qs) - 1)
            ax.plot(pts[chain, 0], pts[chain, 1], "-o", color=(0.1, 0.3 * shade, shade), ms=3, lw=2)
            ax.plot(pts[[0, 7], 0], pts[[0, 7], 1], "-", color=(0.1, 0.3 * shade, shade), lw=2)
        span = 1.2 * p.leg_length
        xs = np.array([-span, span])
        ax.plot(xs, np.tan(s) * xs, "k-", lw=1)
        ax.set_xlim(-span, span)
        ax.set_ylim(-0.3 * span, 1.1 * span)
        ax.set_aspect("equal")
        ax.set_axis_off()
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3]
        return np.ascontiguousarray(img, dtype=np.uint8)

    def close(self) -> None:
        if hasattr(self, "_fig"):
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            del self._fig
