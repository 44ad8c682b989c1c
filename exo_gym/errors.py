"""The package's exceptions and warnings: one base class for each, as Gymnasium's ``error.Error``.

Every error that exo_gym or its ``agents`` raise on purpose derives from :class:`ExoGymError`, so a
caller can catch the package's errors in one ``except`` clause; the concrete classes also derive from
the built-in exception a caller would expect (:class:`ValueError` for a bad value, :class:`TypeError`
for a value of the wrong kind, :class:`ImportError` for a missing optional library), so existing
``except ValueError`` code keeps working. The command line maps :class:`ExoGymError` to exit status 2
with a one-line message.
"""

from __future__ import annotations

__all__ = [
    "AgentError",
    "ArgumentError",
    "ArgumentTypeError",
    "ExoGymError",
    "ExoGymWarning",
    "MissingDependencyError",
    "UnknownFieldError",
    "SimulationError",
    "StateError",
]


class ExoGymError(Exception):
    """Base class of every error exo_gym raises on purpose."""


class ArgumentError(ExoGymError, ValueError):
    """An argument has the right kind but a value the package cannot use (NaN, out of range, a bad shape)."""


class UnknownFieldError(ExoGymError, KeyError):
    """A name that a fixed table does not hold (a field or column of a packed vector's layout)."""


class ArgumentTypeError(ExoGymError, TypeError):
    """An argument is of the wrong kind (a string where a number is due, a bool, a dict, ...)."""


class StateError(ExoGymError, RuntimeError):
    """A call that the object's state does not allow (``step()`` before ``reset()``, an agent not set up)."""


class AgentError(ExoGymError, RuntimeError):
    """An agent broke the ask/tell contract (a wrong number of actions, a non-finite action, an unexpected model)."""


class SimulationError(ExoGymError, RuntimeError):
    """The simulation cannot do what was asked (the passive gait fails as a trial)."""


class MissingDependencyError(ExoGymError, ImportError):
    """An optional library that a feature needs is not installed; the message says what to install."""


class ExoGymWarning(UserWarning):
    """Base class of every warning exo_gym issues."""
