"""The transfer track's results as numbers, the order of tasks, the nearest training task, the matrix's cells.

:class:`TransferResults` holds them by strategy, seed and task (read from a store by
:func:`.transfer_report.load_transfer`).

The definitions (effective reduction, per-task optimum, regret, trials, adaptation) are
:mod:`.transfer_report`'s.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from exo_gym.tasks import KINDS, feature_vector, get_task

from .transfer_stats import NEAREST, ORACLE, PASSIVE
from .transfer_tasks import CRITERIA, CVAR_ALPHA

__all__ = ["TARGET", "Cell", "TransferResults", "matrix_cells", "nearest_training", "task_order"]

#: The share of the per-task optimum an adaptation run is timed to reach.
TARGET = 0.9
#: A matrix cell: the mean reduction of its feasible walks (NaN: none), its infeasible walks, its walks.
Cell = tuple[float, int, int]


def task_order(names: Sequence[str]) -> list[str]:
    """Task names sorted by kind (:data:`exo_gym.tasks.KINDS`' order, then ``scaled``, then others), then
    slope, speed factor, subject and weak joint (its strength), then name."""
    kinds = {k: i for i, k in enumerate((*KINDS, "scaled"))}

    def key(name: str) -> tuple:
        t = get_task(name)
        return (kinds.get(t.kind, len(kinds)), t.kind, t.slope, float(t.meta.get("speed_factor") or 1.0), t.subject,
                t.meta.get("weak_joint") or "", float(t.meta.get("weak_factor") or 1.0), t.name)

    return sorted(names, key=key)


def nearest_training(train: Sequence[str], held_out: Sequence[str]) -> dict[str, str]:
    """Held-out task -> the training task nearest to it: the least Euclidean distance between their observed
    features (:func:`exo_gym.tasks.feature_vector`, each scaled to [-1, 1]); a tie goes to the first in
    ``train``."""
    feats = {n: feature_vector(get_task(n).features()).astype(float) for n in [*train, *held_out]}
    return {h: min(train, key=lambda t: float(np.linalg.norm(feats[t] - feats[h]))) for h in held_out}


@dataclass
class TransferResults:
    """The transfer numbers of one store, by strategy and seed."""

    train: list[str]
    held_out: list[str]
    optimum: dict[tuple[str, int, str], float]  # (strategy, seed, task) -> R*
    optimum_trials: dict[tuple[str, int, str], int]
    optimum_self: dict[tuple[str, int, str], float]  # the optimum's own best evaluation: its reduction
    matrix: dict[tuple[str, int], dict[tuple[str, str], tuple[float, bool]]]  # (from, to) -> (reduction, feasible)
    methods: dict[tuple[str, str, int], dict[str, Any]]  # (method, strategy, seed) -> per-task walks, trials
    adapt: dict[tuple[str, str, str, int, str], np.ndarray]  # (agent, start, strategy, seed, task) -> best so far
    cvar_alpha: float = CVAR_ALPHA  # the one-set CVaR's tail fraction
    times: dict[tuple[str, str], list[float]] = dataclasses.field(default_factory=dict)  # (strategy, unit kind) -> [units, trials, wall s]

    @property
    def strategies(self) -> list[str]:
        return sorted({k[0] for k in self.optimum}, key=lambda s: (len(s), s))

    @property
    def method_names(self) -> list[str]:
        """The one-set methods (in :data:`.transfer_tasks.CRITERIA` order), then the contextual ones (sorted)."""
        names = {k[0] for k in self.methods}
        onesets = [f"oneset-{c}" for c in CRITERIA if f"oneset-{c}" in names]
        return onesets + sorted(names - set(onesets))

    def regret(self, method: str, strategy: str) -> dict[str, float]:
        """Held-out regret [points] (mean, worst), feasible share and trials (mean over seeds)."""
        regrets, feas, trials = [], [], []
        for (m, s, seed), v in self.methods.items():
            if m != method or s != strategy:
                continue
            trials.append(v["trials"])
            for t in self.held_out:
                if t in v["walks"] and (s, seed, t) in self.optimum:
                    red, ok = v["walks"][t]
                    regrets.append(100 * (self.optimum[(s, seed, t)] - (red if ok else 0.0)))
                    feas.append(ok)
        if not regrets:
            return {}
        return {"mean": float(np.mean(regrets)), "worst": float(np.max(regrets)), "feasible": float(np.mean(feas)),
                "trials": float(np.mean(trials)), "n": len(regrets)}

    def walks(self, method: str, strategy: str) -> dict[tuple[str, int], tuple[float, bool]]:
        """(held-out task, seed) -> (effective reduction, feasible) of a method's zero-shot walk; ``method``
        may also be ``"oracle"`` (R*, feasible by definition: floored at passive), ``"passive"`` (0, feasible)
        or ``"nearest"`` (the nearest training task's optimum, from the matrix)."""
        opt = {(t, seed): r for (s, seed, t), r in self.optimum.items() if s == strategy and t in self.held_out}
        if method == ORACLE:
            return {k: (r, True) for k, r in opt.items()}
        if method == PASSIVE:
            return {k: (0.0, True) for k in opt}
        if method == NEAREST:
            near = nearest_training(self.train, self.held_out)
            return {(t, seed): m[(near[t], t)] for (s, seed), m in self.matrix.items() if s == strategy
                    for t in self.held_out if (near[t], t) in m}
        return {(t, seed): v["walks"][t] for (m, s, seed), v in self.methods.items()
                if m == method and s == strategy for t in self.held_out if t in v["walks"]}

    def seeds(self, strategy: str) -> list[int]:
        return sorted({seed for (s, seed, _) in self.optimum if s == strategy})

    @property
    def adapt_runs(self) -> list[tuple[str, str]]:
        """The (agent, start) pairs of the adaptation runs: agents in order, the cold start first."""
        return sorted({k[:2] for k in self.adapt}, key=lambda k: (k[0], k[1] != "cold", k[1]))

    def adapt_hits(self, start: str, strategy: str, agent: str = "cmaes") -> tuple[dict[tuple[str, int], int], int]:
        """(held-out task, seed) -> trials until the best so far reaches 90 % of R* (a miss counts as the
        budget), and the number of misses."""
        hits, missed = {}, 0
        for (a, m, s, seed, t), curve in self.adapt.items():
            if a != agent or m != start or s != strategy or (s, seed, t) not in self.optimum:
                continue
            reached = np.flatnonzero(curve >= TARGET * self.optimum[(s, seed, t)] - 1e-12)
            hits[(t, seed)] = int(reached[0]) + 1 if reached.size else len(curve)
            missed += not reached.size
        return hits, missed

    def adapt_regrets(self, start: str, strategy: str, agent: str = "cmaes") -> np.ndarray:
        """(runs, n) regret [points] of the best so far against trials, one row per held-out task and seed
        (cut to the shortest run)."""
        curves = [100 * (self.optimum[(s, seed, t)] - c) for (a, m, s, seed, t), c in self.adapt.items()
                  if a == agent and m == start and s == strategy and (s, seed, t) in self.optimum]
        if not curves:
            return np.zeros((0, 0))
        n = min(len(c) for c in curves)
        return np.array([c[:n] for c in curves])

    def trials(self, method: str, strategy: str) -> float | None:
        """A method's learning trials, mean over seeds: the oracle's per held-out task, the nearest optimum's
        every training task's run (None for passive or a method not run)."""
        per_seed: dict[int, float] = defaultdict(float)
        if method in (ORACLE, NEAREST):
            tasks = self.held_out if method == ORACLE else self.train
            for (s, seed, t), n in self.optimum_trials.items():
                if s == strategy and t in tasks:
                    per_seed[seed] += n / (len(tasks) if method == ORACLE else 1)
        elif method != PASSIVE:
            per_seed.update({seed: v["trials"] for (m, s, seed), v in self.methods.items()
                             if m == method and s == strategy})
        return float(np.mean(list(per_seed.values()))) if per_seed else None

    @property
    def reference(self) -> str | None:
        """The one set every method is compared with: ``oneset-mean`` when run, else the first one-set criterion."""
        return next((m for m in self.method_names if m.startswith("oneset-")), None)


def matrix_cells(res: TransferResults, strategy: str) -> tuple[list[str], list[str], dict[tuple[str, str], Cell]]:
    """The matrix of one strategy: its rows (every task's optimum in :func:`task_order`, then the one-set and
    contextual methods), its columns (the tasks in that order) and its cells, (row, column) ->
    (the mean reduction of the feasible walks over seeds, NaN when none was feasible; the infeasible walks;
    the walks)."""
    tasks = task_order(res.train + res.held_out)
    sums: dict[tuple[str, str], list] = {}
    found = [((a, b), v) for (s, _), m in res.matrix.items() if s == strategy for (a, b), v in m.items()]
    found += [((mm, b), w) for (mm, s, _), v in res.methods.items() if s == strategy for b, w in v["walks"].items()]
    for key, (red, ok) in found:
        c = sums.setdefault(key, [0.0, 0, 0])
        c[0], c[1], c[2] = c[0] + (red if ok else 0.0), c[1] + (not ok), c[2] + 1
    rows = tasks + [m for m in res.method_names if any(k[0] == m for k in sums)]
    cells = {k: (v / (n - bad) if n > bad else float("nan"), bad, n) for k, (v, bad, n) in sums.items()}
    return rows, tasks, cells
