"""The compiled core of the simulator: numba kernels only, no Python API (that is :mod:`exo_gym.simulation`).

=================  ==========================================================================
module             what it holds
=================  ==========================================================================
``layout``         every packed vector the kernels exchange, declared once, and its offsets
``outcomes``       the outcome codes of a step and their reasons
``linalg``         small in-place Cholesky factorisations and solves
``rhs``            the right-hand side of one contact phase (dynamics, human PD, exoskeleton torque)
``events``         the phases' end events and failure checks, and the record row
``integrator``     Dormand-Prince 5(4) with dense output and event location over one phase
``step``           the hybrid step: heel, foot-flat impact, flat, toe, heel strike
=================  ==========================================================================

The kernels read the model's compiled equations from :mod:`exo_gym.dynamics` and
:mod:`exo_gym.contact` and the shaping law from :mod:`exo_gym.shaping`. This file imports nothing of
its own, so :mod:`exo_gym.dynamics` can take :data:`JIT` and :mod:`.linalg` from here without a cycle.
"""

from __future__ import annotations

from ..caching import configure_numba_cache

__all__ = ["JIT"]

#: Options of every compiled kernel; cached in exo_gym's cache folder, never in the package (:mod:`exo_gym.caching`).
JIT = {"cache": configure_numba_cache(), "error_model": "numpy"}
