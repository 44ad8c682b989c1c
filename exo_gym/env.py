"""The Gymnasium environment: one walking trial per episode."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from .errors import ArgumentError, ArgumentTypeError, StateError
from .experiment import Experiment
from .gait import GaitNotFoundError
from .measurement import LogNormalCost, MeasurementModel, measurement_model
from .rendering import stick_figure
from .strategies import Strategy, get_strategy
from .tasks import FEATURE_BOUNDS, FEATURES, SCALED_RANGES, SPLITS, Task, feature_vector, get_task, suite
from .trial import TrialResult, evaluate
from .trial_config import TrialConfig
from .validation import boolean, integer, one_of, real_array, real_pair, show

__all__ = ["RESET_OPTIONS", "EnergyShapingEnv"]

#: Keys ``reset(options=...)`` accepts.
RESET_OPTIONS = ("evaluation_time",)
#: A stride's margin over two shipped step periods when an evaluation time is checked against a suite
#: (a task's gait, found again from its shipped state, may be a little longer).
_STRIDE_MARGIN = 1.01


class RenderModes(list):
    """The env's render modes (a list of names) that refuses a mode that is not a string in a membership
    test: ``gym.make`` tests ``render_mode not in metadata["render_modes"]`` before it builds the env (and
    would then call ``render_mode.endswith``), so that is where a ``render_mode`` of the wrong kind is first
    seen."""

    def __contains__(self, mode: object) -> bool:
        if mode is not None and not isinstance(mode, str):
            raise ArgumentTypeError(f"render_mode must be None or one of {list(self)}, got {type(mode).__name__} "
                                    f"{mode!r}")
        return super().__contains__(mode)


class EnergyShapingEnv(gym.Env):
    """Tune the exoskeleton's energy-shaping parameters to reduce the human's joint torques.

    One episode is one walking trial (paper §III-C): the action sets the shaping parameters of a
    strategy (Table II), the biped walks under the human PD and law (10) until its gait converges (a
    trial of the :class:`~exo_gym.trial_config.TrialConfig` ``trial``, :func:`exo_gym.trial.evaluate`), and the reward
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
    every task (:class:`exo_gym.tasks.Task` checks them).

    =====  =====================  ====  =====  ====  =================================================================
    index  feature                min   max    unit  meaning
    =====  =====================  ====  =====  ====  =================================================================
    0      ``slope``              -0.2  0.3    rad   ground slope, positive downhill
    1      ``speed``              0.0   3.0    m/s   walking speed of the passive nominal gait
    2      ``period``             0.0   2.0    s     step period of the passive nominal gait
    3      ``height``             1.0   2.5    m     stature (the de Leva male stature of the leg length when unknown)
    4      ``mass``               20.0  200.0  kg    body mass
    5      ``leg_length``         0.4   1.4    m     hip to ankle, ls + lt
    6      ``thigh_shank_ratio``  0.5   1.5    -     lt / ls
    7      ``leg_mass_fraction``  0.1   0.7    -     mass of both legs (feet included) / body mass
    8      ``weak_ankle``         0.0   1.0    -     1 if an ankle's gains are weakened
    9      ``weak_knee``          0.0   1.0    -     1 if a knee's gains are weakened
    10     ``weak_hip``           0.0   1.0    -     1 if the hip's gains are weakened
    11     ``strength``           0.0   1.0    -     the weak joint's gain factor (1 = not weak)
    =====  =====================  ====  =====  ====  =================================================================

    ## Rewards
    ``-J / J_passive`` for a feasible trial (the passive gait scores -1, a 30 % torque reduction
    -0.7). An infeasible trial (fell, unstable, M~ not positive definite, saturated) gets the graded
    penalty of :func:`exo_gym.trial.evaluate`, below -1. With a measurement the reward is the measured
    one: with :class:`~exo_gym.measurement.LogNormalCost` a feasible trial's cost is measured with
    log-normal noise drawn from ``self.np_random`` (the measured cost stays positive); with a timed
    :class:`~exo_gym.measurement.MeasurementModel` (``"metabolic"`` respirometry or ``"torque"``) the
    measured normalised cost of a human-in-the-loop experiment (:mod:`exo_gym.experiment`), never below 0.
    Either way a reward is never positive.

    ## Episode end
    After one step: ``terminated=True``, ``truncated=False``. Step again only after ``reset``.

    ## Info
    ``cost``, ``passive_cost``, ``reduction``, ``feasible``, ``outcome``, ``reason``,
    ``max_abs_eigenvalue``, ``period``, ``speed``, ``step_length``, ``max_abs_u``,
    ``saturation_share``, ``matching_residual``, ``metabolic_cost`` [J/kg/m] and ``metabolic_energy``
    [J] of the scored step, ``passive_metabolic_cost``, ``steps_completed``, ``params`` (physical values by
    name), ``measured_cost``, ``action_clipped``, ``task`` (the task's name), the experiment's ``measurement``
    (``"metabolic"``, ``"torque"``, or ``"none"`` when untimed), ``evaluation_time``, ``experiment_time`` [s]
    (untimed: the trial's simulated walking time), ``true_reward``, ``true_reduction``, ``measured_level``,
    ``measurement_std``, ``participant_level``, ``participant_exposure`` [s]; all plain Python types,
    deterministic, no NaN: a cost not measured (the trial fell) is ``inf`` and its reduction ``-inf``,
    other quantities not measured are ``-1.0`` (see ``outcome``).

    ## Arguments
    ``gym.make("exo_gym/EnergyShaping-v0", strategy=6, task=None, slope=None, mass_scale=None,
    leg_scale=None, task_distribution=None, trial=None, warm_start=False, measurement=None,
    measurement_options=None, evaluation_time=None, render_mode=None)``

    * ``strategy``: a Table II number or a registered name (or a :class:`~exo_gym.strategies.Strategy`)
    * ``task``: a :class:`exo_gym.tasks.Task` or a task's name (:func:`exo_gym.tasks.get_task`: shipped,
      of a built-in or a registered suite); default MODEL.md's biped scaled by ``slope``, ``mass_scale``,
      ``leg_scale`` (:meth:`exo_gym.tasks.Task.scaled`, each in :data:`~exo_gym.tasks.SCALED_RANGES`,
      default 0.095 rad, 1, 1): give those or ``task``, not both
    * ``task_distribution``: None (the one task above), ``"uniform"`` (every variable of
      :data:`~exo_gym.tasks.SCALED_RANGES`), a dict ``{name: (low, high)}`` within those ranges, a suite
      name (``"slopes"``, ``"all"``, ...) or ``(suite, split)`` with split ``"train"`` or ``"held-out"``;
      ``reset`` then samples a task (uniformly from the suite) from ``self.np_random`` and finds (and
      caches) its nominal gait. It excludes ``task``, ``slope``, ``mass_scale`` and ``leg_scale``
    * ``trial``: the trial's protocol, a :class:`~exo_gym.trial_config.TrialConfig` (method, n_steps,
      u_max, max_saturation_share, stability, options) or a dict of its fields (JSON settings); default
      the paper's
    * ``warm_start``: each trial starts from the last feasible trial's converged state
      (Algorithms 1 and 2) instead of the nominal gait; ``reset(seed=...)`` clears it
    * ``measurement``: None (the noise-free model), a model (:class:`~exo_gym.measurement.MeasurementModel`
      of kind ``"metabolic"`` or ``"torque"``, :class:`~exo_gym.measurement.LogNormalCost`) or a name of
      :data:`exo_gym.measurement.NAMES` with ``measurement_options`` (that model's fields, each bounded as
      its docstring says; :func:`exo_gym.measurement.measurement_model`); a timed model's ``stride_time``
      is the task's (two nominal step periods)
    * ``evaluation_time``: seconds of walking per trial with a timed measurement (default 120 s
      metabolic, 20 s torque), in [the model's minimum for the longest stride of the tasks the env may
      run, :data:`~exo_gym.measurement.MAX_EVALUATION_TIME`]; one trial can be given another by
      ``reset(options={"evaluation_time": s})`` or ``set_evaluation_time(s)`` (that trial only), with
      the same bounds
    * ``render_mode``: None, ``"rgb_array"`` or ``"human"`` (:mod:`exo_gym.rendering`); through
      ``gym.make`` also ``"rgb_array_list"`` (gymnasium's ``RenderCollection`` of ``"rgb_array"``).
      A string not among them is an :class:`~exo_gym.errors.ArgumentError` from here; a value that is
      not a string (``render_mode=3``) an :class:`~exo_gym.errors.ArgumentTypeError`, raised when
      ``gym.make`` looks it up in ``metadata["render_modes"]``, before this class is called

    Every argument is checked here, once, so ``gym.make`` raises (:class:`~exo_gym.errors.ArgumentTypeError`
    for the wrong kind, :class:`~exo_gym.errors.ArgumentError` for the wrong value or two arguments that
    conflict, naming them) instead of the first step. Reals may be of any numpy kind. The env implements
    :class:`exo_gym.protocols.ExperimentEnv` (``measurement``, ``set_evaluation_time``,
    ``commit_warm_start``, ``restore_experiment``).

    ## Version History

    * v0: initial release
    * v0, exo_gym 0.2.0: a trial scores its gait's limit cycle (``trial_method="newton"``, the default;
      rewards move by a median 6e-5 from 0.1.0's); ``trial_method="fixed"`` gives 0.1.0's trial (the
      tenth step of 10)
    * v0, exo_gym 0.3.0: the constructor takes the trial's protocol as one ``trial=TrialConfig(...)``
      (was ``n_steps``, ``u_max``, ``max_saturation_share``, ``stability``, ``trial_method``) and the
      measurement as one ``measurement=`` (``noise=s`` is now ``measurement=LogNormalCost(s)``);
      ``slope``, ``mass_scale``, ``leg_scale`` default to None and conflict with ``task`` and
      ``task_distribution``; rewards and infos are unchanged
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": RenderModes(["human", "rgb_array"]),
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        strategy: Strategy | str | int = 6,
        *,
        task: Task | str | None = None,
        slope: float | None = None,
        mass_scale: float | None = None,
        leg_scale: float | None = None,
        task_distribution: str | tuple[str, str] | Mapping[str, tuple[float, float]] | None = None,
        trial: TrialConfig | Mapping[str, Any] | None = None,
        warm_start: bool = False,
        measurement: MeasurementModel | LogNormalCost | str | None = None,
        measurement_options: Mapping[str, Any] | None = None,
        evaluation_time: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.strategy = get_strategy(strategy)
        if self.strategy.dim == 0:
            raise ArgumentError(f"strategy {self.strategy.name} has no free parameters: evaluate it with exo_gym.trial.evaluate")
        self.render_mode = one_of("render_mode", render_mode, [*self.metadata["render_modes"], None])
        if trial is None:
            trial = TrialConfig()
        elif not isinstance(trial, TrialConfig):
            trial = TrialConfig.from_mapping("trial", trial)
        self.trial = trial
        self.warm_start = boolean("warm_start", warm_start)
        model = measurement_model(measurement, measurement_options)
        scaling = {k: v for k, v in (("slope", slope), ("mass_scale", mass_scale), ("leg_scale", leg_scale)) if v is not None}
        if task_distribution is not None:
            given = [*(["task"] if task is not None else []), *scaling]
            if given:
                raise ArgumentError(f"task_distribution= and {'= and '.join(given)}= conflict: the distribution "
                                    "chooses the task at each reset; give one of them")
        elif task is not None and scaling:
            raise ArgumentError(f"task= and {'= and '.join(scaling)}= conflict: a task has its own slope and "
                                "subject; give task=Task.scaled(...) or the scaling arguments, not both")
        self.task_pool = self._pool(task_distribution)
        self.task_ranges = None if self.task_pool is not None else self._ranges(task_distribution)
        if self.task_pool is not None:
            first = self.task_pool[0]
        elif task is not None:
            first = get_task(task)
        else:
            first = Task.scaled(**scaling)
        d = self.strategy.dim
        self.action_space = spaces.Box(-1.0, 1.0, (d,), np.float32)
        self.observation_space = spaces.Box(
            -np.ones(len(FEATURES), np.float32), np.ones(len(FEATURES), np.float32), dtype=np.float32
        )
        self._set_task(first)
        self._start: NDArray[np.float64] | None = None
        self._last: TrialResult | None = None
        self._needs_reset = True
        self.experiment = Experiment(model, evaluation_time, self._max_stride())

    def _max_stride(self) -> float:
        """The longest stride [s] of the tasks this env may run (the evaluation times are checked against it)."""
        if self.task_pool is not None:
            return 2 * _STRIDE_MARGIN * max(t.period for t in self.task_pool)
        if self.task_ranges is not None:
            return 2 * FEATURE_BOUNDS["period"][1]
        return 2 * self.nominal.period

    @staticmethod
    def _pool(dist: object) -> list[Task] | None:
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
        except ArgumentError as exc:
            raise ArgumentError(f"task_distribution: {exc}") from None
        if not tasks:
            raise ArgumentError(f"task_distribution {dist!r} has no tasks")
        return tasks

    @staticmethod
    def _ranges(dist: object) -> dict[str, tuple[float, float]] | None:
        if dist is None:
            return None
        if isinstance(dist, str) and dist == "uniform":
            return dict(SCALED_RANGES)
        expected = (
            "task_distribution must be None, 'uniform', a suite name, (suite, split) or a dict {name: (low, high)}"
        )
        if not isinstance(dist, (str, Mapping)):
            raise ArgumentTypeError(f"{expected}, got {type(dist).__name__} {show(dist)}")
        if isinstance(dist, str) or not dist:
            raise ArgumentError(f"{expected}, got {dist!r}")
        out = {}
        for name, rng in dist.items():
            if not isinstance(name, str) or name not in SCALED_RANGES:
                raise ArgumentError(f"unknown task variable {show(name)} in task_distribution; known: {sorted(SCALED_RANGES)}")
            out[name] = real_pair(f"task_distribution[{name!r}]", rng, *SCALED_RANGES[name])
        return out

    def _set_task(self, task: Task) -> None:
        try:
            gait = task.gait()
        except GaitNotFoundError as exc:
            raise ArgumentError(str(exc)) from None
        self.task = task
        self.nominal = gait
        self.features = task.features()
        self._obs = feature_vector(self.features)

    # -- Gymnasium API ------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: Mapping[str, Any] | None = None):
        """Start an episode; ``options``: None or a dict of :data:`RESET_OPTIONS` (``evaluation_time``:
        the next trial's, checked as the constructor's)."""
        next_time = None
        if options is not None:
            if not isinstance(options, Mapping):
                raise ArgumentTypeError(f"reset options must be None or a dict, got {type(options).__name__} {show(options)}")
            unknown = [k for k in options if k not in RESET_OPTIONS]
            if unknown:
                raise ArgumentError(f"reset options: unknown key(s) {', '.join(map(show, unknown))}; known: {list(RESET_OPTIONS)}")
            if "evaluation_time" in options:
                next_time = self.experiment.checked_time(options["evaluation_time"])
        super().reset(seed=None if seed is None else integer("seed", seed, low=0))
        if seed is not None:
            self._start = None
            self.experiment.new_participant()
        if next_time is not None:
            self.experiment.set_evaluation_time(next_time)
        task = None
        if self.task_pool is not None:
            task = self.task_pool[int(self.np_random.integers(len(self.task_pool)))]
        elif self.task_ranges is not None:
            values = {}
            for name, (lo, hi) in self.task_ranges.items():
                values[name] = float(self.np_random.uniform(lo, hi))
            task = Task.scaled(**values)
        if task is not None and task.name != self.task.name:
            self._set_task(task)
            self._start = None
        self._needs_reset = False
        return self._obs.copy(), {"task": self.task.name}

    def step(self, action):
        """Walk one trial with ``action`` (see the class docstring: action space, reward, episode end, info)."""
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
        r = evaluate(self.strategy, x, task=self.task, start=self._start, config=self.trial)
        self._last = r
        if self.warm_start and r.feasible:
            self._start = r.final_state.copy()
        reward, measured = self.experiment.observe(r, 2 * self.nominal.period, self.np_random)
        return float(reward), {**r.as_info(), "task": self.task.name, **measured}

    # -- the experiment hooks (exo_gym.protocols.ExperimentEnv) ------------------------------

    @property
    def measurement(self) -> MeasurementModel | LogNormalCost | None:
        """What a trial measures: a timed :class:`~exo_gym.measurement.MeasurementModel` (its ``stride_time`` is set per
        task), a :class:`~exo_gym.measurement.LogNormalCost`, or None (the noise-free model)."""
        return self.experiment.model

    def set_evaluation_time(self, seconds: float) -> None:
        """Evaluate the next trial only for ``seconds`` s of walking (adaptive sampling).

        :raises ArgumentError: the env has no timed measurement, or ``seconds`` is out of the bounds of
            ``evaluation_time``
        """
        self.experiment.set_evaluation_time(seconds)

    def restore_experiment(self, info: Mapping[str, Any]) -> None:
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
        """The stick figure of the last trial: an RGB array (``render_mode="rgb_array"``), shown in a
        matplotlib window (``"human"``), or None with a warning without a render mode."""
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
        if self._last is not None and self._last.series["q"].shape[0]:
            qs, phases = self._last.series["q"], self._last.series["phase"]
        else:
            qs, phases = self.nominal.state[None, :8], np.zeros(1)
        return stick_figure(self.task.params, qs, phases, width, height)

    def close(self) -> None:
        if hasattr(self, "_fig"):
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            del self._fig
