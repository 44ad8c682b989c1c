"""The machine's numerical fingerprint, and the environment that pins its kernels (issue 24, item 1).

On one machine the benchmark is deterministic: the same command stores the same trials in another process,
with 1 or N local workers and on Dask (``tests/test_benchmark_determinism.py``). Across machines the kernels
that numpy's and scipy's OpenBLAS, numba and torch choose for the CPU change the last digits, and some agents
turn a last digit into another trajectory. Measured on this project's machine (AMD EPYC, AVX-512: OpenBLAS'
SkylakeX kernels, numba's ``znver4`` target, torch's AVX512 dispatch) by forcing another CPU's kernels on a
small real-env unit (every agent, strategy 3, seed 0, 7 trials of 2 steps: ``exo-gym bench optimisers
--workers 1``), against the host's kernels:

==========================================  ========================  ==========================================
forced                                      rewards of the same       agents whose actions changed (from trial)
                                            actions (relative shift)
==========================================  ========================  ==========================================
``OPENBLAS_CORETYPE=Haswell``               up to 1e-11               cbo (5)
``OPENBLAS_CORETYPE=SandyBridge``           up to 1e-11               cbo (5)
``NUMBA_CPU_NAME=generic`` (no FMA)         up to 3e-10               cbo (5)
``ATEN_CPU_CAPABILITY=default`` (no SIMD)   identical                 ppo (1), sac (4), td3 (5)
all of :data:`PINNED_KERNELS`               up to 1e-11               cbo (5), ppo (1), sac (6)
==========================================  ========================  ==========================================

In full-length trials (the env's default, as the presets run them) the shift is larger: up to 3e-8 with the
Haswell and 5e-9 with the SandyBridge kernels (``random``, strategies 3 and 6, 10 trials each). Over 30 trials
of 2 steps with the Haswell kernels ``bo-optuna``'s actions changed from trial 13, ``bo``'s and ``cmaes``' did
not. So no trajectory is bit-identical on a CPU whose kernels differ (the simulator's own rewards move);
``random`` (actions from the seed alone) and the CMA-ES agents (``cmaes``, ``adaptive-cmaes``, ``ccmaes``:
rank-based updates) keep their actions, so their figures agree to that shift; the GP-based agents (``cbo``
within 7 trials, ``bo-optuna`` within 30; ``bo`` kept its actions over 30 but fits a GP as they do) and the
torch agents (``ppo``, ``sac``, ``td3``, with torch's kernels) follow other trajectories, and their figures
agree only statistically, over seeds. numba's ``haswell`` target computes the host's numbers (the pinned
row's shift of the rewards is OpenBLAS').

:data:`PINNED_KERNELS` fixes those choices, so that every x86-64 CPU with AVX2 and FMA (Intel since Haswell,
AMD since Zen) runs the same kernels of the same wheels. It must be in the environment before numpy, torch or
numba load, and in every process of a run: the bench's own process (``--workers 1`` runs there, and the Python
API's ``run_track`` runs in the caller's process), the local workers and the Dask workers. The benchmark
therefore does not apply it: pinning only the workers would make ``--workers 1`` and ``--workers 2`` differ,
and pinning by default would change every figure computed on this machine so far (the table's last row).
Pinning is opt-in: ``export`` the variables (:func:`pinned_environment` gives such an environment) in the
shell that starts ``exo-gym bench`` and the Dask workers. :func:`fingerprint` says which kernels a process
runs. Pinning does not cover other architectures (ARM), other library versions, or libm differences.
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import Mapping
from typing import Any

__all__ = ["PINNED_KERNELS", "fingerprint", "pinned_environment"]

#: The environment variables that pin the numerical kernels, and their pinned values.
PINNED_KERNELS: Mapping[str, str] = {
    "OPENBLAS_CORETYPE": "Haswell",  # numpy's / scipy's OpenBLAS (a DYNAMIC_ARCH build) kernels
    "NUMBA_CPU_NAME": "haswell",  # numba's code generation target (FMA on; exo_gym's kernels)
    "ATEN_CPU_CAPABILITY": "avx2",  # torch's vectorised CPU kernels
    "MKL_CBWR": "AVX2",  # torch's MKL: conditional numerical reproducibility on the AVX2 path
}


def pinned_environment(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """A copy of ``env`` (default ``os.environ``) with :data:`PINNED_KERNELS` set where ``env`` does not
    set them (a user's own setting is kept)."""
    out = dict(os.environ if env is None else env)
    for key, value in PINNED_KERNELS.items():
        out.setdefault(key, value)
    return out


def fingerprint() -> dict[str, Any]:
    """What decides this process' floating-point results: CPU, kernels chosen, library versions.

    ``openblas`` lists the loaded OpenBLAS libraries' kernel architecture and version (threadpoolctl);
    ``torch_cpu_capability`` is None when torch is not imported; ``pinned`` has the pinning variables set.
    """
    import numpy as np
    import scipy
    from threadpoolctl import threadpool_info

    out: dict[str, Any] = {
        "machine": platform.machine(),
        "processor": platform.processor() or None,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "openblas": [{"architecture": i.get("architecture"), "version": i.get("version")}
                     for i in threadpool_info() if i.get("internal_api") == "openblas"],
        "pinned": {k: os.environ[k] for k in PINNED_KERNELS if k in os.environ},
    }
    try:
        import llvmlite.binding as llvm
        import numba

        out["numba"] = numba.__version__
        out["numba_target"] = os.environ.get("NUMBA_CPU_NAME") or llvm.get_host_cpu_name()
    except ImportError:  # pragma: no cover - numba is a dependency
        out["numba"] = out["numba_target"] = None
    torch = sys.modules.get("torch")
    out["torch"] = None if torch is None else torch.__version__
    out["torch_cpu_capability"] = None if torch is None else torch.backends.cpu.get_cpu_capability()
    return out
