"""exo-gym speed's issue-16 figures: the env trial by method against MuJoCo, in one loop."""

import importlib.util
import math

from exo_gym.speed import env_vs_mujoco


def test_env_trial_by_method_and_mujoco_in_one_loop():
    out = env_vs_mujoco(1)  # one timed round after the warm-up: the same figures
    assert out["steps newton"] < out["steps fixed"] == 22  # 10 steps + 12 for the Jacobian
    assert out["newton"] > 0 and out["fixed"] > 0  # times: compared by exo-gym speed, not asserted
    has_mujoco = importlib.util.find_spec("mujoco") is not None and importlib.util.find_spec("imageio") is not None
    assert math.isfinite(out["mujoco"]) == has_mujoco
