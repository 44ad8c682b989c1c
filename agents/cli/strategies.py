"""``exo-gym strategies``: what the shaping strategies of Table II reach under a simple seeded search.

Runs a (1+1)-ES with the 1/5 success rule (exo_gym.strategy_search.one_plus_one) on every strategy and
prints the best torque reduction of each, the paper's qualitative checks (§IV-C1: 3 >= 2, 5 >= 4,
8 >= 7, 6 beats passive) and the best strategy-6 parameters. The search is a model check, not one of
the benchmark's optimisers (those are the agents of ``exo-gym bench``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from . import args as cli_args

NAME = "strategies"
HELP = "a seeded (1+1)-ES on every strategy and the paper's checks"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym strategies``."""
    parser.add_argument("--budget", type=cli_args.budget, default=60, help="trials per strategy")
    parser.add_argument("--seed", type=cli_args.nonnegative_int, default=0, help="seed of the search")


def run(args: argparse.Namespace) -> int:
    """Search every strategy and print what each reaches and the paper's checks; returns the exit status."""
    from exo_gym.strategies import STRATEGIES
    from exo_gym.strategy_search import one_plus_one
    from exo_gym.trial import TrialResult, evaluate

    budget, seed = args.budget, args.seed
    best: dict[str, TrialResult] = {}
    t0 = time.perf_counter()
    print(f"(1+1)-ES, {budget} trials per strategy, seed {seed}; reduction = 1 - J / J_passive")
    for name, strat in STRATEGIES.items():
        if strat.dim == 0:
            r = evaluate(strat)
        else:
            r, _ = one_plus_one(strat, budget, seed)
        best[name] = r
        print(f"strategy {name} ({strat.dim:2d} parameters, {strat.description}): reduction "
              f"{100 * r.reduction:6.2f} %  [{r.reason}; max |eig| {r.max_abs_eigenvalue:.3f}, "
              f"max |u| {np.max(r.max_abs_u):.1f} N m]")
    for more, fewer in (("3", "2"), ("5", "4"), ("8", "7")):
        ok = best[more].score >= best[fewer].score
        print(f"strategy {more} >= strategy {fewer}: {ok} ({100 * best[more].reduction:.2f} % vs "
              f"{100 * best[fewer].reduction:.2f} %)")
    print(f"strategy 6 beats the passive gait: {best['6'].feasible and best['6'].reduction > 0} "
          f"({100 * best['6'].reduction:.2f} %)")
    print("best strategy-6 parameters: " + ", ".join(f"{k} {v:.3f}" for k, v in best["6"].params_by_name.items()))
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    return 0
