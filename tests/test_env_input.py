"""Hostile and careless input to the env: every bad action or kwarg is a ValueError or TypeError that
names the argument, raised before anything is simulated; real numbers of any numpy kind are accepted;
measurement noise never makes a reward positive."""

from __future__ import annotations

import inspect
import math
from collections import Counter
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import exo_gym  # noqa: F401  (registers the ids)
from exo_gym import env as env_module
from exo_gym.env import EnergyShapingEnv
from exo_gym.measurement import MAX_NOISE, LogNormalCost
from exo_gym.trial import evaluate
from exo_gym.trial_config import MAX_STEPS, TrialConfig

D = 2  # strategy 2: the cheapest env (2 parameters)
FAST = {"trial": TrialConfig(n_steps=2, stability=False)}


def _position(rng: np.random.Generator) -> int:
    return int(rng.integers(D))


def _with(rng: np.random.Generator, value: Any) -> list[Any]:
    """A valid-looking action list with one entry replaced by ``value``."""
    out: list[Any] = rng.uniform(-1, 1, D).tolist()
    out[_position(rng)] = value
    return out


def _non_finite(rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(-1, 1, D).astype(rng.choice([np.float16, np.float32, np.float64]))
    a[_position(rng)] = rng.choice([np.nan, np.inf, -np.inf])
    return a


def _wrong_shape(rng: np.random.Generator) -> Any:
    shape = [(), (D + 1,), (D - 1,), (0,), (1, D), (D, D), (D, 1), (3 * D,)][int(rng.integers(8))]
    a = rng.uniform(-1, 1, shape)
    return a if rng.random() < 0.5 else a.tolist()


#: Makers of bad actions, by the problem they have (each gets a seeded generator).
BAD_ACTIONS: dict[str, Callable[[np.random.Generator], Any]] = {
    "overflowing int": lambda rng: _with(rng, int(rng.choice([1, -1])) * 10 ** int(rng.integers(309, 5000))),
    "datetime64": lambda rng: np.array(rng.integers(0, 10**6, D), dtype="datetime64[s]"),
    "timedelta64": lambda rng: np.array(rng.integers(-5, 5, D), dtype="timedelta64[ms]"),
    "structured": lambda rng: np.zeros(D, dtype=[("a", "f8"), ("b", "i4")]),
    "string": lambda rng: "".join(rng.choice(list("0.1-e abc"), int(rng.integers(0, 8)))),
    "numeric strings": lambda rng: [f"{v:.3f}" for v in rng.uniform(-1, 1, D)],
    "numeric string array": lambda rng: np.array([f"{v:.3f}" for v in rng.uniform(-1, 1, D)]),
    "bytes": lambda rng: b"\x00" * int(rng.integers(0, 16)),
    "bool list": lambda rng: [bool(b) for b in rng.integers(0, 2, D)],
    "bool array": lambda rng: rng.integers(0, 2, D).astype(bool),
    "one bool": lambda rng: _with(rng, bool(rng.integers(2))),
    "numpy bool": lambda rng: _with(rng, np.bool_(rng.integers(2))),
    "complex array": lambda rng: rng.uniform(-1, 1, D) + 1j * rng.uniform(-1, 1, D),
    "complex, zero imaginary": lambda rng: rng.uniform(-1, 1, D).astype(np.complex128),
    "one complex": lambda rng: _with(rng, complex(rng.uniform(-1, 1), 0.0)),
    "dict": lambda rng: {i: float(v) for i, v in enumerate(rng.uniform(-1, 1, D))},
    "generator": lambda rng: (float(v) for v in rng.uniform(-1, 1, D)),
    "set": lambda rng: set(rng.uniform(-1, 1, D).tolist()),
    "object array": lambda rng: np.array(rng.uniform(-1, 1, D).tolist(), dtype=object),
    "non-finite": _non_finite,
    "nan in a list": lambda rng: _with(rng, float(rng.choice([math.nan, math.inf, -math.inf]))),
    "wrong shape": _wrong_shape,
    "ragged": lambda rng: [[0.1] * int(rng.integers(1, 4)), [0.2] * int(rng.integers(4, 6))],
    "None": lambda rng: None,
    "None inside": lambda rng: _with(rng, None),
    "an object": lambda rng: object(),
}


@pytest.fixture(scope="module")
def env():
    e = gym.make("exo_gym/EnergyShaping-S2-v0", **FAST)
    e.reset(seed=0)
    return e


def test_a_thousand_bad_actions_raise_only_value_or_type_errors_naming_action():
    env = gym.make("exo_gym/EnergyShaping-S2-v0", **FAST)
    env.reset(seed=0)
    rng = np.random.default_rng(2026)
    kinds = list(BAD_ACTIONS)
    other: list[str] = []
    accepted: list[str] = []
    unnamed: list[str] = []
    seen: Counter[str] = Counter()
    for _ in range(1000):
        kind = kinds[int(rng.integers(len(kinds)))]
        seen[kind] += 1
        try:
            env.step(BAD_ACTIONS[kind](rng))
        except (ValueError, TypeError) as exc:
            if not str(exc).startswith("action"):
                unnamed.append(f"{kind}: {exc}")
        except Exception as exc:  # what this test is about: any other exception is a failure
            other.append(f"{kind}: {type(exc).__name__}: {exc}")
        else:
            accepted.append(kind)
            env.reset()
    assert not other, other[:5]
    assert not accepted, Counter(accepted)
    assert not unnamed, unnamed[:5]
    assert set(seen) == set(kinds)  # every kind was drawn
    assert env.unwrapped.last_trial is None  # nothing was simulated: the checks come first


@pytest.mark.parametrize(
    "action",
    [
        [1, -1],  # Python ints
        np.array([1, 0], dtype=np.int8),
        np.array([0.5, -0.25], dtype=np.float16),
        [np.float32(0.5), np.float64(-0.25)],
        (np.uint8(1), np.int64(0)),
    ],
    ids=["ints", "int8", "float16", "numpy scalars", "tuple"],
)
def test_real_actions_of_any_numpy_kind_are_accepted(env, action):
    expected = np.asarray(action, dtype=np.float64)
    np.testing.assert_array_equal(env.unwrapped.action_to_params(action), env.unwrapped.action_to_params(expected))
    env.reset()
    _, reward, terminated, _, info = env.step(action)
    assert terminated and math.isfinite(reward) and info["action_clipped"] is False
    np.testing.assert_allclose(list(info["params"].values()), env.unwrapped.action_to_params(expected), rtol=1e-12)


def test_out_of_box_finite_actions_are_clipped_and_flagged(env):
    env.reset()
    _, _, _, _, info = env.step([10**300, np.float16(-7)])  # a huge but float-representable int
    assert info["action_clipped"] is True
    assert info["params"]["k4"] == pytest.approx(1.25) and info["params"]["mu_bar"] == pytest.approx(0.4)


def test_a_number_is_an_action_when_the_strategy_has_one_parameter():
    from exo_gym.strategies import Strategy

    one = Strategy("k4 only", "a one-parameter test strategy", "K1", (3,))
    e = EnergyShapingEnv(strategy=one, **FAST)
    assert e.action_space.shape == (1,)
    np.testing.assert_array_equal(e.action_to_params(np.float32(1.0)), [1.25])
    np.testing.assert_array_equal(e.action_to_params(-1), [0.75])
    with pytest.raises(TypeError, match="^action"):
        e.action_to_params(True)


#: Every constructor argument with values that must be refused at construction (gym.make).
BAD_KWARGS: dict[str, list[Any]] = {
    "strategy": [1, 0, 9, "9", 3.0, True, None, [3], {"a": 1}, 10**400],
    "slope": ["0.095", True, math.nan, math.inf, 0.3, -0.095, 10**400, 1j, [0.095]],
    "mass_scale": ["1", np.bool_(True), math.nan, 0.0, 2.0, 10**400, np.complex64(1)],
    "leg_scale": ["1.0", True, math.inf, 0.5, 10**400, np.datetime64(1, "s")],
    "task": ["no-such-task", "", 3, True, ["paper"], {"name": "paper"}],
    "task_distribution": [
        "normal", "", 0.1, [("slope", (0.08, 0.1))], {}, {"gravity": (9, 10)}, {1: (0.08, 0.1)},
        {"slope": 0.09}, {"slope": (0.08,)}, {"slope": (0.08, 0.09, 0.1)}, {"slope": (0.1, 0.09)},
        {"slope": (0.0, 0.09)}, {"slope": ("0.08", 0.09)}, {"slope": (math.nan, 0.09)}, {"mass_scale": (1, 10**400)},
        {"leg_scale": None}, np.array([0.08, 0.1]),
    ],
    "trial": [
        "fast", 3, True, [("n_steps", 2)], {"n_step": 2}, {"n_steps": 0}, {"n_steps": MAX_STEPS + 1},
        {"n_steps": 2.5}, {"n_steps": "10"}, {"n_steps": 10**400}, {"u_max": 0}, {"u_max": math.nan},
        {"u_max": math.inf}, {"u_max": "50"}, {"u_max": 1j}, {"max_saturation_share": 1.5},
        {"max_saturation_share": math.nan}, {"stability": "False"}, {"stability": 0}, {"method": "Newton"},
        {"method": "fixed "}, {"method": None}, {"options": {"rtol": 1e-6}}, {1: 2},
    ],
    "warm_start": ["no", "False", "True", 0, 1, None, np.int64(1), [True]],
    "render_mode": ["video", "rgb", "", 1, True, ["human"], "HUMAN"],
    "measurement": ["metabolics", "", 1, True, ["torque"], {"torque": 1}, "TORQUE", "none", LogNormalCost],
    "evaluation_time": [60, 60.0, -1, math.nan, "60", True],  # without a measurement, any value is refused
    "measurement_options": [{"tau": 40}, "tau=40", [("tau", 40)], 1],
}


def _bad_calls() -> list[tuple[str, Any]]:
    return [(name, value) for name, values in BAD_KWARGS.items() for value in values]


@pytest.mark.filterwarnings("ignore:.*render_mode.*not in the possible render_modes")
@pytest.mark.parametrize("make", ["class", "gym.make"])
def test_bad_constructor_calls_fail_at_construction_with_the_argument_named(make):
    calls = _bad_calls()
    arguments = set(inspect.signature(EnergyShapingEnv).parameters)
    assert len(calls) >= 90 and set(BAD_KWARGS) == arguments  # every argument, a new one too
    other, accepted, unnamed = [], [], []
    for name, value in calls:
        try:
            if make == "class":
                EnergyShapingEnv(**{name: value})
            else:
                gym.make("exo_gym/EnergyShaping-v0", **{name: value})
        except (ValueError, TypeError) as exc:
            if name not in str(exc):
                unnamed.append(f"{name}={value!r}: {exc}")
        except Exception as exc:  # what this test is about: any other exception is a failure
            other.append(f"{name}={value!r}: {type(exc).__name__}: {exc}")
        else:
            accepted.append(f"{name}={value!r}")
    assert not other, other
    assert not accepted, accepted
    assert not unnamed, unnamed


def test_good_but_odd_constructor_values_are_accepted():
    e = gym.make(
        "exo_gym/EnergyShaping-v0", strategy=np.int64(3), measurement=LogNormalCost(np.float32(0.1)),
        trial={"n_steps": np.int16(3), "u_max": np.float32(40), "max_saturation_share": np.float16(0.5),
               "stability": np.bool_(False)},
        warm_start=np.bool_(True), render_mode=np.str_("rgb_array"),
        task_distribution={"slope": np.array([0.09, 0.1]), "mass_scale": [np.float32(0.9), 1]},
    ).unwrapped
    rel_std = e.measurement.rel_std
    assert e.strategy.name == "3" and rel_std == pytest.approx(0.1) and type(rel_std) is float
    t = e.trial
    assert t.n_steps == 3 and type(t.n_steps) is int and t.u_max == 40.0 and t.max_saturation_share == 0.5
    assert e.warm_start is True and t.stability is False and e.render_mode == "rgb_array"
    assert e.task_ranges == {"slope": (0.09, 0.1), "mass_scale": (pytest.approx(0.9), 1.0)}
    scaled = EnergyShapingEnv(strategy=2, mass_scale=np.float32(1.0), leg_scale=np.int64(1), trial={"n_steps": MAX_STEPS})
    assert scaled.trial.n_steps == MAX_STEPS and scaled.task.name == "scaled(slope=0.095, mass_scale=1.0, leg_scale=1.0)"


def test_reset_seed_must_be_a_non_negative_integer(env):
    env.reset(seed=np.int64(3))
    for bad in ("1", 1.5, True, -1):
        with pytest.raises((TypeError, ValueError), match="^seed"):
            env.reset(seed=bad)


def test_noisy_cost_is_log_normal_positive_with_the_given_mean_and_relative_std():
    rng = np.random.default_rng(0)
    for rel_std in (0.05, 0.2, 0.4999):
        model = LogNormalCost(rel_std)
        draws = np.array([model.measure(2.0, rng) for _ in range(100_000)])
        assert draws.min() > 0.0
        assert draws.mean() == pytest.approx(2.0, rel=3 * rel_std / math.sqrt(draws.size) + 1e-3)
        assert draws.std() / draws.mean() == pytest.approx(rel_std, rel=0.03)
        logs = np.log(draws)  # log-normal: the log is normal (skew 0) with variance log(1 + rel_std^2)
        assert logs.var() == pytest.approx(math.log1p(rel_std**2), rel=0.02)
        assert abs(np.mean((logs - logs.mean()) ** 3) / logs.std() ** 3) < 0.05


def test_noise_never_gives_a_positive_reward_at_the_largest_allowed_noise(monkeypatch):
    trial = evaluate(2, config=FAST["trial"])  # one real feasible trial, replayed for speed
    assert trial.feasible
    monkeypatch.setattr(env_module, "evaluate", lambda *args, **kwargs: trial)
    noise = np.nextafter(MAX_NOISE, 0.0)
    e = gym.make("exo_gym/EnergyShaping-S2-v0", measurement=LogNormalCost(noise), **FAST)
    rewards, measured = [], []
    for seed in range(200):
        e.reset(seed=seed)
        for _ in range(10):
            _, reward, _, _, info = e.step(e.action_space.sample())
            rewards.append(reward)
            measured.append(info["measured_cost"])
            e.reset()
    rewards_arr, measured_arr = np.array(rewards), np.array(measured)
    assert rewards_arr.max() < 0.0 and measured_arr.min() > 0.0
    assert len(set(rewards)) == len(rewards)  # the noise acted on every step
    np.testing.assert_allclose(rewards_arr, -measured_arr / trial.passive_cost)
    # the old additive model, cost * (1 + noise * z), would have gone negative in about 2 % of these steps
    assert np.std(measured_arr / trial.cost) == pytest.approx(noise, rel=0.1)


def test_evaluate_refuses_parameters_and_start_states_that_are_not_real_numbers():
    with pytest.raises(TypeError, match=r"^x\[1\] must be a real number"):
        evaluate(2, [1.0, True])
    with pytest.raises(TypeError, match="^x must hold real numbers"):
        evaluate(2, np.array([1.0 + 0j, 1.0]))
    with pytest.raises(TypeError, match="^start must hold real numbers"):
        evaluate(2, start=np.array(["0"] * 16))
    with pytest.raises(TypeError, match="^stability must be True or False"):
        TrialConfig(stability="False")
    with pytest.raises(ValueError, match=r"^n_steps must be an integer in \[1, 100\]"):
        TrialConfig(n_steps=MAX_STEPS + 1)
    with pytest.raises(TypeError, match="^config must be an exo_gym.trial_config.TrialConfig"):
        evaluate(2, config={"n_steps": 2})
