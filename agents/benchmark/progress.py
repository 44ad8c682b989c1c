"""What a running bench shows: a progress bar of trials stored, the best reduction so far and the units done,
with an ETA that leaves out the start-up.

Until the first trials of a phase are stored the bar says what it waits for (:data:`COMPILE_NOTICE` while the
simulator compiles in this process, :data:`~agents.benchmark.executor.WORKERS_COMPILE_NOTICE` while Dask workers
compile it, :data:`STARTING` while the workers import their libraries and load the compiled simulator); the ETA is measured from then on: the trials stored since the first ones over the seconds since
they were seen, so neither the one-time compile nor the workers' start-up (torch, Optuna, numba's cache) is
counted in the rate.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any, TextIO

__all__ = ["COMPILE_NOTICE", "STARTING", "ProgressBar", "compiled", "warm_up"]

logger = logging.getLogger(__name__)

#: What a bench says before the numba kernels are compiled (once per exo_gym version and machine).
COMPILE_NOTICE = "compiling the simulator once, about 30 s (later runs load it from the cache)"
#: The bar's status until the first trials are stored.
STARTING = "starting workers…"
#: The bar's layout: tqdm's without its own rate and ETA (the postfix carries this bar's).
_FORMAT = "{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"


def compiled() -> bool:
    """Whether this exo_gym's kernels are in numba's cache already (False: the next process compiles them)."""
    from exo_gym.caching import kernel_cache_dir

    folder = kernel_cache_dir()
    return folder is not None and folder.is_dir() and any(folder.rglob("*.nbi"))


def warm_up(announce: bool = True) -> float:
    """Compile (or load) the simulator in this process before any worker starts, so the compile is said and
    not counted in the bar's ETA; returns its seconds.

    :param announce: log :data:`COMPILE_NOTICE` (INFO) when it compiles (the command line prints it)
    """
    from .worker import warm_simulator

    if announce and not compiled():
        logger.info(COMPILE_NOTICE)
    t0 = time.perf_counter()
    warm_simulator()
    return time.perf_counter() - t0


def _clock_text(seconds: float) -> str:
    """``h:mm:ss`` (or ``m:ss`` under an hour) of a non-negative number of seconds."""
    s = round(seconds)
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class ProgressBar:
    """A tqdm bar of trials (``total`` of the phase, ``initial`` stored already), its ETA, the best reduction so
    far and the units done; ``enabled=False`` shows nothing (the ETA is still computed).

    :param status: what the bar says until the first trials are stored (:data:`STARTING`; :meth:`set_status`)
    :param clock: seconds of a monotonic clock (a test's fake one)
    :param file: where the bar is drawn (default: tqdm's, stderr)
    """

    def __init__(self, total: int, initial: int, enabled: bool, unit: str = "trial", desc: str = "bench", *,
                 status: str = STARTING, clock: Callable[[], float] = time.monotonic,
                 file: TextIO | None = None) -> None:
        from tqdm.auto import tqdm

        self._bar: Any = tqdm(total=total, initial=initial, unit=unit, desc=desc, disable=not enabled,
                              dynamic_ncols=True, bar_format=_FORMAT, file=file)
        self._total, self._n, self._clock = total, initial, clock
        self._status = status
        self._first: tuple[float, int] | None = None  # (clock, trials) when the first trials were seen stored
        self._best: float | None = None
        self._units: tuple[int | None, int | None] = (None, None)
        self._show()

    def set_status(self, text: str) -> None:
        """What the bar says instead of an ETA while no trial is stored yet (e.g. :data:`COMPILE_NOTICE`)."""
        self._status = text
        self._show()

    def eta(self) -> float | None:
        """Seconds left at the rate measured since the first trials were stored; None until it is measured."""
        if self._first is None:
            return None
        t0, n0 = self._first
        elapsed, done = self._clock() - t0, self._n - n0
        if done <= 0 or elapsed <= 0:
            return None
        return max(0, self._total - self._n) * elapsed / done

    def text(self) -> str:
        """The bar's postfix: the ETA (or its status before the first trials), the best reduction, the units."""
        if self._first is None:
            parts = [self._status]
        else:
            eta = self.eta()
            parts = [f"ETA {'-' if eta is None else _clock_text(eta)}"]
        best, (units_done, units) = self._best, self._units
        if best is not None or units is None:
            parts.append(f"best reduction {'-' if best is None or not math.isfinite(best) else f'{100 * best:.1f}%'}")
        if units is not None:
            parts.append(f"units {units_done}/{units}")
        return ", ".join(parts)

    def update(self, n: int, best: float | None = None, units_done: int | None = None,
               units: int | None = None) -> None:
        """Show ``n`` trials stored (absolute), the best feasible reduction (a fraction) and the units done."""
        new = n - self._n
        if new > 0:
            if self._first is None:
                self._first = (self._clock(), n)
            self._n = n
        self._best, self._units = best, (units_done, units)
        self._bar.set_postfix_str(self.text(), refresh=new <= 0)
        if new > 0:  # the count and its postfix drawn together
            self._bar.update(new)

    def _show(self) -> None:
        self._bar.set_postfix_str(self.text(), refresh=True)

    def close(self) -> None:
        self._bar.close()
