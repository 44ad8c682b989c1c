"""Regenerate the shipped task data ``exo_gym/data/tasks.json`` (the library of ``exo-gym tasks build``).

Every task's human controller is synthesised by continuation (:mod:`exo_gym.synthesis`) from today's
task (slope 0.095 rad, ``HumanGains()``) and its fixed point polished and checked at the precise
options by :func:`exo_gym.gait.nominal_gait` (the figures shipped are that function's). Kinds:

* ``paper``: today's task.
* ``slopes``: -0.06 .. 0.155 rad in 0.005 rad continuation steps, shipped every 0.01 rad.
* ``speeds``: -20, -10, +10, +20 % of the nominal speed at a few slopes (2.5 % steps, speed residual);
  other gains scaled to restore stability where set-points are not enough.
* ``subjects``: the Fukuchi subjects and a seeded population (:mod:`exo_gym.anthropometry`): dynamically
  similar gains first, then continuation in the body parameters from the model to the subject.
* ``impaired``: an ankle or knee (both, or the stance or swing role) at 60, 50 and 40 % of its gains;
  set-points re-synthesised, and other gains scaled to restore stability where that is not enough.

A task the synthesis cannot make walk goes into ``"failed"`` with the reason.
``--only KIND`` rebuilds one kind and keeps the other kinds of an existing ``--out`` file.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import fields
from pathlib import Path

import numpy as np

from .errors import ArgumentError
from .gait import MODEL_VERSION, GaitNotFoundError, nominal_gait
from .model import BipedParams, HumanGains
from .synthesis import (
    Free,
    Homotopy,
    Solution,
    SynthesisError,
    continuation,
    gain_indices,
    per_phase_pack,
    stabilise,
    start_solution,
)
from .validation import integer

__all__ = ["DEFAULT_OUT", "KINDS", "build", "merge", "sort_document"]

DEFAULT_OUT = Path(__file__).parent / "data" / "tasks.json"
KINDS = ("paper", "slopes", "speeds", "subjects", "impaired")
#: The command recorded in the built document.
COMMAND = "exo-gym tasks build"

PAPER_SLOPE = 0.095
SLOPE_RANGE = (-0.06, 0.155)
SLOPE_STEP = 0.005
SPEED_SLOPES = (-0.05, 0.0, 0.05, 0.095, 0.15)
SPEED_FACTORS = (-0.2, -0.1, 0.1, 0.2)
#: weak joint name -> joint indices (JOINTS order) whose Kp and Kd are scaled
WEAK_JOINTS = {
    "ankle": (0, 4),
    "knee": (1, 3),
    "stance_ankle": (0,),
    "swing_ankle": (4,),
    "stance_knee": (1,),
    "swing_knee": (3,),
}
WEAK_FACTORS = (0.6, 0.5, 0.4)
N_POPULATION = 20
POPULATION_SEED = 2026

_log = logging.getLogger(__name__)

_NOMINAL_SETPOINT = per_phase_pack(HumanGains())[:, 10:]


def _slope_name(slope: float) -> str:
    return f"slope{slope:+.3f}"


def _speed_name(slope: float, factor: float) -> str:
    return f"{_slope_name(slope)}-speed{factor * 100:+.0f}%"


def _record(name: str, kind: str, sol: Solution, subject: str = "model", **meta: object) -> dict:
    """Polish ``sol`` at the precise options and describe it as a tasks.json entry."""
    g = nominal_gait(sol.params, sol.gains, guess=sol.state, cache=False)
    if not g.stable:
        raise SynthesisError(f"unstable at the precise options: max |eig| {g.max_abs_eigenvalue:.3f}")
    body = {f.name: float(getattr(sol.params, f.name)) for f in fields(BipedParams) if f.name != "slope"}
    gains = sol.gains
    m = {"sex": None, "height": None, "mass": sol.params.total_mass}
    m.update(weak_joint=None, weak_factor=1.0, speed_factor=1.0)
    m.update(meta)
    m["setpoint_change"] = float(np.max(np.abs(np.asarray(gains.setpoint) - _NOMINAL_SETPOINT)))
    return {
        "name": name,
        "kind": kind,
        "subject": subject,
        "slope": float(sol.params.slope),
        "body": body,
        "gains": {n: np.broadcast_to(getattr(gains, n), (3, 5)).tolist() for n in ("kp", "kd", "setpoint")},
        "state": [float(v) for v in g.state],
        "speed": g.speed,
        "period": g.period,
        "step_length": g.step_length,
        "max_abs_eig": g.max_abs_eigenvalue,
        "meta": m,
    }


def _fail(name: str, kind: str, err: Exception) -> dict:
    return {"name": name, "kind": kind, "reason": str(err)}


def _slope_path(sol: Solution, slope: float) -> Homotopy:
    base, s0 = per_phase_pack(sol.gains), sol.params.slope
    return Homotopy(lambda lam: (sol.params.replace(slope=s0 + lam * (slope - s0)), base, None))


def _slope_chain(targets: tuple[float, ...]) -> tuple[list[dict], list[dict], dict[float, Solution]]:
    """Continue from the paper task through ``targets`` (sorted away from it) in SLOPE_STEP steps."""
    tasks, failed, sols = [], [], {}
    sol = start_solution()
    for i, slope in enumerate(targets):
        try:
            n = max(1, round(abs(slope - sol.params.slope) / SLOPE_STEP))
            sol = continuation(sol, _slope_path(sol, slope), step=1.0 / n, min_step=0.05 / n)
            sols[slope] = sol
            tasks.append(_record(_slope_name(slope), "slopes", sol))
        except (SynthesisError, GaitNotFoundError) as err:
            failed += [_fail(_slope_name(s), "slopes", err) for s in targets[i:]]
            break
    return tasks, failed, sols


def _shipped_slopes() -> tuple[tuple[float, ...], tuple[float, ...]]:
    grid = np.round(np.arange(SLOPE_RANGE[0], SLOPE_RANGE[1] + 1e-9, 0.01), 3).tolist()
    grid = sorted(set(grid) | {SLOPE_RANGE[1], *SPEED_SLOPES} - {PAPER_SLOPE})
    down = tuple(s for s in reversed(grid) if s < PAPER_SLOPE)
    up = tuple(s for s in grid if s > PAPER_SLOPE)
    return down, up


def _speeds_synthesis(sol: Solution) -> tuple[list[dict], list[dict]]:
    """The speed variants of one slope's solution."""
    tasks, failed = [], []
    v0, slope = sol.speed, sol.params.slope
    free = Free()
    for sign in (-1, 1):
        cur, stopped = sol, None
        for f in sorted((f for f in SPEED_FACTORS if np.sign(f) == sign), key=abs):
            name = _speed_name(slope, f)
            if stopped is not None:
                failed.append(_fail(name, "speeds", SynthesisError(f"not reached: {stopped}")))
                continue
            s_start, base = cur.speed, per_phase_pack(cur.gains)
            target = v0 * (1 + f)
            n = max(1, round(abs(target - s_start) / (0.025 * v0)))
            path = Homotopy(
                lambda lam, s_start=s_start, target=target, base=base: (
                    sol.params,
                    base,
                    s_start + lam * (target - s_start),
                ),
                free,
            )
            try:
                cur = continuation(cur, path, step=1.0 / n, min_step=0.05 / n)
                if cur.max_abs_eig > 0.95:  # near or past the stability edge: use the freedom in the gains
                    cur = stabilise(cur, _stability_groups(()), target_speed=target)
            except SynthesisError as err:
                stopped = err
                failed.append(_fail(name, "speeds", err))
                continue
            try:  # an unstable point is a failed task, but the faster/slower ones may be stable again
                tasks.append(_record(name, "speeds", cur, speed_factor=1 + f))
            except (SynthesisError, GaitNotFoundError) as err:
                failed.append(_fail(name, "speeds", err))
    return tasks, failed


def _stability_groups(weak: tuple[int, ...]) -> list[tuple[int, ...]]:
    """Kp and Kd of every joint that is not weak, one factor per joint and kind (all phases)."""
    return [gain_indices((j,), kind) for j in range(5) if j not in weak for kind in ("kp", "kd")]


def _impaired_synthesis(joint: str) -> tuple[list[dict], list[dict]]:
    weak = WEAK_JOINTS[joint]
    tasks, failed = [], []
    cur, f_cur = start_solution(), 1.0
    idx = [i for kind in ("kp", "kd") for i in gain_indices(weak, kind)]
    for f in WEAK_FACTORS:
        name = f"impaired-{joint}{round(f * 100)}"
        try:
            base, ratio = per_phase_pack(cur.gains).ravel(), f / f_cur

            def at(lam, base=base, ratio=ratio, params=cur.params):
                pack = base.copy()
                pack[idx] *= 1 + lam * (ratio - 1)
                return params, pack, None

            n = max(1, round((f_cur - f) / 0.05))
            cur = continuation(cur, Homotopy(at), step=1.0 / n, min_step=0.05 / n)
            if not cur.stable or cur.max_abs_eig > 0.95:
                cur = stabilise(cur, _stability_groups(weak))
            f_cur = f
            tasks.append(_record(name, "impaired", cur, weak_joint=joint, weak_factor=f))
        except (SynthesisError, GaitNotFoundError) as err:
            failed += [_fail(f"impaired-{joint}{round(g * 100)}", "impaired", err) for g in WEAK_FACTORS if g <= f]
            break
    return tasks, failed


def _subject_synthesis(subject: tuple[str, str, float, float, dict[str, float]]) -> tuple[list[dict], list[dict]]:
    """Continue from the model to one subject (name, sex, height [m], mass [kg], proportions)."""
    from .anthropometry import subject_params

    who, sex, height, mass, proportions = subject
    name = f"subject-{who}"
    try:
        target = subject_params(height, mass, sex, proportions)
        target = target.replace(slope=PAPER_SLOPE)
        start = start_solution()
        p0, g0 = start.params, per_phase_pack(start.gains)
        names = [f.name for f in fields(BipedParams) if f.name not in ("slope", "g")]

        def at(lam: float):
            params = p0.replace(**{k: (1 - lam) * getattr(p0, k) + lam * getattr(target, k) for k in names})
            m = params.total_mass / p0.total_mass
            length = params.leg_length / p0.leg_length
            pack = g0.copy()
            pack[:, :5] *= m * length
            pack[:, 5:10] *= m * length**1.5
            return params, pack, None

        sol = continuation(start, Homotopy(at), step=0.1, min_step=0.005, max_step=0.25)
        rec = _record(name, "subjects", sol, subject=who, sex=sex, height=height, mass=mass)
        return [rec], []
    except (SynthesisError, GaitNotFoundError, ValueError) as err:
        return [], [_fail(name, "subjects", err)]


def _subjects() -> list[tuple[str, str, float, float, dict[str, float]]]:
    """The Fukuchi subjects and the seeded population, as picklable tuples for the workers."""
    from .anthropometry import FUKUCHI_SUBJECTS, population

    people = list(FUKUCHI_SUBJECTS) + list(population(N_POPULATION, POPULATION_SEED))
    return [(p.name, p.sex, p.height, p.mass, dict(p.proportions)) for p in people]


def _timed(fn: Callable, arg: object) -> tuple[tuple, float]:
    t = time.perf_counter()
    return fn(arg), time.perf_counter() - t


def _paper_synthesis(_: None) -> tuple[list[dict], list[dict]]:
    try:
        return [_record("paper", "paper", start_solution())], []
    except (SynthesisError, GaitNotFoundError) as err:
        return [], [_fail("paper", "paper", err)]


def build(kinds: tuple[str, ...] = KINDS, workers: int = 2, progress: bool = True) -> dict:
    """Synthesise every task of ``kinds`` in ``workers`` processes (at least 1); returns the tasks.json document.

    ``build_seconds`` holds the summed synthesis time per kind [s] (worker wall-clock) and the total wall-clock;
    after an ``--only`` merge the total is the sum of the kinds' synthesis times.
    """
    from tqdm.auto import tqdm

    workers = integer("workers", workers, low=1)
    unknown = set(kinds) - set(KINDS)
    if unknown:
        raise ArgumentError(f"kinds must be among {KINDS}, got {sorted(unknown)}")
    t0 = time.perf_counter()
    tasks: list[dict] = []
    failed: list[dict] = []
    timing: dict[str, float] = {}
    down, up = _shipped_slopes()
    with ProcessPoolExecutor(max_workers=workers) as pool, tqdm(desc="tasks", unit="synthesis", disable=not progress) as bar:
        pending: dict = {}

        def submit(kind: str, fn: Callable, arg: object) -> None:
            pending[pool.submit(_timed, fn, arg)] = kind
            bar.total = (bar.total or 0) + 1
            bar.refresh()

        if "paper" in kinds:
            submit("paper", _paper_synthesis, None)
        if "slopes" in kinds or "speeds" in kinds:
            for chain in (down, up):
                submit("slopes", _slope_chain, chain)
        if "speeds" in kinds:
            submit("speeds", _speeds_synthesis, start_solution())
        for joint in WEAK_JOINTS if "impaired" in kinds else ():
            submit("impaired", _impaired_synthesis, joint)
        for subject in _subjects() if "subjects" in kinds else ():
            submit("subjects", _subject_synthesis, subject)
        sols: dict[float, Solution] = {}
        while pending:
            fut = next(as_completed(pending))
            kind = pending.pop(fut)
            (tk, fl, *extra), seconds = fut.result()
            bar.update()
            timing[kind] = timing.get(kind, 0.0) + seconds
            _log.info("%s synthesis done in %.1f s: %d tasks, %d failed", kind, seconds, len(tk), len(fl))
            if kind != "slopes" or "slopes" in kinds:
                tasks += tk
                failed += fl
            if kind == "slopes" and "speeds" in kinds:  # a chain is done: its speed variants can start
                sols.update(extra[0])
                for slope in SPEED_SLOPES:
                    if slope in extra[0]:
                        submit("speeds", _speeds_synthesis, extra[0][slope])
        if "speeds" in kinds:
            no_gait = SynthesisError("no gait at this slope")
            missing = [s for s in SPEED_SLOPES if s not in sols and s != PAPER_SLOPE]
            failed += [_fail(_speed_name(s, f), "speeds", no_gait) for s in missing for f in SPEED_FACTORS]
    timing["total"] = time.perf_counter() - t0
    return {
        "version": 1,
        "model_version": MODEL_VERSION,
        "command": COMMAND,
        "tasks": tasks,
        "failed": failed,
        "build_seconds": {k: round(v, 1) for k, v in timing.items()},
    }


def sort_document(doc: dict) -> dict:
    """``doc`` with its tasks sorted by kind, slope and name and its failures by kind and name (in place)."""
    order = {k: i for i, k in enumerate(KINDS)}
    doc["tasks"].sort(key=lambda d: (order[d["kind"]], d["slope"], d["name"]))
    doc["failed"].sort(key=lambda d: (order[d["kind"]], d["name"]))
    return doc


def merge(old: dict, new: dict, kind: str) -> dict:
    """``old`` with its tasks, failures and build time of ``kind`` replaced by those of ``new``."""
    doc = dict(new)
    for key in ("tasks", "failed"):
        doc[key] = [t for t in old.get(key, []) if t["kind"] != kind] + [t for t in new[key] if t["kind"] == kind]
    seconds = {k: v for k, v in old.get("build_seconds", {}).items() if k != "total"}
    seconds[kind] = new["build_seconds"].get(kind, 0.0)
    doc["build_seconds"] = {**seconds, "total": round(sum(seconds.values()), 1)}
    return sort_document(doc)
