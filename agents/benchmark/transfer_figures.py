"""The transfer report's PNG figures, drawn on matplotlib's Agg canvas (headless safe).

Three figures, each saved and returned (for tests to inspect); values come in as fractions (0.1 = 10 %)
and regrets in points, and are drawn in % and points:

- :func:`question_figure`: "is one set task-invariant?": per held-out task, each method's effective
  reduction (mean over seeds with its interval, every seed's walk a dot, an infeasible walk an ×
  at 0 %), passive as the 0 % line.
- :func:`matrix_figure`: sets (rows) walked on tasks (columns), a diverging colour map centred at 0 %,
  held-out tasks starred, cells infeasible for every seed hatched with an ×.
- :func:`adaptation_figure`: regret against trials per start (colour) and optimiser (line style), with
  its interval and a zero line.

:func:`colour` is the one palette: a method (or an adaptation start) has the same colour in every figure.
Legends sit inside the figure's canvas (constrained layout).
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

__all__ = ["INFEASIBLE", "Band", "Cell", "adaptation_figure", "colour", "matrix_figure", "n_range", "question_figure"]

#: The marker of an infeasible walk (the exoskeleton is switched off: 0 % reduction).
INFEASIBLE = "x"
_FIXED = {
    "oracle": "#000000", "passive": "#7f7f7f", "cold": "#7f7f7f", "nearest": "#8c564b",
    "oneset-mean": "#1f77b4", "oneset-worst": "#17becf", "oneset-cvar": "#393b79",
    "ppo": "#ff7f0e", "sac": "#2ca02c", "td3": "#bcbd22", "cbo": "#d62728", "ccmaes": "#9467bd",
}
_OTHER = ("#e377c2", "#aec7e8", "#ffbb78", "#98df8a", "#c5b0d5", "#c49c94", "#f7b6d2", "#dbdb8d")
_AGENT_STYLE = {"cmaes": "-", "bo-optuna": "--"}

#: (mean, low, high, n): an estimate with its interval (NaN ends: none) over n observations.
Band = tuple[float, float, float, int]
#: (value, infeasible, walks): a matrix cell's mean reduction over its feasible walks (NaN: none), how many
#: of its walks were infeasible, and how many there were.
Cell = tuple[float, int, int]


def colour(name: str) -> str:
    """The colour of a method or adaptation start in every figure of the report (a stable hash for a
    name the palette does not know)."""
    return _FIXED.get(name) or _OTHER[zlib.crc32(name.encode()) % len(_OTHER)]


def _figure(w: float, h: float, ncols: int = 1) -> tuple[Figure, np.ndarray]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=(w, h), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(1, ncols, squeeze=False)


def n_range(counts: Sequence[int]) -> str:
    """``"6"``, or ``"4–6"`` when the counts differ (``"0"`` without any)."""
    lo, hi = min(counts, default=0), max(counts, default=0)
    return f"{lo}" if lo == hi else f"{lo}–{hi}"


def _legend(fig: Figure, axes: np.ndarray, extra: Mapping[str, object] | None = None) -> None:
    """One legend of every panel's labels (and ``extra``) right of the panels, inside the canvas (the
    constrained layout makes room for it)."""
    handles: dict[str, object] = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    handles.update(extra or {})
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="outside right upper", fontsize=7)


def _error(band: Band) -> tuple[float, list[list[float]] | None]:
    """The centre [%] and the asymmetric error bar [%] of a band (None without an interval)."""
    m, lo, hi, _ = band
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo == hi:
        return 100 * m, None
    return 100 * m, [[100 * (m - lo)], [100 * (hi - m)]]


def question_figure(path: Path, strategies: Sequence[str], tasks: Sequence[str], methods: Sequence[str],
                    walks: Mapping[tuple[str, str], Mapping[tuple[str, int], tuple[float, bool]]],
                    bands: Mapping[tuple[str, str, str], Band], n_seeds: int) -> Figure:
    """Per held-out task (rows, in ``tasks`` order), each method's effective reduction [%], one panel per
    strategy; passive is the 0 % line.

    :param methods: the methods drawn, top to bottom within a task (the oracle first)
    :param walks: (strategy, method) -> (task, seed) -> (effective reduction, feasible): every seed's walk,
        a dot, or an × at 0 % when infeasible
    :param bands: (strategy, method, task) -> the mean over seeds with its interval (a marker with an error
        bar; no marker when every seed's walk was infeasible)
    :param n_seeds: seeds per task (the title's n)
    """
    rows = max(1, len(tasks))
    fig, axes = _figure(4.6 * len(strategies) + 1.8, 1.6 + rows * max(0.55, 0.12 * len(methods)), len(strategies))
    offsets = np.linspace(-0.36, 0.36, len(methods)) if len(methods) > 1 else np.zeros(1)
    for k, (ax, s) in enumerate(zip(axes[0], strategies)):
        ax.axvline(0.0, color=colour("passive"), lw=1.2, label="passive (0 %)")
        for off, m in zip(offsets, methods):
            c = colour(m)
            shown = False
            for i, t in enumerate(tasks):
                y = i + off
                seeds = [(k[1], v) for k, v in walks.get((s, m), {}).items() if k[0] == t]
                ok = [100 * red for _, (red, f) in seeds if f]
                bad = [0.0 for _, (_, f) in seeds if not f]
                ax.scatter(ok, [y] * len(ok), s=9, color=c, alpha=0.45, lw=0, zorder=2)
                ax.scatter(bad, [y] * len(bad), s=28, marker=INFEASIBLE, color=c, lw=1.2, zorder=3, gid="infeasible")
                band = bands.get((s, m, t))
                if band is None or not ok:
                    continue
                x, err = _error(band)
                ax.errorbar([x], [y], xerr=err, fmt="o", ms=4.5, color=c, capsize=2, lw=1.1, zorder=4,
                            label=None if shown else m)
                shown = True
        for i in range(1, len(tasks)):
            ax.axhline(i - 0.5, color="#cccccc", lw=0.5)
        ax.set_yticks(range(len(tasks)), tasks if k == 0 else [], fontsize=7)  # the same rows in every panel
        ax.set_ylim(len(tasks) - 0.5, -0.5)
        ax.set_xlabel("effective torque reduction on the held-out task [%]", fontsize=8)
        ax.set_title(f"strategy {s}: mean over n = {n_seeds} seed{'s' * (n_seeds != 1)} per task\n(bar: 95 % CI; "
                     "dots: seeds)", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(axis="x", lw=0.3, alpha=0.5)
    from matplotlib.lines import Line2D

    _legend(fig, axes, {"infeasible (0 %)": Line2D([], [], marker=INFEASIBLE, color="k", ls="", ms=6)})
    fig.savefig(path)
    return fig


def matrix_figure(path: Path, rows: Sequence[str], columns: Sequence[str], cells: Mapping[tuple[str, str], Cell],
                  held_out: Sequence[str], title: str) -> Figure:
    """Sets (rows) walked on tasks (columns): the mean reduction [%] of the feasible walks, coloured on a
    diverging map centred at 0 %; a held-out task (row or column) is starred; a cell whose every walk was
    infeasible is hatched grey with an ×; one with some infeasible walks says how many (up to 24 columns,
    with each cell's value) or has a small × (more columns).

    :param cells: (row, column) -> :data:`Cell`; a missing pair is left blank
    """
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import CenteredNorm
    from matplotlib.patches import Rectangle

    held = set(held_out)
    row, col = {r: i for i, r in enumerate(rows)}, {c: j for j, c in enumerate(columns)}
    values = np.full((len(rows), len(columns)), np.nan)
    for (r, c), (v, _, _) in cells.items():
        values[row[r], col[c]] = 100 * v
    finite = values[np.isfinite(values)]
    norm = CenteredNorm(0.0, halfrange=max(1.0, float(np.abs(finite).max())) if finite.size else 1.0)
    small = len(columns) <= 24  # room for each cell's value
    fig, axes = _figure(2.2 + (0.42 if small else 0.24) * len(columns), 1.6 + (0.34 if small else 0.2) * len(rows))
    ax = axes[0, 0]
    im = ax.imshow(np.ma.masked_invalid(values), cmap="RdBu", norm=norm, aspect="auto")
    every = [(col[c], row[r]) for (r, c), (_, bad, n) in cells.items() if bad == n]
    some = [(col[c], row[r], bad, n) for (r, c), (_, bad, n) in cells.items() if 0 < bad < n]
    if every:
        ax.add_collection(PatchCollection([Rectangle((j - 0.5, i - 0.5), 1, 1) for j, i in every], facecolor="#d9d9d9",
                                          edgecolor="#555555", hatch="///", lw=0, gid="infeasible-hatch"))
        ax.scatter(*zip(*every), marker=INFEASIBLE, s=40 if small else 14, color="k", lw=1, gid="infeasible")
    if small:
        for (r, c), (v, bad, n) in cells.items():
            if bad < n:
                ax.text(col[c], row[r], f"{100 * v:.1f}" + (f"\n{bad}/{n}×" if bad else ""), ha="center",
                        va="center", fontsize=6.5, color="w" if abs(100 * v) > 0.6 * norm.halfrange else "k")
    elif some:
        ax.scatter([j for j, *_ in some], [i for _, i, *_ in some], marker=INFEASIBLE, s=6, color="k", lw=0.6,
                   gid="infeasible-some")
    ax.set_xticks(range(len(columns)), [f"{c} *" if c in held else c for c in columns], rotation=60, ha="right",
                  fontsize=7)
    ax.set_yticks(range(len(rows)), [f"{r} *" if r in held else r for r in rows], fontsize=7)
    for lab in ax.get_xticklabels() + ax.get_yticklabels():
        if lab.get_text().endswith(" *"):
            lab.set_fontweight("bold")
    ax.set_xlabel("walked on (* held-out)", fontsize=8)
    ax.set_ylabel("set: optimum of a task (* held-out), one set, contextual", fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, label="reduction [%] (× / hatched: infeasible)", shrink=0.8)
    fig.savefig(path)
    return fig


def adaptation_figure(path: Path, strategies: Sequence[str], curves: Mapping[tuple[str, str, str], np.ndarray],
                      counts: Mapping[tuple[str, str, str], int]) -> Figure:
    """Regret [points] of the best so far against trials on the held-out task, one panel per strategy: a colour
    per start (:func:`colour`), a line style per optimiser, the mean with its 95 % interval as a band.

    :param curves: (strategy, agent, start) -> (3, n) the mean, low and high per trial [points]
    :param counts: (strategy, agent, start) -> the runs (held-out tasks x seeds) each mean is over
    """
    fig, axes = _figure(4.6 * len(strategies) + 2.2, 3.9, len(strategies))
    for ax, s in zip(axes[0], strategies):
        for (ss, agent, start), c in curves.items():
            if ss != s or c.shape[1] == 0:
                continue
            x = np.arange(1, c.shape[1] + 1)
            col = colour(start)
            ax.plot(x, c[0], color=col, ls=_AGENT_STYLE.get(agent, ":"), lw=1.5, label=f"{agent} from {start}")
            ok = np.isfinite(c[1]) & np.isfinite(c[2])
            ax.fill_between(x[ok], c[1][ok], c[2][ok], color=col, alpha=0.12, lw=0)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_title(f"strategy {s} (n = {n_range([v for k, v in counts.items() if k[0] == s])} runs per line)",
                     fontsize=9)
        ax.set_xlabel("trials on the held-out task", fontsize=8)
        ax.set_ylabel("regret of the best so far [points]", fontsize=8)
        ax.tick_params(labelsize=7)
    _legend(fig, axes)
    fig.savefig(path)
    return fig
