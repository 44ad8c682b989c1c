"""M, C, N against physics: independent kinematics, finite differences, skew-symmetry, energy."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exo_gym.biped import Biped
from exo_gym.model import BipedParams

from .conftest import random_configuration


def u(a):
    return np.array([-np.sin(a), np.cos(a)])


def independent_bodies(q, p: BipedParams):
    """COM positions and absolute angles of the seven bodies, straight from MODEL.md's point formulas."""
    px, py, phi, ta, tk, th, tsk, tsa = q
    heel = np.array([px, py])
    a = np.cumsum([phi, ta, tk, th, tsk, tsa])
    ankle = heel + p.la * u(a[0])
    knee = ankle + p.ls * u(a[1])
    hip = knee + p.lt * u(a[2])
    sknee = hip - p.lt * u(a[3])
    sankle = sknee - p.ls * u(a[4])
    sheel = sankle - p.la * u(a[5])
    return [
        (p.foot_mass, p.foot_inertia, a[0], (heel + ankle) / 2),
        (p.shank_mass, p.shank_inertia, a[1], (ankle + knee) / 2),
        (p.thigh_mass, p.thigh_inertia, a[2], (knee + hip) / 2),
        (p.hip_mass, 0.0, a[2], hip),
        (p.thigh_mass, p.thigh_inertia, a[3], (hip + sknee) / 2),
        (p.shank_mass, p.shank_inertia, a[4], (sknee + sankle) / 2),
        (p.foot_mass, p.foot_inertia, a[5], (sankle + sheel) / 2),
    ]


def independent_energy(q, dq, p, eps=1e-6):
    """T from central differences of the body positions along dq, and V = sum m g y."""
    plus = independent_bodies(q + eps * dq, p)
    minus = independent_bodies(q - eps * dq, p)
    T = 0.0
    for (m, inertia, ap, rp), (_, _, am, rm) in zip(plus, minus):
        v = (rp - rm) / (2 * eps)
        w = (ap - am) / (2 * eps)
        T += 0.5 * m * v @ v + 0.5 * inertia * w * w
    V = sum(m * p.g * r[1] for m, _, _, r in independent_bodies(q, p))
    return T, V


@pytest.mark.parametrize("params", [BipedParams(), BipedParams(foot_inertia=0.01, hip_mass=20.0).scaled(1.3, 0.9)])
def test_mass_matrix_and_potential_match_independent_kinematics(params, rng):
    b = Biped(params)
    for _ in range(10):
        q = random_configuration(rng)
        dq = rng.normal(size=8)
        T, V = independent_energy(q, dq, params)
        assert b.kinetic_energy(q, dq) == pytest.approx(T, rel=1e-8)
        # V is defined up to a constant; compare differences between configurations
        q2 = random_configuration(rng)
        _, V2 = independent_energy(q2, dq, params)
        assert b.potential_energy(q2) - b.potential_energy(q) == pytest.approx(V2 - V, rel=1e-9, abs=1e-9)


def test_mass_matrix_symmetric_positive_definite(biped, rng):
    for _ in range(20):
        M = biped.mass_matrix(random_configuration(rng))
        assert np.allclose(M, M.T, atol=1e-13)
        assert np.linalg.eigvalsh(M).min() > 0


def test_mass_matrix_derivative_matches_finite_differences(biped, rng):
    q = random_configuration(rng)
    dM = biped.mass_matrix_derivative(q)
    eps = 1e-6
    for k in range(8):
        e = np.zeros(8)
        e[k] = eps
        fd = (biped.mass_matrix(q + e) - biped.mass_matrix(q - e)) / (2 * eps)
        assert np.allclose(dM[k], fd, atol=1e-7)


def test_mdot_minus_2c_is_skew_symmetric(biped, rng):
    for _ in range(10):
        q = random_configuration(rng)
        dq = rng.normal(scale=3.0, size=8)
        eps = 1e-6
        Mdot = (biped.mass_matrix(q + eps * dq) - biped.mass_matrix(q - eps * dq)) / (2 * eps)
        S = Mdot - 2 * biped.coriolis(q, dq)
        assert np.abs(S + S.T).max() < 1e-6 * max(1.0, np.abs(Mdot).max())
        # and not trivially: C itself is not skew
        assert np.abs(biped.coriolis(q, dq)).max() > 1e-3


def test_coriolis_matrix_and_fast_vector_agree(biped, rng):
    for _ in range(10):
        q = random_configuration(rng)
        dq = rng.normal(size=8)
        assert np.allclose(biped.coriolis(q, dq) @ dq, biped.coriolis_vector(q, dq), atol=1e-10)


def test_gravity_is_gradient_of_potential(biped, rng):
    for _ in range(5):
        q = random_configuration(rng)
        eps = 1e-6
        fd = np.array(
            [(biped.potential_energy(q + eps * e) - biped.potential_energy(q - eps * e)) / (2 * eps) for e in np.eye(8)]
        )
        assert np.allclose(biped.gravity(q), fd, atol=1e-6)


def test_points_match_model_card_formulas(biped, rng):
    p = biped.params
    q = random_configuration(rng)
    pts = biped.points(q)
    a = np.cumsum(q[2:])
    assert np.allclose(pts["ankle"], q[:2] + p.la * u(a[0]))
    assert np.allclose(pts["toe"], q[:2] - p.lf * np.array([np.cos(q[2]), np.sin(q[2])]))
    bodies = independent_bodies(q, p)
    com = sum(m * r for m, _, _, r in bodies) / p.total_mass
    assert np.allclose(pts["com"], com)
    assert np.allclose(pts["swing_heel"], pts["swing_ankle"] - p.la * u(a[5]))


def test_swing_heel_jacobian_matches_finite_differences(biped, rng):
    q = random_configuration(rng)
    J = biped.swing_heel_jacobian(q)
    eps = 1e-6
    fd = np.column_stack(
        [(biped.points(q + eps * e)["swing_heel"] - biped.points(q - eps * e)["swing_heel"]) / (2 * eps) for e in np.eye(8)]
    )
    assert np.allclose(J, fd, atol=1e-8)


def test_unforced_chain_without_contact_conserves_energy(biped):
    """Free flight under gravity, no contact, no torque: relative energy drift < 1e-6 over 2 s."""
    q0 = np.array([0.0, 0.0, -0.2, 0.3, -0.2, 0.5, -0.1, -0.2])
    dq0 = np.array([0.3, 0.5, -2.0, 3.0, -1.0, 1.0, -0.5, -0.5])

    def f(_, x):
        q, dq = x[:8], x[8:]
        ddq = np.linalg.solve(biped.mass_matrix(q), -biped.coriolis_vector(q, dq) - biped.gravity(q))
        return np.concatenate([dq, ddq])

    sol = solve_ivp(f, (0, 2.0), np.concatenate([q0, dq0]), method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    E0 = biped.energy(q0, dq0)
    scale = biped.kinetic_energy(q0, dq0) + abs(biped.potential_energy(q0) - biped.potential_energy(sol.y[:8, -1])) + abs(E0)
    drift = max(abs(biped.energy(x[:8], x[8:]) - E0) for x in sol.y.T)
    assert drift / scale < 1e-6
    # the motion is not trivial: the chain flails and falls
    assert np.ptp(sol.y[5]) > 0.1
