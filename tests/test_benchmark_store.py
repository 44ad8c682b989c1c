"""The benchmark's SQLite store: concurrent writers, duplicates, and foreign or corrupt files left untouched."""

from __future__ import annotations

import multiprocessing
import sqlite3

import pytest

from agents.benchmark.store import DB_NAME, Store, StoreError
from agents.cli import main

N_ROWS = 150


def _row(unit_id: int, idx: int) -> dict:
    return {
        "unit_id": unit_id, "idx": idx, "agent": f"a{unit_id}", "agent_version": "1", "strategy": "3", "seed": 0,
        "batch": idx, "action": [0.1, -0.2], "params": {"k3": 1.0}, "reward": -1.0 + 1e-3 * idx, "best_reward": None,
        "cost": float("inf") if idx % 7 == 0 else 1.0, "reduction": None, "feasible": 1, "reason": "",
        "metabolic_cost": None, "passive_metabolic_cost": 5.0, "eval_time": 0.01, "agent_time": 0.0,
        "wall_clock": 0.0, "invocation_id": 1, "info": {"cost": float("inf"), "nested": {"x": 1}},
    }


def _writer(path: str, unit_id: int, start, n: int) -> None:
    store = Store(path, create=False)
    start.wait()
    for i in range(n):
        store.add_trial(_row(unit_id, i))
        if i % 10 == 0:
            store.add_agent_time(unit_id, [i], 0.5)
    store.close()


def _cells(store: Store, n: int) -> list[int]:
    return [store.ensure_cell(agent=f"a{k}", strategy="3", seed=0, budget=N_ROWS, agent_kwargs={}, env_kwargs={},
                              env_id="x", invocation_id=None) for k in range(n)]


@pytest.mark.slow
def test_two_processes_writing_at_once_lose_nothing(tmp_path):
    with Store(tmp_path) as store:
        assert store.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        ids = _cells(store, 2)
    ctx = multiprocessing.get_context("spawn")
    start = ctx.Event()
    procs = [ctx.Process(target=_writer, args=(str(tmp_path), cid, start, N_ROWS)) for cid in ids]
    for p in procs:
        p.start()
    start.set()  # both write at the same time
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    with Store(tmp_path) as store:
        rows = store.trials()
        assert sorted((r["unit_id"], r["idx"]) for r in rows) == sorted((c, i) for c in ids for i in range(N_ROWS))
        assert sum(r["agent_time"] for r in rows) == pytest.approx(2 * 15 * 0.5)
        r0 = next(r for r in rows if r["idx"] == 0)
        assert r0["info"] == {"cost": float("inf"), "nested": {"x": 1}} and r0["params"] == {"k3": 1.0}
        # the primary key makes a repeated trial impossible, not just unlikely
        with pytest.raises(sqlite3.IntegrityError):
            store.add_trial(_row(ids[0], 3))
        assert store.add_trial(_row(ids[0], 3), on_duplicate="ignore") is False
        assert len(store.trials()) == 2 * N_ROWS


def test_cell_settings_cannot_change_silently(tmp_path):
    with Store(tmp_path) as store:
        (cid,) = _cells(store, 1)
        assert store.ensure_cell(agent="a0", strategy="3", seed=0, budget=2 * N_ROWS, agent_kwargs={}, env_kwargs={},
                                 env_id="x", invocation_id=None) == cid  # a larger budget extends the cell
        store.add_trial(_row(cid, 0))  # a cell with trials keeps its settings (one without may change them)
        with pytest.raises(ValueError, match="other settings"):
            store.ensure_cell(agent="a0", strategy="3", seed=0, budget=N_ROWS, agent_kwargs={"popsize": 4},
                              env_kwargs={}, env_id="x", invocation_id=None)


def _corrupt_sqlite(path):
    with Store(path.parent) as store:
        _cells(store, 1)
        store.add_trial(_row(1, 0))
        store.conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    data = bytearray(path.read_bytes())
    data[100:] = b"\x13" * (len(data) - 100)  # keep the 100-byte header, destroy every page
    path.write_bytes(bytes(data))


def _foreign_sqlite(path):
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)")
    conn.execute("INSERT INTO customers VALUES (1, 'x')")
    conn.commit()
    conn.close()


def _not_sqlite(path):
    path.write_text("these are my notes, not a database\n" * 20)


def _other_schema_version(path):
    with Store(path.parent) as store:
        store.conn.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")


def _damaged(sql: str):
    """A store written by a bench invocation, then damaged by ``sql``."""

    def make(path):
        with Store(path.parent) as store:
            store.add_trial(_row(_cells(store, 1)[0], 0))
            store.conn.execute("PRAGMA foreign_keys = OFF")  # a damage, not a use
            store.conn.execute(sql)
            store.conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")

    make.__name__ = sql
    return make


@pytest.mark.parametrize(
    "make, message",
    [(_not_sqlite, "not an SQLite file"), (_foreign_sqlite, "something else"), (_corrupt_sqlite, "corrupt|integrity"),
     (_other_schema_version, "schema version 99"),
     (_damaged("DROP TABLE units"), "table 'units' is missing"),
     (_damaged("DROP TABLE invocations"), "table 'invocations' is missing"),
     (_damaged("DROP TABLE unit_spans"), "table 'unit_spans' is missing"),
     (_damaged("DROP TABLE retries"), "table 'retries' is missing"),
     (_damaged("ALTER TABLE trials DROP COLUMN reduction"), "table 'trials' lacks the column.* reduction"),
     (_damaged("ALTER TABLE units DROP COLUMN provenance"), "table 'units' lacks the column.* provenance"),
     (_damaged("ALTER TABLE units DROP COLUMN result"), "'units' lacks the column.* result")],
    ids=lambda v: getattr(v, "__name__", None) if callable(v) else None,
)
def test_foreign_or_corrupt_files_get_a_clear_error_and_are_not_overwritten(tmp_path, capsys, make, message):
    path = tmp_path / DB_NAME
    make(path)
    for side in ("-wal", "-shm"):
        (tmp_path / (DB_NAME + side)).unlink(missing_ok=True)
    before = path.read_bytes()
    with pytest.raises(StoreError, match=message):
        Store(tmp_path)
    assert main(["bench", "optimisers", "--agents", "random", "--strategies", "3", "--seeds", "1", "--budget", "2",
                 "--out", str(tmp_path), "--no-progress", "--workers", "1"]) == 2
    assert main(["bench", "transfer", "--quick", "--out", str(tmp_path), "--no-progress", "--workers", "1"]) == 2
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "left untouched" in err and str(path) in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 3  # one line per command
    assert path.read_bytes() == before  # checked whole before anything writes to it
    assert not (tmp_path / "report.md").exists()
