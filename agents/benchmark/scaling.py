"""The benchmark's own speed, measured for ``exo-gym scaling``.

1. **Paper preset, extrapolated.** Runs one seed of every paper-preset agent on a subset of strategies at
   a reduced budget (one process, nothing else of ours running), then extrapolates the whole preset:
   per strategy, the simulation time per trial (strategies not measured take the mean of those that
   were); per agent and strategy, the optimiser's time per trial as a power law of the trial
   index fitted to the measured run (BO's GP grows with the history; CMA-ES and random search are flat),
   summed to the preset's budget. The CPU total is divided by the workers times the measured parallel
   efficiency.
2. **Scaling.** Given cells (:func:`scaling`) with ``--workers 1`` and ``--workers 2``, wall time of the
   whole ``run_track`` (pool start included): the speed-up, target >= 1.8x on 2 cores.

The figures depend on what else runs on the machine; ``exo-gym scaling`` prints the load average next to them.
"""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict

import numpy as np

from .config import OptimiserConfig
from .driver import run_track
from .store import Store


def _rows(out: str) -> list[dict]:
    with Store(out, create=False) as s:
        return s.trials(with_info=False)


def _fit_power(idx: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """t ~ a * idx^p over the second half of the run (positive times only); p clipped to [0, 3]."""
    sel = (idx >= idx.max() / 2) & (t > 0)
    if sel.sum() < 3:
        return float(np.mean(t)) if t.size else 0.0, 0.0
    p, _ = np.polyfit(np.log(idx[sel]), np.log(t[sel]), 1)
    p = float(np.clip(p, 0.0, 3.0))
    a = float(np.exp(np.mean(np.log(t[sel]) - p * np.log(idx[sel]))))
    return a, p


def extrapolate(paper: OptimiserConfig, budget: int, strategies: tuple[str, ...], workers: int, efficiency: float) -> dict:
    measured = OptimiserConfig(agents=paper.agents, strategies=strategies, seeds=(0,), budget=budget,
                           agent_kwargs=paper.agent_kwargs, env_kwargs=paper.env_kwargs)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        summary = run_track(measured, out, workers=1, progress=True)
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


def scaling(cells: OptimiserConfig) -> dict:
    out = {}
    for k in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            s = run_track(cells, d, workers=k, progress=False)
            out[k] = time.perf_counter() - t0
            assert s.status == "done", s.failed
    return {"wall_1": out[1], "wall_2": out[2], "speedup": out[1] / out[2]}
