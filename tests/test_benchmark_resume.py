"""A benchmark killed with SIGKILL resumes where it stopped: no evaluation repeated, none lost.

Resume is by replay: a fresh agent's asks are answered from the store (checked against the stored
actions), then the missing evaluations are simulated.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import psutil
import pytest

import agents
import exo_gym
from agents.benchmark.config import OptimiserConfig
from agents.benchmark.driver import run_track
from agents.benchmark.optimisers import run_cell
from agents.benchmark.store import Store, StoreError

ROOT = Path(__file__).resolve().parents[1]
ENV = {"trial": {"n_steps": 4, "stability": False}}
BUDGET = 40
CONFIG = OptimiserConfig(agents=("random", "cmaes"), strategies=("3",), seeds=(0,), budget=BUDGET, env_kwargs=ENV)


def _count(path: Path) -> int:
    if not path.exists():
        return 0
    try:
        with Store(path.parent, create=False) as s:
            return len(s.trials(with_info=False))
    except (sqlite3.Error, StoreError, OSError):  # the first process is still creating the file
        return 0


def _rows(out: Path) -> dict[tuple[str, int], dict]:
    with Store(out, create=False) as s:
        return {(r["agent"], r["idx"]): r for r in s.trials()}


@pytest.mark.slow
def test_sigkill_mid_run_then_resume_repeats_and_loses_nothing(tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-c", "import sys; from agents.cli import main; sys.exit(main())", "bench", "optimisers", "--agents", "random,cmaes", "--strategies", "3",
           "--seeds", "1", "--budget", str(BUDGET), "--env-kwargs", json.dumps(ENV), "--workers", "2",
           "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    db = out / "results.sqlite"
    hang_guard = time.monotonic() + 1800  # only a hang fails: a loaded machine's workers start slowly
    try:
        while _count(db) < 12:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < hang_guard, "the benchmark wrote no 12 rows in 30 minutes"
            time.sleep(0.05)
        workers = psutil.Process(proc.pid).children(recursive=True)
        os.kill(proc.pid, signal.SIGKILL)  # the main process dies at once, mid-run
        proc.wait(60)
        # its orphaned workers stop before their next write (a loaded machine's trial may take long)
        _, alive = psutil.wait_procs(workers, timeout=180)
        assert not alive, f"orphaned workers still running: {alive}"
    finally:
        for p in psutil.Process(proc.pid).children(recursive=True) if proc.poll() is None else []:
            p.kill()
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()

    before = _rows(out)
    per_agent = {a: sorted(i for (b, i) in before if b == a) for a in CONFIG.agents}
    assert sum(len(v) for v in per_agent.values()) < 2 * BUDGET, "killed too late to test a resume"
    for idx in per_agent.values():
        assert idx == list(range(len(idx)))  # what was committed is a gap-free prefix
    with Store(out) as s:
        assert {c["status"] for c in s.cells()} <= {"pending", "done"}

    outcomes = []
    summary = run_track(CONFIG, out, workers=2, progress=False, on_outcome=outcomes.append)
    assert summary.status == "done", summary.failed
    after = _rows(out)
    # nothing lost, nothing repeated: every (cell, index) exactly once (the primary key), the rows from
    # before the kill untouched, and only the missing evaluations simulated
    assert sorted(after) == sorted((a, i) for a in CONFIG.agents for i in range(BUDGET))
    for key, row in before.items():
        assert after[key]["wall_clock"] == row["wall_clock"] and after[key]["invocation_id"] == row["invocation_id"]
    new_run = summary.invocation_id
    for o in outcomes:
        agent = o["label"].split()[0]
        n_prior = len(per_agent[agent])
        assert (o["n_replayed"], o["n_live"]) == (n_prior, BUDGET - n_prior)
        assert sum(r["invocation_id"] == new_run for (a, _), r in after.items() if a == agent) == BUDGET - n_prior

    # the resumed runs are the runs an uninterrupted benchmark makes (deterministic agents, replayed state)
    env = gym.make(CONFIG.env_id, strategy="3", **ENV)
    for agent in CONFIG.agents:
        ref = agents.run(agents.make(agent), env, budget=BUDGET, seed=0)
        np.testing.assert_allclose([after[(agent, i)]["action"] for i in range(BUDGET)], ref.actions, atol=1e-9)
        np.testing.assert_allclose([after[(agent, i)]["reward"] for i in range(BUDGET)], ref.rewards, rtol=1e-12)

    # an agent that asks something else than the stored run did is refused, not mixed with it
    with Store(out) as s:
        cell = next(c for c in s.cells() if c["agent"] == "random")
        prior = [r for r in s.trials(cell["unit_id"]) if r["idx"] < 5]
    prior[2]["action"] = [0.5, 0.5, 0.5, 0.5]
    spec = next(c for c in CONFIG.cells() if c.agent == "random")
    with pytest.warns(agents.AgentRunWarning, match="not deterministic"):
        outcome = run_cell(spec, cell["unit_id"], 99, prior, ("store", str(out)))
    assert outcome["status"] == "failed" and "ReplayMismatchError" in outcome["error"]
    assert outcome["n_live"] == 0 and len(_rows(out)) == 2 * BUDGET  # nothing simulated, nothing written


def test_resuming_a_store_of_another_exo_gym_version_warns(tmp_path):
    from agents.benchmark.driver import MixedVersionsWarning

    small = OptimiserConfig(agents=("random",), strategies=("3",), seeds=(0,), budget=2, env_kwargs=ENV)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MixedVersionsWarning)
        assert run_track(small, tmp_path, workers=1, progress=False).status == "done"
    with sqlite3.connect(tmp_path / "results.sqlite") as db:  # as if an older release had written that run
        (versions,) = db.execute("SELECT versions FROM invocations").fetchone()
        db.execute("UPDATE invocations SET versions = ?", (json.dumps({**json.loads(versions), "exo_gym": "0.0.1"}),))
    bigger = OptimiserConfig(agents=("random",), strategies=("3",), seeds=(0,), budget=3, env_kwargs=ENV)
    with pytest.warns(MixedVersionsWarning, match=r"exo_gym 0\.0\.1; new trials come from exo_gym " + exo_gym.__version__):
        assert run_track(bigger, tmp_path, workers=1, progress=False).status == "done"
