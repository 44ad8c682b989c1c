"""The hil report's PNG figures (matplotlib's Agg canvas, headless safe): reduction against experiment
minutes, and measured against true reduction of each run's choice.

Both figures give each agent one colour (:func:`agent_colours`, the paper's agent order) and each evaluation
time one line style or marker, draw r* (the noise-free reference optimum) as a dashed black line, and
keep the legend inside the canvas. Values come in as fractions and are drawn in %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .hil_results import HilResults
from .statistics import bootstrap_ci

__all__ = ["agent_colours", "measured_vs_true_figure", "reduction_figure"]

_STYLES = ("-", "--", ":", "-.")
_MARKERS = ("o", "s", "^", "D", "v")
#: The narrowest figure [in], and the width of one legend column [in].
_MIN_WIDTH, _LEGEND_COLUMN = 6.4, 2.2
#: Minutes (as shares of the budget) at which the reduction figure draws its intervals.
_MARKS = (0.25, 0.5, 0.75, 1.0)


def agent_colours(agents: Sequence[str]) -> dict[str, str]:
    """One matplotlib colour per agent, in the given order (``C0``, ``C1``, ...)."""
    return {a: f"C{k % 10}" for k, a in enumerate(agents)}


def _figure(n_panels: int, width: float, height: float) -> tuple[Figure, np.ndarray]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(max(_MIN_WIDTH, width * n_panels), height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(1, n_panels, squeeze=False, sharex=True, sharey=True)[0]


def _legend(fig: Figure, axes: np.ndarray) -> None:
    """One legend for all panels, below them, as many columns as the figure's width holds."""
    handles: dict[str, object] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    ncol = max(1, min(len(handles), int(fig.get_figwidth() // _LEGEND_COLUMN)))
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=ncol, fontsize=7)


def reduction_figure(path: Path, res: HilResults) -> Figure:
    """True reduction of the choice against experiment minutes, one panel per strategy: per run label the mean
    over seeds (line) and its 95 % bootstrap interval at quarters of the budget (bars); r* dashed."""
    b = res.budget_minutes
    colours = agent_colours(res.agents)
    times = res.evaluation_times
    fig, axes = _figure(len(res.strategies), 4.2, 3.6)
    grid = np.linspace(0.0, b, 121)
    for ax, s in zip(axes, res.strategies):
        labels = [lab for lab in res.labels if res.group(s, lab)]
        for k, label in enumerate(labels):
            group = res.group(s, label)
            agent, t = group[0].agent, group[0].evaluation_time
            style = _STYLES[times.index(t) % len(_STYLES)]
            curves = 100 * np.array([[r.delivered(m) for m in grid] for r in group])
            ax.plot(grid, curves.mean(axis=0), color=colours[agent], ls=style, lw=1.4,
                    label=f"{label} (n={len(group)})")
            marks = [q * b + (k - (len(labels) - 1) / 2) * 0.012 * b for q in _MARKS]  # offset: bars side by side
            ivs = [bootstrap_ci([r.delivered(q * b) for r in group], n_resamples=1999) for q in _MARKS]
            est = np.array([100 * iv.estimate for iv in ivs])
            low = np.array([100 * iv.low if math.isfinite(iv.low) else 100 * iv.estimate for iv in ivs])
            high = np.array([100 * iv.high if math.isfinite(iv.high) else 100 * iv.estimate for iv in ivs])
            ax.errorbar(marks, est, yerr=[est - low, high - est], fmt="none", ecolor=colours[agent], capsize=2, lw=1)
        if s in res.optimum:
            ax.axhline(100 * res.optimum[s], color="k", ls="--", lw=1, label="r* (noise-free reference)")
        ax.axhline(0.0, color="k", ls=":", lw=0.6)
        ax.set_title(f"strategy {s}", fontsize=9)
        ax.set_xlabel("experiment time [min]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel(f"true {res.measurement} reduction of the choice [%]", fontsize=8)
    _legend(fig, axes)
    fig.savefig(path)
    return fig


def measured_vs_true_figure(path: Path, res: HilResults) -> Figure:
    """Measured against true reduction of each run's choice at the budget, one panel per strategy: every
    feasible measured trial in grey behind, the identity line, r* dashed (vertical: a true reduction)."""
    b = res.budget_minutes
    colours = agent_colours(res.agents)
    times = res.evaluation_times
    fig, axes = _figure(len(res.strategies), 4.0, 4.0)
    everything = [100 * v for v in res.trials.values() if len(v)]
    stars = [100 * v for v in res.optimum.values()]
    lo = min([0.0, *(float(v.min()) for v in everything)])
    hi = max([1.0, *stars, *(float(v.max()) for v in everything)])
    for ax, s in zip(axes, res.strategies):
        trials = res.trials.get(s)
        if trials is not None and len(trials):
            ax.scatter(100 * trials[:, 1], 100 * trials[:, 0], s=4, color="0.75", lw=0, label="every measured trial")
        for label in res.labels:
            group = res.group(s, label)
            if not group:
                continue
            pts = np.array([r.choice_at(b) for r in group])
            pts = pts[~np.isnan(pts[:, 0])]
            agent, t = group[0].agent, group[0].evaluation_time
            ax.scatter(100 * pts[:, 0], 100 * pts[:, 1], s=22, color=colours[agent],
                       marker=_MARKERS[times.index(t) % len(_MARKERS)], edgecolor="k", lw=0.4,
                       label=f"{label} (n={len(pts)})", zorder=3)
        ax.plot([lo, hi], [lo, hi], color="k", lw=0.8, label="measured = true")
        if s in res.optimum:
            ax.axvline(100 * res.optimum[s], color="k", ls="--", lw=1, label="r* (noise-free reference)")
        ax.set_title(f"strategy {s}", fontsize=9)
        ax.set_xlabel(f"true {res.measurement} reduction [%]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel(f"measured {res.measurement} reduction [%]", fontsize=8)
    _legend(fig, axes)
    fig.savefig(path)
    return fig
