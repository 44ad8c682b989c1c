"""Which back-end runs an invocation: ``--workers 1`` in its own process, more in local worker processes."""

from __future__ import annotations

import multiprocessing
import os

from agents.benchmark import executor as E
from agents.benchmark.config import OptimiserConfig
from agents.benchmark.driver import run_track
from agents.benchmark.store import Store

from .toy_env import TOY_ID


def test_one_worker_is_in_process_and_more_are_local_processes():
    assert type(E.make_executor(1)) is E.InProcessExecutor
    local = E.make_executor(2)
    assert type(local) is E.LocalExecutor and local.workers == 2
    assert E.make_executor(None).workers == (os.cpu_count() or 1)


def test_a_one_worker_invocation_starts_no_process(tmp_path, monkeypatch):
    """Every unit of a ``workers=1`` invocation runs in this process: starting a process would raise here."""

    def no_process(*args, **kwargs):
        raise AssertionError("a workers=1 invocation started a process")

    monkeypatch.setattr(multiprocessing, "get_context", no_process)
    monkeypatch.setattr(multiprocessing.Process, "start", no_process)
    config = OptimiserConfig(agents=("random",), strategies=("3", "6"), seeds=(0, 1), budget=3, env_id=TOY_ID)
    summary = run_track(config, tmp_path, workers=1, progress=False)
    assert summary.status == "done"
    with Store(tmp_path, create=False, read_only=True) as store:
        assert store.invocations()[0]["workers"] == 1
        cells = store.cells()
        assert len(cells) == 4 and {c["status"] for c in cells} == {"done"}
        assert all(len(store.trials(c["unit_id"], with_info=False)) == 3 for c in cells)
