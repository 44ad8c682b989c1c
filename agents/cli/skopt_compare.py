"""``exo-gym skopt-compare``: ``bo``'s faster skopt settings against skopt's defaults.

For every strategy and seed it runs ``bo`` once per variant on the same env and seed (skopt's defaults,
the fast settings, the warm-started GP fit), reversing the order on every other seed, and prints per
run the best feasible torque reduction and the optimiser's own time per trial (ask + tell): its
median over the GP-driven trials and over the last 10. One process; one thread per process is up to
the caller (OMP_NUM_THREADS=1).
"""

from __future__ import annotations

import argparse
import json
import os

from . import args as cli_args

NAME = "skopt-compare"
HELP = "bo's fast skopt settings against skopt's defaults"


def _variants() -> tuple[str, ...]:
    from agents.benchmark.skopt_compare import VARIANTS

    return tuple(VARIANTS)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym skopt-compare``."""
    from agents.benchmark.config import PRESETS

    parser.add_argument("--strategies", type=cli_args.strategies, default=("3", "6"), help="Table II strategies")
    parser.add_argument("--seeds", type=cli_args.seeds, default=(0, 1, 2),
                        help='number of seeds (3 = seeds 0..2) or a list/range of seeds, "0-2", "3,7"')
    parser.add_argument("--budget", type=cli_args.budget, default=PRESETS["paper"].budget,
                        help="walking trials per run")
    parser.add_argument("--variants", type=cli_args.choice_list(_variants, "variant"), default=_variants(),
                        help="comma-separated settings to compare")
    parser.add_argument("--json", type=cli_args.out_file, default=None, help="also write the rows to this JSON file")


def run(args: argparse.Namespace) -> int:
    """Run the comparison and print the rows and the summary; returns the exit status."""
    from agents.benchmark.skopt_compare import VARIANTS, compare, summary
    from exo_gym.errors import ArgumentError

    chosen = {v: VARIANTS[v] for v in args.variants}
    print(f"load average before: {os.getloadavg()[0]:.2f}; settings {json.dumps(chosen)}", flush=True)
    rows = compare(args.strategies, args.seeds, args.budget, args.variants)
    print("\n".join(summary(rows)))
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if args.json is not None:
        try:
            with open(args.json, "w", encoding="utf-8") as f:
                json.dump(rows, f, indent=1)
        except OSError as exc:
            raise ArgumentError(f"--json {args.json}: cannot write it ({exc.strerror or exc})") from None
    return 0
