"""What a running bench invocation shows: the one-time simulator compile announced (and kept out of the ETA), then a
progress bar of trials stored, the best reduction so far and the units done."""

from __future__ import annotations

import logging
import math
import time
from typing import Any

__all__ = ["COMPILE_NOTICE", "ProgressBar", "compiled", "warm_up"]

logger = logging.getLogger(__name__)

#: What a bench invocation says before the numba kernels are compiled (once per exo_gym version and machine).
COMPILE_NOTICE = "compiling the simulator once, about 30 s (later runs load it from the cache)"


def compiled() -> bool:
    """Whether this exo_gym's kernels are in numba's cache already (False: the next process compiles them)."""
    from exo_gym.caching import kernel_cache_dir

    folder = kernel_cache_dir()
    return folder is not None and folder.is_dir() and any(folder.rglob("*.nbi"))


def warm_up(announce: bool = True) -> float:
    """Compile (or load) the simulator in this process before any worker starts or any bar shows, so the
    compile is said and not counted in the bar's ETA; returns its seconds.

    :param announce: log :data:`COMPILE_NOTICE` (INFO) when it compiles (the command line prints it)
    """
    from .worker import warm_simulator

    if announce and not compiled():
        logger.info(COMPILE_NOTICE)
    t0 = time.perf_counter()
    warm_simulator()
    return time.perf_counter() - t0


class ProgressBar:
    """A tqdm bar of trials (``total`` of the invocation, ``initial`` stored already), with the best reduction so
    far and the units done; ``enabled=False`` shows nothing."""

    def __init__(self, total: int, initial: int, enabled: bool, unit: str = "trial", desc: str = "bench") -> None:
        from tqdm.auto import tqdm

        self._bar: Any = tqdm(total=total, initial=initial, unit=unit, desc=desc, disable=not enabled,
                              dynamic_ncols=True, smoothing=0.05)

    def update(self, n: int, best: float | None = None, units_done: int | None = None,
               units: int | None = None) -> None:
        """Show ``n`` trials done (absolute), the best feasible reduction (a fraction) and the units done."""
        if n > self._bar.n:
            self._bar.update(n - self._bar.n)
        parts = []
        if best is not None or units is None:
            parts.append(f"best reduction {'-' if best is None or not math.isfinite(best) else f'{100 * best:.1f}%'}")
        if units is not None:
            parts.append(f"units {units_done}/{units}")
        self._bar.set_postfix_str(", ".join(parts), refresh=False)

    def close(self) -> None:
        self._bar.close()
