"""One bench invocation per folder (a lock naming the holder), SIGINT/SIGTERM stop the workers at once and mark the
invocation 'interrupted', and an invocation whose process died reads as interrupted, also in the report."""

from __future__ import annotations

import json
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from agents.benchmark.store import DB_NAME, Store, StoreError
from agents.cli import main

ROOT = Path(__file__).resolve().parents[1]
# A process started with `&` from a non-interactive shell (a CI script, `nohup`, a bash tool) inherits SIGINT
# ignored, and Python keeps it ignored, as Unix tools do. The signal test is about the Ctrl-C of a terminal, which
# reaches a foreground process whose SIGINT is not ignored, so its child restores Python's handler first.
CLI = [sys.executable, "-c", "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler)\n"
       "from agents.cli import main; sys.exit(main())"]


@pytest.mark.slow
def test_a_second_bench_on_the_same_folder_says_who_holds_it(tmp_path, capsys):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom agents.benchmark.lock import bench_lock\n"
         "with bench_lock(sys.argv[1]):\n    print('locked', flush=True)\n    time.sleep(120)\n", str(tmp_path)],
        cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        argv = ["bench", "optimisers", "--agents", "random", "--strategies", "3", "--seeds", "1", "--budget", "2", "--workers", "1",
                "--out", str(tmp_path), "--no-progress"]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"exo-gym bench: error: another exo-gym bench is using {tmp_path} (pid {holder.pid})" in err
        assert not (tmp_path / DB_NAME).exists()  # the second invocation touched nothing
    finally:
        holder.kill()
        holder.wait(10)
        holder.stdout.close()


def _rows(out: Path) -> int:
    try:
        with Store(out, create=False, read_only=True) as s:
            return len(s.trials(with_info=False))
    except (FileNotFoundError, StoreError, sqlite3.Error):
        return 0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_workers_at_once_and_marks_the_run_interrupted(tmp_path, sig):
    out = tmp_path / "out"
    # one cell of 2000 trials of 6 steps (about a minute of work) in a worker process (--workers 2 for one
    # cell: one local worker), so a worker left running is caught
    cmd = [*CLI, "bench", "optimisers", "--agents", "random", "--strategies", "3", "--seeds", "1", "--budget", "2000",
           "--workers", "2", "--env-kwargs", json.dumps({"trial": {"n_steps": 6, "stability": False}}), "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        hang_guard = time.monotonic() + 1800  # only a hang fails: a loaded machine's workers start slowly
        while _rows(out) < 3:
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < hang_guard, "the invocation wrote no 3 rows in 30 minutes"
            time.sleep(0.1)
        workers = psutil.Process(proc.pid).children(recursive=True)
        assert workers
        t0 = time.monotonic()
        proc.send_signal(sig)  # the main process only, as `kill -INT pid` does
        status = proc.wait(1800)  # a hang guard: a loaded machine is slow, not wrong
        assert status == 130, f"exit status {status} after {sig.name}, not 130: {proc.stderr.read()}"
        _, alive = psutil.wait_procs(workers, timeout=max(0.1, 120 - (time.monotonic() - t0)))
        assert not alive, f"workers still running 120 s after {sig.name}: {alive}"
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    assert "Traceback" not in err and "interrupted; run the same command again to resume" in err, err
    with Store(out, create=False, read_only=True) as s:
        invocations, cells, rows = s.invocations(), s.cells(), s.trials(with_info=False)
    raw = sqlite3.connect(out / DB_NAME).execute("SELECT status FROM invocations").fetchall()
    assert [r["status"] for r in invocations] == ["interrupted"] and raw == [("interrupted",)]
    assert [c["status"] for c in cells] == ["interrupted"]
    assert [r["idx"] for r in rows] == list(range(len(rows))) and 3 <= len(rows) < 2000  # a gap-free prefix
    assert main(["report", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "| interrupted |" in md and "Runs by status: interrupted 1" in md


@pytest.mark.slow
def test_a_run_whose_process_died_reads_as_interrupted_and_the_next_bench_marks_it(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait(30)
    with Store(tmp_path) as store:
        live = store.start_invocation(command="alive", preset=None, config={}, versions={}, env_spec={}, git_commit=None,
                               host=socket.gethostname(), python="3")
        gone = store.start_invocation(command="killed", preset=None, config={}, versions={}, env_spec={}, git_commit=None,
                               host=socket.gethostname(), python="3")
        with store.transaction() as conn:
            conn.execute("UPDATE invocations SET pid = ? WHERE invocation_id = ?", (dead.pid, gone))
        assert {r["invocation_id"]: r["status"] for r in store.invocations()} == {live: "running", gone: "interrupted"}
        # an invocation holds the folder's lock, so every other 'running' invocation it finds is a dead one
        assert store.mark_stale_invocations() == 2
        raw = dict(store.conn.execute("SELECT invocation_id, status FROM invocations"))
    assert raw == {live: "interrupted", gone: "interrupted"}


def test_sigterm_stops_a_bench_as_ctrl_c_does_and_says_how_to_resume(capsys):
    """Every track runs through the bench command's guard: SIGTERM becomes KeyboardInterrupt (exit 130)."""
    import os

    from agents.cli.bench import _guarded

    assert _guarded(lambda: 7) == 7
    with pytest.raises(KeyboardInterrupt):
        _guarded(lambda: os.kill(os.getpid(), signal.SIGTERM))
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored
    assert "interrupted; run the same command again to resume" in capsys.readouterr().err


@pytest.mark.slow
def test_the_fallback_orphan_watch_sends_the_worker_sigterm():
    """Where prctl(PR_SET_PDEATHSIG) is missing, a thread polls the parent; a parent that is not ours (orphaned)
    makes the process end by SIGTERM, its default action (the SIGKILL resume test covers the Linux path)."""
    code = ("import signal; signal.signal(signal.SIGTERM, signal.SIG_DFL)\n"
            "from agents.benchmark.worker import _poll_parent\n_poll_parent(-1, 0.01)\nprint('survived')")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          check=False)
    assert proc.returncode == -signal.SIGTERM and "survived" not in proc.stdout, proc.stderr
