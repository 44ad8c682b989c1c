"""``bo``'s faster skopt settings against skopt's defaults (the library of ``exo-gym skopt-compare``).

For every strategy and seed it runs ``bo`` once per variant on the same env and seed (skopt's defaults,
:data:`~.config.FAST_BO`, :data:`~.config.WARM_BO`), reversing the order on every other seed, and
prints per run the best feasible torque reduction and the optimiser's own time per trial (ask +
tell, measured by :func:`~agents.common.runner.run`): its median over the GP-driven trials and over the last 10.
One process, one thread per process is up to the caller (``OMP_NUM_THREADS=1``).
"""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Mapping, Sequence
from typing import Any

from exo_gym.errors import ArgumentError

from .config import ENV_ID, FAST_BO, WARM_BO

#: The settings compared: skopt's defaults, the fast ones, and the warm-started GP fit.
VARIANTS: dict[str, Mapping[str, Any]] = {"default": {}, "fast": FAST_BO, "warm": WARM_BO}


def run_one(strategy: str, seed: int, budget: int, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """One ``bo`` run: best feasible reduction (fraction, None if no feasible trial), wall [s], and the
    optimiser's time per trial [s] (median over the GP trials and over the last 10)."""
    import gymnasium as gym

    import agents
    import exo_gym  # noqa: F401  (registers the env id)

    agent = agents.make("bo", **dict(kwargs))
    env = gym.make(ENV_ID, strategy=strategy)
    t0 = time.perf_counter()
    try:
        result = agents.run(agent, env, budget=budget, seed=seed, on_error="raise")
    finally:
        env.close()
    wall = time.perf_counter() - t0
    feasible = [e.info.get("reduction") for e in result.history if e.feasible]
    gp = [e.agent_time for e in result.history[agent.n_initial_points:]]
    return {"strategy": strategy, "seed": seed, "budget": budget, "settings": dict(kwargs), "wall": wall,
            "best_reduction": max(feasible) if feasible else None,
            "agent_time_median": statistics.median(gp) if gp else 0.0,
            "agent_time_last10": statistics.median(gp[-10:]) if gp else 0.0,
            "sim_time": sum(e.eval_time for e in result.history)}


def parse_variants(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"default,warm"`` (or a sequence of names) -> the names, each one of :data:`VARIANTS`."""
    names = tuple(t.strip() for t in text.split(",") if t.strip()) if isinstance(text, str) else tuple(text)
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        raise ArgumentError(f"unknown variants {unknown}; known: {', '.join(VARIANTS)}")
    return names


def compare(strategies: Sequence[str], seeds: Sequence[int], budget: int,
            variants: Sequence[str] = tuple(VARIANTS)) -> list[dict[str, Any]]:
    """Every (strategy, seed) with each of ``variants`` (names in :data:`VARIANTS`), the order
    reversed on every other seed."""
    variants = parse_variants(variants)
    rows = []
    for s in strategies:
        for k, seed in enumerate(seeds):
            names = list(variants) if k % 2 == 0 else list(variants)[::-1]
            for name in names:
                row = run_one(s, seed, budget, VARIANTS[name]) | {"variant": name}
                rows.append(row)
                print(json.dumps(row), flush=True)
    return rows


def summary(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Per strategy and variant: best reductions per seed [%], and medians of wall and optimiser time."""
    lines = []
    for s in dict.fromkeys(r["strategy"] for r in rows):
        for v in VARIANTS:
            mine = [r for r in rows if r["strategy"] == s and r["variant"] == v]
            if not mine:
                continue
            best = ", ".join("-" if r["best_reduction"] is None else f"{100 * r['best_reduction']:.2f}" for r in mine)
            lines.append(
                f"strategy {s} {v:8s}: best reduction per seed [%] {best}; optimiser per trial median "
                f"{statistics.median(r['agent_time_median'] for r in mine):.3f} s (last 10: "
                f"{statistics.median(r['agent_time_last10'] for r in mine):.3f} s); run wall median "
                f"{statistics.median(r['wall'] for r in mine):.1f} s")
    return lines
