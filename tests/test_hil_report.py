"""The hil report (``hil.md``) on constructed runs whose answers are known: the winner's curse present or
absent, r* drawn in both figures, minutes to shares of r*, no rank-sum table, every section with content."""

from __future__ import annotations

import math
import re
from collections import Counter

import numpy as np
import pytest

from agents.benchmark.hil_figures import agent_colours, measured_vs_true_figure, reduction_figure
from agents.benchmark.hil_report import SHARES, hil_headline, hil_markdown, winners_curse
from agents.benchmark.hil_results import HilResults, HilRun

R_STAR = 0.20  # the constructed reference optimum


def _run(label: str, seed: int, true: list[float], measured: list[float], minutes: float = 1.0) -> HilRun:
    n = len(true)
    return HilRun(label, "3", seed, minutes * np.arange(1, n + 1), np.array(true, float), np.array(measured, float))


def _results(runs: list[HilRun], optimum: dict[str, float] | None = None) -> HilResults:
    every = np.array([(m, t) for r in runs for m, t in zip(r.measured, r.recommended) if not math.isnan(t)])
    optimum = {"3": R_STAR} if optimum is None else optimum
    return HilResults("metabolic", {}, runs, optimum, {s: 50 for s in optimum}, {"3": every},
                      Counter(done=len(runs) + len(optimum)), sum(len(r.minutes) for r in runs))


def _cursed(bias: float, n_seeds: int = 6) -> HilResults:
    """Two agents at 60 s, 4 trials of 1 min each; the choice's measurement is off by ``bias`` plus a wobble of
    alternating sign and distinct sizes (no ties), of mean about 0."""
    runs = []
    for agent, base in (("cmaes", 0.10), ("bo", 0.05)):
        for seed in range(n_seeds):
            true = [math.nan, base, base + 0.01 * seed, base + 0.01 * seed + 0.04]
            wobble = 0.01 * (-1) ** seed * (1 + 0.1 * seed + (agent == 'bo') * 0.05)
            runs.append(_run(f"{agent}@60s", seed, true, [t + bias + wobble for t in true]))
    return _results(runs)


def test_a_systematic_overstatement_is_called_a_winners_curse():
    res = _cursed(0.05)
    curse, missing = winners_curse(res)
    assert missing == 0 and curse.n_pairs == 12 and curse.wins == 12
    assert curse.difference.estimate == pytest.approx(0.05, abs=0.002) and curse.difference.low > 0
    md = "\n".join(hil_markdown(res))
    assert re.search(r"\*\*winner's curse\*\*: the choice's measurement over-states its true reduction by "
                     r"\+(4\.9|5\.0) \[\d\.\d, \d\.\d\] points \(95 % CI; n = 12 runs \(6 seeds\)", md)
    assert "no winner's curse" not in md
    assert any("winner's curse: the choice's measurement over-states" in line for line in hil_headline(res))


def test_an_unbiased_choice_is_no_winners_curse():
    res = _cursed(0.0)
    curse, _ = winners_curse(res)
    assert curse.difference.low < 0 < curse.difference.high and curse.wins == curse.losses == 6
    md = "\n".join(hil_markdown(res))
    assert "**no winner's curse detectable**: the choice's measured minus true reduction is" in md
    assert "over-states" not in md


def test_runs_without_a_choice_are_left_out_of_the_curse_and_said():
    runs = [_run("cmaes@60s", s, [0.1, 0.1], [0.2 + 0.01 * s, 0.2 + 0.01 * s]) for s in range(3)]
    runs.append(_run("cmaes@60s", 3, [math.nan, math.nan], [math.nan, math.nan]))  # never feasible
    curse, missing = winners_curse(_results(runs))
    assert (curse.n_pairs, missing) == (3, 1) and curse.difference.estimate == pytest.approx(0.11)
    assert runs[-1].delivered(2.0) == 0.0  # walks passively: the reduction curve counts it as 0


def test_the_reduction_at_the_budget_is_the_choice_then():
    res = _cursed(0.05)
    assert res.budget_minutes == 4.0
    md = hil_markdown(res)
    row = next(line for line in md if line.startswith("| 3 | cmaes@60s | "))
    # at 2 min the choice is the second trial (10 %) for every seed; at 4 min 10 + 1 * seed + 4 %
    assert row.startswith("| 3 | cmaes@60s | 10.0 [10.0, 10.0] | 16.5 [")
    assert row.endswith("| 6 |")


def test_minutes_to_shares_of_r_star_are_read_from_the_choice():
    runs = [_run("cmaes@60s", s, [0.05, 0.16, 0.19, 0.2], [0.05, 0.16, 0.19, 0.2]) for s in range(3)]
    md = hil_markdown(_results(runs))
    head = next(i for i, line in enumerate(md) if line.startswith("## Minutes to reach shares of r*"))
    row = next(line for line in md[head:] if line.startswith("| 3 | 20.0 % | cmaes@60s |"))
    # shares 50 / 75 / 90 / 95 % of 0.2 (0.10, 0.15, 0.18, 0.19) are first reached at 2, 2, 3 and 3 min
    assert SHARES == (0.5, 0.75, 0.9, 0.95)
    assert row.endswith("| 2.0 (3/3) | 2.0 (3/3) | 3.0 (3/3) | 3.0 (3/3) |")


def test_r_star_is_a_line_in_both_figures_and_each_agent_keeps_its_colour(tmp_path):
    res = _cursed(0.05)
    reduction = reduction_figure(tmp_path / "r.png", res)
    scatter = measured_vs_true_figure(tmp_path / "s.png", res)
    (ax_r,), (ax_s,) = reduction.axes, scatter.axes
    horizontal = [ln for ln in ax_r.get_lines() if ln.get_label().startswith("r*")]
    vertical = [ln for ln in ax_s.get_lines() if ln.get_label().startswith("r*")]
    assert len(horizontal) == len(vertical) == 1
    assert set(horizontal[0].get_ydata()) == {100 * R_STAR} and set(vertical[0].get_xdata()) == {100 * R_STAR}
    identity = next(ln for ln in ax_s.get_lines() if ln.get_label() == "measured = true")
    np.testing.assert_array_equal(identity.get_xdata(), identity.get_ydata())
    colours = agent_colours(res.agents)
    for ln in ax_r.get_lines():
        agent = ln.get_label().partition("@")[0]
        if agent in colours:
            assert ln.get_color() == colours[agent]
    for coll in ax_s.collections:
        agent = coll.get_label().partition("@")[0]
        if agent in colours:
            assert tuple(coll.get_facecolor()[0][:3]) == pytest.approx(_rgb(colours[agent]))
    for fig in (reduction, scatter):  # the legend inside the canvas
        renderer = fig.canvas.get_renderer()
        box, canvas = fig.legends[0].get_window_extent(renderer), fig.bbox
        assert box.x0 >= canvas.x0 and box.y0 >= canvas.y0 and box.x1 <= canvas.x1 and box.y1 <= canvas.y1


def _rgb(name: str) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(name)


def test_the_intervals_stay_within_the_seeds_values(tmp_path):
    res = _cursed(0.05)
    fig = reduction_figure(tmp_path / "r.png", res)
    lows = []
    for coll in fig.axes[0].collections:  # the error bars' segments
        for seg in coll.get_segments():
            lows.append(float(np.min(seg[:, 1])))
    smallest = min(100 * r.delivered(m) for r in res.runs for m in (1.0, 2.0, 3.0, 4.0))
    assert lows and min(lows) >= smallest - 1e-9


def test_no_rank_sum_table_and_every_section_has_content():
    res = _cursed(0.05, n_seeds=2)
    md = hil_markdown(res)
    text = "\n".join(md)
    assert "Mann-Whitney" not in text and "rank-sum" not in text.lower()
    heads = [i for i, line in enumerate(md) if line.startswith("## ")]
    for i, j in zip(heads, [*heads[1:], len(md)]):
        assert any(line.strip() for line in md[i + 1:j]), md[i]
    pair = next(line for line in md if line.startswith(("| bo@60s | cmaes@60s |", "| cmaes@60s | bo@60s |")))
    assert pair.endswith("| 2 (2 seeds x 1 strategy) |")
    assert "(n = 2: 0.5)" in text  # the smallest possible p with 2 pairs is said


def test_without_a_reference_there_is_no_r_star(tmp_path):
    res = _cursed(0.05)
    res.optimum, res.reference_trials = {}, {}
    md = "\n".join(hil_markdown(res))
    assert "Minutes to reach shares of r*" not in md and "no r* and no minutes-to-r* table" in md
    fig = reduction_figure(tmp_path / "r.png", res)
    assert not [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("r*")]


def test_the_headline_gives_each_run_its_interval_and_n():
    lines = hil_headline(_cursed(0.05))
    assert lines[0].startswith("hil: metabolic measurement, 12 runs (cmaes@60s, bo@60s x strategies 3 x seeds 0–5)")
    assert re.match(r"strategy 3 \(r\* 20\.0 %\): cmaes@60s 16\.5 \[\d+\.\d, \d+\.\d\] \(n=6\), bo@60s 11\.5 \[", lines[1])


def test_the_measurements_own_bias_is_told_apart_from_selection():
    cursed = "\n".join(hil_markdown(_cursed(0.05)))
    # every trial of the constructed runs is measured with the same offset: the gap is bias, not selection
    assert "the measurement's own bias: the choices' gap is not clearly beyond it." in cursed
    res = _cursed(0.05)
    true = np.linspace(-0.1, 0.3, 40)
    res.trials = {"3": np.column_stack([true + 0.005 * (-1) ** np.arange(40), true])}  # measured - true: mean 0
    selected = "\n".join(hil_markdown(res))
    assert "the choices' gap lies beyond it, so it is selection" in selected
