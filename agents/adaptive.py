"""``adaptive-cmaes``: CMA-ES that chooses each candidate's evaluation time (adaptive sampling).

After Martin & Collins (2026), who let the evaluation time of each CMA-ES candidate depend on how
promising it looks, instead of a fixed time for all. Our rule, for a measured (noisy) env:

1. every candidate is first measured for ``base_time`` s;
2. if that measurement is feasible and better than the ``mu``-th best final estimate of the previous
   generation (the worst reward that would still have been selected as a parent; the passive gait's
   -1 in the first generation), it is *extended*: the participant keeps walking in the same condition
   for ``extend_time`` s more (the same action asked again: the env's participant state carries the
   body's response on, so the extension sees the condition in its steady state);
3. the candidate's final estimate is the inverse-variance weighted mean of its measurements
   (``info["measurement_std"]``; equal weights when the env reports none), and pycma is told the final
   estimates once the generation is complete.

Unpromising candidates thus cost ``base_time`` and the candidates that decide the selection get the
longer, less noisy measurement. The agent sets each trial's evaluation time through
``next_evaluation_time``, which :func:`~agents.common.runner.run` passes to the env's ``set_evaluation_time`` before
the step (single env only; an env without a measurement has no evaluation time, and the agent is then
plain CMA-ES with candidates re-asked when promising).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from exo_gym.errors import ArgumentError
from exo_gym.measurement import MAX_EVALUATION_TIME
from exo_gym.validation import real

from .cmaes import CMAES
from .common.base import feasible_of


class AdaptiveCMAES(CMAES):
    """CMA-ES (pycma) with per-candidate evaluation times; one action per ask.

    :param base_time: the evaluation time of every candidate's first trial [s], in (0, :data:`~exo_gym.measurement.MAX_EVALUATION_TIME`]
    :param extend_time: the extension of a promising candidate [s], in (0, MAX_EVALUATION_TIME]
    :param kwargs: :class:`agents.cmaes.CMAES` options (``seed``, ``popsize``, ``sigma0``, ``x0``, ...);
        ``algorithm1`` is not supported
    """

    name = "adaptive-cmaes"
    version = "1"

    def __init__(self, *, base_time: float = 60.0, extend_time: float = 120.0, **kwargs: Any) -> None:
        if kwargs.get("algorithm1"):
            raise ArgumentError("adaptive-cmaes does not support algorithm1 (it evaluates candidates more than once)")
        base_time, extend_time = (real(f"{name} [s]", value, low=0.0, low_open=True, high=MAX_EVALUATION_TIME)
                                  for name, value in (("base_time", base_time), ("extend_time", extend_time)))
        super().__init__(**kwargs)
        self.base_time = base_time
        self.extend_time = extend_time
        self.next_evaluation_time: float | None = None

    @property
    def options(self) -> dict[str, Any]:
        return {**super().options, "base_time": self.base_time, "extend_time": self.extend_time}

    @property
    def batch_size(self) -> int:
        return 1

    def _setup(self, batch_size: int | None) -> None:
        if batch_size not in (None, 1):
            raise ArgumentError("adaptive-cmaes decides each trial after the last one: use a single env")
        super()._setup(None)
        self._threshold = -1.0
        self._first: tuple[np.ndarray, float, float] | None = None  # (action, reward, std) awaiting extension
        self._finals: list[float] = []
        self.n_extended = 0
        self.next_evaluation_time = self.base_time

    def _ask(self, n: int, obs: np.ndarray | None) -> list[np.ndarray]:
        if n != 1:
            raise ArgumentError(f"adaptive-cmaes asks one action at a time, got ask({n})")
        if self._first is not None:
            self.next_evaluation_time = self.extend_time
            return [self._first[0].copy()]
        self.next_evaluation_time = self.base_time
        return super()._ask(1, obs)

    def _tell(self, actions: list[np.ndarray], rewards: list[float], infos: list[dict[str, Any]]) -> None:
        for a, r, info in zip(actions, rewards, infos):
            feasible = feasible_of(info)
            std = float(info.get("measurement_std", 0.0) or 0.0)
            if self._first is not None:
                _, r0, s0 = self._first
                self._first = None
                self._finish(a, _combine(r0, s0, r, std), feasible)
            elif feasible and r > self._threshold:
                self._first = (a.copy(), r, std)
                self.n_extended += 1
            else:
                self._finish(a, r, feasible)

    def _finish(self, a: np.ndarray, estimate: float, feasible: bool) -> None:
        self._fitness.append(self._score(a, estimate, feasible))
        self._finals.append(estimate if feasible else -math.inf)
        if feasible and (self._best is None or estimate > self._best[0]):
            self._best = (estimate, a.copy())
        if len(self._fitness) == self._popsize:
            mu = max(1, self._popsize // 2)
            self._threshold = sorted(self._finals, reverse=True)[mu - 1]
            self._finals = []
            self._end_generation()


def _combine(r0: float, s0: float, r1: float, s1: float) -> float:
    """Inverse-variance weighted mean of two measurements (equal weights without stds)."""
    if s0 > 0 and s1 > 0:
        w0, w1 = 1 / s0**2, 1 / s1**2
        return (w0 * r0 + w1 * r1) / (w0 + w1)
    return (r0 + r1) / 2
