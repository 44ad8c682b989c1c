"""Human-in-the-loop agents: adaptive-cmaes's per-candidate evaluation times and its extension rule, on
the toy env and the real env; the noise term of bo's GP."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import agents
import exo_gym  # noqa: F401
from exo_gym.measurement import MeasurementModel
from tests.toy_env import TOY_ID, ToyEnv


class TimedToy(ToyEnv):
    """The toy with an evaluation time per trial: noise std 0.2 / sqrt(seconds / 10), reported in info."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.times: list[float] = []
        self._next = 10.0

    measurement = MeasurementModel(kind="torque")  # a timed measurement: agents.run passes the agent's times only to those

    def set_evaluation_time(self, seconds: float) -> None:
        self._next = float(seconds)

    def step(self, action):
        obs, reward, term, trunc, info = super().step(action)
        std = 0.2 / math.sqrt(self._next / 10.0)
        self.times.append(self._next)
        info = dict(info, measurement_std=std)
        return obs, float(reward + std * self.np_random.standard_normal()), term, trunc, info


def test_extends_promising_candidates_with_the_longer_time():
    env = TimedToy()
    res = agents.run(agents.make("adaptive-cmaes", popsize=6, base_time=10.0, extend_time=40.0), env,
                     budget=60, seed=3, on_error="raise")
    assert res.completed and set(env.times) == {10.0, 40.0}
    first_gen_threshold = -1.0
    for k, t in enumerate(env.times):
        if t == 40.0:  # an extension repeats the candidate just measured, which beat the threshold
            np.testing.assert_array_equal(res.actions[k], res.actions[k - 1])
            assert env.times[k - 1] == 10.0 and res.history[k - 1].feasible
    # in the first generation (6 candidates) exactly those better than passive were extended
    k, done = 0, 0
    while done < 6:
        extended = k + 1 < len(env.times) and env.times[k + 1] == 40.0
        assert extended == (res.history[k].feasible and res.rewards[k] > first_gen_threshold)
        k, done = k + (2 if extended else 1), done + 1
    agent = agents.make("adaptive-cmaes", popsize=6, base_time=10.0, extend_time=40.0)
    agents.run(agent, TimedToy(), budget=60, seed=3)
    assert 0 < agent.n_extended < 60


def test_final_estimate_is_the_inverse_variance_mean():
    from agents.adaptive import _combine

    assert _combine(-0.8, 0.2, -0.6, 0.1) == pytest.approx((-0.8 / 0.04 - 0.6 / 0.01) / (1 / 0.04 + 1 / 0.01))
    assert _combine(-0.8, 0.0, -0.6, 0.0) == pytest.approx(-0.7)


def test_without_a_time_hook_the_agent_still_runs():
    res = agents.run(agents.make("adaptive-cmaes", popsize=6), gym.make(TOY_ID), budget=24, seed=0, on_error="raise")
    assert res.completed and res.best.reward > -1.0


@pytest.mark.slow
def test_on_the_real_env_the_times_reach_the_measurement():
    env = gym.make("exo_gym/EnergyShaping-S3-v0", measurement="metabolic", evaluation_time=60.0,
                   trial={"n_steps": 4, "stability": False})
    res = agents.run(agents.make("adaptive-cmaes", popsize=4, base_time=30.0, extend_time=90.0), env, budget=10,
                     seed=0, on_error="raise")
    times = [e.info["experiment_time"] for e in res.history]
    assert set(times) <= {30.0, 90.0} and times[0] == 30.0
    assert res.history[-1].info["participant_exposure"] == pytest.approx(sum(times))


@pytest.mark.parametrize("kwargs", [{"base_time": 0.0}, {"extend_time": float("inf")}, {"algorithm1": True}])
def test_bad_options(kwargs):
    with pytest.raises(ValueError):
        agents.make("adaptive-cmaes", **kwargs)


@pytest.mark.slow
def test_bo_gp_has_a_fitted_noise_term():
    # skopt's Optimizer("GP") builds GaussianProcessRegressor(noise="gaussian"): a fitted WhiteKernel
    agent = agents.make("bo", n_initial_points=5, acq_func="EI", acq_optimizer="sampling", reward_floor=None)
    env = gym.make(TOY_ID, noise=0.2)
    agents.run(agent, env, budget=12, seed=0, on_error="raise")
    gp = agent.optimizer.models[-1]
    assert gp.noise == "gaussian" and gp.noise_ is not None and gp.noise_ > 0
