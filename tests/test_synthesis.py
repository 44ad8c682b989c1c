"""Controller synthesis (exo_gym.synthesis) and the shipped task data (exo_gym/data/tasks.json)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from exo_gym.biped import Biped
from exo_gym.errors import ArgumentError, ArgumentTypeError
from exo_gym.gait import MODEL_VERSION, step_length
from exo_gym.limit_cycle import PRECISE
from exo_gym.model import FLAT, HEEL, TOE, BipedParams, HumanGains
from exo_gym.simulation import SimOptions, simulate_step, state_to_reduced
from exo_gym.synthesis import (
    Free,
    Homotopy,
    SynthesisError,
    continuation,
    gain_indices,
    per_phase_pack,
    setpoint_indices,
    solve,
    stabilise,
    start_solution,
)
from exo_gym.tasks_build import COMMAND, DEFAULT_OUT, KINDS


@pytest.fixture(scope="module")
def start():
    return start_solution()


@pytest.fixture(scope="module")
def shipped() -> dict:
    assert DEFAULT_OUT.is_file(), f"shipped task data missing: {DEFAULT_OUT} (run exo-gym tasks build)"
    return json.loads(DEFAULT_OUT.read_text())


def _task_model(task: dict) -> tuple[BipedParams, HumanGains, np.ndarray]:
    params = BipedParams(**task["body"], slope=task["slope"])
    gains = HumanGains(**{k: np.array(v) for k, v in task["gains"].items()})
    return params, gains, np.array(task["state"])


def test_newton_converges_from_perturbed_setpoints(start):
    """Set-points and state pushed off the gait: min-norm Newton finds a stable fixed point again."""
    rng = np.random.default_rng(0)
    pack = per_phase_pack(start.gains)
    pack[:, 10:] += rng.normal(scale=0.01, size=(3, 5))
    perturbed = HumanGains(kp=pack[:, :5], kd=pack[:, 5:10], setpoint=pack[:, 10:])
    guess = start.state.copy()
    guess[2:8] += rng.normal(scale=0.005, size=6)
    # without freedom in the controller the perturbed set-points do not give today's cycle
    assert np.max(np.abs(simulate_step(start.state, start.params, perturbed, options=PRECISE).state_post - start.state)) > 1e-4
    sol, _ = solve(guess, start.params, perturbed, Free())
    assert sol.residual < 1e-8
    assert sol.stable and sol.max_abs_eig < 1.0
    # independently, at the precise options, the returned state is a fixed point of the returned controller
    post = simulate_step(sol.state, sol.params, sol.gains, options=PRECISE).state_post
    assert np.max(np.abs(state_to_reduced(post) - state_to_reduced(sol.state))) < 1e-8
    # the minimum-norm step moves the set-points by no more than the perturbation put in
    moved = np.linalg.norm(np.asarray(sol.gains.setpoint) - pack[:, 10:])
    assert 0 < moved < np.linalg.norm(pack[:, 10:] - per_phase_pack(start.gains)[:, 10:]) * 3


def test_speed_target_is_met(start):
    target = 1.025 * start.speed
    sol, _ = solve(start.state, start.params, start.gains, Free(), target_speed=target)
    res = simulate_step(sol.state, sol.params, sol.gains, options=PRECISE)
    assert res.ok
    speed = step_length(res, sol.params) / res.duration
    assert speed == pytest.approx(target, rel=1e-7)
    assert abs(start.speed - target) > 0.01  # the target was a real change
    assert sol.stable


def test_one_continuation_step_in_slope(start):
    base = per_phase_pack(start.gains)
    path = Homotopy(lambda lam: (start.params.replace(slope=0.095 - 0.01 * lam), base, None))
    sol = continuation(start, path, step=0.5)
    assert sol.params.slope == pytest.approx(0.085)
    assert sol.residual < 1e-8 and sol.stable
    change = np.max(np.abs(np.asarray(sol.gains.setpoint) - base[:, 10:]))
    assert 0 < change < 0.05  # small change from the nominal controller
    assert np.array_equal(np.asarray(sol.gains.kp), base[:, :5])  # gains untouched: only set-points are free


def test_energy_balance_on_level_ground(shipped):
    """Level ground, one converged step: the set-point springs' net work = impact + damping losses."""
    task = next(t for t in shipped["tasks"] if t["name"] == "slope+0.000")
    params, gains, x = _task_model(task)
    assert params.slope == 0.0
    biped = Biped(params)
    r = simulate_step(x, params, gains, options=SimOptions(rtol=PRECISE.rtol, atol=PRECISE.atol, record=True))
    assert r.ok
    t, ph, X, tau = r.times, r.phases, r.states, r.tau_h
    kp, kd, sp = (np.asarray(getattr(gains, n)) for n in ("kp", "kd", "setpoint"))
    E = np.array([biped.energy(s[:8], s[8:]) for s in X])
    w_spring = w_damp = 0.0
    for p in (HEEL, FLAT, TOE):
        m = ph == p
        assert m.sum() > 20
        th, dth = X[m, 3:8], X[m, 11:16]
        spring = np.sum(-kp[p] * (th - sp[p]) * dth, axis=1)
        damp = np.sum(-kd[p] * dth * dth, axis=1)
        assert np.allclose(spring + damp, np.sum(tau[m] * dth, axis=1), atol=1e-6)  # the record's tau_h is the PD
        ws, wd = np.trapezoid(spring, t[m]), np.trapezoid(damp, t[m])
        # work-energy theorem within the phase: the constraint forces do no work, gravity is in E
        assert E[m][-1] - E[m][0] == pytest.approx(ws + wd, rel=2e-3, abs=1e-4)
        w_spring, w_damp = w_spring + ws, w_damp + wd
    flat_loss = E[ph == HEEL][-1] - E[ph == FLAT][0]
    heel_loss = biped.energy(r.state_pre[:8], r.state_pre[8:]) - biped.energy(r.state_post[:8], r.state_post[8:])
    assert flat_loss > 0 and heel_loss > 0 and w_damp < 0
    assert w_spring > 0  # on level ground the human must put energy in
    assert w_spring == pytest.approx(flat_loss + heel_loss - w_damp, rel=5e-3)


def test_bad_input_is_a_clear_error(start):
    with pytest.raises(ValueError, match="target_speed"):
        solve(start.state, start.params, start.gains, target_speed=-1.0)
    with pytest.raises(ValueError, match="Free.indices"):
        Free((0, 45))
    with pytest.raises(ValueError, match="kind"):
        gain_indices((0,), "ki")
    with pytest.raises(ValueError, match="groups"):
        stabilise(start, [])
    assert len(setpoint_indices()) == 15


def test_a_fall_is_a_synthesis_error(start):
    """A guess far from any gait is reported as SynthesisError with a reason, not a crash."""
    bad = start.state.copy()
    bad[10:16] *= -3.0
    with pytest.raises(SynthesisError, match="fall|fell|converge"):
        solve(bad, start.params, start.gains)


def test_shipped_file_schema(shipped):
    assert shipped["version"] == 1 and shipped["model_version"] == MODEL_VERSION
    assert shipped["command"] in (COMMAND, "python -m exo_gym.tasks_build")  # the shipped file predates the rename
    names = [t["name"] for t in shipped["tasks"]] + [f["name"] for f in shipped["failed"]]
    assert len(names) == len(set(names))
    fields = {f for f in BipedParams.__dataclass_fields__ if f != "slope"}
    for t in shipped["tasks"]:
        assert t["kind"] in KINDS and set(t["body"]) == fields
        assert np.shape(t["gains"]["kp"]) == np.shape(t["gains"]["setpoint"]) == (3, 5)
        assert len(t["state"]) == 16
        assert t["max_abs_eig"] < 1.0
        assert t["speed"] == pytest.approx(t["step_length"] / t["period"])
        assert {"sex", "height", "mass", "weak_joint", "weak_factor", "speed_factor", "setpoint_change"} <= set(t["meta"])
    for f in shipped["failed"]:
        assert f["kind"] in KINDS and f["reason"]


def _sample(shipped: dict) -> list[dict]:
    out = []
    for kind in KINDS:
        of_kind = [t for t in shipped["tasks"] if t["kind"] == kind]
        out += [of_kind[0], of_kind[-1]] if len(of_kind) > 1 else of_kind
    return out


def test_shipped_tasks_walk_stably(shipped):
    """A sample per kind: re-simulated from the shipped state, the step maps back onto it."""
    sample = _sample(shipped)
    assert {t["kind"] for t in sample} >= {"paper", "slopes"}
    for task in sample:
        params, gains, x = _task_model(task)
        r = simulate_step(x, params, gains, options=PRECISE)
        assert r.ok, (task["name"], r.reason)
        assert np.max(np.abs(state_to_reduced(r.state_post) - state_to_reduced(x))) < 1e-8, task["name"]
        assert r.duration == pytest.approx(task["period"], rel=1e-8)


def test_shipped_targets(shipped):
    """The issue's targets: slopes from <= -0.05 to >= 0.15 rad, speeds +-20 %, >= 60 tasks."""
    tasks = shipped["tasks"]
    slopes = [t["slope"] for t in tasks if t["kind"] == "slopes"]
    assert min(slopes) <= -0.05 and max(slopes) >= 0.15
    paper = next(t for t in tasks if t["name"] == "paper")
    assert paper["slope"] == 0.095 and paper["meta"]["setpoint_change"] < 1e-12
    for t in tasks:
        if t["kind"] == "speeds":
            base = next(s for s in tasks if s["slope"] == t["slope"] and s["kind"] in ("slopes", "paper"))
            assert t["speed"] == pytest.approx(base["speed"] * t["meta"]["speed_factor"], rel=1e-6)


def test_shipped_counts(shipped):
    """At least 60 walking tasks and 20 subjects, every kind present; failures are listed, not dropped."""
    kinds = [t["kind"] for t in shipped["tasks"]]
    assert len(kinds) >= 60
    assert kinds.count("subjects") >= 20
    assert set(kinds) == set(KINDS)


def test_build_rejects_bad_arguments():
    from agents.cli import main
    from exo_gym.tasks_build import build

    with pytest.raises(ValueError, match="kinds"):
        build(("hills",), progress=False)
    # refused before a process starts, naming the argument (the word every command uses for processes)
    with pytest.raises(ArgumentError, match="workers must be an integer >= 1, got 0"):
        build(("paper",), workers=0, progress=False)
    with pytest.raises(ArgumentTypeError, match="workers must be an integer"):
        build(("paper",), workers=2.0, progress=False)
    assert main(["tasks", "build", "--workers", "0"]) == 2
    assert main(["tasks", "build", "--jobs", "2"]) == 2  # the old flag is gone, not aliased  (vocabulary: retired)
    assert main(["tasks", "build", "--only", "hills"]) == 2
