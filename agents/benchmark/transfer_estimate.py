"""The transfer track's plan and projected wall time (``exo-gym bench transfer --estimate``), run nothing.

Each unit's expected seconds (:func:`.transfer.unit_seconds`) are its walks at
:data:`~.schedule.TRANSFER_SIM_SECONDS` each plus its agent's own time (:func:`.schedule.transfer_unit_cost`;
``cbo`` by :func:`.schedule.cbo_seconds` from its options). Phase 2 waits for phase 1 (its units start from
phase 1's results), so the projected wall time on W workers is the sum of the two phases' makespans, each
scheduled longest first over W workers (:func:`.schedule.list_schedule`, as the track orders its units).
Phase 2's units are planned as if every phase-1 unit succeeded. Pool start and each worker's first
compilation are not included.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .schedule import duration, list_schedule
from .transfer import TransferConfig, TransferUnit, phase1_units, phase2_units, unit_seconds, unit_trials

__all__ = ["PhasePlan", "TransferEstimate", "estimate_lines", "estimate_transfer"]


@dataclass(frozen=True)
class PhasePlan:
    """One phase's units: per kind (``optimum``, ``oneset``, ``context <agent>``, ``matrix``, ``heldout``,
    ``adapt <agent>``) the number of units, their trials and expected CPU [s]; ``wall`` [s] on the workers."""

    kinds: dict[str, tuple[int, int, float]]
    wall: float

    @property
    def cpu(self) -> float:
        return sum(c for _, _, c in self.kinds.values())


@dataclass(frozen=True)
class TransferEstimate:
    """A transfer config's plan: its two phases, ``workers``, the wall [s] (phase 1's then phase 2's) and CPU [s]."""

    phases: tuple[PhasePlan, PhasePlan]
    workers: int

    @property
    def wall(self) -> float:
        return sum(p.wall for p in self.phases)

    @property
    def cpu(self) -> float:
        return sum(p.cpu for p in self.phases)


def _kind(unit: TransferUnit) -> str:
    if unit.kind == "context":
        return f"context {unit.method}"
    if unit.kind == "adapt":
        return f"adapt {unit.spec['agent']}"
    if unit.kind == "eval":
        return unit.key.split("|")[0]
    return unit.kind


def _phase(units: list[TransferUnit], workers: int) -> PhasePlan:
    kinds: dict[str, tuple[int, int, float]] = {}
    costs = []
    for u in units:
        c = unit_seconds(u)
        costs.append(c)
        n, t, s = kinds.get(_kind(u), (0, 0, 0.0))
        kinds[_kind(u)] = (n + 1, t + unit_trials(u), s + c)
    return PhasePlan(kinds, max(list_schedule(sorted(costs, reverse=True), workers)))


def _placeholder_results(config: TransferConfig, units: list[TransferUnit]) -> dict[str, Mapping[str, Any]]:
    """Phase-1 results as if every unit succeeded (the actions do not matter for the plan)."""
    names = [t.name for t in config.train + config.held_out]
    return {u.key: {"recommendation": [0.0], "recommend_for": {n: [0.0] for n in names}} for u in units}


def estimate_transfer(config: TransferConfig, workers: int) -> TransferEstimate:
    """The plan of ``config`` and its projected wall time on ``workers`` (see the module docstring).

    :raises ArgumentError: workers < 1
    """
    p1 = phase1_units(config)
    p2 = phase2_units(config, _placeholder_results(config, p1))
    return TransferEstimate((_phase(p1, workers), _phase(p2, workers)), workers)


def estimate_lines(config: TransferConfig, workers: int) -> list[str]:
    """The printed plan and projection of ``exo-gym bench transfer --estimate``."""
    est = estimate_transfer(config, workers)
    n_train, n_held = len(config.train), len(config.held_out)
    lines = [(f"transfer {config.preset or ''}: suite {config.suite} ({n_train} training, {n_held} held-out tasks), "
              f"strategies {','.join(config.strategies)}, seeds {','.join(map(str, config.seeds))}, oracle budget "
              f"{config.oracle_trials}, one-set budget {config.budget} candidates, adaptation {config.adapt_budget} "
              f"trials, contextual {','.join(config.context_agents) or '-'}")]
    for i, phase in enumerate(est.phases, 1):
        lines.append(f"phase {i}: {sum(n for n, _, _ in phase.kinds.values())} units, CPU {duration(phase.cpu)}, "
                     f"wall {duration(phase.wall)} on {workers} workers")
        for kind, (n, trials, cpu) in sorted(phase.kinds.items(), key=lambda kv: -kv[1][2]):
            lines.append(f"  {kind:22s} {n:5d} units {trials:8d} trials  CPU {duration(cpu)}")
    lines.append(f"estimate: CPU {duration(est.cpu)}; longest first on {workers} workers, phase 2 after phase 1: "
                 f"wall {est.wall:.0f} s ({duration(est.wall)}) (pool start and worker warm-up not included)")
    return lines
