"""``exo-gym strategies``: what the shaping strategies of Table II reach under a simple seeded search.

Runs a (1+1)-ES with the 1/5 success rule (:func:`one_plus_one`) on every strategy and prints the best
torque reduction of each, the paper's qualitative checks (§IV-C1: 3 >= 2, 5 >= 4, 8 >= 7, 6 beats
passive) and the best strategy-6 parameters. The search is a model check, not one of the benchmark's
optimisers (those are the agents of ``exo-gym bench``): it needs nothing beyond :func:`exo_gym.trial.evaluate`.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from .command_line import positive_int
from .strategies import STRATEGIES, Strategy
from .trial import TrialResult, evaluate

__all__ = ["HELP", "add_arguments", "one_plus_one", "run"]

#: The subcommand's one-line help (``exo-gym --help``).
HELP = "a seeded (1+1)-ES on every strategy and the paper's checks"


def one_plus_one(
    strategy: Strategy, budget: int, seed: int = 0, sigma: float = 0.3, x0: np.ndarray | None = None
) -> tuple[TrialResult, list[float]]:
    """A (1+1)-ES with the 1/5 success rule in the strategy's [-1, 1] box, from ``x0`` (default: no
    shaping). Returns the best trial and the best score after each of the ``budget`` evaluations."""
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"budget must be an integer >= 1, got {budget!r}")
    rng = np.random.default_rng(seed)
    a = strategy.to_unit(strategy.default if x0 is None else x0)
    best = evaluate(strategy, strategy.from_unit(a))
    history = [best.score]
    for _ in range(budget - 1):
        cand = np.clip(a + sigma * rng.standard_normal(strategy.dim), -1.0, 1.0)
        r = evaluate(strategy, strategy.from_unit(cand))
        if r.score > best.score:
            best, a = r, cand
            sigma *= 1.5
        else:
            sigma *= 1.5 ** -0.25
        history.append(best.score)
    return best, history


def run(args: argparse.Namespace) -> int:
    """Search every strategy and print what each reaches and the paper's checks; returns the exit status."""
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


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym strategies``; sets ``func`` to :func:`run`."""
    ap.add_argument("--budget", type=positive_int, default=60, help="trials per strategy (default 60)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the search (default 0)")
    ap.set_defaults(func=run)
