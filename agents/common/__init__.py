"""The core every agent shares: the :class:`~agents.common.base.Agent` contract, the registry and the runner."""

from .base import Agent, MissingDependencyError
from .callbacks import RunCallback, TrialSink
from .registry import ENTRY_POINT_GROUP, UnknownAgentError, available, make, register, unregister
from .runner import AgentRunWarning, RunError, Runner, RunResult, Trial, run

__all__ = [
    "ENTRY_POINT_GROUP",
    "Agent",
    "AgentRunWarning",
    "MissingDependencyError",
    "RunCallback",
    "RunError",
    "RunResult",
    "Runner",
    "Trial",
    "TrialSink",
    "UnknownAgentError",
    "available",
    "make",
    "register",
    "run",
    "unregister",
]
