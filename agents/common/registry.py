"""Names to agent factories: the ``exo_gym.agents`` entry points (plus :func:`~agents.common.registry.register` in a session).

The entry points are the registry. exo_gym's own agents are the ``exo_gym.agents`` table of its
``pyproject.toml``; a third-party package lists its agents the same way in its own::

    [project.entry-points."exo_gym.agents"]
    my-agent = "my_package.agents:MyAgent"

and ``agents.make("my-agent", seed=0)`` finds it (the module is imported on first use). An agent class's
``name`` (stored with its results) must be its entry-point name.

Installed, the table is read from the distributions' metadata (:func:`importlib.metadata.entry_points`).
In a source checkout (exo_gym's ``pyproject.toml`` beside the ``agents`` package) exo_gym's part is read
from that file instead, so a checkout that was never installed, or whose installed metadata is older than
its ``pyproject.toml`` (an editable install made before an agent was added), has exactly its own agents.
"""

from __future__ import annotations

import difflib
import re
import sys
from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any

from exo_gym.errors import ArgumentError, ArgumentTypeError

from .base import Agent

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "ENTRY_POINT_GROUP",
    "UnknownAgentError",
    "available",
    "checkout_entry_points",
    "entry_point_table",
    "factory",
    "make",
    "register",
    "unregister",
]

ENTRY_POINT_GROUP = "exo_gym.agents"
DISTRIBUTION = "exo_gym"
#: exo_gym's pyproject.toml when this package runs from a source checkout (absent when installed).
PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"
Factory = Callable[..., Agent] | str

_REGISTRY: dict[str, Factory] | None = None  # read on first use


class UnknownAgentError(ArgumentError):
    """No agent of that name (the message lists the known ones)."""


def _normalised(name: str) -> str:
    """A distribution name in PEP 503 normal form (``exo_gym`` and ``exo-gym`` are one)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def checkout_entry_points() -> dict[str, str] | None:
    """Name -> ``"module:attribute"`` of the ``exo_gym.agents`` table of exo_gym's :data:`PYPROJECT`,
    or None when there is no such file (an installed package).
    """
    if not PYPROJECT.is_file():
        return None
    with PYPROJECT.open("rb") as fh:
        project = tomllib.load(fh).get("project", {})
    if _normalised(str(project.get("name", ""))) != _normalised(DISTRIBUTION):
        return None
    return dict(project.get("entry-points", {}).get(ENTRY_POINT_GROUP, {}))


def entry_point_table() -> dict[str, str]:
    """Name -> ``"module:attribute"`` of every ``exo_gym.agents`` entry point, exo_gym's own from
    :func:`checkout_entry_points` in a source checkout.

    :raises ValueError: two distributions give one name different targets (the message names both)
    """
    own = checkout_entry_points()
    table = dict(own or {})
    origin = dict.fromkeys(table, str(PYPROJECT))
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        dist = ep.dist.name if ep.dist is not None else "an unnamed distribution"
        if own is not None and _normalised(dist) == _normalised(DISTRIBUTION):
            continue  # the checkout's pyproject.toml stands for exo_gym's installed (maybe older) metadata
        if ep.name in table and table[ep.name] != ep.value:
            raise ArgumentError(
                f"entry point {ep.name!r} = {ep.value!r} of group {ENTRY_POINT_GROUP!r} (from {dist}) clashes with "
                f"{ep.name!r} = {table[ep.name]!r} (from {origin[ep.name]})"
            )
        table[ep.name] = ep.value
        origin[ep.name] = dist
    return table


def _registry() -> dict[str, Factory]:
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = dict(entry_point_table())
    return _REGISTRY


def _check_class(name: str, found: object, where: str) -> None:
    """An :class:`~agents.common.base.Agent` subclass must carry its registry name as ``name``."""
    if isinstance(found, type):
        if not issubclass(found, Agent):
            raise ArgumentTypeError(f"agent {name!r} ({where}) is the class {found.__name__}, not an agents.Agent subclass")
        if found.name != name:
            raise ArgumentError(
                f"agent {name!r} ({where}) is the class {found.__name__} whose name is {found.name!r}: an agent "
                f"class must be registered under its own name (set name = {name!r}, or register it as {found.name!r})"
            )


def register(name: str, factory: Factory, *, overwrite: bool = False) -> None:
    """Register an agent factory for this session: an :class:`~agents.common.base.Agent` subclass whose ``name`` is
    ``name``, a callable returning such an agent, or ``"module:attribute"`` of one (imported on first use).

    :raises ValueError: the name is empty, not a string, taken (unless ``overwrite``), or not the class's name
    """
    if not isinstance(name, str) or not name.strip():
        raise ArgumentError(f"an agent name must be a non-empty string, got {name!r}")
    if not (callable(factory) or (isinstance(factory, str) and ":" in factory)):
        raise ArgumentError(f"agent {name!r}: factory must be callable or 'module:attribute', got {factory!r}")
    _check_class(name, factory, "register")
    registry = _registry()
    if name in registry and not overwrite:
        raise ArgumentError(f"agent {name!r} is already registered ({registry[name]!r}); pass overwrite=True")
    registry[name] = factory


def unregister(name: str) -> None:
    """Remove a registered agent for this session (mainly for tests)."""
    registry = _registry()
    if name not in registry:
        raise UnknownAgentError(_unknown(name))
    del registry[name]


def available() -> list[str]:
    """The registered agent names, sorted (entry points and :func:`register`-ed)."""
    return sorted(_registry())


def make(name: str, **kwargs: Any) -> Agent:
    """A new agent by name, e.g. ``make("cmaes", seed=0, popsize=8)``.

    :raises UnknownAgentError: no agent of that name (the message lists the known ones)
    :raises MissingDependencyError: the agent's library is not installed (the message says what to install)
    :raises TypeError: the factory did not return an :class:`~agents.common.base.Agent`
    :raises ValueError: the agent's ``name`` is not the name it was made by
    """
    agent = factory(name)(**kwargs)
    if not isinstance(agent, Agent):
        raise ArgumentTypeError(f"agent factory {name!r} returned {type(agent).__name__}, not an agents.Agent")
    if agent.name != name:
        raise ArgumentError(f"agent factory {name!r} returned a {type(agent).__name__} named {agent.name!r}, not {name!r}")
    return agent


def factory(name: str) -> Callable[..., Agent]:
    """The factory registered as ``name`` (a "module:attribute" one is imported), e.g. to inspect its signature.

    :raises UnknownAgentError: no agent of that name
    :raises ValueError: it is an agent class whose ``name`` is not ``name``
    """
    registry = _registry()
    if name not in registry:
        raise UnknownAgentError(_unknown(name))
    found = registry[name]
    if isinstance(found, str):
        found = EntryPoint(name=name, value=found, group=ENTRY_POINT_GROUP).load()
        _check_class(name, found, registry[name])
    return found


def _unknown(name: object) -> str:
    known = sorted(_registry())
    close = difflib.get_close_matches(str(name), known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown agent {name!r}{hint}; known agents: {', '.join(known) or 'none'}"
