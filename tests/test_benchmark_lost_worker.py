"""A lost local worker (SIGKILL, as the OOM killer sends) is replaced, its unit rerun from the store, a bounded
number of times, on the optimiser and the transfer tracks; the results equal an uninterrupted run's.

The kill waits on an event (the store holding some trials of the run), not on a clock.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import threading
from pathlib import Path

import psutil
import pytest

import tests.toy_env  # noqa: F401  (registers the toy suites, here and in the workers)
from agents.benchmark.config import OptimiserConfig
from agents.benchmark.driver import run_track
from agents.benchmark.executor import MAX_RETRIES
from agents.benchmark.store import Store
from agents.benchmark.transfer import TransferConfig

TOY = "tests.toy_env:exo_gym_test/Toy-v0"
SLOW_TOY = {"sleep": 0.02}  # 20 ms a trial: a unit lasts long enough to lose its worker mid-way


def _trials(out: Path) -> int:
    try:
        with sqlite3.connect(f"file:{out / 'results.sqlite'}?mode=ro", uri=True, timeout=30) as db:
            return db.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
    except sqlite3.Error:  # not created yet
        return 0


def _kill_one_worker_after(out: Path, n: int, stop: threading.Event) -> threading.Thread:
    """A thread that SIGKILLs one worker process once the store holds ``n`` trials (or gives up on ``stop``).

    Only a process started after this call is a worker of the bench under test: this test process may already
    have others (a shared Dask cluster's processes are spawned children too)."""
    here = psutil.Process()
    before = {p.pid for p in here.children()}

    def work() -> None:
        while not stop.is_set():
            if _trials(out) >= n:
                workers = [p for p in here.children() if p.pid not in before
                           and "spawn_main" in " ".join(p.cmdline()) and "resource_tracker" not in " ".join(p.cmdline())]
                if workers:
                    os.kill(workers[0].pid, signal.SIGKILL)
                    return
            stop.wait(0.01)

    thread = threading.Thread(target=work, daemon=True)
    thread.start()
    return thread


def _rows(out: Path, sql: str) -> list[tuple]:
    with sqlite3.connect(out / "results.sqlite") as db:
        return sorted(db.execute(sql).fetchall())


@pytest.mark.slow
def test_optimisers_a_killed_worker_is_replaced_and_its_run_rerun_from_the_store(tmp_path, caplog):
    config = OptimiserConfig(agents=("random", "cmaes"), strategies=("3",), seeds=(0, 1), budget=30, env_id=TOY,
                             env_kwargs=SLOW_TOY)
    stop = threading.Event()
    killer = _kill_one_worker_after(tmp_path / "lost", 8, stop)
    try:
        summary = run_track(config, tmp_path / "lost", workers=2, progress=False)
    finally:
        stop.set()
        killer.join()
    assert summary.status == "done", summary.failed
    assert summary.n_retried >= 1 and summary.n_replayed > 0
    with Store(tmp_path / "lost", create=False, read_only=True) as store:
        notes = store.retries()
        assert {c["status"] for c in store.cells()} == {"done"}
    assert notes and all("signal SIGKILL" in n["note"] and "retry 1 of" in n["note"] for n in notes)
    assert "worker replaced, the unit reruns from its stored trials" in caplog.text  # a warning, on stderr
    # every trial once, and the same trials as an uninterrupted run (deterministic agents, replayed state)
    assert run_track(config, tmp_path / "ref", workers=1, progress=False).status == "done"
    sql = "SELECT agent, seed, idx, action, reward FROM trials"
    assert _rows(tmp_path / "lost", sql) == _rows(tmp_path / "ref", sql)


@pytest.mark.slow
def test_transfer_a_killed_worker_is_replaced_and_its_unit_rerun_from_the_store(tmp_path):
    config = TransferConfig(suite="toy-dask", strategies=("3",), seeds=(0,), budget=20, adapt_budget=4,
                            context_agents=(), criteria=("mean", "worst"), adapt_agents=("cmaes",), env_id=TOY,
                            env_kwargs=SLOW_TOY)
    stop = threading.Event()
    killer = _kill_one_worker_after(tmp_path / "lost", 10, stop)
    try:
        summary = run_track(config, tmp_path / "lost", workers=2, progress=False)
    finally:
        stop.set()
        killer.join()
    assert summary.status == "done", summary.failed
    assert summary.n_retried >= 1
    assert run_track(config, tmp_path / "ref", workers=1, progress=False).status == "done"
    sql = "SELECT j.key, e.idx, e.action, e.reward FROM trials e JOIN units j USING (unit_id)"
    assert _rows(tmp_path / "lost", sql) == _rows(tmp_path / "ref", sql)


@pytest.mark.slow
def test_a_unit_that_kills_its_worker_every_time_fails_after_the_retries(tmp_path):
    """The others finish; that one is rerun MAX_RETRIES times, then fails saying why (the invocation is incomplete)."""
    good = OptimiserConfig(agents=("random",), strategies=("3",), seeds=(0,), budget=5, env_id=TOY)
    bad = OptimiserConfig(agents=("cmaes",), strategies=("3",), seeds=(0,), budget=5, env_id=TOY,
                          env_kwargs={"sigkill_at": 0})
    out = tmp_path / "out"
    assert run_track(good, out, workers=1, progress=False).status == "done"
    summary = run_track(bad, out, workers=2, progress=False)
    assert summary.status == "incomplete" and summary.n_retried == MAX_RETRIES + 1
    ((key, error),) = summary.failed
    assert key == "cmaes s3 seed 0" and f"died (signal SIGKILL) {MAX_RETRIES + 1} times" in error
    with Store(out, create=False, read_only=True) as store:
        cells = {c["agent"]: c for c in store.cells()}
        assert cells["cmaes"]["status"] == "failed" and cells["random"]["status"] == "done"
        assert len(store.retries()) == MAX_RETRIES + 1
