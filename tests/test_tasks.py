"""Walking tasks: the suite API, splits, errors, the env integration and the spread across subjects."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import exo_gym  # noqa: F401  (registers the env ids)
from exo_gym import gait as gait_module
from exo_gym import tasks
from exo_gym.env import EnergyShapingEnv
from exo_gym.model import BipedParams, HumanGains
from exo_gym.strategies import TABLE_III, get_strategy
from exo_gym.tasks import (
    FEATURE_BOUNDS,
    FEATURES,
    KINDS,
    Task,
    at_slope,
    feature_vector,
    get_task,
    register_suite,
    suite,
)
from exo_gym.trial import evaluate

ALL = suite("all")


def _sample(kind: str, n: int = 2) -> list[Task]:
    """A small fixed sample of a suite: its first held-out task and its first train task."""
    held, train = suite(kind, "held-out"), suite(kind, "train")
    return (held[:1] + train[: n - min(1, len(held))])[:n]


def test_suite_api_contract() -> None:
    from exo_gym.tasks import SUITES

    assert set(KINDS) | {"all"} <= set(SUITES) == set(tasks.SUITES)
    names = [t.name for t in ALL]
    assert len(names) == len(set(names)), "task names must be unique"
    assert {t.name for k in KINDS for t in suite(k)} == set(names)
    for t in ALL:
        assert isinstance(t, Task) and t.kind in KINDS and isinstance(t.subject, str) and t.subject
        assert t.slope == t.params.slope and isinstance(t.params, BipedParams) and isinstance(t.gains, HumanGains)
        assert t.state.shape == (16,) and t.speed > 0 and t.period > 0 and t.step_length > 0
        assert t.max_abs_eig < 1.0, f"{t.name} is shipped but not stable"
        assert get_task(t.name) is t
    assert [t.name for t in suite("paper")] == ["paper"]
    paper = get_task("paper")
    assert paper.params == BipedParams() and paper.gains.key() == HumanGains().key()


@pytest.mark.parametrize("name", [*KINDS, "all"])
def test_splits_are_disjoint_and_cover_the_suite(name: str) -> None:
    every, train, held = suite(name), suite(name, "train"), suite(name, "held-out")
    t, h = {x.name for x in train}, {x.name for x in held}
    assert not t & h and t | h == {x.name for x in every}
    if len(every) >= 2:
        assert held and train
    if name != "all":
        assert h <= {x.name for x in suite("all", "held-out")}


@pytest.mark.slow
def test_splits_are_fixed_across_processes() -> None:
    """The same held-out names in a fresh interpreter with another hash seed (no dependence on hash())."""
    code = "from exo_gym.tasks import suite; print(sorted(t.name for t in suite('all', 'held-out')))"
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == str(sorted(t.name for t in suite("all", "held-out")))


def test_bad_names_and_splits_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="unknown task 'slope\\+0.0951'; did you mean"):
        get_task("slope+0.0951")
    with pytest.raises(ValueError, match="unknown suite 'walking'"):
        suite("walking")
    with pytest.raises(ValueError, match="split must be"):
        suite("slopes", "test")
    with pytest.raises(ValueError, match="unknown task"):
        EnergyShapingEnv(strategy=3, task="no-such-task")
    with pytest.raises(ValueError, match="task= and slope= conflict"):
        EnergyShapingEnv(strategy=3, task="paper", slope=0.09)
    with pytest.raises(ValueError, match="unknown suite"):
        EnergyShapingEnv(strategy=3, task_distribution=("walking", "train"))
    with pytest.raises(ValueError, match="split must be one of"):
        EnergyShapingEnv(strategy=3, task_distribution=("slopes", "test"))


def test_a_slope_without_a_shipped_gait_is_refused() -> None:
    lo, hi = min(t.slope for t in ALL), max(t.slope for t in ALL)
    assert at_slope(0.095).name == "paper"
    with pytest.raises(ValueError, match=r"no shipped gait at slope \+0\.3000 rad .* span"):
        at_slope(0.3)
    assert not lo <= 0.3 <= hi
    with pytest.raises(ValueError, match="no shipped task for subject 'nobody'"):
        at_slope(0.095, subject="nobody")


def test_a_body_with_negative_mass_is_refused_naming_the_field() -> None:
    record = {"name": "bad", "kind": "subjects", "subject": "X", "slope": 0.095,
              "body": {"foot_mass": -1.0}, "gains": {"kp": [1] * 5, "kd": [1] * 5, "setpoint": [0] * 5},
              "state": [0.0] * 16, "speed": 1.0, "period": 0.5, "step_length": 0.5, "max_abs_eig": 0.5}
    with pytest.raises(ValueError, match="task 'bad': foot_mass must be a finite positive number"):
        Task.from_record(record)
    del record["state"]
    with pytest.raises(ValueError, match="task 'bad': missing field 'state'"):
        Task.from_record({**record, "body": {}})
    with pytest.raises(ValueError, match="hip_mass"):
        Task.from_biped("heavy-head", BipedParams(hip_mass=-5.0))


def test_every_shipped_task_observes_inside_the_bounds() -> None:
    space = gym.make("exo_gym/EnergyShaping-v0", strategy=3, task="paper").observation_space
    assert space.shape == (len(FEATURES),)
    low = np.array([FEATURE_BOUNDS[k][0] for k in FEATURES])
    high = np.array([FEATURE_BOUNDS[k][1] for k in FEATURES])
    for t in ALL:
        f = t.features()
        assert tuple(f) == FEATURES
        v = np.array([f[k] for k in FEATURES])
        assert np.all(np.isfinite(v)) and np.all((low <= v) & (v <= high)), (t.name, f)
        assert space.contains(feature_vector(f)), t.name
        assert f["slope"] == t.slope and f["mass"] == pytest.approx(t.params.total_mass)
        assert f["strength"] == (t.meta.get("weak_factor", 1.0) if t.meta.get("weak_joint") else 1.0)
    np.testing.assert_allclose(feature_vector(dict(zip(FEATURES, low))), -1.0)
    np.testing.assert_allclose(feature_vector(dict(zip(FEATURES, high))), 1.0)


def test_features_differ_between_tasks_of_different_kinds() -> None:
    obs = {tuple(np.round([t.features()[k] for k in FEATURES], 9)) for t in ALL}
    assert len(obs) == len(ALL), "two tasks an agent cannot tell apart"


def test_env_with_a_task_name_and_a_task() -> None:
    t = _sample("slopes", 1)[0]
    for arg in (t.name, t):
        env = gym.make("exo_gym/EnergyShaping-v0", strategy=3, task=arg)
        obs, info = env.reset(seed=0)
        assert info["task"] == t.name
        np.testing.assert_array_equal(obs, feature_vector(t.features()))
        assert env.unwrapped.features == t.features()
        assert env.observation_space.contains(obs)
        _, reward, *_, info = env.step(env.unwrapped.params_to_action([1.0, 1.0, 1.0, 1.0]))
        assert info["task"] == t.name and info["feasible"] and reward == pytest.approx(-1.0, abs=1e-6)
        g = env.unwrapped.nominal
        assert g.period == pytest.approx(t.period, rel=1e-6) and g.speed == pytest.approx(t.speed, rel=1e-6)


def test_env_checker_passes_on_a_shipped_subject() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("exo_gym/EnergyShaping-v0", strategy=3, task="subject-WBDS01", trial={"n_steps": 2}).unwrapped)
    assert not [str(w.message) for w in caught if "gymnasium" in (w.filename or "")]


@pytest.mark.parametrize("kind", KINDS)
def test_identity_action_scores_minus_one_on_a_sample_of_each_suite(kind: str) -> None:
    sample = _sample(kind)
    if not sample:
        pytest.skip(f"no shipped tasks of kind {kind!r} in exo_gym/data/tasks.json")
    s = get_strategy(6)
    for t in sample:
        r = evaluate(s, s.default, task=t)
        assert r.feasible, (t.name, r.reason)
        assert r.score == pytest.approx(-1.0, abs=1e-6), t.name
        assert r.period == pytest.approx(t.period, rel=1e-4)


def test_first_make_is_fast_with_an_empty_cache(tmp_path, monkeypatch, count_calls) -> None:
    """Fast by construction, not by a deadline (a loaded machine is slow, not wrong): the search starts at
    the task's shipped fixed point, so it computes that point's one Jacobian and takes no Newton step
    (from the paper's guess it takes three more)."""
    monkeypatch.setenv("EXO_GYM_CACHE", str(tmp_path))
    monkeypatch.setattr(gait_module, "_MEMORY", {})
    jacobians = count_calls(gait_module, "poincare_jacobian")
    t = ALL[len(ALL) // 2]
    env = gym.make("exo_gym/EnergyShaping-v0", strategy=3, task=t.name)
    assert list(tmp_path.glob("gait-*.npz")), "the task's gait was not cached on disk"
    assert np.max(np.abs(env.unwrapped.nominal.state - t.state)) < 1e-8
    assert jacobians == [1], f"first gym.make of {t.name} computed {len(jacobians)} Jacobians"


def test_a_trial_that_falls_in_its_first_step_on_a_task_far_from_the_paper_is_a_result() -> None:
    """The fall's progress is measured against the task's own nominal period (found from its shipped state:
    from the paper's guess the level-ground gait is not found)."""
    env = gym.make("exo_gym/EnergyShaping-S3-v0", task="slope+0.000")
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.ones(4, dtype=np.float32))
    assert terminated and not info["feasible"] and info["reason"].startswith("step 1 of 10")
    assert -4.0 < reward < -3.0  # fell during the walk, graded by how far it got


def test_task_distribution_over_a_suite_split() -> None:
    held = {t.name for t in suite("slopes", "held-out")}
    env = gym.make("exo_gym/EnergyShaping-v0", strategy=3, task_distribution=("slopes", "held-out"))
    seen = [env.reset(seed=s)[1]["task"] for s in (0, 1, 0)]
    assert set(seen) <= held and seen[0] == seen[2]
    env = gym.make("exo_gym/EnergyShaping-v0", strategy=3, task_distribution="paper")
    assert env.reset(seed=0)[1]["task"] == "paper"


def test_register_suite(monkeypatch) -> None:
    monkeypatch.setattr(tasks, "_USER_SUITES", {})
    monkeypatch.setattr(tasks, "_USER_TASKS", {})
    names = [t.name for t in suite("slopes")[:4]]
    register_suite("mine", names, held_out=[names[0]])
    assert "mine" in tasks.SUITES
    assert [t.name for t in suite("mine", "held-out")] == [names[0]]
    assert [t.name for t in suite("mine", "train")] == names[1:]
    with pytest.raises(ValueError, match="already exists"):
        register_suite("mine", names)
    with pytest.raises(ValueError, match="built-in suite"):
        register_suite("slopes", names)
    with pytest.raises(ValueError, match="duplicate task names"):
        register_suite("dup", [names[0], names[0]])
    with pytest.raises(ValueError, match="not in the suite"):
        register_suite("odd", names, held_out=["paper"])
    register_suite("mine", names, held_out=0.5, overwrite=True)
    assert len(suite("mine", "held-out")) == 2


def test_a_fixed_shaping_point_gives_different_reductions_across_subjects() -> None:
    """Subjects are not scaled copies: scaled copies give the same reduction, subjects do not."""
    subjects = suite("subjects")
    if len(subjects) < 3:
        pytest.skip("fewer than 3 subject tasks shipped")
    s, x = get_strategy(6), TABLE_III["cmaes"]
    red = []
    for t in subjects[:5]:
        r = evaluate(s, x, task=t)
        if r.feasible:
            red.append(r.reduction)
    scaled = []
    base = BipedParams()
    for m in (0.8, 1.25):
        g = HumanGains()
        gains = HumanGains(kp=g.kp * m, kd=g.kd * m, setpoint=g.setpoint)
        scaled.append(evaluate(s, x, params=base.scaled(m, 1.0), gains=gains).reduction)
    assert len(red) >= 2, "the point is infeasible on almost every subject"
    assert abs(scaled[0] - scaled[1]) < 1e-4  # dimensional similarity: the same problem
    assert max(red) - min(red) > 0.01  # more than one point of reduction apart
