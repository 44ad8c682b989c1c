"""What the hostile-user probe (``tools/probe.py``, issue 23) found in the library and that is now refused,
naming the argument: a task's meta and record, a trial's start, guess, params and gains, an unknown field of
``TrialConfig.replace``, agents' bool and dict options and the adaptive agent's evaluation times."""

from __future__ import annotations

import numpy as np
import pytest

import agents
from exo_gym.errors import ArgumentError, ArgumentTypeError
from exo_gym.measurement import MAX_EVALUATION_TIME
from exo_gym.tasks import Task, get_task
from exo_gym.trial import evaluate
from exo_gym.trial_config import TrialConfig
from exo_gym.validation import mapping


def _task(**changes) -> Task:
    t = get_task("slope+0.000")
    kw = {"name": "probe-task", "kind": "user", "subject": "model", "params": t.params, "gains": t.gains,
          "state": np.array(t.state), "speed": t.speed, "period": t.period, "step_length": t.step_length,
          "max_abs_eig": t.max_abs_eig, "meta": dict(t.meta)}
    kw.update(changes)
    return Task(**kw)


@pytest.mark.parametrize("meta, error, key", [
    ({"mass": "heavy"}, ArgumentTypeError, "mass"),
    ({"height": float("nan")}, ArgumentError, "height"),
    ({"weak_factor": float("inf")}, ArgumentError, "weak_factor"),
    ({"setpoint_change": [0.1]}, ArgumentTypeError, "setpoint_change"),
    ({"weak_joint": "elbow"}, ArgumentError, "weak_joint"),
])
def test_a_task_s_meta_numbers_and_weak_joint_are_checked(meta, error, key):
    with pytest.raises(error, match=rf"task 'probe-task': meta\['{key}'\]"):
        _task(meta={**get_task("slope+0.000").meta, **meta})


def test_a_task_s_meta_may_hold_none_and_a_user_s_own_keys():
    t = _task(meta={"height": None, "weak_joint": None, "lab": "probe", "trial_count": 3})
    assert t.meta["lab"] == "probe"
    assert t.features() == get_task("slope+0.000").features()


def test_every_shipped_task_still_loads():
    from exo_gym.tasks import suite

    assert len(suite("all")) > 0


@pytest.mark.parametrize("record", ["x", 3, None, ["name"]])
def test_a_task_record_must_be_a_dict(record):
    with pytest.raises(ArgumentTypeError, match="task record must be a dict"):
        Task.from_record(record)


@pytest.mark.parametrize("name, value, error, match", [
    ("start", np.full(16, np.nan), ArgumentError, "start must be finite"),
    ("start", np.zeros(3), ArgumentError, r"start must have shape \(16,\)"),
    ("start", "x", ArgumentTypeError, "start"),
    ("start", np.r_[1.0, np.zeros(15)], ArgumentError, r"start\[0, 1, 8, 9\]"),
    ("guess", np.zeros(3), ArgumentError, r"guess must have shape \(16,\)"),
    ("guess", np.full(16, np.inf), ArgumentError, "guess must be finite"),
    ("params", 3, ArgumentTypeError, "params must be an exo_gym.BipedParams"),
    ("gains", "x", ArgumentTypeError, "gains must be an exo_gym.HumanGains"),
])
def test_evaluate_names_a_bad_state_or_body(name, value, error, match):
    with pytest.raises(error, match=match):
        evaluate(2, **{name: value})


def test_evaluate_from_the_nominal_state_given_as_start_is_the_default_trial():
    t = get_task("slope+0.000")
    a = evaluate(2, task=t)
    b = evaluate(2, task=t, start=list(t.gait().state))
    assert a.score == b.score and a.cost == b.cost


def test_trial_config_replace_names_an_unknown_field():
    with pytest.raises(ArgumentError, match="unknown field.*'bogus'"):
        TrialConfig().replace(bogus=1)
    assert TrialConfig().replace(n_steps=12).n_steps == 12


def test_mapping():
    assert mapping("o", None) == {}
    d = {"a": 1}
    assert mapping("o", d) == d and mapping("o", d) is not d
    with pytest.raises(ArgumentTypeError, match="^o must be a dict"):
        mapping("o", "x")
    with pytest.raises(ArgumentTypeError, match="^o keys must be strings"):
        mapping("o", {1: 2})


def _make(name: str, **kwargs):
    try:
        return agents.make(name, **kwargs)
    except agents.MissingDependencyError as exc:
        pytest.skip(str(exc))


@pytest.mark.parametrize("name, option, value", [
    ("cmaes", "algorithm1", "yes"), ("cmaes", "algorithm1", 2), ("bo", "algorithm2", "yes"),
    ("bo-optuna", "deterministic_objective", "yes"), ("bo-optuna", "constraints", 2),
    ("cmaes", "options", "x"), ("cmaes", "options", 3), ("ppo", "hyperparams", "x"), ("sac", "hyperparams", 3),
])
def test_agents_bool_and_dict_options_are_checked(name, option, value):
    with pytest.raises(ArgumentTypeError, match=f"^{option}"):
        _make(name, **{option: value})


@pytest.mark.parametrize("option", ["base_time", "extend_time"])
def test_adaptive_times_are_bounded_by_the_longest_evaluation_time(option):
    with pytest.raises(ArgumentError, match=f"^{option}"):
        _make("adaptive-cmaes", **{option: MAX_EVALUATION_TIME * 2})
    assert getattr(_make("adaptive-cmaes", **{option: MAX_EVALUATION_TIME}), option) == MAX_EVALUATION_TIME


def test_cmaes_names_an_unknown_cma_option_at_make():
    with pytest.raises(ArgumentError, match=r"options: unknown CMA-ES option\(s\) \['bogus_option'\]"):
        _make("cmaes", options={"bogus_option": 1})
    assert _make("cmaes", options={"CMA_diagonal": True}).cma_options == {"CMA_diagonal": True}


@pytest.mark.parametrize("name", ["ppo", "sac", "td3"])
def test_rl_agents_name_an_unknown_hyperparameter_at_make(name):
    with pytest.raises(ArgumentError, match=r"hyperparams: unknown [A-Z0-9]+ argument\(s\) \['bogus'\]"):
        _make(name, hyperparams={"bogus": 1})
    assert _make(name, hyperparams={"gamma": 0.5}).hyperparams["gamma"] == 0.5


@pytest.mark.parametrize("name, kwargs, match", [
    ("random", {"batch_size": 10**9}, r"^batch_size must be an integer in \[1, 10000\]"),
    ("bo-optuna", {"batch_size": 10**9}, r"^batch_size must be an integer in \[1, 10000\]"),
    ("cmaes", {"popsize": 10**9}, r"^popsize must be an integer in \[2, 10000\]"),
    ("cmaes", {"sigma0": 1e300}, r"^sigma0 must be in \(0, 2\]"),
    ("cmaes", {"sigma0": 0.0}, r"^sigma0 must be in \(0, 2\]"),
    ("ccmaes", {"popsize": 10**9}, r"^popsize must be an integer in \[2, 10000\]"),
    ("ccmaes", {"sigma0": float("inf")}, r"^sigma0 must be finite"),
    ("ppo", {"hyperparams": {"n_steps": 0}}, r"^hyperparams\['n_steps'\] must be an integer in \[2, 10000\]"),
    ("ppo", {"hyperparams": {"batch_size": 1}}, r"^hyperparams\['batch_size'\] must be an integer in \[2, 10000\]"),
    ("ppo", {"hyperparams": {"learning_rate": -1}}, r"^hyperparams\['learning_rate'\] must be in \(0, 1\]"),
    ("sac", {"hyperparams": {"batch_size": 0}}, r"^hyperparams\['batch_size'\] must be an integer in \[1, 10000\]"),
    ("sac", {"hyperparams": {"train_freq": 0}}, r"^hyperparams\['train_freq'\] must be an integer in \[1, 10000\]"),
    ("td3", {"hyperparams": {"tau": 0.0}}, r"^hyperparams\['tau'\] must be in \(0, 1\]"),
    ("td3", {"hyperparams": {"buffer_size": 10**9}}, r"^hyperparams\['buffer_size'\]"),
])
def test_agents_sizes_and_steps_are_bounded_at_make(name, kwargs, match):
    with pytest.raises(ArgumentError, match=match):
        _make(name, **kwargs)


@pytest.mark.parametrize("name, kwargs", [
    ("random", {"batch_size": 10_000}), ("cmaes", {"sigma0": 2.0}), ("cmaes", {"popsize": 6}),
    ("cmaes", {"sigma0": 0.15}), ("ccmaes", {"sigma0": 0.3, "popsize": 10_000}),
    ("sac", {"hyperparams": {"ent_coef": "auto", "learning_rate": 1.0}}),
])
def test_agents_bounds_keep_the_presets_and_sb3_s_own_forms(name, kwargs):
    options = _make(name, **kwargs).options
    for key, value in kwargs.items():
        if key == "hyperparams":
            assert value.items() <= options["hyperparams"].items()
        else:
            assert options[key] == value


def test_ppo_takes_a_learning_rate_schedule():
    def schedule(progress: float) -> float:
        return 1e-3 * progress

    assert _make("ppo", hyperparams={"learning_rate": schedule}).hyperparams["learning_rate"] is schedule


@pytest.mark.parametrize("env", ["env", None, 3])
def test_run_names_an_env_that_is_not_one(env):
    with pytest.raises(ArgumentTypeError, match=r"^env must be a gymnasium\.Env .* got (str|NoneType|int)"):
        agents.run(agents.make("random"), env, budget=2)


@pytest.mark.parametrize("address", ["nope://x", "", "tcp://127.0.0.1:notaport", "tcp://a b:1"])
def test_a_bad_scheduler_address_is_refused_before_anything_is_stored(address, tmp_path, capsys):
    from agents.benchmark.executor import make_executor
    from agents.cli import main

    with pytest.raises(ArgumentError, match=r"^scheduler must be a Dask scheduler address"):
        make_executor(scheduler=address)
    out = tmp_path / "store"
    assert main(["bench", "optimisers", "--scheduler", address, "--budget", "2", "--seeds", "1",
                 "--agents", "random", "--out", str(out)]) == 2
    assert "scheduler must be a Dask scheduler address" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "127.0.0.1:8786", "tls://sched.example.org:8786",
                                     "tcp://[::1]:8786", "scheduler"])
def test_a_scheduler_address_of_dask_s_forms_is_taken(address):
    from agents.benchmark.executor import DaskExecutor

    assert DaskExecutor(address).scheduler == address


@pytest.mark.parametrize("name", ["bo", "cbo"])
@pytest.mark.parametrize("floor", [0.0, 1.0])
def test_a_reward_floor_at_or_above_every_reward_is_refused(name, floor):
    with pytest.raises(ArgumentError, match=r"^reward_floor must be in \(-inf, 0\), got"):
        _make(name, reward_floor=floor)
    assert _make(name, reward_floor=-1.5).reward_floor == -1.5
