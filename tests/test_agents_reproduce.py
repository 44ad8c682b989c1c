"""Every registered agent reproduces its run exactly in another process (issue 24, item 1).

Two fresh interpreters run the same tiny seeded run of every agent: the second with other BLAS/OpenMP
thread settings and another hash seed, as a benchmark worker on another machine slot would. Their
actions, rewards and recommendations must be bit-identical. Contextual agents (``agent.contextual``)
train on two toy tasks drawn at random (``TaskSetEnv(mode="sample")``), so their context path runs too;
the budgets are just large enough that every agent's model is fitted or trained at least once.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import agents

ROOT = Path(__file__).resolve().parents[1]

#: (make kwargs, budget) per agent: each learns at least once (a GP fit, a generation, an SB3 train()).
TINY = {
    "random": ({}, 6),
    "cmaes": ({"popsize": 4}, 8),
    "adaptive-cmaes": ({"popsize": 4}, 8),
    "bo": ({"n_initial_points": 4, "acq_optimizer": "sampling"}, 7),
    "bo-optuna": ({"n_startup_trials": 4}, 7),
    "cbo": ({"n_initial_points": 4, "reward_floor": -10.0}, 7),
    "ccmaes": ({"popsize": 4, "scout_trials": 4}, 10),
    "ppo": ({"hyperparams": {"n_steps": 4, "batch_size": 4, "n_epochs": 2}}, 8),
    "sac": ({"hyperparams": {"learning_starts": 4}}, 8),
    "td3": ({"hyperparams": {"learning_starts": 4}}, 8),
}

_SCRIPT = r"""
import json, sys, warnings
import gymnasium as gym
import numpy as np
import agents
from agents.benchmark.transfer_tasks import TaskSetEnv, TaskSpec
from tests.toy_env import TOY_ID, ToyEnv

warnings.simplefilter("ignore")
settings = json.loads(sys.argv[1])
out = {}
for name, (kwargs, budget) in settings.items():
    try:
        agent = agents.make(name, **kwargs)
    except agents.MissingDependencyError as exc:
        out[name] = {"skip": str(exc)}
        continue
    if agent.contextual:
        tasks = [TaskSpec("lo", {"task": 0.0, "noise": 0.01}), TaskSpec("hi", {"task": 1.0, "noise": 0.01})]
        env = TaskSetEnv(tasks, "sample", env_id=TOY_ID)
    else:
        env = gym.make(TOY_ID, noise=0.01)
    res = agents.run(agent, env, budget=budget, seed=11, on_error="raise")
    rec = [agent.recommend(ToyEnv(task=v)._obs()) for v in (0.0, 0.5)] if agent.contextual else [res.recommendation]
    out[name] = {"actions": [[float(x).hex() for x in a] for a in res.actions],
                 "rewards": [float(r).hex() for r in res.rewards],
                 "recommend": [[float(x).hex() for x in a] for a in rec]}
print(json.dumps(out))
"""


def _run(extra_env: dict[str, str]) -> dict:
    settings = {n: TINY.get(n, ({}, 8)) for n in agents.available()}
    env = {**os.environ, "PYTHONPATH": str(ROOT), **extra_env}
    proc = subprocess.run([sys.executable, "-c", _SCRIPT, json.dumps(settings)], check=False, cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@functools.cache
def two_processes() -> tuple[dict, dict]:
    first = _run({"PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
    second = _run({"PYTHONHASHSEED": "12345", "OMP_NUM_THREADS": "2", "OPENBLAS_NUM_THREADS": "2",
                   "MKL_NUM_THREADS": "2"})
    return first, second


@pytest.mark.slow
@pytest.mark.parametrize("name", agents.available())
def test_same_seed_same_run_in_another_process(name):
    first, second = two_processes()
    if "skip" in first[name]:
        pytest.skip(first[name]["skip"])
    assert len(first[name]["rewards"]) == TINY.get(name, ({}, 8))[1]
    assert first[name] == second[name]
