"""The energy-shaping law (10) against an independent, literal implementation of the paper's equations,
and against physics (conservation of the shaped energy where matching is exact)."""

import numpy as np
import pytest

from exo_gym import BipedParams, HumanGains, SimOptions, simulate_step
from exo_gym.dynamics import christoffel_matrix, coriolis_vector, gravity, mass_matrix, mass_matrix_derivative
from exo_gym.kernels.layout import N_DYN, N_Y, NZ
from exo_gym.kernels.rhs import EXO_SHAPING, make_workspace, rhs_into
from exo_gym.model import FLAT, HEEL, TOE
from exo_gym.shaping import ShapingParams, scale_matrix
from exo_gym.simulation import shaping_torque

P = BipedParams()
SHAPINGS = [
    ShapingParams(k=[1, 1, 0.9, 0.8, 0.5], mu=[0.9] * 5),
    ShapingParams(k=[1, 1, 0.9, 1.05, 1.2], mu=[0.6, 1.3, 0.8, 1.5, 0.45], inertia="K1"),
    ShapingParams(k=[1, 1, 1.1, 1.2, 0.95], mu=[1.1, 0.7, 1.4, 0.9, 1.2], inertia="K2"),
]


def _full_scale(shaping, phase):
    S = np.ones((8, 8))
    S[3:, 3:] = shaping.scale(phase)
    return S


def _body_mu(mu):
    return np.array([1.0, mu[0], mu[1], mu[1], mu[2], mu[3], mu[4]])


def shaped_potential(q, params, mu):
    """V~ straight from MODEL.md's definition: body COMs relative to the heel, the sole's n and t."""
    alpha = q[2] + np.concatenate([[0.0], np.cumsum(q[3:8])])
    u = np.stack([-np.sin(alpha), np.cos(alpha)], axis=1)  # (6, 2)
    phi = q[2]
    n = np.array([-np.sin(phi), np.cos(phi)])
    t = np.array([np.cos(phi), np.sin(phi)])
    V = params.total_mass * params.g * q[1]
    for (_, m, _, _, c), mu_i in zip(params.bodies(), _body_mu(mu)):
        r = c @ u
        V += m * params.g * (mu_i * np.cos(phi) * (r @ n) + np.sin(phi) * (r @ t))
    return V


def _grad(f, q, eps=1e-6):
    g = np.zeros(8)
    for i in range(8):
        e = np.zeros(8)
        e[i] = eps
        g[i] = (f(q + e) - f(q - e)) / (2 * eps)
    return g


def literal_law(q, dq, phase, shaping, params=P):
    """Eq. (7)-(10) with numpy in the paper's constant-A frame (toe frame in the toe phase)."""
    S = _full_scale(shaping, phase)
    mu = shaping.mu[phase]
    M = mass_matrix(q, params.pack())
    h = coriolis_vector(q, dq, params.pack()) + gravity(q, params.pack())
    Mt = S * M
    dMt = mass_matrix_derivative(q, params.pack()) * S[None]
    ht = christoffel_matrix(dMt, dq) @ dq + _grad(lambda x: shaped_potential(x, params, mu), q)
    T = np.eye(8)
    b = np.zeros(8)
    if phase == TOE:  # q = T-map of the toe-frame coordinates (toe, phi, joints)
        lf = params.lf
        T[0, 2], T[1, 2] = -lf * np.sin(q[2]), lf * np.cos(q[2])
        b[0], b[1] = -lf * np.cos(q[2]) * dq[2] ** 2, -lf * np.sin(q[2]) * dq[2] ** 2
    M, h = T.T @ M @ T, T.T @ (h + M @ b)
    Mt, ht = T.T @ Mt @ T, T.T @ (ht + Mt @ b)
    c = 3 if phase == FLAT else 2
    A = np.eye(8)[:c]

    def proj(Mx):
        Minv = np.linalg.inv(Mx)
        W = np.linalg.inv(A @ Minv @ A.T)
        return np.eye(8) - A.T @ W @ A @ Minv

    Pm, Pt = proj(M), proj(Mt)
    B = np.vstack([np.zeros((3, 5)), np.eye(5)])
    Bl = Pm @ B
    r = Pm @ h - M @ np.linalg.solve(Mt, Pt @ ht)
    u = np.linalg.solve(Bl.T @ Bl, Bl.T @ r)
    return u, np.linalg.norm(Bl @ u - r)


def _state(gait, phase, row=None):
    """A state of the nominal step's record in ``phase``."""
    rec = simulate_step(gait.state)
    idx = np.flatnonzero(rec.phases == phase)
    i = idx[len(idx) // 2] if row is None else idx[row]
    x = rec.states[i]
    return x[:8].copy(), x[8:].copy()


def test_scale_matrix_structure():
    k = np.array([1.0, 1.0, 0.9, 0.8, 0.5])
    S1 = scale_matrix(k, "K1")
    assert S1[4, 4] == 0.5 and S1[2, 4] == 0.9 and S1[4, 3] == 0.8 and S1[0, 4] == 1.0
    np.testing.assert_array_equal(S1, S1.T)
    S2 = scale_matrix(k, "K2")
    np.testing.assert_array_equal(np.diag(S2), k)
    assert np.all(S2[~np.eye(5, dtype=bool)] == 1.0)
    with pytest.raises(ValueError, match="inertia kind"):
        scale_matrix(k, "K3")


@pytest.mark.parametrize(
    "kwargs, match",
    [({"k": [1, 1, 0.9]}, "k must have shape"), ({"mu": [1, 1, 1, -1, 1]}, "mu must be finite and > 0"),
     ({"mu": [1, 1, np.nan, 1, 1]}, "mu must be finite"), ({"inertia": "K9"}, "inertia must be one of")],
)
def test_shaping_params_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ShapingParams(**kwargs)


def test_shaping_params_value_semantics():
    a = ShapingParams(k=[1, 1, 0.9, 0.8, 0.5], mu=[0.9] * 5)
    b = ShapingParams(k=np.tile([1, 1, 0.9, 0.8, 0.5], (3, 1)), mu=np.full((3, 5), 0.9))
    assert a == b and hash(a) == hash(b)
    assert ShapingParams().is_identity and not a.is_identity
    with pytest.raises(ValueError):
        a.k[0, 0] = 2.0  # read-only


@pytest.mark.parametrize("shaping", SHAPINGS)
@pytest.mark.parametrize("phase", [HEEL, FLAT, TOE])
def test_law_matches_literal_equations(gait, shaping, phase):
    q, dq = _state(gait, phase)
    u_ref, res_ref = literal_law(q, dq, phase, shaping)
    u, res = shaping_torque(q, dq, phase, shaping)
    np.testing.assert_allclose(u, u_ref, rtol=1e-6, atol=1e-6 * np.abs(u_ref).max())
    assert res == pytest.approx(res_ref, rel=1e-5, abs=1e-6)
    if phase == FLAT:
        assert res < 1e-9  # fully actuated: exact matching
    assert np.abs(u).max() > 1e-2  # the shaping acts


def test_identity_law_is_zero(gait):
    for phase in (HEEL, FLAT, TOE):
        q, dq = _state(gait, phase)
        u, res = shaping_torque(q, dq, phase, ShapingParams())
        assert np.abs(u).max() < 1e-9 and res < 1e-9


def _shaped_energy_rate(q, dq, qdd, shaping, phase, params=P):
    """d/dt (1/2 dq^T M~ dq + V~) along (dq, qdd), with dM~/dt and dV~ by finite differences."""
    S = _full_scale(shaping, phase)
    eps = 1e-6
    Mt = lambda x: S * mass_matrix(x, params.pack())
    dMt = (Mt(q + eps * dq) - Mt(q - eps * dq)) / (2 * eps)
    V = lambda x: shaped_potential(x, params, shaping.mu[phase])
    dV = (V(q + eps * dq) - V(q - eps * dq)) / (2 * eps)
    terms = np.array([dq @ Mt(q) @ qdd, 0.5 * dq @ dMt @ dq, dV])
    return terms.sum(), np.abs(terms).max()


@pytest.mark.parametrize("shaping", SHAPINGS)
def test_flat_phase_conserves_shaped_energy(gait, shaping):
    """With exact matching (flat foot) and no human torque the closed loop is the Lagrangian system
    (M~, V~) under a workless constraint: its energy rate is zero, the open loop's is not."""
    zero = HumanGains(kp=np.zeros(5), kd=np.zeros(5), setpoint=np.zeros(5))
    rec = simulate_step(gait.state)
    idx = np.flatnonzero(rec.phases == FLAT)
    p = P.pack()
    for i in idx[:: max(1, len(idx) // 5)]:
        x = rec.states[i]
        q, dq = x[:8], x[8:]
        y = np.zeros(N_Y)
        y[:NZ], y[NZ:N_DYN] = q[2:], dq[2:]
        out = (np.empty(N_Y), np.empty(3), np.empty(5), np.empty(5))
        rhs_into(y, np.int64(FLAT), p, zero.pack(), EXO_SHAPING, shaping.pack(P), np.inf, *out, make_workspace())
        qdd = np.zeros(8)
        qdd[3:] = out[0][NZ + 1 : N_DYN]
        rate, scale = _shaped_energy_rate(q, dq, qdd, shaping, FLAT)
        assert abs(rate) < 1e-6 * scale
        open_rate, open_scale = _shaped_energy_rate(q, dq, qdd, ShapingParams(), FLAT)
        assert abs(open_rate) > 1e-3 * open_scale


def test_identity_step_equals_passive(gait):
    opts = SimOptions()
    r0 = simulate_step(gait.state, options=opts)
    r1 = simulate_step(gait.state, exo=ShapingParams(), options=opts)
    assert np.abs(r1.u).max() < 1e-9
    assert r1.tau_h_sq.sum() == pytest.approx(r0.tau_h_sq.sum(), rel=1e-9)
    np.testing.assert_allclose(r1.state_post, r0.state_post, atol=1e-9)


def test_saturation_is_recorded(gait):
    sp = ShapingParams(k=[1, 1, 0.9, 0.8, 0.5], mu=[0.9] * 5)
    free = simulate_step(gait.state, exo=sp)
    sat = simulate_step(gait.state, exo=sp, options=SimOptions(u_max=5.0))
    assert free.saturated_time == 0.0 and free.u_abs_max.max() > 5.0
    assert sat.saturated_time > 0.0
    assert sat.u_abs_max.max() <= 5.0 + 1e-12
    assert sat.u_request_max.max() > 5.0


def test_not_positive_definite_is_a_result(gait):
    # a strongly reduced stance-ankle layer makes M~ indefinite (the paper: k1 = k2 = 1 is needed)
    r = simulate_step(gait.state, exo=ShapingParams(k=[0.3, 1, 1, 1, 1]))
    assert not r.ok and r.reason == "closed-loop inertia M~ not positive definite"


def test_shaping_torque_bad_input():
    with pytest.raises(ValueError, match="phase must be one of"):
        shaping_torque(np.zeros(8), np.zeros(8), "swing", ShapingParams())
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        shaping_torque(np.zeros(7), np.zeros(8), "heel", ShapingParams())
