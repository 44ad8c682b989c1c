"""Walking tasks: a condition (slope, speed) plus a subject plus that subject's human controller.

A :class:`Task` is one value object: the biped's bodies (:class:`~exo_gym.model.BipedParams`, slope included), the
human PD (:class:`~exo_gym.model.HumanGains`, per contact phase), the post-impact state of its passive nominal gait
and that gait's figures, and the features an agent may observe (:meth:`Task.features`). The shipped
tasks are read from ``exo_gym/data/tasks.json`` (written by ``exo-gym tasks build``, which
synthesises each task's controller); a task's gait is found from its shipped state in one or two
Newton iterations and cached like every nominal gait.

:meth:`Task.scaled` makes a scaled copy of MODEL.md's biped on a slope (its gait found from the
reference cycle); it is a task like the others.

Suites are named lists of tasks, each with a fixed train / held-out split; this module is their one
registry. Built in: ``"paper"``, ``"slopes"``, ``"speeds"``, ``"subjects"``, ``"impaired"`` (the shipped
tasks of each kind, a seeded split) and ``"all"``, and the transfer track's small suites
``"slopes-quick"`` (shipped tasks), ``"today"`` and ``"today-slopes"`` (named scaled copies such as
``"slope0.080"``, made on first use). :func:`register_suite` adds a user's own (it cannot replace a
built-in one); :func:`get_task` finds any task of any suite by name, so an env or a benchmark names
tasks. A suite registered at run time is known in the process that registered it (and in any process
that imports the module registering it). ``exo-gym tasks`` prints the table of every kind's suite;
``--spread`` evaluates one fixed shaping point on every subject.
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
from .validation import boolean, real, real_array, show

__all__ = [
    "FEATURES",
    "FEATURE_BOUNDS",
    "KINDS",
    "SCALED_RANGES",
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
#: The range of each variable of a scaled copy of MODEL.md's biped (:meth:`Task.scaled`).
SCALED_RANGES: Mapping[str, tuple[float, float]] = MappingProxyType(
    {"slope": (0.08, 0.105), "mass_scale": (0.7, 1.4), "leg_scale": (0.85, 1.15)}
)
#: Bounds of a task's gait figures that are not features: step length [m] and max |Poincare eigenvalue|
#: (a nominal gait is stable: below 1).
STEP_LENGTH_MAX = 3.0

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
#: The observable features' names, in the order of :func:`feature_vector`.
FEATURES: tuple[str, ...] = tuple(FEATURE_BOUNDS)

_WEAK = {"ankle": "ankle", "stance_ankle": "ankle", "swing_ankle": "ankle", "knee": "knee",
         "stance_knee": "knee", "swing_knee": "knee", "hip": "hip"}
#: The numeric keys of a task's ``meta``: each, when given and not None, a finite real.
_META_REALS = ("height", "mass", "weak_factor", "speed_factor", "setpoint_change", "mass_scale", "leg_scale")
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

    Every field is checked here (the error names the task and the field): ``speed`` in (0, 3] m/s and
    ``period`` in (0, 2] s (:data:`FEATURE_BOUNDS`), ``step_length`` in (0, :data:`STEP_LENGTH_MAX`] m,
    ``max_abs_eig`` in [0, 1) (a nominal gait is stable), ``state`` 16 finite reals with the stance
    heel at rest at the origin, ``meta``'s numeric keys finite reals and its ``weak_joint`` a known
    joint, and every feature within :data:`FEATURE_BOUNDS`.

    :param name: unique name, e.g. ``"slope+0.150"``
    :param kind: ``"paper"``, ``"slopes"``, ``"speeds"``, ``"subjects"``, ``"impaired"``, ``"scaled"``
        (:meth:`scaled`) or a user's own
    :param subject: the subject's name (``"model"`` for MODEL.md's biped)
    :param params: the bodies and the slope [rad, positive downhill]
    :param gains: the human PD of this task (per contact phase)
    :param state: (16,) post-impact state of the passive nominal gait
    :param speed: its speed [m/s]; ``period`` [s]; ``step_length`` [m]; ``max_abs_eig`` its largest
        Poincaré eigenvalue in magnitude
    :param meta: what else is known (``sex``, ``height`` [m], ``mass`` [kg], ``weak_joint``,
        ``weak_factor``, ``speed_factor``, ``setpoint_change`` [rad], ``mass_scale``, ``leg_scale``)
    :raises ArgumentTypeError: a field of the wrong kind; :class:`~exo_gym.errors.ArgumentError`: a field out of bounds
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
            value = getattr(self, name)
            if not isinstance(value, str):
                raise ArgumentTypeError(f"task {name} must be a string, got {type(value).__name__} {show(value)}")
            if not value.strip():
                raise ArgumentError(f"task {name} must be a non-empty string, got {value!r}")
        where = f"task {self.name!r}"
        if not isinstance(self.params, BipedParams):
            raise ArgumentTypeError(f"{where}: params must be a BipedParams, got {type(self.params).__name__}")
        if not isinstance(self.gains, HumanGains):
            raise ArgumentTypeError(f"{where}: gains must be a HumanGains, got {type(self.gains).__name__}")
        state = real_array(f"{where}: state", self.state, (16,))
        if np.any(state[[0, 1, 8, 9]] != 0.0):
            raise ArgumentError(f"{where}: state[0, 1, 8, 9] (the stance heel's position and velocity) must be 0, "
                                f"got {state[[0, 1, 8, 9]].tolist()}")
        state.setflags(write=False)
        object.__setattr__(self, "state", state)
        bounds = {"speed": (0.0, FEATURE_BOUNDS["speed"][1], True), "period": (0.0, FEATURE_BOUNDS["period"][1], True),
                  "step_length": (0.0, STEP_LENGTH_MAX, True)}
        for name, (lo, hi, lo_open) in bounds.items():
            object.__setattr__(self, name, real(f"{where}: {name}", getattr(self, name), low=lo, high=hi, low_open=lo_open))
        object.__setattr__(self, "max_abs_eig",
                           real(f"{where}: max_abs_eig", self.max_abs_eig, low=0.0, high=1.0, high_open=True))
        if not isinstance(self.meta, Mapping):
            raise ArgumentTypeError(f"{where}: meta must be a mapping (dict), got {type(self.meta).__name__} {show(self.meta)}")
        bad_keys = [k for k in self.meta if not isinstance(k, str)]
        if bad_keys:
            raise ArgumentTypeError(f"{where}: meta keys must be strings, got {show(bad_keys)}")
        for key in _META_REALS:
            if self.meta.get(key) is not None:
                real(f"{where}: meta[{key!r}]", self.meta[key])
        weak = self.meta.get("weak_joint")
        if weak is not None and weak not in _WEAK:
            raise ArgumentError(f"{where}: meta['weak_joint'] must be None or one of {sorted(_WEAK)}, got {show(weak)}")
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))
        try:
            features = self.features()
        except (TypeError, ValueError) as exc:
            raise ArgumentError(f"{where}: meta: {exc}") from None
        for name, value in features.items():
            lo, hi, unit, _ = FEATURE_BOUNDS[name]
            if not lo <= value <= hi:
                raise ArgumentError(f"{where}: feature {name} = {value:g} {unit} (of its params, gait figures and meta) "
                                    f"is outside [{lo:g}, {hi:g}] (FEATURE_BOUNDS)")

    @classmethod
    def scaled(cls, slope: float = 0.095, mass_scale: float = 1.0, leg_scale: float = 1.0, *,
               name: str | None = None) -> Task:
        """A scaled copy of MODEL.md's biped on a slope, its passive nominal gait found (and cached).

        Scaling is geometric (masses by ``mass_scale``, lengths by ``leg_scale``, inertias by both) and
        the human's PD gains follow dynamic similarity (``Kp`` by ``mass_scale * leg_scale``, ``Kd`` by
        ``mass_scale * leg_scale**1.5``), so a scaled subject walks the same gait in dimensionless
        terms. Its gait is searched from the reference cycle (:attr:`guess` is None).

        :param slope: [rad], in :data:`SCALED_RANGES` (0.08 to 0.105); ``mass_scale`` in 0.7 to 1.4;
            ``leg_scale`` in 0.85 to 1.15
        :param name: default ``"scaled(slope=..., mass_scale=..., leg_scale=...)"``
        :raises ArgumentError: a value outside its range, or no passive gait (naming the task)
        """
        values = {"slope": slope, "mass_scale": mass_scale, "leg_scale": leg_scale}
        for key, value in values.items():
            lo, hi = SCALED_RANGES[key]
            values[key] = real(key, value, low=lo, high=hi)
        slope, mass_scale, leg_scale = values["slope"], values["mass_scale"], values["leg_scale"]
        if name is None:
            name = f"scaled(slope={slope}, mass_scale={mass_scale}, leg_scale={leg_scale})"
        params = BipedParams().scaled(mass_scale, leg_scale).replace(slope=slope)
        base = HumanGains()
        gains = HumanGains(kp=base.kp * mass_scale * leg_scale, kd=base.kd * mass_scale * leg_scale**1.5,
                           setpoint=base.setpoint)
        try:
            gait = nominal_gait(params, gains)
        except GaitNotFoundError as exc:
            raise ArgumentError(f"task {name!r}: no passive walking gait: {exc}") from None
        return cls(name, "scaled", "model", params, gains, gait.state, gait.speed, gait.period, gait.step_length,
                   gait.max_abs_eigenvalue, {"mass_scale": mass_scale, "leg_scale": leg_scale})

    def __reduce__(self) -> tuple[type[Task], tuple[Any, ...]]:
        """Pickled by its fields (``meta`` is a read-only mapping, which cannot be pickled itself)."""
        return (type(self), (self.name, self.kind, self.subject, self.params, self.gains, np.array(self.state),
                             self.speed, self.period, self.step_length, self.max_abs_eig, dict(self.meta)))

    @property
    def guess(self) -> NDArray[np.float64] | None:
        """Where the search for this task's nominal gait starts: its state, or None (the reference
        cycle's post-impact state) for a scaled copy, whose state was found from there."""
        return None if self.kind == "scaled" else self.state

    @property
    def slope(self) -> float:
        """Ground slope [rad], positive downhill."""
        return self.params.slope

    def features(self) -> dict[str, float]:
        """The observable features (:data:`FEATURE_BOUNDS`), by name."""
        return observable_features(self.params, self.speed, self.period, self.meta)

    def gait(self) -> NominalGait:
        """The passive nominal gait, searched from :attr:`guess` (cached in memory and on disk).

        :raises GaitNotFoundError: naming the task, when its state does not walk to a gait
        """
        try:
            return nominal_gait(self.params, self.gains, guess=self.guess)
        except GaitNotFoundError as exc:
            raise GaitNotFoundError(f"task {self.name!r}: no passive walking gait from its state: {exc}") from None

    def __repr__(self) -> str:
        return (
            f"Task({self.name!r}, kind={self.kind!r}, subject={self.subject!r}, slope={self.slope:+.3f} rad, "
            f"speed={self.speed:.3f} m/s, period={self.period:.3f} s)"
        )

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> Task:
        """A task from one entry of ``tasks.json``: ``name``, ``kind``, ``subject``, ``slope``, ``body`` (the
        :class:`~exo_gym.model.BipedParams` fields but the slope), ``gains`` (``kp``, ``kd``, ``setpoint``, (3, 5) or
        (5,)), ``state`` (16), ``speed``, ``period``, ``step_length``, ``max_abs_eig``, ``meta``.

        :raises ArgumentError: naming the task and the field that is missing or invalid
        """
        if not isinstance(record, Mapping):
            raise ArgumentTypeError(f"a task record must be a dict (an entry of tasks.json), got "
                                    f"{type(record).__name__} {show(record)}")
        name = record.get("name", "?")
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
            message = str(exc)
            raise ArgumentError(message if message.startswith(f"task {name!r}") else f"task {name!r}: {message}") from None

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

        :raises ArgumentError: when there is no stable walking gait for this biped near the guess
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


def get_task(name: str | Task) -> Task:
    """A task by name: a shipped task, a task of a built-in suite or of a registered suite (a Task is
    returned as it is).

    :raises ArgumentError: for an unknown name (with the closest names) or a task that failed to build
    :raises ArgumentTypeError: for a name that is not a string
    """
    if isinstance(name, Task):
        return name
    if not isinstance(name, str):
        raise ArgumentTypeError(f"task must be an exo_gym.tasks.Task or a task name, got {type(name).__name__} {show(name)}")
    tasks, failed = _shipped()
    if name in tasks:
        return tasks[name]
    if name in _USER_TASKS:
        return _USER_TASKS[name]
    if name in _SCALED_TASKS:
        return _scaled_task(name)
    for r in failed:
        if r.get("name") == name:
            raise ArgumentError(f"task {name!r} has no walking gait (the synthesis failed: {r.get('reason')})")
    known = [*tasks, *_USER_TASKS, *_SCALED_TASKS]
    close = difflib.get_close_matches(name, known, n=3)
    hint = f"; did you mean {', '.join(map(repr, close))}?" if close else f"; e.g. {next(iter(tasks))!r}"
    raise ArgumentError(f"unknown task {name!r}{hint}")


def at_slope(slope: float, *, subject: str = "model", tol: float = 5e-4) -> Task:
    """The shipped task of ``subject`` at this slope [rad] and its nominal speed (a ``"paper"`` or
    ``"slopes"`` task for the model, a ``"subjects"`` task otherwise).

    :param tol: the largest distance [rad] from ``slope`` to the task's, a finite real >= 0
    :raises ArgumentError: when no shipped gait exists within ``tol`` of the slope (with the range there is)
    """
    slope = real("slope", slope)
    tol = real("tol", tol, low=0.0)
    if not isinstance(subject, str):
        raise ArgumentTypeError(f"subject must be a string, got {type(subject).__name__} {show(subject)}")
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
    """A suite: its task names in order and the held-out ones."""

    names: tuple[str, ...]
    held_out: frozenset[str]


def _scaled_name(slope: float, leg_scale: float = 1.0) -> str:
    return f"slope{slope:.3f}" + ("" if leg_scale == 1.0 else f"-leg{leg_scale:.2f}")


#: The named scaled copies of the built-in suites ``today`` and ``today-slopes``: name -> (slope, mass_scale,
#: leg_scale); each is made (its gait found) on first use.
_SCALED_TASKS: Mapping[str, tuple[float, float, float]] = MappingProxyType({
    _scaled_name(slope, leg): (slope, 1.0, leg)
    for slope, leg in ((0.08, 1.0), (0.09, 1.0), (0.095, 1.0), (0.1, 1.0), (0.105, 1.0), (0.095, 0.85), (0.095, 1.15))
})


@functools.cache
def _scaled_task(name: str) -> Task:
    slope, mass_scale, leg_scale = _SCALED_TASKS[name]
    return Task.scaled(slope, mass_scale, leg_scale, name=name)


_USER_TASKS: dict[str, Task] = {}
_USER_SUITES: dict[str, _Suite] = {}


def _seeded_held_out(name: str, names: Sequence[str], fraction: float) -> frozenset[str]:
    """A fixed share of ``names`` (seeded by the suite's name, independent of their order)."""
    ordered = sorted(names)
    n = len(ordered)
    k = 0 if n < 2 else max(1, round(fraction * n))
    rng = np.random.default_rng([SPLIT_SEED, zlib.crc32(name.encode())])
    return frozenset(ordered[i] for i in rng.permutation(n)[:k])


def _split(train: Sequence[str], held_out: Sequence[str]) -> _Suite:
    return _Suite((*train, *held_out), frozenset(held_out))


@functools.lru_cache(maxsize=1)
def _builtin() -> Mapping[str, _Suite]:
    """The built-in suites: each kind of shipped task, ``"all"``, and the transfer track's small suites
    (``slopes-quick``: shipped tasks from uphill to downhill, small enough for a quick run; ``today``,
    ``today-slopes``: scaled copies over the narrow range of :data:`SCALED_RANGES`; their held-out tasks
    lie inside the training range)."""
    tasks = list(_shipped()[0].values())
    suites: dict[str, _Suite] = {}
    for kind in KINDS:
        members = tuple(t.name for t in tasks if t.kind == kind)
        suites[kind] = _Suite(members, _seeded_held_out(kind, members, HELD_OUT_FRACTION))
    # "all": every shipped task; a task held out of its kind's suite is held out here too
    held = frozenset().union(*(s.held_out for s in suites.values()))
    suites["all"] = _Suite(tuple(t.name for t in tasks), held)
    suites["slopes-quick"] = _split(("slope-0.050", "slope+0.000", "slope+0.100", "slope+0.150"),
                                    ("slope+0.050", "slope+0.120"))
    suites["today"] = _split((_scaled_name(0.08), _scaled_name(0.095), _scaled_name(0.105), _scaled_name(0.095, 0.85)),
                             (_scaled_name(0.09), _scaled_name(0.1), _scaled_name(0.095, 1.15)))
    suites["today-slopes"] = _split((_scaled_name(0.08), _scaled_name(0.095), _scaled_name(0.105)),
                                    (_scaled_name(0.09), _scaled_name(0.1)))
    return MappingProxyType(suites)


def _suites() -> dict[str, _Suite]:
    return {**_builtin(), **_USER_SUITES}


def __getattr__(name: str) -> Any:  # SUITES stays current as users register suites
    if name == "SUITES":
        return tuple(_suites())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def suite(name: str, split: str | None = None) -> list[Task]:
    """The tasks of a suite, or of its ``"train"`` or ``"held-out"`` split (a fixed split).

    :raises ArgumentError: for an unknown suite or split; :class:`~exo_gym.errors.ArgumentTypeError` for a name that is
        not a string
    """
    if not isinstance(name, str):
        raise ArgumentTypeError(f"suite name must be a string, got {type(name).__name__} {show(name)}")
    suites = _suites()
    if name not in suites:
        close = difflib.get_close_matches(name, list(suites), n=3)
        hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
        raise ArgumentError(f"unknown suite {name!r}{hint}; known: {', '.join(suites)}")
    if split is not None and (not isinstance(split, str) or split not in SPLITS):
        raise ArgumentError(f"split must be None, 'train' or 'held-out', got {show(split)}")
    s = suites[name]
    names = s.names if split is None else [n for n in s.names if (n in s.held_out) == (split == "held-out")]
    return [get_task(n) for n in names]


def register_suite(
    name: str,
    tasks: Iterable[Task | str],
    held_out: float | Iterable[str] = HELD_OUT_FRACTION,
    overwrite: bool = False,
) -> list[Task]:
    """Register a suite of tasks (:class:`Task` objects or the names of known tasks); its tasks are then
    known by name (:func:`get_task`, ``gym.make(..., task=name)``).

    :param name: a new suite name (not a built-in suite's, and not a registered one's without ``overwrite``)
    :param tasks: a list (or other iterable, not a string) of tasks or task names, with unique names
    :param held_out: the share held out, a real in [0, 1) (a seeded split like the built-in suites'), or
        the names of the held-out tasks; the train split must keep at least one task
    :param overwrite: True to replace a user suite of the same name (built-in suites cannot be replaced)
    :raises ArgumentTypeError: an argument of the wrong kind (a string for ``tasks``, None for ``held_out``)
    :raises ArgumentError: a taken or empty name, no tasks, duplicate task names, unknown held-out names,
        an empty train split, or a task name taken by another task
    """
    if not isinstance(name, str):
        raise ArgumentTypeError(f"suite name must be a string, got {type(name).__name__} {show(name)}")
    if not name.strip():
        raise ArgumentError(f"suite name must be a non-empty string, got {name!r}")
    overwrite = boolean("overwrite", overwrite)
    if name in _builtin():
        raise ArgumentError(f"suite {name!r} is a built-in suite and cannot be replaced")
    if name in _USER_SUITES and not overwrite:
        raise ArgumentError(f"suite {name!r} already exists; pass overwrite=True")
    if isinstance(tasks, (str, bytes, Mapping)) or not isinstance(tasks, Iterable):
        raise ArgumentTypeError(f"tasks must be a list of Task objects or task names, got {type(tasks).__name__} {show(tasks)}")
    members = []
    for t in tasks:
        if not isinstance(t, (Task, str)):
            raise ArgumentTypeError(f"suite {name!r}: tasks must be Task objects or task names, got {type(t).__name__} {show(t)}")
        members.append(t if isinstance(t, Task) else get_task(t))
    if not members:
        raise ArgumentError(f"suite {name!r} has no tasks")
    names = [t.name for t in members]
    if len(set(names)) != len(names):
        raise ArgumentError(f"suite {name!r}: duplicate task names {sorted({n for n in names if names.count(n) > 1})}")
    for t in members:
        try:
            known = get_task(t.name)
        except ArgumentError:
            continue
        if known is not t and not (overwrite and _USER_TASKS.get(t.name) is known):
            raise ArgumentError(f"suite {name!r}: task name {t.name!r} is taken by another task")
    if isinstance(held_out, (int, float, np.integer, np.floating)) and not isinstance(held_out, (bool, np.bool_)):
        held = _seeded_held_out(name, names, real("held_out", held_out, low=0.0, high=1.0, high_open=True))
    elif isinstance(held_out, (str, bytes, Mapping)) or not isinstance(held_out, Iterable):
        raise ArgumentTypeError(f"held_out must be a share in [0, 1) or a list of task names, got "
                                f"{type(held_out).__name__} {show(held_out)}")
    else:
        held = frozenset(held_out)
        bad = [h for h in held if not isinstance(h, str)]
        if bad:
            raise ArgumentTypeError(f"held_out names must be strings, got {show(bad)}")
        unknown = held - set(names)
        if unknown:
            raise ArgumentError(f"suite {name!r}: held-out names not in the suite: {sorted(unknown)}")
    if held >= set(names):
        raise ArgumentError(f"suite {name!r}: every task is held out; the train split needs at least one")
    shipped = _shipped()[0]
    _USER_TASKS.update({t.name: t for t in members if t.name not in shipped and t.name not in _SCALED_TASKS})
    _USER_SUITES[name] = _Suite(tuple(names), held)
    return list(members)
