"""Every registered agent (parametrised over ``agents.available()``, as Nevergrad's registry tests):
reproducible with a seed, and better than the passive gait (-1) within a small budget."""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pytest

import agents
from tests.toy_env import TOY_ID

#: Small, fast settings per agent: (make kwargs, budget). Unknown (third-party) agents get defaults.
FAST = {
    "random": ({}, 30),
    "cmaes": ({"popsize": 6}, 36),
    "adaptive-cmaes": ({"popsize": 6}, 36),
    "bo": ({"n_initial_points": 5, "acq_func": "EI", "acq_optimizer": "sampling",
            "options": {"acq_optimizer_kwargs": {"n_points": 300}},
            "reward_floor": None}, 14),  # the toy's feasible rewards reach -5: no floor
    "bo-optuna": ({"n_startup_trials": 6}, 16),
    "cbo": ({"n_initial_points": 6, "reward_floor": -10.0, "beta": 0.5}, 20),
    "ccmaes": ({"popsize": 6, "scout_trials": 2}, 38),
    "ppo": ({}, 48),
    "sac": ({}, 40),
    "td3": ({}, 40),
}
#: Agents whose two seeded runs take more than ~2 s: marked slow (``pytest -m "not slow"`` leaves them out).
SLOW = {"bo", "bo-optuna", "cbo", "ppo", "sac", "td3"}
NAMES = [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in agents.available()]


@functools.cache
def runs(name: str) -> tuple[agents.RunResult, agents.RunResult]:
    kwargs, budget = FAST.get(name, ({}, 20))
    out = []
    for _ in range(2):
        try:
            agent = agents.make(name, **kwargs)
        except agents.MissingDependencyError as exc:
            pytest.skip(str(exc))
        out.append(agents.run(agent, gym.make(TOY_ID, noise=0.01), budget=budget, seed=7, on_error="raise"))
    return out[0], out[1]


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_history(name):
    a, b = runs(name)
    assert a.completed and b.completed
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    np.testing.assert_array_equal(a.feasible, b.feasible)
    np.testing.assert_array_equal(a.recommendation, b.recommendation)


@pytest.mark.parametrize("name", NAMES)
def test_improves_on_passive(name):
    a, _ = runs(name)
    assert a.best is not None and a.best.reward > -0.95, (name, a.best and a.best.reward)
    assert a.recommendation.shape == (4,) and np.all(np.abs(a.recommendation) <= 1)


@pytest.mark.parametrize("name", NAMES)
def test_other_seed_other_history(name):
    kwargs, budget = FAST.get(name, ({}, 20))
    a, _ = runs(name)
    c = agents.run(agents.make(name, **kwargs), gym.make(TOY_ID, noise=0.01), budget=min(budget, 6), seed=8)
    assert not np.array_equal(a.actions[: c.n_trials], c.actions)


@pytest.mark.parametrize("name", NAMES)
def test_provenance(name):
    a, _ = runs(name)
    assert a.agent["agent"] == name and a.agent["agent_version"] and a.agent["seed"] == 7
    assert a.agent["library_version"] is not None
