"""The benchmark store as tidy tables (pandas) and the report's analysis, pure functions over those tables.

:func:`load_tables` reads a results folder into a :class:`StoreTables`; :func:`trial_table` is the same from
plain store rows. The **trial table** has one row per walking trial:

=======================  ==================================================================================
column                   what
=======================  ==================================================================================
invocation_id            the ``exo-gym bench`` invocation that simulated the trial
unit_id, agent,          the cell (one run) it belongs to: agent x strategy x seed, its budget and status
strategy, seed, budget,
status
index, batch             0-based trial number in the run, and its ask/tell round
reward                   -J/J_passive (passive -1; infeasible < -1, the graded penalty)
reduction                1 - J/J_passive (NaN when infeasible)
feasible, reason         feasibility and why not
cost, metabolic_cost,    J (eq. 11), E_walking and the passive gait's E_walking (NaN when not measured)
passive_metabolic_cost
eval_time, agent_time    simulation time of the trial and the optimiser's ask + tell share [s]
best_so_far              best feasible reward so far, this trial included (NaN before the first)
best_so_far_reduction    reduction of that trial, floored at 0 (the passive gait is always available)
param.NAME               the physical parameters by name (NaN where the strategy has no such parameter)
=======================  ==================================================================================

:func:`run_table` makes the **run table** of it, one row per cell (one run each). A run's result is its best
*feasible* trial floored at the passive gait (``reduction``); the normalised score and the rank-sum tests use
the best reward found, penalties included (``best_reward_any``). Every "mean ± sd" over seeds uses
:func:`exo_gym.stats.mean_sd`: the sample sd (ddof 1), as ``exo-gym normative`` (Fig. 4) does.
"""

from __future__ import annotations

import itertools
import math
import numbers
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from exo_gym.errors import ArgumentError
from exo_gym.model import PHASES
from exo_gym.stats import mean_sd
from exo_gym.strategies import get_strategy
from exo_gym.validation import count

from .store import Store

__all__ = [
    "PAPER_AGENT_ORDER", "PHASES", "TABLE_III_ROWS", "Design", "SeedStats", "StoreTables", "TargetResult",
    "TimeSplit", "agent_order", "convergence_curves", "design", "fixed_target", "load_tables",
    "normalised_scores", "per_seed", "rank_sum_tests", "run_table", "strategy_order", "table_iii_runs",
    "time_split", "trial_table", "trials_to_reach",
]

#: The parameters of Table III's rows, in its order: strategy 6's names without the phase suffix.
TABLE_III_ROWS: tuple[str, ...] = tuple(dict.fromkeys(n.rsplit("_", 1)[0] for n in get_strategy(6).names))
#: The paper's column order (Table III: CMA-ES / BO); other agents follow by name, random search last.
PAPER_AGENT_ORDER = ("cmaes", "bo", "bo-optuna")

_RUN_COLUMNS = ("unit_id", "agent", "strategy", "seed", "budget", "status")
_FLOAT_COLUMNS = ("reward", "reduction", "cost", "metabolic_cost", "passive_metabolic_cost", "eval_time",
                  "agent_time")


@dataclass(frozen=True)
class StoreTables:
    """What a results folder holds: the trial table, and the store's cells and invocations as read.

    :param trials: one row per trial (see the module's table), in (unit_id, index) order
    :param cells: the store's cells (all of them, also those without a trial yet)
    :param invocations: the store's ``exo-gym bench`` invocations, oldest first
    :param path: the SQLite file
    :param spans: when each cell started and finished in each invocation (``Store.unit_spans``; empty if not
        recorded)
    """

    trials: pd.DataFrame
    cells: list[dict[str, Any]]
    invocations: list[dict[str, Any]]
    path: Path
    spans: list[dict[str, Any]] = field(default_factory=list)


def load_tables(directory: str | os.PathLike[str]) -> StoreTables:
    """Read ``directory``'s store (read-only) into a :class:`StoreTables`.

    :raises NoStoreError: no store in the folder
    :raises StoreError: the store is foreign or corrupt
    """
    with Store(directory, create=False, read_only=True) as store:
        rows, cells, invocations, path = store.trials(with_info=False), store.cells(), store.invocations(), store.path
        spans = store.unit_spans()
    return StoreTables(trial_table(rows, cells), cells, invocations, path, spans)


def trial_table(rows: Iterable[Mapping[str, Any]], cells: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """The trial table of store rows (``Store.trials``) and their cells (``Store.cells``); rows of a cell
    not in ``cells`` are left out."""
    cell_cols = pd.DataFrame([{k: c[k] for k in _RUN_COLUMNS} for c in cells], columns=list(_RUN_COLUMNS))
    records = []
    for r in rows:
        rec = {"invocation_id": r.get("invocation_id"), "unit_id": r["unit_id"], "index": int(r["idx"]), "batch": r.get("batch"),
               "feasible": bool(r["feasible"]), "reason": r.get("reason") or ""}
        rec.update({k: r.get(k) for k in _FLOAT_COLUMNS})
        rec.update({f"param.{k}": v for k, v in (r.get("params") or {}).items()})
        records.append(rec)
    base = ["invocation_id", "unit_id", "index", "batch", "feasible", "reason", *_FLOAT_COLUMNS]
    t = pd.DataFrame.from_records(records, columns=base + sorted({k for rec in records for k in rec} - set(base)))
    for k in _FLOAT_COLUMNS:
        t[k] = pd.to_numeric(t[k], errors="coerce").astype(float)
    t["eval_time"] = t["eval_time"].fillna(0.0)
    t["agent_time"] = t["agent_time"].fillna(0.0)
    t["feasible"] = t["feasible"].astype(bool)
    t = cell_cols.astype({"seed": int, "budget": int}).merge(t, on="unit_id", how="inner")
    t = t.sort_values(["unit_id", "index"], kind="stable").reset_index(drop=True)
    t["best_so_far"], t["best_so_far_reduction"] = _best_so_far(t)
    return t


def _best_so_far(t: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Per trial: best feasible reward so far in its run, and that trial's reduction floored at 0."""
    best = np.full(len(t), np.nan)
    best_red = np.zeros(len(t))
    for pos in t.groupby("unit_id", sort=False).indices.values():
        masked = np.where(t["feasible"].to_numpy()[pos], t["reward"].to_numpy()[pos], -np.inf)
        bsf = np.maximum.accumulate(masked)
        # the best feasible trial so far (the first of equal rewards, as argmax picks)
        is_new = np.r_[True, masked[1:] > bsf[:-1]]
        best_idx = np.maximum.accumulate(np.where(is_new, np.arange(len(pos)), 0))
        red = t["reduction"].to_numpy()[pos]
        best_red[pos] = np.where(np.isfinite(bsf), np.fmax(red[best_idx], 0.0), 0.0)
        best[pos] = np.where(np.isfinite(bsf), bsf, np.nan)
    return best, best_red


def run_table(trials: pd.DataFrame) -> pd.DataFrame:
    """One row per run (cell), in agent, strategy, seed order.

    Columns: the run's (unit_id, agent, strategy, seed, budget, status), ``n`` trials, ``n_feasible``,
    ``best_index`` (its best feasible trial, the first of equals; -1 without one), ``best_reward`` (NaN
    without), ``reduction`` (of that trial, floored at 0; 0 without one), ``metabolic_reduction``
    (1 - E/E_passive of that trial; 0 without one, NaN when not measured), ``passive_metabolic_cost`` (of that
    trial), ``best_reward_any`` (penalties included), ``eval_time`` and ``agent_time`` summed [s].
    """
    out = []
    for _, g in trials.groupby("unit_id", sort=False):
        first = g.iloc[0]
        feas = g[g["feasible"]]
        rec = {k: first[k] for k in _RUN_COLUMNS}
        rec.update(n=len(g), n_feasible=len(feas), best_reward_any=float(g["reward"].max()),
                   eval_time=float(g["eval_time"].sum()), agent_time=float(g["agent_time"].sum()))
        if len(feas):
            b = feas.loc[feas["reward"].idxmax()]
            e, e0 = b["metabolic_cost"], b["passive_metabolic_cost"]
            rec.update(best_index=int(b["index"]), best_reward=float(b["reward"]),
                       reduction=max(0.0, float(b["reduction"])) if math.isfinite(b["reduction"]) else 0.0,
                       metabolic_reduction=1.0 - e / e0 if math.isfinite(e) and math.isfinite(e0) and e0 > 0
                       else math.nan, passive_metabolic_cost=float(e0))
        else:
            rec.update(best_index=-1, best_reward=math.nan, reduction=0.0, metabolic_reduction=0.0,
                       passive_metabolic_cost=math.nan)
        out.append(rec)
    runs = pd.DataFrame(out, columns=[*_RUN_COLUMNS, "n", "n_feasible", "best_index", "best_reward", "reduction",
                                      "metabolic_reduction", "passive_metabolic_cost", "best_reward_any",
                                      "eval_time", "agent_time"])
    rank = {a: i for i, a in enumerate(agent_order(runs["agent"]))}
    srank = {s: i for i, s in enumerate(strategy_order(runs["strategy"]))}
    key = runs["agent"].map(rank) * 10**6 + runs["strategy"].map(srank) * 10**3
    return runs.assign(_k=key).sort_values(["_k", "seed"], kind="stable").drop(columns="_k").reset_index(drop=True)


def agent_order(names: Iterable[str]) -> list[str]:
    """Agents in the paper's column order (CMA-ES, then BO), then the others by name, random search last."""
    rank = {a: i for i, a in enumerate(PAPER_AGENT_ORDER)}
    return sorted(set(names), key=lambda a: (rank.get(a, len(rank)), a == "random", a))


def strategy_order(names: Iterable[str]) -> list[str]:
    """Strategies by number (Table II's), other names after them."""
    return sorted(set(names), key=lambda s: (int(s), s) if s.isdigit() else (10**6, s))


@dataclass(frozen=True)
class Design:
    """What the store holds: agents x strategies x seeds, and how many runs and trials."""

    agents: list[str]
    strategies: list[str]
    seeds: list[int]
    n_runs: int
    n_trials: int

    @property
    def full(self) -> bool:
        """Every (agent, strategy, seed) has a run."""
        return self.n_runs == len(self.agents) * len(self.strategies) * len(self.seeds)

    def label(self) -> str:
        """E.g. ``12 runs (3 agents x 2 strategies x 2 seeds)``."""
        text = (f"{count(self.n_runs, 'run')} ({count(len(self.agents), 'agent')} x "
                f"{count(len(self.strategies), 'strategy', 'strategies')} x {count(len(self.seeds), 'seed')}")
        return text + (")" if self.full else "; not every combination has a run)")


def design(runs: pd.DataFrame) -> Design:
    """The :class:`Design` of a run table."""
    return Design(agents=agent_order(runs["agent"]), strategies=strategy_order(runs["strategy"]),
                  seeds=sorted(int(s) for s in set(runs["seed"])), n_runs=len(runs), n_trials=int(runs["n"].sum()))


@dataclass(frozen=True)
class SeedStats:
    """One value per seed (run) of an (agent, strategy), and their mean ± sd (:func:`exo_gym.stats.mean_sd`:
    ddof 1, NaN values left out, sd NaN with one value)."""

    seeds: tuple[int, ...]
    values: np.ndarray  # (n,) fractions, in seed order

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean_sd(self) -> tuple[float, float]:
        return mean_sd(self.values)


def per_seed(runs: pd.DataFrame, column: str) -> dict[tuple[str, str], SeedStats]:
    """``column`` of the run table (e.g. ``reduction``) per (agent, strategy), one value per seed."""
    return {(a, s): SeedStats(tuple(int(x) for x in g["seed"]), g[column].to_numpy(dtype=float))
            for (a, s), g in runs.sort_values("seed", kind="stable").groupby(["agent", "strategy"], sort=False)}


def table_iii_runs(runs: pd.DataFrame, trials: pd.DataFrame) -> dict[str, pd.Series]:
    """Each agent's best feasible strategy-6 trial (its trial-table row) over its seeds, in the paper's column
    order; agents without one are left out."""
    six = runs[(runs["strategy"] == "6") & (runs["best_index"] >= 0)]
    out = {}
    for a in agent_order(six["agent"]):
        mine = six[six["agent"] == a]
        top = mine.loc[mine["best_reward"].idxmax()]
        out[a] = trials[(trials["unit_id"] == top["unit_id"]) & (trials["index"] == top["best_index"])].iloc[0]
    return out


def convergence_curves(trials: pd.DataFrame) -> dict[tuple[str, str], np.ndarray]:
    """(n_seeds, n_trials) best-so-far torque reduction (fractions, at least 0) per (agent, strategy), seeds in
    order; a run shorter than the longest is continued at its last value."""
    curves = {}
    for key, g in trials.groupby(["agent", "strategy"], sort=False):
        per = [c["best_so_far_reduction"].to_numpy() for _, c in g.sort_values(["seed", "index"]).groupby("seed")]
        n = max(len(c) for c in per)
        curves[key] = np.array([np.r_[c, np.full(n - len(c), c[-1])] for c in per])
    return curves


def trials_to_reach(best_so_far_reduction: np.ndarray, target: float) -> float:
    """1-based index of the first trial whose best-so-far reduction (n,) is at least ``target``; inf if never."""
    hit = np.nonzero(np.asarray(best_so_far_reduction) >= target)[0]
    return float(hit[0] + 1) if hit.size else math.inf


@dataclass(frozen=True)
class TargetResult:
    """Fixed-target view of one (agent, strategy) and target: trials each seed needed (inf = not reached).

    The median is over all seeds, unreached ones counting as inf: it is inf when half or more did not reach
    the target. A seed reaches a higher target no earlier than a lower one, so the median never decreases
    with the target.
    """

    target: float
    trials: np.ndarray  # (n_seeds,)

    @property
    def median(self) -> float:
        return float(np.median(self.trials))

    @property
    def reached(self) -> int:
        return int(np.isfinite(self.trials).sum())

    @property
    def n(self) -> int:
        return len(self.trials)


def fixed_target(trials: pd.DataFrame, targets: Sequence[float]) -> dict[tuple[str, str], list[TargetResult]]:
    """:class:`TargetResult` per (agent, strategy) and target, seeds in order.

    :raises ArgumentError: a target is not a torque reduction in (0, 1]
    """
    bad = [t for t in targets if isinstance(t, bool) or not (isinstance(t, numbers.Real) and 0.0 < t <= 1.0)]
    if bad or not targets:
        raise ArgumentError(f"targets must be torque reductions in (0, 1] (0.1 = 10 %), got {list(targets)!r}")
    out = {}
    for key, g in trials.groupby(["agent", "strategy"], sort=False):
        per = [c["best_so_far_reduction"].to_numpy() for _, c in g.sort_values(["seed", "index"]).groupby("seed")]
        out[key] = [TargetResult(float(t), np.array([trials_to_reach(c, t) for c in per])) for t in targets]
    return out


@dataclass(frozen=True)
class TimeSplit:
    """One agent's time over its stored trials: simulation of feasible and of infeasible trials, optimiser."""

    n_feasible: int
    n_infeasible: int
    sim_feasible: float  # s, summed
    sim_infeasible: float  # s, summed
    optimiser: float  # s, ask + tell summed

    @property
    def n(self) -> int:
        return self.n_feasible + self.n_infeasible

    @property
    def per_feasible_ms(self) -> float:
        return 1e3 * self.sim_feasible / self.n_feasible if self.n_feasible else math.nan

    @property
    def per_infeasible_ms(self) -> float:
        return 1e3 * self.sim_infeasible / self.n_infeasible if self.n_infeasible else math.nan

    @property
    def optimiser_ms(self) -> float:
        return 1e3 * self.optimiser / self.n if self.n else math.nan


def time_split(trials: pd.DataFrame) -> dict[str, TimeSplit]:
    """:class:`TimeSplit` per agent, in :func:`agent_order`."""
    out = {}
    for a in agent_order(trials["agent"]):
        mine = trials[trials["agent"] == a]
        f = mine["feasible"]
        out[a] = TimeSplit(n_feasible=int(f.sum()), n_infeasible=int((~f).sum()),
                           sim_feasible=float(mine.loc[f, "eval_time"].sum()),
                           sim_infeasible=float(mine.loc[~f, "eval_time"].sum()),
                           optimiser=float(mine["agent_time"].sum()))
    return out


def normalised_scores(runs: pd.DataFrame) -> pd.DataFrame:
    """Bayesmark's normalised score per agent (rows) and strategy (columns), mean over seeds.

    A run's y = -best_reward_any; the score is (y - y*) / (y_random - y*), y* the lowest y on the strategy (any
    agent and seed), y_random the median over random search's seeds: 0 = the best found, 1 = random's median.
    NaN where undefined: no run of the agent or of ``random`` on the strategy, or y_random = y*. Empty without
    ``random`` runs.
    """
    agents, strategies = agent_order(runs["agent"]), strategy_order(runs["strategy"])
    table = pd.DataFrame(np.nan, index=pd.Index(agents, name="agent"), columns=strategies)
    if "random" not in agents:
        return table.iloc[0:0]
    y = -runs["best_reward_any"]
    for s in strategies:
        here = runs["strategy"] == s
        rand = y[here & (runs["agent"] == "random")]
        if rand.empty:
            continue
        opt, med = float(y[here].min()), float(np.median(rand))
        if med - opt <= 1e-12:
            continue
        for a in agents:
            ys = y[here & (runs["agent"] == a)]
            if not ys.empty:
                table.loc[a, s] = float(((ys - opt) / (med - opt)).mean())
    return table


def rank_sum_tests(runs: pd.DataFrame) -> pd.DataFrame:
    """Two-sided Mann-Whitney U tests of the runs' best rewards (penalties included) per strategy and pair of
    agents: columns strategy, a, b, n_a, n_b, U, p, higher (the agent with the higher median, or "tie")."""
    from scipy.stats import mannwhitneyu

    rows = []
    agents = agent_order(runs["agent"])
    for s in strategy_order(runs["strategy"]):
        for a, b in itertools.combinations(agents, 2):
            x = runs.loc[(runs["strategy"] == s) & (runs["agent"] == a), "best_reward_any"].to_numpy()
            y = runs.loc[(runs["strategy"] == s) & (runs["agent"] == b), "best_reward_any"].to_numpy()
            if not len(x) or not len(y):
                continue
            try:
                res = mannwhitneyu(x, y, alternative="two-sided")
                u, p = float(res.statistic), float(res.pvalue)
            except ValueError:
                u, p = math.nan, math.nan
            mx, my = np.median(x), np.median(y)
            rows.append({"strategy": s, "a": a, "b": b, "n_a": len(x), "n_b": len(y), "U": u, "p": p,
                         "higher": a if mx > my else b if my > mx else "tie"})
    return pd.DataFrame(rows, columns=["strategy", "a", "b", "n_a", "n_b", "U", "p", "higher"])
