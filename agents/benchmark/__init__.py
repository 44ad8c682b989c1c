"""The shared benchmark: optimisers compared on every strategy, the paper's figures, parallel and distributed.

    exo-gym bench --quick --out results && exo-gym report results

=================  ====================================================================================
module             what
=================  ====================================================================================
``config``         :class:`BenchConfig` (agents x strategies x seeds, budget), the ``quick``/``paper`` presets
``store``          :class:`Store`: the SQLite store of a results folder (one row per walking trial)
``settings``       :func:`check_settings`: agent and env keyword arguments against their signatures
``lock``           :func:`bench_lock`: one bench per results folder (``fcntl.flock``, the holder's pid)
``runner``         :func:`run_benchmark`: cells in local processes or on Dask; resume by replay
``analysis``       :func:`load_tables`: the store as pandas tables (one row per trial / per run), pure analysis
``report``         :func:`write_report`: Markdown (and :mod:`figures`' PNGs: Fig. 2, Table III, Fig. 3, ...)
``cli``            the ``exo-gym`` console script: the whole command tree, ``bench`` and ``report`` here
``transfer*``      ``--track transfer`` (issue 13): task suites, jobs and store tables, report, CLI hooks
``scaling``        ``exo-gym scaling``: paper-preset wall time, 1 -> 2 worker speed-up
=================  ====================================================================================
"""

from .config import PRESETS, BenchConfig, CellSpec
from .store import Store, StoreError

__all__ = ["PRESETS", "BenchConfig", "CellSpec", "Store", "StoreError", "run_benchmark", "write_report"]


def __getattr__(name: str):
    if name == "run_benchmark":
        from .runner import run_benchmark

        return run_benchmark
    if name == "write_report":
        from .report import write_report

        return write_report
    raise AttributeError(name)
