"""cmaes: pycma ask/tell, bounds, infeasible scores, Algorithm 1."""

from __future__ import annotations

import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import agents
from tests.toy_env import TOY_ID, ToyEnv

# installed, not imported: importing cma at collection would cost every test process its import
pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("cma") is None,
    reason="cma is not installed",
)


def test_actions_in_bounds_and_population_batches():
    res = agents.run(agents.make("cmaes", popsize=5, sigma0=2.0), gym.make(TOY_ID), budget=20, seed=0)
    assert np.all(np.abs(res.actions) <= 1)
    assert [e.batch for e in res.history] == [b for b in range(4) for _ in range(5)]


def test_converges_on_the_toy():
    env = gym.make(TOY_ID)
    res = agents.run(agents.make("cmaes", popsize=8), env, budget=120, seed=1)
    reward, _ = env.unwrapped.evaluate_params(env.unwrapped.action_to_params(res.recommendation))
    assert reward > -0.66  # optimum -0.64
    np.testing.assert_allclose(res.recommendation, env.unwrapped.target, atol=0.08)


def test_all_infeasible_population_is_not_flat():
    agent = agents.make("cmaes", popsize=4, seed=0)
    agent.setup(gym.spaces.Box(-1, 1, (3,), np.float32))
    xs = agent.ask(4)
    agent.tell(xs, [-2.0] * 4, [{"feasible": False}] * 4)  # a flat penalty from the env
    assert not agent.es.stop().get("tolflatfitness")
    assert len(set(agent.es.fit.fit)) == 4


def test_ask_beyond_the_generation_is_an_error():
    agent = agents.make("cmaes", popsize=4, seed=0)
    agent.setup(gym.spaces.Box(-1, 1, (3,), np.float32))
    agent.ask(3)
    with pytest.raises(ValueError, match="only 1 actions of this CMA-ES generation remain"):
        agent.ask(2)


def test_bad_options():
    with pytest.raises(ValueError, match="popsize"):
        agents.make("cmaes", popsize=1)
    with pytest.raises(ValueError, match="sigma0"):
        agents.make("cmaes", sigma0=0)
    with pytest.raises(ValueError, match="set by the agent"):
        agents.make("cmaes", options={"bounds": [0, 1]})
    envs = gym.make_vec(TOY_ID, num_envs=2, vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP})
    with pytest.raises(ValueError, match="multiple of the batch size"):
        agents.run(agents.make("cmaes", popsize=5), envs, budget=4, on_error="raise")


def test_global_numpy_random_is_left_alone():
    np.random.seed(123)
    expected = np.random.rand()
    np.random.seed(123)
    agents.run(agents.make("cmaes", popsize=4), gym.make(TOY_ID), budget=8, seed=0)
    assert np.random.rand() == expected


def test_algorithm1_accepts_only_stable_means_and_commits_their_gait():
    env = ToyEnv(warm_start=False)
    # a non-convex stable set: an unstable slab between the start (0) and the optimum (a[1] = -0.3), so
    # the mean of stable candidates on both sides of it can be unstable
    env.unstable = lambda a: bool(abs(a[1] + 0.15) < 0.1)
    agent = agents.make("cmaes", popsize=6, sigma0=0.3, algorithm1=True)
    res = agents.run(agent, env, budget=70, seed=5)
    assert res.completed
    # a generation of 6 then its mean, asked alone
    assert [e.batch for e in res.history[:7]] == [0] * 6 + [1]
    means = [e for e in res.history if e.batch % 2 == 1]
    assert len(means) == agent.n_generations + agent.n_repeats
    assert agent.n_repeats > 0, "means pushed across the edge should be rejected"
    # every feasible mean, and only those, became the warm start, right after its trial
    assert list(res.warm_start_commits) == [e.index for e in means if e.feasible]
    assert len(env.commits) == len(agent.accepted_means) == agent.n_generations
    np.testing.assert_allclose(env.commits[-1], agent.accepted_means[-1], atol=1e-6)
    assert not any(env.unstable(m) for m in agent.accepted_means)


def test_algorithm1_restores_the_distribution_on_an_unstable_mean():
    agent = agents.make("cmaes", popsize=4, algorithm1=True, seed=0)
    agent.setup(gym.spaces.Box(-1, 1, (2,), np.float32))
    mean0, sigma0 = agent.es.mean.copy(), agent.es.sigma
    xs = agent.ask(4)
    agent.tell(xs, [-1.0, -0.9, -0.8, -0.7])
    assert agent.batch_size == 1
    (m,) = agent.ask(1)
    agent.tell([m], [-3.0], [{"feasible": False}])
    np.testing.assert_array_equal(agent.es.mean, mean0)
    assert agent.es.sigma == sigma0 and agent.n_repeats == 1 and agent.n_generations == 0
    assert not agent.warm_start_commit
    xs2 = agent.ask(4)
    assert not np.allclose(xs, xs2)  # the generation is sampled anew


def test_algorithm1_needs_a_single_env():
    envs = gym.make_vec(TOY_ID, num_envs=2, vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP})
    with pytest.warns(agents.AgentRunWarning):
        res = agents.run(agents.make("cmaes", algorithm1=True), envs, budget=4)
    assert res.error.stage == "setup" and "single env" in res.error.message
