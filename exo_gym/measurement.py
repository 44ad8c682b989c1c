"""What a human-in-the-loop experiment measures of a trial: respirometry or joint torques, in minutes.

A trial's true cost is a dimensionless *level* (the cost over the passive gait's: 1.0 is walking with
the device doing nothing). An experiment does not see it; it sees samples over the trial's evaluation
time, ``duration`` seconds of walking, and an estimator turns them into a number. Everything here is pure:
the randomness comes from the numpy Generator passed in, and the participant's state across trials
(the last condition's level, the time spent in the device) is a value, :class:`MeasurementState`.

**Respirometry** (``"metabolic"``). Breath-by-breath samples every ``breath_period`` s with independent
Gaussian noise ``breath_noise`` (in units of the passive level), around the body's response to the
change of condition: first order, ``y(t) = y + (y0 - y) exp(-t / tau)`` with ``y0`` the level at the
end of the previous trial and ``tau = 42 s`` (Selinger & Donelan 2014, J Appl Physiol 117:1406-1415,
"Estimating instantaneous energetic cost during non-steady-state gait": a first-order model with a
time constant of about 42 s). A short trial therefore measures a mix of the previous and the
present condition. Estimators:

* ``"first_order"`` (default): the least-squares fit of that response with ``tau`` known and ``y0`` and
  ``y`` free (Selinger & Donelan 2014; Zhang et al. 2017, Science, 2-min trials); unbiased, its
  noise grows as the evaluation time shortens;
* ``"last"``: the mean of the samples in the last part of the trial, its second half by default
  or the last ``window`` s (``window=60``: the steady-state protocol's "mean of the last minute", at most
  half the evaluation time); less noisy, biased toward the previous condition when the trial is short
  against ``tau``.

**Joint torques** (``"torque"``, the paper's cost). Inverse dynamics or the device's sensors give one
value per stride (``stride_time`` s) with Gaussian noise ``stride_noise``; the first ``settle_time`` s
after a change are discarded (the gait settles within a few strides), the rest are averaged. No body
lag, so it is faster and less noisy.

**Adaptation** (optional, ``adaptation > 0``): a participant new to the device walks with a cost
``adaptation`` higher (relative), decaying as ``exp(-exposure / adaptation_time)`` with the time already
walked in the device (evaluated at the middle of each trial). Poggensee & Collins 2021 (Sci.
Robot. 6, eabf1078) found that benefits of ankle-exoskeleton assistance kept growing over more than
an hour of training; the default ``adaptation_time = 1800 s`` is our assumption of that order.

The noise figures (``breath_noise = 0.2``, ``stride_noise = 0.05``) are our assumptions, of the order
of breath-by-breath and stride-to-stride variability, and are parameters: the checks test the model
against whatever is configured. An instrument does not read a negative cost: an estimate below 0 (a
Gaussian tail, likelier with large noises) is reported as 0, so a measured reward is never positive.

**Log-normal cost noise** (:class:`LogNormalCost`, ``"lognormal"``): an untimed measurement of the
torque cost (11) with multiplicative log-normal noise of relative std ``rel_std``; the measured cost
stays positive, so the reward stays negative.

:func:`measurement_model` makes a model from a name and its options, the one place a user's
measurement settings are checked; :data:`MAX_EVALUATION_TIME` bounds a trial's evaluation time.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError, ArgumentTypeError
from .validation import one_of, real, show

__all__ = [
    "BOUNDS",
    "ESTIMATORS",
    "KINDS",
    "MAX_EVALUATION_TIME",
    "MAX_NOISE",
    "NAMES",
    "LogNormalCost",
    "Measurement",
    "MeasurementModel",
    "MeasurementState",
    "measure",
    "measurement_model",
    "predicted_std",
]

#: The timed measurements of :class:`MeasurementModel`.
KINDS = ("metabolic", "torque")
#: Every measurement's name (:func:`measurement_model`).
NAMES = (*KINDS, "lognormal")
ESTIMATORS = ("first_order", "last")
#: The longest evaluation time of one trial [s]: an hour of walking (Zhang et al. 2017 used 2 min).
MAX_EVALUATION_TIME = 3600.0
#: :class:`LogNormalCost`'s ``rel_std`` lies in [0, MAX_NOISE): a relative std of 50 % or more is no measurement.
MAX_NOISE = 0.5
#: The bounds of :class:`MeasurementModel`'s numeric fields but ``tau``: name -> (low, high) (closed).
BOUNDS = {
    "breath_period": (0.5, 20.0),
    "breath_noise": (0.0, 2.0),
    "stride_time": (0.2, 5.0),
    "stride_noise": (0.0, 2.0),
    "settle_time": (0.0, 600.0),
    "adaptation": (0.0, 10.0),
    "adaptation_time": (1.0, 86400.0),
}


@dataclass(frozen=True)
class MeasurementModel:
    """A timed measurement's settings (all times in s, noises in units of the passive level), each
    bounded to what the model can mean (:data:`BOUNDS`, closed intervals):

    :param kind: "metabolic" (respirometry) or "torque" (joint torques)
    :param estimator: respirometry's estimator, "first_order" or "last"
    :param tau: time constant of the body's first-order metabolic response [s], in (0, 600]; with the
        "first_order" estimator at least ``breath_period`` (the fit needs the response to span a breath)
    :param breath_period: time between breaths [s] (about 20 breaths/min while walking), in [0.5, 20]
    :param breath_noise: std of one breath's sample, in [0, 2]
    :param window: the "last" estimator's averaging window [s] (at most half the evaluation time; None: the
        half), in [``breath_period``, :data:`MAX_EVALUATION_TIME`] (at least one breath)
    :param stride_time: time of one stride [s], in [0.2, 5] (the env sets two nominal step periods)
    :param stride_noise: std of one stride's torque cost, in [0, 2]
    :param settle_time: torque samples discarded after a change of condition [s], in [0, 600]
    :param adaptation: extra relative cost of a participant new to the device (0: off), in [0, 10]
    :param adaptation_time: time constant of getting used to the device [s], in [1, 86400]
    :raises ArgumentError: a value out of its bounds; :class:`~exo_gym.errors.ArgumentTypeError` one of the wrong kind
    """

    kind: str = "metabolic"
    estimator: str = "first_order"
    tau: float = 42.0
    breath_period: float = 3.0
    breath_noise: float = 0.2
    window: float | None = None
    stride_time: float = 1.1
    stride_noise: float = 0.05
    settle_time: float = 5.0
    adaptation: float = 0.0
    adaptation_time: float = 1800.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", one_of("kind", self.kind, KINDS))
        object.__setattr__(self, "estimator", one_of("estimator", self.estimator, ESTIMATORS))
        for name, (low, high) in BOUNDS.items():
            object.__setattr__(self, name, real(name, getattr(self, name), low=low, high=high))
        low = self.breath_period if self.estimator == "first_order" else 0.0
        object.__setattr__(self, "tau", real("tau", self.tau, low=low, low_open=low == 0.0, high=600.0))
        if self.window is not None:
            object.__setattr__(self, "window", real("window", self.window, low=self.breath_period, high=MAX_EVALUATION_TIME))

    def replace(self, **changes: object) -> MeasurementModel:
        return replace(self, **changes)

    @property
    def min_duration(self) -> float:
        """The shortest evaluation time that gives an estimate [s]: two breaths, or one stride after settling."""
        if self.kind == "metabolic":
            return 2 * self.breath_period
        return self.settle_time + self.stride_time

    def check_duration(self, name: str, seconds: object, stride_time: float | None = None) -> float:
        """``seconds`` as a float if it is a usable evaluation time of this model, in [:attr:`min_duration`,
        :data:`MAX_EVALUATION_TIME`] (with a stride of ``stride_time`` s, the task's, for torques).

        :raises ArgumentError: out of bounds (naming ``name``); :class:`~exo_gym.errors.ArgumentTypeError` not a real
        """
        model = self if stride_time is None else self.replace(stride_time=stride_time)
        return real(name, seconds, low=model.min_duration, high=MAX_EVALUATION_TIME)


@dataclass(frozen=True)
class LogNormalCost:
    """An untimed measurement of the torque cost with multiplicative log-normal noise.

    :param rel_std: the relative standard deviation of a measured cost, in [0, :data:`MAX_NOISE`)
    :raises ArgumentError: out of bounds; :class:`~exo_gym.errors.ArgumentTypeError` not a real
    """

    rel_std: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rel_std", real("rel_std", self.rel_std, low=0.0, high=MAX_NOISE, high_open=True))

    def measure(self, cost: float, rng: np.random.Generator) -> float:
        """One measurement of ``cost`` > 0: ``cost * exp(s z - s^2 / 2)``, ``s^2 = log(1 + rel_std^2)``,
        z ~ N(0, 1) (mean ``cost``, relative std ``rel_std``); never negative."""
        s2 = math.log1p(self.rel_std * self.rel_std)
        return float(cost * math.exp(math.sqrt(s2) * rng.standard_normal() - 0.5 * s2))


def measurement_model(
    measurement: MeasurementModel | LogNormalCost | str | None, options: Mapping[str, Any] | None = None
) -> MeasurementModel | LogNormalCost | None:
    """A measurement model from a model, or from a name of :data:`NAMES` and the model's fields.

    :param measurement: None (no measurement), a :class:`MeasurementModel` or :class:`LogNormalCost`, or
        ``"metabolic"``, ``"torque"`` (a :class:`MeasurementModel` of that kind) or ``"lognormal"``
    :param options: with a name only: the model's fields to change (``breath_noise``, ``estimator``,
        ``rel_std``, ...; not ``kind``, the name's, nor ``stride_time``, the task's)
    :raises ArgumentError: an unknown name or field, or options without a name; a field's own error
    :raises ArgumentTypeError: a measurement or options of the wrong kind
    """
    if options is not None and not isinstance(options, Mapping):
        raise ArgumentTypeError(f"measurement_options must be a dict of the measurement's fields, got "
                                f"{type(options).__name__} {show(options)}")
    options = dict(options or {})
    if measurement is None or isinstance(measurement, (MeasurementModel, LogNormalCost)):
        if options:
            raise ArgumentError("measurement_options need measurement= given by name ('metabolic', 'torque' or "
                                "'lognormal'); a model object has its fields already")
        return measurement
    if not isinstance(measurement, str):
        raise ArgumentTypeError(f"measurement must be None, a name of {list(NAMES)}, a MeasurementModel or a "
                                f"LogNormalCost, got {type(measurement).__name__} {show(measurement)}")
    name = one_of("measurement", measurement, NAMES)
    cls = LogNormalCost if name == "lognormal" else MeasurementModel
    reserved = [k for k in ("kind", "stride_time") if k in options]
    if reserved:
        raise ArgumentError(f"measurement_options {reserved} are set by the env ('kind' is the measurement's name, "
                            "'stride_time' the task's two nominal step periods)")
    known = {f.name for f in fields(cls)} - {"kind", "stride_time"}
    unknown = [k for k in options if k not in known]
    if unknown:
        raise ArgumentError(f"measurement_options: unknown field(s) {', '.join(map(show, unknown))} of a {name} "
                            f"measurement; known: {sorted(known)}")
    return LogNormalCost(**options) if name == "lognormal" else MeasurementModel(kind=name, **options)


@dataclass(frozen=True)
class MeasurementState:
    """The participant between trials.

    :param level: the body's cost level at the end of the last trial (1.0: the passive gait)
    :param exposure: time walked in the device so far [s]
    """

    level: float = 1.0
    exposure: float = 0.0


@dataclass(frozen=True)
class Measurement:
    """One trial's measurement.

    :param estimate: the estimated level (the measured normalised cost), never below 0
    :param std: the estimator's predicted noise std at this duration (steady state)
    :param true_level: the participant's true level during the trial (adaptation included)
    :param duration: evaluation time [s]
    :param n_samples: breaths or strides used
    :param state: the participant after the trial
    """

    estimate: float
    std: float
    true_level: float
    duration: float
    n_samples: int
    state: MeasurementState


def _check(model: MeasurementModel, level: float, state: MeasurementState, duration: float) -> float:
    if not isinstance(model, MeasurementModel):
        raise ArgumentTypeError(f"model must be a MeasurementModel, got {type(model).__name__}")
    if not isinstance(state, MeasurementState):
        raise ArgumentTypeError(f"state must be a MeasurementState, got {type(state).__name__}")
    real("true_level", level, low=0.0)
    duration = real("duration", duration, low=0.0, low_open=True, high=MAX_EVALUATION_TIME)
    if duration < model.min_duration:
        raise ArgumentError(f"duration must be at least {model.min_duration:g} s for a {model.kind} estimate, got {duration!r}")
    return duration


def _breath_times(model: MeasurementModel, duration: float) -> NDArray[np.float64]:
    n = int(math.floor(duration / model.breath_period + 1e-9))
    return model.breath_period * np.arange(1, n + 1, dtype=float)


def _fit_design(model: MeasurementModel, t: NDArray[np.float64]) -> NDArray[np.float64]:
    e = np.exp(-t / model.tau)
    return np.column_stack([1.0 - e, e])  # columns: steady level y, start level y0


def _last_mask(model: MeasurementModel, t: NDArray[np.float64], duration: float) -> NDArray[np.bool_]:
    w = duration / 2 if model.window is None else min(model.window, duration / 2)
    return t > duration - w + 1e-9  # breaths after the window opens


def _stride_count(model: MeasurementModel, duration: float) -> int:
    return int(math.floor((duration - model.settle_time) / model.stride_time + 1e-9))


def predicted_std(model: MeasurementModel, duration: float) -> float:
    """The estimator's noise std for a trial measured for ``duration`` s (units of the passive level)."""
    duration = _check(model, 1.0, MeasurementState(), duration)
    if model.kind == "torque":
        return model.stride_noise / math.sqrt(_stride_count(model, duration))
    t = _breath_times(model, duration)
    if model.estimator == "last":
        return model.breath_noise / math.sqrt(int(np.count_nonzero(_last_mask(model, t, duration))))
    x = _fit_design(model, t)
    return model.breath_noise * math.sqrt(float(np.linalg.inv(x.T @ x)[0, 0]))


def measure(
    model: MeasurementModel,
    true_level: float,
    state: MeasurementState,
    duration: float,
    rng: np.random.Generator,
) -> Measurement:
    """Measure a condition of true level ``true_level`` for ``duration`` s of walking.

    :param model: the measurement's settings
    :param true_level: the condition's noise-free cost over the passive gait's (dimensionless)
    :param state: the participant before the trial (the previous condition's level, exposure)
    :param duration: evaluation time [s], at least ``model.min_duration``
    :param rng: the source of the noise
    :return: the estimate, its predicted std, and the participant's state afterwards
    """
    duration = _check(model, true_level, state, duration)
    if not isinstance(rng, np.random.Generator):
        raise ArgumentTypeError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    y = float(true_level) * (1.0 + model.adaptation * math.exp(-(state.exposure + duration / 2) / model.adaptation_time))
    after = MeasurementState(level=y, exposure=state.exposure + duration)
    if model.kind == "torque":
        n = _stride_count(model, duration)
        samples = y + model.stride_noise * rng.standard_normal(n)
        return Measurement(max(0.0, float(np.mean(samples))), predicted_std(model, duration), y, duration, n, after)
    t = _breath_times(model, duration)
    body = y + (state.level - y) * np.exp(-t / model.tau)
    samples = body + model.breath_noise * rng.standard_normal(t.size)
    after = replace(after, level=float(y + (state.level - y) * math.exp(-duration / model.tau)))
    if model.estimator == "last":
        mask = _last_mask(model, t, duration)
        estimate, n = float(np.mean(samples[mask])), int(np.count_nonzero(mask))
    else:
        coef, *_ = np.linalg.lstsq(_fit_design(model, t), samples, rcond=None)
        estimate, n = float(coef[0]), int(t.size)
    return Measurement(max(0.0, estimate), predicted_std(model, duration), y, duration, n, after)
