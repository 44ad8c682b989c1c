"""``agents.common.base.limit_threads``: the BLAS/OpenMP limit inside, the original outside, and the
threadpoolctl controller cached between calls (rescanned only after an import)."""

from __future__ import annotations

import sys
import types

from threadpoolctl import threadpool_info

from agents.common import base
from agents.common.base import limit_threads


def _threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info()]


def test_limit_threads_limits_inside_and_restores_after():
    before = _threads()
    with limit_threads(1):
        assert all(n == 1 for n in _threads())
    assert _threads() == before
    with limit_threads(None):
        assert _threads() == before


def test_the_controller_is_reused_until_a_module_is_imported(monkeypatch):
    first = base._threadpools()
    assert base._threadpools() is first
    with limit_threads(1):
        pass
    assert base._threadpools() is first
    monkeypatch.setitem(sys.modules, "exo_gym_test_new_module", types.ModuleType("x"))
    assert base._threadpools() is not first  # a new module may have brought a native library
