"""Agents' options go through the shared checks (:mod:`exo_gym.validation`): a wrong kind is a
TypeError and a wrong value a ValueError, each naming the option; the ``x0`` start point of the BO agents."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents
from agents.common.start_point import initial_point, x0_option
from tests.toy_env import TOY_ID

#: (agent, option, a value of the wrong kind, a value out of range)
OPTIONS = [
    ("random", "batch_size", 2.0, 0),
    ("random", "seed", "1", -1),
    ("random", "budget", True, 0),
    ("cmaes", "popsize", 8.0, 1),
    ("cmaes", "sigma0", "0.3", 0.0),
    ("cmaes", "max_repeats", True, -1),
    ("cmaes", "infeasible_slope", None, -1e-3),
    ("adaptive-cmaes", "base_time", "60", 0.0),
    ("adaptive-cmaes", "extend_time", [120.0], float("inf")),
    ("bo", "n_initial_points", 5.0, 0),
    ("bo", "batch_size", np.bool_(True), 0),
    ("bo", "reward_floor", "-1.5", float("nan")),
    ("bo-optuna", "n_startup_trials", 6.0, 0),
    ("bo-optuna", "batch_size", "2", 0),
    ("cbo", "n_initial_points", 1.5, 0),
    ("cbo", "raw_samples", None, 0),
    ("cbo", "beta", "0.5", -0.1),
    ("cbo", "reward_floor", 1j, float("-inf")),
    ("cbo", "refit_growth", "0.2", -0.5),
    ("cbo", "update_every", 2.5, 0),
    ("ccmaes", "popsize", 6.0, 1),
    ("ccmaes", "sigma0", "0.3", -0.3),
    ("ccmaes", "scout_trials", 2.5, 0),
    ("ccmaes", "n_components", True, -1),
    ("td3", "action_noise_sigma", "0.2", -0.1),
]


def _make(name: str, **kwargs):
    try:
        return agents.make(name, **kwargs)
    except agents.MissingDependencyError as exc:
        pytest.skip(str(exc))


@pytest.mark.parametrize("name, option, wrong_kind, out_of_range", OPTIONS)
def test_bad_option_names_it(name, option, wrong_kind, out_of_range):
    with pytest.raises(TypeError, match=f"^{option}"):
        _make(name, **{option: wrong_kind})
    with pytest.raises(ValueError, match=f"^{option}"):
        _make(name, **{option: out_of_range})


def test_good_options_are_kept_as_plain_numbers():
    agent = _make("cmaes", popsize=np.int64(6), sigma0=np.float32(0.25), max_repeats=0)
    assert agent.options["popsize"] == 6 and type(agent.options["popsize"]) is int
    assert agent.sigma0 == 0.25 and type(agent.sigma0) is float and agent.max_repeats == 0


def test_run_budget_is_checked():
    env = gym.make(TOY_ID)
    with pytest.raises(TypeError, match="^budget must be an integer"):
        agents.run(agents.make("random"), env, budget=3.0)
    with pytest.raises(ValueError, match="^budget must be an integer >= 1"):
        agents.run(agents.make("random"), env, budget=0)


def test_x0_option():
    assert x0_option(None) is True and x0_option(True) is True and x0_option(False) is False
    out = x0_option([0, np.float32(0.5)])
    assert out.dtype == np.float64 and out.tolist() == [0.0, 0.5]
    with pytest.raises(TypeError, match="^x0"):
        x0_option("centre")
    with pytest.raises(ValueError, match="^x0 must be finite"):
        x0_option([0.0, np.nan])


def test_initial_point():
    low, high = np.array([-1.0, 0.0]), np.array([1.0, 2.0])
    assert initial_point(False, low, high) is None
    np.testing.assert_array_equal(initial_point(True, low, high), [0.0, 1.0])
    x0 = np.array([0.5, 2.0])
    start = initial_point(x0, low, high)
    np.testing.assert_array_equal(start, x0)
    assert start is not x0
    for bad in (np.array([0.5, 2.1]), np.array([-1.5, 1.0]), np.array([0.0, 1.0, 0.0])):
        with pytest.raises(ValueError, match="x0 must be a \\(2,\\) point inside the action box"):
            initial_point(bad, low, high)
