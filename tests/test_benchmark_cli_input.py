"""The command line's input checks: argparse errors naming the flag and the token, settings checked before
anything runs, a run with no trials replaceable, a shrunk budget refused, help texts and the examples' flags."""

from __future__ import annotations

import json

import pytest

from agents.benchmark.store import DB_NAME, Store
from agents.cli import main
from exo_gym.errors import ArgumentError
from tests.examples import EXAMPLES, run_examples


@pytest.mark.parametrize(
    "argv, flag, token",
    [
        (["bench", "optimisers", "--out", "x", "--seeds", "-1"], "--seeds", "'-1'"),
        (["bench", "optimisers", "--out", "x", "--seeds", "0-1,x"], "--seeds", "'x'"),
        (["bench", "optimisers", "--out", "x", "--seeds", "3-1"], "--seeds", "'3-1'"),
        (["bench", "optimisers", "--out", "x", "--strategies", "junk"], "--strategies", "'junk'"),
        (["bench", "optimisers", "--out", "x", "--strategies", "2-x"], "--strategies", "'x'"),
        (["bench", "optimisers", "--out", "x", "--agents", "randm"], "--agents", "randm"),
        (["bench", "optimisers", "--out", "x", "--budget", "0"], "--budget", "'0'"),
        (["bench", "optimisers", "--out", "x", "--workers", "two"], "--workers", "'two'"),
        (["report", ".", "--targets", "0.05,abc"], "--targets", "'abc'"),
        (["report", ".", "--targets", "5"], "--targets", "'5'"),
    ],
)
def test_bad_arguments_are_argparse_errors_naming_the_flag_and_the_token(argv, flag, token, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"argument {flag}: " in err and token in err, err
    assert "Traceback" not in err and "invalid literal" not in err


@pytest.mark.parametrize(
    "flag, value, bad, hint",
    [("--agent-kwargs", {"cmaes": {"popsiz": 8}}, "'popsiz'", "'popsize'"),
     ("--env-kwargs", {"trail": {"n_steps": 2}}, "'trail'", "'trial'")],
)
def test_setting_typos_are_refused_before_anything_runs(tmp_path, capsys, flag, value, bad, hint):
    out = tmp_path / "out"
    argv = ["bench", "optimisers", "--agents", "cmaes", "--strategies", "3", "--seeds", "1", "--budget", "2", flag,
            json.dumps(value), "--workers", "1", "--out", str(out), "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert flag in err and bad in err and f"did you mean {hint}" in err, err
    assert not (out / DB_NAME).exists()  # nothing stored, no worker started


def _cell(store: Store, budget: int, **agent_kwargs) -> int:
    return store.ensure_cell(agent="cmaes", strategy="3", seed=0, budget=budget, agent_kwargs=agent_kwargs,
                             env_kwargs={}, env_id="x", invocation_id=None)


def _row(unit_id: int, idx: int) -> dict:
    return {"unit_id": unit_id, "idx": idx, "agent": "cmaes", "agent_version": "1", "strategy": "3", "seed": 0,
            "batch": 0, "action": [0.0], "params": {"k": 1.0}, "reward": -1.0, "best_reward": -1.0, "cost": 1.0,
            "reduction": 0.0, "feasible": 1, "reason": "", "metabolic_cost": None, "passive_metabolic_cost": None,
            "eval_time": 0.01, "agent_time": 0.0, "wall_clock": 0.0, "invocation_id": 1, "info": {}}


def test_a_run_with_no_trials_takes_new_settings_one_with_trials_does_not(tmp_path):
    with Store(tmp_path) as store:
        cid = _cell(store, 4, popsize=0)  # e.g. a run whose settings failed in the worker: 0 trials
        store.set_cell(cid, status="failed", error="bad popsize")
        assert _cell(store, 4, popsize=8) == cid
        (cell,) = store.cells()
        assert cell["agent_kwargs"] == {"popsize": 8} and cell["status"] == "pending" and cell["error"] is None
        store.add_trial(_row(cid, 0))
        with pytest.raises(ArgumentError, match="holds 1 trials .* other settings"):
            _cell(store, 4, popsize=6)
        assert store.cells()[0]["agent_kwargs"] == {"popsize": 8}


def test_shrinking_the_budget_below_the_stored_trials_is_refused(tmp_path, capsys):
    with Store(tmp_path) as store:
        cid = _cell(store, 4)
        for i in range(3):
            store.add_trial(_row(cid, i))
        with pytest.raises(ArgumentError, match="holds 3 trials .* more than --budget 2"):
            _cell(store, 2)
        assert store.cells()[0]["budget"] == 4  # a refusal changes nothing
        assert _cell(store, 3) == cid and store.cells()[0]["budget"] == 3  # down to the stored trials is fine
    assert main(["bench", "optimisers", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert "not lower it below the trials a run already holds" in help_text


@pytest.mark.parametrize("sub", [[], ["bench"], ["bench", "optimisers"], ["bench", "hil"], ["bench", "transfer"],
                                 ["report"], ["normative"]])
def test_help_texts_have_no_stray_markup(sub, capsys):
    assert main([*sub, "--help"]) == 0
    out = capsys.readouterr().out
    assert "usage: exo-gym" in out and "``" not in out


@pytest.mark.slow
def test_every_example_accepts_help(tmp_path):
    """``python examples/X.py --help`` prints its usage and runs nothing (every example, in one process)."""
    results = run_examples([(p, ["--help"]) for p in EXAMPLES], tmp_path / "help.json")
    bad = {name: r for name, r in results.items()
           if r["rc"] != 0 or not r["stdout"].startswith("usage: ") or "cost" in r["stdout"]}  # nothing ran
    assert not bad, bad
