"""ccmaes: CMA-ES over a linear map from task features to actions (a contextual policy search)."""

from __future__ import annotations

import importlib.util
import warnings

import gymnasium as gym
import numpy as np
import pytest

import agents
from agents.benchmark.transfer_tasks import TaskSetEnv
from exo_gym.errors import ArgumentError, ArgumentTypeError
from exo_gym.tasks import register_suite
from tests.toy_env import TOY_ID, ToyEnv, toy_task

# installed, not imported: importing cma at collection would cost every test process its import
pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("cma") is None,
    reason="cma is not installed",
)

#: A toy contextual problem: task v in [-1, 1], observed as 4 features (two constant, two linear in v);
#: the best action is b + A v, the reward -|a - (b + A v)|^2 (0 at the optimum).
A, B = np.array([0.3, 0.3]), np.array([0.2, -0.2])
TRAIN = (-1.0, 0.0, 1.0)
HELD_OUT = (-0.6, 0.1, 0.7)


def obs_of(v: float) -> np.ndarray:
    return np.array([0.1, v, -0.3 + 0.5 * v, 0.2])


def target(v: float) -> np.ndarray:
    return B + A * v


def train(seed: int, budget: int = 600, **kwargs) -> tuple[agents.Agent, list[tuple[float, np.ndarray, int]]]:
    """``budget`` trials on tasks drawn uniformly from TRAIN (ask one, tell one, as agents.run does):
    the agent and each trial's (task, action, generations completed before it)."""
    agent = agents.make("ccmaes", seed=seed, **kwargs)
    agent.threads = None  # tiny matrices: skip threadpoolctl's per-call library scan (a test-speed choice)
    agent.setup(gym.spaces.Box(-1, 1, (2,)), gym.spaces.Box(-1, 1, (4,)))
    draws = np.random.default_rng(seed)
    trials = []
    for _ in range(budget):
        v = TRAIN[draws.integers(len(TRAIN))]
        a = agent.ask(1, obs_of(v)[None])[0]
        trials.append((v, a, agent.n_generations))
        agent.tell([a], [-float(np.sum((a - target(v)) ** 2))])
    return agent, trials


def test_learns_a_known_linear_map():
    agent, _ = train(seed=0, popsize=6)
    assert agent.n_features_used == 2 and agent.n_components_used == 1  # the two features are collinear
    for v in HELD_OUT:
        np.testing.assert_allclose(agent.recommend(obs_of(v)), target(v), atol=0.05)
    # one set for all cannot do this: the held-out optima are 0.39 apart
    spread = max(np.abs(agent.recommend(obs_of(v)) - agent.recommend(obs_of(0.1))).max() for v in HELD_OUT)
    assert spread > 0.15


def test_every_candidate_walks_every_task_each_generation():
    agent, trials = train(seed=1, budget=200, popsize=4, scout_trials=5)
    assert agent.n_generations >= 5
    assert all(np.array_equal(a, np.zeros(2)) for _, a, _ in trials[:5])  # scouting walks x0, the box centre
    seen = {v for v, _, _ in trials[:5]}
    for g in range(agent.n_generations):
        gen = [(v, tuple(a)) for v, a, n in trials[5:] if n == g]
        # each of the 4 candidates maps a task to its own action: 4 distinct actions on every task
        assert {v: len({a for u, a in gen if u == v}) for v in seen} == dict.fromkeys(seen, 4)


def test_recommends_the_best_walked_candidate_or_the_mean():
    best, trials = train(seed=2, budget=150, popsize=4)
    mean, _ = train(seed=2, budget=150, popsize=4, recommend="mean")
    for v in TRAIN:  # the best candidate walked every training task: its action there is one of the asked ones
        a = best.recommend(obs_of(v))
        assert any(u == v and np.array_equal(a, x) for u, x, _ in trials)
        z = ((obs_of(v)[mean._cols] - mean._mu) / mean._sd) @ mean._proj  # (1,): the whitened component
        np.testing.assert_array_equal(mean.recommend(obs_of(v)), np.clip(mean.theta[:2] + mean.theta[2:] * z, -1, 1))
    assert not np.array_equal(best.recommend(obs_of(0.0)), mean.recommend(obs_of(0.0)))


def test_given_contexts_skip_the_scouting():
    contexts = np.array([obs_of(v) for v in TRAIN])
    agent, trials = train(seed=1, budget=120, popsize=4, contexts=contexts)
    assert not np.array_equal(trials[0][1], np.zeros(2))  # a candidate from the first trial on
    for g in range(agent.n_generations):
        gen = [(v, tuple(a)) for v, a, n in trials if n == g]
        assert {v: len({a for u, a in gen if u == v}) for v in TRAIN} == dict.fromkeys(TRAIN, 4)
    learnt, _ = train(seed=0, popsize=6, contexts=contexts)
    for v in HELD_OUT:
        np.testing.assert_allclose(learnt.recommend(obs_of(v)), target(v), atol=0.05)
    with pytest.raises(ArgumentError, match="contexts must be a \\(K, k\\) array"):
        agents.make("ccmaes", contexts=[0.1, 0.2])
    with pytest.raises(ArgumentError, match="observations of shape \\(4,\\)"):
        agents.make("ccmaes", contexts=[[0.1, 0.2]]).setup(gym.spaces.Box(-1, 1, (2,)), gym.spaces.Box(-1, 1, (4,)))


def test_same_seed_same_trials_other_seed_other():
    a, ta = train(seed=3, budget=80, popsize=4)
    b, tb = train(seed=3, budget=80, popsize=4)
    c, _ = train(seed=4, budget=80, popsize=4)
    assert [v for v, _, _ in ta] == [v for v, _, _ in tb]
    np.testing.assert_array_equal(np.array([x for _, x, _ in ta]), np.array([x for _, x, _ in tb]))
    np.testing.assert_array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)


def test_one_task_is_plain_cmaes_on_the_action():
    env = gym.make(TOY_ID)
    agent = agents.make("ccmaes", popsize=6, scout_trials=2)
    res = agents.run(agent, env, budget=90, seed=1, on_error="raise")
    assert agent.n_components_used == 0 and agent.theta.shape == (4,)
    assert res.best.reward > -0.8  # passive -1, optimum -0.64
    np.testing.assert_array_equal(agent.recommend(), agent.recommend(np.zeros(3) + 0.5))


def test_trains_on_a_task_set_env_and_predicts_held_out_tasks():
    register_suite("ccmaes-toy", [toy_task(v) for v in (-1.0, 0.0, 1.0)], held_out=0.0, overwrite=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the toy's task observation leaves its declared box
        env = TaskSetEnv(["t-1.0", "t0.0", "t1.0"], "sample", env_id=TOY_ID)
        agent = agents.make("ccmaes", popsize=4, scout_trials=6)
        res = agents.run(agent, env, budget=60, seed=0, on_error="raise")
    assert res.completed and agent.n_generations >= 2
    assert {e.info["task_name"] for e in res.history} == {"t-1.0", "t0.0", "t1.0"}
    held = ToyEnv(task=0.5)
    a = agent.recommend(held._obs())
    assert a.shape == (4,) and np.all(np.abs(a) <= 1)
    assert agent.provenance()["options"]["scout_trials"] == 6


def test_recommend_before_the_search_is_x0():
    agent = agents.make("ccmaes", x0=np.array([0.1, -0.2]), seed=0)
    agent.setup(gym.spaces.Box(-1, 1, (2,)), observation=obs_of(0.0))
    np.testing.assert_array_equal(agent.recommend(obs_of(1.0)), [0.1, -0.2])
    np.testing.assert_array_equal(agent.ask(1)[0], [0.1, -0.2])  # scouting walks x0 on the default task


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"popsize": 1}, "popsize"),
        ({"sigma0": 0.0}, "sigma0"),
        ({"scout_trials": 0}, "scout_trials"),
        ({"n_components": -1}, "n_components"),
        ({"recommend": "median"}, "recommend"),
        ({"options": {"popsize": 4}}, "set by the agent"),
        ({"options": {"not_an_option": 1}}, "unknown CMA-ES option"),
        ({"options": [("CMA_diagonal", True)]}, "options must be a dict"),
    ],
)
def test_bad_options_raise_naming_them(kwargs, match):
    with pytest.raises((ArgumentError, ArgumentTypeError), match=match):  # a wrong kind is a TypeError
        agents.make("ccmaes", **kwargs)


def test_bad_x0_and_missing_observations():
    agent = agents.make("ccmaes", x0=np.array([2.0, 0.0]))
    with pytest.raises(ArgumentError, match="x0 must be"):
        agent.setup(gym.spaces.Box(-1, 1, (2,)))
    agent = agents.make("ccmaes").setup(gym.spaces.Box(-1, 1, (2,)))
    with pytest.raises(ArgumentError, match="needs the trials' observations"):
        agent.ask(1)
    with pytest.raises(ArgumentError, match="recommends for a task"):
        agent.recommend()


def test_asking_past_the_scouting_before_telling_is_an_error():
    agent = agents.make("ccmaes", scout_trials=2).setup(gym.spaces.Box(-1, 1, (2,)), observation=obs_of(0.0))
    agent.ask(2)
    with pytest.raises(RuntimeError, match="tell the scouting trials"):
        agent.ask(1)
