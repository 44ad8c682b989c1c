"""Every track stores the same trials in any process, with any worker count, on any back-end (issue 24, item 1).

A small unit of each track, on the real env (two steps per trial, no stability check), run by the command
line (``exo-gym bench``) twice in fresh processes, side by side: with ``--workers 1`` (in the bench's own
process) and on another back-end with another hash seed and other BLAS/OpenMP thread counts (three busy
processes on a 2-core machine). A difference of process, hash seed, thread count, worker count, back-end or
load would show as a mismatch. Every stored trial's result columns (action, parameters, reward, cost,
feasibility, metabolic figures, the whole info; not its timings) and every unit's status, result and
provenance must be identical.

* optimisers, against a Dask ``LocalCluster`` (``--scheduler``; 2 worker processes): every registered agent,
  with settings under which each learns at least once (a GP fit, a CMA-ES generation, an SB3 ``train()``);
* hil, against 2 local worker processes: ``cmaes``, ``bo`` and ``adaptive-cmaes`` against the noisy metabolic
  measurement, with the reference run;
* transfer, against 2 local worker processes: the per-task optima, the three one-set criteria, every
  contextual agent (``ccmaes`` included), the matrix, the held-out walks and the adaptation runs of both
  adaptation agents.

Each back-end runs every agent of one track here; the executor is one for all tracks, and
``test_benchmark_dask.py`` / ``test_transfer_dask.py`` run the other tracks on Dask against an in-process run.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

import agents

from .conftest import DASK_WORKER_ENV

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-c", "import sys; from agents.cli import main; sys.exit(main())"]
FAST_ENV = {"trial": {"n_steps": 2, "stability": False}}
#: The trials columns that measure the run (its timings and invocation), not its result.
TIMING = {"eval_time", "agent_time", "wall_clock", "invocation_id"}

#: Per agent: make kwargs under which it learns within :data:`BUDGET` trials.
OPTIMISER_KWARGS = {
    "random": {},
    "cmaes": {"popsize": 4},
    "adaptive-cmaes": {"popsize": 4},
    "bo": {"n_initial_points": 4, "acq_optimizer": "sampling"},
    "bo-optuna": {"n_startup_trials": 4},
    "cbo": {"n_initial_points": 4},
    "ccmaes": {"popsize": 4, "scout_trials": 2},
    "ppo": {"hyperparams": {"n_steps": 4, "batch_size": 4, "n_epochs": 1}},
    "sac": {"hyperparams": {"learning_starts": 4}},
    "td3": {"hyperparams": {"learning_starts": 4}},
}
BUDGET = 7

#: Contextual agents in the transfer track learn from ``budget x n_train`` = 3 x 3 trials.
CONTEXT_KWARGS = {
    "ppo": {"hyperparams": {"n_steps": 3, "batch_size": 3, "n_epochs": 1}},
    "sac": {"hyperparams": {"learning_starts": 3}},
    "td3": {"hyperparams": {"learning_starts": 3}},
    "cbo": {"n_initial_points": 3},
    "ccmaes": {"popsize": 4},
}


def _contextual() -> list[str]:
    from agents.common.registry import factory

    return [a for a in agents.available() if getattr(factory(a), "contextual", False)]


def track_args(track: str) -> list[str]:
    """The ``exo-gym bench TRACK`` flags of the track's small unit."""
    env = ["--env-kwargs", json.dumps(FAST_ENV), "--strategies", "3", "--seeds", "1"]
    if track == "optimisers":
        names = agents.available()
        kwargs = {n: OPTIMISER_KWARGS[n] for n in names if OPTIMISER_KWARGS.get(n)}
        return ["optimisers", *env, "--agents", ",".join(names), "--budget", str(BUDGET),
                "--agent-kwargs", json.dumps(kwargs)]
    if track == "hil":
        return ["hil", *env, "--agents", "cmaes,bo,adaptive-cmaes", "--measurement", "metabolic",
                "--evaluation-times", "10", "--minutes", "1.2", "--reference-budget", "4",
                "--agent-kwargs", json.dumps({"cmaes": {"popsize": 4}, "adaptive-cmaes": {"popsize": 4},
                                              "bo": {"n_initial_points": 4, "acq_optimizer": "sampling"}})]
    names = _contextual()
    # --oracle-budget too: the default preset (full) keeps its own 80-trial oracles when only --budget is given
    return ["transfer", *env, "--suite", "today-slopes", "--budget", "3", "--oracle-budget", "3", "--adapt-budget", "2",
            "--agents", ",".join(names), "--agent-kwargs", json.dumps({n: CONTEXT_KWARGS.get(n, {}) for n in names})]


def start(track: str, out: Path, *backend: str, **env: str) -> subprocess.Popen:
    """``exo-gym bench`` of the track's small unit into ``out``, in a fresh process."""
    cmd = [*CLI, "bench", *track_args(track), "--no-progress", "--out", str(out), *backend]
    return subprocess.Popen(cmd, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT), **env},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen) -> None:
    out, err = proc.communicate(timeout=1800)
    assert proc.returncode == 0, (out + err)[-4000:]


def stored(out: Path) -> dict:
    """Every trial's result columns by (unit key, idx); every unit's status, error, spec, result and provenance."""
    conn = sqlite3.connect(out / "results.sqlite")
    try:
        trials = {}
        cursor = conn.execute("SELECT u.key AS unit, t.* FROM trials t JOIN units u USING (unit_id)")
        columns = [d[0] for d in cursor.description]
        for row in cursor:
            values = {k: v for k, v in zip(columns, row) if k not in TIMING | {"unit_id"}}
            trials[(values.pop("unit"), values.pop("idx"))] = values
        units = {}
        for key, *values in conn.execute("SELECT key, status, error, spec, result, provenance FROM units"):
            units[key] = tuple(values)
    finally:
        conn.close()
    return {"trials": trials, "units": units}


def compare(got: dict, expected: dict, label: str) -> None:
    assert got["units"].keys() == expected["units"].keys(), label
    for key, value in expected["units"].items():
        assert got["units"][key] == value, f"{label}: unit {key}"
    assert got["trials"].keys() == expected["trials"].keys(), label
    for key, value in expected["trials"].items():
        assert got["trials"][key] == value, f"{label}: trial {key}"


#: The second back-end of each track.
SECOND = {"optimisers": "dask", "hil": "local", "transfer": "local"}
#: The second run's process settings: another hash seed and other thread counts than the first's.
OTHER_PROCESS = {"PYTHONHASHSEED": "12345", **DASK_WORKER_ENV}


@pytest.mark.slow
@pytest.mark.parametrize("track", ["optimisers", "hil", "transfer"])
def test_every_agent_of_the_track_stores_the_same_trials_anywhere(track, tmp_path, request):
    if SECOND[track] == "dask":
        import distributed

        cluster = request.getfixturevalue("dask_cluster")
        with distributed.Client(cluster) as client:
            seen = client.run(lambda: {k: os.environ.get(k) for k in OTHER_PROCESS})
        # the thread counts are the fixture's; the hash seed is the nanny's own (distributed fixes it for its workers)
        assert all({k: w[k] for k in DASK_WORKER_ENV} == DASK_WORKER_ENV and w["PYTHONHASHSEED"] != "0"
                   for w in seen.values()), seen
        backend, label = ("--scheduler", cluster.scheduler_address), "Dask, another hash seed and thread count"
    else:
        backend, label = ("--workers", "2"), "2 local workers, another hash seed and thread count"
    first = start(track, tmp_path / "w1", "--workers", "1", PYTHONHASHSEED="0", OMP_NUM_THREADS="1",
                  OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    second = start(track, tmp_path / "other", *backend, **OTHER_PROCESS)
    finish(first)
    finish(second)
    expected = stored(tmp_path / "w1")
    assert expected["trials"] and all(status == "done" for status, *_ in expected["units"].values())
    compare(stored(tmp_path / "other"), expected, label)
