"""exo_gym: a benchmark of exoskeleton energy-shaping control on a simulated 8-DOF human biped.

The data flow is one-way: :mod:`~exo_gym.kernels` (the compiled core, importing nothing else of the
package) -> :mod:`~exo_gym.model` (parameters), :mod:`~exo_gym.dynamics`, :mod:`~exo_gym.contact`
(the compiled terms' public face), :mod:`~exo_gym.shaping` (law 10) -> :mod:`~exo_gym.simulation`
(hybrid step, walk) -> :mod:`~exo_gym.limit_cycle` (the Poincaré map's fixed point and Jacobian) ->
:mod:`~exo_gym.gait` (the nominal gait) -> :mod:`~exo_gym.strategies`, :mod:`~exo_gym.tasks` (the
walking tasks and their suites), :mod:`~exo_gym.trial_config` (a trial's protocol) ->
:mod:`~exo_gym.trial` (one trial, its cost and feasibility) -> :mod:`~exo_gym.measurement`,
:mod:`~exo_gym.experiment` (what an experiment measures of it) -> :mod:`~exo_gym.env` (the Gymnasium
environment; its pictures in :mod:`~exo_gym.rendering`, its hooks the :mod:`~exo_gym.protocols`).
:class:`~exo_gym.biped.Biped` is the model's Python API; :mod:`~exo_gym.caching` holds every cache.

Importing the package registers the environments: ``exo_gym/EnergyShaping-v0`` (strategy as a kwarg,
default 6) and ``exo_gym/EnergyShaping-S2-v0`` .. ``-S8-v0`` (one per strategy of Table II). In a
fresh interpreter, ``gym.make("exo_gym:exo_gym/EnergyShaping-v0")`` imports the package first.
"""

import gymnasium as _gym

from . import caching as _caching

_caching.configure_numba_cache()  # before any kernel is decorated: numba picks its cache folder then

from ._version import __version__
from .biped import Biped
from .caching import clear_memos
from .gait import NominalGait, nominal_gait
from .model import JOINTS, PHASES, BipedParams, HumanGains
from .shaping import ShapingParams
from .simulation import SimOptions, StepResult, WalkResult, simulate_step, walk
from .strategies import STRATEGIES, Strategy, get_strategy
from .tasks import Task
from .trial import TrialResult, evaluate
from .trial_config import TrialConfig

__all__ = [
    "ENV_IDS",
    "JOINTS",
    "PHASES",
    "STRATEGIES",
    "Biped",
    "BipedParams",
    "HumanGains",
    "NominalGait",
    "ShapingParams",
    "SimOptions",
    "StepResult",
    "Strategy",
    "Task",
    "TrialConfig",
    "TrialResult",
    "WalkResult",
    "__version__",
    "clear_memos",
    "evaluate",
    "get_strategy",
    "nominal_gait",
    "simulate_step",
    "walk",
]

#: The registered environment ids.
ENV_IDS = ("exo_gym/EnergyShaping-v0",) + tuple(f"exo_gym/EnergyShaping-S{n}-v0" for n in range(2, 9))


def _register() -> None:
    for env_id in ENV_IDS:
        if env_id in _gym.registry:
            continue
        kwargs = {} if env_id.endswith("EnergyShaping-v0") else {"strategy": int(env_id.split("-S")[1][0])}
        _gym.register(id=env_id, entry_point="exo_gym.env:EnergyShapingEnv", kwargs=kwargs)


_register()
