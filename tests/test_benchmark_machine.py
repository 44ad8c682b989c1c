"""agents.benchmark.machine: the pinned kernels reach a fresh process; the fingerprint says what ran."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agents.benchmark.machine import PINNED_KERNELS, fingerprint, pinned_environment

ROOT = Path(__file__).resolve().parents[1]


def test_pinned_environment_keeps_the_users_own_settings():
    env = pinned_environment({"PATH": "/bin", "OPENBLAS_CORETYPE": "Zen"})
    assert env["OPENBLAS_CORETYPE"] == "Zen" and env["PATH"] == "/bin"
    assert all(env[k] == v for k, v in PINNED_KERNELS.items() if k != "OPENBLAS_CORETYPE")


def test_fingerprint_names_the_kernels():
    fp = fingerprint()
    assert {"machine", "numpy", "scipy", "openblas", "numba_target", "torch", "pinned"} <= set(fp)
    json.dumps(fp)  # storable with a run


@pytest.mark.slow
def test_a_pinned_worker_runs_the_pinned_kernels():
    script = "import json; from agents.benchmark.machine import fingerprint; print(json.dumps(fingerprint()))"
    base = {k: v for k, v in os.environ.items() if k not in PINNED_KERNELS}
    env = pinned_environment({**base, "PYTHONPATH": str(ROOT)})
    proc = subprocess.run([sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True, text=True,
                          check=True)
    fp = json.loads(proc.stdout)
    assert fp["pinned"] == dict(PINNED_KERNELS)
    assert fp["numba_target"] == "haswell"
    if fp["openblas"]:  # numpy's wheels bundle a DYNAMIC_ARCH OpenBLAS: it obeys OPENBLAS_CORETYPE
        assert {lib["architecture"] for lib in fp["openblas"]} == {"Haswell"}


def test_the_guide_exports_the_pinned_kernels():
    """docs/guide/benchmark.md's opt-in pinning line sets exactly :data:`PINNED_KERNELS`."""
    text = (ROOT / "docs" / "guide" / "benchmark.md").read_text(encoding="utf-8")
    (line,) = [t for t in text.splitlines() if t.startswith("export ") and "OPENBLAS_CORETYPE" in t]
    assert dict(kv.split("=", 1) for kv in line.split()[1:]) == dict(PINNED_KERNELS)
