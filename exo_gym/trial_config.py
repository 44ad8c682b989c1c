"""A trial's protocol: how one walking trial is walked and judged, as one validated, frozen value.

:class:`TrialConfig` is what :func:`exo_gym.trial.evaluate` (``config=``) and the env
(``gym.make(..., trial=...)``) take; it is checked once, when it is made, so neither checks it again.
The default is the paper's protocol: the limit cycle found within 10 steps, a 50 N m actuator that may
not saturate, the Poincaré stability check on.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from .errors import ArgumentError, ArgumentTypeError
from .simulation import SimOptions
from .validation import boolean, integer, one_of, real, show

__all__ = ["MAX_STEPS", "METHODS", "SATURATION", "TrialConfig"]

#: The paper's exoskeleton torque bound per joint [N m].
SATURATION = 50.0
#: The most steps one trial may walk (``n_steps``): ten times the paper's 10 (a trial's time grows with its steps).
MAX_STEPS = 100
#: How a trial finds the step it scores: ``"newton"`` (default) walks until the step-to-step map is in
#: its linear regime, then corrects to the limit cycle by Newton's method; ``"fixed"`` walks exactly
#: ``n_steps`` steps and scores the last (the method before issue 16).
METHODS = ("newton", "fixed")


@dataclass(frozen=True)
class TrialConfig:
    """How a trial is walked and judged (checked here, once).

    :param method: how the scored step is found, :data:`METHODS`: ``"newton"`` (the limit cycle) or
        ``"fixed"`` (the ``n_steps``-th step)
    :param n_steps: steps a trial stands for, an integer in [1, :data:`MAX_STEPS`]: ``"fixed"`` walks
        them all and scores the last; ``"newton"`` walks at most these before it corrects to the limit
        cycle (a fall or an instability within them is found either way)
    :param u_max: actuator saturation per joint [N m], a finite real > 0 (the paper: 50)
    :param max_saturation_share: allowed share of the scored step spent saturated, in [0, 1] (the
        paper's |u| < sat: 0); more is infeasible
    :param stability: run the Poincaré stability check (``"fixed"``: 12 extra steps; ``"newton"``: the
        Arnoldi basis its Newton correction needs anyway, plus one or two steps at the limit cycle)
    :param options: integrator options (:class:`~exo_gym.simulation.SimOptions`; its ``u_max`` and
        ``record`` are set by the trial)
    :raises ArgumentTypeError: a field of the wrong kind (a string or bool for a number, ...)
    :raises ArgumentError: a field out of its bounds (NaN, inf, 0 steps, an unknown method)
    """

    method: str = "newton"
    n_steps: int = 10
    u_max: float = SATURATION
    max_saturation_share: float = 0.0
    stability: bool = True
    options: SimOptions = field(default_factory=SimOptions)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "method", one_of("method", self.method, METHODS))
        set_(self, "n_steps", integer("n_steps", self.n_steps, low=1, high=MAX_STEPS))
        set_(self, "u_max", real("u_max", self.u_max, low=0.0, low_open=True))
        set_(self, "max_saturation_share", real("max_saturation_share", self.max_saturation_share, low=0.0, high=1.0))
        set_(self, "stability", boolean("stability", self.stability))
        if not isinstance(self.options, SimOptions):
            raise ArgumentTypeError(f"options must be a SimOptions, got {type(self.options).__name__} {show(self.options)}")

    @classmethod
    def from_mapping(cls, name: str, value: Mapping[str, Any]) -> TrialConfig:
        """A config from a mapping of its fields (e.g. the JSON ``env_kwargs`` of a benchmark).

        :param name: the argument's name, for the messages (``"trial"``)
        :raises ArgumentError: an unknown field (naming it and the known ones)
        """
        if not isinstance(value, Mapping):
            raise ArgumentTypeError(f"{name} must be a TrialConfig or a dict of its fields, got {type(value).__name__} {show(value)}")
        known = {f.name for f in fields(cls)}
        unknown = [k for k in value if k not in known]
        if unknown:
            raise ArgumentError(f"{name}: unknown field(s) {', '.join(map(show, unknown))}; known: {sorted(known)}")
        try:
            return cls(**value)
        except ArgumentTypeError as exc:
            raise ArgumentTypeError(f"{name}: {exc}") from None
        except ArgumentError as exc:
            raise ArgumentError(f"{name}: {exc}") from None

    def replace(self, **changes: Any) -> TrialConfig:
        """A copy with some fields changed (checked again).

        :raises ArgumentError: an unknown field (naming it and the known ones)
        """
        known = [f.name for f in fields(self)]
        unknown = [k for k in changes if k not in known]
        if unknown:
            raise ArgumentError(f"TrialConfig.replace: unknown field(s) {', '.join(map(show, unknown))}; known: {sorted(known)}")
        return TrialConfig(**{**{name: getattr(self, name) for name in known}, **changes})
