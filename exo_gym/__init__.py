"""exo_gym: a benchmark of exoskeleton energy-shaping control on a simulated 8-DOF human biped.

The data flow is one-way: :mod:`~exo_gym.model` (parameters) -> :mod:`~exo_gym.dynamics`,
:mod:`~exo_gym.contact` (compiled terms) -> :mod:`~exo_gym.simulation` (hybrid step, walk) ->
:mod:`~exo_gym.gait` (Poincaré fixed point and stability). :class:`~exo_gym.biped.Biped` is the model's
Python API.
"""

from ._version import __version__
from .biped import Biped
from .gait import NominalGait, nominal_gait
from .model import JOINTS, PHASES, BipedParams, HumanGains
from .simulation import SimOptions, StepResult, WalkResult, simulate_step, walk

__all__ = [
    "JOINTS",
    "PHASES",
    "Biped",
    "BipedParams",
    "HumanGains",
    "NominalGait",
    "SimOptions",
    "StepResult",
    "WalkResult",
    "__version__",
    "nominal_gait",
    "simulate_step",
    "walk",
]
