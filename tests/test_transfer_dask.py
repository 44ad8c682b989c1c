"""The transfer track on Dask distributed (a LocalCluster of 2 worker processes on loopback), on the toy env."""

from __future__ import annotations

import sqlite3

import pytest

import tests.toy_env  # noqa: F401  (registers the toy suites)
from agents.benchmark.driver import run_track
from agents.benchmark.store import Store
from agents.benchmark.transfer import TransferConfig
from agents.benchmark.transfer_report import load_transfer

TOY = "tests.toy_env:exo_gym_test/Toy-v0"
CONFIG = TransferConfig(suite="toy-dask", strategies=("3",), seeds=(0,), budget=6, adapt_budget=6, context_agents=(),
                        criteria=("mean", "cvar"), env_id=TOY)


def _rows(out) -> dict[tuple[str, int], tuple]:
    """Every stored trial: (unit key, idx) -> (task, action, reward, feasible, trials)."""
    store = Store(out, create=False, read_only=True)
    try:
        return {(j["key"], r["idx"]): (r["task"], r["action"], r["reward"], r["feasible"], r["walks"])
                for j in store.units(track="transfer") for r in store.trials(j["unit_id"])}
    finally:
        store.close()


@pytest.mark.slow
def test_transfer_on_local_cluster_matches_in_process_and_resumes(tmp_path, dask_cluster):
    """(The real env's transfer unit on Dask against local workers: tests/test_benchmark_determinism.py.)"""
    local = run_track(CONFIG, tmp_path / "local", workers=1, progress=False)
    assert local.status == "done", local.failed
    import distributed  # here, not at collection: it takes seconds to import (the fixture skips without it)

    with distributed.Client(dask_cluster) as client:
        out = tmp_path / "dask"
        summary = run_track(CONFIG, out, scheduler=client, progress=False)
        assert summary.status == "done", summary.failed
        assert summary.n_done == local.n_done and summary.n_new_trials == local.n_new_trials
        # every trial came back through the queue once, and the seeded units found what the in-process run found
        first = _rows(out)
        assert first == _rows(tmp_path / "local")
        n_oneset = sum(1 for key, _ in first if key == "oneset|s3|seed0|cvar")
        assert n_oneset == 6
        a, b = load_transfer(tmp_path / "local"), load_transfer(out)
        assert a.optimum == b.optimum and a.matrix == b.matrix and a.adapt.keys() == b.adapt.keys()

        # a client killed after 3 trials of one unit: the next invocation replays them on the cluster and walks the rest
        con = sqlite3.connect(out / "results.sqlite")
        (unit_id,) = con.execute("SELECT unit_id FROM units WHERE key = 'oneset|s3|seed0|cvar'").fetchone()
        con.execute("DELETE FROM trials WHERE unit_id = ? AND idx >= 3", (unit_id,))
        con.execute("UPDATE units SET status = 'pending', result = NULL WHERE unit_id = ?", (unit_id,))
        con.commit()
        con.close()
        again = run_track(CONFIG, out, scheduler=client, progress=False)
        assert again.status == "done" and again.n_done - again.n_already_done == 1
    assert _rows(out) == first
