"""The optimiser track (and the hil track, whose cells are built by :class:`.hil.HilConfig`): each unit is a
**cell**, one :func:`~agents.common.runner.run` of one agent on one strategy for one seed, on a fresh env and a fresh agent.

Its trials are committed to the store one by one as they end (:mod:`.sinks`); a cell killed mid-way is
resumed by replay (:mod:`.replay`): no finished trial is repeated or lost, the rows' primary key
``(unit_id, idx)`` makes a repeat impossible rather than unlikely.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from exo_gym.errors import ExoGymError

from .config import CellSpec, OptimiserConfig
from .replay import ReplayEnv
from .schedule import expected_cost, longest_first
from .settings import check_settings
from .sinks import cell_sink
from .store import Store, finite_or_none

__all__ = ["OptimiserTrack", "run_cell", "trial_row"]


class ResumeError(ExoGymError, RuntimeError):
    """A cell's stored trials cannot be replayed (a gap, or a warm start that is not stored)."""


def run_cell(spec: CellSpec, unit_id: int, invocation_id: int, prior: Sequence[Mapping[str, Any]],
             sink: tuple[str, str]) -> dict[str, Any]:
    """Run (or finish) one cell; every new trial goes to ``sink`` as it ends.

    :param prior: the cell's stored rows, replayed before anything is simulated
    :param sink: ``("store", path)`` (write to the SQLite file) or ``("queue", name)`` (a Dask queue)
    :return: the outcome (status, error, provenance, counts and times)
    :raises KeyboardInterrupt: the run was interrupted (its trials so far are stored)
    """
    import agents
    import exo_gym  # noqa: F401  (registers the env ids)

    t0, started = time.perf_counter(), time.time()
    prior = sorted(prior, key=lambda r: r["idx"])[: spec.budget]
    if [r["idx"] for r in prior] != list(range(len(prior))):
        raise ResumeError(f"{spec.label}: the stored trials are not 0..{len(prior) - 1} (a gap): cannot replay")
    n_prior = len(prior)
    if n_prior and spec.env_kwargs.get("warm_start"):
        raise ResumeError(f"{spec.label}: an env with warm_start=True cannot be resumed mid-way (start state not stored)")
    agent = agents.make(spec.agent.partition("@")[0], **dict(spec.agent_kwargs))  # "cmaes@60s": a labelled cmaes
    if n_prior and agent.warm_start_commit:
        raise ResumeError(
            f"{spec.label}: the agent moves the warm start (Algorithm 1/2) during the replayed trials; the "
            "env's start state is not stored, so this cell cannot be resumed mid-way"
        )
    out = cell_sink(sink, lambda trial: trial_row(spec, unit_id, invocation_id, trial, agent.version), unit_id, n_prior)
    env = ReplayEnv(gym.make(spec.env_id, strategy=spec.strategy, **dict(spec.env_kwargs)), prior)
    try:
        result = agents.run(agent, env, budget=spec.budget, seed=spec.seed, on_error="warn", sink=out)
    finally:
        env.close()
        out.close()
    if result.interrupted:
        raise KeyboardInterrupt(spec.label)
    if result.error is not None:
        status, error = "failed", f"{result.error.source} {result.error.stage}: {result.error.type}: {result.error.message}"
    else:
        status, error = "done", None
    best = result.best
    return {
        "unit_id": unit_id,
        "label": spec.label,
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "status": status,
        "error": error,
        "traceback": result.error.traceback if result.error is not None else None,
        "provenance": result.agent,
        "n_prior": n_prior,
        "n_replayed": env.n_replayed,
        "n_live": env.n_live,
        "n_total": result.n_trials,
        "wall_time": time.perf_counter() - t0,
        "started": started,
        "finished": time.time(),
        "best_reward": None if best is None else best.reward,
    }


def trial_row(spec: CellSpec, unit_id: int, invocation_id: int, trial: Any, agent_version: str) -> dict[str, Any]:
    """The store row of one :class:`~agents.common.runner.Trial`."""
    info = trial.info
    return {
        "unit_id": unit_id,
        "idx": int(trial.index),
        "agent": spec.agent,
        "agent_version": str(agent_version),
        "strategy": spec.strategy,
        "seed": int(spec.seed),
        "batch": int(trial.batch),
        "action": [float(x) for x in np.asarray(trial.action).reshape(-1)],
        "params": {k: float(v) for k, v in trial.params.items()},
        "reward": float(trial.reward),
        "best_reward": finite_or_none(trial.best_reward),
        "cost": finite_or_none(info.get("cost")),
        "reduction": finite_or_none(info.get("reduction")),
        "feasible": int(bool(trial.feasible)),
        "reason": str(trial.reason),
        "metabolic_cost": finite_or_none(info.get("metabolic_cost"), missing=-1.0),
        "passive_metabolic_cost": finite_or_none(info.get("passive_metabolic_cost"), missing=-1.0),
        "eval_time": float(trial.eval_time),
        "agent_time": float(trial.agent_time),
        "wall_clock": time.time(),
        "invocation_id": int(invocation_id),
        "info": info,
    }


class _Cell:
    """A cell to run: its spec and store id."""

    __slots__ = ("spec", "unit_id")

    def __init__(self, spec: CellSpec, unit_id: int) -> None:
        self.spec, self.unit_id = spec, unit_id

    @property
    def key(self) -> str:
        return self.spec.label


class OptimiserTrack:
    """The optimiser track over ``config`` (an :class:`~.config.OptimiserConfig` or a :class:`~.hil.HilConfig`)."""

    phases = 1

    def __init__(self, config: OptimiserConfig | Any, name: str = "optimisers") -> None:
        self.config = config
        self.name = name
        self._specs = config.cells()
        self._ids: list[int] = []
        self._store: Store | None = None
        self._invocation_id = 0

    def check(self) -> None:
        check_settings(self.config)

    def prepare(self, store: Store) -> None:
        self._ids = store.ensure_cells(
            [dict(agent=s.agent, strategy=s.strategy, seed=s.seed, budget=s.budget, agent_kwargs=s.agent_kwargs,
                  env_kwargs=s.env_kwargs, env_id=s.env_id) for s in self._specs], None, track=self.name)

    def run_record(self) -> dict[str, Any]:
        return {"preset": self.config.preset, "config": self.config.as_dict(), "env_id": self.config.env_id}

    def plan(self, store: Store, invocation_id: int, phase: int) -> tuple[list[_Cell], int]:
        self._store, self._invocation_id = store, invocation_id
        todo: list[tuple[_Cell, int]] = []
        cells_now = {c["unit_id"]: c for c in store.cells()}
        counts = store.trial_counts(self._ids)
        for spec, cid in zip(self._specs, self._ids):
            n = counts.get(cid, 0)
            if n >= spec.budget:
                if cells_now[cid]["status"] != "done":  # killed after its last trial: nothing left to simulate
                    store.set_cell(cid, status="done", invocation_id=invocation_id)
                continue
            todo.append((_Cell(spec, cid), n))
        todo = longest_first(todo, lambda t: expected_cost(t[0].spec, done=t[1]))  # LPT: the long GP runs first
        return [c for c, _ in todo], len(self._specs)

    def call(self, cell: _Cell, sink: tuple[str, str]):
        prior = self._store.trials(cell.unit_id)  # read at each (re)submission: a rerun replays them
        return run_cell, (cell.spec, cell.unit_id, self._invocation_id, prior, sink)

    def finish(self, store: Store, invocation_id: int, cell: _Cell, outcome: Mapping[str, Any]) -> None:
        store.set_cell(cell.unit_id, status=outcome["status"], error=outcome["error"],
                       provenance=outcome.get("provenance"), wall_time=outcome.get("wall_time"), invocation_id=invocation_id)
        if outcome.get("started") is not None:
            store.add_unit_span(cell.unit_id, invocation_id, outcome["started"], outcome["finished"])

    def crashed(self, cell: _Cell, exc: BaseException) -> dict[str, Any]:
        tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        return {"unit_id": cell.unit_id, "label": cell.key, "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                "traceback": tb, "provenance": None, "n_live": 0, "n_replayed": 0, "wall_time": None}

    def on_item(self, store: Store, item: tuple) -> None:
        if item[0] == "trial":
            # a task the cluster re-ran after losing a worker sends rows already stored: keep the first
            store.add_trial(item[1], on_duplicate="ignore")
        else:
            store.add_agent_time(item[1], item[2], item[3])

    def progress(self, store: Store, units: Sequence[_Cell]) -> tuple[int, int, float | None]:
        n, best = store.progress(self._ids)
        return n, sum(s.budget for s in self._specs), best

    def interrupted(self, store: Store, units: Sequence[_Cell], finished: set[str]) -> None:
        for cell in units:
            if cell.key not in finished:
                store.set_cell(cell.unit_id, status="interrupted", error="interrupted (SIGINT/SIGTERM)")
