"""Every registered agent reproduces its run exactly in another process (issue 24, item 1).

Two fresh interpreters run the same tiny seeded run of every agent: the second with other BLAS/OpenMP
thread settings and another hash seed, as a benchmark worker on another machine slot would. Their
actions, rewards and recommendations must be bit-identical. Contextual agents (``agent.contextual``)
train on two toy tasks drawn at random (``TaskSetEnv(mode="sample")``), so their context path runs too;
the budgets are just large enough that every agent's model is fitted or trained at least once. The toy
(tests/toy_env.py's bowl) sums in Python floats, so its rewards do not depend on the BLAS kernels: the
same script run with other kernels forced (``OPENBLAS_CORETYPE``, ``ATEN_CPU_CAPABILITY``) shows which
agents' own arithmetic depends on the CPU.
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
import json, math, sys, warnings
import gymnasium as gym
import numpy as np
import agents
from agents.benchmark.transfer_tasks import TaskSetEnv

warnings.simplefilter("ignore")


class ExactToy(gym.Env):
    # tests/toy_env.py's bowl with Python-float sums (numpy's dot would bring BLAS and its CPU kernels into
    # the env's rewards): reward -(1 + |a - t|^2 - |t|^2) times measurement noise, t = 0.3 (1, -1, ..) + 0.2 task
    metadata = {"render_modes": [], "autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, task=0.0, dim=4):
        task = {"lo": 0.0, "hi": 1.0}.get(task, task)  # TaskSetEnv passes its tasks' names
        self.action_space = gym.spaces.Box(-1.0, 1.0, (dim,), np.float32)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.task, self.target = task, [0.3 * (-1) ** i + 0.2 * task for i in range(dim)]

    def obs(self):
        return np.array([0.1, -0.2 + self.task, 0.15], np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.obs(), {}

    def step(self, action):
        a = [float(x) for x in np.asarray(action, dtype=np.float32)]
        j = 1.0 + math.fsum((x - t) ** 2 for x, t in zip(a, self.target)) - math.fsum(t * t for t in self.target)
        j *= 1.0 + 0.01 * float(self.np_random.standard_normal())
        feasible = a[0] <= 0.7
        info = {"feasible": feasible, "reason": "" if feasible else "unstable", "reduction": 1.0 - j if feasible else 0.0}
        return self.obs(), (-j if feasible else -1.5 - abs(a[0] - 0.7)), True, False, info


gym.register("exo_gym_test/ExactToy-v0", entry_point=ExactToy)
settings = json.loads(sys.argv[1])
out = {}
for name, (kwargs, budget) in settings.items():
    try:
        agent = agents.make(name, **kwargs)
    except agents.MissingDependencyError as exc:
        out[name] = {"skip": str(exc)}
        continue
    if agent.contextual:
        env = TaskSetEnv(["lo", "hi"], "sample", env_id="exo_gym_test/ExactToy-v0")
    else:
        env = gym.make("exo_gym_test/ExactToy-v0")
    res = agents.run(agent, env, budget=budget, seed=11, on_error="raise")
    rec = [agent.recommend(ExactToy(task=v).obs()) for v in (0.0, 0.5)] if agent.contextual else [res.recommendation]
    out[name] = {"actions": [[float(x).hex() for x in a] for a in res.actions],
                 "rewards": [float(r).hex() for r in res.rewards],
                 "recommend": [[float(x).hex() for x in a] for a in rec]}
print(json.dumps(out))
"""


def _start(extra_env: dict[str, str]) -> subprocess.Popen:
    settings = {n: TINY.get(n, ({}, 8)) for n in agents.available()}
    env = {**os.environ, "PYTHONPATH": str(ROOT), **extra_env}
    return subprocess.Popen([sys.executable, "-c", _SCRIPT, json.dumps(settings)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=1800)
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def run_in_subprocess(extra_env: dict[str, str]) -> dict:
    """The tiny runs of every agent in a fresh interpreter with ``extra_env``: name -> hex floats."""
    return _result(_start(extra_env))


@functools.cache
def two_processes() -> tuple[dict, dict]:
    """The two interpreters run side by side (the 2-core machine's both cores)."""
    first = _start({"PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                    "MKL_NUM_THREADS": "1"})
    second = _start({"PYTHONHASHSEED": "12345", "OMP_NUM_THREADS": "2", "OPENBLAS_NUM_THREADS": "2",
                     "MKL_NUM_THREADS": "2"})
    return _result(first), _result(second)


@pytest.mark.slow
@pytest.mark.parametrize("name", agents.available())
def test_same_seed_same_run_in_another_process(name):
    first, second = two_processes()
    if "skip" in first[name]:
        pytest.skip(first[name]["skip"])
    assert len(first[name]["rewards"]) == TINY.get(name, ({}, 8))[1]
    assert first[name] == second[name]
