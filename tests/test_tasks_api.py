"""Issue 23, item 4 and issue 21, item 2: the tasks API refuses bad input with an error naming the
argument (or the task and its field); one Task class (a scaled copy is :meth:`Task.scaled`), one suite
registry (the transfer track's suites are built-in suites of it)."""

from __future__ import annotations

import dataclasses
import math
import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import exo_gym  # noqa: F401  (registers the ids)
from exo_gym import tasks
from exo_gym.errors import ArgumentError, ArgumentTypeError
from exo_gym.gait import GaitNotFoundError
from exo_gym.tasks import SCALED_RANGES, Task, at_slope, get_task, register_suite, suite

PAPER = get_task("paper")
NAMES = [t.name for t in suite("slopes")[:4]]


@pytest.fixture(autouse=True)
def _fresh_registry(monkeypatch):
    monkeypatch.setattr(tasks, "_USER_SUITES", dict(tasks._USER_SUITES))
    monkeypatch.setattr(tasks, "_USER_TASKS", dict(tasks._USER_TASKS))


def _refused(call, *names: str) -> None:
    with pytest.raises((ArgumentError, ArgumentTypeError)) as info:
        call()
    for name in names:
        assert name in str(info.value), str(info.value)


# -- register_suite and suite -------------------------------------------------------------------------


def test_a_string_is_not_a_list_of_tasks():
    _refused(lambda: register_suite("x", "paper"), "tasks must be a list")
    _refused(lambda: register_suite("x", b"paper"), "tasks")
    _refused(lambda: register_suite("x", {"paper": 1}), "tasks")
    _refused(lambda: register_suite("x", 3), "tasks")
    _refused(lambda: register_suite("x", [3]), "tasks")
    _refused(lambda: register_suite("x", []), "no tasks")
    _refused(lambda: register_suite("x", ["no-such-task"]), "unknown task 'no-such-task'")


@pytest.mark.parametrize("name", [["all"], None, 3, ("all",), b"all"])
def test_a_suite_name_must_be_a_string(name):
    _refused(lambda: suite(name), "suite name")
    _refused(lambda: register_suite(name, NAMES), "suite name")
    _refused(lambda: register_suite("", NAMES), "suite name")


@pytest.mark.parametrize("held_out", [None, "slope+0.100", 1.0, -0.1, math.nan, math.inf, True, {"a": 1}, [3], 10**400])
def test_bad_held_out(held_out):
    _refused(lambda: register_suite("x", NAMES, held_out=held_out), "held_out")


@pytest.mark.parametrize("overwrite", ["no", "yes", 1, 0, None, [True]])
def test_overwrite_must_be_a_bool(overwrite):
    register_suite("mine", NAMES)
    _refused(lambda: register_suite("mine", NAMES, held_out=0.5, overwrite=overwrite), "overwrite")
    assert [t.name for t in suite("mine")] == NAMES  # not overwritten


def test_the_train_split_keeps_a_task():
    _refused(lambda: register_suite("x", NAMES, held_out=NAMES), "train split")
    _refused(lambda: register_suite("x", NAMES[:2], held_out=0.99), "train split")
    assert [t.name for t in register_suite("x", NAMES[:1], held_out=0.0)] == NAMES[:1]
    assert suite("x", "held-out") == []


@pytest.mark.parametrize("name", ["paper", "all", "slopes", "slopes-quick", "today", "today-slopes"])
def test_a_user_suite_cannot_shadow_a_built_in_suite(name):
    _refused(lambda: register_suite(name, NAMES, overwrite=True), "built-in suite")


def test_a_task_name_is_one_task():
    clone = dataclasses.replace(PAPER)  # same name, another object
    _refused(lambda: register_suite("x", [clone]), "task name 'paper' is taken")
    other = dataclasses.replace(PAPER, name="slope0.080", kind="mine")  # a built-in scaled task's name
    _refused(lambda: register_suite("x", [other]), "task name 'slope0.080' is taken")
    mine = dataclasses.replace(PAPER, name="my-paper", kind="mine")
    register_suite("x", [mine, "slope+0.100"], held_out=["slope+0.100"])
    assert get_task("my-paper") is mine and suite("x", "train") == [mine]
    gym.make("exo_gym/EnergyShaping-S2-v0", task="my-paper")  # known by name to the env


# -- the one Task --------------------------------------------------------------------------------------


def _fields(**changes: Any) -> dict[str, Any]:
    base = {f.name: getattr(PAPER, f.name) for f in dataclasses.fields(Task)}
    return {**base, "name": "t", **changes}


BAD_FIELDS: dict[str, list[Any]] = {
    "name": ["", "  ", 3, None, ["t"]],
    "kind": ["", 3, None],
    "subject": ["", 1.0, None],
    "params": [None, "paper", {"slope": 0.1}],
    "gains": [None, "hand-tuned", 1],
    "state": [["a"] * 16, [0.0] * 15, np.zeros((4, 4)), [math.nan] * 16, None, "x" * 16,
              np.concatenate([[0.1], np.zeros(15)])],
    "speed": [-1.0, 0.0, 3.5, math.nan, math.inf, "1", True, None, 1j],
    "period": [1e300, 0.0, -0.5, 2.5, math.nan, "0.5", None],
    "step_length": [0.0, -0.4, 1e300, math.inf, "0.4"],
    "max_abs_eig": [-1.0, 1.0, 1.5, math.nan, "0.5", None],
    "meta": [3, "height", [("height", 1.8)], {1: 2}, {"height": 9.0}, {"height": "tall"}, {"weak_factor": "x",
                                                                                          "weak_joint": "knee"}],
}


@pytest.mark.parametrize("field", sorted(BAD_FIELDS))
def test_bad_task_fields_name_the_field(field):
    for value in BAD_FIELDS[field]:
        _refused(lambda v=value: Task(**_fields(**{field: v})), field if field not in ("name",) else "task name")


def test_good_task_fields_and_pickling():
    t = Task(**_fields(state=list(PAPER.state), speed=np.float32(PAPER.speed), meta={"height": 1.8}))
    assert t.speed == float(np.float32(PAPER.speed)) and type(t.speed) is float and not t.state.flags.writeable
    back = pickle.loads(pickle.dumps(t))
    assert back.name == t.name and back.meta == t.meta and np.array_equal(back.state, t.state)


def test_a_task_whose_state_does_not_walk_names_the_task():
    still = PAPER.state.copy()
    still[10:] = 0.0  # no velocity: the biped stands and falls
    t = dataclasses.replace(PAPER, name="standing-still", kind="mine", state=still)
    with pytest.raises(GaitNotFoundError, match="task 'standing-still'"):
        t.gait()
    _refused(lambda: gym.make("exo_gym/EnergyShaping-S2-v0", task=t), "task 'standing-still'")


@pytest.mark.parametrize("tol", [math.nan, -1e-3, math.inf, "0.1", None, True])
def test_at_slope_tolerance(tol):
    _refused(lambda: at_slope(0.3, tol=tol), "tol")
    _refused(lambda: at_slope(0.095, subject=3), "subject")
    assert at_slope(0.095, tol=0.0).name == "paper"


@pytest.mark.parametrize(("name", "bad"), [(n, v) for n, (lo, hi) in SCALED_RANGES.items()
                                           for v in (lo - 0.01, hi + 0.01, math.nan, "1", True)])
def test_task_scaled_ranges(name, bad):
    _refused(lambda: Task.scaled(**{name: bad}), name)


def test_the_scaled_copy_is_a_task_with_its_gait():
    t = Task.scaled(0.09, 1.2, 0.9)
    assert isinstance(t, Task) and t.kind == "scaled" and t.subject == "model" and t.guess is None
    g = t.gait()
    assert np.array_equal(g.state, t.state) and g.period == t.period and t.meta == {"mass_scale": 1.2, "leg_scale": 0.9}
    assert PAPER.guess is PAPER.state  # a shipped task's gait is searched from its own state


def test_one_registry_holds_the_transfer_suites():
    assert {"slopes-quick", "today", "today-slopes"} <= set(tasks.SUITES)
    today = suite("today")
    assert [t.name for t in today] == ["slope0.080", "slope0.095", "slope0.105", "slope0.095-leg0.85",
                                       "slope0.090", "slope0.100", "slope0.095-leg1.15"]
    assert all(get_task(t.name) is t and t.kind == "scaled" for t in today)
    assert [t.name for t in suite("today", "held-out")] == ["slope0.090", "slope0.100", "slope0.095-leg1.15"]
    assert not hasattr(__import__("agents.benchmark.transfer_tasks", fromlist=["x"]), "register_suite")


@pytest.mark.parametrize("split", ["test", "", "Train", 1, True, ["train"], np.array(["train", "held-out"])])
def test_a_bad_split_is_refused(split):
    _refused(lambda: suite("all", split), "split")
