"""bo (scikit-optimize) and bo-optuna (Optuna GPSampler)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import agents
from tests.toy_env import TOY_ID, ToyEnv

FAST = {"acq_optimizer": "sampling", "options": {"acq_optimizer_kwargs": {"n_points": 300}}}
#: skopt's L-BFGS acquisition optimiser on fewer candidates and starts than its 10000 and 5.
SMALL_LBFGS = {"acq_optimizer_kwargs": {"n_points": 300, "n_restarts_optimizer": 2}}


def res_agent_optimizer(res):
    return _LAST["agent"].optimizer


_LAST: dict = {}


@pytest.mark.parametrize("acq_func", ["gp_hedge", "EI"])
def test_skopt_works_with_installed_numpy_sklearn_and_warns_nothing(acq_func):
    pytest.importorskip("skopt")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _LAST["agent"] = agents.make("bo", acq_func=acq_func, n_initial_points=4, **FAST)
        res = agents.run(_LAST["agent"], gym.make(TOY_ID),
                         budget=6, seed=0, on_error="raise")
    assert res.completed and np.all(np.abs(res.actions) <= 1)
    optimizer = res_agent_optimizer(res)
    assert len(optimizer.Xi) == 6 and len(optimizer.models) == 3  # GP fitted from the 4th point on


@pytest.mark.slow
def test_skopt_lbfgs_acquisition_optimiser_and_batches():
    pytest.importorskip("skopt")
    agent = agents.make("bo", n_initial_points=3, batch_size=2, acq_func="EI", options=SMALL_LBFGS)
    res = agents.run(agent, gym.make(TOY_ID, dim=2), budget=8, seed=0, on_error="raise")
    assert agent.optimizer.acq_optimizer == "lbfgs"
    assert [e.batch for e in res.history] == [0, 0, 1, 1, 2, 2, 3, 3]
    assert len(agent.tell_times) == 4 and len(agent.optimizer.Xi) == 8
    assert len({tuple(a) for a in res.actions}) == 8  # the constant liar spreads a batch


@pytest.mark.slow
def test_skopt_algorithm2_commits_only_stable_new_bests():
    pytest.importorskip("skopt")
    env = ToyEnv()
    res = agents.run(agents.make("bo", n_initial_points=4, algorithm2=True, **FAST), env, budget=12, seed=1)
    expected, best = [], -np.inf
    for e in res.history:
        if e.feasible and e.reward > best:
            best = e.reward
            expected.append(e.index)
    assert list(res.warm_start_commits) == expected and len(env.commits) == len(expected)


def test_skopt_bad_options():
    pytest.importorskip("skopt")
    with pytest.raises(ValueError, match="acq_func"):
        agents.make("bo", acq_func="LCB")
    with pytest.raises(ValueError, match="batch_size must be 1"):
        agents.make("bo", algorithm2=True, batch_size=2)
    with pytest.raises(ValueError, match="options may only"):
        agents.make("bo", options={"base_estimator": "RF"})


@pytest.mark.slow
def test_optuna_constraint_and_batches():
    pytest.importorskip("optuna")
    pytest.importorskip("torch")
    agent = agents.make("bo-optuna", n_startup_trials=3, batch_size=2)
    res = agents.run(agent, gym.make(TOY_ID, dim=2), budget=8, seed=0, on_error="raise")
    assert [e.batch for e in res.history] == [0, 0, 1, 1, 2, 2, 3, 3]
    trials = agent.study.trials
    assert len(trials) == 8 and all(t.state.name == "COMPLETE" for t in trials)
    for t, e in zip(trials, res.history):
        assert t.value == e.reward
        assert dict(t.constraints) == {"feasible": 0.0 if e.feasible else 1.0}
    np.testing.assert_array_equal(res.history[0].action, [0, 0])  # x0: the passive gait first


def test_skopt_gets_the_fast_settings_and_keeps_its_gp_otherwise():
    pytest.importorskip("skopt")
    from agents.benchmark.config import FAST_BO

    space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    default = agents.make("bo")
    default.setup(space, None, seed=0, budget=20)
    fast = agents.make("bo", **FAST_BO)
    fast.setup(space, None, seed=0, budget=20)
    d, f = default.optimizer, fast.optimizer
    assert (d.acq_optimizer, d.n_points, d.base_estimator_.n_restarts_optimizer) == ("lbfgs", 10000, 2)
    assert (f.acq_optimizer, f.n_points, f.base_estimator_.n_restarts_optimizer) == ("sampling", 5000, 0)
    for key in ("kernel", "noise", "normalize_y"):  # otherwise skopt's own GP: same kernel, noise and scaling
        assert repr(f.base_estimator_.get_params()[key]) == repr(d.base_estimator_.get_params()[key])
    assert fast.options["gp_restarts"] == 0 and default.options["gp_restarts"] is None
    fast = agents.make("bo", **(FAST_BO | {"n_initial_points": 3}))
    res = agents.run(fast, gym.make(TOY_ID, dim=3), budget=8, seed=0, on_error="raise")  # fits and asks
    models = fast.optimizer.models
    assert res.completed and len(models) == 8 - 3 + 1  # a GP fitted on every tell from the 3rd point on
    assert all(m.n_restarts_optimizer == 0 and hasattr(m, "kernel_") for m in models)
    with pytest.raises(ValueError, match="gp_restarts"):
        agents.make("bo", gp_restarts=-1)


def test_skopt_warm_start_fits_each_gp_from_the_previous_one():
    pytest.importorskip("skopt")
    from skopt.learning.gaussian_process.kernels import WhiteKernel

    from agents.benchmark.config import WARM_BO

    warm = agents.make("bo", n_initial_points=3, **WARM_BO, options=SMALL_LBFGS)  # the GP fits are the point
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = agents.run(warm, gym.make(TOY_ID, dim=3), budget=10, seed=0, on_error="raise")
    models = warm.optimizer.models
    assert res.completed and len(models) == 10 - 3 + 1 and warm.options["gp_warm_start"] is True
    # the next fit starts from the last fitted kernel, with its noise level put back
    last, start = models[-1], warm.optimizer.base_estimator_.kernel
    np.testing.assert_allclose(start.k1.theta, last.kernel_.k1.theta)
    assert isinstance(start.k2, WhiteKernel) and start.k2.noise_level == pytest.approx(last.noise_)
    for prev, m in zip(models, models[1:]):
        # one noise term (skopt did not add a second), and the fit ended no lower than where it started
        assert repr(m.kernel_).count("WhiteKernel") == 1 and m.n_restarts_optimizer == 0
        theta0 = np.append(prev.kernel_.k1.theta, np.log(prev.noise_))
        assert m.log_marginal_likelihood(theta0) <= m.log_marginal_likelihood_value_ + 1e-6
    with pytest.raises(ValueError, match="gp_warm_start"):
        agents.make("bo", gp_warm_start="yes")


def test_skopt_memo_gp_proposes_exactly_what_skopt_proposes(monkeypatch):
    """The GP that remembers its candidate prediction changes no proposal: a plain skopt Optimizer, asked
    for one point at a time and told the same values, asks the same points; and the candidates are
    predicted once per tell, not thrice."""
    skopt = pytest.importorskip("skopt")
    from skopt.learning import GaussianProcessRegressor

    n_points, restarts = 300, 2  # skopt's defaults are 10000 candidates and 5 L-BFGS starts: the same path
    calls: list[int] = []
    plain_predict = GaussianProcessRegressor.predict

    def counting(self, X, *args, **kwargs):
        if getattr(X, "shape", (0,))[0] == n_points:
            calls.append(1)
        return plain_predict(self, X, *args, **kwargs)

    monkeypatch.setattr(GaussianProcessRegressor, "predict", counting)
    agent = agents.make("bo", n_initial_points=3, x0=False, reward_floor=None,
                        options={"acq_optimizer_kwargs": {"n_points": n_points, "n_restarts_optimizer": restarts}})
    res = agents.run(agent, gym.make(TOY_ID, dim=2), budget=6, seed=3, on_error="raise")
    assert res.completed
    n_gp_tells = len(agent.optimizer.models)
    assert n_gp_tells == 6 - 3 + 1 and len(calls) == n_gp_tells  # gp_hedge's 3 acquisitions, 1 prediction
    calls.clear()
    space = gym.make(TOY_ID, dim=2).action_space
    plain = skopt.Optimizer([(float(lo), float(hi)) for lo, hi in zip(space.low, space.high)], base_estimator="GP",
                            acq_func="gp_hedge", acq_optimizer="lbfgs", n_initial_points=3,
                            initial_point_generator="random", random_state=3,
                            acq_optimizer_kwargs={"n_points": n_points, "n_restarts_optimizer": restarts})
    monkeypatch.setattr(GaussianProcessRegressor, "predict", plain_predict)
    for x_told, y_told, e in zip(agent.optimizer.Xi, agent.optimizer.yi, res.history, strict=True):
        # the env evaluates float32 actions; the agent told skopt what was evaluated
        np.testing.assert_array_equal(np.asarray(plain.ask(), dtype=e.action.dtype), e.action)
        plain.tell(x_told, y_told)


def test_skopt_compare_variants_are_checked_before_anything_runs(capsys):
    from agents.benchmark.skopt_compare import VARIANTS, compare, parse_variants
    from agents.cli import main

    assert parse_variants("default,warm") == ("default", "warm") and set(VARIANTS) == {"default", "fast", "warm"}
    with pytest.raises(ValueError, match=r"unknown variants \['hot'\]"):
        compare(("3",), (0,), 5, ("default", "hot"))
    assert main(["skopt-compare", "--variants", "default,hot", "--budget", "5"]) == 2
    assert "unknown variant 'hot'; known: default, fast, warm" in capsys.readouterr().err
