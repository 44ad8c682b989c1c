"""``exo-gym scaling``: the benchmark's own speed.

1. Paper preset, extrapolated. Runs one seed of every paper-preset agent on a subset of strategies
   (--strategies) at a reduced budget (--budget) in one process, then extrapolates the whole preset: per
   strategy, the simulation time per trial; per agent and strategy, the optimiser's time per trial
   as a power law of the trial index fitted to the measured run, summed to the preset's budget. The
   CPU total is divided by the workers times the measured parallel efficiency.
2. Scaling. A fixed set of cells (cmaes and random x strategies 3 and 6 x 2 seeds, budget
   --scaling-budget) with 1 and with 2 workers, wall time of the whole run (pool start included): the
   speed-up, target >= 1.8x on 2 cores.

The figures depend on what else runs on the machine; the command prints the load average next to them.
"""

from __future__ import annotations

import argparse
import os

from . import args as cli_args

NAME = "scaling"
HELP = "the benchmark's speed: paper-preset time, 1 -> 2 worker gain"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym scaling``."""
    parser.add_argument("--budget", type=cli_args.budget, default=40,
                        help="budget of the measured paper-preset subset")
    parser.add_argument("--strategies", type=cli_args.strategies, default=("3", "6"),
                        help="strategies of the measured subset")
    parser.add_argument("--scaling-budget", type=cli_args.budget, default=40,
                        help="budget of the 1-vs-2-worker cells")
    parser.add_argument("--skip-extrapolation", action="store_true", help="only the 1 -> 2 worker speed-up")
    parser.add_argument("--skip-scaling", action="store_true", help="only the paper-preset extrapolation")


def _hms(seconds: float) -> str:
    h, rem = divmod(round(seconds), 3600)
    return f"{h} h {rem // 60:02d} min" if h else f"{rem // 60} min {rem % 60:02d} s"


def run(args: argparse.Namespace) -> int:
    """Measure and print the figures; returns the exit status."""
    from agents.benchmark.config import PRESETS, OptimiserConfig
    from agents.benchmark.scaling import extrapolate, scaling

    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    result = {"speedup": None}
    if not args.skip_scaling:
        cells = OptimiserConfig(agents=("cmaes", "random"), strategies=("3", "6"), seeds=(0, 1), budget=args.scaling_budget)
        result = scaling(cells)
        print(f"scaling: {len(cells.cells())} cells (cmaes, random x strategies 3, 6 x 2 seeds, budget "
              f"{args.scaling_budget}): 1 worker {result['wall_1']:.1f} s, 2 workers {result['wall_2']:.1f} s, "
              f"speed-up {result['speedup']:.2f}x (target >= 1.8x)")
    if not args.skip_extrapolation:
        paper = PRESETS["paper"]
        eff = min(1.0, (result["speedup"] or 1.8) / 2)
        strategies = tuple(args.strategies)
        ex = extrapolate(paper, args.budget, strategies, workers=2, efficiency=eff)
        print(f"measured: {ex['measured_cells']} cells (1 seed of {', '.join(paper.agents)} on strategies "
              f"{', '.join(strategies)}, budget {args.budget}) in {ex['measured_wall']:.1f} s; simulation per trial "
              + ", ".join(f"s{s} {1e3 * t:.0f} ms" for s, t in sorted(ex["sim_per_trial"].items())))
        print(f"paper preset ({len(paper.cells())} cells: {len(paper.agents)} agents x {len(paper.strategies)} "
              f"strategies x {len(paper.seeds)} seeds, budget {paper.budget}): CPU {_hms(ex['cpu_total'])} ("
              + ", ".join(f"{a} {_hms(t)}" for a, t in ex["per_agent"].items())
              + f"); estimated wall time on 2 workers at {100 * eff:.0f} % parallel efficiency: "
              f"{_hms(ex['wall_estimate'])}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0
