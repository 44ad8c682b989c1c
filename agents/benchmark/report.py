"""``exo-gym report DIR``: DIR/report.md with PNG figures, from DIR's store (nothing is re-run).

Sections: the paper's Fig. 2 (torque reduction per strategy and agent, mean ± 1 sd over seeds),
Table III (best strategy-6 parameters per agent, by name and contact phase), Fig. 3 (metabolic cost
reduction against the passive gait), convergence (best-so-far reward against evaluations: the
fixed-budget view; evaluations needed to reach given reductions: the fixed-target view), a score
normalised against random search (Bayesmark: 0 = the best found on the strategy, 1 = random search's
median), Mann-Whitney rank-sum tests between agents per strategy, and simulation vs optimiser time.

A run's result is its best *feasible* evaluation, floored at the passive gait (action 0, no shaping, is
always available to an optimiser): a run with no feasible trial, or none better than passive, counts
as 0 % reduction (runs without a feasible trial are marked). The convergence curves use the same
floor (best-so-far reward at least -1). The normalised score and the rank-sum tests use the best
reward found, penalties included.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .hil import hil_section
from .store import Store

__all__ = ["CellResult", "load_results", "write_report"]

PHASES = ("heel", "flat", "toe")
TABLE_III_ROWS = ("k3", "k4", "k5", "mu1", "mu2", "mu3", "mu4", "mu5")
DEFAULT_TARGETS = (0.05, 0.1, 0.2, 0.3)


@dataclass
class CellResult:
    """One run (agent, strategy, seed) as read back from the store."""

    agent: str
    strategy: str
    seed: int
    budget: int
    status: str
    rewards: np.ndarray  # (n,) in evaluation order
    best_so_far: np.ndarray  # (n,) best feasible reward so far, nan before the first
    best: dict[str, Any] | None  # the best feasible row
    eval_time: float
    agent_time: float

    @property
    def n(self) -> int:
        return len(self.rewards)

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
    store = Store(directory, create=False)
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
        masked = np.where(feas, rewards, -np.inf)
        bsf = np.maximum.accumulate(masked)
        bsf[~np.isfinite(bsf)] = np.nan
        best = rows[int(np.argmax(masked))] if feas.any() else None
        cells.append(CellResult(
            agent=c["agent"], strategy=c["strategy"], seed=int(c["seed"]), budget=int(c["budget"]), status=c["status"],
            rewards=rewards, best_so_far=bsf, best=best,
            eval_time=float(sum(r["eval_time"] or 0.0 for r in rows)),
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


def _fig(w: float = 7.0, h: float = 4.0, ncols: int = 1, nrows: int = 1):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _bars(path: Path, agents: list[str], strategies: list[str], values: dict, ylabel: str, title: str) -> None:
    fig, axes = _fig()
    ax = axes[0, 0]
    width = 0.8 / max(1, len(agents))
    x = np.arange(len(strategies))
    for k, a in enumerate(agents):
        ms = [values.get((a, s), (math.nan, math.nan)) for s in strategies]
        ax.bar(x + (k - (len(agents) - 1) / 2) * width, [100 * m for m, _ in ms], width,
               yerr=[100 * sd for _, sd in ms], capsize=3, label=a)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, [f"strategy {s}" for s in strategies], fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def write_report(directory: str | os.PathLike[str], *, targets: Sequence[float] = DEFAULT_TARGETS) -> Path:
    """Write ``report.md`` and its figures into ``directory``; returns the Markdown file's path.

    :raises FileNotFoundError: no store in the folder
    :raises StoreError: the store is foreign or corrupt
    :raises ValueError: the store holds no evaluation yet
    """
    directory = Path(directory)
    cells, store = load_results(directory)
    try:
        runs, all_cells = store.runs(), store.cells()
    finally:
        store.close()
    if not cells:
        raise ValueError(f"{directory} holds no evaluations yet: run exo-gym bench --out {directory} first")
    agents = list(dict.fromkeys(sorted({c.agent for c in cells}, key=lambda a: (a == "random", a))))
    strategies = sorted({c.strategy for c in cells}, key=_strategy_key)
    by: dict[tuple[str, str], list[CellResult]] = defaultdict(list)
    for c in cells:
        by[(c.agent, c.strategy)].append(c)
    md: list[str] = []
    add = md.append

    # -- header -------------------------------------------------------------------------------------
    last = runs[-1] if runs else {}
    n_eval = sum(c.n for c in cells)
    add("# exo_gym benchmark report\n")
    add(f"Written {time.strftime('%Y-%m-%d %H:%M:%S')} from `{directory / 'results.sqlite'}`: {len(cells)} runs "
        f"({len(agents)} agents x {len(strategies)} strategies x seeds), {n_eval} walking trials. Each run's result "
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

    # -- Fig. 2 -------------------------------------------------------------------------------------
    red = {k: _mean_sd([c.reduction for c in v]) for k, v in by.items()}
    _bars(directory / "fig2_torque_reduction.png", agents, strategies, red, "human torque reduction [%]",
          "Fig. 2: torque reduction (11) vs passive gait, mean ± 1 sd over seeds")
    add("## Fig. 2: human torque reduction per strategy\n")
    add("![Fig. 2](fig2_torque_reduction.png)\n")
    add("Reduction 1 − J/J_passive of the best feasible trial, % (mean ± 1 sd over seeds; n = seeds).\n")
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
    s6 = {a: max((c for c in by.get((a, "6"), []) if c.best is not None), key=lambda c: c.best["reward"], default=None)
          for a in agents}
    have = [a for a in agents if s6.get(a) is not None]
    if not have:
        add("No feasible strategy-6 trial in the store (strategy 6 not run, or nothing feasible).\n")
    else:
        add("The best feasible strategy-6 trial of each agent over its seeds; each cell lists the agents in the order "
            f"**{' / '.join(have)}** (the paper's cells are CMA-ES / BO). Reductions: "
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
    met = {k: _mean_sd([c.metabolic_reduction for c in v]) for k, v in by.items()}
    passive = [c.best.get("passive_metabolic_cost") for c in cells if c.best is not None]
    passive = [p for p in passive if p is not None]
    _bars(directory / "fig3_metabolic_reduction.png", agents, strategies, met, "metabolic cost reduction [%]",
          "Fig. 3: metabolic cost E_walking vs passive gait (0 = passive), mean ± 1 sd")
    add("## Fig. 3: metabolic cost reduction per strategy\n")
    add("![Fig. 3](fig3_metabolic_reduction.png)\n")
    add("1 − E/E_passive of each run's best trial (by torque reward), % (mean ± 1 sd over seeds)"
        + (f"; passive E_walking = {np.median(passive):.4g} J/kg/m" if passive else "") + ".\n")
    add("| strategy | " + " | ".join(agents) + " |")
    add("|---|" + "---|" * len(agents))
    for s in strategies:
        add(f"| {s} | " + " | ".join(_pct(*met[(a, s)]) if (a, s) in met else "" for a in agents) + " |")
    add("")

    # -- convergence --------------------------------------------------------------------------------
    fig, axes = _fig(3.2 * min(4, len(strategies)), 3.0 * math.ceil(len(strategies) / 4),
                     ncols=min(4, len(strategies)), nrows=math.ceil(len(strategies) / 4))
    for i, s in enumerate(strategies):
        ax = axes[i // 4, i % 4]
        for a in agents:
            runs_ = by.get((a, s), [])
            if not runs_:
                continue
            n = max(c.n for c in runs_)
            curves = np.full((len(runs_), n), np.nan)
            for j, c in enumerate(runs_):
                floored = np.fmax(c.best_so_far, -1.0)  # the passive gait (-1) is always available
                curves[j, : c.n] = floored
                curves[j, c.n:] = floored[-1] if c.n else np.nan
            with np.errstate(all="ignore"), _quiet():
                m = np.nanmean(curves, axis=0)
                sd = np.nanstd(curves, axis=0)
            x = np.arange(1, n + 1)
            (line,) = ax.plot(x, m, label=a, lw=1.5)
            ax.fill_between(x, m - sd, m + sd, color=line.get_color(), alpha=0.2, lw=0)
        ax.axhline(-1.0, color="k", lw=0.6, ls=":")
        ax.set_title(f"strategy {s}", fontsize=9)
        ax.set_xlabel("evaluations", fontsize=8)
        ax.set_ylabel("best-so-far reward", fontsize=8)
        ax.tick_params(labelsize=7)
    for j in range(len(strategies), axes.size):
        axes.flat[j].set_visible(False)
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(directory / "convergence.png")
    add("## Convergence\n")
    add("Fixed budget: best feasible reward so far (−J/J_passive; −1 = passive, dotted, also the floor before the "
        "first feasible trial) against evaluations, mean (line) ± 1 sd (band) over seeds.\n")
    add("![convergence](convergence.png)\n")
    add("Fixed target: evaluations needed to reach each torque reduction: median over the seeds that reached it "
        "(reached / seeds).\n")
    add("| agent | strategy | " + " | ".join(f"{100 * t:g} %" for t in targets) + " |")
    add("|---|---|" + "---|" * len(targets))
    for a in agents:
        for s in strategies:
            runs_ = by.get((a, s), [])
            if not runs_:
                continue
            cols = []
            for t in targets:
                need = []
                for c in runs_:
                    hit = np.nonzero(np.nan_to_num(c.best_so_far, nan=-np.inf) >= -(1.0 - t))[0]
                    if hit.size:
                        need.append(int(hit[0]) + 1)
                cols.append(f"{int(np.median(need)) if need else '—'} ({len(need)}/{len(runs_)})")
            add(f"| {a} | {s} | " + " | ".join(cols) + " |")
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
    tsim = {a: sum(c.eval_time for c in cells if c.agent == a) for a in agents}
    tagt = {a: sum(c.agent_time for c in cells if c.agent == a) for a in agents}
    nev = {a: sum(c.n for c in cells if c.agent == a) for a in agents}
    fig, axes = _fig(6.0, 3.5)
    ax = axes[0, 0]
    x = np.arange(len(agents))
    sim_each = [1e3 * tsim[a] / max(1, nev[a]) for a in agents]
    agt_each = [1e3 * tagt[a] / max(1, nev[a]) for a in agents]
    ax.bar(x, sim_each, 0.6, label="simulation (trial)")
    ax.bar(x, agt_each, 0.6, bottom=sim_each, label="optimiser (ask + tell)")
    ax.set_xticks(x, agents, fontsize=8)
    ax.set_ylabel("time per evaluation [ms]")
    ax.set_title("simulation vs optimiser time per evaluation", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(directory / "time.png")
    add("![time](time.png)\n")
    add("Summed over the stored trials (a resumed run's replayed trials keep their first timing).\n")
    add("| agent | trials | simulation [s] | optimiser [s] | per trial: simulation [ms] | optimiser [ms] | optimiser share |")
    add("|---|---|---|---|---|---|---|")
    for a, se, ae in zip(agents, sim_each, agt_each):
        tot = tsim[a] + tagt[a]
        add(f"| {a} | {nev[a]} | {tsim[a]:.1f} | {tagt[a]:.1f} | {se:.0f} | {ae:.0f} | "
            f"{100 * tagt[a] / tot if tot else 0:.0f} % |")
    add("")

    md.extend(hil_section(directory))  # human-in-the-loop runs, if the store has any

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


class _quiet:
    """Silence numpy's 'mean of empty slice' warnings for all-nan columns."""

    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)
        return self

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
