"""The benchmark on Dask distributed: a LocalCluster of 2 worker processes on loopback."""

from __future__ import annotations

import os

import pytest

from agents.benchmark.config import OptimiserConfig
from agents.benchmark.driver import run_track
from agents.benchmark.store import Store

FAST_ENV = {"trial": {"n_steps": 2, "stability": False}}


@pytest.mark.slow
def test_bench_on_local_cluster_writes_every_trial_once_and_resumes(tmp_path, dask_cluster):
    config = OptimiserConfig(agents=("random", "cmaes"), strategies=("3",), seeds=(0, 1), budget=10, env_kwargs=FAST_ENV)
    import distributed  # here, not at collection: it takes seconds to import (the fixture skips without it)

    with distributed.Client(dask_cluster) as client:
        outcomes = []
        summary = run_track(config, tmp_path, scheduler=client, progress=False, on_outcome=outcomes.append)
        assert summary.status == "done", summary.failed
        assert summary.n_new_trials == 40
        # the cells ran in the cluster's worker processes (not here), rows came back through the client
        worker_pids = set(client.run(os.getpid).values())
        assert {o["pid"] for o in outcomes} <= worker_pids and os.getpid() not in worker_pids

        with Store(tmp_path) as store:
            rows = store.trials()
            assert sorted((r["unit_id"], r["idx"]) for r in rows) == sorted(
                (c["unit_id"], i) for c in store.cells() for i in range(10))
            assert all(c["status"] == "done" for c in store.cells())
            first = {(r["unit_id"], r["idx"]): r["reward"] for r in rows}
            # lose the second half of every cell, as if the client had died: the next invocation replays 5, simulates 5
            with store.transaction() as conn:
                conn.execute("DELETE FROM trials WHERE idx >= 5")
                conn.execute("UPDATE units SET status = 'pending'")

        outcomes = []
        summary = run_track(config, tmp_path, scheduler=client, progress=False, on_outcome=outcomes.append)
        assert summary.status == "done", summary.failed
        assert sorted((o["n_replayed"], o["n_live"]) for o in outcomes) == [(5, 5)] * 4
    with Store(tmp_path) as store:
        again = {(r["unit_id"], r["idx"]): r["reward"] for r in store.trials()}
    assert again == first  # deterministic agents: the resumed cells found exactly what the first invocation found

