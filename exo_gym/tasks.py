"""Walking tasks: a condition (slope, speed) plus a subject plus that subject's human controller.

A :class:`Task` is one value object: the biped's bodies (:class:`BipedParams`, slope included), the
human PD (:class:`HumanGains`, per contact phase), the post-impact state of its passive nominal gait
and that gait's figures, and the features an agent may observe (:meth:`Task.features`). The shipped
tasks are read from ``exo_gym/data/tasks.json`` (written by ``exo-gym tasks build``, which
synthesises each task's controller); a task's gait is found from its shipped state in one or two
Newton iterations and cached like every nominal gait.

Suites are named lists of tasks, each with a fixed, seeded train / held-out split: ``"paper"``,
``"slopes"``, ``"speeds"``, ``"subjects"``, ``"impaired"`` (the shipped tasks of each kind) and
``"all"``; :func:`register_suite` adds a user's own. ``exo-gym tasks`` prints the table of
every suite; ``--spread`` evaluates one fixed shaping point on every subject.
"""

from __future__ import annotations

import difflib
import functools
import json
import warnings
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .anthropometry import DE_LEVA
from .errors import ArgumentError, ArgumentTypeError
from .gait import MODEL_VERSION, GaitNotFoundError, NominalGait, nominal_gait
from .model import BipedParams, HumanGains
from .validation import real

__all__ = [
    "FEATURES",
    "FEATURE_BOUNDS",
    "KINDS",
    "SPLITS",
    "SUITES",
    "Task",
    "at_slope",
    "failed_tasks",
    "feature_vector",
    "get_task",
    "observable_features",
    "register_suite",
    "suite",
]

#: Kinds of shipped tasks; each is also the name of a suite.
KINDS = ("paper", "slopes", "speeds", "subjects", "impaired")
#: Splits of a suite.
SPLITS = ("train", "held-out")
#: Share of a suite held out (rounded; at least one task when the suite has two or more).
HELD_OUT_FRACTION = 0.25
#: Seed of the train / held-out permutations (mixed with the suite's name).
SPLIT_SEED = 15

#: The observable features of a task, in observation order, and bounds that hold for every shipped
#: task (and for the scaled legacy tasks): name -> (low, high, unit, meaning).
FEATURE_BOUNDS: Mapping[str, tuple[float, float, str, str]] = MappingProxyType(
    {
        "slope": (-0.2, 0.3, "rad", "ground slope, positive downhill"),
        "speed": (0.0, 3.0, "m/s", "walking speed of the passive nominal gait"),
        "period": (0.0, 2.0, "s", "step period of the passive nominal gait"),
        "height": (1.0, 2.5, "m", "stature (the de Leva male stature of the leg length when unknown)"),
        "mass": (20.0, 200.0, "kg", "body mass"),
        "leg_length": (0.4, 1.4, "m", "hip to ankle, ls + lt"),
        "thigh_shank_ratio": (0.5, 1.5, "-", "lt / ls"),
        "leg_mass_fraction": (0.1, 0.7, "-", "mass of both legs (feet included) / body mass"),
        "weak_ankle": (0.0, 1.0, "-", "1 if an ankle's gains are weakened"),
        "weak_knee": (0.0, 1.0, "-", "1 if a knee's gains are weakened"),
        "weak_hip": (0.0, 1.0, "-", "1 if the hip's gains are weakened"),
        "strength": (0.0, 1.0, "-", "the weak joint's gain factor (1 = not weak)"),
    }
)
FEATURES: tuple[str, ...] = tuple(FEATURE_BOUNDS)

_WEAK = {"ankle": "ankle", "stance_ankle": "ankle", "swing_ankle": "ankle", "knee": "knee",
         "stance_knee": "knee", "swing_knee": "knee", "hip": "hip"}
_MALE_LEG = DE_LEVA["male"]["thigh"].length + DE_LEVA["male"]["shank"].length  # leg / stature


def observable_features(
    params: BipedParams, speed: float, period: float, meta: Mapping[str, Any] | None = None
) -> dict[str, float]:
    """The features of :data:`FEATURES` from a task's bodies, its nominal gait's speed [m/s] and period
    [s], and its ``meta`` (``height`` [m], ``weak_joint``, ``weak_factor``; missing = not weak)."""
    meta = meta or {}
    height = meta.get("height")
    weak = _WEAK.get(meta.get("weak_joint") or "")
    legs = 2 * (params.foot_mass + params.shank_mass + params.thigh_mass)
    return {
        "slope": float(params.slope),
        "speed": float(speed),
        "period": float(period),
        "height": float(height) if height is not None else params.leg_length / _MALE_LEG,
        "mass": params.total_mass,
        "leg_length": params.leg_length,
        "thigh_shank_ratio": params.lt / params.ls,
        "leg_mass_fraction": legs / params.total_mass,
        "weak_ankle": float(weak == "ankle"),
        "weak_knee": float(weak == "knee"),
        "weak_hip": float(weak == "hip"),
        "strength": float(meta.get("weak_factor", 1.0) if weak else 1.0),
    }


_LOW = np.array([FEATURE_BOUNDS[k][0] for k in FEATURES])
_HIGH = np.array([FEATURE_BOUNDS[k][1] for k in FEATURES])


def feature_vector(features: Mapping[str, float]) -> NDArray[np.float32]:
    """The features (:data:`FEATURES`, physical units) mapped from their bounds to [-1, 1] (12,)."""
    v = np.array([features[k] for k in FEATURES], dtype=np.float64)
    return (2.0 * (v - _LOW) / (_HIGH - _LOW) - 1.0).astype(np.float32)


@dataclass(frozen=True, eq=False)
class Task:
    """One walking task (SI units; compare tasks by ``name``).

    :param name: unique name, e.g. ``"slope+0.150"``
    :param kind: ``"paper"``, ``"slopes"``, ``"speeds"``, ``"subjects"``, ``"impaired"`` or a user's own
    :param subject: the subject's name (``"model"`` for MODEL.md's biped)
    :param params: the bodies and the slope [rad, positive downhill]
    :param gains: the human PD of this task (per contact phase)
    :param state: (16,) post-impact state of the passive nominal gait
    :param speed: its speed [m/s]; ``period`` [s]; ``step_length`` [m]; ``max_abs_eig`` its largest
        |Poincaré eigenvalue|
    :param meta: what else is known (``sex``, ``height`` [m], ``mass`` [kg], ``weak_joint``,
        ``weak_factor``, ``speed_factor``, ``setpoint_change`` [rad])
    """

    name: str
    kind: str
    subject: str
    params: BipedParams
    gains: HumanGains
    state: NDArray[np.float64]
    speed: float
    period: float
    step_length: float
    max_abs_eig: float
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("name", "kind", "subject"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ArgumentError(f"task {name} must be a non-empty string, got {getattr(self, name)!r}")
        if not isinstance(self.params, BipedParams):
            raise ArgumentTypeError(f"task {self.name!r}: params must be a BipedParams, got {type(self.params).__name__}")
        if not isinstance(self.gains, HumanGains):
            raise ArgumentTypeError(f"task {self.name!r}: gains must be a HumanGains, got {type(self.gains).__name__}")
        state = np.array(self.state, dtype=np.float64)
        if state.shape != (16,) or not np.all(np.isfinite(state)):
            raise ArgumentError(f"task {self.name!r}: state must be 16 finite numbers, got shape {state.shape}")
        state.setflags(write=False)
        object.__setattr__(self, "state", state)
        for name in ("speed", "period", "step_length", "max_abs_eig"):
            object.__setattr__(self, name, real(f"task {self.name!r}: {name}", getattr(self, name)))
        if self.period <= 0:
            raise ArgumentError(f"task {self.name!r}: period must be > 0 s, got {self.period}")
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def slope(self) -> float:
        """Ground slope [rad], positive downhill."""
        return self.params.slope

    def features(self) -> dict[str, float]:
        """The observable features (:data:`FEATURE_BOUNDS`), by name."""
        return observable_features(self.params, self.speed, self.period, self.meta)

    def gait(self) -> NominalGait:
        """The passive nominal gait, searched from the shipped state (cached in memory and on disk)."""
        return nominal_gait(self.params, self.gains, guess=self.state)

    def __repr__(self) -> str:
        return (
            f"Task({self.name!r}, kind={self.kind!r}, subject={self.subject!r}, slope={self.slope:+.3f} rad, "
            f"speed={self.speed:.3f} m/s, period={self.period:.3f} s)"
        )

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> Task:
        """A task from one entry of ``tasks.json``: ``name``, ``kind``, ``subject``, ``slope``, ``body`` (the
        :class:`BipedParams` fields but the slope), ``gains`` (``kp``, ``kd``, ``setpoint``, (3, 5) or
        (5,)), ``state`` (16), ``speed``, ``period``, ``step_length``, ``max_abs_eig``, ``meta``.

        :raises ValueError: naming the task and the field that is missing or invalid
        """
        name = record.get("name", "?") if isinstance(record, Mapping) else "?"
        try:
            body = dict(record["body"])
            body.pop("slope", None)
            params = BipedParams(**body, slope=real("slope", record["slope"]))
            g = record["gains"]
            gains = HumanGains(kp=g["kp"], kd=g["kd"], setpoint=g["setpoint"])
            return cls(
                name=record["name"], kind=record["kind"], subject=record["subject"], params=params,
                gains=gains, state=record["state"], speed=record["speed"], period=record["period"],
                step_length=record["step_length"], max_abs_eig=record["max_abs_eig"], meta=record.get("meta", {}),
            )
        except KeyError as exc:
            raise ArgumentError(f"task {name!r}: missing field {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ArgumentError(f"task {name!r}: {exc}") from None

    @classmethod
    def from_biped(
        cls,
        name: str,
        params: BipedParams,
        gains: HumanGains | None = None,
        *,
        guess: NDArray[np.float64] | None = None,
        subject: str = "custom",
        kind: str = "custom",
        meta: Mapping[str, Any] | None = None,
    ) -> Task:
        """A user's task: finds the passive nominal gait of ``params`` / ``gains`` from ``guess``.

        :raises ValueError: when there is no stable walking gait for this biped near the guess
        """
        if not isinstance(params, BipedParams):
            raise ArgumentTypeError(f"params must be a BipedParams, got {type(params).__name__}")
        gains = HumanGains() if gains is None else gains
        try:
            gait = nominal_gait(params, gains, guess=guess)
        except GaitNotFoundError as exc:
            raise ArgumentError(f"task {name!r}: no passive walking gait for this biped: {exc}") from None
        if not gait.stable:
            raise ArgumentError(f"task {name!r}: its passive gait is unstable (max |eig| {gait.max_abs_eigenvalue:.3f})")
        meta = {"mass": params.total_mass, **(meta or {})}
        return cls(name, kind, subject, params, gains, gait.state, gait.speed, gait.period, gait.step_length,
                   gait.max_abs_eigenvalue, meta)


# -- the shipped tasks -------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _shipped() -> tuple[dict[str, Task], tuple[Mapping[str, str], ...]]:
    """(tasks by name, failed records) of ``exo_gym/data/tasks.json``."""
    with resources.files("exo_gym").joinpath("data", "tasks.json").open("r", encoding="utf-8") as f:
        data = json.load(f)
    if data.get("version") != 1:
        raise ArgumentError(f"exo_gym/data/tasks.json: unsupported version {data.get('version')!r} (expected 1)")
    if str(data.get("model_version")) != str(MODEL_VERSION):
        warnings.warn(
            f"exo_gym/data/tasks.json was built for model version {data.get('model_version')!r}, this is "
            f"{MODEL_VERSION!r}: the shipped states are only guesses; regenerate with `{data.get('command')}`",
            stacklevel=2,
        )
    tasks: dict[str, Task] = {}
    for record in data["tasks"]:
        task = Task.from_record(record)
        if task.name in tasks:
            raise ArgumentError(f"exo_gym/data/tasks.json: duplicate task name {task.name!r}")
        tasks[task.name] = task
    failed = tuple(MappingProxyType(dict(r)) for r in data.get("failed", []))
    return tasks, failed


def failed_tasks() -> list[Mapping[str, str]]:
    """The tasks the synthesis could not make walk: ``{"name", "kind", "reason"}`` each."""
    return list(_shipped()[1])


def get_task(name: str) -> Task:
    """A shipped task by name.

    :raises ValueError: for an unknown name (with the closest names) or a task that failed to build
    """
    if isinstance(name, Task):
        return name
    if not isinstance(name, str):
        raise ArgumentTypeError(f"task name must be a string, got {type(name).__name__}")
    tasks, failed = _shipped()
    if name in tasks:
        return tasks[name]
    for r in failed:
        if r.get("name") == name:
            raise ArgumentError(f"task {name!r} has no walking gait (the synthesis failed: {r.get('reason')})")
    close = difflib.get_close_matches(name, list(tasks), n=3)
    hint = f"; did you mean {', '.join(map(repr, close))}?" if close else f"; e.g. {next(iter(tasks))!r}"
    raise ArgumentError(f"unknown task {name!r}{hint}")


def at_slope(slope: float, *, subject: str = "model", tol: float = 5e-4) -> Task:
    """The shipped task of ``subject`` at this slope [rad] and its nominal speed (a ``"paper"`` or
    ``"slopes"`` task for the model, a ``"subjects"`` task otherwise).

    :raises ValueError: when no shipped gait exists within ``tol`` of the slope (with the range there is)
    """
    slope = real("slope", slope)
    tasks = [t for t in _shipped()[0].values()
             if t.subject == subject and t.kind in ("paper", "slopes", "subjects")]
    if not tasks:
        raise ArgumentError(f"no shipped task for subject {subject!r}")
    best = min(tasks, key=lambda t: abs(t.slope - slope))
    if abs(best.slope - slope) > tol:
        lo, hi = min(t.slope for t in tasks), max(t.slope for t in tasks)
        raise ArgumentError(
            f"no shipped gait at slope {slope:+.4f} rad for subject {subject!r}: shipped slopes span "
            f"[{lo:+.3f}, {hi:+.3f}] rad, nearest {best.slope:+.4f} ({best.name!r})"
        )
    return best


# -- suites ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Suite:
    tasks: tuple[Task, ...]
    held_out: frozenset[str]


_USER_SUITES: dict[str, _Suite] = {}


def _seeded_held_out(name: str, names: Sequence[str], fraction: float) -> frozenset[str]:
    """A fixed share of ``names`` (seeded by the suite's name, independent of their order)."""
    ordered = sorted(names)
    n = len(ordered)
    k = 0 if n < 2 else max(1, round(fraction * n))
    rng = np.random.default_rng([SPLIT_SEED, zlib.crc32(name.encode())])
    return frozenset(ordered[i] for i in rng.permutation(n)[:k])


@functools.lru_cache(maxsize=1)
def _builtin() -> Mapping[str, _Suite]:
    tasks = list(_shipped()[0].values())
    suites: dict[str, _Suite] = {}
    for kind in KINDS:
        members = tuple(t for t in tasks if t.kind == kind)
        suites[kind] = _Suite(members, _seeded_held_out(kind, [t.name for t in members], HELD_OUT_FRACTION))
    # "all": every shipped task; a task held out of its kind's suite is held out here too
    held = frozenset().union(*(s.held_out for s in suites.values()))
    suites["all"] = _Suite(tuple(tasks), held)
    return MappingProxyType(suites)


def _suites() -> dict[str, _Suite]:
    return {**_builtin(), **_USER_SUITES}


def __getattr__(name: str) -> Any:  # SUITES stays current as users register suites
    if name == "SUITES":
        return tuple(_suites())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def suite(name: str, split: str | None = None) -> list[Task]:
    """The tasks of a suite, or of its ``"train"`` or ``"held-out"`` split (a fixed, seeded split).

    :raises ValueError: for an unknown suite or split
    """
    suites = _suites()
    if name not in suites:
        raise ArgumentError(f"unknown suite {name!r}; known: {tuple(suites)}")
    if split is not None and split not in SPLITS:
        raise ArgumentError(f"split must be None, 'train' or 'held-out', got {split!r}")
    s = suites[name]
    if split is None:
        return list(s.tasks)
    return [t for t in s.tasks if (t.name in s.held_out) == (split == "held-out")]


def register_suite(
    name: str,
    tasks: Iterable[Task | str],
    held_out: float | Iterable[str] = HELD_OUT_FRACTION,
    overwrite: bool = False,
) -> list[Task]:
    """Register a suite of tasks (or shipped task names).

    :param held_out: the share held out (a seeded split like the built-in suites') or the names of
        the held-out tasks
    :param overwrite: replace a user suite of the same name (built-in suites cannot be replaced)
    :raises ValueError: for a duplicate or empty suite, duplicate task names, unknown held-out names
    """
    if not isinstance(name, str) or not name:
        raise ArgumentError(f"suite name must be a non-empty string, got {name!r}")
    if name in _builtin() or (name in _USER_SUITES and not overwrite):
        raise ArgumentError(f"suite {name!r} already exists" + ("" if name in _builtin() else "; pass overwrite=True"))
    members = tuple(get_task(t) if isinstance(t, str) else t for t in tasks)
    if not members:
        raise ArgumentError(f"suite {name!r} has no tasks")
    for t in members:
        if not isinstance(t, Task):
            raise ArgumentTypeError(f"suite {name!r}: tasks must be Task or task names, got {type(t).__name__}")
    names = [t.name for t in members]
    if len(set(names)) != len(names):
        raise ArgumentError(f"suite {name!r}: duplicate task names {sorted({n for n in names if names.count(n) > 1})}")
    if isinstance(held_out, (int, float)) and not isinstance(held_out, bool):
        if not 0.0 <= held_out < 1.0:
            raise ArgumentError(f"held_out must be a share in [0, 1) or task names, got {held_out!r}")
        held = _seeded_held_out(name, names, float(held_out))
    else:
        held = frozenset(held_out)
        unknown = held - set(names)
        if unknown:
            raise ArgumentError(f"suite {name!r}: held-out names not in the suite: {sorted(unknown)}")
    _USER_SUITES[name] = _Suite(members, held)
    return list(members)
