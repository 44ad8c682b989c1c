"""Pinned episodes: seeded env episodes (strategies 3 and 6, log-normal noise, the metabolic and torque
measurements, a shipped task, a scaled task, a suite and a uniform task distribution) and a few
``evaluate`` results, recorded before the Task / trial-configuration / measurement redesign of issue
21 and compared exactly: rewards, observations and every info value, bit for bit.

``tests/data/pinned_episodes.json`` was written by this file's cases on the tree before the redesign
(commit b2c4dba); only the way the env and the trials are constructed may change here."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import exo_gym
from exo_gym.measurement import LogNormalCost
from exo_gym.tasks import get_task
from exo_gym.trial import evaluate
from exo_gym.trial_config import TrialConfig

PINNED = json.loads((Path(__file__).parent / "data" / "pinned_episodes.json").read_text())

CASES = {
    "s3": dict(strategy=3),
    "s6": dict(strategy=6, trial=TrialConfig(n_steps=4)),
    "noise": dict(strategy=3, measurement=LogNormalCost(0.1)),
    "metabolic": dict(strategy=3, measurement="metabolic", evaluation_time=60.0, trial=TrialConfig(n_steps=4)),
    "torque": dict(strategy=3, measurement="torque", measurement_options={"stride_noise": 0.1}),
    "task": dict(strategy=3, task="slope+0.100", trial={"n_steps": 4}),
    "scaled": dict(strategy=3, slope=0.09, mass_scale=1.2, trial=TrialConfig(n_steps=4)),
    "dist": dict(strategy=3, task_distribution="slopes", trial=TrialConfig(n_steps=4, stability=False)),
    "uniform": dict(strategy=6, task_distribution="uniform", trial=TrialConfig(method="fixed", n_steps=3, stability=False)),
}


def _plain(value):
    """The value as the JSON file holds it (lists for tuples, Infinity for inf)."""
    return json.loads(json.dumps(value, allow_nan=True))


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_env_episodes_are_unchanged(case):
    env = gym.make("exo_gym/EnergyShaping-v0", **CASES[case])
    rng = np.random.default_rng(7)
    for k, expected in enumerate(PINNED[case]):
        obs, reset_info = env.reset(seed=11 if k == 0 else None)
        a = (0.15 * rng.standard_normal(env.action_space.shape)).astype(np.float32)
        _, reward, _, _, info = env.step(a)
        assert a.tolist() == expected["action"]
        assert obs.tolist() == expected["obs"]
        assert _plain(reset_info) == expected["reset_info"]
        assert reward == expected["reward"]
        assert _plain(info) == expected["info"]


@pytest.mark.slow
def test_evaluate_results_are_unchanged():
    t = get_task("slope+0.100")
    x3 = [0.95, 0.9, 1.0, 0.95]
    got = {
        "s3": evaluate(3, x3),
        "s6_fixed": evaluate(6, exo_gym.get_strategy(6).default * 0.98 + 0.02, config=TrialConfig(method="fixed", n_steps=4)),
        "task": evaluate(3, x3, task=t, config=TrialConfig(n_steps=5, u_max=40.0)),
        "sat": evaluate(1, config=TrialConfig(u_max=15.0, max_saturation_share=1.0, stability=False)),
    }
    for name, r in got.items():
        assert _plain(r.as_info()) == PINNED["evaluate"][name], name
