"""The paper's cost (11) of one step: the human's joint torques, squared, averaged over the step.

``J_j = integral(tau_h_j^2 dt) / (T (m g l)^2)`` per joint j (dimensionless; ``T`` the step's
duration [s], ``m g l`` the biped's weight times its leg length [N m]), ``J = sum_j J_j``. The
integrals come from the simulator (:attr:`~exo_gym.simulation.StepResult.tau_h_sq`, integrated with
the dynamics). Used by :mod:`exo_gym.gait` (the nominal gait's cost) and :mod:`exo_gym.trial`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .model import BipedParams
from .simulation import StepResult

__all__ = ["step_cost"]


def step_cost(step: StepResult, params: BipedParams) -> NDArray[np.float64]:
    """Cost (11) per joint (5,) of a completed step (``step.ok``); their sum is the step's J."""
    return step.tau_h_sq / (step.duration * params.mgl**2)
