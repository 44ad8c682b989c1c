"""The Gymnasium environment: registration, the env checkers, determinism, pickling, vector envs."""

import pickle
import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import exo_gym
from exo_gym.env import EnergyShapingEnv
from exo_gym.measurement import LogNormalCost
from exo_gym.tasks import FEATURES
from exo_gym.trial_config import TrialConfig

FAST = TrialConfig(n_steps=2, stability=False)


@pytest.mark.parametrize("env_id", exo_gym.ENV_IDS)
def test_check_env_passes_for_every_registered_id(env_id):
    env = gym.make(env_id, trial=FAST, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught]  # no warning at all: the allow-list is empty
    assert env.unwrapped.strategy.name == ("6" if env_id.endswith("EnergyShaping-v0") else env_id.split("-S")[1][0])


def test_sb3_check_env():
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker", reason="stable-baselines3 not installed")
    env = EnergyShapingEnv(strategy=3, trial=FAST)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_env_checker.check_env(env, warn=True)
    assert not [str(w.message) for w in caught if "stable_baselines3" in (w.filename or "")]


def test_one_step_episode_contract():
    env = gym.make("exo_gym/EnergyShaping-v0", strategy=3)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (len(FEATURES),) and env.observation_space.contains(obs)
    assert env.action_space.dtype == np.float32 and env.action_space.shape == (4,)
    a = env.unwrapped.params_to_action([1.0, 1.0, 1.0, 1.0])  # no shaping
    obs2, reward, terminated, truncated, info = env.step(a)
    assert terminated is True and truncated is False
    assert reward == pytest.approx(-1.0, abs=1e-6) and info["feasible"] is True
    np.testing.assert_array_equal(obs, obs2)
    with pytest.raises(RuntimeError, match="call reset"):
        env.unwrapped.step(a)


def test_reward_is_minus_normalised_cost():
    env = gym.make("exo_gym/EnergyShaping-S3-v0")
    env.reset(seed=0)
    x = np.array([0.95, 0.9, 1.0, 0.95])
    _, reward, _, _, info = env.step(env.unwrapped.params_to_action(x))
    assert info["feasible"]
    assert reward == pytest.approx(-info["cost"] / info["passive_cost"])
    assert reward == pytest.approx(info["reduction"] - 1.0)
    np.testing.assert_allclose(list(info["params"].values()), x, rtol=1e-6)
    r2, _info2 = env.unwrapped.evaluate_params(x)
    assert r2 == pytest.approx(reward, rel=1e-6)


def test_seeded_determinism_including_noise():
    def run():
        env = gym.make("exo_gym/EnergyShaping-S4-v0", measurement=LogNormalCost(0.05))
        env.reset(seed=123)
        out = env.step(np.full(4 + 1, 0.1, dtype=np.float32))
        return out[1], out[4]

    (r1, i1), (r2, i2) = run(), run()
    assert r1 == r2 and i1 == i2
    assert i1["measured_cost"] != i1["cost"]  # the noise acted


def test_bad_actions_get_clear_errors_or_a_documented_clip():
    env = gym.make("exo_gym/EnergyShaping-S2-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step(np.zeros(3, dtype=np.float32))
    _, _, _, _, info = env.step(np.array([3.0, 0.0], dtype=np.float32))
    assert info["action_clipped"] is True and info["params"]["k4"] == pytest.approx(1.25)


def test_bad_kwargs():
    with pytest.raises(ValueError, match="has no free parameters"):
        EnergyShapingEnv(strategy=1)
    with pytest.raises(ValueError, match=r"slope must be in \[0.08, 0.105\]"):
        EnergyShapingEnv(slope=0.3)
    with pytest.raises(ValueError, match="unknown task variable"):
        EnergyShapingEnv(task_distribution={"gravity": (9, 10)})
    with pytest.raises(ValueError, match="render_mode"):
        EnergyShapingEnv(render_mode="video")


def test_task_distribution_samples_from_np_random():
    env = gym.make("exo_gym/EnergyShaping-S3-v0", task_distribution={"mass_scale": (0.8, 1.2)})
    o1, i1 = env.reset(seed=7)
    o2, i2 = env.reset(seed=7)
    o3, i3 = env.reset(seed=8)
    np.testing.assert_array_equal(o1, o2)
    assert i1["task"] == i2["task"] != i3["task"]
    mass = env.unwrapped.features["mass"]
    scale = float(re.search(r"mass_scale=([0-9.]+)", i3["task"]).group(1))
    assert 0.8 <= scale <= 1.2 and mass == pytest.approx(scale * 60.75, rel=1e-6)
    _, reward, _, _, info = env.step(env.unwrapped.params_to_action([1.0, 1.0, 1.0, 1.0]))
    assert info["feasible"] and reward == pytest.approx(-1.0, abs=1e-6)


def test_warm_start_uses_the_last_feasible_state():
    env = gym.make("exo_gym/EnergyShaping-S3-v0", warm_start=True, trial=TrialConfig(n_steps=3))
    env.reset(seed=0)
    a = env.unwrapped.params_to_action([0.95, 0.9, 1.0, 0.95])
    env.step(a)
    start = env.unwrapped._start
    assert start is not None and np.all(np.isfinite(start))
    env.reset()
    assert env.unwrapped._start is start  # kept across episodes
    env.reset(seed=0)
    assert env.unwrapped._start is None  # a seeded reset starts over


def test_pickle_round_trip():
    env = gym.make("exo_gym/EnergyShaping-S3-v0", trial=TrialConfig(n_steps=2))
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env))
    a = np.zeros(4, dtype=np.float32)
    clone.reset(seed=0)
    env.reset(seed=0)
    assert clone.step(a)[1] == env.step(a)[1]


def test_render_rgb_array():
    env = gym.make("exo_gym/EnergyShaping-S3-v0", render_mode="rgb_array", trial=TrialConfig(n_steps=2))
    env.reset(seed=0)
    env.step(np.zeros(4, dtype=np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.min() < 100 < frame.max()  # something is drawn on the white background


def test_metadata():
    env = gym.make("exo_gym/EnergyShaping-v0")
    assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert set(env.metadata["render_modes"]) == {"human", "rgb_array"} and env.metadata["render_fps"] > 0


@pytest.mark.parametrize("mode, context", [("sync", None), pytest.param("async", None, marks=pytest.mark.slow),
                                           pytest.param("async", "spawn", marks=pytest.mark.slow)])
def test_make_vec_same_step(mode, context):
    vector_kwargs = {"autoreset_mode": AutoresetMode.SAME_STEP}
    if context:
        vector_kwargs["context"] = context  # workers started fresh: the env must import and unpickle there
    envs = gym.make_vec("exo_gym/EnergyShaping-S3-v0", num_envs=2, vectorization_mode=mode,
                        vector_kwargs=vector_kwargs, trial=FAST)
    try:
        obs, _ = envs.reset(seed=0)
        assert obs.shape == (2, len(FEATURES))
        actions = np.array([[0, 0, 0, 0], [-0.2, -0.4, 0, -0.2]], dtype=np.float32)
        for _ in range(2):  # every step is a full batch of trials (autoreset in the same step)
            obs, rewards, term, trunc, _infos = envs.step(actions)
            assert rewards.shape == (2,) and term.all() and not trunc.any()
            assert np.all(np.isfinite(rewards)) and rewards[0] != rewards[1]
    finally:
        envs.close()


@pytest.mark.slow
def test_fresh_interpreter_make_without_import():
    code = (
        "import gymnasium as gym; env = gym.make('exo_gym:exo_gym/EnergyShaping-v0', trial={'n_steps': 2, 'stability': False}); "
        "o, _ = env.reset(seed=0); r = env.step(env.action_space.sample())[1]; print(env.action_space.shape, r)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("(24,)")
