"""The hil track's own report, ``DIR/hil.md``: metabolic (or torque) reduction against experiment minutes.

Every number is read back from the store (:mod:`.hil_results`: each run's *choice* after each trial, the
time *budget*, r*); nothing is re-run. Besides those:

* a run **reaches a share** q of ``r*`` once its choice's true reduction is at least ``q r*``, after that
  many experiment minutes;
* the **winner's curse** of a run is its choice's measured minus true reduction at the budget: the best
  of noisy measurements is selected for its favourable noise, so it over-states what the setting gives.

Intervals are 95 % bootstrap intervals over seeds (:func:`.statistics.bootstrap_ci`); comparisons are
paired on (strategy, seed) (:func:`.statistics.paired_comparison`). Every number says its n. The figures
are drawn by :mod:`.hil_figures`.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from exo_gym.measurement import measurement_model

from .hil_figures import measured_vs_true_figure, reduction_figure
from .hil_results import HilResults, load_hil, time_to_target
from .statistics import Interval, PairedComparison, bootstrap_ci, paired_comparison

__all__ = ["FIGURES", "SHARES", "hil_headline", "hil_markdown", "winners_curse", "write_hil_report"]

#: The shares of r* of the minutes-to-target table.
SHARES = (0.5, 0.75, 0.9, 0.95)
#: The report's figures: file name -> the function that draws it.
FIGURES = {"hil_reduction.png": reduction_figure, "hil_measured_vs_true.png": measured_vs_true_figure}
#: Bootstrap resamples of the report's intervals.
RESAMPLES = 9999


def _ci(values: Mapping[tuple[str, int], float] | Sequence[float]) -> Interval:
    return bootstrap_ci(values, "mean", n_resamples=RESAMPLES)


def winners_curse(res: HilResults, minutes: float | None = None) -> tuple[PairedComparison | None, int]:
    """Measured minus true reduction of every run's choice at ``minutes`` (default the budget), paired per run
    (keyed ``("s3 bo@60s", seed)``); and how many runs had no choice yet.

    :returns: (the comparison, None without any choice; the runs left out for want of a choice)
    """
    minutes = res.budget_minutes if minutes is None else minutes
    measured, true, missing = {}, {}, 0
    for r in res.runs:
        t, m = r.choice_at(minutes)
        if math.isnan(t):
            missing += 1
            continue
        key = (f"s{r.strategy} {r.label}", r.seed)
        measured[key], true[key] = m, t
    if not measured:
        return None, missing
    return paired_comparison(measured, true, n_resamples=RESAMPLES), missing


def _pct(x: float) -> str:
    return f"{100 * x:.1f}" if math.isfinite(x) else "n/a"


def _interval(iv: Interval, signed: bool = False) -> str:
    """``12.3 [10.1, 14.2]`` in % (points), the interval left out with one observation."""
    sign = "+" if signed and iv.estimate > 0 else ""
    if math.isnan(iv.low):
        return f"{sign}{_pct(iv.estimate)}"
    return f"{sign}{_pct(iv.estimate)} [{_pct(iv.low)}, {_pct(iv.high)}]"


def _unit(res: HilResults) -> str:
    return f"{res.measurement} reduction"


def _seed_text(seeds: Sequence[int]) -> str:
    if len(seeds) > 2 and list(seeds) == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


def _at_budget(res: HilResults, strategy: str, label: str, minutes: float) -> Interval:
    return _ci({(strategy, r.seed): r.delivered(minutes) for r in res.group(strategy, label)})


def _curse_sentence(curse: PairedComparison, missing: int, res: HilResults) -> str:
    """The winner's-curse finding in one sentence, from its numbers."""
    d = curse.difference
    n = f"n = {curse.n_pairs} runs ({len(res.seeds)} seeds)"
    p = "" if math.isnan(curse.p_value) else f", Wilcoxon p = {curse.p_value:.2g}"
    skipped = f"; {missing} runs without a feasible trial left out" if missing else ""
    share = f"measured above true in {curse.wins} of {curse.n_pairs} runs"
    if not math.isnan(d.low) and d.low > 0:
        what = "**winner's curse**: the choice's measurement over-states its true reduction by"
    elif not math.isnan(d.high) and d.high < 0:
        what = "the choice's measurement **under-states** its true reduction by"
    else:
        what = "**no winner's curse detectable**: the choice's measured minus true reduction is"
    return f"{what} {_interval(d, signed=True)} points (95 % CI; {n}{p}; {share}{skipped})."


def hil_headline(res: HilResults) -> list[str]:
    """What ``exo-gym report`` prints for a hil store: the design, per strategy each run label's true reduction
    at the budget (mean [95 % CI] over seeds), and the winner's curse."""
    b = res.budget_minutes
    lines = [(f"hil: {res.measurement} measurement, {len(res.runs)} runs ({', '.join(res.labels)} x strategies "
              f"{','.join(res.strategies)} x seeds {_seed_text(res.seeds)}), {b:g} experiment minutes; true "
              f"{_unit(res)} of the choice at {b:g} min, mean [95 % CI] over seeds, %:")]
    for s in res.strategies:
        star = f" (r* {_pct(res.optimum[s])} %)" if s in res.optimum else ""
        here = [(label, _at_budget(res, s, label, b)) for label in res.labels if res.group(s, label)]
        here.sort(key=lambda x: -x[1].estimate)
        lines.append(f"strategy {s}{star}: " + ", ".join(f"{label} {_interval(iv)} (n={iv.n})" for label, iv in here))
    curse, missing = winners_curse(res)
    if curse is not None:
        lines.append(_curse_sentence(curse, missing, res).replace("**", ""))
    return lines


# -- the report -----------------------------------------------------------------------------------------------


def write_hil_report(directory: str | os.PathLike[str], out: str | os.PathLike[str] | None = None) -> Path:
    """Write ``hil.md`` and its figures into ``out`` (default ``directory``, whose store is only read); returns
    the Markdown file's path.

    :raises NoStoreError: no store in the folder
    :raises NoHilRunsError: the store holds no trial of a measured hil run
    """
    res = load_hil(directory)
    folder = Path(directory if out is None else out)
    for name, draw in FIGURES.items():
        draw(folder / name, res)
    md = ["# exo_gym human-in-the-loop report\n", (f"Written {time.strftime('%Y-%m-%d %H:%M:%S')} from "
          f"`{Path(directory) / 'results.sqlite'}`.\n"), *hil_markdown(res)]
    path = folder / "hil.md"
    path.write_text("\n".join(md) + "\n", encoding="utf-8")
    return path


def hil_markdown(res: HilResults) -> list[str]:
    """The report's sections (Summary to Provenance) as Markdown lines (its figures: :data:`FIGURES`)."""
    b = res.budget_minutes
    unit = _unit(res)
    md: list[str] = []
    add = md.append
    add("## Summary\n")
    add("Printed by `exo-gym report DIR`:\n")
    add("```\n" + "\n".join(hil_headline(res)) + "\n```\n")
    md.extend(_what_was_run(res))

    # -- reduction against minutes ----------------------------------------------------------------------
    add("## Reduction against experiment minutes\n")
    add("![reduction against experiment minutes](hil_reduction.png)\n")
    add(f"True {unit} of the choice (the best-measured feasible trial so far; 0 = passive before the first) "
        "against experiment minutes (not a running maximum: the experimenter never sees the true values, so a lucky "
        "measurement can displace a better setting and the curve fall), one panel per strategy: lines the mean over "
        f"seeds, bars its 95 % bootstrap "
        f"interval (n = {len(res.seeds)} seeds per line); colour the agent, line style the evaluation time; "
        "dashed black: r*, the noise-free reference optimum."
        + {1: " With one seed there is no interval.", 2: " With two seeds an interval is no more than their range."}.get(
            len(res.seeds), "")
        + "\n")
    half = max(1.0, math.floor(b / 2))
    add(f"| strategy | run | at {half:g} min | at {b:g} min | n |")
    add("|---|---|---|---|---|")
    for s in res.strategies:
        for label in res.labels:
            group = res.group(s, label)
            if not group:
                continue
            at_half, at_end = _at_budget(res, s, label, half), _at_budget(res, s, label, b)
            add(f"| {s} | {label} | {_interval(at_half)} | {_interval(at_end)} | {at_end.n} |")
    add("")
    add(f"True {unit}, % (mean [95 % bootstrap CI] over seeds; n = seeds).\n")

    # -- the winner's curse -------------------------------------------------------------------------------
    curse, missing = winners_curse(res)
    add("## Measured against true reduction: the winner's curse\n")
    add("![measured against true reduction](hil_measured_vs_true.png)\n")
    add(f"Each run's choice at {b:g} min: its true {unit} (x) against what its measurement said (y), one panel per "
        f"strategy; colour the agent, marker the evaluation time; grey: every feasible measured trial; the line "
        f"y = x is an exact measurement; dashed: r*. n = {len([r for r in res.runs if not math.isnan(r.choice_at(b)[0])])} "
        "runs with a choice.\n")
    if curse is not None:
        add("Over all runs, " + _curse_sentence(curse, missing, res) + "\n")
    every = np.concatenate(list(res.trials.values())) if res.trials else np.empty((0, 2))
    if len(every):
        bias = _ci(every[:, 0] - every[:, 1])
        beyond = curse is not None and curse.difference.low > bias.high
        add(f"Over every feasible measured trial, chosen or not, measured minus true is {_interval(bias, signed=True)} "
            f"points (95 % CI, n = {bias.n} trials), the measurement's own bias: "
            + ("the choices' gap lies beyond it, so it is selection, the best of noisy measurements being mostly "
               "favourable noise.\n" if beyond else "the choices' gap is not clearly beyond it.\n"))
    add("| strategy | run | measured | true | measured − true | n |")
    add("|---|---|---|---|---|---|")
    for s in res.strategies:
        for label in res.labels:
            chosen = [(r.seed, *r.choice_at(b)) for r in res.group(s, label)]
            chosen = [(seed, t, m) for seed, t, m in chosen if not math.isnan(t)]
            if not chosen:
                continue
            m_iv = _ci({(s, seed): m for seed, _, m in chosen})
            t_iv = _ci({(s, seed): t for seed, t, _ in chosen})
            d_iv = _ci({(s, seed): m - t for seed, t, m in chosen})
            add(f"| {s} | {label} | {_interval(m_iv)} | {_interval(t_iv)} | {_interval(d_iv, signed=True)} | {d_iv.n} |")
    add("")
    add(f"{unit.capitalize()} of the choice at {b:g} min, % (mean [95 % bootstrap CI] over seeds; n = seeds).\n")

    # -- minutes to shares of r* --------------------------------------------------------------------------
    md.extend(_shares_section(res))
    md.extend(_paired_section(res))
    md.extend(_provenance(res))
    return md


def _what_was_run(res: HilResults) -> list[str]:
    b = res.budget_minutes
    model = measurement_model(res.measurement, res.measurement_options)
    keys = (("estimator", "tau", "breath_period", "breath_noise", "window") if res.measurement == "metabolic"
            else ("stride_noise", "settle_time"))
    keys += ("adaptation", "adaptation_time") if model.adaptation else ()
    settings = ", ".join(f"{k} {getattr(model, k)!r}" if isinstance(getattr(model, k), str) or getattr(model, k) is None
                         else f"{k} {getattr(model, k):g}" for k in keys)
    per_time: dict[float, int] = {}  # trials per run at each evaluation time (the most of any run)
    for r in res.runs:
        per_time[r.evaluation_time] = max(per_time.get(r.evaluation_time, 0), len(r.minutes))
    md = ["## What was run\n",
          (f"- **Agents**: {', '.join(res.agents)}; **evaluation times** "
          f"{', '.join(f'{t:g} s ({per_time[t]} trials)' for t in res.evaluation_times)} per trial; each run "
          f"judged at **{b:g} experiment minutes** (the shortest run's span)."),
          (f"- **Strategies** {', '.join(res.strategies)}; **seeds** {_seed_text(res.seeds)} (n = {len(res.seeds)}); "
          f"{len(res.runs)} measured runs, {res.n_trials} trials stored."),
          f"- **Measurement**: {res.measurement} ({settings}; `exo_gym.measurement.MeasurementModel`)."]
    if res.reference_trials:
        md.append("- **Reference**: `cmaes@reference`, CMA-ES on the same measurement without noise or lag, "
                  + ", ".join(f"{n} trials on strategy {s}" for s, n in sorted(res.reference_trials.items()))
                  + "; its best true reduction is r* ("
                  + ", ".join(f"s{s} {_pct(res.optimum[s])} %" if s in res.optimum else f"s{s} none feasible"
                              for s in res.strategies) + ").")
    else:
        md.append("- **Reference**: none (`--reference-budget 0`), so no r* and no minutes-to-r* table.")
    md.append("- **Runs by status**: " + ", ".join(f"{k} {v}" for k, v in sorted(res.statuses.items())) + ".")
    incomplete = [r for r in res.runs if not r.complete]
    if incomplete:
        md.append(f"- **{len(incomplete)} runs are incomplete** (resume with the same `exo-gym bench hil` command): "
                  + ", ".join(f"{r.label} s{r.strategy} seed {r.seed}" for r in incomplete[:10])
                  + ("…" if len(incomplete) > 10 else ""))
    md.append("")
    md.append("The choice after each trial is the feasible trial of best measured reward so far (what an "
              "experimenter would pick), scored by its true, noise-free reduction.\n")
    return md


def _shares_section(res: HilResults) -> list[str]:
    """Minutes until the choice reaches shares of r* (strategies with r* > 0 only; none: no section)."""
    b = res.budget_minutes
    strategies = [s for s in res.strategies if res.optimum.get(s, 0.0) > 0]
    if not strategies:
        return []
    md = ["## Minutes to reach shares of r*\n",
          ("Experiment minutes until the choice's true reduction first reaches the share of r*: the median over seeds "
          f"(a seed that never does counts as never; `> {b:g}` when half or more did not within {b:g} min), "
          "(seeds that reached it within the budget / seeds).\n"),
          "| strategy | r* | run | " + " | ".join(f"{100 * q:g} % of r*" for q in SHARES) + " |",
          "|---|---|---|" + "---|" * len(SHARES)]
    for s in strategies:
        for label in res.labels:
            group = res.group(s, label)
            if not group:
                continue
            cells = []
            for q in SHARES:
                t = [time_to_target(r, q * res.optimum[s]) for r in group]
                med = float(np.median(t))
                reached = sum(v <= b for v in t)
                cells.append(f"{med:.1f} ({reached}/{len(t)})" if med <= b else f"> {b:g} ({reached}/{len(t)})")
            md.append(f"| {s} | {_pct(res.optimum[s])} % | {label} | " + " | ".join(cells) + " |")
    md.append("")
    return md


def _paired_section(res: HilResults) -> list[str]:
    """Agents at the same evaluation time, and an agent's evaluation times, paired on (strategy, seed)."""
    b = res.budget_minutes
    pairs = [(f"{a}@{t:g}s", f"{a2}@{t:g}s") for t in res.evaluation_times
             for a, a2 in itertools.combinations(res.agents, 2)]
    pairs += [(f"{a}@{t:g}s", f"{a}@{t2:g}s") for a in res.agents
              for t, t2 in itertools.combinations(res.evaluation_times, 2)]
    rows = []
    for x, y in pairs:
        vx = {(s, r.seed): r.delivered(b) for s in res.strategies for r in res.group(s, x)}
        vy = {(s, r.seed): r.delivered(b) for s in res.strategies for r in res.group(s, y)}
        common = set(vx) & set(vy)
        if not common:
            continue
        cmp = paired_comparison({k: vx[k] for k in common}, {k: vy[k] for k in common}, n_resamples=RESAMPLES)
        rows.append((x, y, cmp))
    if not rows:
        return []
    n = min(c.n_pairs for _, _, c in rows)
    md = ["## Paired comparisons\n",
          (f"A minus B: the true {_unit(res)} of the choice at {b:g} min, paired on (strategy, seed), in points: the "
          "mean difference [95 % bootstrap CI over the pairs], wins/losses/ties of A, and the two-sided Wilcoxon "
          "signed-rank p-value. With n pairs the smallest possible p is 2/2^n"
          f" (n = {n}: {2 / 2 ** n:.2g}); with few pairs the interval is little more than the differences' range.\n"),
          "| A | B | A − B | wins/losses/ties | p | n |", "|---|---|---|---|---|---|"]
    for x, y, c in rows:
        p = "n/a" if math.isnan(c.p_value) else f"{c.p_value:.2g}"
        md.append(f"| {x} | {y} | {_interval(c.difference, signed=True)} | {c.wins}/{c.losses}/{c.ties} | {p} | "
                  f"{c.n_pairs} ({c.n_seeds} seed{'' if c.n_seeds == 1 else 's'} x {c.n_tasks} "
                  f"strateg{'y' if c.n_tasks == 1 else 'ies'}) |")
    md.append("")
    return md


def _provenance(res: HilResults) -> list[str]:
    if not res.invocations:
        return []
    md = ["## Provenance\n", f"Preset of the last invocation: `{res.invocations[-1].get('preset')}`.\n",
          "| run | started | status | command | git commit |", "|---|---|---|---|---|"]
    for r in res.invocations:
        started = time.strftime("%Y-%m-%d %H:%M", time.localtime(r["started"]))
        md.append(f"| {r['invocation_id']} | {started} | {r['status']} | `{r['command'] or ''}` | `{r['git_commit']}` |")
    md.append("")
    return md
