"""The hil track's report section: every run judged on the noise-free model, in experiment minutes.

* the **recommendation** after each trial is the feasible trial of best *measured* reward so far (what an
  experimenter would pick from the data), scored by its **true** reduction (``info["true_reduction"]``);
* the **optimum** ``r*`` of a strategy is the best true reduction of any feasible trial in the store
  (reference cells included), a lower bound of the model's optimum;
* a run is **within X %** of the optimum once its recommendation's true reduction is at least
  ``(1 - X) r*``; the time to target is the experiment time [min] when that first happens.
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exo_gym.stats import mean_sd

from .hil import REFERENCE

__all__ = ["TARGETS", "HilRun", "hil_section", "load_hil_runs", "time_to_target"]

TARGETS = (0.5, 0.25, 0.10, 0.05)  # within 50, 25, 10 and 5 % of r*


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
        cells = {c["unit_id"]: c for c in store.cells() if (c["env_kwargs"] or {}).get("measurement")}
        rows_by: dict[int, list[dict[str, Any]]] = defaultdict(list)
        for r in store.trials():
            if r["unit_id"] in cells:
                rows_by[r["unit_id"]].append(r)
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
