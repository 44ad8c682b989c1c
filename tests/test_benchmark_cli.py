"""End to end: ``exo-gym bench optimisers`` at a tiny budget (in this process), then ``exo-gym report``; presets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import exo_gym
from agents.benchmark.config import PRESETS
from agents.benchmark.store import Store
from agents.cli import build_parser, main
from agents.cli.bench import config_from_args
from exo_gym.strategies import get_strategy

ROOT = Path(__file__).resolve().parents[1]
FAST_ENV = {"trial": {"n_steps": 2, "stability": False}}
BUDGET = 6


@pytest.fixture(scope="module")
def bench_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    argv = ["bench", "optimisers", "--agents", "random,cmaes", "--strategies", "3,6", "--seeds", "2", "--budget",
            str(BUDGET), "--env-kwargs", json.dumps(FAST_ENV), "--workers", "1", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    return out, argv


def test_bench_stores_one_row_per_trial_with_metadata(bench_dir):
    out, _ = bench_dir
    with Store(out, create=False) as store:
        rows, cells, invocations = store.trials(), store.cells(), store.invocations()
    assert len(cells) == 2 * 2 * 2 and all(c["status"] == "done" for c in cells)
    assert sorted((r["agent"], r["strategy"], r["seed"], r["idx"]) for r in rows) == sorted(
        (a, s, seed, i) for a in ("random", "cmaes") for s in ("3", "6") for seed in (0, 1) for i in range(BUDGET))
    for r in rows:
        assert list(r["params"]) == list(get_strategy(r["strategy"]).names)
        assert (r["cost"] is None) == (not np.isfinite(r["info"]["cost"]))
        m = r["info"]["metabolic_cost"]
        assert r["metabolic_cost"] == (None if m == -1.0 else pytest.approx(m))
        assert r["eval_time"] > 0 and r["agent_time"] >= 0 and r["agent_version"]
    assert any(r["metabolic_cost"] is not None for r in rows)
    inv = invocations[0]
    assert inv["status"] == "done" and inv["versions"]["numpy"] == np.__version__
    assert inv["env_spec"]["id"] == "exo_gym/EnergyShaping-v0" and inv["config"]["env_kwargs"] == FAST_ENV
    assert len(inv["git_commit"].split("+")[0]) == 40  # the tests run inside a checkout
    assert inv["versions"]["exo_gym"] == exo_gym.__version__


def test_bench_again_runs_nothing(bench_dir, capsys):
    out, argv = bench_dir
    assert main(argv) == 0
    assert "8/8 units done (8 were already done), 0 new trials" in capsys.readouterr().out
    with Store(out) as store:
        assert len(store.trials(with_info=False)) == 2 * 2 * 2 * BUDGET


def test_report_writes_markdown_and_figures(bench_dir, capsys):
    out, _ = bench_dir
    assert main(["report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"report: {out / 'report.md'}" in printed and "strategy 3: " in printed and "strategy 6: " in printed
    md = (out / "report.md").read_text()
    for heading in ("## Fig. 2", "## Table III", "## Fig. 3", "## Convergence", "Fixed target",
                    "## Score normalised against random search", "## Rank-sum tests", "## Time", "## Provenance"):
        assert heading in md
    for png in ("fig2_torque_reduction.png", "fig3_metabolic_reduction.png", "convergence.png", "time.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
        assert f"]({png})" in md
    # Fig. 2's table is the mean over seeds of each run's best feasible reduction
    with Store(out) as store:
        rows = store.trials(with_info=False)
    best = [max([r["reduction"] for r in rows if r["agent"] == "cmaes" and r["strategy"] == "3" and r["seed"] == seed
                 and r["feasible"]] + [0.0]) for seed in (0, 1)]  # floored at the passive gait
    line = next(ln for ln in md.splitlines() if ln.startswith("| 3 | "))
    assert f"{100 * np.mean(best):.1f} ± {100 * np.std(best, ddof=1):.1f}" in line
    # Table III: the 8 parameter rows, each with the three contact phases and both agents
    table = [ln for ln in md.split("## Table III")[1].split("paper's Table III")[0].splitlines()
             if ln.startswith(("| k", "| mu"))]
    assert [ln.split("|")[1].strip() for ln in table] == ["k3", "k4", "k5", "mu1", "mu2", "mu3", "mu4", "mu5"]
    assert all(len(cell.split("/")) == 2 for ln in table for cell in ln.split("|")[2:5])
    # normalised score, recomputed from the stored rewards: y = -(best reward of a run), 0 = the best of
    # any agent on the strategy, 1 = random search's median; cmaes's row is its mean over seeds
    y = {(a, s, seed): -max(r["reward"] for r in rows if (r["agent"], r["strategy"], r["seed"]) == (a, s, seed))
         for a in ("random", "cmaes") for s in ("3", "6") for seed in (0, 1)}
    norm = []
    for s in ("3", "6"):
        opt = min(v for (_, st, _), v in y.items() if st == s)
        med = float(np.median([y["random", s, seed] for seed in (0, 1)]))
        norm.append(np.mean([(y["cmaes", s, seed] - opt) / (med - opt) for seed in (0, 1)]))
    assert f"| cmaes | {norm[0]:.2f} | {norm[1]:.2f} | {np.mean(norm):.2f} |" in md


def test_report_on_a_missing_store_fails_clearly(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no benchmark store" in capsys.readouterr().err
    assert not (tmp_path / "results.sqlite").exists()


def test_presets_and_flags_per_track():
    parser = build_parser()
    assert config_from_args(parser.parse_args(["bench", "optimisers", "--quick", "--out", "x"])) == PRESETS["quick"]
    paper = config_from_args(parser.parse_args(["bench", "optimisers", "--out", "x"]))
    assert paper == PRESETS["paper"] and len(paper.seeds) == 6 and len(paper.cells()) == 3 * 7 * 6
    mod = config_from_args(parser.parse_args(["bench", "optimisers", "--quick", "--budget", "5", "--agents", "cmaes",
                                              "--out", "x"]))
    assert (mod.budget, mod.agents, mod.strategies, mod.preset) == (5, ("cmaes",), ("3", "6"), "quick (modified)")
    assert main(["bench", "optimisers", "--agents", "nope", "--strategies", "3", "--out", "x"]) == 2


@pytest.mark.parametrize("track, flags, quick", [
    ("optimisers", ("--agents", "--budget", "--estimate"), "480 trials"),
    ("hil", ("--measurement", "--evaluation-times", "--minutes", "--reference-budget", "--estimate"), "metabolic at 60,120 s"),
    ("transfer", ("--suite", "--adapt-budget", "--oracle-budget", "--cvar-alpha", "--estimate"), "suite slopes-quick"),
])
def test_each_track_shows_its_flags_defaults_and_quick(track, flags, quick, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "2000")  # one help line per flag
    assert main(["bench", track, "--help"]) == 0
    out = capsys.readouterr().out
    for flag in (*flags, "--quick", "--workers", "--out"):
        assert flag in out
    quick_line = next(ln for ln in out.splitlines() if ln.strip().startswith("--quick"))
    assert quick in quick_line
    assert "(default: the preset's" in out
    others = {"optimisers": "--measurement", "hil": "--adapt-budget", "transfer": "--minutes"}
    assert others[track] not in out  # another track's flag is not offered
