"""``exo-gym bench --track hil``: optimisers against a measured participant, judged in experiment minutes.

Every agent runs at every evaluation time of ``--evaluation-times`` (one cell per agent, time, strategy
and seed, labelled ``agent@60s``) on ``gym.make(..., measurement=M, evaluation_time=T)`` for a budget of
``--minutes`` of experiment (``ceil(60 * minutes / T)`` trials; ``adaptive-cmaes`` gets ``base_time=T``
and ``extend_time=2T`` unless its kwargs say otherwise, and as many trials, so it covers at least the
time budget). One more cell per strategy, ``cmaes@reference``, optimises the noise-free objective (the
same measurement without noise or lag) for ``reference_budget`` trials, so the noise-free optimum is
known better than the noisy runs alone would find it.

The report's section (:func:`hil_section`) judges every run on the noise-free model:

* the **recommendation** after each trial is the feasible trial of best *measured* reward so far (what an
  experimenter would pick from the data), scored by its **true** reduction (``info["true_reduction"]``);
* the **optimum** ``r*`` of a strategy is the best true reduction of any feasible trial in the store
  (reference cells included), a lower bound of the model's optimum;
* a run is **within X %** of the optimum once its recommendation's true reduction is at least
  ``(1 - X) r*``; the time to target is the experiment time [min] when that first happens.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from exo_gym.measurement import measurement_model
from exo_gym.stats import mean_sd

from .config import COMMON_FLAGS, BenchConfig, CellSpec, arg_type, given_flags, parse_list
from .schedule import expected_cost, longest_first

__all__ = ["HIL_PRESETS", "HilConfig", "add_hil_arguments", "hil_config_from_args", "hil_section", "wants_hil"]

REFERENCE = "reference"
TARGETS = (0.5, 0.25, 0.10, 0.05)  # within 50, 25, 10 and 5 % of r*
_NOISE_FREE = {"breath_noise": 0.0, "stride_noise": 0.0, "tau": 1e-6, "settle_time": 0.0, "estimator": "last"}


@dataclass(frozen=True)
class HilConfig(BenchConfig):
    """A human-in-the-loop benchmark (:class:`BenchConfig` plus the measurement and the time budget).

    :param measurement: "metabolic" or "torque"
    :param evaluation_times: fixed evaluation times of the runs [s]
    :param minutes: experiment time per run [min]
    :param measurement_options: :class:`exo_gym.measurement.MeasurementModel` fields
    :param reference_budget: trials of the noise-free reference CMA-ES per strategy (0: none)
    """

    measurement: str = "metabolic"
    evaluation_times: tuple[float, ...] = (60.0, 120.0)
    minutes: float = 30.0
    measurement_options: Mapping[str, Any] = field(default_factory=dict)
    reference_budget: int = 120

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.measurement not in ("metabolic", "torque"):
            raise ValueError(f"measurement must be 'metabolic' or 'torque', got {self.measurement!r}")
        if not self.evaluation_times or any(not (math.isfinite(t) and t > 0) for t in self.evaluation_times):
            raise ValueError(f"evaluation_times must be positive seconds, got {self.evaluation_times!r}")
        model = measurement_model(self.measurement, self.measurement_options)  # every option checked, once
        for t in self.evaluation_times:  # against the model's bounds (each env checks its task's stride too)
            model.check_duration("evaluation_times", t)
        if not (math.isfinite(self.minutes) and self.minutes > 0):
            raise ValueError(f"minutes must be a positive number, got {self.minutes!r}")
        if isinstance(self.reference_budget, bool) or not isinstance(self.reference_budget, int) or self.reference_budget < 0:
            raise ValueError(f"reference_budget must be an integer >= 0, got {self.reference_budget!r}")

    def cells(self) -> list[CellSpec]:
        env = {**dict(self.env_kwargs), "measurement": self.measurement}
        if self.measurement_options:
            env["measurement_options"] = dict(self.measurement_options)
        out = []
        for s in self.strategies:
            if self.reference_budget:
                ref_env = {**env, "measurement_options": {**dict(self.measurement_options), **_NOISE_FREE}}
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

    def replace(self, **changes: Any) -> HilConfig:
        return dataclasses.replace(self, **changes)


HIL_PRESETS: dict[str, HilConfig] = {
    "quick": HilConfig(
        agents=("cmaes", "bo", "adaptive-cmaes"), strategies=("3",), seeds=(0, 1), budget=30,
        agent_kwargs={"cmaes": {"popsize": 6}, "adaptive-cmaes": {"popsize": 6},
                      "bo": {"n_initial_points": 6, "acq_func": "EI", "acq_optimizer": "sampling"}},
        env_kwargs={"trial": {"n_steps": 6}}, measurement="metabolic", evaluation_times=(60.0, 120.0), minutes=30.0,
        reference_budget=100, preset="hil-quick",
    ),
    "paper": HilConfig(
        agents=("cmaes", "bo", "adaptive-cmaes"), strategies=("3", "5", "6"), seeds=(0, 1, 2, 3, 4, 5), budget=120,
        measurement="metabolic", evaluation_times=(30.0, 60.0, 120.0), minutes=60.0, reference_budget=300,
        preset="hil-paper",
    ),
}


# -- command line --------------------------------------------------------------------------------------


def _positive(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{text!r} is not a positive number")
    return value


def _count(text: str) -> int:
    value = int(text)
    if value < 0:
        raise ValueError(f"{text!r} is not an integer >= 0")
    return value


def _times(text: str) -> tuple[float, ...]:
    return tuple(_positive(t) for t in parse_list(text))


def add_hil_arguments(p) -> None:
    """The ``--track hil`` options of ``exo-gym bench``."""
    p.add_argument("--measurement", choices=("metabolic", "torque"), default=None, help="hil: what is measured")
    p.add_argument("--evaluation-times", type=arg_type(_times, "evaluation times"), default=None,
                   help='hil: fixed evaluation times [s], e.g. "60,120"')
    p.add_argument("--minutes", type=arg_type(_positive, "minutes"), default=None,
                   help="hil: experiment time per run [min]")
    p.add_argument("--reference-budget", type=arg_type(_count, "reference budget"), default=None,
                   help="hil: trials of the noise-free reference CMA-ES per strategy (0: none)")


def wants_hil(args) -> bool:
    """``--track hil`` was given; the hil flags without it are an error."""
    if args.track == "hil":
        return True
    given = [f for f, v in (("--measurement", args.measurement), ("--evaluation-times", args.evaluation_times),
                            ("--minutes", args.minutes), ("--reference-budget", args.reference_budget))
             if v is not None]
    if given:
        raise ValueError(f"{', '.join(given)} need --track hil")
    return False


def hil_config_from_args(args) -> HilConfig:
    """The hil preset (``--quick``: quick, else paper) with the explicitly given flags applied."""
    base = HIL_PRESETS["quick" if args.quick or args.preset == "quick" else "paper"]
    if args.budget is not None:
        raise ValueError("--track hil budgets experiment time: use --minutes instead of --budget")
    changes = given_flags(args, {**COMMON_FLAGS, "budget": None, "measurement": "measurement",
                                 "evaluation_times": "evaluation_times", "minutes": "minutes",
                                 "reference_budget": "reference_budget"})
    if args.agent_kwargs is None and "agents" in changes:
        changes["agent_kwargs"] = {k: v for k, v in base.agent_kwargs.items() if k in changes["agents"]}
    if changes:
        changes["preset"] = f"{base.preset} (modified)"
    return base.replace(**changes)


# -- report ---------------------------------------------------------------------------------------------


@dataclass
class HilRun:
    """One measured run: per trial, the cumulative experiment time and the recommendation's true reduction."""

    label: str
    strategy: str
    seed: int
    minutes: np.ndarray  # (n,) experiment time at the end of each trial [min]
    recommended: np.ndarray  # (n,) true reduction of the best-measured feasible trial so far (nan before one)
    measured: np.ndarray  # (n,) that trial's measured reduction (1 + reward)


def load_hil_runs(directory: str | os.PathLike[str]) -> tuple[list[HilRun], dict[str, float]]:
    """The measured runs of a store and the optimum ``r*`` per strategy (best true reduction found)."""
    from .store import Store

    store = Store(directory, create=False, read_only=True)
    try:
        cells = {c["cell_id"]: c for c in store.cells() if (c["env_kwargs"] or {}).get("measurement")}
        rows_by: dict[int, list[dict[str, Any]]] = defaultdict(list)
        for r in store.evaluations():
            if r["cell_id"] in cells:
                rows_by[r["cell_id"]].append(r)
    finally:
        store.close()
    optimum: dict[str, float] = {}
    runs = []
    for cid, c in cells.items():
        rows = rows_by.get(cid, [])
        for r in rows:
            t = r["info"].get("true_reduction", -math.inf)
            if r["feasible"] and math.isfinite(t):
                optimum[c["strategy"]] = max(optimum.get(c["strategy"], -math.inf), t)
        if not rows or c["agent"].endswith(f"@{REFERENCE}"):
            continue
        minutes = np.cumsum([r["info"]["experiment_time"] for r in rows]) / 60.0
        rec, meas = np.full(len(rows), np.nan), np.full(len(rows), np.nan)
        best = -math.inf
        for k, r in enumerate(rows):
            if r["feasible"] and r["reward"] > best:
                best = r["reward"]
                chosen = r
            if math.isfinite(best):
                rec[k], meas[k] = chosen["info"]["true_reduction"], 1.0 + chosen["reward"]
        runs.append(HilRun(c["agent"], c["strategy"], int(c["seed"]), minutes, rec, meas))
    return runs, optimum


def time_to_target(run: HilRun, target: float) -> float:
    """Experiment minutes until the recommendation's true reduction first reaches ``target`` (inf: never)."""
    hit = np.nonzero(np.nan_to_num(run.recommended, nan=-np.inf) >= target)[0]
    return float(run.minutes[hit[0]]) if hit.size else math.inf


def _at(run: HilRun, minutes: float) -> tuple[float, float]:
    """(true, measured) reduction of the recommendation after ``minutes`` of experiment (0 before any trial)."""
    k = int(np.searchsorted(run.minutes, minutes + 1e-9, side="right")) - 1
    if k < 0 or not math.isfinite(run.recommended[k]):
        return 0.0, 0.0
    return float(run.recommended[k]), float(run.measured[k])


def hil_section(directory: str | os.PathLike[str], *, out: str | os.PathLike[str] | None = None,
                budget_minutes: float | None = None, targets: Sequence[float] = TARGETS) -> list[str]:
    """Markdown lines of the report's "Human-in-the-loop" section (empty without measured runs) for the
    store in ``directory``, and its figure ``hil_convergence.png`` in ``out`` (default ``directory``)."""
    runs, optimum = load_hil_runs(directory)
    if not runs:
        return []
    directory = Path(directory if out is None else out)
    if budget_minutes is None:  # the common time budget: the shortest run's span, rounded down to a minute
        budget_minutes = max(1.0, math.floor(min(r.minutes[-1] for r in runs) + 1e-6))
    by: dict[tuple[str, str], list[HilRun]] = defaultdict(list)
    for r in runs:
        by[(r.strategy, r.label)].append(r)
    strategies = sorted({r.strategy for r in runs}, key=lambda s: (len(s), s))
    md = ["## Human-in-the-loop: experiment minutes\n",
          f"Recommendation after each trial: the feasible trial of best measured reward so far, scored by its true "
          f"(noise-free) reduction. Optimum r* per strategy: the best true reduction found in the store "
          f"({', '.join(f's{s} {100 * optimum.get(s, math.nan):.1f} %' for s in strategies)}). Time budget "
          f"{budget_minutes:g} min; runs per row in parentheses.\n"]
    _convergence_figure(directory, by, strategies, budget_minutes)
    md.append("![hil convergence](hil_convergence.png)\n")
    head = " | ".join(f"min to {100 * (1 - x):.0f} % of r* (reached)" for x in targets)
    md.append(f"| strategy | agent@time | {head} | true reduction at {budget_minutes:g} min | measured |")
    md.append("|---|---|" + "---|" * len(targets) + "---|---|")
    for s in strategies:
        for (s2, label), group in sorted(by.items()):
            if s2 != s:
                continue
            cells = []
            for x in targets:
                t = [time_to_target(r, (1 - x) * optimum[s]) for r in group]
                med = float(np.median(t))
                reached = sum(math.isfinite(v) and v <= budget_minutes for v in t)
                cells.append(f"{med:.1f} ({reached}/{len(group)})" if med <= budget_minutes
                             else f"> {budget_minutes:g} ({reached}/{len(group)})")
            final = np.array([_at(r, budget_minutes) for r in group])
            m, sd = mean_sd(final[:, 0])  # the sample sd (ddof 1), as everywhere in the report
            md.append(f"| {s} | {label} | " + " | ".join(cells) +
                      f" | {100 * m:.1f}" + (f" ± {100 * sd:.1f}" if math.isfinite(sd) else "") + " % | "
                      f"{100 * final[:, 1].mean():.1f} % |")
    md.append("\nMedian over seeds (a run that never reaches the target counts as infinite); the true reduction at "
              "the budget is mean ± sd over seeds, beside what the recommendation's own measurement said.\n")
    return md


def _convergence_figure(directory: Path, by, strategies: list[str], budget_minutes: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(strategies), figsize=(6 * len(strategies), 4), squeeze=False)
    grid = np.linspace(0.0, budget_minutes, 200)
    for ax, s in zip(axes[0], strategies):
        for (s2, label), group in sorted(by.items()):
            if s2 != s:
                continue
            curves = np.array([[_at(r, m)[0] for m in grid] for r in group])
            ax.plot(grid, 100 * curves.mean(axis=0), label=f"{label} ({len(group)})")
        ax.set_xlabel("experiment time [min]")
        ax.set_ylabel("true reduction of the recommendation [%]")
        ax.set_title(f"strategy {s}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(directory / "hil_convergence.png", dpi=100)
    plt.close(fig)
