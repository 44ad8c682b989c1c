"""What a benchmark runs: the cells (agent x strategy x seed) and the ``quick`` and ``paper`` presets."""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["ENV_ID", "FAST_BO", "PRESETS", "BenchConfig", "CellSpec", "parse_list", "parse_seeds", "parse_strategies",
           "parse_targets"]

ENV_ID = "exo_gym/EnergyShaping-v0"


@dataclass(frozen=True)
class CellSpec:
    """One optimisation run of the benchmark: ``agents.run(make(agent, **agent_kwargs), env, budget, seed)``
    on ``gym.make(env_id, strategy=strategy, **env_kwargs)``."""

    agent: str
    strategy: str
    seed: int
    budget: int
    agent_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_id: str = ENV_ID

    @property
    def label(self) -> str:
        return f"{self.agent} s{self.strategy} seed {self.seed}"


@dataclass(frozen=True)
class BenchConfig:
    """The benchmark's settings (one dataclass, CleanRL style).

    :param agents: registered agent names (``agents.available()``)
    :param strategies: Table II strategy names ("2" .. "8")
    :param seeds: the seeds of the repeated runs (the paper: six per agent and strategy)
    :param budget: walking trials per run
    :param agent_kwargs: per agent name, the keyword arguments of ``agents.make``
    :param env_kwargs: keyword arguments of ``gym.make`` (``trial``, ``measurement``, ...)
    :param preset: the preset this came from, if any (provenance)
    """

    agents: tuple[str, ...]
    strategies: tuple[str, ...]
    seeds: tuple[int, ...]
    budget: int
    agent_kwargs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_id: str = ENV_ID
    preset: str | None = None

    def __post_init__(self) -> None:
        if not self.agents or not self.strategies or not self.seeds:
            raise ValueError("a benchmark needs at least one agent, one strategy and one seed")
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise ValueError(f"budget must be an integer >= 1, got {self.budget!r}")
        unknown = set(self.agent_kwargs) - set(self.agents)
        if unknown:
            raise ValueError(f"agent_kwargs for agents not in the benchmark: {sorted(unknown)}")
        for name in ("agents", "strategies", "seeds"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"{name} has duplicates: {list(values)}")

    def cells(self) -> list[CellSpec]:
        """Every (agent, strategy, seed), the longest expected runs first (:mod:`.schedule`; the runner
        orders what is left to run the same way)."""
        from .schedule import expected_cost, longest_first

        out = [
            CellSpec(a, s, int(seed), self.budget, dict(self.agent_kwargs.get(a, {})), dict(self.env_kwargs), self.env_id)
            for a in self.agents
            for s in self.strategies
            for seed in self.seeds
        ]
        return longest_first(out, expected_cost)

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return json.loads(json.dumps(d, default=list))

    def replace(self, **changes: Any) -> BenchConfig:
        return dataclasses.replace(self, **changes)


#: ``bo``'s faster skopt settings (sampled acquisition over 5000 candidates, no GP restarts): about 4x less
#: optimiser time, the same optimum within noise on strategy 3 but 1.7-6.1 points less on strategy 6 (every seed) at 80 trials
#: (README, The benchmark), so not the paper preset's default: ``--agent-kwargs '{"bo": FAST_BO}'``.
FAST_BO: dict[str, Any] = {"acq_optimizer": "sampling", "gp_restarts": 0,
                           "options": {"acq_optimizer_kwargs": {"n_points": 5000}}}

#: ``bo`` with skopt's defaults except the GP's hyperparameter fit: it starts from the previous tell's
#: fitted kernel and is not restarted (``gp_warm_start``, ``gp_restarts=0``); acquisition as skopt's
#: default (gp_hedge, L-BFGS from the best of 10000 candidates).
WARM_BO: dict[str, Any] = {"gp_restarts": 0, "gp_warm_start": True}

#: ``quick``: the README's main job, a few minutes on a 2-core machine (see the README for the figure).
#: ``paper``: §IV-C: every strategy 2-8, six runs per agent and strategy, CMA-ES and BO as in the paper,
#: random search as the baseline the normalised score needs.
PRESETS: dict[str, BenchConfig] = {
    "quick": BenchConfig(
        agents=("random", "cmaes", "bo-optuna"), strategies=("3", "6"), seeds=(0, 1), budget=40, preset="quick"
    ),
    "paper": BenchConfig(
        agents=("cmaes", "bo", "random"),
        strategies=("2", "3", "4", "5", "6", "7", "8"),
        seeds=(0, 1, 2, 3, 4, 5),
        budget=150,
        preset="paper",
    ),
}


def parse_list(text: str) -> tuple[str, ...]:
    """``"cmaes,bo"`` -> ("cmaes", "bo")."""
    items = tuple(t.strip() for t in str(text).split(",") if t.strip())
    if not items:
        raise ValueError(f"expected a comma-separated list, got {text!r}")
    return items


def _int(token: str, what: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise ValueError(f"{token!r} is not {what}") from None


def _ranges(text: str, what: str) -> list[int]:
    """``"0-2,5"`` -> [0, 1, 2, 5]; every token a non-negative integer or a range ``a-b`` with a <= b."""
    out: list[int] = []
    for part in parse_list(text):
        if part.startswith("-"):
            raise ValueError(f"{part!r}: {what}s are integers >= 0")
        if "-" in part:
            lo, _, hi = part.partition("-")
            a, b = _int(lo.strip(), f"a {what} (in range {part!r})"), _int(hi.strip(), f"a {what} (in range {part!r})")
            if b < a:
                raise ValueError(f"empty range {part!r}")
            out.extend(range(a, b + 1))
        else:
            out.append(_int(part, f"a {what} (an integer >= 0)"))
    return out


def parse_strategies(text: str) -> tuple[str, ...]:
    """``"2-8"``, ``"3,6"`` or ``"2-4,6"`` -> strategy names; each must be registered and have parameters.

    :raises ValueError: a token is not a registered strategy or has no free parameters (the message names it)
    """
    from exo_gym.strategies import get_strategy

    names: list[str] = []
    for part in parse_list(text):
        names += [str(n) for n in _ranges(part, "strategy")] if part[0].isdigit() else [part]
    for n in names:
        if get_strategy(n).dim == 0:  # ValueError for an unknown name, listing the known ones
            raise ValueError(f"strategy {n} has no free parameters (nothing to optimise)")
    if len(set(names)) != len(names):
        raise ValueError(f"strategies repeated in {text!r}")
    return tuple(names)


def parse_seeds(text: str | int | Sequence[int]) -> tuple[int, ...]:
    """``6`` -> seeds 0..5; ``"0-5"`` or ``"3,7"`` -> those seeds.

    :raises ValueError: a token is not an integer >= 0 or a range of them (the message names it)
    """
    if isinstance(text, int):
        n = text
    elif not isinstance(text, str):
        return tuple(int(s) for s in text)
    elif text.strip().isdigit():
        n = int(text)
    else:
        seeds = tuple(_ranges(text, "seed"))
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"seeds repeated in {text!r}")
        return seeds
    if n < 1:
        raise ValueError(f"--seeds N needs N >= 1, got {n}")
    return tuple(range(n))


def parse_targets(text: str) -> tuple[float, ...]:
    """``"0.05,0.1"`` -> (0.05, 0.1): torque reductions as fractions in (0, 1].

    :raises ValueError: a token is not a number in (0, 1] (the message names it)
    """
    out = []
    for part in parse_list(text):
        try:
            v = float(part)
        except ValueError:
            raise ValueError(f"{part!r} is not a number") from None
        if not 0.0 < v <= 1.0:
            raise ValueError(f"{part!r} is not a fraction in (0, 1] (5 % is 0.05)")
        out.append(v)
    return tuple(out)


def arg_type(parse: Callable[[str], Any], name: str) -> Callable[[str], Any]:
    """An argparse ``type=``: ``parse``'s ValueError becomes an ArgumentTypeError (argparse names the flag)."""

    def convert(text: str) -> Any:
        try:
            return parse(text)
        except ValueError as exc:
            message = str(exc) if repr(text) in str(exc) else f"{exc} (in {text!r})"
            raise argparse.ArgumentTypeError(message) from None

    convert.__name__ = name
    return convert


#: ``exo-gym bench`` flags (argparse dest) every track reads, and the config field each sets.
COMMON_FLAGS = {"agents": "agents", "strategies": "strategies", "seeds": "seeds", "budget": "budget",
                "env_kwargs": "env_kwargs", "agent_kwargs": "agent_kwargs"}


def given_flags(args: argparse.Namespace, fields: Mapping[str, str | None] = COMMON_FLAGS) -> dict[str, Any]:
    """``{field: value}`` of the flags in ``fields`` (``{dest: field}``) that the user gave (not None);
    lists become tuples. A field of None drops that flag (a track that does not read it)."""
    out: dict[str, Any] = {}
    for dest, name in fields.items():
        value = getattr(args, dest, None)
        if name is not None and value is not None:
            out[name] = tuple(value) if isinstance(value, list | tuple) else value
    return out
