"""The transfer report on constructed results whose answer is known: the generated answer, the intervals' n,
the matrix's order and its infeasible cells, the one palette."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from agents.benchmark import transfer_figures as figures
from agents.benchmark.transfer_report import render_transfer_report, transfer_headline, transfer_statistics
from agents.benchmark.transfer_results import TransferResults, matrix_cells, nearest_training, task_order
from agents.benchmark.transfer_stats import MIN_PAIRS, holm
from exo_gym.tasks import suite

TRAIN = [t.name for t in suite("slopes-quick", "train")]  # slope-0.050, +0.000, +0.100, +0.150
HELD = ["slope+0.120", "slope+0.050"]  # suite order, not task order


def _results(oneset, ppo, seeds: int = 4, optimum: float = 0.30, infeasible=()) -> TransferResults:
    """Strategy 3: every task's optimum ``optimum``, the one set's and ppo's held-out walks
    ``oneset(k)`` and ``ppo(k)`` for pair k = 2 seed + task index; ``infeasible``: (method, task, seed) walked
    infeasibly (effective reduction 0)."""
    res = TransferResults(TRAIN, HELD, {}, {}, {}, defaultdict(dict), {}, {})
    for seed in range(seeds):
        for t in TRAIN + HELD:
            res.optimum[("3", seed, t)] = optimum
            res.optimum_trials[("3", seed, t)] = 20
            for a in TRAIN + HELD:
                ok = ("matrix", a, t, seed) not in infeasible
                res.matrix[("3", seed)][(a, t)] = ((optimum if a == t else 0.1) if ok else 0.0, ok)
        for m, f in (("oneset-mean", oneset), ("ppo", ppo)):
            walks = {}
            for i, t in enumerate(HELD):
                ok = (m, t, seed) not in infeasible
                walks[t] = (f(2 * seed + i) if ok else 0.0, ok)
            for t in TRAIN:
                walks[t] = (0.1, True)
            res.methods[(m, "3", seed)] = {"walks": walks, "trials": 80}
    return res


def test_one_set_clearly_beaten_by_a_contextual_agent():
    res = _results(lambda k: 0.10 + 0.01 * k, lambda k: 0.18 + 0.0105 * k)  # ppo +8 points and more on all 8 pairs
    (st,) = transfer_statistics(res)
    c = st.comparison("ppo")
    assert c.verdict == "better" and c.paired.wins == 8 and c.paired.n_pairs == 8
    assert c.paired.difference.low > 0 and c.p_holm < 0.05
    # regrets: ppo 8.6, one set 16.5, nearest 20 (the matrix's 10 % walks)
    assert st.best == "ppo" and st.runner_up.reference == "oneset-mean" and st.runner_up.verdict == "better"
    text = transfer_headline(res)[-1]
    lo, hi = c.paired.difference.low, c.paired.difference.high
    assert f"ppo beats it (paired difference +{c.paired.difference.estimate:.1f} [{lo:.1f}, {hi:.1f}] points" in text
    assert "Learning across tasks (ppo) beats one set beyond the intervals on strategy 3." in text
    assert "one set (oneset-mean) walks 2 of 2 held-out tasks feasibly for every seed" in text
    assert "The per-task optimum beats it" in text and "one set is not task-invariant here" in text
    assert "cannot reach p < 0.05" not in text  # 8 pairs suffice


def test_not_distinguishable_when_the_differences_cancel():
    delta = [0.03, -0.03, 0.02, -0.02, 0.01, -0.01, 0.025, -0.025]
    res = _results(lambda k: 0.15 + 0.005 * k, lambda k: 0.15 + 0.005 * k + delta[k])
    (st,) = transfer_statistics(res)
    c = st.comparison("ppo")
    assert c.verdict == "indistinguishable" and c.paired.difference.low < 0 < c.paired.difference.high
    text = transfer_headline(res)[-1]
    assert "ppo is not distinguishable from it (paired difference" in text
    assert "Learning across tasks (ppo) does not beat one set beyond the intervals on strategy 3." in text
    assert "beats it" not in text.split("Against one set:")[1].split(".")[0]


def test_too_few_pairs_never_give_a_verdict_and_the_answer_says_so():
    res = _results(lambda k: 0.05, lambda k: 0.25 + 0.01 * k, seeds=1)  # +20 points on both pairs
    (st,) = transfer_statistics(res)
    assert st.comparison("ppo").verdict == "indistinguishable" and st.comparison("ppo").paired.wins == 2
    text = transfer_headline(res)[-1]
    assert f"With 2 pairs the signed-rank test cannot reach p < 0.05 (it needs {MIN_PAIRS})" in text
    assert "ppo is not distinguishable from it" in text


def test_intervals_say_what_they_rest_on(tmp_path):
    res = _results(lambda k: 0.10 + 0.01 * k, lambda k: 0.12 + 0.01 * k, seeds=3,
                   infeasible={("ppo", "slope+0.120", 0), ("ppo", "slope+0.120", 2)})
    (st,) = transfer_statistics(res)
    for m, h in st.headlines.items():
        assert (h.regret.n, h.regret.n_seeds, h.regret.n_tasks) == (6, 3, 2), m
        assert (h.feasible.n, h.reduction.n) == (6, 6)
    ppo = st.headlines["ppo"]
    assert ppo.feasible.estimate == pytest.approx(4 / 6) and ppo.walked == 1 and ppo.n_tasks == 2
    assert ppo.worst == pytest.approx(30.0)  # an infeasible walk: the whole optimum lost
    del res.methods[("ppo", "3", 1)]["walks"]["slope+0.050"]  # a missing walk: one pair fewer, said so
    (st,) = transfer_statistics(res)
    assert st.headlines["ppo"].regret.n == 5 and st.comparison("ppo").paired.n_pairs == 5
    md = render_transfer_report(res, tmp_path, "constructed").read_text()
    # ppo's effective reduction (0, 13, 14, 0, 17 %), feasible share, tasks walked for every seed, n
    assert "| 3 | ppo | 8.8 [" in md and "| 0.60 [" in md and "| 1/2 | 80 | 5 (3 x 2) |" in md
    assert "| 3 | oneset-mean | 12.5 [" in md and "| 6 (3 x 2) |" in md
    assert md.rstrip().splitlines()[-3:-1] == ["## The answer", ""]  # the report ends with its paragraph
    assert "(2 held-out tasks x 3 seeds, n = 6, 95 % bootstrap intervals)" in md.splitlines()[-1]
    for png in ("transfer_question.png", "transfer_matrix_s3.png"):
        assert (tmp_path / png).stat().st_size > 0


def test_holm_adjusts_step_down():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, float("nan")]) == [1.0, 1.0]


def test_tasks_sort_by_kind_then_slope_speed_and_subject():
    names = ["impaired-ankle60", "subject-M05", "slope+0.120", "slope+0.000-speed+10%", "paper", "slope-0.040",
             "subject-M01", "slope+0.000-speed-20%", "impaired-ankle50", "slope+0.050-speed-10%"]
    assert task_order(names) == ["paper", "slope-0.040", "slope+0.120", "slope+0.000-speed-20%",
                                 "slope+0.000-speed+10%", "slope+0.050-speed-10%", "subject-M01", "subject-M05",
                                 "impaired-ankle50", "impaired-ankle60"]
    assert nearest_training(TRAIN, HELD) == {"slope+0.120": "slope+0.100", "slope+0.050": "slope+0.000"}


def test_matrix_order_held_out_marks_and_infeasible_cells(tmp_path):
    res = _results(lambda k: 0.1, lambda k: 0.1, seeds=2,
                   infeasible={("matrix", "slope+0.150", "slope-0.050", 0), ("matrix", "slope+0.150", "slope-0.050", 1),
                               ("matrix", "slope+0.100", "slope+0.050", 1)})
    rows, cols, cells = matrix_cells(res, "3")
    assert cols == ["slope-0.050", "slope+0.000", "slope+0.050", "slope+0.100", "slope+0.120", "slope+0.150"]
    assert rows == cols + ["oneset-mean", "ppo"]
    value, bad, n = cells[("slope+0.150", "slope-0.050")]
    assert np.isnan(value) and (bad, n) == (2, 2)  # infeasible for every seed: no value, not 0 %
    assert cells[("slope+0.100", "slope+0.050")] == (pytest.approx(0.1), 1, 2)  # the feasible seed's mean
    fig = figures.matrix_figure(tmp_path / "m.png", rows, cols, cells, HELD, "t")
    ax = fig.axes[0]
    image = ax.images[0].get_array()
    i, j = rows.index("slope+0.150"), cols.index("slope-0.050")
    assert np.ma.is_masked(image[i, j]) and not np.ma.is_masked(image[0, 0])  # left uncoloured
    (cross,) = [c for c in ax.collections if c.get_gid() == "infeasible"]
    assert cross.get_offsets().tolist() == [[j, i]]  # one x, on that cell
    (hatched,) = [c for c in ax.collections if c.get_hatch()]
    (square,) = hatched.get_paths()
    assert square.get_extents().bounds == (j - 0.5, i - 0.5, 1.0, 1.0)
    assert "0.0\n1/2×" not in [t.get_text() for t in ax.texts] and "10.0\n1/2×" in [t.get_text() for t in ax.texts]
    starred = [t.get_text() for t in ax.get_xticklabels() if t.get_text().endswith(" *")]
    assert starred == ["slope+0.050 *", "slope+0.120 *"]
    norm = ax.images[0].norm
    assert norm.vcenter == 0.0 and ax.images[0].get_cmap().name == "RdBu"  # diverging, centred at 0 %


def test_infeasible_walks_are_marked_and_one_palette_serves_every_figure(tmp_path):
    res = _results(lambda k: 0.1, lambda k: 0.2, seeds=2,
                   infeasible={("ppo", "slope+0.120", 0), ("ppo", "slope+0.120", 1), ("ppo", "slope+0.050", 0)})
    walks = {("3", m): res.walks(m, "3") for m in ("oracle", "oneset-mean", "ppo")}
    bands = {("3", m, t): (0.2, 0.1, 0.3, 2) for m in ("oracle", "oneset-mean", "ppo") for t in HELD}
    fig = figures.question_figure(tmp_path / "q.png", ["3"], task_order(HELD), ["oracle", "oneset-mean", "ppo"],
                                  walks, bands, 2)
    ax = fig.axes[0]
    crosses = [c for c in ax.collections if c.get_gid() == "infeasible"]
    points = np.concatenate([c.get_offsets() for c in crosses if len(c.get_offsets())])
    assert len(points) == 3 and np.all(points[:, 0] == 0.0)  # three infeasible walks, each an x at 0 %
    # a task that ppo never walked feasibly has no mean marker for it; the other one has
    ppo_bars = [c for c in ax.containers if c.get_label() == "ppo" or c.lines[0].get_color() == figures.colour("ppo")]
    assert len(ppo_bars) == 1
    curves = {("3", "cmaes", m): np.zeros((3, 4)) for m in ("cold", "oneset-mean", "ppo")}
    adapt = figures.adaptation_figure(tmp_path / "a.png", ["3"], curves, {k: 4 for k in curves})
    colours = {ln.get_label(): ln.get_color() for ln in adapt.axes[0].lines if ln.get_label().startswith("cmaes")}
    assert colours == {f"cmaes from {m}": figures.colour(m) for m in ("cold", "oneset-mean", "ppo")}
    assert any(ln.get_ydata()[0] == 0 and ln.get_color() == "k" for ln in adapt.axes[0].lines)  # the zero line
    assert figures.colour("oneset-mean") != figures.colour("ppo") and figures.colour("x1") == figures.colour("x1")
    for f in (fig, adapt):  # legends inside the canvas
        f.canvas.draw()
        box = f.legends[0].get_window_extent()
        assert box.x0 >= 0 and box.y0 >= 0 and box.x1 <= f.bbox.width + 1 and box.y1 <= f.bbox.height + 1


def test_without_a_contextual_method_or_a_one_set_run_the_answer_says_what_it_cannot_say(tmp_path):
    res = _results(lambda k: 0.1 + 0.01 * k, lambda k: 0.1)
    for key in [k for k in res.methods if k[0] == "ppo"]:
        del res.methods[key]
    text = transfer_headline(res)[-1]
    assert text.endswith("No contextual method was run, so this report cannot say whether learning across tasks "
                         "beats one set.")
    for key in [k for k in res.methods if k[0] == "oneset-mean"]:
        res.methods[("ppo", *key[1:])] = res.methods.pop(key)
    assert transfer_statistics(res) == []
    md = render_transfer_report(res, tmp_path, "constructed").read_text()
    assert md.rstrip().endswith("No one-set run finished, so this report cannot say whether one set is task-invariant.")
    assert "## Held-out tasks, zero-shot" not in md and "## Transfer matrix" in md
