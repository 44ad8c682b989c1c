"""``exo-gym report DIR``: DIR/report.md with PNG figures, from DIR's store (nothing is re-run).

Sections: the paper's Fig. 2 (torque reduction per strategy and agent, mean ± 1 sd over seeds, every seed a
dot), Table III (best strategy-6 parameters per agent, by name and contact phase, in the paper's column
order), Fig. 3 (metabolic cost reduction against the passive gait), convergence (best-so-far torque
reduction against evaluations: the fixed-budget view; evaluations needed to reach given reductions: the
fixed-target view), a score normalised against random search (Bayesmark: 0 = the best found on the
strategy, 1 = random search's median), Mann-Whitney rank-sum tests between agents per strategy, and the
time per feasible and per infeasible trial beside the optimiser's.

A run's result is its best *feasible* evaluation, floored at the passive gait (action 0, no shaping, is
always available to an optimiser): a run with no feasible trial, or none better than passive, counts
as 0 % reduction (runs without a feasible trial are marked). The convergence curves use the same
floor, so their last point is the run's Fig. 2 value. The normalised score and the rank-sum tests use
the best reward found, penalties included.

``exo-gym report DIR`` writes the report and prints its headline (the design and each
agent's torque reduction per strategy), the lines the README quotes.
"""

from __future__ import annotations

import itertools
import math
import numbers
import os
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .figures import convergence_figure, seed_bars, time_figure
from .hil import hil_section
from .store import Store
from .timing import idle_text, store_idle

__all__ = [
    "CellResult", "Design", "SeedStats", "TargetResult", "TimeSplit", "agent_order", "convergence_curves", "design",
    "evaluations_to_reach", "fixed_target", "headline", "load_results", "per_seed", "table_iii_runs",
    "time_split", "write_report",
]

PHASES = ("heel", "flat", "toe")
TABLE_III_ROWS = ("k3", "k4", "k5", "mu1", "mu2", "mu3", "mu4", "mu5")
DEFAULT_TARGETS = (0.05, 0.1, 0.2, 0.3)
#: The paper's column order (Table III: CMA-ES / BO); other agents follow by name, random search last.
PAPER_AGENT_ORDER = ("cmaes", "bo", "bo-optuna")


@dataclass
class CellResult:
    """One run (agent, strategy, seed) as read back from the store."""

    agent: str
    strategy: str
    seed: int
    budget: int
    status: str
    rewards: np.ndarray  # (n,) in evaluation order
    feasible: np.ndarray  # (n,) bool
    best_so_far: np.ndarray  # (n,) best feasible reward so far, nan before the first
    best_so_far_reduction: np.ndarray  # (n,) torque reduction of the best feasible trial so far, at least 0
    best: dict[str, Any] | None  # the best feasible row
    eval_times: np.ndarray  # (n,) s, simulation time of each trial
    agent_time: float  # s, the optimiser's ask + tell time summed over the trials

    @property
    def n(self) -> int:
        return len(self.rewards)

    @property
    def eval_time(self) -> float:
        """Simulation time summed over the trials, s."""
        return float(self.eval_times.sum())

    @property
    def reduction(self) -> float:
        """Torque reduction of the best feasible trial, at least 0 (the passive gait is always available)."""
        if self.best is None or self.best["reduction"] is None:
            return 0.0
        return max(0.0, float(self.best["reduction"]))

    @property
    def metabolic_reduction(self) -> float:
        """1 - E/E_passive of the best feasible trial (nan if not measured; 0 without a feasible trial)."""
        if self.best is None:
            return 0.0
        e, e0 = self.best.get("metabolic_cost"), self.best.get("passive_metabolic_cost")
        if e is None or e0 is None or e0 <= 0:
            return math.nan
        return 1.0 - e / e0

    @property
    def best_reward_any(self) -> float:
        """Best reward, penalties of infeasible trials included (for the normalised score)."""
        return float(np.max(self.rewards)) if self.n else math.nan


def load_results(directory: str | os.PathLike[str]) -> tuple[list[CellResult], Store]:
    store = Store(directory, create=False, read_only=True)
    rows_by_cell: dict[int, list[dict[str, Any]]] = defaultdict(list)
    for r in store.evaluations(with_info=False):
        rows_by_cell[r["cell_id"]].append(r)
    cells = []
    for c in store.cells():
        rows = rows_by_cell.get(c["cell_id"], [])
        if not rows:
            continue
        rewards = np.array([r["reward"] for r in rows], dtype=float)
        feas = np.array([r["feasible"] for r in rows], dtype=bool)
        reductions = np.array([np.nan if r["reduction"] is None else r["reduction"] for r in rows], dtype=float)
        masked = np.where(feas, rewards, -np.inf)
        bsf = np.maximum.accumulate(masked)
        # index of the best feasible trial so far (the first of equal rewards, as np.argmax picks)
        is_new = np.r_[True, masked[1:] > bsf[:-1]]
        best_idx = np.maximum.accumulate(np.where(is_new, np.arange(len(rows)), 0))
        bsf_red = np.where(np.isfinite(bsf), np.fmax(reductions[best_idx], 0.0), 0.0)
        bsf[~np.isfinite(bsf)] = np.nan
        best = rows[int(np.argmax(masked))] if feas.any() else None
        cells.append(CellResult(
            agent=c["agent"], strategy=c["strategy"], seed=int(c["seed"]), budget=int(c["budget"]), status=c["status"],
            rewards=rewards, feasible=feas, best_so_far=bsf, best_so_far_reduction=bsf_red, best=best,
            eval_times=np.array([r["eval_time"] or 0.0 for r in rows], dtype=float),
            agent_time=float(sum(r["agent_time"] or 0.0 for r in rows)),
        ))
    return cells, store


def _strategy_key(s: str) -> tuple[int, str]:
    return (int(s), s) if s.isdigit() else (10**6, s)


def _mean_sd(x: Sequence[float]) -> tuple[float, float]:
    a = np.asarray([v for v in x if math.isfinite(v)], dtype=float)
    if a.size == 0:
        return math.nan, math.nan
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0


def _pct(m: float, s: float | None = None) -> str:
    if not math.isfinite(m):
        return "n/a"
    return f"{100 * m:.1f}" + ("" if s is None else f" ± {100 * s:.1f}")


Runs = Mapping[tuple[str, str], Sequence[CellResult]]


def agent_order(names: Iterable[str]) -> list[str]:
    """Agents in the paper's column order (CMA-ES, then BO), then the others by name, random search last."""
    rank = {a: i for i, a in enumerate(PAPER_AGENT_ORDER)}
    return sorted(set(names), key=lambda a: (rank.get(a, len(rank)), a == "random", a))


def group_runs(cells: Iterable[CellResult]) -> dict[tuple[str, str], list[CellResult]]:
    """The runs of each (agent, strategy), by seed."""
    by: dict[tuple[str, str], list[CellResult]] = defaultdict(list)
    for c in sorted(cells, key=lambda c: c.seed):
        by[(c.agent, c.strategy)].append(c)
    return dict(by)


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
        text = (f"{self.n_runs} runs ({len(self.agents)} agents x {len(self.strategies)} strategies x "
                f"{len(self.seeds)} seeds")
        return text + (")" if self.full else "; not every combination has a run)")


def design(cells: Sequence[CellResult]) -> Design:
    return Design(agents=agent_order(c.agent for c in cells),
                  strategies=sorted({c.strategy for c in cells}, key=_strategy_key),
                  seeds=sorted({c.seed for c in cells}), n_runs=len(cells), n_trials=sum(c.n for c in cells))


@dataclass(frozen=True)
class SeedStats:
    """One value per seed (run) of an (agent, strategy) and their mean ± 1 sd (ddof 1; nan values left out)."""

    seeds: tuple[int, ...]
    values: np.ndarray  # (n,) fractions, in seed order

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean_sd(self) -> tuple[float, float]:
        return _mean_sd(self.values)


def per_seed(by: Runs, metric: Callable[[CellResult], float]) -> dict[tuple[str, str], SeedStats]:
    """``metric`` of every run, grouped by (agent, strategy)."""
    return {k: SeedStats(tuple(c.seed for c in v), np.array([metric(c) for c in v], dtype=float))
            for k, v in by.items()}


def table_iii_runs(by: Runs, agents: Sequence[str]) -> dict[str, CellResult]:
    """Each agent's run with the best feasible strategy-6 trial, in the paper's column order (agents without one
    are left out)."""
    best = {}
    for a in agent_order(agents):
        runs = [c for c in by.get((a, "6"), []) if c.best is not None]
        if runs:
            best[a] = max(runs, key=lambda c: c.best["reward"])
    return best


def convergence_curves(by: Runs) -> dict[tuple[str, str], np.ndarray]:
    """(n_seeds, n_evaluations) best-so-far torque reduction (fractions, at least 0) per (agent, strategy); a run
    shorter than the longest is continued at its last value."""
    curves = {}
    for k, runs in by.items():
        n = max(c.n for c in runs)
        curves[k] = np.array([np.r_[c.best_so_far_reduction, np.full(n - c.n, c.best_so_far_reduction[-1])]
                              for c in runs])
    return curves


def evaluations_to_reach(cell: CellResult, target: float) -> float:
    """1-based index of the first evaluation whose best-so-far torque reduction is at least ``target``; inf if
    the run never reached it."""
    hit = np.nonzero(cell.best_so_far_reduction >= target)[0]
    return float(hit[0] + 1) if hit.size else math.inf


@dataclass(frozen=True)
class TargetResult:
    """Fixed-target view of one (agent, strategy) and target: evaluations each seed needed (inf = not reached).

    The median is over all seeds, unreached ones counting as inf: it is inf when half or more did not reach
    the target. A seed reaches a higher target no earlier than a lower one, so the median never decreases
    with the target.
    """

    target: float
    evaluations: np.ndarray  # (n_seeds,)

    @property
    def median(self) -> float:
        return float(np.median(self.evaluations))

    @property
    def reached(self) -> int:
        return int(np.isfinite(self.evaluations).sum())

    @property
    def n(self) -> int:
        return len(self.evaluations)


def fixed_target(by: Runs, targets: Sequence[float]) -> dict[tuple[str, str], list[TargetResult]]:
    """:class:`TargetResult` per (agent, strategy) and target.

    :raises ValueError: a target is not a torque reduction in (0, 1]
    """
    bad = [t for t in targets if isinstance(t, bool) or not (isinstance(t, numbers.Real) and 0.0 < t <= 1.0)]
    if bad or not targets:
        raise ValueError(f"targets must be torque reductions in (0, 1] (0.1 = 10 %), got {list(targets)!r}")
    return {k: [TargetResult(float(t), np.array([evaluations_to_reach(c, t) for c in runs])) for t in targets]
            for k, runs in by.items()}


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


def time_split(cells: Iterable[CellResult]) -> dict[str, TimeSplit]:
    """:class:`TimeSplit` per agent, in :func:`agent_order`."""
    cells = list(cells)
    out = {}
    for a in agent_order(c.agent for c in cells):
        mine = [c for c in cells if c.agent == a]
        out[a] = TimeSplit(
            n_feasible=int(sum(c.feasible.sum() for c in mine)),
            n_infeasible=int(sum((~c.feasible).sum() for c in mine)),
            sim_feasible=float(sum(c.eval_times[c.feasible].sum() for c in mine)),
            sim_infeasible=float(sum(c.eval_times[~c.feasible].sum() for c in mine)),
            optimiser=float(sum(c.agent_time for c in mine)),
        )
    return out


def headline(cells: Sequence[CellResult]) -> list[str]:
    """The report's headline: the design, then per strategy each agent's torque reduction (mean ± 1 sd over its
    n seeds, %), the best mean first."""
    d = design(cells)
    red = per_seed(group_runs(cells), lambda c: c.reduction)
    lines = [f"{d.label()}, seeds {_seed_list(d.seeds)}, {d.n_trials} walking trials; torque reduction of each "
             "run's best feasible trial, mean ± 1 sd over seeds:"]
    for s in d.strategies:
        here = sorted(((a, red[(a, s)]) for a in d.agents if (a, s) in red), key=lambda x: -x[1].mean_sd[0])
        lines.append(f"strategy {s}: " + ", ".join(f"{a} {_pct(*st.mean_sd)} % (n={st.n})" for a, st in here))
    return lines


def _seed_list(seeds: Sequence[int]) -> str:
    if seeds and list(seeds) == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def write_report(directory: str | os.PathLike[str], *, targets: Sequence[float] = DEFAULT_TARGETS,
                 out: str | os.PathLike[str] | None = None) -> Path:
    """Write ``report.md`` and its figures into ``out`` (default ``directory``, whose store is only read);
    returns the Markdown file's path.

    :raises FileNotFoundError: no store in the folder
    :raises StoreError: the store is foreign or corrupt
    :raises ValueError: the store holds no evaluation yet, or a target is not in (0, 1]
    """
    source = Path(directory)
    cells, store = load_results(source)
    store_path = store.path
    directory = source if out is None else Path(out)
    try:
        runs, all_cells, spans = store.runs(), store.cells(), store.cell_spans()
    finally:
        store.close()
    if not cells:
        raise ValueError(f"{source} holds no evaluations yet: run exo-gym bench --out {source} first")
    d = design(cells)
    agents, strategies = d.agents, d.strategies
    by = group_runs(cells)
    reach = fixed_target(by, targets)
    md: list[str] = []
    add = md.append

    # -- header -------------------------------------------------------------------------------------
    last = runs[-1] if runs else {}
    add("# exo_gym benchmark report\n")
    add(f"Written {time.strftime('%Y-%m-%d %H:%M:%S')} from `{store_path}`: {d.label()}, "
        f"agents {', '.join(agents)}, strategies {', '.join(strategies)}, seeds {_seed_list(d.seeds)}; "
        f"{d.n_trials} walking trials. Each run's result "
        "is its best feasible trial, floored at the passive gait (0 %: action 0, no shaping, is always available); runs "
        "without any feasible trial are marked `*`.\n")
    status_counts = defaultdict(int)
    for c in all_cells:
        status_counts[c["status"]] += 1
    add("Runs by status: " + ", ".join(f"{k} {v}" for k, v in sorted(status_counts.items())) + ". "
        f"Preset of the last invocation: `{last.get('preset')}`; git commit `{last.get('git_commit')}`.\n")
    incomplete = [c for c in cells if c.n < c.budget]
    if incomplete:
        add(f"**{len(incomplete)} runs are incomplete** (fewer trials than their budget; resume with the same "
            "`exo-gym bench` command): " + ", ".join(f"{c.agent} s{c.strategy} seed {c.seed} ({c.n}/{c.budget})"
                                                   for c in incomplete[:10]) + ("…" if len(incomplete) > 10 else "") + "\n")
    failed = [c for c in all_cells if c["status"] == "failed"]
    for c in failed:
        add(f"- failed: {c['agent']} s{c['strategy']} seed {c['seed']}: {c['error']}")
    if failed:
        add("")
    add("## Summary\n")
    add("Printed by `exo-gym report DIR`:\n")
    add("```\n" + "\n".join(headline(cells)) + "\n```\n")

    # -- Fig. 2 -------------------------------------------------------------------------------------
    red_seeds = per_seed(by, lambda c: c.reduction)
    red = {k: v.mean_sd for k, v in red_seeds.items()}
    seed_bars(directory / "fig2_torque_reduction.png", agents, strategies,
              {k: v.values for k, v in red_seeds.items()}, red, "human torque reduction [%]",
              "Fig. 2: torque reduction (11) vs passive gait, mean ± 1 sd over seeds")
    add("## Fig. 2: human torque reduction per strategy\n")
    add("![Fig. 2](fig2_torque_reduction.png)\n")
    add("Reduction 1 − J/J_passive of the best feasible trial, % (bars: mean ± 1 sd over seeds; dots: the seeds; "
        "n = seeds).\n")
    add("| strategy | " + " | ".join(agents) + " |")
    add("|---|" + "---|" * len(agents))
    for s in strategies:
        cols = []
        for a in agents:
            v = by.get((a, s), [])
            if not v:
                cols.append("")
                continue
            star = "*" if any(c.best is None for c in v) else ""
            cols.append(f"{_pct(*red[(a, s)])}{star} (n={len(v)})")
        add(f"| {s} | " + " | ".join(cols) + " |")
    add("")

    # -- Table III ----------------------------------------------------------------------------------
    add("## Table III: best strategy-6 parameters per agent\n")
    s6 = table_iii_runs(by, agents)
    have = list(s6)
    if not have:
        add("No feasible strategy-6 trial in the store (strategy 6 not run, or nothing feasible).\n")
    else:
        add("The best feasible strategy-6 trial of each agent over its seeds; each cell lists the agents in the order "
            f"**{' / '.join(have)}** (the paper's order, CMA-ES / BO, then the others). Reductions: "
            + ", ".join(f"{a} {_pct(s6[a].reduction)} % (seed {s6[a].seed})" for a in have) + ".\n")
        add("| parameter | " + " | ".join(f"{p} contact" if p != "flat" else "flat foot" for p in PHASES) + " |")
        add("|---|---|---|---|")
        for name in TABLE_III_ROWS:
            cols = []
            for ph in PHASES:
                key = f"{name}_{ph}"
                cols.append(" / ".join(f"{s6[a].best['params'].get(key, math.nan):.3f}" for a in have))
            add(f"| {name} | " + " | ".join(cols) + " |")
        add("")
        try:
            from exo_gym.strategies import TABLE_III, get_strategy

            names = get_strategy(6).names
            paper = {k: dict(zip(names, v)) for k, v in TABLE_III.items()}
            add("The paper's Table III for comparison (CMA-ES / BO):\n")
            add("| parameter | heel contact | flat foot | toe contact |")
            add("|---|---|---|---|")
            for name in TABLE_III_ROWS:
                add(f"| {name} | " + " | ".join(
                    f"{paper['cmaes'][f'{name}_{ph}']:.3f} / {paper['bo'][f'{name}_{ph}']:.3f}" for ph in PHASES) + " |")
            add("")
        except (ImportError, KeyError):
            pass

    # -- Fig. 3 -------------------------------------------------------------------------------------
    met_seeds = per_seed(by, lambda c: c.metabolic_reduction)
    met = {k: v.mean_sd for k, v in met_seeds.items()}
    passive = [c.best.get("passive_metabolic_cost") for c in cells if c.best is not None]
    passive = [p for p in passive if p is not None]
    seed_bars(directory / "fig3_metabolic_reduction.png", agents, strategies,
              {k: v.values for k, v in met_seeds.items()}, met, "metabolic cost reduction [%]",
              "Fig. 3: metabolic cost E_walking vs passive gait (0 = passive), mean ± 1 sd over seeds")
    add("## Fig. 3: metabolic cost reduction per strategy\n")
    add("![Fig. 3](fig3_metabolic_reduction.png)\n")
    add("1 − E/E_passive of each run's best trial (by torque reward), % (bars: mean ± 1 sd over seeds; dots: the "
        "seeds; n = seeds)"
        + (f"; passive E_walking = {np.median(passive):.4g} J/kg/m" if passive else "") + ".\n")
    add("| strategy | " + " | ".join(agents) + " |")
    add("|---|" + "---|" * len(agents))
    for s in strategies:
        add(f"| {s} | " + " | ".join(f"{_pct(*met[(a, s)])} (n={met_seeds[(a, s)].n})" if (a, s) in met else ""
                                     for a in agents) + " |")
    add("")

    # -- convergence --------------------------------------------------------------------------------
    convergence_figure(directory / "convergence.png", agents, strategies, convergence_curves(by))
    add("## Convergence\n")
    add("Fixed budget: torque reduction 1 − J/J_passive of the best feasible trial so far, % (the unit of Fig. 2; "
        "0 = passive, dotted, also the floor before the first feasible trial) against evaluations, mean (line) "
        "± 1 sd (band) over seeds; the last point is the Fig. 2 value.\n")
    add("![convergence](convergence.png)\n")
    add("Fixed target: for each seed, the first evaluation (1-based) at which its best feasible torque reduction "
        "so far reaches the target, a seed that never reaches it counting as not reached within its budget; "
        "the cell is the median over all seeds (`> budget` when half or more did not reach it), with (seeds that "
        "reached it / seeds). A seed reaches a higher target no earlier than a lower one, so each row never "
        "decreases from left to right.\n")
    add("| agent | strategy | " + " | ".join(f"{100 * t:g} %" for t in targets) + " |")
    add("|---|---|" + "---|" * len(targets))
    for a in agents:
        for s in strategies:
            if (a, s) not in reach:
                continue
            budget = max(c.budget for c in by[(a, s)])
            cols = [f"{r.median:g}" if math.isfinite(r.median) else f"> {budget}" for r in reach[(a, s)]]
            add(f"| {a} | {s} | " + " | ".join(f"{m} ({r.reached}/{r.n})" for m, r in zip(cols, reach[(a, s)])) + " |")
    add("")

    # -- normalised score ---------------------------------------------------------------------------
    add("## Score normalised against random search\n")
    add("Bayesmark's normalisation of each run's best objective y = −(best reward) (J/J_passive, penalties included): "
        "(y − y*) / (y_random − y*), y* the best found on that strategy by any agent and seed, y_random the median "
        "over random search's seeds. 0 = the best found, 1 = random search's median; lower is better. Mean over seeds.\n")
    if "random" not in agents:
        add("Not available: the store has no `random` runs (add `random` to `--agents`).\n")
    else:
        add("| agent | " + " | ".join(f"s{s}" for s in strategies) + " | mean |")
        add("|---|" + "---|" * (len(strategies) + 1))
        for a in agents:
            cols, allv = [], []
            for s in strategies:
                ys = [-c.best_reward_any for c in by.get((a, s), [])]
                rand = [-c.best_reward_any for c in by.get(("random", s), [])]
                pool = [-c.best_reward_any for ag in agents for c in by.get((ag, s), [])]
                if not ys or not rand:
                    cols.append("")
                    continue
                opt, med = min(pool), float(np.median(rand))
                if med - opt <= 1e-12:
                    cols.append("n/a")
                    continue
                v = float(np.mean([(y - opt) / (med - opt) for y in ys]))
                allv.append(v)
                cols.append(f"{v:.2f}")
            add(f"| {a} | " + " | ".join(cols) + f" | {np.mean(allv):.2f} |" if allv else f"| {a} | " + " | ".join(cols) + " | |")
        add("")

    # -- rank-sum tests -----------------------------------------------------------------------------
    add("## Rank-sum tests between agents\n")
    add("Two-sided Mann-Whitney U test (`scipy.stats.mannwhitneyu`) of the runs' best rewards, per strategy and pair "
        "of agents; the last column names the agent with the higher median. With n seeds per agent the smallest possible p-value "
        "is 2/C(2n, n) (n = 2: 0.33; n = 6: 0.0022).\n")
    pairs = list(itertools.combinations(agents, 2))
    if not pairs:
        add("Only one agent in the store.\n")
    else:
        from scipy.stats import mannwhitneyu

        add("| strategy | pair | n | U | p | higher median |")
        add("|---|---|---|---|---|---|")
        for s in strategies:
            for a, b in pairs:
                x = [c.best_reward_any for c in by.get((a, s), [])]
                y = [c.best_reward_any for c in by.get((b, s), [])]
                if not x or not y:
                    continue
                try:
                    res = mannwhitneyu(x, y, alternative="two-sided")
                    u, p = float(res.statistic), float(res.pvalue)
                except ValueError:
                    u, p = math.nan, math.nan
                mx, my = np.median(x), np.median(y)
                hi = a if mx > my else b if my > mx else "tie"
                add(f"| {s} | {a} vs {b} | {len(x)}, {len(y)} | {u:.1f} | {p:.3g} | {hi} |")
        add("")

    # -- time ---------------------------------------------------------------------------------------
    add("## Time: simulation vs optimiser\n")
    split = time_split(cells)
    time_figure(directory / "time.png", agents, [split[a].per_feasible_ms for a in agents],
                [split[a].per_infeasible_ms for a in agents], [split[a].optimiser_ms for a in agents],
                [split[a].n_feasible / split[a].n for a in agents])
    add("![time](time.png)\n")
    add("Simulation time per feasible and per infeasible trial, and the optimiser's own time (ask + tell) per trial, "
        "summed over the stored trials (a resumed run's replayed trials keep their first timing). An infeasible "
        "trial that falls stops at the fall, before the remaining steps and the stability check, so it is shorter: "
        "an agent's mean simulation time per trial mostly says how often its trials are feasible, and its overhead "
        "is the optimiser column only.\n")
    add("| agent | trials | feasible | simulation [s] | optimiser [s] | per feasible trial [ms] | "
        "per infeasible trial [ms] | per trial: simulation [ms] | optimiser [ms] | optimiser share |")
    add("|---|---|---|---|---|---|---|---|---|---|")

    def ms(v: float) -> str:
        return f"{v:.0f}" if math.isfinite(v) else "—"

    for a in agents:
        t = split[a]
        sim = t.sim_feasible + t.sim_infeasible
        tot = sim + t.optimiser
        add(f"| {a} | {t.n} | {t.n_feasible} ({100 * t.n_feasible / t.n:.0f} %) | {sim:.1f} | {t.optimiser:.1f} | "
            f"{ms(t.per_feasible_ms)} | {ms(t.per_infeasible_ms)} | {ms(1e3 * sim / t.n)} | {ms(t.optimiser_ms)} | "
            f"{100 * t.optimiser / tot if tot else 0:.0f} % |")
    add("")
    add(idle_text(store_idle(runs, spans)))

    md.extend(hil_section(source, out=directory))  # human-in-the-loop runs, if the store has any

    # -- provenance ---------------------------------------------------------------------------------
    add("## Provenance\n")
    add("| run | started | status | command | git commit |")
    add("|---|---|---|---|---|")
    for r in runs:
        started = time.strftime("%Y-%m-%d %H:%M", time.localtime(r["started"]))
        add(f"| {r['run_id']} | {started} | {r['status']} | `{r['command'] or ''}` | `{r['git_commit']}` |")
    add("")
    if last:
        versions = last.get("versions") or {}
        add("Package versions (last run): " + ", ".join(f"{k} {v}" for k, v in versions.items() if v) + ".\n")
        spec = last.get("env_spec") or {}
        cfg = last.get("config") or {}
        add(f"Env: `{spec.get('id')}` (`{spec.get('entry_point')}`), env kwargs `{cfg.get('env_kwargs')}`, "
            f"agent kwargs `{cfg.get('agent_kwargs')}`, budget {cfg.get('budget')}.\n")
    path = directory / "report.md"
    path.write_text("\n".join(md) + "\n", encoding="utf-8")
    return path
