"""``exo-gym scaling``: the benchmark's own speed.

1. **Paper preset, extrapolated.** Runs one seed of every paper-preset agent on a subset of strategies at
   a reduced budget (one process, nothing else of ours running), then extrapolates the whole preset:
   per strategy, the simulation time per trial (strategies not measured take the mean of those that
   were); per agent and strategy, the optimiser's time per evaluation as a power law of the evaluation
   index fitted to the measured run (BO's GP grows with the history; CMA-ES and random search are flat),
   summed to the preset's budget. The CPU total is divided by the workers times the measured parallel
   efficiency.
2. **Scaling.** The same cells (``--cells``) with ``--workers 1`` and ``--workers 2``, wall time of the
   whole ``run_benchmark`` (pool start included): the speed-up, target >= 1.8x on 2 cores.

The figures depend on what else runs on the machine; the script prints the load average next to them.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections import defaultdict

import numpy as np

from exo_gym.command_line import deprecated_entry_point, positive_int, run_command

from .config import PRESETS, BenchConfig, arg_type, parse_strategies
from .runner import run_benchmark
from .store import Store

#: The subcommand's one-line help (``exo-gym --help``).
HELP = "the benchmark's speed: paper-preset time, 1 -> 2 worker gain"


def _rows(out: str) -> list[dict]:
    with Store(out, create=False) as s:
        return s.evaluations(with_info=False)


def _fit_power(idx: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """t ~ a * idx^p over the second half of the run (positive times only); p clipped to [0, 3]."""
    sel = (idx >= idx.max() / 2) & (t > 0)
    if sel.sum() < 3:
        return float(np.mean(t)) if t.size else 0.0, 0.0
    p, _ = np.polyfit(np.log(idx[sel]), np.log(t[sel]), 1)
    p = float(np.clip(p, 0.0, 3.0))
    a = float(np.exp(np.mean(np.log(t[sel]) - p * np.log(idx[sel]))))
    return a, p


def extrapolate(paper: BenchConfig, budget: int, strategies: tuple[str, ...], workers: int, efficiency: float) -> dict:
    measured = BenchConfig(agents=paper.agents, strategies=strategies, seeds=(0,), budget=budget,
                           agent_kwargs=paper.agent_kwargs, env_kwargs=paper.env_kwargs)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        summary = run_benchmark(measured, out, workers=1, progress=True)
        wall = time.perf_counter() - t0
        rows = _rows(out)
    if summary.failed:
        print("failed cells:", summary.failed)
    sim: dict[str, list[float]] = defaultdict(list)
    agent_rows: dict[tuple[str, str], list[tuple[int, float]]] = defaultdict(list)
    for r in rows:
        sim[r["strategy"]].append(r["eval_time"])
        agent_rows[(r["agent"], r["strategy"])].append((r["idx"] + 1, r["agent_time"] or 0.0))
    sim_per = {s: float(np.mean(v)) for s, v in sim.items()}
    sim_default = float(np.mean(list(sim_per.values())))
    total_cpu = 0.0
    per_agent: dict[str, float] = defaultdict(float)
    B = paper.budget
    ii = np.arange(1, B + 1, dtype=float)
    for a in paper.agents:
        fits = {}
        for s in strategies:
            idx, t = (np.array(x, dtype=float) for x in zip(*agent_rows[(a, s)]))
            fits[s] = _fit_power(idx, t)
        for s in paper.strategies:
            # strategies not measured: the fit of the measured one with the closest dimension
            from exo_gym.strategies import get_strategy

            d = get_strategy(s).dim
            near = min(strategies, key=lambda m: abs(get_strategy(m).dim - d))
            ka, kp = fits[s] if s in fits else fits[near]
            t_agent = float(np.sum(ka * ii**kp))
            t_sim = B * sim_per.get(s, sim_default)
            cell = t_agent + t_sim
            per_agent[a] += cell * len(paper.seeds)
            total_cpu += cell * len(paper.seeds)
    return {"measured_wall": wall, "measured_cells": len(measured.cells()), "sim_per_trial": sim_per,
            "cpu_total": total_cpu, "per_agent": dict(per_agent),
            "wall_estimate": total_cpu / (workers * efficiency)}


def scaling(cells: BenchConfig) -> dict:
    out = {}
    for k in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            s = run_benchmark(cells, d, workers=k, progress=False)
            out[k] = time.perf_counter() - t0
            assert s.status == "done", s.failed
    return {"wall_1": out[1], "wall_2": out[2], "speedup": out[1] / out[2]}


def _hms(seconds: float) -> str:
    h, rem = divmod(round(seconds), 3600)
    return f"{h} h {rem // 60:02d} min" if h else f"{rem // 60} min {rem % 60:02d} s"


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym scaling``; sets ``func`` to :func:`run`."""
    ap.add_argument("--budget", type=positive_int, default=40, help="budget of the measured paper-preset subset")
    ap.add_argument("--strategies", type=arg_type(parse_strategies, "strategies"), default=("3", "6"),
                    help='strategies of the measured subset (default "3,6")')
    ap.add_argument("--scaling-budget", type=positive_int, default=40, help="budget of the 1-vs-2-worker cells")
    ap.add_argument("--skip-extrapolation", action="store_true", help="only the 1 -> 2 worker speed-up")
    ap.add_argument("--skip-scaling", action="store_true", help="only the paper-preset extrapolation")
    ap.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Measure and print the figures; returns the exit status."""
    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    result = {"speedup": None}
    if not args.skip_scaling:
        cells = BenchConfig(agents=("cmaes", "random"), strategies=("3", "6"), seeds=(0, 1), budget=args.scaling_budget)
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


if __name__ == "__main__":
    deprecated_entry_point("python -m agents.benchmark.scaling", "exo-gym scaling")
    sys.exit(run_command(sys.modules[__name__], "exo-gym scaling"))
