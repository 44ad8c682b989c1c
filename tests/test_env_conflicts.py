"""Issue 23, item 3: arguments that contradict each other are an error naming both, never a silent
precedence (``task=`` over ``slope=``, a ``task_distribution`` dropping ``task=`` at the first reset, ...)."""

from __future__ import annotations

import itertools

import gymnasium as gym
import pytest

import exo_gym  # noqa: F401  (registers the ids)
from exo_gym.errors import ArgumentError
from exo_gym.measurement import LogNormalCost, MeasurementModel
from exo_gym.tasks import Task, get_task
from exo_gym.trial import evaluate
from exo_gym.trial_config import TrialConfig

S2 = "exo_gym/EnergyShaping-S2-v0"
FAST = TrialConfig(n_steps=2, stability=False)
SCALING = {"slope": 0.095, "mass_scale": 1.0, "leg_scale": 1.0}  # the defaults, given explicitly
DISTRIBUTIONS = ["uniform", "slopes", ("slopes", "train"), {"slope": (0.08, 0.09)}]


def _conflict(kwargs: dict, *names: str) -> None:
    with pytest.raises(ArgumentError) as info:
        gym.make(S2, trial=FAST, **kwargs)
    for name in names:
        assert f"{name}=" in str(info.value), str(info.value)


@pytest.mark.parametrize("name", sorted(SCALING))
@pytest.mark.parametrize("task", ["paper", "slope+0.100"])
def test_task_and_a_scaling_argument_conflict_even_at_its_default(task, name):
    _conflict({"task": task, name: SCALING[name]}, "task", name)


@pytest.mark.parametrize("dist", DISTRIBUTIONS, ids=str)
@pytest.mark.parametrize("other", ["task", *sorted(SCALING)])
def test_a_task_distribution_conflicts_with_a_fixed_task(dist, other):
    value = "paper" if other == "task" else SCALING[other]
    _conflict({"task_distribution": dist, other: value}, "task_distribution", other)


def test_every_pair_of_task_arguments_is_named():
    for a, b in itertools.combinations(["task", *sorted(SCALING)], 2):
        kwargs = {k: ("paper" if k == "task" else SCALING[k]) for k in (a, b)}
        if "task" in kwargs:
            _conflict(kwargs, "task", b)
        else:  # scaling arguments go together: one scaled task
            env = gym.make(S2, trial=FAST, **kwargs).unwrapped
            assert env.task.kind == "scaled"


def test_a_model_object_and_measurement_options_conflict():
    for model in (LogNormalCost(0.1), MeasurementModel(kind="torque")):
        with pytest.raises(ArgumentError, match="measurement_options need measurement= given by name"):
            gym.make(S2, measurement=model, measurement_options={"rel_std": 0.2})


def test_evaluation_time_without_a_timed_measurement_is_refused():
    for measurement in (None, LogNormalCost(0.1), "lognormal"):
        with pytest.raises(ArgumentError, match="evaluation_time needs a timed measurement"):
            gym.make(S2, measurement=measurement, evaluation_time=60.0)


def test_evaluate_takes_a_task_or_its_parts_not_both():
    t = get_task("paper")
    for extra in ({"params": t.params}, {"gains": t.gains}, {"guess": t.state}):
        with pytest.raises(ArgumentError) as info:
            evaluate(2, task=t, config=FAST, **extra)
        assert "task=" in str(info.value) and f"{next(iter(extra))}=" in str(info.value)


def test_the_scaled_task_of_the_arguments_is_task_scaled():
    env = gym.make(S2, trial=FAST, slope=0.09, leg_scale=1.1).unwrapped
    same = Task.scaled(0.09, 1.0, 1.1)
    assert env.task.name == same.name == "scaled(slope=0.09, mass_scale=1.0, leg_scale=1.1)"
    assert env.task.params == same.params and env.features == same.features()
