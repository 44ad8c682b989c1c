"""Schema-1 stores (``runs``, ``cells``, ``evaluations``, ``transfer_jobs``, ``transfer_evaluations``): refused
by ``bench`` and ``report`` with one line naming ``exo-gym store upgrade``, and copied by it into a schema-2
store that holds every row and reports the same numbers.

The fixtures ``tests/data/store_schema1/TRACK.sqlite.gz`` are the stores of the benchmark pin's seeded runs
(:mod:`tests.test_benchmark_pin`), written by the code at commit ``ddcf104`` (``b2c4dba`` plus the pin test)."""

from __future__ import annotations

import gzip
import hashlib
import json
import sqlite3
from pathlib import Path

import pytest

from agents.benchmark.store import DB_NAME, SCHEMA_VERSION, Store, StoreError
from agents.benchmark.store_upgrade import upgrade
from agents.cli import main
from tests.test_benchmark_pin import PIN, report_text, result_numbers, stored_trials

FIXTURES = Path(__file__).resolve().parent / "data" / "store_schema1"
TRACKS = ("hil", "optimisers", "transfer")


def _old(tmp_path: Path, track: str) -> Path:
    folder = tmp_path / f"old-{track}"
    folder.mkdir()
    (folder / DB_NAME).write_bytes(gzip.decompress((FIXTURES / f"{track}.sqlite.gz").read_bytes()))
    return folder


def _digest(folder: Path) -> str:
    return hashlib.sha256((folder / DB_NAME).read_bytes()).hexdigest()


def _rows(path: Path, sql: str) -> list[dict]:
    conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        cur = conn.execute(sql)
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur.fetchall()]
    finally:
        conn.close()


@pytest.mark.parametrize("track", TRACKS)
def test_an_upgraded_store_holds_and_reports_the_pinned_numbers(tmp_path, track):
    old = _old(tmp_path, track)
    before = _digest(old)
    new = upgrade(old, tmp_path / "new")
    assert _digest(old) == before and sorted(p.name for p in old.iterdir()) == [DB_NAME]  # only read
    expected = json.loads(PIN.read_text())[track]
    assert json.loads(json.dumps(stored_trials(new.parent))) == expected["trials"]
    assert result_numbers(report_text(new.parent, track)) == expected["report"]


@pytest.mark.parametrize("track", TRACKS)
def test_the_upgrade_carries_every_value_over(tmp_path, track):
    old = _old(tmp_path, track) / DB_NAME
    new = upgrade(old.parent, tmp_path / "new")
    rename = {"run_id": "invocation_id", "cell_id": "unit_id", "job_id": "unit_id", "trials": "walks"}

    def renamed(rows):
        return [{rename.get(k, k): v for k, v in r.items()} for r in rows]

    def subset(new_rows, old_rows):
        return [{k: n[k] for k in o} for n, o in zip(new_rows, old_rows)]

    runs = renamed(_rows(old, "SELECT * FROM runs ORDER BY run_id"))
    assert subset(_rows(new, "SELECT * FROM invocations ORDER BY invocation_id"), runs) == runs
    evals = renamed(_rows(old, "SELECT * FROM evaluations ORDER BY cell_id, idx"))
    got = _rows(new, "SELECT t.* FROM trials t JOIN units u USING (unit_id) WHERE u.kind = 'cell' "
                     "ORDER BY unit_id, idx")
    assert len(got) == len(evals) and subset(got, evals) == evals
    cells = renamed(_rows(old, "SELECT * FROM cells ORDER BY cell_id"))
    with Store(new, create=False, read_only=True) as store:
        assert store.meta()["upgraded_from"] == "1"
        by_id = {c["unit_id"]: c for c in store.cells()}
        for c in cells:
            u = by_id[c["unit_id"]]
            assert u["track"] == track
            for k in ("agent_kwargs", "env_kwargs"):
                assert json.dumps(u[k], sort_keys=True) == c[k]
            assert {k: u[k] for k in c if k not in ("agent_kwargs", "env_kwargs", "provenance")} == \
                {k: c[k] for k in c if k not in ("agent_kwargs", "env_kwargs", "provenance")}
            assert u["provenance"] == (json.loads(c["provenance"]) if c["provenance"] else None)
        spans = renamed(_rows(old, "SELECT * FROM cell_spans ORDER BY rowid"))
        assert [{k: s[k] for k in ("unit_id", "invocation_id", "started", "finished")}
                for s in store.unit_spans()] == spans
    if track == "transfer":
        jobs = renamed(_rows(old, "SELECT * FROM transfer_jobs ORDER BY job_id"))
        units = _rows(new, "SELECT * FROM units WHERE track = 'transfer' ORDER BY unit_id")
        assert [{k: u[k] for k in j if k != "unit_id"} for u, j in zip(units, jobs)] == \
            [{k: v for k, v in j.items() if k != "unit_id"} for j in jobs] and len(units) == len(jobs) > 0
        ids = {j["unit_id"]: u["unit_id"] for u, j in zip(units, jobs)}
        old_trials = [{**e, "unit_id": ids[e["unit_id"]]} for e in
                      renamed(_rows(old, "SELECT * FROM transfer_evaluations ORDER BY job_id, idx"))]
        got = _rows(new, "SELECT t.* FROM trials t JOIN units u USING (unit_id) WHERE u.track = 'transfer' "
                         "ORDER BY unit_id, idx")
        assert len(got) == len(old_trials) > 0 and subset(got, old_trials) == old_trials


def test_bench_and_report_refuse_a_schema_1_store_naming_the_upgrade(tmp_path, capsys):
    old = _old(tmp_path, "optimisers")
    before = _digest(old)
    assert main(["bench", "optimisers", "--agents", "random", "--strategies", "3", "--seeds", "1", "--budget", "2",
                 "--out", str(old), "--no-progress", "--workers", "1"]) == 2
    assert main(["report", str(old)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("schema version 1" in line and f"exo-gym store upgrade {old}" in line
                                  for line in err), err
    assert _digest(old) == before and not (old / "report.md").exists()


def test_the_store_upgrade_command(tmp_path, capsys):
    old = _old(tmp_path, "hil")
    assert main(["store", "upgrade", str(old), str(tmp_path / "new")]) == 0
    assert str(tmp_path / "new" / DB_NAME) in capsys.readouterr().out
    with Store(tmp_path / "new", create=False, read_only=True) as store:
        assert store.meta()["schema_version"] == str(SCHEMA_VERSION) and store.cells()
    assert main(["store", "upgrade", str(old), str(tmp_path / "new")]) == 2  # never over a store
    assert "exists already" in capsys.readouterr().err
    assert main(["store", "upgrade", str(tmp_path / "new"), str(tmp_path / "newer")]) == 2  # schema 2 already
    assert "schema version 2" in capsys.readouterr().err and not (tmp_path / "newer" / DB_NAME).exists()
    with pytest.raises(StoreError, match="no benchmark store"):
        upgrade(tmp_path / "nothing", tmp_path / "newest")
