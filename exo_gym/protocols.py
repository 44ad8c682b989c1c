"""The hooks an agent or a runner may call on an env beyond Gymnasium's API, as a typed protocol.

:class:`ExperimentEnv` is what :func:`~agents.common.runner.run` looks for on ``env.unwrapped`` (an ``isinstance``
check, so any env class that has these members qualifies, without inheriting from anything):
:class:`exo_gym.env.EnergyShapingEnv` implements it, and so do the benchmark's replaying wrapper and the
tests' toy env.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

from .measurement import LogNormalCost, MeasurementModel

__all__ = ["ExperimentEnv"]


@runtime_checkable
class ExperimentEnv(Protocol):
    """An env whose trials are an experiment: a measurement, per-trial evaluation times, a participant
    and the warm-start rule of Algorithms 1 and 2."""

    @property
    def measurement(self) -> MeasurementModel | LogNormalCost | None:
        """What a trial measures: a timed :class:`~exo_gym.measurement.MeasurementModel`, an untimed
        :class:`~exo_gym.measurement.LogNormalCost`, or None (the noise-free model)."""
        ...

    def set_evaluation_time(self, seconds: float) -> None:
        """Evaluate the next trial only for ``seconds`` s of walking (a timed measurement only)."""
        ...

    def commit_warm_start(self) -> None:
        """Make the last trial's converged state the start of the following trials, if it was feasible."""
        ...

    def restore_experiment(self, info: Mapping[str, Any]) -> None:
        """Put the participant in the state after a stored trial (its ``info``), as when resuming by replay."""
        ...
