"""ppo, sac, td3 (stable-baselines3) driven by ask/tell."""

from __future__ import annotations

import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import agents
from tests.toy_env import TOY_ID

# installed, not imported: importing stable_baselines3 at collection would cost every test process its import
pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None,
    reason="stable_baselines3 is not installed",
)


@pytest.mark.slow
def test_ppo_updates_after_each_rollout_and_moves_the_policy():
    agent = agents.make("ppo", hyperparams={"n_steps": 8, "batch_size": 4, "n_epochs": 2})
    env = gym.make(TOY_ID)
    res = agents.run(agent, env, budget=16, seed=0, on_error="raise")
    assert res.completed and agent.model._n_updates == 2 * 2  # 2 rollouts x n_epochs
    assert agent.model.num_timesteps == 16
    np.testing.assert_array_equal(agent.recommend(), res.recommendation)


@pytest.mark.parametrize("name", ["sac", "td3"])
def test_off_policy_buffer_holds_every_trial_and_learning_starts(name):
    agent = agents.make(name, hyperparams={"learning_starts": 5})
    res = agents.run(agent, gym.make(TOY_ID), budget=12, seed=0, on_error="raise")
    buf = agent.model.replay_buffer
    assert buf.size() == 12
    np.testing.assert_allclose(buf.rewards[:12, 0], res.rewards.astype(np.float32))
    np.testing.assert_allclose(buf.actions[:12, 0], res.actions, atol=1e-6)
    assert buf.dones[:12].all()
    assert agent.model._n_updates > 0


@pytest.mark.slow
def test_policy_learns_the_bandit():
    """SAC's deterministic action for the task improves on passive after a modest budget."""
    env = gym.make(TOY_ID)
    agent = agents.make("sac", hyperparams={"gradient_steps": 4})
    res = agents.run(agent, env, budget=80, seed=0, on_error="raise")
    reward, _ = env.unwrapped.evaluate_params(env.unwrapped.action_to_params(res.recommendation))
    assert reward > -0.9


def test_vector_env_batches():
    envs = gym.make_vec(TOY_ID, num_envs=4, vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP})
    res = agents.run(agents.make("ppo"), envs, budget=24, seed=0, on_error="raise")
    assert res.completed and [e.batch for e in res.history][:8] == [0] * 4 + [1] * 4


def test_hyperparams_the_agent_owns_are_rejected():
    with pytest.raises(ValueError, match="set by the agent"):
        agents.make("ppo", hyperparams={"seed": 1})
    with pytest.raises(ValueError, match="action_noise_sigma"):
        agents.make("td3", hyperparams={"action_noise": None})
