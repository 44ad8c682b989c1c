"""The compiled core of the simulator: numba kernels only, no Python API (that is :mod:`exo_gym.simulation`).

=================  ==========================================================================
module             what it holds
=================  ==========================================================================
``layout``         every packed vector the kernels exchange, declared once, and its offsets
``phases``         the contact phases' codes and names
``outcomes``       the outcome codes of a step and their reasons
``linalg``         small in-place Cholesky factorisations and solves
``dynamics``       M(q), C(q, q'), N(q), the named points (the chain's closed forms)
``contact``        the phases' constraints and embeddings, the multipliers, the impact maps
``shaping``        the energy-shaping law (10)
``rhs``            the right-hand side of one contact phase (dynamics, human PD, exoskeleton torque)
``events``         the phases' end events and failure checks, and the record row
``integrator``     Dormand-Prince 5(4) with dense output and event location over one phase
``step``           the hybrid step: heel, foot-flat impact, flat, toe, heel strike
=================  ==========================================================================

The package imports nothing else of exo_gym: every compiled function and every constant compiled into
one lives here, so a hash of these files (:func:`exo_gym.caching.kernel_fingerprint`) names exactly the
code numba caches. The kernels are cached on disk when ``numba.config.CACHE_DIR`` is set when this file
is imported; :mod:`exo_gym` sets it (:func:`exo_gym.caching.configure_numba_cache`) before it imports
anything of its own, and clears it when no cache folder is usable, so numba never caches in the package.
"""

from __future__ import annotations

from numba.core import config as _numba_config

__all__ = ["JIT"]

#: Options of every compiled kernel.
JIT = {"cache": bool(_numba_config.CACHE_DIR), "error_model": "numpy"}
