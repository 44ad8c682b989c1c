"""``exo-gym bench hil``: cells and budgets in minutes, the noise-free reference, the report (``hil.md``) read
back against the stored rows, resume, replay of the participant's state, the paper preset's size."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import exo_gym  # noqa: F401
from agents.benchmark.hil import HilConfig
from agents.benchmark.hil_results import HilRun, load_hil, time_to_target
from agents.benchmark.replay import ReplayEnv
from agents.benchmark.store import Store
from agents.cli import main

FAST_ENV = {"trial": {"n_steps": 2, "stability": False}}


def test_cells_per_agent_and_evaluation_time():
    cfg = HilConfig(agents=("cmaes", "adaptive-cmaes"), strategies=("3",), seeds=(0, 1),
                    measurement="torque", evaluation_times=(20.0, 45.0), minutes=3.0, reference_budget=7,
                    agent_kwargs={"cmaes": {"popsize": 4}})
    cells = cfg.cells()
    labels = sorted({c.agent for c in cells})
    assert labels == ["adaptive-cmaes@20s", "adaptive-cmaes@45s", "cmaes@20s", "cmaes@45s", "cmaes@reference"]
    for c in cells:
        assert c.env_kwargs["measurement"] == "torque"
        if c.agent == "cmaes@reference":
            assert c.budget == 7 and c.env_kwargs["measurement_options"]["stride_noise"] == 0.0
            continue
        t = c.env_kwargs["evaluation_time"]
        assert c.budget == math.ceil(180 / t) and c.agent.endswith(f"@{t:g}s")
        if c.agent.startswith("adaptive"):
            assert c.agent_kwargs == {"base_time": t, "extend_time": 2 * t}
        else:
            assert c.agent_kwargs == {"popsize": 4}
    assert len(cells) == 1 + 2 * 2 * 2


def test_time_to_target_is_the_first_crossing_in_minutes():
    run = HilRun("x", "3", 0, np.array([1.0, 2.0, 3.0, 4.0]), np.array([np.nan, 0.1, 0.3, 0.2]),
                 np.array([np.nan, 0.2, 0.35, 0.4]))
    assert time_to_target(run, 0.25) == 3.0 and time_to_target(run, 0.05) == 2.0
    assert time_to_target(run, 0.31) == math.inf


@pytest.mark.parametrize(("argv", "match"), [
    (["optimisers", "--measurement", "torque"], "unrecognized arguments: --measurement"),
    (["hil", "--budget", "5"], "unrecognized arguments: --budget"),
    (["hil", "--evaluation-times", "1e300"], "evaluation_times must be in"),
    (["hil", "--evaluation-times", "600", "--minutes", "2"], "longer than the experiment time of a run"),
    (["hil", "--evaluation-times", "60,"], "empty item"),
    (["hil", "--minutes", "nan"], "argument --minutes"),
])
def test_bad_hil_flags_are_one_line_and_store_nothing(tmp_path, capsys, argv, match):
    assert main(["bench", *argv, "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def hil_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("hil")
    argv = ["bench", "hil", "--agents", "cmaes", "--strategies", "3", "--seeds", "2", "--minutes", "2",
            "--evaluation-times", "30,60", "--measurement", "torque", "--reference-budget", "6", "--env-kwargs", json.dumps(FAST_ENV),
            "--agent-kwargs", json.dumps({"cmaes": {"popsize": 4}}), "--workers", "1", "--out", str(out),
            "--no-progress"]
    assert main(argv) == 0
    return out, argv


def test_hil_bench_stores_experiment_time_and_true_reduction(hil_dir):
    out, _ = hil_dir
    with Store(out, create=False) as store:
        cells = {c["unit_id"]: c for c in store.cells()}
        rows = store.trials()
    counts = {}
    for r in rows:
        c = cells[r["unit_id"]]
        counts[c["agent"]] = counts.get(c["agent"], 0) + 1
        if c["agent"] != "cmaes@reference":
            assert r["info"]["experiment_time"] == c["env_kwargs"]["evaluation_time"]
            assert r["info"]["measurement"] == "torque" and "true_reduction" in r["info"]
    assert counts == {"cmaes@30s": 2 * 4, "cmaes@60s": 2 * 2, "cmaes@reference": 6}


def test_report_reads_the_choice_back_from_the_rows(hil_dir, capsys):
    out, _ = hil_dir
    res = load_hil(out)
    with Store(out, create=False) as store:
        cells = {c["unit_id"]: c for c in store.cells()}
        rows = store.trials()
    reference = [r for r in rows if cells[r["unit_id"]]["agent"] == "cmaes@reference"]
    assert res.optimum["3"] == max(r["info"]["true_reduction"] for r in reference if r["feasible"])
    assert res.reference_trials == {"3": 6} and res.measurement == "torque"
    for run in res.runs:
        mine = [r for r in rows if cells[r["unit_id"]]["agent"] == run.label and cells[r["unit_id"]]["seed"] == run.seed]
        np.testing.assert_allclose(run.minutes, np.cumsum([r["info"]["experiment_time"] for r in mine]) / 60)
        best = max((r for r in mine if r["feasible"]), key=lambda r: r["reward"])  # the last choice
        assert run.recommended[-1] == best["info"]["true_reduction"] and run.measured[-1] == 1 + best["reward"]
    assert main(["report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"report: {out / 'hil.md'}" in printed and "hil: torque measurement, 4 runs" in printed
    md = (out / "hil.md").read_text()
    assert "| 3 | cmaes@30s |" in md and "| 3 | cmaes@60s |" in md and "## Measured against true reduction" in md
    assert (out / "hil_reduction.png").exists() and (out / "hil_measured_vs_true.png").exists()
    assert not (out / "report.md").exists()  # a hil store has its own report, not the optimisers'


def test_hil_estimate_projects_from_the_stored_runs_and_runs_nothing(hil_dir, capsys):
    out, argv = hil_dir
    with Store(out, create=False) as store:
        n_invocations, walls = len(store.invocations()), {c["agent"]: c["wall_time"] for c in store.cells()}
    assert main([*argv, "--workers", "2", "--estimate"]) == 0
    printed = capsys.readouterr().out
    assert "cost model (expected_cost): 5 runs" in printed and "per run of 2-6 trials" in printed
    assert f"cmaes@reference s3 {walls['cmaes@reference']:.1f} s" in printed and "estimate: 5 runs" in printed
    with Store(out, create=False) as store:
        assert len(store.invocations()) == n_invocations  # nothing was run


def test_hil_bench_resumes_without_repeating(hil_dir, capsys):
    _out, argv = hil_dir
    assert main(argv) == 0
    assert "0 new trials" in capsys.readouterr().out


def test_replay_restores_the_participant():
    def make():
        return gym.make("exo_gym/EnergyShaping-S3-v0", measurement="metabolic", evaluation_time=30.0, **FAST_ENV)

    env = make()
    env.reset(seed=0)
    actions = [np.full(4, 0.2, np.float32), np.full(4, -0.1, np.float32)]
    prior = []
    for a in actions:
        _, reward, _, _, info = env.step(a)
        env.reset()
        prior.append({"action": a.tolist(), "reward": reward, "info": info})
    replay = ReplayEnv(make(), prior)
    replay.reset(seed=0)
    for a in actions:
        replay.step(a)
        replay.reset()
    assert replay.n_replayed == 2
    assert replay.env.unwrapped.experiment.state == env.unwrapped.experiment.state


def test_the_paper_preset_fits_an_hour_on_two_cores_and_keeps_its_seeds():
    from agents.benchmark.hil import HIL_PRESETS
    from agents.benchmark.schedule import expected_cost, list_schedule

    paper = HIL_PRESETS["paper"]
    cells = paper.cells()
    assert len(cells) == 165 and sum(c.budget for c in cells) == 12240
    wall = max(list_schedule(sorted(map(expected_cost, cells), reverse=True), 2))
    assert wall <= 3600.0, f"{wall / 60:.0f} min on 2 workers"
    assert len(paper.seeds) >= 6 and paper.evaluation_times == (30.0, 60.0, 120.0) and not paper.agent_kwargs
