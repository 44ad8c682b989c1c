"""The hil track's runs read back from a store: per run, the experiment clock and its choice's true and measured
reduction after each trial; r* per strategy from the noise-free reference.

* the **choice** after each trial is the feasible trial of best *measured* reward so far (what an
  experimenter would pick from the data), scored by its **true** reduction (``info["true_reduction"]``,
  1 - the noise-free cost over the passive gait's) and by its **measured** one (``1 + reward``); before
  the first feasible trial the participant walks passively: true reduction 0, and no choice to judge;
* the **budget** is the experiment time every run covers: the shortest run's span, rounded down to a minute;
* ``r*`` of a strategy is the best true reduction of the noise-free reference CMA-ES (``cmaes@reference``,
  :mod:`.hil`), a lower bound of the model's optimum.

:mod:`.hil_report` writes the report from these, :mod:`.hil_figures` draws its figures.
"""

from __future__ import annotations

import math
import os
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from exo_gym.errors import ExoGymError

from .analysis import agent_order, strategy_order
from .hil import REFERENCE

__all__ = ["HilResults", "HilRun", "NoHilRunsError", "load_hil", "time_to_target"]


class NoHilRunsError(ExoGymError, LookupError):
    """The results folder holds no trial of a measured hil run."""


@dataclass(frozen=True)
class HilRun:
    """One measured run: per trial, the experiment clock and its choice's true and measured reductions.

    :param label: the cell's label, ``agent@60s``
    :param strategy: the strategy's name
    :param seed: the run's seed
    :param minutes: (n,) experiment time at the end of each trial [min]
    :param recommended: (n,) true reduction of the choice after each trial (NaN before a feasible trial)
    :param measured: (n,) the choice's measured reduction (NaN before a feasible trial)
    :param complete: the run holds all the trials of its budget
    """

    label: str
    strategy: str
    seed: int
    minutes: np.ndarray
    recommended: np.ndarray
    measured: np.ndarray
    complete: bool = True

    @property
    def agent(self) -> str:
        return self.label.partition("@")[0]

    @property
    def evaluation_time(self) -> float:
        """The run's evaluation time [s] (from its label)."""
        return float(self.label.partition("@")[2].removesuffix("s"))

    def choice_at(self, minutes: float) -> tuple[float, float]:
        """(true, measured) reduction of the choice after ``minutes`` of experiment; NaN before a feasible trial."""
        k = int(np.searchsorted(self.minutes, minutes + 1e-9, side="right")) - 1
        if k < 0:
            return math.nan, math.nan
        return float(self.recommended[k]), float(self.measured[k])

    def delivered(self, minutes: float) -> float:
        """The true reduction the participant walks with after ``minutes``: the choice's, 0 (passive) before one."""
        true = self.choice_at(minutes)[0]
        return 0.0 if math.isnan(true) else true


@dataclass
class HilResults:
    """The hil numbers of one store.

    :param measurement: "metabolic" or "torque"
    :param measurement_options: the runs' measurement settings (given fields only)
    :param runs: the measured runs
    :param optimum: r* per strategy (only strategies with a reference run that walked feasibly)
    :param reference_trials: trials of the reference run per strategy
    :param trials: per strategy, (k, 2) measured and true reduction of every feasible measured trial
    :param statuses: runs by status (reference runs included)
    :param n_trials: trials stored (reference runs included)
    """

    measurement: str
    measurement_options: dict[str, Any]
    runs: list[HilRun]
    optimum: dict[str, float]
    reference_trials: dict[str, int]
    trials: dict[str, np.ndarray]
    statuses: Counter
    n_trials: int
    invocations: list[dict[str, Any]] = field(default_factory=list)

    @property
    def strategies(self) -> list[str]:
        return strategy_order(r.strategy for r in self.runs)

    @property
    def agents(self) -> list[str]:
        return agent_order(r.agent for r in self.runs)

    @property
    def evaluation_times(self) -> list[float]:
        return sorted({r.evaluation_time for r in self.runs})

    @property
    def labels(self) -> list[str]:
        """The runs' labels, by agent (the paper's order), then evaluation time."""
        return [f"{a}@{t:g}s" for a in self.agents for t in self.evaluation_times
                if any(r.label == f"{a}@{t:g}s" for r in self.runs)]

    @property
    def seeds(self) -> list[int]:
        return sorted({r.seed for r in self.runs})

    @property
    def budget_minutes(self) -> float:
        """The experiment time every run covers [min]: the shortest span, rounded down (at least 1)."""
        return max(1.0, math.floor(min(r.minutes[-1] for r in self.runs) + 1e-6))

    def group(self, strategy: str, label: str) -> list[HilRun]:
        return sorted((r for r in self.runs if r.strategy == strategy and r.label == label), key=lambda r: r.seed)


def load_hil(directory: str | os.PathLike[str]) -> HilResults:
    """The hil runs of ``directory``'s store (read-only).

    :raises NoStoreError: no store in the folder
    :raises NoHilRunsError: the store holds no trial of a measured run
    """
    from .store import Store

    with Store(directory, create=False, read_only=True) as store:
        cells = {c["unit_id"]: c for c in store.cells() if c["track"] == "hil"}
        rows_by: dict[int, list[dict[str, Any]]] = defaultdict(list)
        for r in store.trials():
            if r["unit_id"] in cells:
                rows_by[r["unit_id"]].append(r)
        invocations = store.invocations()
    runs, optimum, ref_trials = [], {}, {}
    trials: dict[str, list[tuple[float, float]]] = defaultdict(list)
    measurement, options = "metabolic", {}
    for cid, c in cells.items():
        rows, s = rows_by.get(cid, []), str(c["strategy"])
        if c["agent"].endswith(f"@{REFERENCE}"):
            best = [r["info"]["true_reduction"] for r in rows if r["feasible"]]
            if best and math.isfinite(max(best)):
                optimum[s] = max(optimum.get(s, -math.inf), float(max(best)))
            ref_trials[s] = ref_trials.get(s, 0) + len(rows)
            continue
        measurement = c["env_kwargs"].get("measurement", measurement)
        options = dict(c["env_kwargs"].get("measurement_options") or {})
        if not rows:
            continue
        minutes = np.cumsum([r["info"]["experiment_time"] for r in rows]) / 60.0
        rec, meas = np.full(len(rows), np.nan), np.full(len(rows), np.nan)
        best, chosen = -math.inf, None
        for k, r in enumerate(rows):
            if r["feasible"]:
                trials[s].append((1.0 + r["reward"], r["info"]["true_reduction"]))
                if r["reward"] > best:
                    best, chosen = r["reward"], r
            if chosen is not None:
                rec[k], meas[k] = chosen["info"]["true_reduction"], 1.0 + chosen["reward"]
        runs.append(HilRun(c["agent"], s, int(c["seed"]), minutes, rec, meas, complete=len(rows) >= int(c["budget"])))
    if not runs:
        raise NoHilRunsError(f"{directory} holds no trial of a measured hil run: run exo-gym bench hil --out "
                             f"{directory} first")
    return HilResults(measurement, options, runs, optimum, ref_trials,
                      {s: np.asarray(v, dtype=float).reshape(-1, 2) for s, v in trials.items()},
                      Counter(c["status"] for c in cells.values()), sum(map(len, rows_by.values())), invocations)


def time_to_target(run: HilRun, target: float) -> float:
    """Experiment minutes until the choice's true reduction first reaches ``target`` (inf: never)."""
    hit = np.nonzero(np.nan_to_num(run.recommended, nan=-np.inf) >= target)[0]
    return float(run.minutes[hit[0]]) if hit.size else math.inf
