"""Which cell runs first, and how long a benchmark will take: longest-processing-time-first (LPT).

Both pools take the cells in the order given (the local ``ProcessPoolExecutor`` hands the next queued
cell to the first free worker; on Dask the order is the tasks' priority). Sorting the cells by their
expected run time, longest first, is Graham's LPT rule: the makespan is at most 4/3 - 1/(3W) of the
optimum on W workers, and the long GP runs do not end up as a tail on one worker while the others idle.

The expected run time of a cell is ``budget x (simulation per trial + optimiser per trial)``, the
optimiser's part from :data:`AGENT_SECONDS` (it grows with the history for GP agents). It only has to
rank the cells; :func:`estimate` projects a whole benchmark's wall time from measured run times instead
(``exo-gym bench optimisers|hil --estimate`` prints both).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeVar

from exo_gym.errors import ArgumentError

if TYPE_CHECKING:
    from .config import CellSpec, OptimiserConfig
    from .hil import HilConfig

__all__ = ["AGENT_SECONDS", "CBO_COSTS", "SET_WALK_SECONDS", "SIM_SECONDS", "TRANSFER_SIM_SECONDS", "Estimate",
           "cbo_ask_seconds", "cbo_seconds", "duration", "estimate", "estimate_lines", "expected_cost", "list_schedule",
           "longest_first", "measured_costs", "transfer_unit_cost"]

#: One walking trial's simulation [s] (10 steps and the Poincaré check, ``exo-gym speed``: 80-140 ms).
SIM_SECONDS = 0.1
#: The optimiser's own time per trial [s] on a 4-parameter strategy, mean over a run of
#: :data:`REFERENCE_BUDGET` trials, by agent; rough. ``bo``: skopt's defaults (agent version 2, the memo GP), fitted
#: to the CPU time of whole ``exo-gym bench hil`` runs of 120 and 60 trials on strategies 3, 5 and 6 (0.60-0.88 s,
#: the model within 30 % of each; the 3.0 s this replaced, wall times of ``python -m agents.benchmark.skopt_compare``
#: with the older GP, projected the hil paper preset 4x too long); ``bo-optuna``: the README's 0.15 s; the others
#: are smaller. Agents not listed count 0.
AGENT_SECONDS: dict[str, float] = {"bo": 0.75, "bo-optuna": 0.15, "cbo": 0.5, "ppo": 0.02, "sac": 0.05, "td3": 0.05,
                                   "cmaes": 0.001, "random": 0.0}
#: Agents whose time per trial grows (about linearly) with the number of trials told, and with the number of
#: parameters d as ``1 + (d - 4) / 32`` (1.6x at d = 24, as measured for ``bo``): GP models.
GROWING = frozenset({"bo", "bo-optuna", "cbo"})
#: The budget [trials] at which :data:`AGENT_SECONDS` were measured.
REFERENCE_BUDGET = 150

#: One transfer-track walk on one task [s of CPU on one core], strategy 3, its env's set-up and reset included:
#: ``python tools/transfer_calibrate.py oracle`` measured 51-97 ms per trial of CMA-ES on 8 tasks, 2 of each kind
#: (subjects 51, impaired 73, speeds 67-92, slopes 78-97; 73 weighted by the ``all`` suite's kinds), and ``units``
#: 91 ms per trial of the paper task's oracle, 93 of a cold adaptation, 69 of a held-out walk and 116 of a
#: matrix row (an env made per walk).
TRANSFER_SIM_SECONDS = 0.085
#: One task's walk of a one-set candidate [s of CPU on one core] (its envs made once; ``units``: the ``full``
#: preset's mean one set: 135 s for its 40 candidates x 64 training tasks).
SET_WALK_SECONDS = 0.053
#: ``cbo``'s own time [s of CPU on one core] at n told trials (m = n / 1000), strategy 3: each ask
#: ``ask0 + ask2 m^2`` (the UCB's optimisation over the posterior), each update of the GP with new trials
#: ``update0 + update3 m^3`` (its Cholesky), each hyperparameter fit (L-BFGS on the marginal likelihood)
#: ``fit_base + fit m^fit_power`` from gpytorch's defaults or ``fit_base + warm m^warm_power`` from the last
#: fitted values (``fit_from_last``). ``python tools/transfer_calibrate.py cbo-costs`` (the ``all`` suite's 64
#: contexts, a synthetic reward) measured asks of 0.104 s at 250 told and 0.107 s at 500 (``ask2``), updates of
#: 0.006 and 0.013 s, cold fits of 17 and 60 s (``fit``, ``fit_power``); ``cbo`` on ``slopes-quick`` (60 trials)
#: about 1 s a warm fit (``fit_base``); ``units --run cbo --budget 10`` (the ``full`` preset's cbo unit at 640
#: trials, real rewards, ``refit_growth=0.2``) 355 s of CPU over its first 586 trials, 50 of them its walks:
#: 0.5 s per ask with its fits, the UCB's optimisation taking more L-BFGS steps than on the synthetic reward
#: (``ask0``), then more than 130 s for its warm fit at 586 told (``warm``, ``fit``: a fit from the last values
#: costs about as much as a cold one on real rewards).
CBO_COSTS: dict[str, float] = {"ask0": 0.45, "ask2": 0.016, "update0": 0.005, "update3": 0.064, "fit_base": 1.0,
                               "fit": 350.0, "fit_power": 1.84, "warm": 350.0, "warm_power": 1.84}

T = TypeVar("T")


def expected_cost(spec: CellSpec, done: int = 0) -> float:
    """Expected seconds of the cell's trials still to run (``done`` of its ``budget`` stored already)."""
    agent = spec.agent.partition("@")[0]  # "cmaes@60s": a labelled cmaes
    per_trial = AGENT_SECONDS.get(agent, 0.0)
    left = max(0, spec.budget - done)
    if agent in GROWING:  # trial n takes 2 per_trial n / REFERENCE_BUDGET: per_trial on average over a reference run
        agent_time = per_trial * (spec.budget * (spec.budget + 1) - done * (done + 1)) / REFERENCE_BUDGET
        agent_time *= 1.0 + (_dim(spec.strategy) - 4) / 32
    else:
        agent_time = per_trial * left
    return left * SIM_SECONDS + agent_time


def cbo_seconds(trials: int, options: Mapping[str, object] | None = None) -> float:
    """``cbo``'s own seconds over a run of ``trials`` (:data:`CBO_COSTS`), its GP's updates and hyperparameter
    fits placed by its options' schedule (``n_initial_points``, ``refit_growth``, ``fit_from_last``,
    ``update_every``; the defaults of :class:`agents.bo_contextual.ContextualBO` otherwise)."""
    o = dict(options or {})
    n0, growth = int(o.get("n_initial_points", 10)), float(o.get("refit_growth", 0.0))
    every, warm = int(o.get("update_every", 1)), bool(o.get("fit_from_last", False))
    c = CBO_COSTS
    total, held, hyper = 0.0, -1, -1
    for n in range(max(2, n0), trials):  # the asks after the Sobol points, with n trials told
        m = n / 1000
        if held < 0 or n - held >= every:
            held = n
            total += c["update0"] + c["update3"] * m**3
            if hyper < 0 or n >= hyper * (1.0 + growth):
                if warm and hyper >= 0:  # from the last fit's values (the first fit starts cold)
                    total += c["fit_base"] + c["warm"] * m ** c["warm_power"]
                else:
                    total += c["fit_base"] + c["fit"] * m ** c["fit_power"]
                hyper = n
        total += cbo_ask_seconds(n)
    return total


def cbo_ask_seconds(told: int) -> float:
    """``cbo``'s seconds of one ask (or recommendation) with ``told`` trials in its GP (:data:`CBO_COSTS`)."""
    return CBO_COSTS["ask0"] + CBO_COSTS["ask2"] * (told / 1000) ** 2


def transfer_unit_cost(agent: str | None, trials: int, budget: int, agent_kwargs: Mapping[str, object] | None = None,
                       strategy: str = "3", *, set_walks: bool = False) -> float:
    """Expected seconds of one transfer unit: ``trials`` walks (:data:`TRANSFER_SIM_SECONDS` each, or
    :data:`SET_WALK_SECONDS` for a one-set candidate's walks, ``set_walks``) and the agent's own time over its
    ``budget`` steps (``cbo``: :func:`cbo_seconds`; a GP agent of :data:`GROWING` as in :func:`expected_cost`;
    None: walks only, no agent).

    :param trials: the trials walked (a one-set step walks every training task)
    :param budget: the agent's steps (asks)
    """
    walks = trials * (SET_WALK_SECONDS if set_walks else TRANSFER_SIM_SECONDS)
    if agent is None:
        return walks
    if agent == "cbo":
        agent_time = cbo_seconds(budget, agent_kwargs)
    elif agent in GROWING:
        agent_time = AGENT_SECONDS[agent] * budget * (budget + 1) / REFERENCE_BUDGET * (1.0 + (_dim(strategy) - 4) / 32)
    else:
        agent_time = AGENT_SECONDS.get(agent, 0.0) * budget
    return walks + agent_time


@functools.cache
def _dim(strategy: str) -> int:
    """Parameters of a registered strategy (4 for a name that is not one: a test env's)."""
    from exo_gym.strategies import get_strategy

    try:
        return get_strategy(strategy).dim
    except ValueError:
        return 4


def longest_first(items: Sequence[T], cost: Callable[[T], float]) -> list[T]:
    """``items`` by ``cost`` descending; equal costs keep their order (a stable sort)."""
    return sorted(items, key=lambda x: -cost(x))


def list_schedule(costs: Sequence[float], workers: int) -> list[float]:
    """Each worker's busy time when ``workers`` take the tasks in the given order, each next task going to
    the worker that frees first (a pool's behaviour); the makespan is the maximum.

    :raises ArgumentError: workers < 1 or a negative or non-finite cost
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ArgumentError(f"workers must be an integer >= 1, got {workers!r}")
    loads = [0.0] * workers
    for c in costs:
        if not (math.isfinite(c) and c >= 0):
            raise ArgumentError(f"task costs must be finite and >= 0, got {c!r}")
        i = min(range(workers), key=loads.__getitem__)
        loads[i] += c
    return loads


@dataclass(frozen=True)
class Estimate:
    """A projected benchmark: ``wall`` [s] on ``workers``, ``cpu`` [s] (sum of the run times), the
    idle share of that schedule, per-agent CPU [s], and which (agent, strategy) borrowed another
    strategy's measurement (``borrowed[(agent, strategy)] = measured strategy``)."""

    wall: float
    cpu: float
    workers: int
    n_cells: int
    idle_share: float
    per_agent: dict[str, float]
    borrowed: dict[tuple[str, str], str]


def estimate(config: OptimiserConfig | HilConfig, measured: Mapping[tuple[str, str], float], workers: int,
             dims: Mapping[str, int] | None = None) -> Estimate:
    """Project ``config``'s wall time on ``workers`` from measured run times, scheduled LPT.

    :param measured: seconds of one run of ``config.budget`` trials per (agent, strategy); a strategy not
        measured for an agent takes that agent's measured strategy of the nearest dimension (the larger on
        a tie)
    :param dims: strategy name -> number of parameters (default: the registered strategies')
    :raises ArgumentError: an agent of ``config`` without any measurement
    """
    if dims is None:
        from exo_gym.strategies import get_strategy

        dims = {s: get_strategy(s).dim for s in {*config.strategies, *(s for _, s in measured)}}
    costs: list[float] = []
    per_agent: dict[str, float] = {}
    borrowed: dict[tuple[str, str], str] = {}
    for spec in config.cells():
        have = [s for a, s in measured if a == spec.agent]
        if not have:
            raise ArgumentError(f"no measured run of agent {spec.agent!r} (measured: {sorted(measured)})")
        s = spec.strategy if spec.strategy in have else min(
            have, key=lambda m: (abs(dims[m] - dims[spec.strategy]), -dims[m]))
        if s != spec.strategy:
            borrowed[(spec.agent, spec.strategy)] = s
        c = float(measured[(spec.agent, s)])
        costs.append(c)
        per_agent[spec.agent] = per_agent.get(spec.agent, 0.0) + c
    loads = list_schedule(sorted(costs, reverse=True), workers)
    wall = max(loads)
    cpu = sum(costs)
    return Estimate(wall=wall, cpu=cpu, workers=workers, n_cells=len(costs),
                    idle_share=0.0 if wall <= 0 else max(0.0, 1.0 - cpu / (workers * wall)), per_agent=per_agent,
                    borrowed=borrowed)


def measured_costs(cells: Sequence[Mapping[str, object]], config: OptimiserConfig | HilConfig) -> dict[tuple[str, str], float]:
    """Median stored run time per (agent, strategy) of the ``done`` cells (``Store.cells()`` rows) whose agent
    (a hil run's label, ``bo@60s``), budget, agent kwargs and env kwargs are those of one of ``config``'s cells,
    on any strategy (other settings are another benchmark)."""
    import statistics

    wanted = {_settings(c.agent, c.budget, c.agent_kwargs, c.env_kwargs) for c in config.cells()}
    groups: dict[tuple[str, str], list[float]] = {}
    for c in cells:
        if (c["status"] != "done" or c["wall_time"] is None
                or _settings(c["agent"], c["budget"], c["agent_kwargs"], c["env_kwargs"]) not in wanted):
            continue
        groups.setdefault((str(c["agent"]), str(c["strategy"])), []).append(float(c["wall_time"]))
    return {k: statistics.median(v) for k, v in groups.items()}


def _settings(agent: object, budget: object, agent_kwargs: object, env_kwargs: object) -> tuple[str, int, str, str]:
    """A cell's settings but its strategy and seed, comparable (the kwargs as sorted JSON)."""
    import json

    return (str(agent), int(budget), json.dumps(agent_kwargs or {}, sort_keys=True),
            json.dumps(env_kwargs or {}, sort_keys=True))


def estimate_lines(config: OptimiserConfig | HilConfig, folder: str, workers: int) -> list[str]:
    """``exo-gym bench optimisers|hil --estimate``: the projected wall time of ``config`` on ``workers`` by the cost
    model :func:`expected_cost`, then, when ``folder`` holds a store, from its stored run times (e.g. one seed of
    the same preset on two strategies), as printed lines.

    :raises ArgumentError: an agent of ``config`` without a stored run in an existing store
    """
    from .store import NoStoreError, Store

    cells = config.cells()
    model = [expected_cost(c) for c in cells]
    lines = [(f"cost model (expected_cost): {len(model)} runs, CPU {duration(sum(model))}; longest first on {workers} "
              f"workers: wall {duration(max(list_schedule(sorted(model, reverse=True), workers)))}")]
    try:
        with Store(folder, create=False, read_only=True) as store:
            measured = measured_costs(store.cells(), config)
    except NoStoreError:
        lines.append(f"no runs stored in {folder} to measure: run one seed of the same settings there first "
                     f"(e.g. --seeds 1 --out {folder}) for a projection from measured times")
        return lines
    est = estimate(config, measured, workers)
    budgets = sorted({c.budget for c in cells})
    per_run = f"{budgets[0]} trials" if len(budgets) == 1 else f"{budgets[0]}-{budgets[-1]} trials"
    lines.append(f"measured in {folder}: " + ", ".join(f"{a} s{s} {t:.1f} s" for (a, s), t in sorted(measured.items()))
                 + f" per run of {per_run} (median over its seeds)")
    if est.borrowed:
        lines.append("not measured, taken from the nearest dimension: "
                     + ", ".join(f"{a} s{s} <- s{m}" for (a, s), m in sorted(est.borrowed.items())))
    lines.append(f"estimate: {est.n_cells} runs, CPU {duration(est.cpu)} ("
                 + ", ".join(f"{a} {duration(t)}" for a, t in est.per_agent.items())
                 + f"); longest first on {workers} workers: wall {est.wall:.1f} s ({duration(est.wall)}), "
                 f"idle {100 * est.idle_share:.1f} % (pool start and worker warm-up not included)")
    return lines


def duration(seconds: float) -> str:
    """``"1 h 05 min"``, ``"12 min 30 s"`` or ``"4.2 s"``."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    h, rem = divmod(round(seconds), 3600)
    return f"{h} h {rem // 60:02d} min" if h else f"{rem // 60} min {rem % 60:02d} s"
