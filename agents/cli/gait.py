"""``exo-gym gait``: find the nominal passive gait and print its figures."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from . import args as cli_args

NAME = "gait"
HELP = "the nominal passive gait: period, speed, cost, stability"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym gait``."""
    from exo_gym.model import BipedParams

    parser.add_argument("--slope", type=cli_args.finite_float, default=BipedParams().slope, help="ground slope [rad]")
    parser.add_argument("--per-phase-gains", action="store_true", help="use the per-phase human PD fit")
    parser.add_argument("--steps", type=cli_args.bounded_int(1, 10_000), default=10, help="steps to walk from the fixed point")


def run(args: argparse.Namespace) -> int:
    """Find the gait, walk ``args.steps`` steps from it and print the figures; returns the exit status."""
    from exo_gym.gait import GaitNotFoundError, nominal_gait
    from exo_gym.model import JOINTS, PHASES, BipedParams, HumanGains
    from exo_gym.simulation import walk

    params = BipedParams(slope=args.slope)
    gains = HumanGains.per_phase() if args.per_phase_gains else HumanGains()
    t0 = time.perf_counter()
    try:
        gait = nominal_gait(params, gains)
    except GaitNotFoundError as e:
        print(f"no stable gait at slope {args.slope} rad: {e}", file=sys.stderr)
        return 1
    t1 = time.perf_counter()
    print(f"exo_gym nominal passive gait (slope {params.slope} rad, {'per-phase' if args.per_phase_gains else 'single'} gains)")
    print(f"  period       {gait.period:.5f} s   ({', '.join(f'{p} {d:.3f}' for p, d in zip(PHASES, gait.phase_durations))} s)")
    print(f"  speed        {gait.speed:.4f} m/s")
    print(f"  step length  {gait.step_length:.4f} m")
    print(f"  cost (11)    {gait.cost:.5f}   per joint: " + ", ".join(f"{j} {c:.2e}" for j, c in zip(JOINTS, gait.cost_per_joint)))
    print(f"  stability    max |eig| = {gait.max_abs_eigenvalue:.4f} -> {'stable' if gait.stable else 'unstable'}")
    print(f"  fixed point  ||P(x*) - x*|| = {gait.residual:.1e}   (found in {t1 - t0:.2f} s)")
    w = walk(gait.state, args.steps, params, gains)
    drift = np.max(np.abs(w.final_state - gait.state)) if w.ok else float("nan")
    print(f"  walk         {w.n_completed}/{args.steps} steps, {w.reason}; max drift from x* {drift:.1e}")
    return 0 if w.ok else 1
