"""The env's human-in-the-loop measurement: experiment time, measured vs true reward, per-trial evaluation
time, the participant's state across trials, and clear errors."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import exo_gym  # noqa: F401
from exo_gym.env import EnergyShapingEnv
from exo_gym.measurement import LogNormalCost

X = np.array([0.95, 0.9, 1.0, 0.95])  # a feasible strategy-3 point


def make(**kw):
    return gym.make("exo_gym/EnergyShaping-S3-v0", **kw)


def step(env, x=X, options=None):
    env.reset(options=options)
    return env.step(env.unwrapped.params_to_action(x))


def test_measurement_off_reports_walking_time_and_true_reward():
    env = make()
    env.reset(seed=0)
    _, reward, _, _, info = step(env)
    assert info["measurement"] == "none" and info["evaluation_time"] == 0.0
    assert info["experiment_time"] == pytest.approx(info["steps_completed"] * info["period"])
    assert 4.0 < info["experiment_time"] < 8.0  # 10 steps of about 0.55 s
    assert info["true_reward"] == reward and info["true_reduction"] == pytest.approx(info["reduction"])


@pytest.mark.parametrize("kind", ["metabolic", "torque"])
def test_measured_reward_beside_the_true_one(kind):
    env = make(measurement=kind, evaluation_time=60.0)
    env.reset(seed=0)
    _, reward, _, _, info = step(env)
    assert info["measurement"] == kind and info["experiment_time"] == 60.0 and info["evaluation_time"] == 60.0
    if kind == "torque":
        assert info["true_reward"] == pytest.approx(-info["cost"] / info["passive_cost"])
    else:
        assert info["true_reward"] == pytest.approx(-info["metabolic_cost"] / info["passive_metabolic_cost"])
    assert info["true_reduction"] == pytest.approx(1.0 + info["true_reward"])
    assert reward == pytest.approx(-info["measured_level"]) and reward != info["true_reward"]
    assert abs(reward - info["true_reward"]) < 6 * info["measurement_std"] + 0.5  # within the lag + noise
    assert info["participant_exposure"] == 60.0


def test_per_trial_evaluation_time_applies_to_that_trial_only():
    env = make(measurement="torque", evaluation_time=30.0)
    env.reset(seed=0)
    times = [step(env)[4]["experiment_time"]]
    times.append(step(env, options={"evaluation_time": 90.0})[4]["experiment_time"])
    times.append(step(env)[4]["experiment_time"])
    env.reset()
    env.unwrapped.set_evaluation_time(12.5)
    times.append(env.step(env.unwrapped.params_to_action(X))[4]["experiment_time"])
    assert times == [30.0, 90.0, 30.0, 12.5]
    assert step(env)[4]["participant_exposure"] == pytest.approx(30 + 90 + 30 + 12.5 + 30)


@pytest.mark.slow
def test_measured_noise_falls_with_evaluation_time():
    spread = {}
    for seconds in (8.0, 120.0):
        env = make(measurement="torque", evaluation_time=seconds)
        env.reset(seed=1)
        rewards = [step(env)[1] for _ in range(16)]
        spread[seconds] = np.std(rewards, ddof=1)
    assert spread[8.0] > 2 * spread[120.0] > 0


def test_same_seed_same_measurements_and_seed_resets_the_participant():
    env = make(measurement="metabolic", evaluation_time=30.0)
    env.reset(seed=3)
    a = [step(env)[1] for _ in range(2)]
    env.reset(seed=3)
    assert env.unwrapped.experiment.state.exposure == 0.0
    b = [step(env)[1] for _ in range(2)]
    assert a == b


def test_restore_experiment_puts_the_participant_back():
    env = make(measurement="metabolic", evaluation_time=30.0)
    env.reset(seed=0)
    info = step(env)[4]
    env.reset(seed=0)
    env.unwrapped.restore_experiment(info)
    assert env.unwrapped.experiment.state.level == info["participant_level"]
    assert env.unwrapped.experiment.state.exposure == 30.0


def test_check_env_with_a_measurement():
    env = make(trial={"n_steps": 2, "stability": False}, measurement="metabolic", evaluation_time=30.0,
               render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"measurement": "vo2"}, "measurement must be"),
        ({"measurement": LogNormalCost(0.05), "measurement_options": {"rel_std": 0.1}}, "a model object has its fields"),
        ({"evaluation_time": 60.0}, "evaluation_time needs a timed measurement"),
        ({"measurement": "lognormal", "evaluation_time": 60.0}, "evaluation_time needs a timed measurement"),
        ({"measurement": "metabolic", "evaluation_time": 2.0}, "evaluation_time must be"),
        ({"measurement": "torque", "evaluation_time": float("nan")}, "evaluation_time must be"),
        ({"measurement": "metabolic", "measurement_options": {"tau": -1.0}}, "tau"),
        ({"measurement": "metabolic", "measurement_options": {"colour": 1}}, "measurement_options"),
        ({"measurement": "metabolic", "measurement_options": {"kind": "torque"}}, "set by the env"),
    ],
)
def test_bad_measurement_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        EnergyShapingEnv(strategy=3, **kwargs)


def test_bad_per_trial_time():
    env = make(measurement="metabolic")
    with pytest.raises(ValueError, match="evaluation_time must be"):
        env.reset(options={"evaluation_time": -5})
    with pytest.raises(TypeError, match="evaluation_time must be"):
        env.unwrapped.set_evaluation_time("long")
