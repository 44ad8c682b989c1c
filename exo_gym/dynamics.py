"""The rigid-body dynamics of the 8-DOF planar biped: M(q), dM/dq, C(q, dq), N(q), named points, energy.

The terms are compiled kernels (:mod:`exo_gym.kernels.dynamics`, where their derivation is); this module
is their public face, with the names of :func:`~exo_gym.kernels.dynamics.points`' rows. Every function reads the packed
parameter vector ``p`` of :meth:`~exo_gym.model.BipedParams.pack`; :class:`~exo_gym.biped.Biped` is the
validated Python API over them.
"""

from __future__ import annotations

from .kernels.dynamics import (
    christoffel_matrix,
    coriolis_matrix,
    coriolis_vector,
    dynamics_into,
    gravity,
    kinetic_energy,
    mass_matrix,
    mass_matrix_derivative,
    points,
    potential_energy,
    segment_angles,
    segment_rates,
    swing_heel_jacobian,
)

__all__ = [
    "POINT_NAMES",
    "christoffel_matrix",
    "coriolis_matrix",
    "coriolis_vector",
    "dynamics_into",
    "gravity",
    "kinetic_energy",
    "mass_matrix",
    "mass_matrix_derivative",
    "points",
    "potential_energy",
    "segment_angles",
    "segment_rates",
    "swing_heel_jacobian",
]

#: The rows of :func:`~exo_gym.kernels.dynamics.points`, in order.
POINT_NAMES = (
    "heel",
    "ankle",
    "knee",
    "hip",
    "swing_knee",
    "swing_ankle",
    "swing_heel",
    "toe",
    "swing_toe",
    "com",
)
