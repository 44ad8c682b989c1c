"""What a track runs: one config base (:class:`~agents.benchmark.config.TrackConfig`), the optimiser track's
:class:`~agents.benchmark.config.OptimiserConfig` with its cells (agent x strategy x seed) and its ``quick`` and ``paper`` presets.

The hil track's config is :class:`.hil.HilConfig`, the transfer track's :class:`.transfer.TransferConfig`;
both derive from :class:`TrackConfig`.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from exo_gym.errors import ArgumentError, ArgumentTypeError
from exo_gym.validation import integer

__all__ = ["ENV_ID", "FAST_BO", "PRESETS", "WARM_BO", "CellSpec", "OptimiserConfig", "TrackConfig", "check_strategies"]

if sys.version_info >= (3, 11):
    from typing import Self
else:  # pragma: no cover
    from typing_extensions import Self

ENV_ID = "exo_gym/EnergyShaping-v0"


@dataclass(frozen=True)
class CellSpec:
    """One cell of the optimiser or hil track, one optimisation run:
    ``agents.run(make(agent, **agent_kwargs), env, budget, seed)`` on ``gym.make(env_id, strategy=strategy,
    **env_kwargs)``."""

    agent: str
    strategy: str
    seed: int
    budget: int
    agent_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_id: str = ENV_ID

    @property
    def label(self) -> str:
        """``"cmaes s3 seed 0"``: the cell's unit key."""
        return f"{self.agent} s{self.strategy} seed {self.seed}"


def check_strategies(strategies: tuple[str, ...]) -> None:
    """Every name is a registered strategy with free parameters.

    :raises ArgumentError: an unknown name, or a strategy with nothing to optimise
    """
    from exo_gym.strategies import get_strategy

    for s in strategies:
        if get_strategy(s).dim == 0:  # an unknown name raises, listing the known ones
            raise ArgumentError(f"strategies: strategy {s} has no free parameters (nothing to optimise)")


@dataclass(frozen=True, kw_only=True)
class TrackConfig:
    """What every track's config holds.

    :param strategies: Table II strategy names ("2" .. "8")
    :param seeds: the seeds of the repeated runs (the paper: six per agent and strategy)
    :param agent_kwargs: per agent name, the keyword arguments of ``agents.make``
    :param env_kwargs: keyword arguments of ``gym.make`` (``trial``, ``measurement``, ...)
    :param env_id: the registered env (``"module:id"`` imports the module first)
    :param preset: the preset this came from, if any (provenance)
    """

    strategies: tuple[str, ...]
    seeds: tuple[int, ...]
    agent_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_id: str = ENV_ID
    preset: str | None = None

    def __post_init__(self) -> None:
        for name in ("strategies", "seeds"):
            values = getattr(self, name)
            if not values:
                raise ArgumentError(f"{name}: a benchmark needs at least one")
            if len(set(values)) != len(values):
                raise ArgumentError(f"{name} has duplicates: {list(values)}")
        for seed in self.seeds:
            integer("seeds", seed, low=0)
        if not isinstance(self.env_kwargs, Mapping):
            raise ArgumentTypeError(f"env_kwargs must be a mapping of gym.make keyword arguments, got "
                                    f"{type(self.env_kwargs).__name__}")
        if not isinstance(self.agent_kwargs, Mapping):
            raise ArgumentTypeError(f"agent_kwargs must be a mapping {{agent: {{kwarg: value}}}}, got "
                                    f"{type(self.agent_kwargs).__name__}")
        for agent, kwargs in self.agent_kwargs.items():
            if not isinstance(kwargs, Mapping):
                raise ArgumentTypeError(f"agent_kwargs[{agent!r}] must be an object of keyword arguments "
                                        f"{{kwarg: value}}, got {kwargs!r}")

    def as_dict(self) -> dict[str, Any]:
        """The settings as JSON values (the invocation's stored config)."""
        return json.loads(json.dumps(dataclasses.asdict(self), default=list))

    def replace(self, **changes: Any) -> Self:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, kw_only=True)
class OptimiserConfig(TrackConfig):
    """The optimiser track: every agent on every strategy for every seed, ``budget`` trials each.

    :param agents: registered agent names (``agents.available()``)
    :param budget: trials per run
    """

    agents: tuple[str, ...]
    budget: int

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.agents:
            raise ArgumentError("agents: a benchmark needs at least one")
        if len(set(self.agents)) != len(self.agents):
            raise ArgumentError(f"agents has duplicates: {list(self.agents)}")
        integer("budget", self.budget, low=1)
        unknown = set(self.agent_kwargs) - set(self.agents)
        if unknown:
            raise ArgumentError(f"agent_kwargs for agents not in the benchmark: {sorted(unknown)}")
        check_strategies(self.strategies)

    def cells(self) -> list[CellSpec]:
        """Every (agent, strategy, seed), the longest expected runs first (:mod:`.schedule`; the track
        orders what is left to run the same way)."""
        from .schedule import expected_cost, longest_first

        out = [
            CellSpec(a, s, int(seed), self.budget, dict(self.agent_kwargs.get(a, {})), dict(self.env_kwargs), self.env_id)
            for a in self.agents
            for s in self.strategies
            for seed in self.seeds
        ]
        return longest_first(out, expected_cost)


#: ``bo``'s faster skopt settings (sampled acquisition over 5000 candidates, no GP restarts): about 4x less
#: optimiser time, the same optimum within noise on strategy 3 but 1.7-6.1 points less on strategy 6 (every seed) at 80 trials
#: (README, The benchmark), so not the paper preset's default: ``--agent-kwargs '{"bo": FAST_BO}'``.
FAST_BO: dict[str, Any] = {"acq_optimizer": "sampling", "gp_restarts": 0,
                           "options": {"acq_optimizer_kwargs": {"n_points": 5000}}}

#: ``bo`` with skopt's defaults except the GP's hyperparameter fit: it starts from the previous tell's
#: fitted kernel and is not restarted (``gp_warm_start``, ``gp_restarts=0``); acquisition as skopt's
#: default (gp_hedge, L-BFGS from the best of 10000 candidates).
WARM_BO: dict[str, Any] = {"gp_restarts": 0, "gp_warm_start": True}

#: ``quick``: the README's main command, a few minutes on a 2-core machine (see the README for the figure).
#: ``paper``: §IV-C: every strategy 2-8, six runs per agent and strategy, CMA-ES and BO as in the paper,
#: random search as the baseline the normalised score needs.
PRESETS: dict[str, OptimiserConfig] = {
    "quick": OptimiserConfig(
        agents=("random", "cmaes", "bo-optuna"), strategies=("3", "6"), seeds=(0, 1), budget=40, preset="quick"
    ),
    "paper": OptimiserConfig(
        agents=("cmaes", "bo", "random"),
        strategies=("2", "3", "4", "5", "6", "7", "8"),
        seeds=(0, 1, 2, 3, 4, 5),
        budget=150,
        preset="paper",
    ),
}
