"""cbo's GP schedule (``refit_growth``, ``update_every``): which steps fit or update the GP, and what the others keep."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import agents


@pytest.fixture(autouse=True)
def _botorch():
    """Skips without botorch; imported when a test runs, not at collection (it imports torch)."""
    pytest.importorskip("botorch")


def _run(refit_growth: float, budget: int = 24, new_task_at: int | None = None,
         **kwargs) -> tuple[agents.Agent, list[int]]:
    """Toy contextual bandit: 2 tasks (a third, beyond their range, from trial ``new_task_at`` on), optimum
    0.3 + 0.2 task; the told count at each hyperparameter fit."""
    agent = agents.make("cbo", seed=0, n_initial_points=6, refit_growth=refit_growth, **kwargs)
    agent.setup(gym.spaces.Box(-1, 1, (1,)), gym.spaces.Box(-1, 1, (2,)))
    fits = []
    for n in range(budget):
        task = 0.95 if new_task_at is not None and n >= new_task_at and (n - new_task_at) % 3 == 0 else (-0.8, 0.8)[n % 2]
        before = agent.n_hyperparameter_fits
        a = agent.ask(1, np.array([[0.1, task]]))[0]
        if agent.n_hyperparameter_fits > before:
            fits.append(n)
        agent.tell([a], [-1.0 - float((a[0] - 0.3 - 0.2 * task) ** 2)])
    return agent, fits


@pytest.mark.slow
def test_refit_growth_zero_fits_at_every_step_and_growth_fits_geometrically():
    every, fits_every = _run(0.0)
    assert fits_every == list(range(6, 24))  # the GP from the 7th ask on, refitted at each
    sparse, fits_sparse = _run(0.5)
    assert fits_sparse == [6, 9, 14, 21]  # each when the data grew by half since the last fit
    # between fits the GP holds every trial with the last fitted hyperparameters
    gp = sparse._model
    assert gp.train_inputs[0].shape[0] == 23
    refitted, _ = _run(0.5, budget=22)  # its last fit was at 21 trials, as sparse's
    np.testing.assert_array_equal(gp.covar_module.state_dict()["raw_lengthscale"].numpy(),
                                  refitted._model.covar_module.state_dict()["raw_lengthscale"].numpy())
    # and both still tell the two tasks apart
    for agent in (every, sparse):
        lo, hi = agent.recommend(np.array([0.1, -0.8]))[0], agent.recommend(np.array([0.1, 0.8]))[0]
        assert hi - lo > 0.1


@pytest.mark.slow
def test_a_wider_context_range_refits_without_moving_the_growth_fits():
    """A task first told at trial 16 widens the range (a refit at 17, when the GP takes it in); the growth fits
    stay where they are without it (21 >= 14 x 1.5), not at 1.5 x 17 (version 1: [6, 9, 14, 17])."""
    _, fits = _run(0.5, new_task_at=16)
    assert fits == [6, 9, 14, 17, 21]


@pytest.mark.slow
def test_fit_from_last_fits_every_step_to_about_the_same_hyperparameters():
    cold, _ = _run(0.0, budget=16)
    warm, fits = _run(0.0, budget=16, fit_from_last=True)
    assert fits == list(range(6, 16))
    ls = [a._model.covar_module.lengthscale.detach().numpy() for a in (cold, warm)]
    assert not np.array_equal(*ls)  # another start of L-BFGS ...
    np.testing.assert_allclose(*ls, rtol=0.1)  # ... to about the same optimum


def _updates(agent: agents.Agent, budget: int) -> tuple[list[int], list[float]]:
    """Toy run as :func:`_run` on ``agent``; the told count held by the GP at each ask, and the actions."""
    agent.setup(gym.spaces.Box(-1, 1, (1,)), gym.spaces.Box(-1, 1, (2,)))
    held, actions = [], []
    for n in range(budget):
        task = (-0.8, 0.8)[n % 2]
        a = agent.ask(1, np.array([[0.1, task]]))[0]
        held.append(agent._n_fitted)
        actions.append(float(a[0]))
        agent.tell([a], [-1.0 - float((a[0] - 0.3 - 0.2 * task) ** 2)])
    return held, actions


@pytest.mark.slow
def test_update_every_holds_the_gp_for_that_many_trials_and_is_deterministic():
    make = lambda: agents.make("cbo", seed=3, n_initial_points=4, update_every=3, refit_growth=0.5)
    held, actions = _updates(make(), 13)
    # Sobol for the first 4 asks, then the GP takes the told trials at 4, 7 and 10 (3 new each time)
    assert held == [-1] * 4 + [4, 4, 4, 7, 7, 7, 10, 10, 10]
    assert _updates(make(), 13) == (held, actions)  # the same seed, the same trials
    agent = make()
    _updates(agent, 13)
    agent.recommend(np.array([0.1, 0.8]))
    assert agent._n_fitted == 13  # recommend uses every told trial
    _, every = _updates(agents.make("cbo", seed=3, n_initial_points=4, refit_growth=0.5), 13)
    assert every[:5] == actions[:5] and every[5:] != actions[5:]  # the same until the held GP differs


def test_update_every_is_a_positive_integer():
    from exo_gym.errors import ArgumentError

    with pytest.raises(ArgumentError, match="update_every"):
        agents.make("cbo", update_every=0)
