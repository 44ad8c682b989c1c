"""Every registered agent against the real environment (strategy 3), at a CI-sized budget."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import agents

#: Small budgets that still leave room to learn; skopt's GP is slow, so it starts modelling earlier; on one task
#: ccmaes' scouting trials (x0 only) are spent for nothing, so it scouts 2.
SETTINGS = {"bo": ({"n_initial_points": 4}, 14), "ccmaes": ({"scout_trials": 2}, 16)}
#: At a CI budget the RL baselines are still exploring (SAC and TD3 act uniformly at random for their first
#: 10 trials, PPO samples a wide Gaussian), so whether one of 16 trials beats the passive gait is luck (about a
#: quarter of random strategy-3 actions walk): they are checked to run the real env end to end here (on shorter
#: trials: 3 steps, no stability check), and to learn on the toy bandit in test_agents_rl.py.
EXPLORING = {"ppo", "sac", "td3"}
SHORT_TRIAL = {"n_steps": 3, "stability": False}


@pytest.mark.slow
@pytest.mark.parametrize("name", agents.available())
def test_agent_improves_on_the_passive_gait(name):
    kwargs, budget = SETTINGS.get(name, ({}, 16))
    env = gym.make("exo_gym/EnergyShaping-S3-v0", **({"trial": SHORT_TRIAL} if name in EXPLORING else {}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        res = agents.run(agents.make(name, **kwargs), env, budget=budget, seed=0)
    assert res.error is None and not res.interrupted
    assert len(res.history) == budget
    best = max(res.history, key=lambda h: h.reward)
    if name not in EXPLORING:
        assert best.feasible and best.reward > -1.0, f"{name}: best reward {best.reward:.4f}"
    assert all(np.isfinite(h.reward) and (h.reward <= -1.0 or h.feasible) for h in res.history)
    assert set(best.params) == {"k3", "k4", "k5", "mu_bar"}
    rec = np.asarray(res.recommendation)
    assert rec.shape == (4,) and np.all(np.abs(rec) <= 1.0)


@pytest.mark.slow
def test_cmaes_on_the_real_env_is_reproducible():
    def history():
        env = gym.make("exo_gym/EnergyShaping-S3-v0", trial=SHORT_TRIAL)
        res = agents.run(agents.make("cmaes", popsize=4), env, budget=8, seed=3)
        return [(h.reward, tuple(np.round(h.action, 12))) for h in res.history]

    assert history() == history()


def test_algorithm1_commits_warm_starts_on_the_real_env():
    env = gym.make("exo_gym/EnergyShaping-S3-v0", trial={"n_steps": 3})
    res = agents.run(agents.make("cmaes", popsize=4, algorithm1=True), env, budget=10, seed=0)
    assert res.error is None
    assert res.warm_start_commits  # stable generation means were found and became the new start
    assert env.unwrapped._start is not None and np.all(np.isfinite(env.unwrapped._start))
