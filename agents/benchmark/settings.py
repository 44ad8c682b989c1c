"""Check a benchmark's ``agent_kwargs`` and ``env_kwargs`` against the agents' and the env's signatures,
in the main process, before any worker starts or anything is stored."""

from __future__ import annotations

import difflib
import inspect
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import gymnasium as gym

from exo_gym.errors import ArgumentError

from .config import TrackConfig

__all__ = ["check_settings", "registered_spec"]


def registered_spec(env_id: str) -> gym.envs.registration.EnvSpec:
    """``gym.spec`` of an id, also of the ``"module:id"`` form ``gym.make`` accepts (the module is imported).

    :raises ArgumentError: the id is not registered
    """
    import importlib

    import exo_gym  # noqa: F401  (registers the env ids)

    module, _, name = env_id.rpartition(":")
    try:
        if module:
            importlib.import_module(module)
        return gym.spec(name)
    except (ImportError, gym.error.Error) as exc:
        raise ArgumentError(f"env {env_id!r} is not registered: {exc}") from None


def check_settings(config: TrackConfig) -> None:
    """Every key of ``config.agent_kwargs[agent]`` is an argument of that agent's factory, and every key of
    ``config.env_kwargs`` an argument of the env (or of ``gym.make``); ``config.agents`` are the track's agents.

    :raises ArgumentError: an unknown agent, or a key no signature takes (the message names it and the flag)
    """
    from agents.common.registry import factory

    for name in config.agents:
        _check_keys(config.agent_kwargs.get(name, {}), _parameters(factory(name)), f"--agent-kwargs: agent {name!r}")
    spec = registered_spec(config.env_id)
    if "strategy" in config.env_kwargs:
        raise ArgumentError("--env-kwargs: 'strategy' is set per run by --strategies, not in --env-kwargs")
    creator = spec.entry_point
    if isinstance(creator, str):
        creator = gym.envs.registration.load_env_creator(creator)
    params = _parameters(creator)
    if params is not None:  # gym.make's own keywords (max_episode_steps, ...) are fine too
        params = (params | _parameters(gym.make, named_only=True)) - {"id", "strategy"}
    _check_keys(config.env_kwargs, params, f"--env-kwargs: env {config.env_id!r}")


def _parameters(fn: Callable[..., Any], *, named_only: bool = False) -> set[str] | None:
    """The keyword names ``fn`` accepts, or None when it takes ``**kwargs`` (anything goes) unless ``named_only``."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    if not named_only and any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values()):
        return None
    return {n for n, p in sig.parameters.items() if p.kind in kinds}


def _check_keys(kwargs: Mapping[str, Any], known: Iterable[str] | None, what: str) -> None:
    if known is None:
        return
    known = sorted(known)
    for key in kwargs:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ArgumentError(f"{what} takes no argument {key!r}{hint}; it takes: {', '.join(known)}")
