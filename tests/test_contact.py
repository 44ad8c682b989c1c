"""Constraints, multipliers and impact maps."""

import numpy as np
import pytest

from exo_gym.contact import embed
from exo_gym.model import FLAT, HEEL, TOE

from .conftest import random_configuration


def heel_strike_configuration(gait, biped):
    """The pre-impact configuration and velocity of the nominal gait (toe-phase coordinates)."""
    from exo_gym.simulation import simulate_step

    r = simulate_step(gait.state)
    return r.state_pre[:8], r.state_pre[8:]


@pytest.mark.parametrize("phase", ["heel", "flat", "toe"])
def test_constraint_jacobian_is_gradient_of_constraint(biped, rng, phase):
    q = random_configuration(rng)
    A = biped.constraint_jacobian(q, phase)
    eps = 1e-6
    fd = np.column_stack([(biped.constraint(q + eps * e, phase) - biped.constraint(q - eps * e, phase)) / (2 * eps) for e in np.eye(8)])
    assert np.allclose(A, fd, atol=1e-8)


@pytest.mark.parametrize("phase", [HEEL, FLAT, TOE])
def test_embedding_satisfies_constraint_and_velocity_constraint(biped, rng, phase):
    z = rng.uniform(-0.8, 0.8, size=6)
    dz = rng.normal(size=6)
    q, dq = embed(z, dz, phase, biped.packed)
    assert np.allclose(biped.constraint(q, phase), 0, atol=1e-14)
    assert np.allclose(biped.constraint_jacobian(q, phase) @ dq, 0, atol=1e-14)


@pytest.mark.parametrize("phase", ["heel", "flat", "toe"])
def test_multipliers_keep_the_contact(biped, rng, phase):
    """With lambda of (2)-(3) the acceleration satisfies A q'' + A' dq = 0 (the contact holds)."""
    ph = ["heel", "flat", "toe"].index(phase)
    q, dq = embed(rng.uniform(-0.5, 0.5, size=6), rng.normal(size=6), ph, biped.packed)
    tau = np.concatenate([[0, 0, 0], rng.normal(scale=20, size=5)])
    qdd = biped.forward_dynamics(q, dq, tau, phase)
    A = biped.constraint_jacobian(q, phase)
    eps = 1e-6
    # A' dq by differentiating A along dq
    Adot_dq = (biped.constraint_jacobian(q + eps * dq, phase) - biped.constraint_jacobian(q - eps * dq, phase)) / (2 * eps) @ dq
    assert np.allclose(A @ qdd + Adot_dq, 0, atol=1e-8)
    lam = biped.constraint_forces(q, dq, tau, phase)
    assert lam.shape == (3 if phase == "flat" else 2,)
    # the ground carries the weight when standing still: lambda_y ~ -m g
    q0, dq0 = embed(np.array([0.0, 0, 0, 0, 0, 0]), np.zeros(6), ph, biped.packed)
    lam0 = biped.constraint_forces(q0, dq0, np.zeros(8), phase)
    if phase != "toe":
        assert lam0[1] < 0


def test_foot_flat_impact_enforces_constraint_and_dissipates(biped, rng):
    for _ in range(5):
        q, dq = embed(rng.uniform(-0.5, 0.5, size=6), rng.normal(size=6), HEEL, biped.packed)
        q[2] = biped.params.slope
        dq_plus = biped.foot_flat_impact(q, dq)
        assert np.allclose(biped.constraint_jacobian(q, "flat") @ dq_plus, 0, atol=1e-12)
        assert biped.kinetic_energy(q, dq_plus) <= biped.kinetic_energy(q, dq) + 1e-12
        # generalised momentum conservation in the unconstrained joint directions
        M = biped.mass_matrix(q)
        assert np.allclose((M @ (dq_plus - dq))[3:], 0, atol=1e-10)


def test_heel_strike_impact_sticks_heel_and_dissipates(biped, gait):
    q, dq = heel_strike_configuration(gait, biped)
    dq_plus, impulse = biped.heel_strike_impact(q, dq)
    assert np.allclose(biped.swing_heel_jacobian(q) @ dq_plus, 0, atol=1e-12)
    assert biped.kinetic_energy(q, dq_plus) < biped.kinetic_energy(q, dq)
    assert impulse[1] > 0  # the ground pushes the heel up
    # after relabelling, the new stance heel is at rest at the origin
    qn, dqn = biped.relabel(q, dq_plus)
    assert np.allclose(qn[:2], 0) and np.allclose(dqn[:2], 0)
    # the relabelled configuration puts the same points in the same places (legs swapped)
    old = biped.points(q)
    new = biped.points(qn)
    shift = old["swing_heel"]
    assert np.allclose(new["hip"] + shift, old["hip"], atol=1e-12)
    assert np.allclose(new["swing_ankle"] + shift, old["ankle"], atol=1e-12)
    assert np.allclose(new["ankle"] + shift, old["swing_ankle"], atol=1e-12)


def test_relabel_twice_is_identity(biped, rng):
    q = random_configuration(rng)
    q[:2] = 0
    dq = rng.normal(size=8)
    dq[:2] = 0
    q2, dq2 = biped.relabel(*biped.relabel(q, dq))
    assert np.allclose(q2, q, atol=1e-15) and np.allclose(dq2, dq, atol=1e-15)


def test_bad_phase_and_shapes_raise(biped):
    with pytest.raises(ValueError, match="phase"):
        biped.constraint(np.zeros(8), "swing")
    with pytest.raises(ValueError, match="shape"):
        biped.mass_matrix(np.zeros(7))
    with pytest.raises(ValueError, match="finite"):
        biped.gravity(np.full(8, np.nan))
