"""The shared benchmark: three tracks (optimisers, hil, transfer) over one executor and one store.

    exo-gym bench optimisers --quick --out results && exo-gym report results

====================  ====================================================================================
module                what
====================  ====================================================================================
``config``            :class:`~agents.benchmark.config.TrackConfig`, the optimiser track's :class:`~agents.benchmark.config.OptimiserConfig`, its presets
``hil``               :class:`~agents.benchmark.hil.HilConfig`: optimisers against a measured participant (experiment minutes)
``transfer``          :class:`~agents.benchmark.transfer.TransferConfig` and the transfer track (one set vs per-task vs contextual)
``transfer_tasks``    the transfer track's suites and its env over a task set
``track``             the :class:`~agents.benchmark.track.Track` protocol (plan units, run one, record it) and the :class:`~agents.benchmark.track.Summary`
``optimisers``        the optimiser (and hil) track: one cell = one :func:`~agents.common.runner.run`
``driver``            :func:`~agents.benchmark.driver.run_track`: lock, record the invocation, run each phase's units
``executor``          in-process / local processes (a lost worker replaced) / Dask
``worker``            a worker process's start (the simulator loaded once), death with its parent
``replay``            :class:`~agents.benchmark.replay.ReplayEnv`: resume a unit by replaying its stored trials
``sinks``             where a unit's trials go: the SQLite file or a Dask queue
``progress``          the one-time compile announced, the progress bar
``provenance``        package versions, the env's spec, the git commit
``store``             :class:`~agents.benchmark.store.Store`: the SQLite store of a results folder (one table of units, one of trials)
``store_upgrade``     copy a store of an older schema version into a new one (``exo-gym store upgrade``)
``lock``              one bench per results folder
``settings``          agent and env keyword arguments checked against their signatures
``schedule``          longest first; ``--estimate``'s projected wall time
``analysis``          the store as pandas tables, the report's analysis
``report``            the optimiser report: Markdown and :mod:`~agents.benchmark.figures`' PNGs
``hil_report``        the hil report (``hil.md``): reduction against experiment minutes, the winner's curse, r*
``hil_results``       the hil runs read back from a store: each run's choice, true and measured, r*
``hil_figures``       the hil report's PNGs
``transfer_results``  the transfer track's results as numbers (per method, task and seed), the order of tasks
``transfer_report``   the transfer report (``transfer.md``): the store read into results, its sections
``transfer_stats``    the transfer report's intervals, paired comparisons against one set and generated answer
``transfer_figures``  the transfer report's figures (the question, the matrix, adaptation) and its one palette
``reference``         reference results: a results folder reduced to a versioned file, a new run placed beside it
``timing``            idle share of the workers
``scaling``           ``exo-gym scaling``: paper-preset wall time, 1 -> 2 worker speed-up
====================  ====================================================================================
"""

from .config import PRESETS, OptimiserConfig, TrackConfig
from .driver import run_track
from .hil import HIL_PRESETS, HilConfig
from .store import Store, StoreError
from .track import Summary, Track
from .transfer import TRANSFER_PRESETS, TransferConfig

__all__ = ["HIL_PRESETS", "PRESETS", "TRANSFER_PRESETS", "HilConfig", "OptimiserConfig", "Store", "StoreError",
           "Summary", "Track", "TrackConfig", "TransferConfig", "run_track"]
