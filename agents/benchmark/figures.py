"""The benchmark report's PNG figures, drawn on matplotlib's Agg canvas (headless safe).

Each function saves one figure and returns it (for tests to inspect). Values come in as fractions
(0.1 = 10 %) and are drawn in %.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from exo_gym.stats import nan_mean_sd

__all__ = ["convergence_figure", "seed_bars", "time_figure"]

Key = tuple[str, str]  # (agent, strategy)


def _figure(w: float, h: float, ncols: int = 1, nrows: int = 1,
            layout: str | None = None) -> tuple[Figure, np.ndarray]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(w, h), dpi=110, layout=layout)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def _n_label(counts: Sequence[int]) -> str:
    lo, hi = min(counts, default=0), max(counts, default=0)
    return f"n={lo}" if lo == hi else f"n={lo}–{hi}"


def seed_bars(path: Path, agents: Sequence[str], strategies: Sequence[str], values: Mapping[Key, np.ndarray],
              stats: Mapping[Key, tuple[float, float]], ylabel: str, title: str) -> Figure:
    """Bars of mean ± 1 sd over seeds per (agent, strategy), every seed's value as a black dot on its bar.

    :param values: (n_seeds,) per-seed fractions per key (nan = not measured: no dot)
    :param stats: (mean, sd) per key, fractions

    The legend names each agent with its number of seeds n (a range if it differs between strategies).
    """
    fig, axes = _figure(7.0, 4.0)
    ax = axes[0, 0]
    width = 0.8 / max(1, len(agents))
    x = np.arange(len(strategies))
    for k, a in enumerate(agents):
        xs = x + (k - (len(agents) - 1) / 2) * width
        ms = [stats.get((a, s), (math.nan, math.nan)) for s in strategies]
        counts = [len(values[(a, s)]) for s in strategies if (a, s) in values]
        ax.bar(xs, [100 * m for m, _ in ms], width, yerr=[100 * sd for _, sd in ms], capsize=3, alpha=0.75,
               label=f"{a} ({_n_label(counts)})")
        dot_x, dot_y = [], []
        for xi, s in zip(xs, strategies):
            v = np.asarray(values.get((a, s), []), dtype=float)
            v = v[np.isfinite(v)]
            dot_x.extend(xi + np.linspace(-0.25, 0.25, v.size) * width if v.size > 1 else [xi] * v.size)
            dot_y.extend(100 * v)
        ax.scatter(dot_x, dot_y, s=10, color="k", zorder=3)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(x, [f"strategy {s}" for s in strategies], fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, title="agent (n = seeds); dots: seeds", title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    return fig


def convergence_figure(path: Path, agents: Sequence[str], strategies: Sequence[str],
                       curves: Mapping[Key, np.ndarray]) -> Figure:
    """Best-so-far torque reduction (%) against trials, one panel per strategy, mean (line) ± 1 sd (band; the
    sample sd, none for one seed) over seeds, with one legend shared by all panels.

    :param curves: (n_seeds, n_trials) best-so-far reductions per key, fractions
    """
    ncols = min(4, len(strategies))
    nrows = math.ceil(len(strategies) / 4)
    fig, axes = _figure(3.2 * ncols, 3.0 * nrows + 0.4, ncols=ncols, nrows=nrows, layout="constrained")
    colors = {a: f"C{k}" for k, a in enumerate(agents)}
    for i, s in enumerate(strategies):
        ax = axes[i // 4, i % 4]
        for a in agents:
            c = curves.get((a, s))
            if c is None or c.size == 0:
                continue
            m, sd = (100 * v for v in nan_mean_sd(c, axis=0))
            trial = np.arange(1, c.shape[1] + 1)  # 1-based trial numbers
            ax.plot(trial, m, color=colors[a], lw=1.5, label=f"{a} (n={c.shape[0]})")
            ax.fill_between(trial, m - sd, m + sd, color=colors[a], alpha=0.2, lw=0)
        ax.axhline(0.0, color="k", lw=0.6, ls=":")
        ax.set_title(f"strategy {s}", fontsize=9)
        ax.set_xlabel("trials", fontsize=8)
        ax.set_ylabel("best-so-far torque reduction [%]", fontsize=8)
        ax.tick_params(labelsize=7)
    for j in range(len(strategies), axes.size):
        axes.flat[j].set_visible(False)
    handles = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab.split(" (")[0], h)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=max(1, len(handles)),
               fontsize=8)
    fig.savefig(path)
    return fig


def time_figure(path: Path, agents: Sequence[str], feasible_ms: Sequence[float], infeasible_ms: Sequence[float],
                optimiser_ms: Sequence[float], feasible_share: Sequence[float]) -> Figure:
    """Per agent: simulation time of a feasible and of an infeasible trial, and the optimiser's time per trial (ms);
    each agent's share of feasible trials (a fraction) under its name.

    Infeasible trials stop at the fall (and skip the stability check), so they are shorter: an agent's mean time
    per trial mostly reflects how many of its trials are feasible, not its own overhead (the third bar).
    """
    fig, axes = _figure(6.5, 3.8, layout="constrained")
    ax = axes[0, 0]
    x = np.arange(len(agents))
    w = 0.27
    for off, vals, lab in ((-w, feasible_ms, "simulation, feasible trial"),
                           (0.0, infeasible_ms, "simulation, infeasible trial (stops at the fall)"),
                           (w, optimiser_ms, "optimiser (ask + tell) per trial")):
        ax.bar(x + off, vals, w, label=lab)
    ax.set_xticks(x, [f"{a}\n{100 * f:.0f} % feasible" for a, f in zip(agents, feasible_share)], fontsize=8)
    ax.set_ylabel("time per trial [ms]")
    ax.set_title("time per trial: simulation (feasible / infeasible) and optimiser", fontsize=10)
    fig.legend(loc="outside lower center", ncol=2, fontsize=7)
    fig.savefig(path)
    return fig
