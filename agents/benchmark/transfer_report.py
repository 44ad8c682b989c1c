"""The transfer benchmark's numbers and ``DIR/transfer.md`` (heat maps, regret against trials).

Definitions (every number is read back from the store; nothing is re-run):

- A walk's *effective reduction* is its torque reduction if it walked feasibly, else 0: the user
  switches the exoskeleton off and walks passively.
- The *per-task optimum* R*(task) is the best feasible reduction of that task's CMA-ES run, floored at 0.
- A method's *regret* on a held-out task is ``100 (R* - effective reduction)`` points of reduction; its
  mean and worst are over held-out tasks and seeds. *Trials* counts every walking trial the method took
  while learning (a one-set candidate walks every training task: one trial per task); the zero-shot
  walk on the held-out task is not counted.
- Adaptation (per optimiser, CMA-ES or GP-BO, and start): the best so far is the best effective reduction
  of the trials so far or 0 (the exoskeleton off, always at hand), so a prediction worse than passive
  costs R* here but more in the zero-shot table; trials until it reaches 90 % of R* (runs that never do
  are counted at their budget and marked), and its regret against trials.
- Time: per unit kind, the units' summed wall time [s] and its share per trial (the full preset's cost is
  estimated from it).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exo_gym.errors import ExoGymError

from .store import Store
from .transfer_tasks import CVAR_ALPHA

__all__ = ["NoTransferError", "TransferResults", "load_transfer", "transfer_headline", "write_transfer_report"]

TARGET = 0.9


class NoTransferError(ExoGymError, LookupError):
    """The results folder holds no finished transfer unit."""


def _eff(row: Mapping[str, Any]) -> float:
    red = row.get("reduction")
    return float(red) if row["feasible"] and red is not None else 0.0


@dataclass
class TransferResults:
    """The transfer numbers of one store, by strategy and seed."""

    train: list[str]
    held_out: list[str]
    optimum: dict[tuple[str, int, str], float]  # (strategy, seed, task) -> R*
    optimum_trials: dict[tuple[str, int, str], int]
    optimum_self: dict[tuple[str, int, str], float]  # the optimum's own best trial: its reduction
    matrix: dict[tuple[str, int], dict[tuple[str, str], tuple[float, bool]]]  # (from, to) -> (reduction, feasible)
    methods: dict[tuple[str, str, int], dict[str, Any]]  # (method, strategy, seed) -> per-task walks, trials
    adapt: dict[tuple[str, str, str, int, str], np.ndarray]  # (agent, start, strategy, seed, task) -> best so far
    cvar_alpha: float = CVAR_ALPHA  # the one-set CVaR's tail fraction
    times: dict[tuple[str, str], list[float]] = dataclasses.field(default_factory=dict)  # (strategy, unit kind) -> [units, trials, wall s]

    @property
    def strategies(self) -> list[str]:
        return sorted({k[0] for k in self.optimum}, key=lambda s: (len(s), s))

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

    @property
    def adapt_runs(self) -> list[tuple[str, str]]:
        """The (agent, start) pairs of the adaptation runs: agents in order, the cold start first."""
        return sorted({k[:2] for k in self.adapt}, key=lambda k: (k[0], k[1] != "cold", k[1]))

    def adapt_summary(self, start: str, strategy: str, agent: str = "cmaes") -> dict[str, Any]:
        """Trials to reach 90 % of R* (mean over held-out tasks and seeds; misses count as the budget)."""
        hits, missed = [], 0
        for (a, m, s, seed, t), curve in self.adapt.items():
            if a != agent or m != start or s != strategy or (s, seed, t) not in self.optimum:
                continue
            target = TARGET * self.optimum[(s, seed, t)]
            reached = np.flatnonzero(curve >= target - 1e-12)
            if reached.size:
                hits.append(int(reached[0]) + 1)
            else:
                hits.append(len(curve))
                missed += 1
        if not hits:
            return {}
        return {"trials": float(np.mean(hits)), "missed": missed, "n": len(hits)}

    def adapt_regret_curve(self, start: str, strategy: str, agent: str = "cmaes") -> np.ndarray:
        """(n,) mean regret [points] of the best so far against trials, over held-out tasks and seeds."""
        curves = [100 * (self.optimum[(s, seed, t)] - c) for (a, m, s, seed, t), c in self.adapt.items()
                  if a == agent and m == start and s == strategy and (s, seed, t) in self.optimum]
        if not curves:
            return np.zeros(0)
        n = min(len(c) for c in curves)
        return np.mean([c[:n] for c in curves], axis=0)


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


def transfer_headline(res: TransferResults) -> list[str]:
    """What ``exo-gym report`` prints for a transfer folder: per strategy, the held-out tasks' own optimum and
    each method's zero-shot regret (mean and worst, points of reduction) with its learning trials."""
    lines = [(f"transfer: train tasks {', '.join(res.train)}; held-out {', '.join(res.held_out)}; zero-shot regret "
              "on the held-out tasks [points of torque reduction below their own optimum]:")]
    methods = sorted({k[0] for k in res.methods}, key=lambda m: (not m.startswith("oneset"), m))
    for s in res.strategies:
        opt = [res.optimum[k] for k in res.optimum if k[0] == s and k[2] in res.held_out]
        parts = [f"per-task optimum {_fmt(100 * np.mean(opt))} %"]
        for m in methods:
            r = res.regret(m, s)
            if r:
                parts.append(f"{m} {_fmt(r['mean'])} (worst {_fmt(r['worst'])}, {_fmt(r['trials'], 0)} trials)")
        lines.append(f"strategy {s}: " + ", ".join(parts))
    return lines


def _fmt(x: float, d: int = 1) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.{d}f}"


def write_transfer_report(directory: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> Path:
    """Write ``transfer.md`` with ``transfer_matrix_s{S}.png`` and ``transfer_adapt.png`` into ``out``
    (default ``directory``); returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    source = Path(directory)
    res = load_transfer(source)
    directory = source if out is None else Path(out)
    tasks = res.train + res.held_out
    md = ["# Transfer: is one parameter set task-invariant?\n",
          (f"Written {time.strftime('%Y-%m-%d %H:%M:%S')} from `{source / 'results.sqlite'}`. Train tasks: "
           f"{', '.join(res.train)}; held-out: {', '.join(res.held_out)}. Regret: points of torque reduction below "
           "the held-out task's own CMA-ES optimum (an infeasible walk counts as 0 % reduction: exoskeleton off). "
           "One set for all (`oneset-*`): CMA-ES on the mean, the worst or the CVaR (the mean over the worst "
           f"{res.cvar_alpha:g} of the training tasks) of the rewards.\n")]
    md.append("## Held-out tasks, zero-shot\n")
    md.append("| strategy | method | regret mean [pts] | regret worst [pts] | feasible share | trials |")
    md.append("|---|---|---|---|---|---|")
    methods = sorted({k[0] for k in res.methods}, key=lambda m: (not m.startswith("oneset"), m))
    for s in res.strategies:
        opt = [res.optimum[(s, seed, t)] for (ss, seed, t) in res.optimum if ss == s and t in res.held_out]
        trials = [res.optimum_trials[k] for k in res.optimum_trials if k[0] == s and k[2] in res.held_out]
        md.append(f"| {s} | per-task optimum (oracle): {_fmt(100 * np.mean(opt))} % | 0 | 0 | 1.00 | "
                  f"{_fmt(np.mean(trials), 0)} per task |")
        md.append(f"| {s} | passive (exoskeleton off) | {_fmt(100 * np.mean(opt))} | {_fmt(100 * np.max(opt))} | 1.00 | 0 |")
        for m in methods:
            r = res.regret(m, s)
            if r:
                md.append(f"| {s} | {m} | {_fmt(r['mean'])} | {_fmt(r['worst'])} | {r['feasible']:.2f} | "
                          f"{_fmt(r['trials'], 0)} |")
    md.append("")
    md.append("## Transfer matrix\n")
    md.append("Reduction [%] of the optimum of the row's task walked on the column's task (mean over seeds); "
              "`x` marks walks infeasible for some seed.\n")
    for s in res.strategies:
        seeds = sorted({seed for (ss, seed) in res.matrix if ss == s})
        if not seeds:
            continue
        R = np.full((len(tasks), len(tasks)), np.nan)
        bad = np.zeros_like(R, dtype=bool)
        for i, a in enumerate(tasks):
            for j, b in enumerate(tasks):
                vals = [res.matrix[(s, seed)].get((a, b)) for seed in seeds]
                vals = [v for v in vals if v is not None]
                if vals:
                    R[i, j] = 100 * np.mean([v[0] for v in vals])
                    bad[i, j] = not all(v[1] for v in vals)
        off = ~np.eye(len(tasks), dtype=bool)
        n_bad = int(bad[off].sum())
        loss = np.diag(R)[None, :] - R  # the column task's own optimum minus the transferred reduction
        md.append(f"Strategy {s}: {n_bad} of {int(off.sum())} cross-walks infeasible for some seed; loss against the "
                  f"walked task's own optimum: mean {_fmt(np.nanmean(loss[off]))}, worst {_fmt(np.nanmax(loss[off]))} "
                  "points.\n")
        fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(tasks), 0.8 + 0.7 * len(tasks)))
        im = ax.imshow(R, cmap="viridis")
        for i in range(len(tasks)):
            for j in range(len(tasks)):
                ax.text(j, i, "x" if bad[i, j] else _fmt(R[i, j]), ha="center", va="center",
                        color="w" if bad[i, j] or not np.isfinite(R[i, j]) or R[i, j] < np.nanmean(R) else "k", fontsize=8)
        ax.set_xticks(range(len(tasks)), tasks, rotation=60, ha="right", fontsize=7)
        ax.set_yticks(range(len(tasks)), tasks, fontsize=7)
        ax.set_xlabel("walked on")
        ax.set_ylabel("optimised on")
        ax.set_title(f"strategy {s}: reduction [%]")
        fig.colorbar(im, ax=ax)
        fig.tight_layout()
        png = f"transfer_matrix_s{s}.png"
        fig.savefig(directory / png, dpi=110)
        plt.close(fig)
        md.append(f"![transfer matrix, strategy {s}]({png})\n")
    runs = res.adapt_runs
    if runs:
        md.append("## Adaptation on held-out tasks\n")
        md.append(f"Each optimiser on each held-out task from a cold start or a prediction; trials until the best so far "
                  f"(best feasible reduction, or 0 % with the exoskeleton off) reaches {TARGET:.0%} of the task's "
                  "optimum (misses counted at the budget).\n")
        md.append("| strategy | agent | start | trials to 90 % | missed | regret after 1 trial [pts] | "
                  "regret at the end [pts] |")
        md.append("|---|---|---|---|---|---|---|")
        fig, axes = plt.subplots(1, len(res.strategies), figsize=(4.5 * len(res.strategies), 3.5), squeeze=False)
        for ax, s in zip(axes[0], res.strategies):
            for agent, m in runs:
                a = res.adapt_summary(m, s, agent)
                c = res.adapt_regret_curve(m, s, agent)
                if not a:
                    continue
                md.append(f"| {s} | {agent} | {m} | {_fmt(a['trials'])} | {a['missed']}/{a['n']} | {_fmt(c[0])} | "
                          f"{_fmt(c[-1])} |")
                ax.plot(np.arange(1, len(c) + 1), c, label=f"{agent} from {m}",
                        linestyle="-" if agent == "cmaes" else "--")
            ax.set_title(f"strategy {s}")
            ax.set_xlabel("trials on the held-out task")
            ax.set_ylabel("regret [points]")
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(directory / "transfer_adapt.png", dpi=110)
        plt.close(fig)
        md.append("\n![regret against trials](transfer_adapt.png)\n")
    md.append("## Time\n")
    md.append("Summed wall time of the finished units (each in one worker process; a unit resumed after a kill counts "
              "both parts).\n")
    md.append("| strategy | unit | units | trials | wall [s] | s per trial |")
    md.append("|---|---|---|---|---|---|")
    for (s, label), (n_jobs, n_trials, wall) in sorted(res.times.items()):
        md.append(f"| {s} | {label} | {n_jobs} | {n_trials} | {_fmt(wall)} | {_fmt(wall / max(n_trials, 1), 3)} |")
    path = directory / "transfer.md"
    path.write_text("\n".join(md) + "\n")
    return path
