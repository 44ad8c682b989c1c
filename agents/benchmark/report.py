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

This module only renders: the values come from :mod:`.analysis` (the store as pandas tables, pure analysis
functions over them), the PNG figures from :mod:`.figures`. Every "± sd" is the sample sd (ddof 1,
:data:`exo_gym.stats.SD_DDOF`), as in ``exo-gym normative``'s Fig. 4.
"""

from __future__ import annotations

import math
import os
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from exo_gym.errors import ExoGymError
from exo_gym.strategies import TABLE_III, get_strategy

from .analysis import (
    PHASES,
    TABLE_III_ROWS,
    StoreTables,
    convergence_curves,
    design,
    fixed_target,
    load_tables,
    normalised_scores,
    per_seed,
    rank_sum_tests,
    run_table,
    table_iii_runs,
    time_split,
)
from .figures import convergence_figure, seed_bars, time_figure
from .timing import idle_text, store_idle

__all__ = ["DEFAULT_TARGETS", "EmptyStoreError", "ReportFolderError", "headline", "render_markdown", "write_report"]


class EmptyStoreError(ExoGymError, LookupError):
    """The store holds no trial of the optimiser track yet."""


class ReportFolderError(ExoGymError, OSError):
    """The report cannot be written into the folder (read-only, not a folder, ...)."""

DEFAULT_TARGETS = (0.05, 0.1, 0.2, 0.3)


def _pct(m: float, s: float | None = None) -> str:
    """``12.3`` or ``12.3 ± 4.5`` (fractions shown in %); the sd is left out when undefined (one seed)."""
    if not math.isfinite(m):
        return "n/a"
    return f"{100 * m:.1f}" + ("" if s is None or not math.isfinite(s) else f" ± {100 * s:.1f}")


def _seed_list(seeds: Sequence[int]) -> str:
    if seeds and list(seeds) == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def headline(runs: pd.DataFrame) -> list[str]:
    """The report's headline from a run table (:func:`.analysis.run_table`): the design, then per strategy each
    agent's torque reduction (mean ± 1 sd over its n seeds, %), the best mean first."""
    d = design(runs)
    red = per_seed(runs, "reduction")
    lines = [(f"{d.label()}, seeds {_seed_list(d.seeds)}, {d.n_trials} walking trials; torque reduction of each "
              "run's best feasible trial, mean ± 1 sd over seeds:")]
    for s in d.strategies:
        here = sorted(((a, red[(a, s)]) for a in d.agents if (a, s) in red), key=lambda x: -x[1].mean_sd[0])
        lines.append(f"strategy {s}: " + ", ".join(f"{a} {_pct(*st.mean_sd)} % (n={st.n})" for a, st in here))
    return lines


def write_report(directory: str | os.PathLike[str], *, targets: Sequence[float] = DEFAULT_TARGETS,
                 out: str | os.PathLike[str] | None = None) -> Path:
    """Write ``report.md`` and its figures into ``out`` (default ``directory``, whose store is only read);
    returns the Markdown file's path.

    :raises NoStoreError: no store in the folder
    :raises StoreError: the store is foreign, corrupt or damaged
    :raises EmptyStoreError: the store holds no trial of the optimiser track yet
    :raises ArgumentError: a target is not in (0, 1]
    """
    source = Path(directory)
    tables = load_tables(source)
    if tables.trials.empty:
        raise EmptyStoreError(f"{source} holds no trials yet: run exo-gym bench TRACK --out {source} first")
    folder = source if out is None else Path(out)
    md = render_markdown(tables, folder, targets)
    md.extend(_provenance(tables))
    path = folder / "report.md"
    path.write_text("\n".join(md) + "\n", encoding="utf-8")
    return path


def render_markdown(tables: StoreTables, folder: Path, targets: Sequence[float] = DEFAULT_TARGETS) -> list[str]:
    """The report's Markdown lines up to its provenance; draws its figures into ``folder``."""
    trials = tables.trials
    runs = run_table(trials)
    reach = fixed_target(trials, targets)  # checks the targets before anything is drawn
    d = design(runs)
    agents, strategies = d.agents, d.strategies
    has_run = set(zip(runs["agent"], runs["strategy"]))
    md: list[str] = []
    add = md.append

    # -- header -------------------------------------------------------------------------------------
    last = tables.invocations[-1] if tables.invocations else {}
    add("# exo_gym benchmark report\n")
    add(f"Written {time.strftime('%Y-%m-%d %H:%M:%S')} from `{tables.path}`: {d.label()}, "
        f"agents {', '.join(agents)}, strategies {', '.join(strategies)}, seeds {_seed_list(d.seeds)}; "
        f"{d.n_trials} walking trials. Each run's result "
        "is its best feasible trial, floored at the passive gait (0 %: action 0, no shaping, is always available); runs "
        "without any feasible trial are marked `*`.\n")
    status_counts = Counter(c["status"] for c in tables.cells)
    add("Runs by status: " + ", ".join(f"{k} {v}" for k, v in sorted(status_counts.items())) + ". "
        f"Preset of the last invocation: `{last.get('preset')}`; git commit `{last.get('git_commit')}`.\n")
    incomplete = runs[runs["n"] < runs["budget"]]
    if len(incomplete):
        add(f"**{len(incomplete)} runs are incomplete** (fewer trials than their budget; resume with the same "
            "`exo-gym bench` command): " + ", ".join(f"{r.agent} s{r.strategy} seed {r.seed} ({r.n}/{r.budget})"
                                                   for r in incomplete.head(10).itertuples())
            + ("…" if len(incomplete) > 10 else "") + "\n")
    failed = [c for c in tables.cells if c["status"] == "failed"]
    for c in failed:
        add(f"- failed: {c['agent']} s{c['strategy']} seed {c['seed']}: {c['error']}")
    if failed:
        add("")
    add("## Summary\n")
    add("Printed by `exo-gym report DIR`:\n")
    add("```\n" + "\n".join(headline(runs)) + "\n```\n")

    # -- Fig. 2 -------------------------------------------------------------------------------------
    red = per_seed(runs, "reduction")
    no_feasible = set(zip(runs.loc[runs["best_index"] < 0, "agent"], runs.loc[runs["best_index"] < 0, "strategy"]))
    seed_bars(folder / "fig2_torque_reduction.png", agents, strategies, {k: v.values for k, v in red.items()},
              {k: v.mean_sd for k, v in red.items()}, "human torque reduction [%]",
              "Fig. 2: torque reduction (11) vs passive gait, mean ± 1 sd over seeds")
    add("## Fig. 2: human torque reduction per strategy\n")
    add("![Fig. 2](fig2_torque_reduction.png)\n")
    add("Reduction 1 − J/J_passive of the best feasible trial, % (bars: mean ± 1 sd over seeds; dots: the seeds; "
        "n = seeds).\n")
    add("| strategy | " + " | ".join(agents) + " |")
    add("|---|" + "---|" * len(agents))
    for s in strategies:
        cols = [f"{_pct(*red[(a, s)].mean_sd)}{'*' if (a, s) in no_feasible else ''} (n={red[(a, s)].n})"
                if (a, s) in red else "" for a in agents]
        add(f"| {s} | " + " | ".join(cols) + " |")
    add("")

    # -- Table III ----------------------------------------------------------------------------------
    add("## Table III: best strategy-6 parameters per agent\n")
    s6 = table_iii_runs(runs, trials)
    have = list(s6)
    if not have:
        add("No feasible strategy-6 trial in the store (strategy 6 not run, or nothing feasible).\n")
    else:
        add("The best feasible strategy-6 trial of each agent over its seeds; each cell lists the agents in the order "
            f"**{' / '.join(have)}** (the paper's order, CMA-ES / BO, then the others). Reductions: "
            + ", ".join(f"{a} {_pct(max(0.0, s6[a]['reduction']))} % (seed {s6[a]['seed']})" for a in have) + ".\n")
        add("| parameter | " + " | ".join(f"{p} contact" if p != "flat" else "flat foot" for p in PHASES) + " |")
        add("|---|" + "---|" * len(PHASES))
        for name in TABLE_III_ROWS:
            cols = [" / ".join(f"{s6[a].get(f'param.{name}_{ph}', math.nan):.3f}" for a in have) for ph in PHASES]
            add(f"| {name} | " + " | ".join(cols) + " |")
        add("")
        paper = {k: dict(zip(get_strategy(6).names, v)) for k, v in TABLE_III.items()}
        add("The paper's Table III for comparison (CMA-ES / BO):\n")
        add("| parameter | " + " | ".join(f"{p} contact" if p != "flat" else "flat foot" for p in PHASES) + " |")
        add("|---|" + "---|" * len(PHASES))
        for name in TABLE_III_ROWS:
            add(f"| {name} | " + " | ".join(
                f"{paper['cmaes'][f'{name}_{ph}']:.3f} / {paper['bo'][f'{name}_{ph}']:.3f}" for ph in PHASES) + " |")
        add("")

    # -- Fig. 3 -------------------------------------------------------------------------------------
    met = per_seed(runs, "metabolic_reduction")
    passive = runs["passive_metabolic_cost"].dropna()
    seed_bars(folder / "fig3_metabolic_reduction.png", agents, strategies, {k: v.values for k, v in met.items()},
              {k: v.mean_sd for k, v in met.items()}, "metabolic cost reduction [%]",
              "Fig. 3: metabolic cost E_walking vs passive gait (0 = passive), mean ± 1 sd over seeds")
    add("## Fig. 3: metabolic cost reduction per strategy\n")
    add("![Fig. 3](fig3_metabolic_reduction.png)\n")
    add("1 − E/E_passive of each run's best trial (by torque reward), % (bars: mean ± 1 sd over seeds; dots: the "
        "seeds; n = seeds)"
        + (f"; passive E_walking = {np.median(passive):.4g} J/kg/m" if len(passive) else "") + ".\n")
    add("| strategy | " + " | ".join(agents) + " |")
    add("|---|" + "---|" * len(agents))
    for s in strategies:
        add(f"| {s} | " + " | ".join(f"{_pct(*met[(a, s)].mean_sd)} (n={met[(a, s)].n})" if (a, s) in met else ""
                                     for a in agents) + " |")
    add("")

    # -- convergence --------------------------------------------------------------------------------
    convergence_figure(folder / "convergence.png", agents, strategies, convergence_curves(trials))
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
    budgets = runs.groupby(["agent", "strategy"])["budget"].max()
    for a in agents:
        for s in strategies:
            if (a, s) not in reach:
                continue
            cols = [f"{r.median:g}" if math.isfinite(r.median) else f"> {budgets[(a, s)]}" for r in reach[(a, s)]]
            add(f"| {a} | {s} | " + " | ".join(f"{m} ({r.reached}/{r.n})" for m, r in zip(cols, reach[(a, s)])) + " |")
    add("")

    # -- normalised score ---------------------------------------------------------------------------
    add("## Score normalised against random search\n")
    add("Bayesmark's normalisation of each run's best objective y = −(best reward) (J/J_passive, penalties included): "
        "(y − y*) / (y_random − y*), y* the best found on that strategy by any agent and seed, y_random the median "
        "over random search's seeds. 0 = the best found, 1 = random search's median; lower is better. Mean over seeds.\n")
    scores = normalised_scores(runs)
    if scores.empty:
        add("Not available: the store has no `random` runs (add `random` to `--agents`).\n")
    else:
        add("| agent | " + " | ".join(f"s{s}" for s in strategies) + " | mean |")
        add("|---|" + "---|" * (len(strategies) + 1))
        for a in agents:
            row = scores.loc[a]
            cols = [f"{row[s]:.2f}" if math.isfinite(row[s]) else
                    ("n/a" if (a, s) in has_run and ("random", s) in has_run else "") for s in strategies]
            mean = f"{row.mean():.2f}" if row.notna().any() else ""
            add(f"| {a} | " + " | ".join(cols) + f" | {mean} |")
        add("")

    # -- rank-sum tests -----------------------------------------------------------------------------
    add("## Rank-sum tests between agents\n")
    add("Two-sided Mann-Whitney U test (`scipy.stats.mannwhitneyu`) of the runs' best rewards, per strategy and pair "
        "of agents; the last column names the agent with the higher median. With n seeds per agent the smallest possible p-value "
        "is 2/C(2n, n) (n = 2: 0.33; n = 6: 0.0022).\n")
    if len(agents) < 2:
        add("Only one agent in the store.\n")
    else:
        add("| strategy | pair | n | U | p | higher median |")
        add("|---|---|---|---|---|---|")
        for t in rank_sum_tests(runs).itertuples():
            add(f"| {t.strategy} | {t.a} vs {t.b} | {t.n_a}, {t.n_b} | {t.U:.1f} | {t.p:.3g} | {t.higher} |")
        add("")

    # -- time ---------------------------------------------------------------------------------------
    add("## Time: simulation vs optimiser\n")
    split = time_split(trials)
    time_figure(folder / "time.png", agents, [split[a].per_feasible_ms for a in agents],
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
    add(idle_text(store_idle(tables.invocations, tables.spans)))
    return md


def _provenance(tables: StoreTables) -> list[str]:
    md = ["## Provenance\n", "| run | started | status | command | git commit |", "|---|---|---|---|---|"]
    for r in tables.invocations:
        started = time.strftime("%Y-%m-%d %H:%M", time.localtime(r["started"]))
        md.append(f"| {r['invocation_id']} | {started} | {r['status']} | `{r['command'] or ''}` | `{r['git_commit']}` |")
    md.append("")
    if tables.invocations:
        last = tables.invocations[-1]
        versions = last.get("versions") or {}
        md.append("Package versions (last run): " + ", ".join(f"{k} {v}" for k, v in versions.items() if v) + ".\n")
        spec = last.get("env_spec") or {}
        cfg = last.get("config") or {}
        md.append(f"Env: `{spec.get('id')}` (`{spec.get('entry_point')}`), env kwargs `{cfg.get('env_kwargs')}`, "
                  f"agent kwargs `{cfg.get('agent_kwargs')}`"
                  + (f", budget {cfg['budget']}" if "budget" in cfg else "") + ".\n")
    return md
