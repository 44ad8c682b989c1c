"""Optimiser plugins behind one ask/tell agent interface (CMA-ES, Bayesian optimisation, RL, random
search). Built on :mod:`exo_gym`'s environment; ``exo_gym`` never imports this package.

    import gymnasium as gym, agents
    env = gym.make("exo_gym/EnergyShaping-v0", strategy=3)
    result = agents.run(agents.make("cmaes", popsize=8), env, budget=80, seed=0)
    result.best.reward, result.recommendation

============== ============================================ =============================
name           what                                         library
============== ============================================ =============================
random         uniform random search (the baseline)         numpy
cmaes          CMA-ES, optional Algorithm 1 of the paper    pycma (``cma``)
adaptive-cmaes CMA-ES choosing each trial's evaluation time pycma (``cma``)
               (human-in-the-loop adaptive sampling)
bo             GP Bayesian optimisation, optional Alg. 2    scikit-optimize
bo-optuna      GP Bayesian optimisation (logEI)             Optuna ``GPSampler`` (torch)
cbo            contextual GP-UCB over action x task         BoTorch (torch)
ccmaes         contextual CMA-ES over a linear map from     pycma (``cma``)
               task features to actions
ppo/sac/td3    RL baselines, one episode = one trial        stable-baselines3 (torch)
============== ============================================ =============================

The libraries are imported when an agent is made, so a missing optional one raises
:class:`~exo_gym.errors.MissingDependencyError` naming the pip line.
"""

from .common import (
    ENTRY_POINT_GROUP,
    Agent,
    AgentRunWarning,
    MissingDependencyError,
    RunCallback,
    RunError,
    Runner,
    RunResult,
    Trial,
    TrialSink,
    UnknownAgentError,
    available,
    make,
    register,
    run,
    unregister,
)

__version__ = "0.2.0"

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
    "__version__",
    "available",
    "make",
    "register",
    "run",
    "unregister",
]
