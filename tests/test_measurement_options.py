"""Issue 23, item 2: every measurement option and evaluation time is bounded to what the model can mean,
checked once where it enters (``gym.make``, ``reset(options=...)``, ``set_evaluation_time``) against the
task it will run on; no measurement can make a reward positive, whatever its parameters."""

from __future__ import annotations

import math
import time
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import exo_gym  # noqa: F401  (registers the ids)
from exo_gym import env as env_module
from exo_gym.errors import ArgumentError, ArgumentTypeError, ExoGymError
from exo_gym.measurement import (
    BOUNDS,
    MAX_EVALUATION_TIME,
    MAX_NOISE,
    LogNormalCost,
    MeasurementModel,
    MeasurementState,
    measure,
    measurement_model,
    predicted_std,
)
from exo_gym.trial import evaluate
from exo_gym.trial_config import TrialConfig

FAST = TrialConfig(n_steps=2, stability=False)
S2 = "exo_gym/EnergyShaping-S2-v0"


def _refused(call, name: str) -> ExoGymError:
    """``call()`` raises the package's argument error, naming ``name``, and nothing else."""
    with pytest.raises((ArgumentError, ArgumentTypeError)) as info:
        call()
    assert name in str(info.value), str(info.value)
    return info.value


# -- the issue's examples -------------------------------------------------------------------------


@pytest.mark.parametrize("seconds", [1e9, 1e12, MAX_EVALUATION_TIME * 1.001, math.inf, math.nan, -1.0, 0.0, 5.9])
def test_an_absurd_metabolic_evaluation_time_is_refused_by_gym_make_at_once(seconds):
    t0 = time.perf_counter()
    _refused(lambda: gym.make(S2, measurement="metabolic", evaluation_time=seconds, trial=FAST), "evaluation_time")
    assert time.perf_counter() - t0 < 30.0  # refused before any trial (it ran 34 s, then MemoryError)


def test_the_same_bound_holds_for_reset_options_and_set_evaluation_time():
    env = gym.make(S2, measurement="metabolic", trial=FAST)
    env.reset(seed=0)
    for seconds in (1e9, 1e12, math.nan, 5.0):
        _refused(lambda s=seconds: env.reset(options={"evaluation_time": s}), "evaluation_time")
        _refused(lambda s=seconds: env.unwrapped.set_evaluation_time(s), "evaluation_time")
    _refused(lambda: env.unwrapped.set_evaluation_time("60"), "evaluation_time")
    env.reset()
    _, _, _, _, info = env.step(env.action_space.sample())  # the refusals left the env as it was
    assert info["evaluation_time"] == 120.0 and info["experiment_time"] == 120.0
    env.reset(options={"evaluation_time": MAX_EVALUATION_TIME})  # the bound itself is fine
    assert env.step(env.action_space.sample())[4]["evaluation_time"] == MAX_EVALUATION_TIME


def test_a_torque_evaluation_time_is_checked_against_the_task_s_own_stride():
    # slope-0.050-speed-20 % walks 1.0 s steps: its minimum is 5 s of settling + a 2 s stride, not 5 + 1.1
    slow = "slope-0.050-speed-20%"
    _refused(lambda: gym.make(S2, task=slow, measurement="torque", evaluation_time=6.5, trial=FAST), "evaluation_time")
    env = gym.make(S2, task=slow, measurement="torque", evaluation_time=7.1, trial=FAST)
    env.reset(seed=0)
    _refused(lambda: env.reset(options={"evaluation_time": 6.5}), "evaluation_time")
    assert env.step(env.action_space.sample())[4]["evaluation_time"] == 7.1
    # with a suite, against the longest stride the env may walk
    _refused(lambda: gym.make(S2, task_distribution="speeds", measurement="torque", evaluation_time=6.5, trial=FAST),
             "evaluation_time")


@pytest.mark.parametrize(
    ("options", "name"),
    [({"breath_period": 1e-9}, "breath_period"), ({"breath_noise": 1e300}, "breath_noise"), ({"tau": 1e-300}, "tau"),
     ({"estimator": "last", "window": 1e-9}, "window")],
)
def test_the_issue_s_measurement_options_are_refused_by_gym_make(options, name):
    _refused(lambda: gym.make(S2, measurement="metabolic", measurement_options=options, trial=FAST), name)


def test_a_tiny_tau_is_an_instant_response_for_the_last_estimator_only():
    model = MeasurementModel(estimator="last", tau=1e-300, breath_noise=0.0)  # the body follows at once
    m = measure(model, 0.7, MeasurementState(level=1.0), 60.0, np.random.default_rng(0))
    assert m.estimate == 0.7 and m.state.level == 0.7
    _refused(lambda: MeasurementModel(tau=1e-300), "tau")  # the first-order fit would be singular
    _refused(lambda: MeasurementModel(tau=2.9), "tau")  # shorter than a breath
    assert predicted_std(MeasurementModel(tau=3.0), 6.0) > 0


@pytest.mark.parametrize("options", ["foo", 123, [("evaluation_time", 60)], {"evaluation_tim": 60}, {"seed": 1}])
def test_reset_options_must_be_a_dict_of_known_keys(options):
    env = gym.make(S2, measurement="torque", trial=FAST)
    _refused(lambda: env.reset(options=options), "options")
    env.reset(options={})  # an empty dict, or None, is fine
    env.reset(options=None)


# -- every field, every class of bad value ----------------------------------------------------------


def _bad_values(low: float, high: float) -> list[Any]:
    return [math.nan, math.inf, -math.inf, -1.0, high * 1.5 + 1, 1e300, "1", True, None, 1j, [1.0], 10**400] + (
        [low / 2] if low > 0 else [])


@pytest.mark.parametrize("name", sorted(BOUNDS))
def test_every_numeric_measurement_option_has_bounds_and_a_clear_error(name):
    low, high = BOUNDS[name]
    kind = "torque" if name in ("stride_noise", "settle_time") else "metabolic"
    for value in _bad_values(low, high):
        if name == "stride_time":  # the task's, set by the env: refused as an option whatever its value
            _refused(lambda v=value: measurement_model(kind, {name: v}), name)
            continue
        _refused(lambda v=value: measurement_model(kind, {name: v}), name)
        _refused(lambda v=value: MeasurementModel(kind=kind, **{name: v}), name)
    for good in (low, high):
        assert getattr(MeasurementModel(kind=kind, **{name: good}), name) == good


@pytest.mark.parametrize(
    ("options", "name"),
    [({"estimator": "median"}, "estimator"), ({"estimator": 1}, "estimator"), ({"window": 0.0}, "window"),
     ({"window": math.nan}, "window"), ({"window": 4000.0}, "window"), ({"window": "60"}, "window"),
     ({"tau": 0.0}, "tau"), ({"tau": 601.0}, "tau"), ({"tau": math.inf}, "tau"), ({"colour": 1}, "colour"),
     ({"kind": "torque"}, "kind"), ({"rel_std": 0.1}, "rel_std")],
)
def test_other_bad_metabolic_options(options, name):
    _refused(lambda: gym.make(S2, measurement="metabolic", measurement_options=options, trial=FAST), name)


@pytest.mark.parametrize("value", [-0.1, MAX_NOISE, 0.7, math.nan, math.inf, "0.1", True, None, 1j, 10**400])
def test_lognormal_noise_is_bounded(value):
    _refused(lambda: LogNormalCost(value), "rel_std")
    _refused(lambda: gym.make(S2, measurement="lognormal", measurement_options={"rel_std": value}), "rel_std")


@pytest.mark.parametrize("measurement", ["metabolics", "", "none", 1, True, ["torque"], LogNormalCost, MeasurementState()])
def test_an_unknown_measurement_is_refused(measurement):
    _refused(lambda: gym.make(S2, measurement=measurement), "measurement")


def test_measure_bounds_the_duration_and_the_level():
    model, state, rng = MeasurementModel(kind="torque"), MeasurementState(), np.random.default_rng(0)
    _refused(lambda: measure(model, 0.8, state, MAX_EVALUATION_TIME * 2, rng), "duration")
    _refused(lambda: measure(model, -0.1, state, 60.0, rng), "true_level")


# -- never a positive reward ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "model",
    [MeasurementModel(breath_noise=2.0), MeasurementModel(estimator="last", breath_noise=2.0, window=3.0),
     MeasurementModel(kind="torque", stride_noise=2.0, settle_time=0.0)],
    ids=["first_order", "last", "torque"],
)
def test_the_largest_noise_never_measures_a_negative_level(model):
    rng = np.random.default_rng(1)
    est = np.array([measure(model, 0.05, MeasurementState(), model.min_duration, rng).estimate for _ in range(3000)])
    assert est.min() == 0.0 and np.all(est >= 0.0)  # the Gaussian tail went below 0: read as 0


@pytest.mark.parametrize("measurement", [
    MeasurementModel(kind="metabolic", breath_noise=2.0), MeasurementModel(kind="torque", stride_noise=2.0, settle_time=0.0),
    LogNormalCost(np.nextafter(MAX_NOISE, 0.0))], ids=["metabolic", "torque", "lognormal"])
def test_no_measurement_makes_a_reward_positive(monkeypatch, measurement):
    trial = evaluate(2, config=FAST)  # one real feasible trial, replayed for speed
    assert trial.feasible
    monkeypatch.setattr(env_module, "evaluate", lambda *args, **kwargs: trial)
    env = gym.make(S2, measurement=measurement, trial=FAST)
    timed = isinstance(measurement, MeasurementModel)
    rewards = []
    for seed in range(60):
        env.reset(seed=seed, options={"evaluation_time": measurement.min_duration + 4.0} if timed else None)
        rewards.append(env.step(env.action_space.sample())[1])
    assert max(rewards) <= 0.0 and len(set(rewards)) > 1


@pytest.mark.parametrize(
    ("changes", "name"),
    [({"evaluation_times": (1e300,)}, "evaluation_times"), ({"evaluation_times": (60.0, 1e9)}, "evaluation_times"),
     ({"measurement": "torque", "evaluation_times": (5.0,)}, "evaluation_times"),
     ({"measurement_options": {"breath_noise": 1e300}}, "breath_noise"),
     ({"measurement_options": {"tau": 1e-300}}, "tau"), ({"measurement_options": {"colour": 1}}, "colour")],
)
def test_a_hil_benchmark_checks_its_measurement_when_it_is_configured(changes, name):
    from agents.benchmark.hil import HIL_PRESETS

    _refused(lambda: HIL_PRESETS["quick"].replace(**changes), name)


@pytest.mark.parametrize(
    ("info", "name"),
    [("level", "info"), (None, "info"), ({}, "participant_level"), ({"participant_level": 1.0}, "participant_exposure"),
     ({"participant_level": -0.1, "participant_exposure": 0.0}, "participant_level"),
     ({"participant_level": 1e300, "participant_exposure": 0.0}, "participant_level"),
     ({"participant_level": math.nan, "participant_exposure": 0.0}, "participant_level"),
     ({"participant_level": 1.0, "participant_exposure": -1.0}, "participant_exposure"),
     ({"participant_level": 1.0, "participant_exposure": "1"}, "participant_exposure")],
)
def test_restore_experiment_checks_the_stored_participant(info, name):
    env = gym.make(S2, measurement="metabolic", trial=FAST)
    _refused(lambda: env.unwrapped.restore_experiment(info), name)
