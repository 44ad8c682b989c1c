"""Issue 21, item 3: the trial's protocol is one frozen, validated TrialConfig that ``evaluate`` and the env
both take; the env's hooks are the typed ExperimentEnv protocol that the runner checks with isinstance."""

from __future__ import annotations

import dataclasses
import inspect
import math

import gymnasium as gym
import numpy as np
import pytest

import agents
import exo_gym  # noqa: F401  (registers the ids)
from exo_gym.env import EnergyShapingEnv
from exo_gym.errors import ArgumentError, ArgumentTypeError
from exo_gym.measurement import LogNormalCost, MeasurementModel
from exo_gym.protocols import ExperimentEnv
from exo_gym.simulation import SimOptions
from exo_gym.tasks import Task
from exo_gym.trial import DEFAULT_CONFIG, evaluate
from exo_gym.trial_config import MAX_STEPS, SATURATION, TrialConfig
from tests.toy_env import ToyEnv

FAST = TrialConfig(n_steps=2, stability=False)


def test_the_default_is_the_paper_s_protocol_and_frozen():
    c = TrialConfig()
    assert (c.method, c.n_steps, c.u_max, c.max_saturation_share, c.stability) == ("newton", 10, SATURATION, 0.0, True)
    assert c.options == SimOptions() and DEFAULT_CONFIG == c
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.n_steps = 3  # type: ignore[misc]
    assert c.replace(n_steps=3).n_steps == 3 and c.n_steps == 10
    with pytest.raises(ArgumentError, match="n_steps"):
        c.replace(n_steps=0)


@pytest.mark.parametrize(
    ("field", "bad"),
    [("method", "Newton"), ("method", None), ("n_steps", 0), ("n_steps", MAX_STEPS + 1), ("n_steps", 2.0),
     ("n_steps", True), ("u_max", 0.0), ("u_max", math.inf), ("u_max", math.nan), ("u_max", "50"),
     ("max_saturation_share", -0.1), ("max_saturation_share", 1.01), ("stability", "yes"), ("stability", 1),
     ("options", {"rtol": 1e-6}), ("options", None)],
)
def test_each_field_is_checked_once_naming_it(field, bad):
    with pytest.raises((ArgumentError, ArgumentTypeError), match=field):
        TrialConfig(**{field: bad})
    with pytest.raises((ArgumentError, ArgumentTypeError), match=f"^trial: {field}"):
        TrialConfig.from_mapping("trial", {field: bad})


def test_numpy_kinds_become_python_types():
    c = TrialConfig(n_steps=np.int16(3), u_max=np.float32(40), max_saturation_share=np.float16(0.5),
                    stability=np.bool_(False))
    assert type(c.n_steps) is int and type(c.u_max) is float and c.stability is False


def test_evaluate_and_the_env_take_the_config_and_nothing_flat():
    assert list(inspect.signature(evaluate).parameters) == ["strategy", "x", "task", "params", "gains", "start",
                                                             "guess", "config"]
    env_args = set(inspect.signature(EnergyShapingEnv).parameters)
    assert "trial" in env_args and not env_args & {"n_steps", "u_max", "max_saturation_share", "stability",
                                                   "trial_method", "noise"}
    with pytest.raises(ArgumentTypeError, match="config"):
        evaluate(2, config=None)
    with pytest.raises(TypeError):
        evaluate(2, n_steps=2)  # type: ignore[call-arg]


def test_the_env_s_trial_is_the_config_given():
    env = gym.make("exo_gym/EnergyShaping-S2-v0", trial=FAST).unwrapped
    assert env.trial is FAST
    assert gym.make("exo_gym/EnergyShaping-S2-v0", trial={"n_steps": 2, "stability": False}).unwrapped.trial == FAST
    r = evaluate(2, [1.0, 1.0], task=Task.scaled(), config=FAST)  # the env's default task
    env.reset(seed=0)
    _, reward, _, _, info = env.step(env.params_to_action([1.0, 1.0]))
    assert reward == r.score and info["steps_completed"] == r.steps_completed == 2


# -- the ExperimentEnv protocol -----------------------------------------------------------------------


def test_the_env_and_the_toy_are_experiment_envs():
    env = gym.make("exo_gym/EnergyShaping-S2-v0", trial=FAST)
    assert isinstance(env.unwrapped, ExperimentEnv) and not isinstance(env, ExperimentEnv)  # wrappers are not
    assert isinstance(ToyEnv(), ExperimentEnv)
    assert not isinstance(gym.make("CartPole-v1").unwrapped, ExperimentEnv)
    assert env.unwrapped.measurement is None
    assert isinstance(gym.make("exo_gym/EnergyShaping-S2-v0", measurement="torque").unwrapped.measurement,
                      MeasurementModel)
    assert gym.make("exo_gym/EnergyShaping-S2-v0", measurement=LogNormalCost(0.1)).unwrapped.measurement.rel_std == 0.1


def test_the_runner_passes_evaluation_times_only_to_a_timed_measurement():
    times = []

    class Recording(EnergyShapingEnv):
        def set_evaluation_time(self, seconds: float) -> None:
            times.append(seconds)
            super().set_evaluation_time(seconds)

    agent = agents.make("adaptive-cmaes", popsize=4, base_time=30.0, extend_time=60.0)
    agents.run(agent, Recording(strategy=2, trial=FAST, measurement="metabolic"), budget=4, seed=0, on_error="raise")
    assert times and set(times) <= {30.0, 60.0}
    times.clear()
    agent = agents.make("adaptive-cmaes", popsize=4, base_time=30.0, extend_time=60.0)
    agents.run(agent, Recording(strategy=2, trial=FAST, measurement=LogNormalCost(0.05)), budget=4, seed=0,
               on_error="raise")
    assert times == []  # an untimed measurement has no evaluation time to set
