"""The benchmark report's analysis values on tiny hand-made stores: per-seed values, the paper's column order,
the design counts, convergence in % reduction, a monotone fixed-target table, and time per (in)feasible trial."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.collections import PathCollection

from agents.benchmark.analysis import (
    TABLE_III_ROWS,
    agent_order,
    convergence_curves,
    design,
    evaluations_to_reach,
    fixed_target,
    load_tables,
    normalised_scores,
    per_seed,
    rank_sum_tests,
    run_table,
    table_iii_runs,
    time_split,
)
from agents.benchmark.figures import seed_bars
from agents.benchmark.report import headline, write_report
from agents.benchmark.store import Store
from agents.cli import main as cli_main

AGENTS = ("random", "bo-optuna", "cmaes")
STRATEGIES = ("3", "6")
SEEDS = (0, 1, 2)
BUDGET = 30
T_FEASIBLE, T_INFEASIBLE = 0.2, 0.05  # s of simulation per trial


def _rewards(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Rewards of n trials (feasible: -J/J_passive around the passive -1; infeasible: graded penalties)."""
    feasible = rng.random(n) < 0.6
    rewards = np.where(feasible, -1.0 + rng.uniform(-0.3, 0.35, n), -1.5 - rng.random(n))
    return rewards, feasible


def _fill(store: Store, agent: str, strategy: str, seed: int, rewards, feasible, *, budget: int = BUDGET) -> None:
    cid = store.ensure_cell(agent=agent, strategy=strategy, seed=seed, budget=budget, agent_kwargs={}, env_kwargs={},
                            env_id="toy", invocation_id=None)
    for i, (r, f) in enumerate(zip(rewards, feasible)):
        store.add_trial({
            "unit_id": cid, "idx": i, "agent": agent, "agent_version": "1", "strategy": strategy, "seed": seed,
            "batch": i, "action": [0.0], "params": {"k3_heel": float(r)}, "reward": float(r), "best_reward": None,
            "cost": 2.0 * -r if f else None, "reduction": 1.0 + r if f else None, "feasible": int(f),
            "reason": "" if f else "fell", "metabolic_cost": 5.0 * -r if f else None, "passive_metabolic_cost": 5.0,
            "eval_time": T_FEASIBLE if f else T_INFEASIBLE, "agent_time": 0.01, "wall_clock": 0.0, "invocation_id": None,
            "info": {},
        })
    store.set_cell(cid, status="done")


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory):
    """3 agents x 2 strategies x 3 seeds of 30 trials, random rewards; returns (folder, {(a, s, seed): rows})."""
    out = tmp_path_factory.mktemp("report")
    rng = np.random.default_rng(7)
    data = {}
    with Store(out) as store:
        for a in AGENTS:
            for s in STRATEGIES:
                for seed in SEEDS:
                    data[(a, s, seed)] = _rewards(rng, BUDGET)
                    _fill(store, a, s, seed, *data[(a, s, seed)])
    return out, data


def _best_reduction(rewards, feasible) -> float:
    """Brute force: reduction of the best feasible trial, floored at the passive gait."""
    return max([1.0 + r for r, f in zip(rewards, feasible) if f] + [0.0])


def test_per_seed_values_are_each_runs_best_and_every_seed_is_a_dot(store_dir, tmp_path):
    out, data = store_dir
    red = per_seed(run_table(load_tables(out).trials), "reduction")
    for (a, s, seed), (rw, fe) in data.items():
        st = red[(a, s)]
        assert st.seeds == SEEDS and st.n == len(SEEDS)
        assert st.values[SEEDS.index(seed)] == pytest.approx(_best_reduction(rw, fe))
    m, sd = red[("cmaes", "3")].mean_sd
    brute = [_best_reduction(*data[("cmaes", "3", seed)]) for seed in SEEDS]
    assert (m, sd) == pytest.approx((np.mean(brute), np.std(brute, ddof=1)))
    # the figure draws one dot per seed at the seed's value, and n in each agent's legend entry
    agents = agent_order(AGENTS)
    fig = seed_bars(tmp_path / "f.png", agents, list(STRATEGIES), {k: v.values for k, v in red.items()},
                    {k: v.mean_sd for k, v in red.items()}, "y", "t")
    ax = fig.axes[0]
    dots = np.concatenate([np.ma.getdata(c.get_offsets())[:, 1] for c in ax.collections
                           if isinstance(c, PathCollection)])
    assert dots.size == len(AGENTS) * len(STRATEGIES) * len(SEEDS)
    assert np.sort(dots) == pytest.approx(np.sort(100 * np.concatenate([v.values for v in red.values()])))
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [f"{a} (n={len(SEEDS)})" for a in agents]


def test_agents_and_table_iii_in_the_papers_column_order(store_dir):
    assert agent_order(["random", "ppo", "bo-optuna", "cmaes", "bo"]) == ["cmaes", "bo", "bo-optuna", "ppo", "random"]
    out, data = store_dir
    trials = load_tables(out).trials
    best = table_iii_runs(run_table(trials), trials)
    assert list(best) == ["cmaes", "bo-optuna", "random"]
    for a, row in best.items():
        top = max((max(r for r, f in zip(*data[(a, "6", seed)]) if f), seed) for seed in SEEDS)
        assert row["strategy"] == "6" and (row["reward"], row["seed"]) == pytest.approx(top)
        assert row["param.k3_heel"] == row["reward"]  # the toy store's parameter is the trial's reward


def test_design_counts_agents_strategies_and_seeds(store_dir, tmp_path):
    out, _ = store_dir
    runs = run_table(load_tables(out).trials)
    d = design(runs)
    assert (d.agents, d.strategies, d.seeds) == (["cmaes", "bo-optuna", "random"], ["3", "6"], [0, 1, 2])
    assert (d.n_runs, d.n_trials, d.full) == (18, 18 * BUDGET, True)
    assert d.label() == "18 runs (3 agents x 2 strategies x 3 seeds)"
    assert design(runs[~((runs["agent"] == "random") & (runs["seed"] == 2))]).full is False


def test_convergence_is_best_so_far_reduction_ending_at_the_fig2_value(store_dir):
    out, data = store_dir
    trials = load_tables(out).trials
    runs = run_table(trials)
    curves = convergence_curves(trials)
    assert len(curves) == len(AGENTS) * len(STRATEGIES)
    for (a, s), c in curves.items():
        assert c.shape == (len(SEEDS), BUDGET)
        assert np.all(c >= 0) and np.all(np.diff(c, axis=1) >= 0)
        fig2 = runs[(runs["agent"] == a) & (runs["strategy"] == s)].sort_values("seed")["reduction"]
        assert c[:, -1] == pytest.approx(fig2.to_numpy())
        for j, seed in enumerate(SEEDS):
            rw, fe = data[(a, s, seed)]
            assert c[j] == pytest.approx([_best_reduction(rw[: i + 1], fe[: i + 1]) for i in range(BUDGET)])


def test_fixed_target_is_monotone_over_targets(store_dir, tmp_path):
    # the case: seed 0 reaches 5 % and 10 % at trial 21, seed 1 reaches 5 % at trial 23 and never 10 %
    r0, r1 = np.full(BUDGET, -1.0), np.full(BUDGET, -1.0)
    r0[20:] = -0.88
    r1[22:] = -0.93
    with Store(tmp_path) as store:
        _fill(store, "cmaes", "3", 0, r0, np.ones(BUDGET, bool))
        _fill(store, "cmaes", "3", 1, r1, np.ones(BUDGET, bool))
    trials = load_tables(tmp_path).trials
    assert [evaluations_to_reach(g["best_so_far_reduction"].to_numpy(), 0.1)
            for _, g in trials.groupby("seed")] == [21.0, math.inf]
    five, ten = fixed_target(trials, (0.05, 0.1))[("cmaes", "3")]
    assert (five.median, five.reached, five.n) == (22.0, 2, 2)
    assert (ten.median, ten.reached, ten.n) == (math.inf, 1, 2)  # not 21 from the one seed that reached it
    # on random runs: a row never needs fewer evaluations for a higher target, nor reaches it more often
    out, data = store_dir
    trials = load_tables(out).trials
    targets = (0.02, 0.05, 0.1, 0.2, 0.3)
    table = fixed_target(trials, targets)
    for (a, s), row in table.items():
        assert np.all(np.diff([r.median for r in row]) >= 0) and np.all(np.diff([r.reached for r in row]) <= 0)
        for r in row:  # per seed: the first trial whose best feasible reduction so far reaches the target
            for j, seed in enumerate(SEEDS):
                rw, fe = data[(a, s, seed)]
                first = next((i + 1 for i in range(BUDGET) if _best_reduction(rw[: i + 1], fe[: i + 1]) >= r.target),
                             math.inf)
                assert r.evaluations[j] == first
    assert any(math.isfinite(r.median) for row in table.values() for r in row)
    assert any(0 < r.reached < r.n for row in table.values() for r in row)
    for bad in ((0.0, 0.1), (0.1, 1.5), (), (math.nan,), (True,), ("0.1",)):
        with pytest.raises(ValueError, match="targets"):
            fixed_target(trials, bad)


def test_time_per_feasible_and_infeasible_trial(store_dir):
    out, data = store_dir
    split = time_split(load_tables(out).trials)
    assert list(split) == ["cmaes", "bo-optuna", "random"]
    for a, t in split.items():
        n_feas = sum(int(fe.sum()) for (ag, _, _), (_, fe) in data.items() if ag == a)
        assert (t.n_feasible, t.n) == (n_feas, len(STRATEGIES) * len(SEEDS) * BUDGET)
        assert (t.per_feasible_ms, t.per_infeasible_ms, t.optimiser_ms) == pytest.approx(
            (1e3 * T_FEASIBLE, 1e3 * T_INFEASIBLE, 10.0))


def test_headline_lines_are_the_fig2_values_best_first(store_dir, capsys):
    out, data = store_dir
    lines = headline(run_table(load_tables(out).trials))
    assert lines[0].startswith("18 runs (3 agents x 2 strategies x 3 seeds), seeds 0–2, 540 walking trials")
    for s, line in zip(STRATEGIES, lines[1:]):
        stats = {a: [_best_reduction(*data[(a, s, seed)]) for seed in SEEDS] for a in AGENTS}
        order = sorted(AGENTS, key=lambda a: -np.mean(stats[a]))
        assert line == f"strategy {s}: " + ", ".join(
            f"{a} {100 * np.mean(stats[a]):.1f} ± {100 * np.std(stats[a], ddof=1):.1f} % (n=3)" for a in order)
    # exo-gym report DIR prints them after writing the report
    assert cli_main(["report", str(out)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == f"report: {out / 'report.md'}" and printed[1:1 + len(lines)] == lines
    assert printed[1 + len(lines)].startswith("idle workers: not recorded")  # a hand-made store: no invocation recorded
    assert printed[2 + len(lines):] == [  # nor its settings: not placed beside the shipped reference results
        f"reference: not placed beside a reference: {out / 'results.sqlite'} records no exo-gym bench optimisers "
        "invocation, so its settings are unknown"]
    assert cli_main(["report", str(out), "--targets", "0.05,abc"]) == 2
    assert "--targets" in capsys.readouterr().err


def test_report_of_a_run_without_feasible_trials(tmp_path):
    with Store(tmp_path) as store:
        _fill(store, "random", "6", 0, -1.5 - np.arange(5) / 10, np.zeros(5, bool), budget=5)
    path = write_report(tmp_path)
    trials = load_tables(tmp_path).trials
    runs = run_table(trials)
    (c,) = runs.itertuples()
    assert c.reduction == 0.0 and c.best_index == -1 and math.isnan(c.best_reward) and c.n_feasible == 0
    assert np.all(trials["best_so_far_reduction"] == 0.0) and trials["best_so_far"].isna().all()
    assert [r.median for r in fixed_target(trials, (0.05,))[("random", "6")]] == [math.inf]
    assert math.isnan(time_split(trials)["random"].per_feasible_ms)
    assert path.exists() and table_iii_runs(runs, trials) == {}


def test_the_trial_table_has_one_row_per_trial_with_the_runs_columns(store_dir):
    out, data = store_dir
    t = load_tables(out).trials
    assert len(t) == len(AGENTS) * len(STRATEGIES) * len(SEEDS) * BUDGET
    for col in ("invocation_id", "unit_id", "agent", "strategy", "seed", "budget", "status", "index", "batch", "reward",
                "reduction", "feasible", "reason", "cost", "metabolic_cost", "eval_time", "agent_time", "best_so_far",
                "best_so_far_reduction", "param.k3_heel"):
        assert col in t.columns, col
    one = t[(t["agent"] == "cmaes") & (t["strategy"] == "6") & (t["seed"] == 1)]
    rw, fe = data[("cmaes", "6", 1)]
    assert one["index"].tolist() == list(range(BUDGET)) and (one["status"] == "done").all()
    np.testing.assert_array_equal(one["reward"], rw)
    np.testing.assert_array_equal(one["feasible"], fe)
    assert one["reduction"].isna().tolist() == (~fe).tolist()  # infeasible trials have no reduction
    brute = [max([r for r, f in zip(rw[: i + 1], fe[: i + 1]) if f], default=np.nan) for i in range(BUDGET)]
    np.testing.assert_array_equal(one["best_so_far"], brute)
    runs = run_table(t)
    assert len(runs) == len(AGENTS) * len(STRATEGIES) * len(SEEDS)
    r = runs[(runs["agent"] == "cmaes") & (runs["strategy"] == "6") & (runs["seed"] == 1)].iloc[0]
    assert (r.n, r.n_feasible, r.best_reward_any) == (BUDGET, int(fe.sum()), rw.max())
    assert r.best_index == int(np.flatnonzero(fe)[np.argmax(rw[fe])])
    assert r.metabolic_reduction == pytest.approx(1 - 5.0 * -rw[r.best_index] / 5.0)  # E = 5 J, E_passive = 5
    assert list(runs["agent"].drop_duplicates()) == ["cmaes", "bo-optuna", "random"]  # the paper's order


def test_normalised_scores_and_rank_sum_tests_against_brute_force(store_dir):
    from scipy.stats import mannwhitneyu

    out, data = store_dir
    runs = run_table(load_tables(out).trials)
    scores = normalised_scores(runs)
    best_any = {k: max(rw) for k, (rw, _) in data.items()}
    for s in STRATEGIES:
        y = {a: [-best_any[(a, s, seed)] for seed in SEEDS] for a in AGENTS}
        opt, med = min(min(v) for v in y.values()), float(np.median(y["random"]))
        for a in AGENTS:
            assert scores.loc[a, s] == pytest.approx(np.mean([(v - opt) / (med - opt) for v in y[a]]))
    assert normalised_scores(runs[runs["agent"] != "random"]).empty
    tests = rank_sum_tests(runs)
    assert len(tests) == len(STRATEGIES) * 3  # 3 pairs of 3 agents
    for t in tests.itertuples():
        x = [best_any[(t.a, t.strategy, seed)] for seed in SEEDS]
        y = [best_any[(t.b, t.strategy, seed)] for seed in SEEDS]
        ref = mannwhitneyu(x, y, alternative="two-sided")
        assert (t.U, t.p) == pytest.approx((ref.statistic, ref.pvalue))
        assert t.higher == (t.a if np.median(x) > np.median(y) else t.b)


def test_one_sd_convention_and_one_definition_of_the_names():
    from agents.benchmark import analysis, report
    from exo_gym import PHASES
    from exo_gym.stats import SD_DDOF, mean_sd
    from exo_gym.strategies import get_strategy

    assert SD_DDOF == 1
    assert mean_sd([0.1, 0.2, np.nan, 0.6]) == pytest.approx((0.3, np.std([0.1, 0.2, 0.6], ddof=1)))
    assert math.isnan(mean_sd([0.4])[1]) and all(math.isnan(v) for v in mean_sd([]))
    assert analysis.PHASES is PHASES and report.PHASES is PHASES
    assert [f"{n}_{p}" for p in PHASES for n in TABLE_III_ROWS] == list(get_strategy(6).names)
