"""A worker process's life: the compiled simulator loaded once at its start, death with its parent, and
the start of each unit reported to the executor (so a lost worker's unit is known).

Local workers die (SIGTERM) as soon as the main process dies, so they write nothing more; a kill
mid-transaction leaves no partial row (SQLite rolls it back).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

__all__ = ["init_worker", "run_reported", "warm_simulator"]

_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_started: Any = None  # the executor's queue of (unit key, pid), set by init_worker


def warm_simulator() -> None:
    """Load the compiled simulator (numba cache, compiling it if missing) and the passive gait: one short trial;
    what it compiled is recorded in the cache's manifest at once (a worker may be killed before it exits)."""
    from exo_gym.caching import record_kernel_cache
    from exo_gym.strategies import get_strategy
    from exo_gym.trial import evaluate
    from exo_gym.trial_config import TrialConfig

    s = get_strategy(3)
    evaluate(s, s.default, config=TrialConfig(n_steps=1, stability=False))
    record_kernel_cache()


def init_worker(parent_pid: int | None = None, started: Any = None, warm: bool = True) -> None:
    """A local worker's initializer: die with ``parent_pid``, report unit starts to ``started``, warm up.

    :param parent_pid: the process that must stay alive: the worker then dies on SIGTERM (the default action,
        set explicitly) and gets SIGTERM once it is orphaned (the main process was killed)
    :param started: a ``multiprocessing`` queue that receives ``(unit key, pid)`` as each unit starts
    :param warm: load the simulator now (False for an env that does not use it, a test's)
    """
    global _started
    _started = started
    if parent_pid is not None:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        _sigterm_when_orphaned(parent_pid)
    if warm:
        warm_simulator()


def run_reported(key: str, fn: Callable[..., Any], args: tuple) -> Any:
    """``fn(*args)`` in a worker, after telling the executor that unit ``key`` started in this process."""
    if _started is not None:
        _started.put((key, os.getpid()))
    return fn(*args)


def _sigterm_when_orphaned(parent_pid: int) -> None:
    """Have the kernel send this process SIGTERM when its parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``: no
    thread, no polling); elsewhere a daemon thread checks the parent once a second."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ok = ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
        except (OSError, AttributeError):
            ok = False
        if ok:
            if os.getppid() != parent_pid:  # orphaned before the request took effect
                os.kill(os.getpid(), signal.SIGTERM)
            return
    threading.Thread(target=_poll_parent, args=(parent_pid,), name="exo-gym-orphan-watch", daemon=True).start()


def _poll_parent(parent_pid: int, period: float = 1.0) -> None:
    while os.getppid() == parent_pid:
        time.sleep(period)
    os.kill(os.getpid(), signal.SIGTERM)
