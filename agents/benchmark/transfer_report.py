"""The transfer benchmark's numbers and ``DIR/transfer.md``: is one parameter set task-invariant?

Definitions (every number is read back from the store; nothing is re-run):

- A walk's *effective reduction* is its torque reduction if it walked feasibly, else 0: the user
  switches the exoskeleton off and walks passively.
- The *per-task optimum* R*(task) (the *oracle*) is the best feasible reduction of that task's CMA-ES run,
  floored at 0.
- The *nearest training task's optimum* on a held-out task is the matrix walk of the optimum of the
  training task closest to it in the observed features (:func:`.transfer_results.nearest_training`).
- A method's *regret* on a held-out task is ``100 (R* - effective reduction)`` points of reduction, per
  (held-out task, seed) pair; *trials* counts every walking trial the method took while learning (a one-set
  candidate walks every training task: one trial per task; the nearest optimum: every training task's
  CMA-ES run); the zero-shot walk on the held-out task is not counted.
- Every headline number has a 95 % bootstrap interval over the (held-out task, seed) pairs and says how
  many seeds and tasks it rests on; each method is compared with one set (``oneset-mean`` when run) on
  the same pairs (:mod:`.transfer_stats`), and the report ends with the answer those comparisons give.
- Adaptation (per optimiser, CMA-ES or GP-BO, and start): the best so far is the best effective reduction
  of the trials so far or 0 (the exoskeleton off, always at hand), so a prediction worse than passive
  costs R* here but more in the zero-shot table; trials until it reaches 90 % of R* (runs that never do
  are counted at their budget and marked), and its regret against trials.
- Time: per unit kind, the units' summed wall time [s] and its share per trial (the full preset's cost is
  estimated from it).

The numbers are held by :class:`.transfer_results.TransferResults`, the statistics are
:mod:`.transfer_stats`', the figures :mod:`.transfer_figures`'.
"""

from __future__ import annotations

import os
import time
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exo_gym.errors import ExoGymError

from . import transfer_figures as figures
from .statistics import Interval, bootstrap_ci
from .store import Store
from .transfer_results import TARGET, TransferResults, matrix_cells, task_order
from .transfer_stats import NEAREST, ORACLE, PASSIVE, StrategyStats, answer, strategy_statistics
from .transfer_tasks import CVAR_ALPHA

__all__ = ["NoTransferError", "load_transfer", "render_transfer_report", "transfer_headline", "transfer_statistics",
           "write_transfer_report"]


class NoTransferError(ExoGymError, LookupError):
    """The results folder holds no finished transfer unit."""


def _eff(row: Mapping[str, Any]) -> float:
    red = row.get("reduction")
    return float(red) if row["feasible"] and red is not None else 0.0


def load_transfer(directory: str | os.PathLike[str]) -> TransferResults:
    """Read the transfer units of a results folder.

    :raises FileNotFoundError: no store; :raises NoTransferError: no finished transfer unit
    """
    with Store(directory, create=False, read_only=True) as store:
        units = store.units(track="transfer")
        evals = {j["unit_id"]: store.trials(j["unit_id"]) for j in units}
        config = next((r["config"] for r in reversed(store.invocations())
                       if (r["config"] or {}).get("track") == "transfer"), None)
    if not any(j["status"] == "done" for j in units) or config is None:
        raise NoTransferError(f"{directory} holds no finished transfer unit: run exo-gym bench transfer --out {directory} "
                              "first")
    from exo_gym.tasks import suite

    train = [t.name for t in suite(config["suite"], "train")]
    held = [t.name for t in suite(config["suite"], "held-out")]
    res = TransferResults(train, held, {}, {}, {}, defaultdict(dict), {}, {},
                          float(config.get("cvar_alpha", CVAR_ALPHA)))
    for j in units:
        if j["status"] != "done":
            continue
        rows, s, seed = evals[j["unit_id"]], j["strategy"], int(j["seed"])
        label = {"optimum": "per-task optimum (cmaes)", "oneset": "one set (cmaes)", "eval": "walks (matrix, held-out)",
                 "context": f"contextual ({j['method']})"}.get(j["kind"], f"adaptation ({j['spec'].get('agent')})")
        t = res.times.setdefault((s, label), [0, 0, 0.0])
        t[0], t[1], t[2] = t[0] + 1, t[1] + sum(r["walks"] for r in rows), t[2] + (j["wall_time"] or 0.0)
        if j["kind"] == "optimum":
            res.optimum[(s, seed, j["task"])] = max([0.0] + [_eff(r) for r in rows])
            res.optimum_trials[(s, seed, j["task"])] = sum(r["walks"] for r in rows)
        elif j["kind"] in ("oneset", "context"):
            entry = res.methods.setdefault((j["method"], s, seed), {"walks": {}, "trials": 0})
            entry["trials"] += sum(r["walks"] for r in rows)
        elif j["kind"] == "eval" and j["method"] == "matrix":
            for r in rows:
                res.matrix[(s, seed)][(j["task"], r["task"])] = (_eff(r), r["feasible"])
        elif j["kind"] == "eval":
            entry = res.methods.setdefault((j["method"], s, seed), {"walks": {}, "trials": 0})
            entry["walks"] = {r["task"]: (_eff(r), r["feasible"]) for r in rows}
        elif j["kind"] == "adapt":
            res.adapt[(j["spec"]["agent"], j["method"], s, seed, j["task"])] = np.maximum.accumulate([0.0] + [_eff(r) for r in rows])[1:]
    for (s, seed), m in res.matrix.items():
        for (a, b), (red, _) in m.items():
            if a == b:
                res.optimum_self[(s, seed, a)] = red
    return res


def transfer_statistics(res: TransferResults) -> list[StrategyStats]:
    """Per strategy, the headline numbers with their intervals and every method against one set
    (:func:`.transfer_stats.strategy_statistics`); [] without a one-set run."""
    ref = res.reference
    if ref is None:
        return []
    out = []
    for s in res.strategies:
        optimum = res.walks(ORACLE, s)
        methods = [ORACLE, *res.method_names, NEAREST, PASSIVE]
        walks = {m: res.walks(m, s) for m in methods}
        if not walks[ref]:
            continue
        out.append(strategy_statistics(s, {k: v[0] for k, v in optimum.items()}, walks,
                                       {m: res.trials(m, s) for m in methods}, ref))
    return out


def transfer_headline(res: TransferResults) -> list[str]:
    """What ``exo-gym report`` prints for a transfer folder: per strategy, the held-out tasks' own optimum and
    each method's zero-shot regret (mean with its 95 % interval, and worst, points of reduction) with its
    learning trials; then the report's answer."""
    lines = [(f"transfer: train tasks {', '.join(res.train)}; held-out {', '.join(res.held_out)}; zero-shot regret "
              "on the held-out tasks [points of torque reduction below their own optimum; 95 % CI over held-out "
              "tasks x seeds]:")]
    stats = {st.strategy: st for st in transfer_statistics(res)}
    for s in res.strategies:
        opt = [res.optimum[k] for k in res.optimum if k[0] == s and k[2] in res.held_out]
        ci = f" {_interval(stats[s].headlines[ORACLE].reduction, 100)}" if s in stats else ""
        parts = [f"per-task optimum {_fmt(100 * np.mean(opt))}{ci} %"]
        for m in res.method_names:
            r = res.regret(m, s)
            h = stats[s].headlines.get(m) if s in stats else None
            if r:
                ci = f" {_interval(h.regret)}" if h is not None else ""
                parts.append(f"{m} {_fmt(r['mean'])}{ci} (worst {_fmt(r['worst'])}, {_fmt(r['trials'], 0)} trials)")
        if s in stats:
            n = stats[s].headlines[ORACLE].regret
            parts.append(f"n = {n.n} ({n.n_seeds} seed{'s' * (n.n_seeds != 1)} x {n.n_tasks} held-out tasks)")
        lines.append(f"strategy {s}: " + ", ".join(parts))
    if stats:
        lines.append("answer: " + answer(list(stats.values()), _contextual(res)))
    return lines


def _fmt(x: float | None, d: int = 1) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.{d}f}"


def _interval(iv: Interval, scale: float = 1.0, d: int = 1) -> str:
    """``[lo, hi]`` of an :class:`~.statistics.Interval` times ``scale`` (``[-]`` without one)."""
    return "[-]" if not np.isfinite(iv.low) else f"[{iv.low * scale:.{d}f}, {iv.high * scale:.{d}f}]"


def _contextual(res: TransferResults) -> list[str]:
    return [m for m in res.method_names if not m.startswith("oneset-")]


def _n(iv: Interval) -> str:
    return f"{iv.n} ({iv.n_seeds} x {iv.n_tasks})"


def _zero_shot(md: list[str], res: TransferResults, stats: list[StrategyStats]) -> None:
    md.append("## Held-out tasks, zero-shot\n")
    md.append("Mean over (held-out task, seed) pairs with its 95 % bootstrap interval; n = pairs (seeds x held-out "
              "tasks). *Walked*: held-out tasks walked feasibly for every seed. The oracle is the per-task optimum "
              "(trials: per task); *nearest*: the optimum of the training task nearest in the observed features "
              "(trials: every training task's run); passive: the exoskeleton off.\n")
    md.append("| strategy | method | reduction [%] | regret mean [pts] | regret worst [pts] | feasible share | walked | "
              "trials | n (seeds x tasks) |")
    md.append("|---|---|---|---|---|---|---|---|---|")
    for st in stats:
        for m, h in st.headlines.items():
            md.append(f"| {st.strategy} | {m} | {_fmt(100 * h.reduction.estimate)} {_interval(h.reduction, 100)} | "
                      f"{_fmt(h.regret.estimate)} {_interval(h.regret)} | {_fmt(h.worst)} | "
                      f"{h.feasible.estimate:.2f} {_interval(h.feasible, 1, 2)} | {h.walked}/{h.n_tasks} | "
                      f"{_fmt(h.trials, 0)} | {_n(h.regret)} |")
    md.append("")
    md.append("## One set against the others, paired\n")
    md.append(f"Each method minus one set ({stats[0].reference}) in effective reduction [points] on the same "
              "(held-out task, seed) pairs: the mean difference with its 95 % bootstrap interval, the two-sided "
              "Wilcoxon signed-rank p and that p Holm-adjusted per strategy in two families (one set against the oracle "
              "and passive; the methods against one set with the best against the next); wins / losses / ties "
              "over the pairs. *Verdict*: better or worse only when the interval excludes 0 and the adjusted p is "
              "below 0.05. A strategy's last row, when neither is one set: its lowest-regret method against the "
              "next.\n")
    md.append("| strategy | method | against | difference [pts] | p | p (Holm) | wins/losses/ties | n (seeds x tasks) | "
              "verdict |")
    md.append("|---|---|---|---|---|---|---|---|---|")
    for st in stats:
        own = st.runner_up is not None and st.reference not in (st.runner_up.method, st.runner_up.reference)
        for c in st.comparisons + ([st.runner_up] if own else []):
            p = c.paired
            md.append(f"| {st.strategy} | {c.method} | {c.reference} | {p.difference.estimate:+.1f} "
                      f"{_interval(p.difference)} | {_fmt(p.p_value, 3)} | {_fmt(c.p_holm, 3)} | "
                      f"{p.wins}/{p.losses}/{p.ties} | {_n(p.difference)} | {c.verdict} |")
    md.append("")


def _question_figure(md: list[str], res: TransferResults, directory: Path, stats: list[StrategyStats]) -> None:
    held = task_order(res.held_out)
    methods = [ORACLE, *res.method_names, NEAREST]
    strategies = [st.strategy for st in stats]
    walks = {(s, m): res.walks(m, s) for s in strategies for m in methods}
    bands = {}
    for (s, m), w in walks.items():
        for t in held:
            vals = [v[0] for k, v in w.items() if k[0] == t]
            if vals:
                bands[(s, m, t)] = _band(vals)
    n_seeds = max((len(res.seeds(s)) for s in strategies), default=0)
    figures.question_figure(directory / "transfer_question.png", strategies, held, methods, walks, bands, n_seeds)
    md.append(f"![is one set task-invariant?](transfer_question.png)\n\n*Is one set task-invariant?* Per held-out "
              f"task (n = {n_seeds} seed{'s' * (n_seeds != 1)} each), the effective reduction of the per-task "
              "optimum (oracle), the one-set and contextual methods and the nearest training task's optimum: the "
              "mean over seeds with its 95 % bootstrap interval (none for one seed), each seed's walk a dot, an "
              "infeasible walk an × at 0 % (the exoskeleton off); the vertical line is passive (0 %).\n")


def _matrix(md: list[str], res: TransferResults, directory: Path) -> None:
    md.append("## Transfer matrix\n")
    tasks = task_order(res.train + res.held_out)
    for s in res.strategies:
        seeds = sorted({seed for (ss, seed) in res.matrix if ss == s})
        if not seeds:
            continue
        R = np.full((len(tasks), len(tasks)), np.nan)
        bad = np.zeros_like(R, dtype=bool)
        for i, a in enumerate(tasks):
            for j, b in enumerate(tasks):
                vals = [v for v in (res.matrix[(s, seed)].get((a, b)) for seed in seeds) if v is not None]
                if vals:
                    R[i, j] = 100 * np.mean([v[0] for v in vals])
                    bad[i, j] = not all(v[1] for v in vals)
        off = ~np.eye(len(tasks), dtype=bool)
        loss = np.diag(R)[None, :] - R  # the column task's own optimum minus the transferred reduction
        md.append(f"Strategy {s}: {int(bad[off].sum())} of {int(off.sum())} cross-walks infeasible for some seed; "
                  f"loss against the walked task's own optimum (an infeasible walk counted as 0 %): mean "
                  f"{_fmt(np.nanmean(loss[off]))}, worst {_fmt(np.nanmax(loss[off]))} points.\n")
        rows, _, cells = matrix_cells(res, s)
        png = f"transfer_matrix_s{s}.png"
        figures.matrix_figure(directory / png, rows, tasks, cells, res.held_out,
                              f"strategy {s}: reduction [%]\n(mean of the feasible walks, n = {len(seeds)} "
                              f"seed{'s' * (len(seeds) != 1)})")
        md.append(f"![transfer matrix, strategy {s}]({png})\n\n*Strategy {s}*: each set (rows: the optimum of a task, "
                  f"then the one-set and contextual actions) walked on each task (columns), sorted by kind, then slope, "
                  f"speed and subject; * held-out. Colour: the mean reduction of the feasible walks over n = "
                  f"{len(seeds)} seed{'s' * (len(seeds) != 1)}, centred at 0 %; hatched ×: infeasible for every seed; "
                  "k/n×: infeasible for k of n seeds.\n")


def _adaptation(md: list[str], res: TransferResults, directory: Path) -> None:
    runs = res.adapt_runs
    if not runs:
        return
    md.append("## Adaptation on held-out tasks\n")
    md.append(f"Each optimiser on each held-out task from a cold start (the passive gait) or a prediction; trials "
              f"until the best so far (best feasible reduction, or 0 % with the exoskeleton off) reaches "
              f"{TARGET:.0%} of the task's optimum (misses counted at the budget) and the regret of the best so "
              "far, each the mean over (held-out task, seed) pairs with its 95 % bootstrap interval.\n")
    md.append("| strategy | agent | start | trials to 90 % | missed | regret after 1 trial [pts] | "
              "regret at the end [pts] | n (seeds x tasks) |")
    md.append("|---|---|---|---|---|---|---|---|")
    curves, counts, seen = {}, {}, {}  # seen: a plateau's column again is bootstrapped once
    for s in res.strategies:
        for agent, m in runs:
            hits, missed = res.adapt_hits(m, s, agent)
            c = res.adapt_regrets(m, s, agent)
            if not hits or not c.size:
                continue
            h, first, end = bootstrap_ci(hits), bootstrap_ci(c[:, 0]), bootstrap_ci(c[:, -1])
            md.append(f"| {s} | {agent} | {m} | {_fmt(h.estimate)} {_interval(h)} | {missed}/{len(hits)} | "
                      f"{_fmt(first.estimate)} {_interval(first)} | {_fmt(end.estimate)} {_interval(end)} | {_n(h)} |")
            curves[(s, agent, m)] = _curve_bands(c, seen)
            counts[(s, agent, m)] = c.shape[0]
    figures.adaptation_figure(directory / "transfer_adapt.png", res.strategies, curves, counts)
    md.append(f"\n![regret against trials](transfer_adapt.png)\n\n*Adaptation*: the regret of the best so far "
              f"against trials, the mean over n = {figures.n_range(list(counts.values()))} runs (held-out tasks x "
              "seeds) per line with its 95 % bootstrap interval (band); colour: the start (the same colour as its "
              "method in every figure), line style: the optimiser; 0 = the task's own optimum.\n")


def _curve_bands(regrets: np.ndarray, seen: dict[tuple[float, ...], figures.Band]) -> np.ndarray:
    """(3, n) the mean, low and high per trial of (runs, n) regrets; ``seen`` caches a column's band (the best
    so far plateaus: the same column recurs)."""
    out = np.empty((3, regrets.shape[1]))
    for k, col in enumerate(regrets.T):
        key = tuple(col)
        if key not in seen:
            seen[key] = _band(col)
        out[:, k] = seen[key][:3]
    return out


def _band(values: Sequence[float] | np.ndarray) -> figures.Band:
    """The mean of a figure's values with its 95 % bootstrap interval (1999 resamples: a figure's many small
    intervals; the tables' use the default)."""
    iv = bootstrap_ci(list(values), n_resamples=1999)
    return iv.estimate, iv.low, iv.high, iv.n


def write_transfer_report(directory: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> Path:
    """Write ``transfer.md`` with ``transfer_question.png``, ``transfer_matrix_s{S}.png`` and
    ``transfer_adapt.png`` into ``out`` (default ``directory``) from the folder's store; returns its path."""
    source = Path(directory)
    return render_transfer_report(load_transfer(source), source if out is None else Path(out),
                                  f"`{source / 'results.sqlite'}`")


def render_transfer_report(res: TransferResults, directory: Path, source: str) -> Path:
    """Write the report of ``res`` (``transfer.md`` and its figures) into ``directory``; ``source`` names where
    the results came from (its preamble). Returns the Markdown's path."""
    stats = transfer_statistics(res)
    md = ["# Transfer: is one parameter set task-invariant?\n",
          (f"Written {time.strftime('%Y-%m-%d %H:%M:%S')} from {source}. Train tasks: "
           f"{', '.join(task_order(res.train))}; held-out: {', '.join(task_order(res.held_out))}. Regret: points of "
           "torque reduction below the held-out task's own CMA-ES optimum (an infeasible walk counts as 0 % "
           "reduction: exoskeleton off). One set for all (`oneset-*`): CMA-ES on the mean, the worst or the CVaR "
           f"(the mean over the worst {res.cvar_alpha:g} of the training tasks) of the rewards.\n")]
    if stats:
        _zero_shot(md, res, stats)
        _question_figure(md, res, directory, stats)
    _matrix(md, res, directory)
    _adaptation(md, res, directory)
    md.append("## Time\n")
    md.append("Summed wall time of the finished units (each in one worker process; a unit resumed after a kill counts "
              "both parts).\n")
    md.append("| strategy | unit | units | trials | wall [s] | s per trial |")
    md.append("|---|---|---|---|---|---|")
    for (s, label), (n_jobs, n_trials, wall) in sorted(res.times.items()):
        md.append(f"| {s} | {label} | {n_jobs} | {n_trials} | {_fmt(wall)} | {_fmt(wall / max(n_trials, 1), 3)} |")
    md.append("\n## The answer\n")
    md.append(answer(stats, _contextual(res)) if stats else
              "No one-set run finished, so this report cannot say whether one set is task-invariant.")
    path = directory / "transfer.md"
    path.write_text("\n".join(md) + "\n")
    return path
