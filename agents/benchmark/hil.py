"""The hil track (``exo-gym bench hil``): optimisers against a measured participant, judged in experiment minutes.

Every agent runs at every evaluation time of ``--evaluation-times`` (one cell per agent, time, strategy
and seed, labelled ``agent@60s``) on ``gym.make(..., measurement=M, evaluation_time=T)`` for a budget of
``--minutes`` of experiment (``ceil(60 * minutes / T)`` trials; ``adaptive-cmaes`` gets ``base_time=T``
and ``extend_time=2T`` unless its kwargs say otherwise, and as many trials, so it covers at least the
time budget). One more cell per strategy, ``cmaes@reference``, optimises the noise-free objective (the
same measurement without noise or lag) for ``reference_budget`` trials, so the noise-free optimum is
known better than the noisy runs alone would find it.

The track's report (``hil.md``) is :mod:`.hil_report`, its runs read back by :mod:`.hil_results`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from exo_gym.errors import ArgumentError
from exo_gym.measurement import measurement_model
from exo_gym.validation import integer

from .config import CellSpec, TrackConfig, check_strategies
from .schedule import expected_cost, longest_first

__all__ = ["HIL_PRESETS", "NOISE_FREE", "REFERENCE", "HilConfig"]

#: The label suffix of the noise-free reference cells (``cmaes@reference``).
REFERENCE = "reference"
#: The measurement options of the reference cells: the same measurement without noise or lag.
NOISE_FREE = {"breath_noise": 0.0, "stride_noise": 0.0, "tau": 1e-6, "settle_time": 0.0, "estimator": "last"}


@dataclass(frozen=True, kw_only=True)
class HilConfig(TrackConfig):
    """The hil track: optimisers against a measured participant, with a budget of experiment time.

    :param agents: registered agent names (``agents.available()``)
    :param measurement: "metabolic" or "torque"
    :param evaluation_times: fixed evaluation times of the runs [s]
    :param minutes: experiment time per run [min]
    :param measurement_options: :class:`exo_gym.measurement.MeasurementModel` fields
    :param reference_budget: trials of the noise-free reference CMA-ES per strategy (0: none)
    """

    agents: tuple[str, ...]
    measurement: str = "metabolic"
    evaluation_times: tuple[float, ...] = (60.0, 120.0)
    minutes: float = 30.0
    measurement_options: Mapping[str, Any] = field(default_factory=dict)
    reference_budget: int = 120

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.agents or len(set(self.agents)) != len(self.agents):
            raise ArgumentError(f"agents: at least one, none repeated, got {list(self.agents)}")
        unknown = set(self.agent_kwargs) - set(self.agents) - {"cmaes"}  # cmaes: also the reference cells'
        if unknown:
            raise ArgumentError(f"agent_kwargs for agents not in the benchmark: {sorted(unknown)}")
        if self.measurement not in ("metabolic", "torque"):
            raise ArgumentError(f"measurement must be 'metabolic' or 'torque', got {self.measurement!r}")
        if not self.evaluation_times or any(not (math.isfinite(t) and t > 0) for t in self.evaluation_times):
            raise ArgumentError(f"evaluation_times must be positive seconds, got {self.evaluation_times!r}")
        model = measurement_model(self.measurement, self.measurement_options)  # every option checked, once
        for t in self.evaluation_times:  # against the model's bounds (each env checks its task's stride too)
            model.check_duration("evaluation_times", t)
        if not (math.isfinite(self.minutes) and self.minutes > 0):
            raise ArgumentError(f"minutes must be a positive number, got {self.minutes!r}")
        too_long = [t for t in self.evaluation_times if t > 60.0 * self.minutes]
        if too_long:  # not a single trial would fit the time budget
            raise ArgumentError(f"evaluation_times: {', '.join(f'{t:g}' for t in too_long)} s is longer than the "
                                f"experiment time of a run ({self.minutes:g} min): no trial fits")
        integer("reference_budget", self.reference_budget, low=0)
        check_strategies(self.strategies)

    def cells(self) -> list[CellSpec]:
        env = {**dict(self.env_kwargs), "measurement": self.measurement}
        if self.measurement_options:
            env["measurement_options"] = dict(self.measurement_options)
        out = []
        for s in self.strategies:
            if self.reference_budget:
                ref_env = {**env, "measurement_options": {**dict(self.measurement_options), **NOISE_FREE}}
                out.append(CellSpec(f"cmaes@{REFERENCE}", s, int(self.seeds[0]), self.reference_budget,
                                    dict(self.agent_kwargs.get("cmaes", {})), ref_env, self.env_id))
            for a in self.agents:
                for t in self.evaluation_times:
                    kwargs = dict(self.agent_kwargs.get(a, {}))
                    if a == "adaptive-cmaes":
                        kwargs = {"base_time": float(t), "extend_time": 2.0 * float(t), **kwargs}
                    budget = math.ceil(60.0 * self.minutes / t - 1e-9)
                    for seed in self.seeds:
                        out.append(CellSpec(f"{a}@{t:g}s", s, int(seed), budget, kwargs,
                                            {**env, "evaluation_time": float(t)}, self.env_id))
        return longest_first(out, expected_cost)  # the longest expected runs first

#: ``quick``: the pipeline in about a minute of CPU (strategy 3, 2 seeds, 6-step trials, a cheaper BO); its results
#: are shipped as reference data and do not change. With 2 seeds its intervals are the seeds' range.
#:
#: ``paper``: the track at full size, kept whole because it fits the hour: CMA-ES, the paper's GP-BO (skopt's
#: defaults) and adaptive-cmaes on strategies 3, 5 and 6 (4, 8 and 24 parameters), each at 30, 60 and 120 s
#: evaluations for an hour of experiment, 6 seeds, and a 300-trial noise-free reference per strategy: 165 runs,
#: 12 240 trials. Measured CPU time per run (whole single-run ``exo-gym bench hil`` processes less a one-trial
#: process's 4 s; the machine was loaded, so CPU rather than wall): bo@30s 81 / 102 / 101 s on strategies 3 / 5 / 6,
#: bo@60s 39 s on 6, cmaes@30s 11 s, adaptive-cmaes@30s 12 s, the reference 27 s: about 56 CPU-minutes by
#: :func:`.schedule.expected_cost` (calibrated on these runs), 28 min on 2 workers scheduled longest first. It keeps
#: what the track measures: 6 seeds (the winner's curse and every interval are over seeds), the three evaluation
#: times (many short noisy trials against few long ones is the track's question) and BO as the paper ran it.
HIL_PRESETS: dict[str, HilConfig] = {
    "quick": HilConfig(
        agents=("cmaes", "bo", "adaptive-cmaes"), strategies=("3",), seeds=(0, 1),
        agent_kwargs={"cmaes": {"popsize": 6}, "adaptive-cmaes": {"popsize": 6},
                      "bo": {"n_initial_points": 6, "acq_func": "EI", "acq_optimizer": "sampling"}},
        env_kwargs={"trial": {"n_steps": 6}}, measurement="metabolic", evaluation_times=(60.0, 120.0), minutes=30.0,
        reference_budget=100, preset="hil-quick",
    ),
    "paper": HilConfig(
        agents=("cmaes", "bo", "adaptive-cmaes"), strategies=("3", "5", "6"), seeds=(0, 1, 2, 3, 4, 5),
        measurement="metabolic", evaluation_times=(30.0, 60.0, 120.0), minutes=60.0, reference_budget=300,
        preset="hil-paper",
    ),
}
