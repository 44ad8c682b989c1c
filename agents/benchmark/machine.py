"""The machine's numerical fingerprint, and the environment that pins its kernels (issue 24, item 1).

Measured on this project's machine (AMD EPYC, AVX-512; numpy's OpenBLAS picks its SkylakeX kernels):
forcing another CPU's kernels changes the *physics*: the real env's rewards move by 1e-13 to 1e-6
(relative) with OpenBLAS' Haswell or SandyBridge kernels (``OPENBLAS_CORETYPE``), and numba's
``generic`` target (no FMA: ``exo_gym.shaping`` compiles with ``fastmath={"contract"}``) moves them too;
numba's ``haswell`` target gives the host's numbers. Of the agents on a BLAS-free toy, only ``cbo``
(scipy's L-BFGS-B, whose BLAS calls are OpenBLAS') changed with the OpenBLAS kernels; torch's AVX2
dispatch (``ATEN_CPU_CAPABILITY``) and MKL's AVX2 path changed none of the torch agents' tiny runs.

:data:`PINNED_KERNELS` fixes those choices, so every x86-64 CPU with AVX2 and FMA (Intel since
Haswell, AMD since Zen) runs the same kernels of the same wheels: a worker started with
:func:`pinned_environment` computes what the same worker computes on another such machine. It must be
in the worker's environment before numpy, torch or numba load (a spawned process, a Dask worker's
``env``), so the benchmark's worker launcher applies it, and records :func:`fingerprint` with the run.
It does not cover other architectures (ARM), other library versions, or libm differences.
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
