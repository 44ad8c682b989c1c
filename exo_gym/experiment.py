"""The env's human-in-the-loop experiment: which measurement, each trial's evaluation time, the participant.

:class:`Experiment` turns a trial's noise-free result into what the experimenter sees (the reward is
the measured normalised cost) and what the benchmark needs to judge true progress (``true_reward``,
``true_reduction``), and keeps the simulated experiment clock. The measurement itself is
:mod:`exo_gym.measurement`.

* no measurement (default): the reward is the trial's noise-free score, as without this module;
  ``experiment_time`` is the simulated walking time of the trial (its completed steps times the step
  period), ``evaluation_time`` is 0; with :class:`~exo_gym.measurement.LogNormalCost` the same, but a
  feasible trial's cost is measured with that noise (the reward and ``measured_cost``).
* ``"metabolic"``: the objective is the metabolic cost of the scored step over the passive gait's
  (``exo_gym.metabolic``), measured by respirometry; ``"torque"``: the paper's torque cost (11) over the
  passive gait's, measured per stride. Each trial takes ``evaluation_time`` s of experiment (default
  120 s for respirometry, after the 2-min trials of Zhang et al. 2017, Science; 20 s for torques).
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
from .measurement import LogNormalCost, MeasurementModel, MeasurementState, measure, predicted_std
from .trial import TrialResult
from .validation import real, show

__all__ = ["DEFAULT_EVALUATION_TIME", "MAX_EXPOSURE", "MAX_LEVEL", "Experiment"]

#: Default evaluation time per measurement [s].
DEFAULT_EVALUATION_TIME = {"metabolic": 120.0, "torque": 20.0}
#: The bound of a restored participant's cost level over the passive gait's (:meth:`Experiment.restore`).
MAX_LEVEL = 100.0
#: The bound of a restored participant's time walked in the device [s] (about 30 years).
MAX_EXPOSURE = 1e9


class Experiment:
    """The measurement, the next trial's evaluation time and the participant's state.

    :param model: None (the noise-free model), a :class:`~exo_gym.measurement.MeasurementModel` (timed:
        respirometry or torques; its ``stride_time`` is set from each trial's task) or a
        :class:`~exo_gym.measurement.LogNormalCost` (untimed cost noise)
    :param evaluation_time: seconds of walking per trial, a timed model's only (default
        :data:`DEFAULT_EVALUATION_TIME`), in [the model's minimum with a stride of ``max_stride``,
        :data:`~exo_gym.measurement.MAX_EVALUATION_TIME`]
    :param max_stride: the longest stride [s] of the tasks the trials may walk (two nominal step periods),
        against which every evaluation time is checked when it is given
    :raises ArgumentError: an evaluation time out of bounds, or given without a timed model
    """

    def __init__(
        self,
        model: MeasurementModel | LogNormalCost | None = None,
        evaluation_time: float | None = None,
        max_stride: float = 2 * 2.0,
    ) -> None:
        if model is not None and not isinstance(model, (MeasurementModel, LogNormalCost)):
            raise ArgumentTypeError(f"model must be a MeasurementModel, a LogNormalCost or None, got {type(model).__name__}")
        self.model = model
        self.max_stride = float(max_stride)
        self.timed = isinstance(model, MeasurementModel)
        #: the measurement's kind ("metabolic", "torque"), None when untimed
        self.kind = model.kind if isinstance(model, MeasurementModel) else None
        self.evaluation_time = DEFAULT_EVALUATION_TIME[self.kind] if self.kind is not None else 0.0
        if evaluation_time is not None:
            self.evaluation_time = self.checked_time(evaluation_time)
        elif self.timed:
            self.evaluation_time = self.checked_time(self.evaluation_time)  # the default vs the task's stride
        self.state = MeasurementState()
        self._next_time: float | None = None

    def checked_time(self, seconds: Any) -> float:
        """``seconds`` as a float if it is a usable evaluation time (see ``evaluation_time``).

        :raises ArgumentError: out of bounds, or no timed measurement; :class:`~exo_gym.errors.ArgumentTypeError`: not a real
        """
        if not isinstance(self.model, MeasurementModel):
            raise ArgumentError("evaluation_time needs a timed measurement ('metabolic' or 'torque'), got "
                                f"{'none' if self.model is None else show(self.model)}")
        return self.model.check_duration("evaluation_time", seconds, self.max_stride)

    def set_evaluation_time(self, seconds: float) -> None:
        """Evaluate the next trial (only) for ``seconds`` s instead of ``evaluation_time``."""
        self._next_time = self.checked_time(seconds)

    def new_participant(self) -> None:
        """A fresh participant: at the passive level, never walked in the device."""
        self.state = MeasurementState()
        self._next_time = None

    def restore(self, info: Mapping[str, Any]) -> None:
        """Set the participant's state to the one after a stored trial (``info`` of that trial): its
        ``participant_level`` in [0, :data:`MAX_LEVEL`] and ``participant_exposure`` in [0, :data:`MAX_EXPOSURE`] s.

        :raises ArgumentError: a missing key or a value out of bounds; :class:`~exo_gym.errors.ArgumentTypeError`: not a dict
        """
        if not isinstance(info, Mapping):
            raise ArgumentTypeError(f"info must be a trial's info dict, got {type(info).__name__} {show(info)}")
        try:
            level, exposure = info["participant_level"], info["participant_exposure"]
        except KeyError as exc:
            raise ArgumentError(f"info has no {exc} (not a trial's info of this env)") from None
        self.state = MeasurementState(real("participant_level", level, low=0.0, high=MAX_LEVEL),
                                      real("participant_exposure", exposure, low=0.0, high=MAX_EXPOSURE))
        self._next_time = None

    def observe(self, r: TrialResult, stride_time: float, rng: np.random.Generator) -> tuple[float, dict[str, Any]]:
        """The reward the experimenter sees and the experiment's info keys for trial ``r`` (``measured_cost``
        and those of ``_info``).

        :param r: the trial's noise-free result
        :param stride_time: the nominal stride (two steps) of the task [s]
        :param rng: the env's ``np_random``
        """
        duration, self._next_time = (self._next_time or self.evaluation_time), None
        if not isinstance(self.model, MeasurementModel):
            period = r.period if math.isfinite(r.period) and r.period > 0 else stride_time / 2
            info = self._info("none", 0.0, r.steps_completed * period, r.score, r.reduction, 0.0)
            if self.model is None or not r.feasible:
                return float(r.score), {"measured_cost": _cost(r.cost), **info}
            measured = self.model.measure(r.cost, rng)
            return -measured / r.passive_cost, {"measured_cost": _cost(measured), **info}
        model = self.model.replace(stride_time=stride_time)
        true_level = self._true_level(r)
        if true_level is None:  # infeasible: the penalty is seen, the participant walks passively meanwhile
            self.state = measure(model, 1.0, self.state, duration, rng).state
            return float(r.score), {"measured_cost": _cost(r.cost),
                                    **self._info(self.kind, duration, duration, r.score, _finite(r.reduction), 0.0)}
        m = measure(model, true_level, self.state, duration, rng)
        self.state = m.state
        info = self._info(self.kind, duration, duration, -true_level, 1.0 - true_level, predicted_std(model, duration))
        info["measured_level"] = m.estimate
        passive = r.passive_cost if self.kind == "torque" else r.passive_metabolic.per_kg_m
        return -m.estimate, {"measured_cost": float(m.estimate * passive), **info}

    def _true_level(self, r: TrialResult) -> float | None:
        if not r.feasible:
            return None
        if self.kind == "torque":
            return float(r.cost / r.passive_cost)
        e, e0 = r.metabolic.per_kg_m if r.metabolic else math.nan, r.passive_metabolic.per_kg_m
        return float(e / e0) if math.isfinite(e) and e0 > 0 else None

    def _info(self, kind: str, evaluation_time: float, elapsed: float, true_reward: float, true_reduction: float,
              std: float) -> dict[str, Any]:
        return {
            "measurement": kind,
            "evaluation_time": float(evaluation_time),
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


def _cost(x: float) -> float:
    """A measured cost for the info: ``inf`` when it was not measured (the trial fell)."""
    return float(x) if math.isfinite(x) else math.inf
