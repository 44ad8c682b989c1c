"""The wall-time share lost to idle workers: the pure function, a hand-made store, a real toy run, an old store."""

from __future__ import annotations

import sqlite3

import pytest

from agents.benchmark.config import OptimiserConfig
from agents.benchmark.driver import run_track
from agents.benchmark.report import write_report
from agents.benchmark.store import Store
from agents.benchmark.timing import IdleTime, idle_line, idle_share, store_idle
from agents.cli import main

TOY_ID = "tests.toy_env:exo_gym_test/Toy-v0"  # "module:id": the spawned workers import the module


def test_idle_share_is_unused_over_available_worker_time():
    assert idle_share(2, 10.0, [10.0, 5.0]) == pytest.approx(0.25)
    assert idle_share(1, 4.0, [4.0]) == 0.0
    assert idle_share(3, 2.0, []) == 1.0
    for workers, wall, busy, what in ((0, 1.0, [], "workers"), (1.5, 1.0, [], "workers"), (True, 1.0, [], "workers"),
                                      (1, 0.0, [], "wall"), (1, 1.0, [-1.0], "busy"), (1, 1.0, [0.6, 0.6], "exceeds")):
        with pytest.raises(ValueError, match=what):
            idle_share(workers, wall, busy)


def test_store_idle_sums_worker_seconds_over_invocations_and_clips_spans():
    invocations = [{"invocation_id": 1, "workers": 2, "started": 100.0, "finished": 110.0},
                   {"invocation_id": 2, "workers": 2, "started": 200.0, "finished": 204.0},
                   {"invocation_id": 3, "workers": None, "started": 300.0, "finished": 301.0},  # an old invocation: no record
                   {"invocation_id": 4, "workers": 2, "started": 400.0, "finished": None}]  # still running
    spans = [{"invocation_id": 1, "started": 100.5, "finished": 110.0}, {"invocation_id": 1, "started": 100.5, "finished": 105.5},
             {"invocation_id": 2, "started": 199.0, "finished": 203.0},  # another host's clock: clipped to the window
             {"invocation_id": 3, "started": 300.0, "finished": 301.0}, {"invocation_id": 4, "started": 400.0, "finished": 401.0}]
    idle = store_idle(invocations, spans)
    assert (idle.available, idle.busy, idle.n_invocations, idle.n_unrecorded) == (28.0, 9.5 + 5.0 + 3.0, 2, 2)
    assert idle.share == pytest.approx(1 - 17.5 / 28.0)
    assert "37.5 %" in idle_line(idle) and "2 invocations without a record" in idle_line(idle)
    assert store_idle(invocations[2:3], spans).share is None
    assert "not recorded" in idle_line(IdleTime(0.0, 0.0, 0, 1))


def _toy_run(out, workers: int) -> None:
    config = OptimiserConfig(agents=("random", "cmaes"), strategies=("3",), seeds=(0, 1), budget=4, env_id=TOY_ID,
                         env_kwargs={"sleep": 0.05})
    assert run_track(config, out, workers=workers, progress=False).status == "done"


@pytest.mark.slow
def test_a_toy_run_records_workers_and_spans_and_the_report_shows_the_share(tmp_path, capsys):
    _toy_run(tmp_path, workers=2)
    with Store(tmp_path, create=False) as s:
        invocations, cells, spans = s.invocations(), s.cells(), s.unit_spans()
    assert invocations[0]["workers"] == 2 and len(spans) == len(cells) == 4
    for span in spans:
        cell = next(c for c in cells if c["unit_id"] == span["unit_id"])
        assert span["finished"] - span["started"] == pytest.approx(cell["wall_time"], abs=0.05)
    idle = store_idle(invocations, spans)
    wall = invocations[0]["finished"] - invocations[0]["started"]
    assert idle.available == pytest.approx(2 * wall) and idle.busy == pytest.approx(sum(c["wall_time"] for c in cells),
                                                                                   abs=0.2)
    assert 0.0 < idle.share < 1.0  # pool start and warm-up are idle; 4 cells of >= 0.2 s each are busy
    report = write_report(tmp_path).read_text()
    assert idle_line(idle).capitalize() in report
    assert main(["report", str(tmp_path)]) == 0
    assert idle_line(idle) in capsys.readouterr().out


@pytest.mark.slow
def test_a_store_without_the_record_reports_it_not_recorded(tmp_path, capsys):
    _toy_run(tmp_path, workers=1)
    conn = sqlite3.connect(tmp_path / "results.sqlite")  # as a store upgraded from one written before the record
    conn.execute("DELETE FROM unit_spans")
    conn.execute("UPDATE invocations SET workers = NULL")
    conn.commit()
    conn.close()
    with Store(tmp_path, create=False, read_only=True) as s:
        assert s.unit_spans() == [] and s.invocations()[0]["workers"] is None and len(s.cells()) == 4
    assert "Idle workers: not recorded" in write_report(tmp_path).read_text()
    assert main(["report", str(tmp_path)]) == 0
    assert "idle workers: not recorded" in capsys.readouterr().out
