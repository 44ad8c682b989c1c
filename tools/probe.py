"""A hostile-user probe of exo_gym (issue 23): tries bad inputs of every class and counts what happens.

    python tools/probe.py --out /tmp/probe-report.md [--only KIND ...] [--timeout S]

Kinds: ``env``, ``tasks``, ``trial``, ``agents`` (library cases, run in a worker subprocess with a
time limit per case, so a hang is counted, not suffered), ``cli`` (each ``exo-gym`` command in its own
subprocess), ``cache`` (a damaged compiled-kernel cache, a FIFO in the gait cache), ``store`` (a damaged
benchmark store) and ``worker`` (a local worker SIGKILLed during a bench invocation). A kind whose API has not
landed is skipped with a message.

Each case ends in one category: ``clear error`` (an ``exo_gym.errors.ExoGymError`` naming the argument,
or the CLI's one-line message with exit status 2), ``ok`` (a hostile but valid input handled as
documented, e.g. a clipped action), ``unclear`` (the package's error but one that does not name the
argument), ``silent`` (accepted where the package promises to refuse it, or a result it promises never
to give: a positive or NaN reward), ``traceback`` (any other exception, or a CLI traceback), ``hang``
(the time limit), ``crash`` (the process died of a signal) and ``data lost`` (a store changed by a
refused command, or units lost with a worker). The report is a table of counts per kind and category,
then every case not ``clear error`` / ``ok`` with its input and what happened.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import random
import selectors
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIBRARY_KINDS = ("env", "tasks", "trial", "agents")
KINDS = (*LIBRARY_KINDS, "cli", "cache", "store", "worker")
CATEGORIES = ("clear error", "ok", "unclear", "silent", "traceback", "hang", "crash", "data lost")
BAD = ("unclear", "silent", "traceback", "hang", "crash", "data lost")


@dataclass
class Case:
    """One hostile input: ``code`` runs in the worker's namespace (see :data:`PRELUDE`).

    ``names``: words the error must contain (any one of them) to be a clear error; ``expect``:
    ``"error"`` (the package must refuse it) or ``"ok"`` (it must be accepted; then ``check``, an
    expression on ``result``, must give None, or a string saying what is wrong).
    """

    kind: str
    label: str
    code: str
    names: tuple[str, ...] = ()
    expect: str = "error"
    check: str = "None"
    accept: tuple[str, ...] = ()  # other libraries' exception classes that are the documented refusal


@dataclass
class Outcome:
    kind: str
    label: str
    category: str
    detail: str
    code: str = ""
    seconds: float = 0.0


@dataclass
class Tally:
    outcomes: list[Outcome] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)

    def add(self, o: Outcome) -> None:
        self.outcomes.append(o)
        flag = "" if o.category in ("clear error", "ok") else "  <--"
        print(f"[{o.kind}] {o.category:11s} {o.label}{flag}", flush=True)


# -- the library cases: a worker subprocess --------------------------------------------------------

PRELUDE = r'''
import math, warnings
import numpy as np
import gymnasium as gym
import exo_gym
from exo_gym import tasks as T
from exo_gym.errors import ExoGymError
from exo_gym.measurement import MeasurementModel, LogNormalCost, measurement_model
from exo_gym.trial_config import TrialConfig
from exo_gym.trial import evaluate
from exo_gym.tasks import Task, register_suite, suite, get_task, at_slope
warnings.simplefilter("ignore")
nan, inf = float("nan"), float("inf")
ID = "exo_gym/EnergyShaping-v0"
_ENVS = {}
def env(strategy=2, **kw):
    """A fresh env (``make``) or a cached one for step cases."""
    return gym.make(ID, strategy=strategy, disable_env_checker=True, **kw)
def cached(strategy=2, **kw):
    key = (strategy, repr(sorted(kw.items())))
    if key not in _ENVS:
        _ENVS[key] = env(strategy, **kw)
    return _ENVS[key]
def step(e, action, **reset):
    e.reset(**reset)
    return e.step(action)
def reward_problem(out):
    r = out[1]
    if not isinstance(r, float) or math.isnan(r):
        return f"reward {r!r} is not a real"
    if r > 0:
        return f"positive reward {r!r}"
    return None
def base_task():
    return get_task("slope+0.000")
def run_agent(agent, e, **kw):
    """agents.run, its recorded error raised again (the runner records an agent's error in the result)."""
    import agents
    r = agents.run(agent, e, **kw)
    if r.error is not None:
        package = r.error.type in ("ArgumentError", "ArgumentTypeError", "MissingDependencyError")
        raise (ExoGymError if package else RuntimeError)(f"{r.error.type} at {r.error.stage}: {r.error.message}")
    return r
def task_fields(**changes):
    t = base_task()
    kw = dict(name="probe-task", kind="user", subject="model", params=t.params, gains=t.gains,
              state=np.array(t.state), speed=t.speed, period=t.period, step_length=t.step_length,
              max_abs_eig=t.max_abs_eig, meta=dict(t.meta))
    kw.update(changes)
    return Task(**kw)
'''


def worker() -> int:
    """Run the cases read from stdin (one JSON line each), one JSON result line each on the real stdout."""
    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # anything the library prints goes to stderr
    ns: dict = {}
    exec(PRELUDE, ns)  # noqa: S102 - the probe runs its own case code
    # compile (or load) the kernels before the first timed case, so a cold cache is not a "hang"
    exec("step(cached(), np.zeros(cached().action_space.shape))", ns)  # noqa: S102
    ExoGymError = ns["ExoGymError"]
    out.write(json.dumps({"ready": True}) + "\n")
    for line in sys.stdin:
        case = json.loads(line)
        t0 = time.perf_counter()
        local = dict(ns)
        try:
            exec(case["code"], local)  # noqa: S102
            result = local.get("result")
            problem = eval(case["check"], local, {"result": result}) if case["expect"] == "ok" else None
            if case["expect"] == "error":
                res = {"category": "silent", "detail": f"accepted: {short(repr(result))}"}
            elif problem:
                res = {"category": "silent", "detail": str(problem)}
            else:
                res = {"category": "ok", "detail": short(repr(result))}
        except ExoGymError as exc:
            msg = f"{type(exc).__name__}: {exc}"
            if case["expect"] == "ok":
                res = {"category": "silent", "detail": f"refused a valid input: {short(msg)}"}
            elif case["names"] and not any(n.lower() in str(exc).lower() for n in case["names"]):
                res = {"category": "unclear", "detail": f"does not name {case['names']}: {short(msg)}"}
            else:
                res = {"category": "clear error", "detail": short(msg)}
        except TypeError as exc:
            # Python's own signature check names the keyword: a clear error of the caller's code
            if "unexpected keyword argument" in str(exc) and any(repr(n) in str(exc) for n in case["names"]):
                res = {"category": "clear error", "detail": f"TypeError (signature): {short(str(exc))}"}
            else:
                res = _traceback(exc)
        except BaseException as exc:  # noqa: BLE001 - the probe counts every failure
            if type(exc).__name__ in case.get("accept", ()):
                res = {"category": "clear error", "detail": f"{type(exc).__name__}: {short(str(exc))}"}
            else:
                res = _traceback(exc)
        res["seconds"] = time.perf_counter() - t0
        out.write(json.dumps(res) + "\n")
    return 0


def _traceback(exc: BaseException) -> dict[str, str]:
    tb = traceback.extract_tb(exc.__traceback__)[-1]
    return {"category": "traceback", "detail": f"{type(exc).__name__}: {short(str(exc))} (at {Path(tb.filename).name}:{tb.lineno})"}


def short(s: str, n: int = 300) -> str:
    s = " ".join(s.split())
    return s if len(s) <= n else s[: n - 3] + "..."


class Worker:
    """The worker subprocess: restarted after a hang or a crash."""

    def __init__(self, env: dict[str, str]):
        self.env = env
        self.proc: subprocess.Popen | None = None

    def start(self) -> None:
        self.proc = subprocess.Popen([sys.executable, __file__, "--worker"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=self.env,
                                     cwd=ROOT)
        ready = self._read(900)  # a cold kernel cache compiles for 30-90 s, longer on a loaded machine
        if ready is None or not ready.get("ready"):
            raise RuntimeError("the probe's worker did not start")

    def _read(self, timeout: float) -> dict | None:
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout):
            return None
        line = self.proc.stdout.readline()
        return json.loads(line) if line else {"eof": True}

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.proc = None

    def run(self, case: Case, timeout: float) -> Outcome:
        if self.proc is None:
            self.start()
        t0 = time.perf_counter()
        self.proc.stdin.write(json.dumps(case.__dict__) + "\n")
        self.proc.stdin.flush()
        res = self._read(timeout)
        if res is None:
            self.stop()
            return Outcome(case.kind, case.label, "hang", f"no answer in {timeout:g} s", case.code, timeout)
        if res.get("eof"):
            rc = self.proc.wait()
            self.proc = None
            cat = "crash" if rc < 0 else "traceback"
            what = f"signal {signal.Signals(-rc).name}" if rc < 0 else f"exit status {rc}"
            return Outcome(case.kind, case.label, cat, f"the worker died: {what}", case.code, time.perf_counter() - t0)
        return Outcome(case.kind, case.label, res["category"], res["detail"], case.code, res["seconds"])


def _values(name: str) -> list[tuple[str, str]]:
    """Hostile values of a real argument: (label, Python source)."""
    return [("nan", "float('nan')"), ("+inf", "float('inf')"), ("-inf", "float('-inf')"), ("-1", "-1"),
            ("0", "0"), ("1e300", "1e300"), ("-1e300", "-1e300"), ("True", "True"), ("'1'", "'1'"),
            ("[1]", "[1]"), ("{}", "{}"), ("None-like ''", "''"), ("complex", "1j"), ("np.nan", "np.float32('nan')")]


def env_cases() -> list[Case]:
    K = "env"
    cs: list[Case] = []
    for arg in ("slope", "mass_scale", "leg_scale"):
        for lab, v in _values(arg):
            cs.append(Case(K, f"make({arg}={lab})", f"env({arg}={v})", (arg,)))
        cs.append(Case(K, f"make({arg}=1e9)", f"env({arg}=1e9)", (arg,)))
    for lab, v in [("0", "0"), ("1", "1"), ("99", "99"), ("-3", "-3"), ("'S99'", "'S99'"), ("''", "''"),
                   ("1.5", "1.5"), ("True", "True"), ("None", "None"), ("[2]", "[2]"), ("nan", "float('nan')")]:
        cs.append(Case(K, f"make(strategy={lab})", f"env(strategy={v})", ("strategy",)))
    for lab, v in [("'nope'", "'nope'"), ("3", "3"), ("{}", "{}"), ("''", "''"), ("['slope+0.000']", "['slope+0.000']")]:
        cs.append(Case(K, f"make(task={lab})", f"env(task={v})", ("task",)))
    for lab, v in [("'nope'", "'nope'"), ("('all','test')", "('all', 'test')"), ("('all',)", "('all',)"),
                   ("{}", "{}"), ("{'slope': (1, 2)}", "{'slope': (1, 2)}"), ("{'slope': (0.1, 0.09)}", "{'slope': (0.1, 0.09)}"),
                   ("{'slope': (nan, 0.1)}", "{'slope': (float('nan'), 0.1)}"), ("{'speed': (0, 1)}", "{'speed': (0, 1)}"),
                   ("{'slope': 0.1}", "{'slope': 0.1}"), ("3", "3"), ("''", "''"), ("['all']", "['all']"),
                   ("('all', 3)", "('all', 3)"), ("{'slope': 'a'}", "{'slope': 'a'}")]:
        cs.append(Case(K, f"make(task_distribution={lab})", f"env(task_distribution={v})", ("task_distribution",)))
    for lab, v in [("'x'", "'x'"), ("3", "3"), ("{'n_steps': 0}", "{'n_steps': 0}"), ("{'bogus': 1}", "{'bogus': 1}"),
                   ("{'u_max': nan}", "{'u_max': float('nan')}"), ("{'u_max': -1}", "{'u_max': -1}"),
                   ("{'n_steps': 1e9}", "{'n_steps': 10**9}"), ("{'n_steps': True}", "{'n_steps': True}"),
                   ("{'method': 'x'}", "{'method': 'x'}"), ("{'stability': 'no'}", "{'stability': 'no'}"),
                   ("{'max_saturation_share': 2}", "{'max_saturation_share': 2}"), ("{'options': {}}", "{'options': {}}")]:
        cs.append(Case(K, f"make(trial={lab})", f"env(trial={v})", ("trial", "n_steps", "u_max", "method", "stability",
                                                                       "max_saturation_share", "options", "bogus")))
    for lab, v in [("'yes'", "'yes'"), ("2", "2"), ("None", "None"), ("nan", "float('nan')")]:
        cs.append(Case(K, f"make(warm_start={lab})", f"env(warm_start={v})", ("warm_start",)))
    for lab, v in [("'x'", "'x'"), ("3", "3"), ("{}", "{}"), ("''", "''")]:
        cs.append(Case(K, f"make(render_mode={lab})", f"env(render_mode={v})", ("render_mode",)))
    cs.append(Case(K, "make(bogus=1)", "env(bogus=1)", ("bogus",)))
    # measurement (issue 23 §2)
    for lab, v in [("'x'", "'x'"), ("3", "3"), ("{}", "{}"), ("''", "''"), ("True", "True")]:
        cs.append(Case(K, f"make(measurement={lab})", f"env(measurement={v})", ("measurement",)))
    for m in ("metabolic", "torque"):
        for lab, v in [("1e9", "1e9"), ("1e12", "1e12"), ("0", "0"), ("-1", "-1"), ("nan", "float('nan')"),
                       ("inf", "float('inf')"), ("'60'", "'60'"), ("True", "True"), ("0.5", "0.5"), ("1e-9", "1e-9")]:
            cs.append(Case(K, f"make(measurement={m!r}, evaluation_time={lab})",
                           f"env(measurement={m!r}, evaluation_time={v})", ("evaluation_time",)))
            cs.append(Case(K, f"{m}: reset(options={{'evaluation_time': {lab}}})",
                           f"e = cached(measurement={m!r}); e.reset(options={{'evaluation_time': {v}}})", ("evaluation_time",)))
            cs.append(Case(K, f"{m}: set_evaluation_time({lab})",
                           f"e = cached(measurement={m!r}); e.unwrapped.set_evaluation_time({v})", ("evaluation_time",)))
    cs.append(Case(K, "make(measurement='torque', evaluation_time=6.0) (below the task's minimum at slope 0.08? checked)",
                   "env(measurement='torque', evaluation_time=5.5, task_distribution='slopes')", ("evaluation_time",)))
    mopts = {
        "breath_period": ["1e-9", "0", "-1", "nan", "1e9", "'3'", "True"],
        "breath_noise": ["1e300", "-1", "nan", "inf", "'x'", "True"],
        "tau": ["1e-300", "0", "-1", "nan", "1e300", "'42'"],
        "window": ["1e-9", "0", "-5", "nan", "1e9", "'x'"],
        "estimator": ["'x'", "3", "None", "''"],
        "settle_time": ["-1", "nan", "1e9"],
        "adaptation": ["-1", "1e300", "nan"],
        "adaptation_time": ["0", "-1", "1e-300", "nan"],
        "stride_noise": ["1e300", "-1", "nan"],
        "stride_time": ["1.0"],
        "kind": ["'torque'"],
        "bogus": ["1"],
    }
    for opt, vals in mopts.items():
        for v in vals:
            extra = ", 'estimator': 'last'" if opt == "window" else ""
            cs.append(Case(K, f"measurement='metabolic', measurement_options={{{opt!r}: {v}{extra}}}",
                           f"env(measurement='metabolic', measurement_options={{{opt!r}: {v}{extra}}})", (opt,)))
    for v in ["1e300", "-1", "nan", "0.5", "'x'", "True"]:
        cs.append(Case(K, f"measurement='lognormal', measurement_options={{'rel_std': {v}}}",
                       f"env(measurement='lognormal', measurement_options={{'rel_std': {v}}})", ("rel_std",)))
    for lab, v in [("'x'", "'x'"), ("3", "3"), ("['breath_noise']", "['breath_noise']")]:
        cs.append(Case(K, f"measurement_options={lab}", f"env(measurement='metabolic', measurement_options={v})",
                       ("measurement_options",)))
    cs.append(Case(K, "measurement_options without measurement", "env(measurement_options={'breath_noise': 0.1})",
                   ("measurement",)))
    cs.append(Case(K, "evaluation_time without measurement", "env(evaluation_time=60)", ("evaluation_time",)))
    cs.append(Case(K, "evaluation_time with lognormal", "env(measurement='lognormal', evaluation_time=60)",
                   ("evaluation_time",)))
    cs.append(Case(K, "MeasurementModel(kind='x')", "MeasurementModel(kind='x')", ("kind",)))
    cs.append(Case(K, "MeasurementModel(breath_noise=1e300)", "MeasurementModel(breath_noise=1e300)", ("breath_noise",)))
    cs.append(Case(K, "LogNormalCost(rel_std=nan)", "LogNormalCost(rel_std=float('nan'))", ("rel_std",)))
    cs.append(Case(K, "LogNormalCost('0.1')", "LogNormalCost('0.1')", ("rel_std",)))
    cs.append(Case(K, "measurement_model(3)", "measurement_model(3)", ("measurement",)))
    # argument conflicts (§3)
    for lab, code, names in [
        ("task= and slope=", "env(task='slope+0.000', slope=0.09)", ("task", "slope")),
        ("task= and mass_scale=", "env(task='slope+0.000', mass_scale=1.1)", ("task", "mass_scale")),
        ("task_distribution= and task=", "env(task_distribution='slopes', task='slope+0.000')", ("task_distribution",)),
        ("task_distribution= and slope=", "env(task_distribution='uniform', slope=0.09)", ("task_distribution",)),
        ("task_distribution= and leg_scale=", "env(task_distribution='slopes', leg_scale=1.0)", ("task_distribution",)),
        ("measurement object + options", "env(measurement=MeasurementModel(), measurement_options={'tau': 10})",
         ("measurement",)),
        ("measurement='lognormal' + metabolic option", "env(measurement='lognormal', measurement_options={'tau': 10})",
         ("tau",)),
        ("measurement='torque' + breath option",
         "env(measurement='torque', measurement_options={'breath_period': 1e-9})", ("breath_period",)),
        ("noise= (removed)", "env(noise=0.1)", ("noise",)),
    ]:
        cs.append(Case(K, f"conflict: {lab}", code, names))
    # reset
    for lab, v in [("'foo'", "'foo'"), ("123", "123"), ("[1]", "[1]"), ("{'bogus': 1}", "{'bogus': 1}"),
                   ("{1: 2}", "{1: 2}"), ("{'evaluation_time': 60} (untimed)", "{'evaluation_time': 60}")]:
        cs.append(Case(K, f"reset(options={lab})", f"cached().reset(options={v})", ("options", "evaluation_time", "bogus")))
    for lab, v in [("-1", "-1"), ("1.5", "1.5"), ("'3'", "'3'"), ("True", "True"), ("nan", "float('nan')"),
                   ("[1]", "[1]")]:
        cs.append(Case(K, f"reset(seed={lab})", f"cached().reset(seed={v})", ("seed",)))
    # step: shapes, dtypes, NaN (strategy 2 has one free parameter? the env's d)
    cs.append(Case(K, "step before reset (gymnasium's OrderEnforcing)", "e = env(); e.step(e.action_space.sample())",
                   ("reset",), accept=("ResetNeeded",)))
    cs.append(Case(K, "step before reset (the env itself)", "e = env().unwrapped; e.step(np.zeros(e.action_space.shape))",
                   ("reset",), accept=("RuntimeError", "StateError")))
    cs.append(Case(K, "EnergyShapingEnv(render_mode=3) (not through gym.make)",
                   "from exo_gym.env import EnergyShapingEnv\nEnergyShapingEnv(2, render_mode=3)", ("render_mode",)))
    d = "cached().action_space.shape[0]"
    for lab, v in [("nan", f"np.full({d}, np.nan)"), ("inf", f"np.full({d}, np.inf)"), ("-inf", f"np.full({d}, -np.inf)"),
                   ("wrong shape (d+1)", f"np.zeros({d} + 1)"), ("empty", "np.zeros(0)"), ("2-D", f"np.zeros((1, {d}))"),
                   ("strings", f"['a'] * {d}"), ("bools", f"[True] * {d}"), ("complex", f"np.zeros({d}, complex)"),
                   ("object", f"np.array([object()] * {d})"), ("dict", "{'a': 1}"), ("None", "None"), ("'0'", "'0'"),
                   ("huge int", f"[10**400] * {d}"), ("generator", f"(0.0 for _ in range({d}))"),
                   ("datetime64", f"np.zeros({d}, 'datetime64[s]')"), ("one nan", f"np.r_[np.nan, np.zeros({d} - 1)]")]:
        cs.append(Case(K, f"step({lab})", f"step(cached(), {v})", ("action",)))
    for lab, v in [("1e30 (clipped)", f"np.full({d}, 1e30)"), ("-1e30 (clipped)", f"np.full({d}, -1e30)"),
                   ("float16", f"np.zeros({d}, np.float16)"), ("int8", f"np.zeros({d}, np.int8)"),
                   ("list", f"[0.0] * {d}"), ("tuple", f"(0.5,) * {d}")]:
        cs.append(Case(K, f"step({lab})", f"result = step(cached(), {v})", expect="ok", check="reward_problem(result)"))
    for opt in ("{'breath_noise': 2.0}", "{'breath_noise': 2.0, 'estimator': 'last'}", "{'breath_noise': 0.0}"):
        cs.append(Case(K, f"metabolic {opt}: 5 steps, every reward <= 0",
                       f"e = cached(measurement='metabolic', measurement_options={opt}, evaluation_time=12)\n"
                       f"result = [step(e, e.action_space.sample(), seed=s) for s in range(5)]",
                       expect="ok", check="next((p for p in map(reward_problem, result) if p), None)"))
    cs.append(Case(K, "torque stride_noise=2: 5 steps, every reward <= 0",
                   "e = cached(measurement='torque', measurement_options={'stride_noise': 2.0}, evaluation_time=8)\n"
                   "result = [step(e, e.action_space.sample(), seed=s) for s in range(5)]",
                   expect="ok", check="next((p for p in map(reward_problem, result) if p), None)"))
    cs.append(Case(K, "lognormal rel_std=0.49: 5 steps, every reward <= 0",
                   "e = cached(measurement='lognormal', measurement_options={'rel_std': 0.49})\n"
                   "result = [step(e, e.action_space.sample(), seed=s) for s in range(5)]",
                   expect="ok", check="next((p for p in map(reward_problem, result) if p), None)"))
    cs.append(Case(K, "restore_experiment('x')", "cached(measurement='metabolic').unwrapped.restore_experiment('x')",
                   ("info",)))
    cs.append(Case(K, "restore_experiment({participant_level: nan})",
                   "cached(measurement='metabolic').unwrapped.restore_experiment("
                   "{'participant_level': float('nan'), 'participant_exposure': 0})", ("participant_level",)))
    cs.append(Case(K, "evaluate_params(nan)", f"cached().unwrapped.evaluate_params(np.full({d}, np.nan))", ("x", "parameters")))
    cs.append(Case(K, "action_to_params('a')", "cached().unwrapped.action_to_params('a')", ("action",)))
    return cs


def tasks_cases() -> list[Case]:
    K = "tasks"
    cs: list[Case] = []
    fields_ = {
        "name": ["''", "3", "None", "'  '"], "kind": ["3", "''"], "subject": ["None", "''"],
        "params": ["3", "'x'", "None"], "gains": ["{}", "None"],
        "state": ["['a'] * 16", "np.zeros(15)", "np.full(16, np.nan)", "None", "'x'", "np.zeros((4, 4))", "[]"],
        "speed": ["-1", "0", "1e300", "float('nan')", "'1'", "True", "None"],
        "period": ["1e300", "0", "-1", "float('inf')", "'1'"],
        "step_length": ["-1", "0", "1e300", "float('nan')"],
        "max_abs_eig": ["-1", "1", "1e300", "float('nan')", "True"],
        "meta": ["3", "'x'", "[1]", "{1: 2}", "{'mass': 'heavy'}", "{'height': -1}", "{'weak_factor': float('nan')}"],
    }
    for f, vals in fields_.items():
        for v in vals:
            cs.append(Case(K, f"Task({f}={v})", f"task_fields({f}={v})", (f,)))
    cs.append(Case(K, "Task(unknown_field=1)", "task_fields(colour=1)", ("colour",)))
    cs.append(Case(K, "Task(state of a gait that does not walk) then gym.make",
                   "t = task_fields(name='probe-nowalk', state=np.r_[0, 0, 0.3, -0.3, 0.1, 0.1, 0.2, -0.2, 0, 0, 5, 5, 5, 5, 5, 5])\n"
                   "env(task=t)", ("probe-nowalk",)))
    for arg, vals in {"slope": ["float('nan')", "1", "-1", "'0.09'", "True", "None"],
                      "mass_scale": ["0", "-1", "1e9", "float('nan')"], "leg_scale": ["0", "5", "float('inf')"],
                      "name": ["3", "''"]}.items():
        for v in vals:
            cs.append(Case(K, f"Task.scaled({arg}={v})", f"Task.scaled({arg}={v})", (arg,)))
    for lab, code, names, *rest in [
        ("register_suite('x', 'paper')", "register_suite('probe-x', 'paper')", ("tasks",)),
        ("register_suite('x', [])", "register_suite('probe-x', [])", ("probe-x", "tasks")),
        ("register_suite('x', [3])", "register_suite('probe-x', [3])", ("tasks",)),
        ("register_suite('x', None)", "register_suite('probe-x', None)", ("tasks",)),
        ("register_suite('x', ['nope'])", "register_suite('probe-x', ['nope'])", ("nope",)),
        ("register_suite(3, [...])", "register_suite(3, ['slope+0.000'])", ("name",)),
        ("register_suite('', [...])", "register_suite('', ['slope+0.000'])", ("name",)),
        ("register_suite(held_out=None)", "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out=None)",
         ("held_out",)),
        ("register_suite(held_out=1)", "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out=1)",
         ("held_out",)),
        ("register_suite(held_out=-0.1)", "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out=-0.1)",
         ("held_out",)),
        ("register_suite(held_out=nan)",
         "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out=float('nan'))", ("held_out",)),
        ("register_suite(held_out=True)", "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out=True)",
         ("held_out",)),
        ("register_suite(held_out='slope+0.000')",
         "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out='slope+0.000')", ("held_out",)),
        ("register_suite(held_out=[every task])",
         "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out=['slope+0.000', 'slope+0.050'])",
         ("train", "held out")),
        ("register_suite(held_out=['nope'])", "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out=['nope'])",
         ("nope",)),
        ("register_suite(held_out=[3])", "register_suite('probe-x', ['slope+0.000', 'slope+0.050'], held_out=[3])",
         ("held_out",)),
        ("register_suite(duplicates)", "register_suite('probe-x', ['slope+0.000', 'slope+0.000'])", ("duplicate",)),
        ("register_suite(overwrite='no')",
         ("register_suite('probe-y', ['slope+0.000', 'slope+0.050'])\n"
          "register_suite('probe-y', ['slope+0.000', 'slope+0.050'], overwrite='no')"), ("overwrite",)),
        ("register_suite twice without overwrite",
         ("register_suite('probe-z', ['slope+0.000', 'slope+0.050'])\n"
          "register_suite('probe-z', ['slope+0.000', 'slope+0.050'])"), ("overwrite", "exists")),
        ("register_suite shadows built-in 'all'", "register_suite('all', ['slope+0.000', 'slope+0.050'])", ("built-in",)),
        ("register_suite shadows built-in 'today'", "register_suite('today', ['slope+0.000', 'slope+0.050'])",
         ("built-in",)),
        ("register_suite shadows the transfer track's suite 'slopes-quick'",
         "register_suite('slopes-quick', ['slope+0.000', 'slope+0.050'])", ("built-in",)),
        ("register_suite task name taken",
         "t = task_fields(name='slope+0.000')\nregister_suite('probe-w', [t, 'slope+0.050'])", ("taken",)),
        ("register_suite(generator of names) then suite(train) non-empty",
         ("result = register_suite('probe-gen', (n for n in ['slope+0.000', 'slope+0.050', 'slope+0.100']))\n"
          "assert suite('probe-gen', 'train')\nresult = len(suite('probe-gen'))"), (), "ok", "None if result == 3 else result"),
        ("register_suite(one task, held_out=0.5) keeps a train task",
         "register_suite('probe-one', ['slope+0.000'], held_out=0.5)\nresult = len(suite('probe-one', 'train'))",
         (), "ok", "None if result == 1 else f'train split has {result} tasks'"),
        ("suite(['all'])", "suite(['all'])", ("suite",)),
        ("suite(None)", "suite(None)", ("suite",)),
        ("suite('nope')", "suite('nope')", ("nope",)),
        ("suite('')", "suite('')", ("suite",)),
        ("suite('all', 'test')", "suite('all', 'test')", ("split",)),
        ("suite('all', 3)", "suite('all', 3)", ("split",)),
        ("suite('all', '')", "suite('all', '')", ("split",)),
        ("get_task(3)", "get_task(3)", ("task",)),
        ("get_task(None)", "get_task(None)", ("task",)),
        ("get_task('')", "get_task('')", ("task",)),
        ("get_task('nope')", "get_task('nope')", ("nope",)),
        ("get_task(['slope+0.000'])", "get_task(['slope+0.000'])", ("task",)),
        ("at_slope(nan)", "at_slope(float('nan'))", ("slope",)),
        ("at_slope(0.3, tol=nan)", "at_slope(0.3, tol=float('nan'))", ("tol",)),
        ("at_slope(0.3, tol=inf)", "at_slope(0.3, tol=float('inf'))", ("tol",)),
        ("at_slope(0.3, tol=-1)", "at_slope(0.3, tol=-1)", ("tol",)),
        ("at_slope(0.3, tol='x')", "at_slope(0.3, tol='x')", ("tol",)),
        ("at_slope(0.3, tol=True)", "at_slope(0.3, tol=True)", ("tol",)),
        ("at_slope('0.1')", "at_slope('0.1')", ("slope",)),
        ("at_slope(5)", "at_slope(5)", ("slope",)),
        ("at_slope(0.1, subject=3)", "at_slope(0.1, subject=3)", ("subject",)),
        ("at_slope(0.1, subject='nobody')", "at_slope(0.1, subject='nobody')", ("nobody",)),
        ("Task.from_record('x')", "Task.from_record('x')", ("record",)),
        ("Task.from_record({})", "Task.from_record({})", ("body",)),
        ("Task.from_record({'name': 3})", "Task.from_record({'name': 3})", ("body",)),
    ]:
        cs.append(Case(K, lab, code, names, *rest))  # rest: (expect, check) of an "ok" case
    return cs


def trial_cases() -> list[Case]:
    K = "trial"
    cs: list[Case] = []
    for f, vals in {"method": ["'x'", "3", "None", "''"],
                    "n_steps": ["0", "-1", "1.5", "True", "'10'", "10**9", "float('nan')", "None"],
                    "u_max": ["0", "-1", "float('nan')", "float('inf')", "'50'", "True", "None"],
                    "max_saturation_share": ["-0.1", "1.1", "float('nan')", "'0'", "True"],
                    "stability": ["'no'", "2", "None", "float('nan')"],
                    "options": ["{}", "'x'", "3"]}.items():
        for v in vals:
            cs.append(Case(K, f"TrialConfig({f}={v})", f"TrialConfig({f}={v})", (f,)))
    cs.append(Case(K, "TrialConfig(bogus=1)", "TrialConfig(bogus=1)", ("bogus",)))
    cs.append(Case(K, "TrialConfig.from_mapping('trial', 'x')", "TrialConfig.from_mapping('trial', 'x')", ("trial",)))
    cs.append(Case(K, "TrialConfig().replace(n_steps=0)", "TrialConfig().replace(n_steps=0)", ("n_steps",)))
    cs.append(Case(K, "TrialConfig().replace(bogus=1)", "TrialConfig().replace(bogus=1)", ("bogus",)))
    for lab, code, names in [
        ("evaluate(99)", "evaluate(99)", ("strategy",)),
        ("evaluate('nope')", "evaluate('nope')", ("strategy", "nope")),
        ("evaluate(None)", "evaluate(None)", ("strategy",)),
        ("evaluate(2, x=nan)", "evaluate(2, np.full(exo_gym.get_strategy(2).dim, np.nan))", ("x", "parameters")),
        ("evaluate(2, x wrong shape)", "evaluate(2, np.zeros(99))", ("x", "parameters")),
        ("evaluate(2, x='a')", "evaluate(2, 'a')", ("x",)),
        ("evaluate(2, x=1e300)", "evaluate(2, np.full(exo_gym.get_strategy(2).dim, 1e300))", ("x", "parameters")),
        ("evaluate(2, task='slope+0.000')", "evaluate(2, task='slope+0.000')", ("task",)),
        ("evaluate(2, task=3)", "evaluate(2, task=3)", ("task",)),
        ("evaluate(2, task=..., params=...)", "evaluate(2, task=base_task(), params=base_task().params)", ("task", "params")),
        ("evaluate(2, config={})", "evaluate(2, config={})", ("config",)),
        ("evaluate(2, config='x')", "evaluate(2, config='x')", ("config",)),
        ("evaluate(2, start=nan)", "evaluate(2, start=np.full(16, np.nan))", ("start",)),
        ("evaluate(2, start wrong shape)", "evaluate(2, start=np.zeros(3))", ("start",)),
        ("evaluate(2, start='x')", "evaluate(2, start='x')", ("start",)),
        ("evaluate(2, guess wrong shape)", "evaluate(2, guess=np.zeros(3))", ("guess",)),
        ("evaluate(2, guess=nan)", "evaluate(2, guess=np.full(16, np.nan))", ("guess",)),
        ("evaluate(2, params=3)", "evaluate(2, params=3)", ("params",)),
        ("evaluate(2, gains='x')", "evaluate(2, gains='x')", ("gains",)),
        ("evaluate(2, bogus=1)", "evaluate(2, bogus=1)", ("bogus",)),
    ]:
        cs.append(Case(K, lab, code, names))
    return cs


def agents_cases() -> list[Case]:
    K = "agents"
    cs = [Case(K, "agents.make('nope')", "import agents\nagents.make('nope')", ("nope",)),
          Case(K, "agents.make(3)", "import agents\nagents.make(3)", ("name", "agent")),
          Case(K, "agents.make('')", "import agents\nagents.make('')", ("agent", "name")),
          Case(K, "agents.make(None)", "import agents\nagents.make(None)", ("agent", "name"))]
    common = {"seed": ["-1", "1.5", "'x'", "True", "float('nan')"],
              "budget": ["0", "-1", "1.5", "'x'", "True", "float('inf')"],
              "bogus": ["1"]}
    specific = {
        "random": {"batch_size": ["0", "-1", "'x'", "True", "10**9"]},
        "cmaes": {"popsize": ["0", "1", "-1", "'x'", "True", "10**9"], "sigma0": ["0", "-1", "float('nan')", "1e300", "'x'"],
                  "x0": ["'x'", "np.full(1, np.nan)"], "algorithm1": ["'yes'", "2"],
                  "max_repeats": ["-1", "'x'"], "infeasible_slope": ["float('nan')", "-1", "'x'"],
                  "recommend": ["'x'", "3"], "options": ["'x'", "{'bogus_option': 1}", "3"]},
        "adaptive-cmaes": {"base_time": ["0", "-1", "float('nan')", "1e300", "'x'"],
                           "extend_time": ["0", "-1", "float('nan')", "1e300"]},
        "bo": {"n_initial_points": ["0", "-1", "'x'", "True"], "acq_func": ["'x'", "3"], "acq_optimizer": ["'x'"],
               "batch_size": ["0", "-1"], "batch_strategy": ["'x'"], "algorithm2": ["'yes'"], "gp_restarts": ["-1", "'x'"],
               "options": ["'x'", "{'bogus': 1}"], "reward_floor": ["float('nan')", "1", "'x'"], "x0": ["'x'"]},
        "bo-optuna": {"n_startup_trials": ["0", "-1", "'x'"], "batch_size": ["0", "-1"],
                      "deterministic_objective": ["'yes'"], "constraints": ["2"], "x0": ["'x'"]},
        "cbo": {"n_initial_points": ["0", "-1"], "beta": ["-1", "float('nan')", "'x'"],
                "reward_floor": ["float('nan')", "1"], "num_restarts": ["0", "-1"], "raw_samples": ["0", "-1"]},
        "ppo": {"hyperparams": ["'x'", "{'bogus': 1}", "3"]},
        "sac": {"hyperparams": ["'x'", "{'bogus': 1}"]},
        "td3": {"hyperparams": ["'x'", "{'bogus': 1}"], "action_noise_sigma": ["-1", "float('nan')", "'x'"]},
    }
    for name, opts in specific.items():
        for opt, vals in {**common, **opts}.items():
            for v in vals:
                cs.append(Case(K, f"agents.make({name!r}, {opt}={v})", f"import agents\nagents.make({name!r}, {opt}={v})",
                               (opt,)))
    # values only an env can check: at the run's setup
    for name, opt, v in [("cmaes", "x0", "np.zeros(99)"), ("bo", "x0", "np.zeros(99)"), ("ppo", "hyperparams", "{'n_steps': 0}"),
                         ("ppo", "hyperparams", "{'learning_rate': -1}"), ("sac", "hyperparams", "{'batch_size': 0}")]:
        cs.append(Case(K, f"agents.run(agents.make({name!r}, {opt}={v}), env, budget=2)",
                       f"import agents\nrun_agent(agents.make({name!r}, {opt}={v}), cached(), budget=2, seed=0)",
                       (opt, *((v.split("'")[1],) if "'" in v else ()))))
    cs.append(Case(K, "agents.make('cmaes') then run(budget=0)",
                   "import agents\nrun_agent(agents.make('random'), cached(), budget=0, seed=0)", ("budget",)))
    cs.append(Case(K, "agents.run(agent, env, budget='x')",
                   "import agents\nrun_agent(agents.make('random'), cached(), budget='x', seed=0)", ("budget",)))
    cs.append(Case(K, "agents.run(agent, 'env')", "import agents\nrun_agent(agents.make('random'), 'env', budget=2)",
                   ("env",)))
    cs.append(Case(K, "agents.run('random', env)", "import agents\nrun_agent('random', cached(), budget=2)", ("agent",)))
    cs.append(Case(K, "agents.register(3, factory)", "import agents\nagents.register(3, lambda: None)", ("name",)))
    return cs


# -- the CLI -----------------------------------------------------------------------------------------

def cli_module() -> str:
    """The CLI's module: ``agents.cli`` (branch cli) if it is there, else main's ``agents.benchmark.cli``."""
    return "agents.cli" if (ROOT / "agents" / "cli" / "__init__.py").exists() else "agents.benchmark.cli"


def cli_cases(bench: str) -> list[tuple[str, list[str]]]:
    """(label, argv) of the bad CLI invocations; ``bench`` is the bench command prefix ("bench" or
    "bench optimisers")."""
    b = bench.split()
    out = [("exo-gym (no command)", []), ("exo-gym nope", ["nope"]), ("exo-gym --bogus", ["--bogus"])]
    for flag, vals in {"--seeds": ["99999999999", "0-9999999999", "-1", "x", "", "3-1", "nan"],
                       "--strategies": ["2-9999999999", "99", "0", "x", "", "1"],
                       "--agents": ["random,", "nope", "", ",", "random,,cmaes"],
                       "--agent-kwargs": ['{"random": 3}', "{", "[]", '{"nope": {}}', '{"random": {"bogus": 1}}', "3"],
                       "--budget": ["0", "-1", "x", "1e300", "99999999999999"],
                       "--workers": ["0", "-1", "x", "99999"],
                       "--out": [""],
                       "--preset": ["nope", ""],
                       "--scheduler": ["tcp://127.0.0.1:9", "nope://x", ""]}.items():
        for v in vals:
            out.append((f"{bench} {flag} {v!r}", [*b, flag, v, "--out", "{tmp}/o"] if flag != "--out" else [*b, flag, v]))
    for v in ["1e300", "0", "-1", "nan", "x"]:
        out.append((f"bench hil --evaluation-times {v!r}",
                    ["bench", "hil", "--evaluation-times", v, "--out", "{tmp}/o"] if bench != "bench"
                    else ["bench", "--track", "hil", "--evaluation-times", v, "--out", "{tmp}/o"]))
    out.append(("transfer with no held-out tasks (--suite paper)",
                ["bench", "transfer", "--suite", "paper", "--quick", "--out", "{tmp}/o"] if bench != "bench"
                else ["bench", "--track", "transfer", "--suite", "paper", "--quick", "--out", "{tmp}/o"]))
    for flag, vals in {"--stride-time": ["-1", "0", "nan", "x"], "--mass": ["0", "-70", "nan"], "--leg-length": ["0", "-1"],
                       "--strategy": ["99", "x"], "--format": ["nope"]}.items():
        for v in vals:
            out.append((f"normative {flag} {v!r}", ["normative", flag, v]))
    out.append(("normative --data missing file", ["normative", "--data", "{tmp}/missing.csv"]))
    out.append(("normative --data a folder", ["normative", "--data", "{tmp}"]))
    out.append(("normative --data garbled", ["normative", "--data", "{tmp}/garbled.csv"]))
    out.append(("normative --data empty", ["normative", "--data", "{tmp}/empty.csv"]))
    out.append(("normative --data unreadable", ["normative", "--data", "{tmp}/unreadable.csv"]))
    for cmd in (["gait"], ["speed"], ["strategies"], ["tasks"], ["de-leva"], ["scaling"]):
        out.append((f"{cmd[0]} --bogus", [*cmd, "--bogus"]))
    out.append(("gait --slope nan", ["gait", "--slope", "nan"]))
    out.append(("gait --slope 5", ["gait", "--slope", "5"]))
    out.append(("tasks --suite nope", ["tasks", "--suite", "nope"]))
    out.append(("report missing folder", ["report", "{tmp}/missing"]))
    out.append(("report a file", ["report", "{tmp}/empty.csv"]))
    out.append(("report empty folder", ["report", "{tmp}/emptydir"]))
    return out


def run_cli(tally: Tally, env: dict[str, str], timeout: float) -> None:
    mod = cli_module()
    bench = "bench optimisers" if mod == "agents.cli" else "bench"
    tmp = Path(tempfile.mkdtemp(prefix="probe-cli-"))
    (tmp / "garbled.csv").write_bytes(os.urandom(512))
    (tmp / "empty.csv").write_bytes(b"")
    (tmp / "unreadable.csv").write_text("a,b\n1,2\n")
    (tmp / "unreadable.csv").chmod(0)
    (tmp / "emptydir").mkdir()
    base = [sys.executable, "-c", f"import sys; from {mod} import main; sys.exit(main(sys.argv[1:]))"]
    try:
        for label, argv in cli_cases(bench):
            argv = [a.replace("{tmp}", str(tmp)) for a in argv]
            tally.add(cli_outcome("cli", label, base + argv, env, timeout, cwd=tmp / "emptydir"))
            leaked = [p for p in (tmp / "emptydir").iterdir()]
            if leaked:
                tally.add(Outcome("cli", f"{label}: wrote into the working folder", "silent",
                                  f"created {[p.name for p in leaked]}", " ".join(argv)))
                for p in leaked:
                    shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink()
        for cmd in (["--help"], ["tasks"], ["gait"], ["strategies", "--help"]):
            tally.add(pipe_outcome(" ".join(cmd), base + cmd, env, timeout))
    finally:
        (tmp / "unreadable.csv").chmod(0o600)
        shutil.rmtree(tmp, ignore_errors=True)


def cli_outcome(kind: str, label: str, argv: list[str], env: dict[str, str], timeout: float,
                cwd: Path | None = None, expect_status: int = 2) -> Outcome:
    t0 = time.perf_counter()
    cmd = " ".join(argv[3:]) or "(none)"
    try:
        p = subprocess.run(argv, check=False, capture_output=True, text=True, env=env, timeout=timeout, cwd=cwd, start_new_session=True)
    except subprocess.TimeoutExpired:
        return Outcome(kind, label, "hang", f"no exit in {timeout:g} s", cmd, timeout)
    dt = time.perf_counter() - t0
    err = p.stderr.strip()
    if p.returncode < 0:
        return Outcome(kind, label, "crash", f"signal {signal.Signals(-p.returncode).name}", cmd, dt)
    if "Traceback" in err:
        return Outcome(kind, label, "traceback", f"exit {p.returncode}: {short(err.splitlines()[-1])}", cmd, dt)
    lines = [x for x in err.splitlines() if x.strip()]
    if lines and lines[0].startswith("usage:"):  # argparse's usage block, then its one error line
        lines = lines[1:]
        while lines and lines[0][:1].isspace():
            lines = lines[1:]
    if p.returncode == expect_status and len(lines) == 1:
        return Outcome(kind, label, "clear error", short(lines[-1]), cmd, dt)
    if p.returncode == 0:
        return Outcome(kind, label, "silent", f"exit 0: {short(p.stdout.strip()[-200:] or err[-200:])}", cmd, dt)
    return Outcome(kind, label, "unclear", f"exit {p.returncode}, {len(lines)} stderr lines: {short(err[-300:])}", cmd, dt)


def pipe_outcome(label: str, argv: list[str], env: dict[str, str], timeout: float) -> Outcome:
    """``exo-gym CMD | head -1``: the command must not print a traceback when its stdout closes."""
    cmd = " ".join(map(shlex_quote, argv)) + " | head -c 1 >/dev/null"
    try:
        p = subprocess.run(["bash", "-o", "pipefail", "-c", cmd], check=False, capture_output=True, text=True, env=env, timeout=timeout)
    except subprocess.TimeoutExpired:
        return Outcome("cli", f"{label} | head -1", "hang", f"no exit in {timeout:g} s", cmd)
    if "Traceback" in p.stderr or "BrokenPipe" in p.stderr:
        return Outcome("cli", f"{label} | head -1", "traceback", short(p.stderr.strip().splitlines()[-1]), cmd)
    return Outcome("cli", f"{label} | head -1", "ok", f"exit {p.returncode}, stderr {short(p.stderr) or 'empty'}", cmd)


def shlex_quote(s: str) -> str:
    import shlex

    return shlex.quote(s)


# -- caches --------------------------------------------------------------------------------------------

STEP_SNIPPET = ("import gymnasium as gym, numpy as np, exo_gym\n"
                "e = gym.make('exo_gym/EnergyShaping-v0', strategy=2, disable_env_checker=True)\n"
                "e.reset(seed=0)\nprint(repr(e.step(np.zeros(e.action_space.shape))[1]))\n")


def _step_reward(env: dict[str, str], timeout: float) -> tuple[str, str | None]:
    """(category, reward) of a fresh process's make + step."""
    try:
        p = subprocess.run([sys.executable, "-c", STEP_SNIPPET], check=False, capture_output=True, text=True, env=env, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "hang", None
    if p.returncode < 0:
        return "crash", f"signal {signal.Signals(-p.returncode).name}"
    if p.returncode != 0:
        return "traceback", short(p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}")
    return "ok", p.stdout.strip().splitlines()[-1]


def run_cache(tally: Tally, env: dict[str, str], timeout: float) -> None:
    try:
        caching = subprocess.run([sys.executable, "-c", "from exo_gym import caching; print(caching.MANIFEST)"], check=False,
                                 capture_output=True, text=True, env=env, timeout=120)
    except subprocess.TimeoutExpired:
        caching = None
    if caching is None or caching.returncode != 0:
        tally.skipped["cache"] = "exo_gym.caching has no MANIFEST (branch core's kernel-cache manifest has not landed)"
        return
    root = Path(tempfile.mkdtemp(prefix="probe-cache-"))
    cenv = {**env, "EXO_GYM_CACHE": str(root), "NUMBA_CACHE_DIR": ""}
    cenv.pop("NUMBA_CACHE_DIR")
    try:
        cat, clean = _step_reward(cenv, max(timeout, 600))
        if cat != "ok":
            tally.add(Outcome("cache", "clean cache: make + step", cat, str(clean)))
            return
        # a recompile takes 30-90 s: each round damages several files at once, one damage per file
        for damages in (("truncate", "garble", "flip64", "delete-nbi"), ("empty", "folder", "unreadable")):
            files = sorted(p for p in root.rglob("*") if p.suffix in (".nbc", ".nbi") and p.is_file()
                           and not any(".damaged-" in part for part in p.parts))  # not a folder set aside
            done = _damage(files, damages)
            cat, reward = _step_reward(cenv, max(timeout, 600))
            if cat == "ok" and reward != clean:
                cat, reward = "silent", f"reward {reward} != clean {clean}"
            for damage in damages:
                what = done.get(damage)
                if what is None:
                    tally.add(Outcome("cache", f"kernel cache: {damage}", "silent", "no file in the cache to damage so"))
                    continue
                together = ", ".join(d for d in damages if d != damage)
                tally.add(Outcome("cache", f"kernel cache: {damage} ({what}; in one process with {together})", cat,
                                  f"reward {reward} (clean {clean})"))
            for p in root.rglob("*"):
                with contextlib.suppress(OSError):
                    p.chmod(0o700 if p.is_dir() else 0o600)
        gaits = sorted(root.rglob("gait-*.npz")) or [p for p in root.rglob("*.npz") if p.is_file()]
        if gaits:
            target = gaits[0]
            target.unlink()
            os.mkfifo(target)
            cat, reward = _step_reward(cenv, timeout)
            tally.add(Outcome("cache", "a FIFO in the gait cache", "ok" if cat == "ok" and reward == clean else
                              ("silent" if cat == "ok" else cat), str(reward)))
        else:
            tally.add(Outcome("cache", "a FIFO in the gait cache", "silent", "no gait cache entry found to replace"))
    finally:
        for p in root.rglob("*"):
            try:
                p.chmod(0o700 if p.is_dir() else 0o600)
            except OSError:
                pass
        shutil.rmtree(root, ignore_errors=True)


def _damage(files: list[Path], damages: tuple[str, ...]) -> dict[str, str]:
    """Damage a distinct file of the kernel cache in each way of ``damages``: {damage: which file}."""
    nbc = [p for p in files if p.suffix == ".nbc"]
    nbi = [p for p in files if p.suffix == ".nbi"]
    done: dict[str, str] = {}
    for damage in damages:
        pool = nbi if damage in ("garble", "delete-nbi", "empty") else nbc
        if not pool:
            continue
        p = max(pool, key=lambda q: q.stat().st_size) if damage == "flip64" else pool[0]
        pool.remove(p)
        data = p.read_bytes()
        if damage == "truncate":
            p.write_bytes(data[: max(1, len(data) // 2)])
        elif damage == "garble":
            p.write_bytes(os.urandom(len(data) or 64))
        elif damage == "flip64":
            b = bytearray(data)
            for i in random.Random(64).sample(range(len(b)), min(64, len(b))):
                b[i] ^= 0xFF
            p.write_bytes(bytes(b))
        elif damage == "delete-nbi":
            p.unlink()
        elif damage == "empty":
            p.write_bytes(b"")
        elif damage == "folder":
            p.unlink()
            p.mkdir()
        elif damage == "unreadable":
            p.chmod(0)
        done[damage] = p.name
    return done


# -- stores and workers --------------------------------------------------------------------------------

def _tracks(env: dict[str, str]) -> bool:
    """Whether branch tracks' ``exo-gym bench optimisers`` has landed."""
    return (ROOT / "agents" / "cli" / "__init__.py").exists() and "optimisers" in subprocess.run(
        [sys.executable, "-c", f"import sys; from {cli_module()} import main; sys.exit(main(['bench', '--help']))"], check=False,
        capture_output=True, text=True, env=env, timeout=120).stdout


def _digest(db: Path) -> str:
    """The store's bytes (the SQLite file; a folder in its place by its listing). A report's figures and
    SQLite's -wal/-shm side files are not the store."""
    h = hashlib.sha256()
    if db.is_dir():
        h.update(repr(sorted(q.name for q in db.iterdir())).encode())
    elif db.exists():
        h.update(db.read_bytes())
    return h.hexdigest()


SMALL_BENCH = ["bench", "optimisers", "--agents", "random", "--strategies", "2", "--seeds", "2", "--budget", "2"]


def run_store(tally: Tally, env: dict[str, str], timeout: float) -> None:
    if not _tracks(env):
        tally.skipped["store"] = "no `exo-gym bench optimisers` (branch tracks has not landed)"
        return
    base = [sys.executable, "-c", f"import sys; from {cli_module()} import main; sys.exit(main(sys.argv[1:]))"]
    tmp = Path(tempfile.mkdtemp(prefix="probe-store-"))
    try:
        clean = tmp / "clean"
        p = subprocess.run(base + SMALL_BENCH + ["--out", str(clean)], check=False, capture_output=True, text=True, env=env,
                           timeout=max(timeout, 900))
        if p.returncode != 0:
            tally.add(Outcome("store", "a small bench invocation", "traceback", short(p.stderr[-300:])))
            return
        dbs = sorted(q for q in clean.rglob("*") if q.is_file() and q.suffix in (".sqlite", ".db", ".sqlite3"))
        if not dbs:
            tally.skipped["store"] = f"no SQLite store found in {clean} (files: {[q.name for q in clean.iterdir()]})"
            return
        import sqlite3

        for damage in ("drop-table", "drop-column", "garble", "wrong-version", "empty", "folder"):
            d = tmp / damage
            shutil.copytree(clean, d)
            db = d / dbs[0].relative_to(clean)
            if damage in ("drop-table", "drop-column", "wrong-version"):
                con = sqlite3.connect(db)
                tables = [r[0] for r in con.execute("select name from sqlite_master where type='table'")]
                if damage == "drop-table":
                    con.execute(f"drop table {tables[0]}")
                elif damage == "drop-column":
                    t = tables[0]
                    cols = [r[1] for r in con.execute(f"pragma table_info({t})")]
                    con.execute(f"alter table {t} drop column {cols[-1]}")
                else:  # the store's own version field (meta.schema_version), as a newer exo_gym would write
                    con.execute("update meta set value = '999' where key = 'schema_version'")
                con.commit()
                con.close()
            elif damage == "garble":
                db.write_bytes(os.urandom(db.stat().st_size))
            elif damage == "empty":
                db.write_bytes(b"")
            else:
                db.unlink()
                db.mkdir()
            before = _digest(db)
            for cmd in (["report", str(d)], SMALL_BENCH + ["--out", str(d)]):
                o = cli_outcome("store", f"{damage}: {' '.join(cmd[:2])}", base + cmd, env, timeout)
                if damage == "empty" and cmd[0] != "report" and o.category == "silent":  # exit 0
                    # a 0-byte file holds nothing (a process killed while SQLite created it): a new store
                    o = Outcome("store", o.label, "ok", f"an empty file is a new store ({o.detail})", o.code, o.seconds)
                elif _digest(db) != before:
                    o = Outcome("store", o.label, "data lost", f"the store changed ({o.category}: {o.detail})", o.code)
                tally.add(o)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run_worker_kill(tally: Tally, env: dict[str, str], timeout: float) -> None:
    if not _tracks(env):
        tally.skipped["worker"] = "no `exo-gym bench optimisers` (branch tracks has not landed)"
        return
    import psutil

    base = [sys.executable, "-c", f"import sys; from {cli_module()} import main; sys.exit(main(sys.argv[1:]))"]
    tmp = Path(tempfile.mkdtemp(prefix="probe-worker-"))
    argv = base + ["bench", "optimisers", "--agents", "random", "--strategies", "2-3", "--seeds", "2", "--budget", "4",
                   "--workers", "2", "--out", str(tmp / "o")]
    try:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                start_new_session=True)
        killed = None
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout and proc.poll() is None and killed is None:
            kids = psutil.Process(proc.pid).children(recursive=True)
            if len(kids) >= 2:
                time.sleep(2)
                kids[0].send_signal(signal.SIGKILL)
                killed = kids[0].pid
            time.sleep(0.2)
        try:
            out, err = proc.communicate(timeout=max(timeout, 900))
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            tally.add(Outcome("worker", "SIGKILL one of 2 workers", "hang", "the run did not finish"))
            return
        if killed is None:
            tally.add(Outcome("worker", "SIGKILL one of 2 workers", "silent", "no worker process seen to kill"))
        elif proc.returncode != 0 or "incomplete" in out + err:
            tally.add(Outcome("worker", "SIGKILL one of 2 workers", "data lost",
                              f"exit {proc.returncode}: {short((out + err)[-300:])}"))
        else:
            tally.add(Outcome("worker", "SIGKILL one of 2 workers", "ok", f"exit 0: {short(out[-200:])}"))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# -- the report ------------------------------------------------------------------------------------------

def report(tally: Tally, kinds: list[str], seconds: float) -> str:
    lines = ["# exo_gym hostile-user probe (issue 23)", "",
             f"`python tools/probe.py --only {' '.join(kinds)}`, {len(tally.outcomes)} cases in {seconds:.0f} s.", "",
             "| kind | tried | " + " | ".join(CATEGORIES) + " |", "|---|---:|" + "---:|" * len(CATEGORIES)]
    total = {c: 0 for c in CATEGORIES}
    for k in kinds:
        rows = [o for o in tally.outcomes if o.kind == k]
        if k in tally.skipped and not rows:
            lines.append(f"| {k} | skipped | " + " | ".join("" for _ in CATEGORIES) + " |")
            continue
        counts = {c: sum(o.category == c for o in rows) for c in CATEGORIES}
        for c in CATEGORIES:
            total[c] += counts[c]
        lines.append(f"| {k} | {len(rows)} | " + " | ".join(str(counts[c]) for c in CATEGORIES) + " |")
    lines.append(f"| **all** | {len(tally.outcomes)} | " + " | ".join(str(total[c]) for c in CATEGORIES) + " |")
    lines += ["", f"Bad columns ({', '.join(BAD)}): {sum(total[c] for c in BAD)} cases.", ""]
    if tally.skipped:
        lines += ["## Skipped", ""] + [f"- {k}: {why}" for k, why in tally.skipped.items()] + [""]
    bad = [o for o in tally.outcomes if o.category in BAD]
    lines += ["## Every case that is not a clear error (or handled)", ""]
    if not bad:
        lines.append("None.")
    for o in bad:
        lines.append(f"- **{o.kind} / {o.category}**: `{o.label}` — {o.detail}")
        if o.code and o.code != o.label:
            lines.append(f"  - input: `{short(o.code, 400)}`")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("/tmp/probe-report.md"), help="the report (Markdown)")
    ap.add_argument("--only", nargs="+", choices=KINDS, metavar="KIND", help=f"kinds to run, of {', '.join(KINDS)}")
    ap.add_argument("--timeout", type=float, default=120.0, help="time limit of one case [s] (default 120)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker()
    kinds = list(args.only or KINDS)
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    env.setdefault("EXO_GYM_SHARED", str(ROOT.parent / "shared"))
    tally = Tally()
    t0 = time.perf_counter()
    makers = {"env": env_cases, "tasks": tasks_cases, "trial": trial_cases, "agents": agents_cases}
    lib = [c for k in kinds if k in makers for c in makers[k]()]
    if lib:
        w = Worker(env)
        try:
            for case in lib:
                tally.add(w.run(case, args.timeout))
        finally:
            w.stop()
    runners = {"cli": run_cli, "cache": run_cache, "store": run_store, "worker": run_worker_kill}
    for k in kinds:
        if k in runners:
            runners[k](tally, env, args.timeout)
            if k in tally.skipped:
                print(f"[{k}] skipped: {tally.skipped[k]}", flush=True)
    text = report(tally, kinds, time.perf_counter() - t0)
    args.out.write_text(text)
    print(f"report: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
