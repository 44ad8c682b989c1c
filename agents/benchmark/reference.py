"""Reference results: a finished results folder reduced to a compact, versioned JSON file, and a new run
placed beside it (``exo-gym report DIR``'s section "Beside the reference results").

A **reference file** holds per-run summaries, never every trial:

- ``optimisers``: per agent x strategy x seed, the best-so-far torque reduction (fraction, floored at the
  passive gait) at the trial counts of ``checkpoints``, the final best, the feasible share, the best reward
  (penalties included) and the trials to reach each of ``targets`` (None: not reached within the budget);
- ``hil``: per agent@time x strategy x seed, the recommendation's true and measured reduction after each of
  ``minutes`` of experiment, and the optimum r* per strategy (best true reduction in the store);
- ``transfer``: per method x strategy x seed x held-out task, the zero-shot reduction (0 when infeasible:
  exoskeleton off), feasibility and regret (points below the task's own optimum), the nearest training task's
  optimum walked there (method ``nearest``, from the transfer matrix), the oracles (every task's
  per-task optimum and its trials), each method's learning trials, and each adaptation run's final best and
  trials to 90 % of the optimum.

Its metadata say what makes a new run comparable and how the file was made: ``format``,
``format_version`` (:data:`FORMAT_VERSION`), ``track``, ``preset``, the whole resolved ``config`` of the
bench, the ``commands`` that ran it, ``exo_gym`` version and ``git_commit``, the package ``versions``, the
env's registered ``env_spec``, the ``machine`` (:func:`machine_fingerprint`), the bench's ``workers``,
``wall_time`` [s, summed over its invocations; one killed before it finished counts up to its last stored
trial], ``untimed_invocations`` (killed ones with no timed trial: their time is missing) and ``created`` (UTC). :func:`build_reference` makes the dict, :func:`write_reference` the file,
:func:`load_reference` reads one back (checking the format and its version), :func:`shipped` lists the
files in ``agents/benchmark/reference_data/`` (one per track and preset, ``TRACK-PRESET.json``).

:func:`placement_section` is the report's section: a results folder's rows beside the reference rows of
the same track and preset, after :func:`incomparable` found their settings comparable (same env, budget,
strategies, ...; seeds may differ), with bootstrap intervals (:func:`.statistics.bootstrap_ci`) and a
paired comparison (:func:`.statistics.paired_comparison`) of each new agent against the best reference
agent on the seeds (and tasks) both ran. The reference agents are not rerun. :func:`reference_tables`
is a reference's rows alone (the documentation's results page).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import socket
import time
import warnings
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exo_gym.errors import ArgumentError, ExoGymError, ExoGymWarning
from exo_gym.validation import count

from .store import Store

__all__ = [
    "ADAPT_TARGET",
    "CHECKPOINTS",
    "COMPARABLE",
    "DATA",
    "FORMAT",
    "FORMAT_VERSION",
    "HIL_MINUTES",
    "TRACKS",
    "IncompleteRunError",
    "NoInvocationError",
    "ReferenceFormatError",
    "ReferenceMachineWarning",
    "build_reference",
    "find_reference",
    "incomparable",
    "load_reference",
    "machine_fingerprint",
    "placement_section",
    "preset_name",
    "reference_name",
    "reference_tables",
    "section_beside",
    "shipped",
    "source_line",
    "summarise",
    "track_of_config",
    "write_reference",
]

#: The ``format`` field of every reference file.
FORMAT = "exo_gym.reference"
#: The version of the file layout this module writes and reads (a change of the keys increments it).
FORMAT_VERSION = 1
#: The tracks a reference can hold.
TRACKS = ("optimisers", "hil", "transfer")
#: The shipped reference files: ``TRACK-PRESET.json``.
DATA = Path(__file__).resolve().with_name("reference_data")
#: Trial counts at which an optimiser run's best-so-far reduction is kept (those up to its budget, and the budget).
CHECKPOINTS = (1, 2, 5, 10, 20, 30, 50, 75, 100, 150, 200, 300, 500)
#: Experiment minutes at which a hil run's recommendation is kept (those up to the run's minutes, and those).
HIL_MINUTES = (1, 2, 5, 10, 15, 20, 30, 45, 60, 90, 120)
#: The fraction of a held-out task's optimum an adaptation run's trials are counted to (the transfer report's).
ADAPT_TARGET = 0.9

#: Per track, the config fields a new run must share with the reference to be placed beside it.
COMPARABLE: Mapping[str, tuple[str, ...]] = {
    "optimisers": ("env_id", "env_kwargs", "budget"),
    "hil": ("env_id", "env_kwargs", "measurement", "measurement_options", "evaluation_times", "minutes"),
    "transfer": ("env_id", "env_kwargs", "suite", "budget", "adapt_budget", "cvar_alpha"),
}
_CONFIDENCE = 0.95


class ReferenceFormatError(ExoGymError, ValueError):
    """A file is not a reference file this exo_gym reads (not JSON, another format, another format version)."""


class IncompleteRunError(ExoGymError, RuntimeError):
    """A results folder's run is not finished (units pending, failed or interrupted): no reference is built from it."""


class NoInvocationError(ExoGymError, LookupError):
    """A results folder's store records no ``exo-gym bench`` invocation of the track (a store written by
    other means): its settings, hence its comparability, are unknown."""


class ReferenceMachineWarning(ExoGymWarning):
    """A reference is built on another host than the one that ran its bench: its machine is not recorded."""


# -- reading a store ------------------------------------------------------------------------------------


def track_of_config(config: Mapping[str, Any]) -> str:
    """The track of an invocation's stored config: ``transfer`` (its ``track`` field), ``hil`` (it has a
    ``measurement``) or ``optimisers``."""
    if config.get("track") == "transfer":
        return "transfer"
    return "hil" if "measurement" in config else "optimisers"


def preset_name(preset: str | None) -> str | None:
    """The ``--preset`` name of a stored preset label: ``hil-quick`` and ``transfer:quick`` are ``quick``;
    ``quick (modified)`` (flags changed) is ``quick (modified)``."""
    if preset is None:
        return None
    for prefix in ("hil-", "transfer:"):
        if preset.startswith(prefix):
            return preset[len(prefix):]
    return preset


def _jsonable(x: Any) -> Any:
    """``x`` as strict JSON values: numpy scalars as Python numbers, NaN and infinities as None."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.generic,)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _f(x: Any) -> float | None:
    """A finite float, or None."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def _invocations(store: Store, track: str) -> list[dict[str, Any]]:
    return [r for r in store.invocations() if r["config"] and track_of_config(r["config"]) == track]


def _tracks(store: Store) -> list[str]:
    return [t for t in TRACKS if store.has_units(t)]


def _pick_track(store: Store, track: str | None) -> str:
    held = _tracks(store)
    if track is not None:
        if track not in TRACKS:
            raise ArgumentError(f"track must be one of {', '.join(TRACKS)}, got {track!r}")
        if track not in held:
            raise ArgumentError(f"track: {store.path} holds no {track} units (it holds: {', '.join(held) or 'none'})")
        return track
    if not held:
        raise ArgumentError(f"{store.path} holds no units of any track: run exo-gym bench TRACK first")
    if len(held) > 1:
        raise ArgumentError(f"track: {store.path} holds the tracks {', '.join(held)}; name the one to use")
    return held[0]


def summarise(directory: str | os.PathLike[str], track: str | None = None) -> dict[str, Any]:
    """The per-run summaries of a results folder's ``track`` (default: the one it holds), with the last
    invocation's ``preset`` and ``config``: the body of a reference file (see the module docstring).

    :raises ArgumentError: the folder holds no units of ``track``, or several tracks and ``track`` is None
    :raises NoInvocationError: the store records no bench invocation of the track
    :raises NoStoreError: no store in the folder
    """
    with Store(directory, create=False, read_only=True) as store:
        track = _pick_track(store, track)
        invocations = _invocations(store, track)
        if not invocations:
            raise NoInvocationError(f"{store.path} records no exo-gym bench {track} invocation, so its settings are "
                                    "unknown")
        last = invocations[-1]
        units = store.units(track=track)
        body: dict[str, Any] = {"track": track, "preset": preset_name(last["preset"]), "config": last["config"],
                                "units": {"total": len(units),
                                          "done": sum(u["status"] == "done" for u in units)}}
        summary = {"optimisers": _optimisers, "hil": _hil, "transfer": _transfer}[track](store, units, last["config"])
    body.update(summary)
    return body


def _checkpoints(budget: int) -> list[int]:
    return sorted({c for c in CHECKPOINTS if c < budget} | {int(budget)})


def _optimisers(store: Store, units: list[dict[str, Any]], config: Mapping[str, Any]) -> dict[str, Any]:
    from .analysis import run_table, trial_table
    from .report import DEFAULT_TARGETS

    ids = {u["unit_id"] for u in units}
    cells = [c for c in store.cells() if c["unit_id"] in ids]
    trials = trial_table([r for r in store.trials(with_info=False) if r["unit_id"] in ids], cells)
    checkpoints = _checkpoints(int(config["budget"]))
    runs = []
    for run in run_table(trials).itertuples():
        bsf = trials.loc[trials["unit_id"] == run.unit_id, "best_so_far_reduction"].to_numpy()
        runs.append({
            "agent": run.agent, "strategy": str(run.strategy), "seed": int(run.seed), "budget": int(run.budget),
            "n": int(run.n), "feasible_share": run.n_feasible / run.n, "final": float(run.reduction),
            "best_reward_any": _f(run.best_reward_any), "metabolic_reduction": _f(run.metabolic_reduction),
            "best_so_far": [float(bsf[min(c, len(bsf)) - 1]) for c in checkpoints],
            "trials_to_target": [_trials_to(bsf, t) for t in DEFAULT_TARGETS],
        })
    return {"checkpoints": checkpoints, "targets": list(DEFAULT_TARGETS), "runs": runs}


def _trials_to(best_so_far: np.ndarray, target: float) -> int | None:
    """1-based trials until the best-so-far reduction (n,) reaches ``target``; None if it never does."""
    from .analysis import trials_to_reach

    n = trials_to_reach(best_so_far, target)
    return int(n) if math.isfinite(n) else None


def _hil(store: Store, units: list[dict[str, Any]], config: Mapping[str, Any]) -> dict[str, Any]:
    from .hil import REFERENCE

    minutes = sorted({float(m) for m in HIL_MINUTES if m < float(config["minutes"])} | {float(config["minutes"])})
    ids = {u["unit_id"]: u for u in units}
    rows: dict[int, list[dict[str, Any]]] = defaultdict(list)
    for r in store.trials():
        if r["unit_id"] in ids:
            rows[r["unit_id"]].append(r)
    optimum: dict[str, float] = {}
    runs = []
    for uid, unit in ids.items():
        mine = rows.get(uid, [])
        if unit["method"].endswith(f"@{REFERENCE}"):  # r*: the noise-free reference run's best, as the hil report's
            for r in mine:
                true = _f(r["info"].get("true_reduction"))
                if r["feasible"] and true is not None:
                    optimum[unit["strategy"]] = max(optimum.get(unit["strategy"], -math.inf), true)
            continue
        if not mine:
            continue
        elapsed = np.cumsum([r["info"]["experiment_time"] for r in mine]) / 60.0
        true_at, measured_at = [], []
        best, chosen, k = -math.inf, None, 0
        for m in minutes:  # the recommendation: the feasible trial of best measured reward so far
            while k < len(mine) and elapsed[k] <= m + 1e-9:
                if mine[k]["feasible"] and mine[k]["reward"] > best:
                    best, chosen = mine[k]["reward"], mine[k]
                k += 1
            true_at.append(0.0 if chosen is None else float(chosen["info"]["true_reduction"]))
            measured_at.append(0.0 if chosen is None else 1.0 + float(chosen["reward"]))
        runs.append({"agent": unit["method"], "strategy": unit["strategy"], "seed": int(unit["seed"]), "n": len(mine),
                     "minutes_run": float(elapsed[-1]), "feasible_share": sum(r["feasible"] for r in mine) / len(mine),
                     "true": true_at, "measured": measured_at})
    runs.sort(key=lambda r: (r["agent"], int(r["strategy"]) if r["strategy"].isdigit() else 10**6, r["seed"]))
    return {"minutes": minutes, "optimum": optimum, "runs": runs}


def _effective(row: Mapping[str, Any]) -> float:
    """A walk's reduction, 0 when infeasible (the exoskeleton off) or not measured."""
    red = row.get("reduction")
    return float(red) if row["feasible"] and red is not None else 0.0


def _transfer(store: Store, units: list[dict[str, Any]], config: Mapping[str, Any]) -> dict[str, Any]:
    from exo_gym.tasks import suite

    from .transfer_results import nearest_training
    from .transfer_stats import NEAREST

    held = [t.name for t in suite(config["suite"], "held-out")]
    train = [t.name for t in suite(config["suite"], "train")]
    done = [u for u in units if u["status"] == "done"]
    rows = {u["unit_id"]: store.trials(u["unit_id"], with_info=False) for u in done}
    oracles, learning, zero_shot, adapt = [], [], [], []
    optimum: dict[tuple[str, int, str], float] = {}
    for u in done:
        if u["kind"] == "optimum":
            best = max([0.0] + [_effective(r) for r in rows[u["unit_id"]]])
            optimum[(u["strategy"], int(u["seed"]), u["task"])] = best
            oracles.append({"strategy": u["strategy"], "seed": int(u["seed"]), "task": u["task"],
                            "held_out": u["task"] in held, "optimum": best,
                            "trials": sum(r["walks"] for r in rows[u["unit_id"]])})
        elif u["kind"] in ("oneset", "context"):
            learning.append({"method": u["method"], "strategy": u["strategy"], "seed": int(u["seed"]),
                             "trials": sum(r["walks"] for r in rows[u["unit_id"]])})
    near = nearest_training(train, held)
    for u in done:
        s, seed = u["strategy"], int(u["seed"])
        if u["kind"] == "eval":
            matrix = u["method"] == "matrix"  # its walks from the held-out task's nearest training task: "nearest"
            for r in rows[u["unit_id"]]:
                if (r["task"] in held and (s, seed, r["task"]) in optimum
                        and (not matrix or near[r["task"]] == u["task"])):
                    red = _effective(r)
                    zero_shot.append({"method": NEAREST if matrix else u["method"], "strategy": s, "seed": seed,
                                      "task": r["task"], "reduction": red, "feasible": bool(r["feasible"]),
                                      "regret": 100.0 * (optimum[(s, seed, r["task"])] - red)})
        elif u["kind"] == "adapt" and (s, seed, u["task"]) in optimum:
            curve = np.maximum.accumulate([0.0] + [_effective(r) for r in rows[u["unit_id"]]])[1:]
            hit = np.flatnonzero(curve >= ADAPT_TARGET * optimum[(s, seed, u["task"])] - 1e-12)
            adapt.append({"agent": u["spec"]["agent"], "start": u["method"], "strategy": s, "seed": seed,
                          "task": u["task"], "final": float(curve[-1]) if curve.size else 0.0,
                          "trials_to_target": int(hit[0]) + 1 if hit.size else None})
    return {"train": train, "held_out": held, "adapt_target": ADAPT_TARGET, "oracles": sorted(oracles, key=_row_key),
            "learning": sorted(learning, key=_row_key), "zero_shot": sorted(zero_shot, key=_row_key),
            "adapt": sorted(adapt, key=_row_key)}


def _row_key(row: Mapping[str, Any]) -> tuple:
    """A transfer row's sort key: method (or agent and start), strategy, seed, task."""
    return tuple((_strategy_key(str(row[k])) if k == "strategy" else (row[k] if k == "seed" else str(row[k])))
                 for k in ("method", "agent", "start", "strategy", "seed", "task") if k in row)


# -- the reference file -----------------------------------------------------------------------------------


def machine_fingerprint() -> dict[str, Any]:
    """:func:`.machine.fingerprint` after loading what the benchmark's workers load (scipy's BLAS, torch if
    installed), its OpenBLAS libraries in a fixed order (not their load order), so that two processes'
    fingerprints compare like with like."""
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS)

    try:
        import torch  # noqa: F401
    except ImportError:  # pragma: no cover - the rl/bo extras are not installed
        pass
    from .machine import fingerprint

    out = fingerprint()
    out["openblas"] = sorted(out["openblas"], key=lambda lib: (str(lib["version"]), str(lib["architecture"])))
    return out


def _last_trials(store: Store, invocations: Sequence[Mapping[str, Any]]) -> list[float | None]:
    """Per invocation, the wall clock of the last trial stored between its start and the next one's (None
    when no trial of that window records its wall clock): the end of an invocation that was killed."""
    starts = [float(r["started"]) for r in invocations] + [math.inf]
    return [store.last_wall_clock(lo, hi) for lo, hi in itertools.pairwise(starts)]


def _wall_time(invocations: Sequence[Mapping[str, Any]], last_trials: Sequence[float | None]) -> dict[str, Any]:
    """``wall_time`` [s]: the invocations' spans summed, an unfinished one's up to its last stored trial;
    ``untimed_invocations``: how many were killed before they finished and stored no timed trial."""
    total, untimed = 0.0, 0
    for r, last in zip(invocations, last_trials):
        end = r["finished"] or last
        if end is None:
            untimed += 1
        else:
            total += float(end) - float(r["started"])
    return {"wall_time": total, "untimed_invocations": untimed}


def build_reference(directory: str | os.PathLike[str], track: str | None = None) -> dict[str, Any]:
    """The reference of a finished results folder: :func:`summarise` and its metadata (module docstring).

    The machine is this process' (:func:`machine_fingerprint`) when it runs on the host of the bench, else
    None with a :class:`ReferenceMachineWarning`.

    :raises IncompleteRunError: a unit of the track is not done (resume the bench first)
    :raises ArgumentError: as :func:`summarise`
    """
    body = summarise(directory, track)
    units = body.pop("units")
    if units["done"] != units["total"]:
        raise IncompleteRunError(f"{directory}: {units['total'] - units['done']} of {units['total']} {body['track']} "
                                 "units are not done; finish the bench (run the same command again) first")
    with Store(directory, create=False, read_only=True) as store:
        invocations = _invocations(store, body["track"])
        ends = _last_trials(store, invocations)
    last = invocations[-1]
    hosts = {r["host"] for r in invocations}
    machine = None
    if hosts == {socket.gethostname()}:
        machine = machine_fingerprint()
    else:
        warnings.warn(f"{directory} was run on {', '.join(sorted(map(str, hosts)))}, not on this host: the "
                      "reference records no machine fingerprint", ReferenceMachineWarning, stacklevel=2)
    versions = last.get("versions") or {}
    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "track": body.pop("track"), "preset": body.pop("preset"),
        "config": body.pop("config"), "commands": [r["command"] for r in invocations if r["command"]],
        "exo_gym": versions.get("exo_gym"), "git_commit": last["git_commit"], "versions": versions,
        "env_spec": last.get("env_spec"), "machine": machine, "workers": last.get("workers"),
        **_wall_time(invocations, ends),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    return _jsonable({**meta, **body})


def reference_name(reference: Mapping[str, Any]) -> str:
    """The shipped file name of a reference: ``TRACK-PRESET.json``."""
    preset = str(reference["preset"]).replace(" ", "-").replace("(", "").replace(")", "")
    return f"{reference['track']}-{preset}.json"


def write_reference(reference: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Write ``reference`` as JSON (one run per line); a folder ``path`` gets :func:`reference_name`.
    Returns the file's path."""
    p = Path(path)
    if p.is_dir():
        p = p / reference_name(reference)
    p.parent.mkdir(parents=True, exist_ok=True)
    head = {k: v for k, v in reference.items() if not isinstance(v, list) or not v or not isinstance(v[0], dict)}
    lists = {k: v for k, v in reference.items() if k not in head}
    text = json.dumps(head, indent=1, sort_keys=True, allow_nan=False)[:-2]
    for k, rows in lists.items():
        text += f',\n "{k}": [\n  ' + ",\n  ".join(json.dumps(r, sort_keys=True, allow_nan=False) for r in rows) + "\n ]"
    p.write_text(text + "\n}\n", encoding="utf-8")
    return p


def load_reference(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a reference file, checking that it is one and of :data:`FORMAT_VERSION`.

    :raises ReferenceFormatError: not JSON, not a reference file, or another format version (the message
        says which and what to do)
    :raises FileNotFoundError: no such file
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReferenceFormatError(f"{p} is not a reference file (not JSON: {exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ReferenceFormatError(f"{p} is not an exo_gym reference file (its format field is "
                                   f"{data.get('format') if isinstance(data, dict) else None!r}, expected {FORMAT!r})")
    version = data.get("format_version")
    if version != FORMAT_VERSION:
        raise ReferenceFormatError(
            f"{p} is a reference file of format version {version}, this exo_gym reads version {FORMAT_VERSION}: "
            f"rebuild it from its results folder with `exo-gym reference build DIR`, or use the exo_gym "
            f"{data.get('exo_gym')} that wrote it")
    if data.get("track") not in TRACKS:
        raise ReferenceFormatError(f"{p}: unknown track {data.get('track')!r} (known: {', '.join(TRACKS)})")
    return data


def shipped(folder: str | os.PathLike[str] = DATA) -> list[Path]:
    """The reference files shipped in ``folder`` (default :data:`DATA`), by name."""
    return sorted(Path(folder).glob("*.json"))


def find_reference(track: str, preset: str | None, folder: str | os.PathLike[str] = DATA) -> Path | None:
    """The shipped reference of ``track`` and ``preset`` (a modified preset's base preset), or None."""
    if preset is None:
        return None
    base = preset.removesuffix(" (modified)")
    path = Path(folder) / f"{track}-{base}.json"
    return path if path.is_file() else None


# -- placement ------------------------------------------------------------------------------------------


def incomparable(reference: Mapping[str, Any], track: str, config: Mapping[str, Any]) -> str | None:
    """Why a run of ``track`` with ``config`` cannot be placed beside ``reference`` (None: it can).

    The run must be of the same track and share the fields of :data:`COMPARABLE`, and its strategies must
    be among the reference's; seeds, agents and their settings may differ."""
    if track != reference["track"]:
        return f"the reference is of the {reference['track']} track, the run of the {track} track"
    ref = reference["config"]
    for name in COMPARABLE[track]:
        here, there = config.get(name), ref.get(name)
        if json.dumps(here, sort_keys=True) != json.dumps(there, sort_keys=True):
            return f"{name} differs (this run {json.dumps(here, sort_keys=True)}, the reference {json.dumps(there, sort_keys=True)})"
    extra = [s for s in config.get("strategies", ()) if s not in ref.get("strategies", ())]
    if extra:
        return (f"strategies {', '.join(extra)} are not in the reference (it has {', '.join(ref['strategies'])}); "
                "run the reference's strategies, or a subset")
    return None


def _ci(values: Mapping[tuple[Any, Any], float] | Sequence[float], statistic: str = "mean"):
    from .statistics import bootstrap_ci

    return bootstrap_ci(values, statistic, confidence=_CONFIDENCE)


def _ci_text(interval, scale: float = 100.0, digits: int = 1) -> str:
    """``12.3 [10.1, 14.2]`` (an estimate and its interval times ``scale``; no interval from one value)."""
    est = f"{interval.estimate * scale:.{digits}f}"
    if math.isnan(interval.low):
        return f"{est} (one value)"
    return f"{est} [{interval.low * scale:.{digits}f}, {interval.high * scale:.{digits}f}]"


def _seeds_text(seeds: Iterable[int]) -> str:
    return ", ".join(str(s) for s in sorted(set(seeds)))


def _strategy_key(s: str) -> tuple[int, str]:
    return (int(s), s) if s.isdigit() else (10**6, s)


def source_line(reference: Mapping[str, Any], name: str) -> str:
    """One sentence of what a reference rests on: its track, preset, command, exo_gym version, commit, date,
    strategies, seeds (and tasks), wall time."""
    cfg = reference["config"]
    command = reference["commands"][-1] if reference.get("commands") else "(not recorded)"
    tasks = f", held-out tasks {', '.join(reference['held_out'])}" if reference["track"] == "transfer" else ""
    wall = reference.get("wall_time")
    return (f"Reference `{name}`: track {reference['track']}, preset {reference['preset']}, made by `{command}` "
            f"with exo_gym {reference.get('exo_gym')} at commit `{reference.get('git_commit')}` "
            f"({reference.get('created')}" + (f", {wall / 60:.0f} min of wall time on {reference.get('workers')} "
                                               "workers" if wall else "")
            + (f" and {count(untimed, 'invocation')} killed before it finished, whose time is not recorded"
               if (untimed := reference.get("untimed_invocations") or 0) else "")
            + f"); strategies {', '.join(cfg['strategies'])}, seeds {_seeds_text(cfg['seeds'])}{tasks}.")


def placement_section(directory: str | os.PathLike[str], reference: Mapping[str, Any], *, name: str = "reference",
                      track: str | None = None) -> list[str]:
    """The Markdown lines of the section "Beside the reference results": the folder's rows of ``track``
    (default: the reference's) beside the reference's rows, or one line saying why they are not comparable.

    Intervals are 95 % bootstrap intervals (:func:`.statistics.bootstrap_ci`) over the runs' seeds (and
    held-out tasks); the paired comparison (:func:`.statistics.paired_comparison`) is on the seeds (and
    tasks) that the new agent and the best reference agent both ran.
    """
    return section_beside(summarise(directory, track or reference["track"]), reference, name=name)


def section_beside(here: Mapping[str, Any], reference: Mapping[str, Any], *, name: str = "reference") -> list[str]:
    """:func:`placement_section` of a results folder's :func:`summarise` ``here``."""
    md = ["## Beside the reference results\n"]
    reason = incomparable(reference, here["track"], here["config"])
    if reason is not None:
        return md + [f"Not comparable with the reference `{name}`: {reason}.\n"]
    md.append(source_line(reference, name) + " This section reruns nothing: the reference rows are read from the "
              "file.\n")
    if here["units"]["done"] != here["units"]["total"]:
        md.append(f"This run is not finished ({here['units']['done']} of {here['units']['total']} units done): "
                  "its rows rest on the runs that are.\n")
    return md + _TABLES[here["track"]](reference, here)


def reference_tables(reference: Mapping[str, Any]) -> list[str]:
    """The Markdown tables of a reference alone (the rows :func:`placement_section` shows as "reference")."""
    return _TABLES[reference["track"]](reference, None)


def _by(rows: Iterable[Mapping[str, Any]], *keys: str) -> dict[tuple, list[Mapping[str, Any]]]:
    out: dict[tuple, list[Mapping[str, Any]]] = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return out


def _sources(reference: Mapping[str, Any], here: Mapping[str, Any] | None) -> list[tuple[str, Mapping[str, Any]]]:
    return ([] if here is None else [("this run", here)]) + [("reference", reference)]


def _strategies(reference: Mapping[str, Any], here: Mapping[str, Any] | None) -> list[str]:
    return sorted((reference if here is None else here)["config"]["strategies"], key=_strategy_key)


def _paired_rows(new: Mapping[str, dict[tuple, float]], ref: Mapping[str, dict[tuple, float]], best: str,
                 label: str, strategy: str, scale: float = 100.0) -> list[str]:
    """Rows of the paired table: each new agent minus the best reference agent on their common keys."""
    from .statistics import paired_comparison

    out = []
    for agent, values in new.items():
        common = sorted(set(values) & set(ref[best]), key=repr)
        if not common:
            out.append(f"| {strategy} | {agent} | {best} | 0 | no common {label}: no paired comparison | | |")
            continue
        pc = paired_comparison({k: values[k] for k in common}, {k: ref[best][k] for k in common},
                               confidence=_CONFIDENCE)
        n_text = (f"{pc.n_pairs} ({count(pc.n_seeds, 'seed')} x {count(pc.n_tasks, 'task')})" if label == "tasks"
                  else count(pc.n_pairs, "seed"))
        p = "n/a" if math.isnan(pc.p_value) else f"{pc.p_value:.3g}"
        out.append(f"| {strategy} | {agent} | {best} | {n_text} | {_ci_text(pc.difference, scale)} | "
                   f"{pc.wins}/{pc.losses}/{pc.ties} | {p} |")
    return out


def _table(reference: Mapping[str, Any], here: Mapping[str, Any] | None, *, rows: str, field: str, key: str,
           intro: str, header: str, cells, paired_intro: str, label: str) -> list[str]:
    """A table of a row per strategy and ``field`` (agent or method, headed ``key``) of each source, and the
    paired table of each new one minus the reference one of highest mean keyed value.

    :param cells: ``(rows of one agent or method) -> (values keyed for the paired comparison, the row's
        cells after "results")``
    """
    md = [intro + "\n", f"| strategy | {key} | results | {header} |", "|---|---|---|" + "---|" * (header.count("|") + 1)]
    paired = ["", paired_intro + "\n", f"| strategy | {key} | minus | pairs | difference [pts] | wins/losses/ties | p |",
              "|---|---|---|---|---|---|---|"]
    has_pairs = False
    for s in _strategies(reference, here):
        values: dict[tuple[str, str], dict[tuple, float]] = {}
        for source, body in _sources(reference, here):
            for (s2, name), group in sorted(_by(body[rows], "strategy", field).items()):
                if s2 == s:
                    values[(source, name)], text = cells(group)
                    md.append(f"| {s} | {name} | {source} | {text} |")
        ref_here = {n: v for (src, n), v in values.items() if src == "reference"}
        new = {n: v for (src, n), v in values.items() if src == "this run"}
        if ref_here and new:
            has_pairs = True
            paired += _paired_rows(new, ref_here, _highest_mean(ref_here), label, s)
    return md + (paired if has_pairs else []) + [""]


def _highest_mean(table: Mapping[str, Mapping[tuple, float]]) -> str:
    """The key of the highest mean value."""
    return max(table, key=lambda k: np.mean(list(table[k].values())))


def _optimisers_tables(reference: Mapping[str, Any], here: Mapping[str, Any] | None) -> list[str]:
    def cells(runs):
        final = {(r["strategy"], r["seed"]): r["final"] for r in runs}
        return final, (f"{_seeds_text(r['seed'] for r in runs)} | {_ci_text(_ci(final))} | "
                       f"{_ci_text(_ci([r['feasible_share'] for r in runs]))}")

    return _table(
        reference, here, rows="runs", field="agent", key="agent", cells=cells, label="seeds",
        intro=(f"Torque reduction of each run's best feasible trial after its {reference['config']['budget']} trials, % "
               "(floored at the passive gait), and the share of its trials that were feasible, %: mean and 95 % "
               "bootstrap interval over seeds (BCa; n = seeds)."),
        header="seeds | torque reduction [%] | feasible share [%]",
        paired_intro=("Paired: each agent of this run minus the reference agent of best mean reduction on the strategy, "
                      "on the seeds both ran (mean difference in points of reduction and its 95 % bootstrap interval; "
                      "wins/losses/ties over seeds; two-sided Wilcoxon signed-rank p)."))


def _hil_tables(reference: Mapping[str, Any], here: Mapping[str, Any] | None) -> list[str]:
    minutes = float(reference["config"]["minutes"])
    k = reference["minutes"].index(minutes)  # a comparable run has the same minutes, hence the same grid

    def cells(runs):
        true = {(r["strategy"], r["seed"]): r["true"][k] for r in runs}
        return true, (f"{_seeds_text(r['seed'] for r in runs)} | {_ci_text(_ci(true))} | "
                      f"{_ci_text(_ci([r['measured'][k] for r in runs]))}")

    optimum = ", ".join(f"strategy {s} {100 * v:.1f} %" for s, v in sorted(reference["optimum"].items()))
    return _table(
        reference, here, rows="runs", field="agent", key="agent@time", cells=cells, label="seeds",
        intro=(f"True (noise-free) reduction of each run's recommendation after {minutes:g} min of experiment, % (the "
               "feasible trial of best measured reward so far), beside what its measurement said: mean and 95 % "
               f"bootstrap interval over seeds (n = seeds). The reference's optimum r*: {optimum}."),
        header="seeds | true reduction [%] | measured [%]",
        paired_intro=("Paired: each agent@time of this run minus the reference agent@time of best mean true "
                      "reduction, on the seeds both ran (points of true reduction)."))


def _transfer_tables(reference: Mapping[str, Any], here: Mapping[str, Any] | None) -> list[str]:
    def cells(rows):
        regret = {(r["task"], r["seed"]): r["regret"] / 100.0 for r in rows}
        reduction = {(r["task"], r["seed"]): r["reduction"] for r in rows}
        return reduction, (f"{len({r['seed'] for r in rows})} x {len({r['task'] for r in rows})} | "
                           f"{_ci_text(_ci(regret))} | {_ci_text(_ci([float(r['feasible']) for r in rows], 'share'))}")

    oracle = {s: [o["optimum"] for o in reference["oracles"] if o["held_out"] and o["strategy"] == s]
              for s in reference["config"]["strategies"]}
    return _table(
        reference, here, rows="zero_shot", field="method", key="method", cells=cells, label="tasks",
        intro=("Zero-shot on the held-out tasks: regret (points of torque reduction below the task's own per-task "
               "optimum of the same results) and feasible share, %: mean and 95 % bootstrap interval over (held-out "
               "task, seed) pairs. The reference's per-task optima (oracles) on the held-out tasks: "
               + ", ".join(f"strategy {s} {100 * np.mean(v):.1f} % (mean of {len(v)})" for s, v in oracle.items() if v)
               + "."),
        header="seeds x tasks | regret [pts] | feasible share [%]",
        paired_intro=("Paired: each method of this run minus the reference method of highest mean held-out reduction "
                      "(its lowest mean regret: the reference's methods share its oracles), on the (held-out task, "
                      "seed) pairs both ran, in points of held-out torque reduction (higher is better; this compares "
                      "the walks themselves, not the two results' oracles)."))


_TABLES = {"optimisers": _optimisers_tables, "hil": _hil_tables, "transfer": _transfer_tables}
