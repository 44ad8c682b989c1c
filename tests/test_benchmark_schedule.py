"""Longest-processing-time-first: the expected cost of a cell, the pool's list schedule, the runner's order, and
``exo-gym bench --estimate``."""

from __future__ import annotations

import pytest

from agents.benchmark.config import CellSpec, OptimiserConfig
from agents.benchmark.driver import run_track
from agents.benchmark.schedule import (
    AGENT_SECONDS,
    REFERENCE_BUDGET,
    SIM_SECONDS,
    estimate,
    expected_cost,
    list_schedule,
    longest_first,
    measured_costs,
)
from agents.benchmark.store import Store
from agents.cli import main

TOY_ID = "tests.toy_env:exo_gym_test/Toy-v0"  # "module:id": the spawned workers import the module


def _spec(agent: str, budget: int = 150, strategy: str = "3") -> CellSpec:
    return CellSpec(agent, strategy, 0, budget)


def test_expected_cost_ranks_gp_agents_first_and_counts_only_the_trials_left():
    costs = {a: expected_cost(_spec(a)) for a in ("bo", "bo-optuna", "cmaes", "random", "cmaes@60s")}
    assert costs["bo"] > costs["bo-optuna"] > costs["cmaes"] > costs["random"] == pytest.approx(150 * SIM_SECONDS)
    assert costs["cmaes@60s"] == costs["cmaes"]  # a labelled agent costs what its agent does
    for agent in ("bo", "cmaes"):  # the trials left: cost(all) = cost(first k) + cost(after k)
        whole, first = expected_cost(_spec(agent)), expected_cost(_spec(agent, budget=40))
        assert expected_cost(_spec(agent), done=40) == pytest.approx(whole - first)
        assert expected_cost(_spec(agent), done=150) == 0.0
    # a GP agent's later trials cost more than its first ones (its model grows with the history)
    assert expected_cost(_spec("bo"), done=140) > expected_cost(_spec("bo", budget=10))
    # a GP agent's run costs more with more parameters (strategy 6: 24, strategy 3: 4); the others' do not
    assert expected_cost(_spec("bo", strategy="6")) > costs["bo"]
    assert expected_cost(_spec("cmaes", strategy="6")) == costs["cmaes"]
    # over a reference run on 4 parameters the GP agent's mean optimiser time per trial is its table value
    per_trial = (costs["bo"] - REFERENCE_BUDGET * SIM_SECONDS) / REFERENCE_BUDGET
    assert per_trial == pytest.approx(AGENT_SECONDS["bo"] * (REFERENCE_BUDGET + 1) / REFERENCE_BUDGET)


def test_list_schedule_is_the_pools_greedy_assignment_and_lpt_shortens_the_tail():
    assert list_schedule([1, 1, 1, 1, 4], 2) == [6, 2]  # in the given order the long task comes last
    assert sorted(list_schedule(longest_first([1, 1, 1, 1, 4], float), 2)) == [4, 4]
    # Graham's tight example for two workers: LPT gives 7 against the optimum 6 (ratio 4/3 - 1/6)
    assert max(list_schedule(longest_first([2, 2, 2, 3, 3], float), 2)) == 7
    assert list_schedule([], 3) == [0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="workers"):
        list_schedule([1.0], 0)
    with pytest.raises(ValueError, match="costs"):
        list_schedule([1.0, float("nan")], 2)


def test_longest_first_is_stable():
    items = [("a", 1), ("b", 3), ("c", 1), ("d", 3)]
    assert longest_first(items, lambda x: x[1]) == [("b", 3), ("d", 3), ("a", 1), ("c", 1)]


def test_estimate_borrows_the_nearest_dimension_and_schedules_lpt():
    config = OptimiserConfig(agents=("bo", "random"), strategies=("2", "3", "6"), seeds=(0, 1), budget=150)
    dims = {"2": 2, "3": 4, "6": 24}
    measured = {("bo", "3"): 100.0, ("bo", "6"): 300.0, ("random", "3"): 10.0}
    est = estimate(config, measured, workers=2, dims=dims)
    assert est.borrowed == {("bo", "2"): "3", ("random", "2"): "3", ("random", "6"): "3"}
    costs = [100.0] * 4 + [300.0] * 2 + [10.0] * 6  # bo s2, s3 x 2 seeds; bo s6; random
    assert est.cpu == pytest.approx(sum(costs)) and est.n_cells == 12
    assert est.per_agent == pytest.approx({"bo": 1000.0, "random": 60.0})
    assert est.wall == pytest.approx(max(list_schedule(sorted(costs, reverse=True), 2))) == pytest.approx(530.0)
    assert est.idle_share == pytest.approx(1 - 1060.0 / (2 * 530.0))
    with pytest.raises(ValueError, match="no measured run of agent 'random'"):
        estimate(config, {("bo", "3"): 1.0}, workers=2, dims=dims)


def test_measured_costs_take_only_done_runs_of_the_same_settings():
    config = OptimiserConfig(agents=("bo",), strategies=("3",), seeds=(0,), budget=150, agent_kwargs={"bo": {"gp_restarts": 0}})
    base = {"agent": "bo", "strategy": "3", "status": "done", "budget": 150, "agent_kwargs": {"gp_restarts": 0},
            "env_kwargs": {}}
    cells = [base | {"wall_time": 10.0}, base | {"wall_time": 30.0}, base | {"wall_time": 20.0},
             base | {"wall_time": 99.0, "status": "failed"}, base | {"wall_time": 99.0, "budget": 40},
             base | {"wall_time": 99.0, "agent_kwargs": {}}, base | {"wall_time": 99.0, "env_kwargs": {"trial": {"n_steps": 2}}}]
    assert measured_costs(cells, config) == {("bo", "3"): 20.0}


def _stored(out) -> tuple[list[dict], list[dict], list[dict]]:
    with Store(out, create=False) as s:
        return s.invocations(), s.cells(), s.unit_spans()


@pytest.mark.slow
def test_the_runner_starts_the_longest_remaining_run_first(tmp_path):
    # invocation 1: bo alone, 12 trials; invocation 2 extends it by one trial and adds random's 13: random's 13
    # trials are the longer run now, so it starts first although the configuration lists bo first
    first = OptimiserConfig(agents=("bo",), strategies=("3",), seeds=(0,), budget=12, env_id=TOY_ID,
                        agent_kwargs={"bo": {"acq_optimizer": "sampling"}})
    assert run_track(first, tmp_path, workers=1, progress=False).status == "done"
    second = first.replace(agents=("bo", "random"), budget=13)
    assert [c.agent for c in second.cells()] == ["bo", "random"]
    assert run_track(second, tmp_path, workers=1, progress=False).status == "done"
    invocations, cells, spans = _stored(tmp_path)
    agent_of = {c["unit_id"]: c["agent"] for c in cells}
    assert [r["workers"] for r in invocations] == [1, 1]
    second = [s for s in spans if s["invocation_id"] == invocations[1]["invocation_id"]]
    assert [agent_of[s["unit_id"]] for s in sorted(second, key=lambda s: s["started"])] == ["random", "bo"]
    for s in spans:  # each span inside its invocation's window
        inv = next(r for r in invocations if r["invocation_id"] == s["invocation_id"])
        assert inv["started"] <= s["started"] < s["finished"] <= inv["finished"]


@pytest.mark.slow
def test_bench_estimate_prints_the_projection_from_the_stored_runs_and_runs_nothing(tmp_path, capsys):
    measured = OptimiserConfig(agents=("random",), strategies=("3", "6"), seeds=(0,), budget=3, env_id=TOY_ID)
    assert run_track(measured, tmp_path, workers=1, progress=False).status == "done"
    _, cells, _ = _stored(tmp_path)
    walls = {c["strategy"]: c["wall_time"] for c in cells}
    n_before = len(_stored(tmp_path)[0])
    argv = ["bench", "optimisers", "--agents", "random", "--strategies", "2-8", "--seeds", "6", "--budget", "3", "--workers", "2",
            "--out", str(tmp_path), "--estimate"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "estimate: 42 runs" in out and "random s2 <- s3" in out and "random s8 <- s3" in out and "s6 <-" not in out
    dims = {"2": 2, "3": 4, "4": 5, "5": 8, "6": 24, "7": 4, "8": 8}
    costs = [walls["3"] if abs(d - 4) <= abs(d - 24) else walls["6"] for d in dims.values()] * 6
    wall = max(list_schedule(sorted(costs, reverse=True), 2))
    assert f"wall {wall:.1f} s" in out
    assert len(_stored(tmp_path)[0]) == n_before  # nothing was run
    assert main(argv[:-3] + ["--out", str(tmp_path / "none"), "--estimate"]) == 0  # no store: the model's line only
    printed = capsys.readouterr().out
    assert printed.startswith("cost model (expected_cost): 42 runs") and "no runs stored in" in printed
    assert "estimate:" not in printed and not (tmp_path / "none").exists()  # nothing made


def test_transfer_estimate_prints_the_plan_and_creates_nothing(tmp_path, capsys):
    from agents.benchmark.transfer import TRANSFER_PRESETS
    from agents.benchmark.transfer_estimate import estimate_transfer

    out = tmp_path / "none"
    assert main(["bench", "transfer", "--quick", "--oracle-budget", "30", "--workers", "2", "--out", str(out),
                 "--estimate"]) == 0
    printed = capsys.readouterr().out
    config = TRANSFER_PRESETS["quick"].replace(oracle_budget=30, preset="quick (modified)")
    est = estimate_transfer(config, 2)
    assert "oracle budget 30" in printed and f"wall {est.wall:.0f} s" in printed and not out.exists()
