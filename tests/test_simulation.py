"""The hybrid step: event sequence, energy within phases, integrator accuracy, failures, bad input."""

import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exo_gym.kernels.layout import N_Y
from exo_gym.kernels.rhs import make_workspace, rhs_into
from exo_gym.model import FLAT, HEEL, TOE, BipedParams, HumanGains
from exo_gym.simulation import RECORD_COLUMNS, SimOptions, simulate_step, walk

PRECISE = SimOptions(rtol=1e-10, atol=1e-11)


def test_step_has_the_three_phases_in_order(gait):
    r = simulate_step(gait.state)
    assert r.ok and r.reason == "ok"
    assert r.record.shape[1] == len(RECORD_COLUMNS)
    assert np.all(np.diff(r.times) >= 0)
    assert list(dict.fromkeys(r.phases.tolist())) == [HEEL, FLAT, TOE]
    t0, tf, tt, ts = r.phase_times
    assert 0 == t0 < tf < tt < ts == r.duration
    # flat phase: phi at the slope; toe phase: stance toe pinned at the origin
    flat = r.states[r.phases == FLAT]
    assert np.allclose(flat[:, 2], BipedParams().slope)
    toe = r.states[r.phases == TOE]
    lf = BipedParams().lf
    assert np.allclose(toe[:, 0], lf * np.cos(toe[:, 2])) and np.allclose(toe[:, 1], lf * np.sin(toe[:, 2]))
    # heel strike happens ahead of the toe (walking toward -x)
    assert len(r.events) == 4


def test_cop_reaches_toe_at_end_of_flat_phase(gait, biped):
    r = simulate_step(gait.state, options=PRECISE)
    lam = r.record[:, RECORD_COLUMNS.index("lambda_x") :]
    flat = r.phases == FLAT
    last = np.where(flat)[0][-1]
    cop = lam[flat, 2] / -lam[flat, 1]
    assert cop[-1] == pytest.approx(biped.params.lf, abs=1e-8)
    assert np.all(cop[:-1] < biped.params.lf + 1e-9)
    assert lam[last, 1] < 0  # ground still pushes up


def test_energy_conserved_within_each_phase_without_damping(gait, biped):
    """Kd = 0: T + V + 1/2 sum Kp (theta - theta_bar)^2 is constant inside every phase."""
    gains = HumanGains(kd=np.zeros(5))
    r = simulate_step(gait.state, gains=gains, options=PRECISE)
    # (without damping the step ends early, but every phase is reached)
    assert set(r.phases.tolist()) == {HEEL, FLAT, TOE}
    kp, sp = gains.kp[0], gains.setpoint[0]
    E = np.array(
        [biped.energy(x[:8], x[8:]) + 0.5 * np.sum(kp * (x[3:8] - sp) ** 2) for x in r.states]
    )
    for ph in (HEEL, FLAT, TOE):
        e = E[r.phases == ph]
        assert len(e) > 5
        assert np.ptp(e) / np.abs(e).max() < 1e-7, (ph, np.ptp(e))
    # and the impacts dissipate: energy drops between phases
    assert E[r.phases == FLAT][0] < E[r.phases == HEEL][-1]


def test_no_torque_heel_phase_conserves_energy(gait, biped):
    gains = HumanGains(kp=np.zeros(5), kd=np.zeros(5))
    opts = SimOptions(rtol=1e-10, atol=1e-11, hip_min=0.0, knee_max=100.0, t_max=0.3)
    r = simulate_step(gait.state, gains=gains, options=opts)
    heel = r.phases == HEEL
    assert heel.sum() > 20
    E = np.array([biped.energy(x[:8], x[8:]) for x in r.states[heel]])
    assert np.ptp(E) / np.abs(E).max() < 1e-7


def test_compiled_integrator_matches_scipy_on_heel_phase(gait, biped):
    """Event time and state at the end of the heel phase agree with scipy's DOP853 at tight tolerance."""
    p, g = biped.packed, HumanGains().pack()
    ws = make_workspace()
    buf = (np.empty(N_Y), np.empty(3), np.empty(5), np.empty(5))

    def f(_, y12):
        y = np.zeros(N_Y)
        y[:12] = y12
        rhs_into(y, HEEL, p, g, 0, np.zeros((3, 1)), np.inf, buf[0], buf[1], buf[2], buf[3], ws)
        return buf[0][:12].copy()

    def event(_, y12):
        return y12[0] - biped.params.slope

    event.terminal = True
    event.direction = 1
    y0 = np.concatenate([gait.state[2:8], gait.state[10:16]])
    sol = solve_ivp(f, (0, 1), y0, method="DOP853", rtol=1e-12, atol=1e-12, events=event)
    t_ref = sol.t_events[0][0]
    y_ref = sol.y_events[0][0]
    r = simulate_step(gait.state, options=PRECISE)
    assert r.phase_times[1] == pytest.approx(t_ref, abs=1e-8)
    heel_end = r.states[r.phases == HEEL][-1]
    assert np.allclose(heel_end[[2, 3, 4, 5, 6, 7]], y_ref[:6], atol=1e-7)
    assert np.allclose(heel_end[[10, 11, 12, 13, 14, 15]], y_ref[6:], atol=1e-6)


def test_the_integrators_tableau_is_scipys_rk45_bit_for_bit():
    """The Dormand-Prince coefficients and the dense-output matrix, written as fractions in the kernel (so that
    importing exo_gym does not import scipy.integrate), are scipy's RK45 ones exactly."""
    from scipy.integrate import RK45

    from exo_gym.kernels.integrator import N_STAGES, RK_AB, RK_E, RK_P

    assert np.array_equal(RK_AB[:N_STAGES, :5], RK45.A) and np.array_equal(RK_AB[N_STAGES], RK45.B)
    assert not RK_AB[:N_STAGES, 5].any()
    assert np.array_equal(RK_E, RK45.E) and np.array_equal(RK_P, RK45.P)
    assert RK45.order == 5 and N_STAGES == RK45.n_stages


@pytest.mark.slow
def test_importing_exo_gym_does_not_import_scipy_integrate():
    import subprocess
    import sys

    code = "import sys, exo_gym, gymnasium as gym; gym.make('exo_gym/EnergyShaping-v0'); print('scipy.integrate' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert out.stdout.strip() == "False", out.stderr


def test_cost_integral_matches_record_quadrature(gait):
    r = simulate_step(gait.state, options=PRECISE)
    t = r.times
    trap = np.trapezoid(r.tau_h**2, t, axis=0)
    assert np.allclose(r.tau_h_sq, trap, rtol=2e-3)


def test_tolerance_convergence(gait):
    coarse = simulate_step(gait.state)
    fine = simulate_step(gait.state, options=PRECISE)
    assert coarse.duration == pytest.approx(fine.duration, abs=1e-6)
    assert np.allclose(coarse.state_post, fine.state_post, atol=1e-5)
    assert coarse.n_evals < fine.n_evals


def test_walk_converges_to_fixed_point(gait):
    start = gait.state.copy()
    start[10:] *= 1.03  # perturb the velocities
    w = walk(start, 15)
    assert w.ok and w.n_completed == 15
    assert np.max(np.abs(w.final_state - gait.state)) < 1e-3


def test_zero_exoskeleton_callable_equals_passive(gait):
    calls = []

    def zero(q, dq, phase):
        calls.append(phase)
        return np.zeros(5)

    a = simulate_step(gait.state, options=SimOptions(rtol=1e-7, atol=1e-8))
    b = simulate_step(gait.state, exo=zero, options=SimOptions(rtol=1e-7, atol=1e-8))
    assert set(calls) == {"heel", "flat", "toe"}
    assert np.array_equal(a.state_post, b.state_post)
    assert np.all(b.u == 0)


def test_exoskeleton_torque_acts_and_saturates(gait):
    push = lambda q, dq, phase: np.array([0.0, 0.0, 80.0, 0.0, 0.0])
    r = simulate_step(gait.state, exo=push, options=SimOptions(u_max=50.0))
    assert r.u_abs_max[2] == pytest.approx(50.0)
    assert r.saturated_time == pytest.approx(r.duration, rel=1e-6)
    assert r.u_sq[2] == pytest.approx(50.0**2 * r.duration, rel=1e-6)
    # the torque acts: the passive step walks, the pushed one leaves its trajectory and fails
    passive = simulate_step(gait.state)
    assert passive.ok and not r.ok and r.reason == "swing heel came up through the ground"
    t = r.times[-1]
    at_t = np.array([np.interp(t, passive.times, col) for col in passive.states.T])
    assert np.max(np.abs(r.states[-1] - at_t)) > 0.1


def test_exoskeleton_callable_errors_are_clear(gait):
    with pytest.raises(ValueError, match="5 finite values"):
        simulate_step(gait.state, exo=lambda q, dq, ph: np.zeros(3))
    with pytest.raises(ValueError, match="callable"):
        simulate_step(gait.state, exo=np.zeros(5))


@pytest.mark.parametrize(
    "change,reason",
    [
        (lambda x: x.__setitem__(slice(10, 16), x[10:16] * 3.0), "stepped backward: heel strike behind the stance toe"),
        (lambda x: x.__setitem__(10, 0.0), "fell: hip below the minimum height"),
        (lambda x: x.__setitem__(4, -1.4), "fell: hip below the minimum height"),
    ],
)
def test_falls_are_results_with_reason_and_bounded_time(gait, change, reason):
    x = gait.state.copy()
    change(x)
    t0 = time.perf_counter()
    w = walk(x, 10)
    elapsed = time.perf_counter() - t0
    assert elapsed < 5.0
    # each perturbation fails in the first step; the walk stops there with the step's reason
    assert not w.ok and w.reason == reason and w.n_completed == 0 and len(w.steps) == 1
    assert np.all(np.isnan(w.steps[-1].state_post))


def test_no_human_torque_is_a_fall(gait):
    r = simulate_step(gait.state, gains=HumanGains(kp=np.zeros(5), kd=np.zeros(5)))
    assert not r.ok
    assert r.reason == "fell: stance knee folded beyond the limit"  # nothing holds the stance knee


def test_timeout_reason(gait):
    r = simulate_step(gait.state, options=SimOptions(t_max=0.1))
    assert not r.ok and r.reason == "no heel strike within the time bound"
    assert r.duration == pytest.approx(0.1, abs=1e-9)


@pytest.mark.parametrize(
    "state,match",
    [
        (np.zeros(15), "shape"),
        (np.full(16, np.nan), "finite"),
        (np.r_[0.1, np.zeros(15)], "origin"),
    ],
)
def test_bad_state_raises_value_error(state, match):
    with pytest.raises(ValueError, match=match):
        simulate_step(state)


def test_wrong_argument_types_raise(gait):
    with pytest.raises(ValueError, match="params must be a BipedParams"):
        simulate_step(gait.state, params={"slope": 0.1})
    with pytest.raises(ValueError, match="options must be a SimOptions"):
        simulate_step(gait.state, options={"rtol": 1e-6})


def test_bad_options_raise():
    with pytest.raises(ValueError, match="rtol"):
        SimOptions(rtol=-1)
    with pytest.raises(ValueError, match="n_steps"):
        walk(np.zeros(16), 0)
