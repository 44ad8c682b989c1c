"""Names to agent factories: the built-ins, :func:`register` and the ``exo_gym.agents`` entry points.

A third-party package registers its agent in its ``pyproject.toml``::

    [project.entry-points."exo_gym.agents"]
    my-agent = "my_package.agents:MyAgent"

and ``agents.make("my-agent", seed=0)`` finds it (the entry point is loaded on first use).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import Any

from .base import Agent

__all__ = ["ENTRY_POINT_GROUP", "UnknownAgentError", "available", "factory", "make", "register"]

ENTRY_POINT_GROUP = "exo_gym.agents"
Factory = Callable[..., Agent] | str

#: The built-in agents as "module:attribute" strings, imported on first use (optional libraries).
_BUILTIN: dict[str, str] = {
    "random": "agents.random_search:RandomSearch",
    "cmaes": "agents.cmaes:CMAES",
    "adaptive-cmaes": "agents.adaptive:AdaptiveCMAES",
    "bo": "agents.bo_skopt:SkoptBO",
    "bo-optuna": "agents.bo_optuna:OptunaBO",
    "cbo": "agents.bo_contextual:ContextualBO",
    "ppo": "agents.rl:PPOAgent",
    "sac": "agents.rl:SACAgent",
    "td3": "agents.rl:TD3Agent",
}
_REGISTRY: dict[str, Factory] = dict(_BUILTIN)
_entry_points_loaded = False


class UnknownAgentError(ValueError):
    """No agent of that name (the message lists the known ones)."""


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        # A package may list the built-ins under their own names (e.g. exo_gym's own pyproject).
        if ep.name in _REGISTRY and _REGISTRY[ep.name] == ep.value:
            continue
        if ep.name in _REGISTRY:
            raise ValueError(
                f"entry point {ep.name!r} = {ep.value!r} of group {ENTRY_POINT_GROUP!r} clashes with the "
                f"registered agent {ep.name!r} = {_REGISTRY[ep.name]!r}"
            )
        _REGISTRY[ep.name] = ep.value


def register(name: str, factory: Factory, *, overwrite: bool = False) -> None:
    """Register an agent factory (a class, a callable returning an :class:`Agent`, or "module:attr").

    :raises ValueError: the name is empty, not a string, or taken (unless ``overwrite``)
    """
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"an agent name must be a non-empty string, got {name!r}")
    if not (callable(factory) or (isinstance(factory, str) and ":" in factory)):
        raise ValueError(f"agent {name!r}: factory must be callable or 'module:attribute', got {factory!r}")
    _load_entry_points()
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"agent {name!r} is already registered ({_REGISTRY[name]!r}); pass overwrite=True")
    _REGISTRY[name] = factory


def unregister(name: str) -> None:
    """Remove a registered agent (mainly for tests)."""
    _load_entry_points()
    if name not in _REGISTRY:
        raise UnknownAgentError(_unknown(name))
    del _REGISTRY[name]


def available() -> list[str]:
    """The registered agent names, sorted (built-ins, :func:`register`-ed, entry points)."""
    _load_entry_points()
    return sorted(_REGISTRY)


def make(name: str, **kwargs: Any) -> Agent:
    """A new agent by name, e.g. ``make("cmaes", seed=0, popsize=8)``.

    :raises UnknownAgentError: no agent of that name (the message lists the known ones)
    :raises MissingDependencyError: the agent's library is not installed (the message says what to install)
    """
    agent = factory(name)(**kwargs)
    if not isinstance(agent, Agent):
        raise TypeError(f"agent factory {name!r} returned {type(agent).__name__}, not an agents.Agent")
    return agent


def factory(name: str) -> Callable[..., Agent]:
    """The factory registered as ``name`` (a "module:attribute" one is imported), e.g. to inspect its signature.

    :raises UnknownAgentError: no agent of that name
    """
    _load_entry_points()
    if name not in _REGISTRY:
        raise UnknownAgentError(_unknown(name))
    found = _REGISTRY[name]
    if isinstance(found, str):
        module, _, attr = found.partition(":")
        found = getattr(importlib.import_module(module), attr)
    return found


def _unknown(name: object) -> str:
    import difflib

    known = sorted(_REGISTRY)
    close = difflib.get_close_matches(str(name), known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown agent {name!r}{hint}; known agents: {', '.join(known)}"
