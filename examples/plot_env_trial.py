"""
One trial of the Gymnasium environment
======================================

Make the env, walk one trial at a random strategy-3 action and at the passive action, and draw the
scored step of each (``render_mode="rgb_array"``: a stick figure of the biped).

Run: ``python examples/plot_env_trial.py [--strategy N] [--seed S]``
"""

import argparse

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np

import exo_gym  # noqa: F401  (registers the exo_gym/... env ids)


def main() -> None:
    parser = argparse.ArgumentParser(description="One trial of the env, drawn.")
    parser.add_argument("--strategy", type=int, default=3, help="energy-shaping strategy (Table II, default 3)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the env and of the random action")
    args = parser.parse_args()
    env = gym.make("exo_gym/EnergyShaping-v0", strategy=args.strategy, render_mode="rgb_array")
    env.action_space.seed(args.seed)
    actions = {"passive (action 0)": np.zeros(env.action_space.shape, dtype=np.float32),
               "a random action": env.action_space.sample()}
    fig, axes = plt.subplots(1, len(actions), figsize=(9, 4))
    for ax, (name, action) in zip(axes, actions.items()):
        env.reset(seed=args.seed)
        _, reward, _, _, info = env.step(action)
        print(f"{name}: reward {reward:.4f}, feasible {info['feasible']}, cost {info['cost']:.5g}, "
              f"reduction {info['reduction']:.4f}, {info['reason']}")
        ax.imshow(env.render())
        ax.set_title(f"{name}\nreward {reward:.3f}", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    plt.show()


if __name__ == "__main__":
    main()
