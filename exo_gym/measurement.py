"""What a human-in-the-loop experiment measures of a trial: respirometry or joint torques, in minutes.

A trial's true cost is a dimensionless *level* (the cost over the passive gait's: 1.0 is walking with
the device doing nothing). An experiment does not see it; it sees samples over an evaluation of
``duration`` seconds of walking, and an estimator turns them into a number. Everything here is pure:
the randomness comes from the numpy Generator passed in, and the participant's state across trials
(the last condition's level, the time spent in the device) is a value, :class:`MeasurementState`.

**Respirometry** (``"metabolic"``). Breath-by-breath samples every ``breath_period`` s with independent
Gaussian noise ``breath_noise`` (in units of the passive level), around the body's response to the
change of condition: first order, ``y(t) = y + (y0 - y) exp(-t / tau)`` with ``y0`` the level at the
end of the previous trial and ``tau = 42 s`` (Selinger & Donelan 2014, J Appl Physiol 117:1406-1415,
"Estimating instantaneous energetic cost during non-steady-state gait": a first-order model with a
time constant of about 42 s). A short evaluation therefore measures a mix of the previous and the
present condition. Estimators:

* ``"first_order"`` (default): the least-squares fit of that response with ``tau`` known and ``y0`` and
  ``y`` free (Selinger & Donelan 2014; Zhang et al. 2017, Science, 2-min evaluations); unbiased, its
  noise grows as the evaluation shortens;
* ``"last"``: the mean of the samples in the last part of the evaluation, its second half by default
  or the last ``window`` s (``window=60``: the steady-state protocol's "mean of the last minute", at most
  half the evaluation); less noisy, biased toward the previous condition when the evaluation is short
  against ``tau``.

**Joint torques** (``"torque"``, the paper's cost). Inverse dynamics or the device's sensors give one
value per stride (``stride_time`` s) with Gaussian noise ``stride_noise``; the first ``settle_time`` s
after a change are discarded (the gait settles within a few strides), the rest are averaged. No body
lag, so it is faster and less noisy.

**Adaptation** (optional, ``adaptation > 0``): a participant new to the device walks with a cost
``adaptation`` higher (relative), decaying as ``exp(-exposure / adaptation_time)`` with the time already
walked in the device (evaluated at the middle of each evaluation). Poggensee & Collins 2021 (Sci.
Robot. 6, eabf1078) found that benefits of ankle-exoskeleton assistance kept growing over more than
an hour of training; the default ``adaptation_time = 1800 s`` is our assumption of that order.

The noise figures (``breath_noise = 0.2``, ``stride_noise = 0.05``) are our assumptions, of the order
of breath-by-breath and stride-to-stride variability, and are parameters: the checks test the model
against whatever is configured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError, ArgumentTypeError
from .validation import positive, real

__all__ = [
    "ESTIMATORS",
    "KINDS",
    "Measurement",
    "MeasurementModel",
    "MeasurementState",
    "measure",
    "predicted_std",
]

KINDS = ("metabolic", "torque")
ESTIMATORS = ("first_order", "last")


@dataclass(frozen=True)
class MeasurementModel:
    """The measurement's settings (all times in s, noises in units of the passive level).

    :param kind: "metabolic" (respirometry) or "torque" (joint torques)
    :param estimator: respirometry's estimator, "first_order" or "last"
    :param tau: time constant of the body's first-order metabolic response [s]
    :param breath_period: time between breaths [s] (about 20 breaths/min while walking)
    :param breath_noise: std of one breath's sample
    :param window: the "last" estimator's averaging window [s] (at most half the evaluation; None: the half)
    :param stride_time: time of one stride [s] (the env passes two nominal step periods)
    :param stride_noise: std of one stride's torque cost
    :param settle_time: torque samples discarded after a change of condition [s]
    :param adaptation: extra relative cost of a participant new to the device (0: off)
    :param adaptation_time: time constant of getting used to the device [s]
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
        if self.kind not in KINDS:
            raise ArgumentError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if self.estimator not in ESTIMATORS:
            raise ArgumentError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if self.window is not None:
            positive("window", self.window)
        for name in ("tau", "breath_period", "stride_time", "adaptation_time"):
            positive(name, getattr(self, name))
        for name in ("breath_noise", "stride_noise", "settle_time", "adaptation"):
            positive(name, getattr(self, name), zero=True)

    def replace(self, **changes: object) -> MeasurementModel:
        return replace(self, **changes)

    @property
    def min_duration(self) -> float:
        """The shortest evaluation that gives an estimate [s]: two breaths, or one stride after settling."""
        if self.kind == "metabolic":
            return 2 * self.breath_period
        return self.settle_time + self.stride_time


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
    """One evaluation's outcome.

    :param estimate: the estimated level (the measured normalised cost)
    :param std: the estimator's predicted noise std at this duration (steady state)
    :param true_level: the participant's true level during the evaluation (adaptation included)
    :param duration: evaluation time [s]
    :param n_samples: breaths or strides used
    :param state: the participant after the evaluation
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
    real("true_level", level)
    duration = positive("duration", duration)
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
    """The estimator's noise std for an evaluation of ``duration`` s (units of the passive level)."""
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
    :param state: the participant before the evaluation (the previous condition's level, exposure)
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
        return Measurement(float(np.mean(samples)), predicted_std(model, duration), y, duration, n, after)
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
    return Measurement(estimate, predicted_std(model, duration), y, duration, n, after)
