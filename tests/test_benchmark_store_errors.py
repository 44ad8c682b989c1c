"""Unusable places for a store get one clear line (path and cause, no traceback): --out an existing file,
results.sqlite a folder, a read-only filesystem, a full disk; report reads a store on a read-only folder.

The read-only and full-disk cases run the CLI in a private mount namespace (``unshare``, with a user
namespace when not root) over a read-only bind mount or a tiny tmpfs; they skip when that is not allowed.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from agents.benchmark.store import DB_NAME, Store, StoreWriteError
from agents.cli import main

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--agents", "random", "--strategies", "3", "--seeds", "1", "--workers", "1", "--no-progress",
        "--env-kwargs", json.dumps({"trial": {"n_steps": 1, "stability": False}})]
CLI = [sys.executable, "-c", "import sys; from agents.cli import main; sys.exit(main())"]


def _namespace_prefix() -> list[str]:
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) for a private mount namespace")
    prefix = ["unshare", "-m"] if os.geteuid() == 0 else ["unshare", "-r", "-m"]
    probe = subprocess.run([*prefix, "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"], capture_output=True,
                           text=True, timeout=30, check=False)
    if probe.returncode != 0:
        pytest.skip(f"cannot mount in a private namespace here: {probe.stderr.strip()}")
    return prefix


def _in_namespace(script: str) -> subprocess.CompletedProcess:
    return subprocess.run([*_namespace_prefix(), "sh", "-c", script], cwd=ROOT, capture_output=True, text=True,
                          timeout=600, check=False)


def _cli(*args: str | Path) -> str:
    return shlex.join([*CLI, *map(str, args)])


def test_out_that_is_a_file_is_one_clear_error(tmp_path, capsys):
    out = tmp_path / "notes.txt"
    out.write_text("mine\n")
    assert main(["bench", "optimisers", *FAST, "--budget", "2", "--out", str(out)]) == 2
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out} is a file, not a results folder" in err
    assert out.read_text() == "mine\n"


def test_a_store_path_that_is_a_folder_is_one_clear_error(tmp_path, capsys):
    (tmp_path / DB_NAME).mkdir()
    assert main(["bench", "optimisers", *FAST, "--budget", "2", "--out", str(tmp_path)]) == 2
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count(f"{tmp_path / DB_NAME} is a folder, not a benchmark store file") == 2


def test_a_refused_write_is_a_store_write_error_and_the_store_stays_consistent(tmp_path):
    # SQLite's own "database or disk is full", from a page limit on this connection
    with Store(tmp_path) as store:
        cid = store.ensure_cell(agent="random", strategy="3", seed=0, budget=50, agent_kwargs={}, env_kwargs={},
                                env_id="x", invocation_id=None)
        row = {"unit_id": cid, "idx": 0, "agent": "random", "strategy": "3", "seed": 0, "action": [0.0],
               "params": {}, "reward": -1.0, "feasible": 1, "info": {"pad": "x" * 2000}}
        store.add_trial(row)
        pages = store.conn.execute("PRAGMA page_count").fetchone()[0]
        store.conn.execute(f"PRAGMA max_page_count = {pages}")
        with pytest.raises(StoreWriteError, match=f"cannot write {store.path}: database or disk is full"):
            for i in range(1, 50):
                store.add_trial({**row, "idx": i})
        n = len(store.trials())
    with Store(tmp_path, read_only=True) as store:
        assert len(store.trials()) == n >= 1
        assert store.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


@pytest.mark.slow
def test_a_full_disk_stops_the_bench_with_one_line_and_a_consistent_store(tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    check = ("from agents.benchmark.store import Store; s = Store(%r, read_only=True); "
             "print('rows', len(s.trials()), s.conn.execute('PRAGMA integrity_check').fetchone()[0])" % str(disk))
    r = _in_namespace(f"mount -t tmpfs -o size=128k tmpfs {disk} && "
                      f"{_cli('bench', 'optimisers', *FAST, '--budget', '300', '--out', disk)}; echo rc=$?; "
                      f"{shlex.join([sys.executable, '-c', check])}")
    assert "rc=0" not in r.stdout and "rc=" in r.stdout, r.stdout + r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("exo-gym bench:")]
    assert errors == [f"exo-gym bench: error: cannot write {disk / DB_NAME}: database or disk is full"], r.stderr
    assert r.stdout.rstrip().endswith(" ok"), r.stdout  # the rows that made it are intact


@pytest.fixture(scope="module")
def finished_store(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished")
    assert main(["bench", "optimisers", *FAST, "--budget", "3", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_report_reads_a_store_on_a_read_only_filesystem(finished_store, tmp_path):
    out = finished_store
    elsewhere = tmp_path / "elsewhere"
    before = sorted(p.name for p in out.iterdir())
    r = _in_namespace(f"mount --bind {out} {out} && mount -o remount,ro,bind {out} && "
                      f"{_cli('report', out)}; echo rc=$?; "
                      f"{_cli('report', out, '--report-out', elsewhere)}; echo rc=$?; "
                      f"{_cli('bench', 'optimisers', *FAST, '--budget', '3', '--out', out)}; echo rc=$?")
    assert "Traceback" not in r.stderr, r.stderr
    assert r.stdout.count("rc=") == 3 and r.stdout.count("rc=2") == 2 and "rc=0" in r.stdout, r.stdout + r.stderr
    assert (f"exo-gym report: error: cannot write the report into {out}: Read-only file system; pass --report-out "
            "FOLDER" in r.stderr), r.stderr
    assert f"report: {elsewhere / 'report.md'}" in r.stdout
    md = (elsewhere / "report.md").read_text()
    assert "## Fig. 2" in md and "## Provenance" in md and (elsewhere / "convergence.png").exists()
    bench_err = [ln for ln in r.stderr.splitlines() if ln.startswith("exo-gym bench")]
    assert len(bench_err) == 1 and f"argument --out: cannot write into {out}" in bench_err[0], r.stderr
    assert sorted(p.name for p in out.iterdir()) == before  # nothing written into the store's folder


@pytest.mark.slow
def test_report_on_a_read_only_folder_after_a_kill_says_why_it_cannot_read(tmp_path):
    # a killed writer leaves its last commits in the -wal file, which needs the -shm index to be read
    out = tmp_path / "killed"
    code = ("import os, sys; from agents.benchmark.store import Store; s = Store(sys.argv[1]); "
            "s.conn.execute('PRAGMA wal_autocheckpoint = 0'); s.mark_stale_invocations(); os._exit(0)")
    subprocess.run([sys.executable, "-c", code, str(out)], cwd=ROOT, check=True, timeout=600)
    (out / (DB_NAME + "-shm")).unlink()
    assert (out / (DB_NAME + "-wal")).stat().st_size > 0
    r = _in_namespace(f"mount --bind {out} {out} && mount -o remount,ro,bind {out} && "
                      f"{_cli('report', out, '--report-out', tmp_path / 'rep')}")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"its last trials are still in {DB_NAME}-wal" in r.stderr and "copy the folder" in r.stderr, r.stderr


@pytest.mark.slow
def test_read_only_store_opening_writes_nothing(finished_store):
    path = finished_store / DB_NAME
    before = path.read_bytes()
    with Store(finished_store, read_only=True) as store:
        assert store.trials(with_info=False)
        with pytest.raises(StoreWriteError, match="opened read-only"):
            store.mark_stale_invocations()
    assert path.read_bytes() == before
    with pytest.raises(sqlite3.OperationalError):  # the connection itself is read-only too
        with Store(finished_store, read_only=True) as store:
            store.conn.execute("DELETE FROM trials")
