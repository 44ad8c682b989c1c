"""Shared by the ``agent_*.py`` examples: parse the command line, run one agent on the env, print."""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym

import agents
import exo_gym  # noqa: F401  (registers the exo_gym/... env ids)


def run_example(name: str, doc: str, budget: int, **make_kwargs: Any) -> tuple[agents.Agent, agents.RunResult]:
    """``python examples/agent_<name>.py [--env ID] [--strategy N] [--budget N] [--seed S]``.

    ``--env`` takes any registered id, or "module:id" to import the module that registers it first
    (default ``exo_gym/EnergyShaping-v0`` with ``strategy=3``)."""
    parser = argparse.ArgumentParser(description=doc.strip().split("\n\n")[1])
    parser.add_argument("--env", default="exo_gym/EnergyShaping-v0", help="env id, or module:id")
    parser.add_argument("--strategy", type=int, default=3, help="energy-shaping strategy (Table II)")
    parser.add_argument("--budget", type=int, default=budget, help="number of walking trials")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    env = gym.make(args.env, strategy=args.strategy)
    agent = agents.make(name, **make_kwargs)
    result = agents.run(agent, env, budget=args.budget, seed=args.seed)
    print(f"{agent.name}: {result.n_trials} trials, {int((~result.feasible).sum())} infeasible, "
          f"agent time {result.agent_time:.2f} s, trial time {result.eval_time:.2f} s")
    if result.error is not None:
        raise SystemExit(f"run failed: {result.error.type}: {result.error.message}")
    best = result.best
    if best is None:
        raise SystemExit("no feasible trial")
    info = best.info
    print(f"best reward {best.reward:.4f} (passive -1): cost {info['cost']:.5g} vs passive cost "
          f"{info['passive_cost']:.5g}, reduction {100 * info['reduction']:.1f} %")
    print("best params:", ", ".join(f"{k}={v:.3f}" for k, v in best.params.items()))
    print("recommendation (action):", [round(float(x), 3) for x in result.recommendation])
    return agent, result
