"""The metabolic cost of a step (Faraji et al. 2018, adapted): each term by hand, the passive gait's figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_gym.gait import step_length
from exo_gym.metabolic import (
    ETA,
    _frame_offset,
    alexander_minetti,
    body_energies,
    collision_cost,
    ground_clearance_cost,
    leg_com_height,
    metabolic_cost,
    positive_increments,
    swing_body_cost,
    weight_support_cost,
)
from exo_gym.model import FLAT, TOE, BipedParams
from exo_gym.simulation import SimOptions, simulate_step

from .conftest import random_configuration


@pytest.fixture(scope="module")
def passive_step(gait):
    step = simulate_step(gait.state)
    assert step.ok
    return step


# -- terms on hand-computable inputs -----------------------------------------------------------------


def test_alexander_minetti_values():
    assert alexander_minetti(0.0) == pytest.approx(0.054)
    assert alexander_minetti(0.5) == pytest.approx((0.054 + 0.253 + 0.615) / (1 - 0.565 + 3.2 - 0.205))
    # clipped to the curve's range [0, 1]
    assert alexander_minetti(2.0) == pytest.approx(alexander_minetti(1.0))
    assert alexander_minetti(-0.3) == pytest.approx(0.054)


def test_positive_increments_and_swing_body_cost():
    assert positive_increments([0.0, 2.0, 1.0, 3.0]) == pytest.approx(4.0)
    assert positive_increments([3.0, 2.0, 1.0]) == 0.0
    # (1 + 3) J of positive work at eta = 0.25
    assert swing_body_cost([0.0, 1.0, 0.5], [2.0, 1.0, 4.0], eta=0.25) == pytest.approx(16.0)
    with pytest.raises(ValueError, match="energy must be finite"):
        positive_increments([0.0, np.nan])


def test_collision_cost():
    # 1/2 60 (1.0 * 0.2 / 0.8)^2 / 0.25
    assert collision_cost(60.0, 1.0, 0.2, 0.8, eta=0.25) == pytest.approx(7.5)
    assert collision_cost(60.0, 1.0, 0.0, 0.8) == 0.0
    with pytest.raises(ValueError, match="hip height"):
        collision_cost(60.0, 1.0, 0.2, 0.0)


def test_ground_clearance_cost():
    # 10 kg * 10 m/s^2 * (0.5 / 1.0) * 2 * 0.05 m / 0.25
    assert ground_clearance_cost(10.0, 10.0, 0.5, 1.0, 0.05, eta=0.25) == pytest.approx(20.0)
    assert ground_clearance_cost(10.0, 10.0, 0.5, 1.0, 0.0) == 0.0
    with pytest.raises(ValueError, match="lift"):
        ground_clearance_cost(10.0, 10.0, 0.5, 1.0, -0.01)


def test_weight_support_cost():
    t = np.linspace(0.0, 2.0, 11)
    ones = np.ones_like(t)
    # theta = pi/3 (sin(theta/2) = 1/2), beta = 0, still knee (Phi = 0.054): 0.4*50*10*0.5*0.054*16 W for 2 s
    e = weight_support_cost(t, 0 * ones, math.pi / 3 * ones, 0 * ones, thigh_length=0.4, mass=50.0, g=10.0)
    assert e == pytest.approx(0.4 * 50 * 10 * 0.5 * 0.054 * 16 * 2.0)
    # leg at 60 degrees to the vertical halves it; a hyperextended knee costs nothing
    e60 = weight_support_cost(t, math.pi / 3 * ones, math.pi / 3 * ones, 0 * ones, 0.4, 50.0, 10.0)
    assert e60 == pytest.approx(e / 2)
    assert weight_support_cost(t, 0 * ones, -0.2 * ones, 0 * ones, 0.4, 50.0, 10.0) == 0.0
    # a moving knee: v = 8 / 16 = 0.5; the rate's sign does not matter
    e_mov = weight_support_cost(t, 0 * ones, math.pi / 3 * ones, -8.0 * ones, 0.4, 50.0, 10.0)
    assert e_mov == pytest.approx(e * float(alexander_minetti(0.5)) / 0.054)
    with pytest.raises(ValueError, match="one shape"):
        weight_support_cost(t, ones[:3], ones, ones, 0.4, 50.0, 10.0)


def test_leg_com_height_by_hand():
    p = BipedParams(foot_mass=1.0, shank_mass=2.0, thigh_mass=3.0, la=0.1, ls=0.4, lt=0.4)
    # (1*0.05 + 2*0.3 + 3*0.7) / 6
    assert leg_com_height(p) == pytest.approx((0.05 + 0.6 + 2.1) / 6)


def test_body_energies_sum_to_the_model_energy(biped, rng):
    p = biped.params
    q = np.array([random_configuration(rng) for _ in range(5)])
    dq = rng.normal(size=(5, 8))
    e = body_energies(q, dq, p)
    assert e.shape == (5, 7)
    np.testing.assert_allclose(e.sum(axis=1), [biped.energy(a, b) for a, b in zip(q, dq)], rtol=1e-10, atol=1e-10)
    with pytest.raises(ValueError, match=r"\(n, 8\)"):
        body_energies(q[:, :6], dq[:, :6], p)


# -- the simulated step ------------------------------------------------------------------------------


def test_step_energy_has_no_jump_when_the_origin_moves_to_the_toe(passive_step):
    p = BipedParams()
    rec = passive_step.record
    phases = passive_step.phases
    e = body_energies(rec[:, 2:10], rec[:, 10:18], p, _frame_offset(phases, p)).sum(axis=1)
    i = int(np.flatnonzero((phases[:-1] == FLAT) & (phases[1:] == TOE))[0])
    # flat -> toe has no velocity jump; without the offset V would jump by m g lf sin(slope) ~ 11 J
    assert abs(e[i + 1] - e[i]) < 0.05
    assert p.total_mass * p.g * p.lf * math.sin(p.slope) > 10.0


def test_passive_gait_metabolic_cost_is_plausible(passive_step, gait):
    p = BipedParams()
    c = metabolic_cost(passive_step, p)
    for name in ("e_3lp", "e_cr", "e_gc", "e_ws"):
        assert getattr(c, name) > 0.0, name
    assert c.total == pytest.approx(c.e_3lp + c.e_cr + c.e_gc + c.e_ws)
    assert c.e_3lp == pytest.approx((c.swing_work + c.body_work) / ETA)
    assert c.step_length == pytest.approx(step_length(passive_step, p))
    assert c.step_length == pytest.approx(gait.step_length, rel=1e-4)
    assert c.per_kg_m == pytest.approx(c.total / (p.total_mass * c.step_length))
    assert c.cost_of_transport == pytest.approx(c.per_kg_m / p.g)
    # walking's cost of transport is of order 0.1-0.5 (humans ~0.3-0.5 gross at slow speeds); ours is
    # 0.53, at the top of that range because E_GC (mechanical, so divided by eta) is large for a slow
    # gait with a high foot lift; the swing foot lifts by centimetres, not decimetres.
    # Pinned from this step at the default rtol 1e-6 (CoT 0.5322000, lift 0.0560482 m); at rtol 1e-10 they
    # are 0.5322064 and 0.0560483 m, so the integrator's error is ~6e-6 and ~2e-7 m: the tolerances are
    # about three times that
    assert c.cost_of_transport == pytest.approx(0.53220, abs=2e-5)
    assert c.peak_lift == pytest.approx(0.0560482, abs=1e-6)
    assert set(c.as_dict()) >= {"e_3lp", "e_cr", "e_gc", "e_ws", "total", "per_kg_m", "cost_of_transport"}


def test_failed_step_or_missing_record_is_a_clear_error(gait):
    failed = simulate_step(gait.state, options=SimOptions(t_max=0.05))
    assert not failed.ok
    with pytest.raises(ValueError, match="failed: no heel strike"):
        metabolic_cost(failed)
    unrecorded = simulate_step(gait.state, options=SimOptions(record=False))
    assert unrecorded.ok
    with pytest.raises(ValueError, match="record=True"):
        metabolic_cost(unrecorded)
    with pytest.raises(ValueError, match="StepResult"):
        metabolic_cost(gait.state)
