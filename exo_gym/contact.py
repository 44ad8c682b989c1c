"""Contact phases, constraints, constraint forces and impact maps: the public face of the compiled
kernels of :mod:`exo_gym.kernels.contact` (where the phases' constraints and embeddings are
tabulated). Every function reads the packed parameter vector ``p`` of :meth:`~exo_gym.model.BipedParams.pack`.
"""

from __future__ import annotations

from .kernels.contact import (
    constraint_bias,
    constraint_jacobian,
    constraint_value,
    embed,
    foot_flat_impact,
    ground_height,
    heel_strike_impact,
    multipliers,
    n_constraints,
    relabel,
)

__all__ = [
    "constraint_bias",
    "constraint_jacobian",
    "constraint_value",
    "embed",
    "foot_flat_impact",
    "ground_height",
    "heel_strike_impact",
    "multipliers",
    "n_constraints",
    "relabel",
]
