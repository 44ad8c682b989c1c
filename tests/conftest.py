"""Shared fixtures. Test data is read from ``../shared/data`` (never copied into the repository)."""

from __future__ import annotations

import os
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from exo_gym.biped import Biped
from exo_gym.gait import nominal_gait

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("EXO_GYM_SHARED", ROOT.parent / "shared"))
REFERENCE_CYCLE = SHARED / "data" / "reference-limit-cycle" / "x_8dof.mat"


@pytest.fixture(scope="session")
def biped() -> Biped:
    return Biped()


@pytest.fixture(scope="session")
def gait():
    return nominal_gait()


#: The environment of the shared Dask cluster's workers: thread counts other than a test's ``--workers 1``
#: bench (the determinism test compares the two; distributed's nanny sets the workers' hash seed itself).
DASK_WORKER_ENV = {"OMP_NUM_THREADS": "2", "OPENBLAS_NUM_THREADS": "2", "MKL_NUM_THREADS": "2"}
#: A test cluster's scheduler serves its HTTP routes (health, metrics) on a free port, not on 8787: the
#: pytest-xdist workers' clusters would collide there (distributed then warns and takes another port).
NO_FIXED_PORT = {"dashboard_address": ":0"}


@pytest.fixture(scope="session")
def dask_cluster():
    """One Dask ``LocalCluster`` per test process (2 worker processes of one thread each, on loopback, with
    :data:`DASK_WORKER_ENV`), shared by the tests that run a track on Dask: a cluster's start and its workers'
    imports cost seconds. A test makes its own ``distributed.Client`` of it; skipped without distributed."""
    distributed = pytest.importorskip("distributed", reason="Dask distributed is not installed")
    with mock.patch.dict(os.environ, DASK_WORKER_ENV):  # the worker processes inherit it at their start
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                           dashboard_address=None, scheduler_kwargs=NO_FIXED_PORT)
    with cluster:
        yield cluster


@pytest.fixture()
def count_calls(monkeypatch):
    """``count_calls(owner, name)``: wrap ``owner.name`` so each call appends 1 to the returned list (a test
    counts solves instead of timing them: a loaded machine is slow, not wrong)."""

    def wrap(owner, name: str) -> list[int]:
        calls: list[int] = []
        real = getattr(owner, name)

        def counting(*args, **kwargs):
            calls.append(1)
            return real(*args, **kwargs)

        monkeypatch.setattr(owner, name, counting)
        return calls

    return wrap


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_configuration(rng: np.random.Generator) -> np.ndarray:
    """A configuration spread over walking-like angles (not only near zero)."""
    q = np.empty(8)
    q[:2] = rng.normal(scale=0.3, size=2)
    q[2:] = rng.uniform(-1.2, 1.2, size=6)
    return q


@pytest.fixture(scope="session")
def reference_cycle() -> np.ndarray:
    if not REFERENCE_CYCLE.is_file():
        pytest.skip(f"reference limit cycle not found at {REFERENCE_CYCLE} (set EXO_GYM_SHARED to the shared folder)")
    import scipy.io

    return scipy.io.loadmat(str(REFERENCE_CYCLE))["xs"]
