"""
Compare two optimisers on one strategy
======================================

Run random search and CMA-ES for the same budget and seed on strategy 3 and draw the best torque
reduction found so far against the trials walked: the convergence curve of the benchmark's report, for
one run each. Swap in your own agent's name (see the tutorial "Plug in your own optimiser").

Run: ``python examples/plot_compare_agents.py [--budget N] [--seed S]``
"""

import argparse

import gymnasium as gym
import matplotlib.pyplot as plt
import numpy as np

import agents
import exo_gym  # noqa: F401  (registers the exo_gym/... env ids)


def best_so_far(result: agents.RunResult) -> np.ndarray:
    """(n,) the best feasible torque reduction [%] after each trial (0 before the first feasible one)."""
    reduction = [100 * ev.info["reduction"] if ev.feasible else 0.0 for ev in result.history]
    return np.maximum.accumulate(np.maximum(reduction, 0.0))


def main() -> None:
    parser = argparse.ArgumentParser(description="Random search against CMA-ES on strategy 3.")
    parser.add_argument("--budget", type=int, default=24, help="walking trials per agent (default 24)")
    parser.add_argument("--seed", type=int, default=0, help="seed of both runs")
    args = parser.parse_args()
    if args.budget < 1:
        parser.error(f"--budget must be >= 1, got {args.budget}")
    env = gym.make("exo_gym/EnergyShaping-v0", strategy=3)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name in ("random", "cmaes"):
        result = agents.run(agents.make(name), env, budget=args.budget, seed=args.seed)
        curve = best_so_far(result)
        best = result.best
        cost = best.info["cost"] if best is not None else float("inf")
        print(f"{name}: {result.n_trials} trials, {int(result.feasible.sum())} feasible, "
              f"best reduction {curve[-1]:.1f} %, its cost {cost:.5g}")
        ax.step(np.arange(1, len(curve) + 1), curve, where="post", label=name)
    ax.set(xlabel="trials walked", ylabel="best torque reduction so far [%]", title="strategy 3, one seed")
    ax.legend()
    fig.tight_layout()
    plt.show()


if __name__ == "__main__":
    main()
