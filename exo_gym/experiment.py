"""The env's human-in-the-loop experiment: which measurement, how long each evaluation, the participant.

:class:`Experiment` turns a trial's noise-free result into what the experimenter sees (the reward is
the measured normalised cost) and what the benchmark needs to judge true progress (``true_reward``,
``true_reduction``), and keeps the simulated experiment clock. The measurement itself is
:mod:`exo_gym.measurement`.

* ``measurement=None`` (default): the reward is the trial's noise-free score, as without this module;
  ``experiment_time`` is the simulated walking time of the trial (its completed steps times the step
  period), ``evaluation_time`` is 0.
* ``"metabolic"``: the objective is the metabolic cost of the scored step over the passive gait's
  (``exo_gym.metabolic``), measured by respirometry; ``"torque"``: the paper's torque cost (11) over the
  passive gait's, measured per stride. Each trial takes ``evaluation_time`` s of experiment (default
  120 s for respirometry, after the 2-min evaluations of Zhang et al. 2017, Science; 20 s for torques).
* An infeasible trial (the participant would fall, or the gait is unstable) keeps the env's graded
  penalty as its reward, unmeasured; it still takes the evaluation time, walked with the device off
  (the participant's level moves toward the passive gait's).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import ArgumentError, ArgumentTypeError
from .measurement import KINDS, MeasurementModel, MeasurementState, measure, predicted_std
from .trial import TrialResult
from .validation import one_of, real, show

__all__ = ["DEFAULT_EVALUATION_TIME", "Experiment"]

#: Default evaluation time per measurement [s].
DEFAULT_EVALUATION_TIME = {"metabolic": 120.0, "torque": 20.0}


class Experiment:
    """The measurement settings, the next trial's evaluation time and the participant's state.

    :param measurement: None, "metabolic" or "torque"
    :param evaluation_time: seconds of walking per trial (default :data:`DEFAULT_EVALUATION_TIME`)
    :param options: :class:`~exo_gym.measurement.MeasurementModel` fields to change (``estimator``,
        ``breath_noise``, ``tau``, ``adaptation``, ...); ``kind`` and ``stride_time`` are set here
    """

    def __init__(
        self,
        measurement: str | None = None,
        evaluation_time: float | None = None,
        options: Mapping[str, Any] | None = None,
    ) -> None:
        if measurement is not None:
            measurement = one_of("measurement", measurement, KINDS)
        if options is not None and not isinstance(options, Mapping):
            raise ArgumentTypeError(f"measurement_options must be a dict of MeasurementModel fields, got {show(options)}")
        options = dict(options or {})
        if measurement is None and (options or evaluation_time is not None):
            raise ArgumentError("evaluation_time and measurement_options need measurement='metabolic' or 'torque'")
        reserved = {"kind", "stride_time"} & set(options)
        if reserved:
            raise ArgumentError(f"measurement_options {sorted(reserved)} are set by the env")
        self.kind = measurement
        self.model: MeasurementModel | None = None
        if measurement is not None:
            try:
                self.model = MeasurementModel(kind=measurement, **options)
            except TypeError as exc:
                raise ArgumentError(f"measurement_options: {exc}") from exc
        self.evaluation_time = 0.0 if measurement is None else DEFAULT_EVALUATION_TIME[measurement]
        if evaluation_time is not None:
            self.evaluation_time = self._checked_time(evaluation_time)
        self.state = MeasurementState()
        self._next_time: float | None = None

    def _checked_time(self, seconds: Any) -> float:
        if self.model is None:
            raise ArgumentError("evaluation_time needs measurement='metabolic' or 'torque'")
        return real("evaluation_time", seconds, low=self.model.min_duration)

    def set_evaluation_time(self, seconds: float) -> None:
        """Evaluate the next trial (only) for ``seconds`` s instead of ``evaluation_time``."""
        self._next_time = self._checked_time(seconds)

    def new_participant(self) -> None:
        """A fresh participant: at the passive level, never walked in the device."""
        self.state = MeasurementState()
        self._next_time = None

    def restore(self, info: Mapping[str, Any]) -> None:
        """Set the participant's state to the one after a stored trial (``info`` of that trial)."""
        self.state = MeasurementState(float(info["participant_level"]), float(info["participant_exposure"]))
        self._next_time = None

    def observe(self, r: TrialResult, stride_time: float, rng: np.random.Generator) -> tuple[float, dict[str, Any]]:
        """The reward the experimenter sees and the experiment's info keys for trial ``r``.

        :param r: the trial's noise-free result
        :param stride_time: the nominal stride (two steps) of the task [s]
        :param rng: the env's ``np_random``
        """
        duration, self._next_time = (self._next_time or self.evaluation_time), None
        if self.model is None:
            period = r.period if math.isfinite(r.period) and r.period > 0 else stride_time / 2
            return float(r.score), self._info("none", 0.0, r.steps_completed * period, r.score, r.reduction, 0.0)
        model = self.model.replace(stride_time=stride_time)
        true_level = self._true_level(r)
        if true_level is None:  # infeasible: the penalty is seen, the participant walks passively meanwhile
            self.state = measure(model, 1.0, self.state, duration, rng).state
            return float(r.score), self._info(self.kind, duration, duration, r.score, _finite(r.reduction), 0.0)
        m = measure(model, true_level, self.state, duration, rng)
        self.state = m.state
        info = self._info(self.kind, duration, duration, -true_level, 1.0 - true_level, predicted_std(model, duration))
        info["measured_level"] = m.estimate
        passive = r.passive_cost if self.kind == "torque" else r.passive_metabolic.per_kg_m
        info["measured_cost"] = float(m.estimate * passive)
        return -m.estimate, info

    def _true_level(self, r: TrialResult) -> float | None:
        if not r.feasible:
            return None
        if self.kind == "torque":
            return float(r.cost / r.passive_cost)
        e, e0 = r.metabolic.per_kg_m if r.metabolic else math.nan, r.passive_metabolic.per_kg_m
        return float(e / e0) if math.isfinite(e) and e0 > 0 else None

    def _info(self, kind: str, evaluation: float, elapsed: float, true_reward: float, true_reduction: float,
              std: float) -> dict[str, Any]:
        return {
            "measurement": kind,
            "evaluation_time": float(evaluation),
            "experiment_time": float(elapsed),
            "true_reward": float(true_reward),
            "true_reduction": _finite(true_reduction),
            "measured_level": -float(true_reward),
            "measurement_std": float(std),
            "participant_level": float(self.state.level),
            "participant_exposure": float(self.state.exposure),
        }


def _finite(x: float) -> float:
    return float(x) if math.isfinite(x) else -math.inf
