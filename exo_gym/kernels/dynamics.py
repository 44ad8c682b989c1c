"""Compiled rigid-body dynamics of the 8-DOF planar biped: M(q), dM/dq, C(q, dq), N(q), points, energy.

Conventions (``design/MODEL.md``): ``q = (px, py, phi, theta_a, theta_k, theta_h, theta_sk, theta_sa)``,
``u(a) = (-sin a, cos a)``; the six segment angles are ``alpha_k = phi + sum(q[3:3+k])``.

The kinetic energy of the chain written in the absolute coordinates ``(px, py, alpha_0..alpha_5)`` is

    T = 1/2 m |p'|^2 + sum_k b_k alpha_k' u'(alpha_k).p' + 1/2 sum_kl D_kl cos(alpha_k - alpha_l) alpha_k' alpha_l'

and the potential ``V = g (m py + sum_k b_k cos alpha_k)`` (``b``, ``D`` from
:meth:`BipedParams.chain <exo_gym.model.BipedParams.chain>`). Since ``(p, alpha) = T q`` with a constant matrix
``T``, ``M(q) = T^T M_abs T``, and the Coriolis vector and gravity transform with ``T^T``. ``C`` is built from the Christoffel symbols of ``M`` so
that ``dM/dt - 2C`` is skew-symmetric. Every kernel reads the packed parameter vector ``p`` of
:meth:`BipedParams.pack <exo_gym.model.BipedParams.pack>`.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT
from .layout import P_B, P_D, P_G, P_LA, P_LF, P_LS, P_LT, P_M

__all__ = [
    "christoffel_matrix",
    "coriolis_matrix",
    "coriolis_vector",
    "dynamics_into",
    "gravity",
    "kinetic_energy",
    "mass_matrix",
    "mass_matrix_derivative",
    "points",
    "potential_energy",
    "segment_angles",
    "segment_rates",
    "swing_heel_jacobian",
]


@nb.njit(**JIT)
def segment_angles(q):
    """alpha (6,): absolute segment angles from the vertical [rad]."""
    a = np.empty(6)
    a[0] = q[2]
    for k in range(1, 6):
        a[k] = a[k - 1] + q[2 + k]
    return a


@nb.njit(**JIT)
def segment_rates(dq):
    """alpha' (6,) [rad/s]."""
    return segment_angles(dq)


@nb.njit(**JIT)
def _to_q(v_abs):
    """T^T v: a generalised force in (p, alpha) coordinates -> q coordinates (8,)."""
    out = np.empty(8)
    out[0] = v_abs[0]
    out[1] = v_abs[1]
    s = 0.0
    for k in range(5, -1, -1):  # q[2+k] moves every alpha_j with j >= k (phi moves all)
        s += v_abs[2 + k]
        out[2 + k] = s
    out[2] = s
    return out


@nb.njit(**JIT)
def _abs_to_q_matrix(Ma):
    """T^T Ma T for an (8, 8) matrix in (p, alpha) coordinates."""
    tmp = np.empty((8, 8))
    for j in range(8):
        col = _to_q(Ma[:, j])
        for i in range(8):
            tmp[i, j] = col[i]
    out = np.empty((8, 8))
    for i in range(8):
        row = _to_q(tmp[i, :])
        for j in range(8):
            out[i, j] = row[j]
    return out


@nb.njit(**JIT)
def mass_matrix(q, p):
    """M(q) (8, 8) [kg, kg m, kg m^2]."""
    M = np.empty((8, 8))
    hn = np.empty(8)
    dynamics_into(q, np.zeros(8), p, M, hn, np.empty((4, 8)))
    return M


@nb.njit(**JIT)
def dynamics_into(q, dq, p, M, hn, ws):
    """Fill M = M(q) (8, 8) and hn = C(q, dq) dq + N(q) (8,) without allocating.

    ``ws`` is a (4, 8) scratch array. M's angle block is the 2-D suffix sum of
    D_kl cos(alpha_k - alpha_l) (q_{2+m} moves alpha_k for k >= m), the rest as in the module docstring."""
    c = ws[0]
    s = ws[1]
    w = ws[2]
    v = ws[3]
    a = q[2]
    r = dq[2]
    for k in range(6):
        if k > 0:
            a += q[2 + k]
            r += dq[2 + k]
        c[k] = np.cos(a)
        s[k] = np.sin(a)
        w[k] = r
    # angle block: S[m, n] = sum_{k >= m, l >= n} D_kl cos(alpha_k - alpha_l), built from the corner
    for m in range(5, -1, -1):
        for n in range(5, -1, -1):
            val = p[P_D + 6 * m + n] * (c[m] * c[n] + s[m] * s[n])
            if m < 5:
                val += M[3 + m, 2 + n]
            if n < 5:
                val += M[2 + m, 3 + n]
            if m < 5 and n < 5:
                val -= M[3 + m, 3 + n]
            M[2 + m, 2 + n] = val
    mt = p[P_M]
    M[0, 0] = mt
    M[1, 1] = mt
    M[0, 1] = 0.0
    M[1, 0] = 0.0
    g = p[P_G]
    hx = 0.0
    hy = 0.0
    for k in range(6):
        bk = p[P_B + k]
        w2 = w[k] * w[k]
        hx += bk * s[k] * w2
        hy -= bk * c[k] * w2
        acc = -g * bk * s[k]
        for j in range(6):
            if j != k:
                acc += p[P_D + 6 * k + j] * (s[k] * c[j] - c[k] * s[j]) * w[j] * w[j]
        v[k] = acc
    hn[0] = hx
    hn[1] = hy + mt * g
    acc = 0.0
    ax = 0.0
    ay = 0.0
    for k in range(5, -1, -1):
        acc += v[k]
        ax -= p[P_B + k] * c[k]
        ay -= p[P_B + k] * s[k]
        hn[2 + k] = acc
        M[0, 2 + k] = ax
        M[2 + k, 0] = ax
        M[1, 2 + k] = ay
        M[2 + k, 1] = ay


@nb.njit(**JIT)
def mass_matrix_derivative(q, p):
    """dM[k] = dM/dq_k (8, 8, 8)."""
    a = segment_angles(q)
    # derivative of M_abs with respect to alpha_l, l = 0..5
    dMa = np.zeros((6, 8, 8))
    for l in range(6):
        bl = p[P_B + l]
        dMa[l, 0, 2 + l] = bl * np.sin(a[l])
        dMa[l, 1, 2 + l] = -bl * np.cos(a[l])
        dMa[l, 2 + l, 0] = dMa[l, 0, 2 + l]
        dMa[l, 2 + l, 1] = dMa[l, 1, 2 + l]
        for j in range(6):
            if j != l:
                v = -p[P_D + 6 * l + j] * np.sin(a[l] - a[j])
                dMa[l, 2 + l, 2 + j] += v
                dMa[l, 2 + j, 2 + l] += v
    out = np.zeros((8, 8, 8))
    # q_k for k >= 2 moves alpha_l for l >= k - 2 (phi = q_2 moves all)
    acc = np.zeros((8, 8))
    for k in range(7, 1, -1):
        acc += dMa[k - 2]
        out[k] = _abs_to_q_matrix(acc)
    return out


@nb.njit(**JIT)
def coriolis_vector(q, dq, p):
    """C(q, dq) dq (8,), from the closed form in absolute coordinates (no Christoffel sum)."""
    a = segment_angles(q)
    w = segment_rates(dq)
    h = np.zeros(8)
    for k in range(6):
        bk = p[P_B + k]
        w2 = w[k] * w[k]
        # -b_k u(alpha_k) w_k^2 with u = (-sin, cos)
        h[0] += bk * np.sin(a[k]) * w2
        h[1] -= bk * np.cos(a[k]) * w2
        s = 0.0
        for j in range(6):
            if j != k:
                s += p[P_D + 6 * k + j] * np.sin(a[k] - a[j]) * w[j] * w[j]
        h[2 + k] = s
    return _to_q(h)


@nb.njit(**JIT)
def christoffel_matrix(dM, dq):
    """C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k for any dM (n, n, n)."""
    n = dq.shape[0]
    C = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += (dM[k, i, j] + dM[j, i, k] - dM[i, j, k]) * dq[k]
            C[i, j] = 0.5 * s
    return C


@nb.njit(**JIT)
def coriolis_matrix(q, dq, p):
    """C(q, dq) (8, 8) in Christoffel form."""
    return christoffel_matrix(mass_matrix_derivative(q, p), dq)


@nb.njit(**JIT)
def gravity(q, p):
    """N(q) = dV/dq (8,) [N, N m]."""
    a = segment_angles(q)
    g = p[P_G]
    n = np.zeros(8)
    n[1] = p[P_M] * g
    for k in range(6):
        n[2 + k] = -g * p[P_B + k] * np.sin(a[k])
    return _to_q(n)


@nb.njit(**JIT)
def potential_energy(q, p):
    """V(q) = g (m py + sum_k b_k cos alpha_k) [J] (zero at py = 0 with the chain horizontal)."""
    a = segment_angles(q)
    v = p[P_M] * q[1]
    for k in range(6):
        v += p[P_B + k] * np.cos(a[k])
    return p[P_G] * v


@nb.njit(**JIT)
def kinetic_energy(q, dq, p):
    """T = 1/2 dq^T M dq [J]."""
    M = mass_matrix(q, p)
    return 0.5 * dq @ (M @ dq)


@nb.njit(**JIT)
def points(q, p):
    """Named points (10, 2) [m], rows as in :data:`~exo_gym.dynamics.POINT_NAMES`: heel, ankle, knee, hip, swing knee,
    swing ankle, swing heel, toe, swing toe, and the whole-body COM."""
    la, ls, lt, lf = p[P_LA], p[P_LS], p[P_LT], p[P_LF]
    coef = (la, ls, lt, -lt, -ls, -la)
    out = np.empty((10, 2))
    x = q[0]
    y = q[1]
    out[0, 0] = x
    out[0, 1] = y
    a = q[2]
    cx = 0.0
    cy = 0.0
    for k in range(6):
        if k > 0:
            a += q[2 + k]
        s = np.sin(a)
        c = np.cos(a)
        x -= coef[k] * s
        y += coef[k] * c
        out[1 + k, 0] = x
        out[1 + k, 1] = y
        cx -= p[P_B + k] * s
        cy += p[P_B + k] * c
        if k == 0:
            out[7, 0] = q[0] - lf * c
            out[7, 1] = q[1] - lf * s
        elif k == 5:
            out[8, 0] = x - lf * c
            out[8, 1] = y - lf * s
    out[9, 0] = q[0] + cx / p[P_M]
    out[9, 1] = q[1] + cy / p[P_M]
    return out


@nb.njit(**JIT)
def swing_heel_jacobian(q, p):
    """d(swing heel)/dq (2, 8)."""
    a = segment_angles(q)
    coef = np.array([p[P_LA], p[P_LS], p[P_LT], -p[P_LT], -p[P_LS], -p[P_LA]])
    Ja = np.zeros((2, 8))
    Ja[0, 0] = 1.0
    Ja[1, 1] = 1.0
    for k in range(6):
        # d/d alpha_k of c_k u(alpha_k) = c_k (-cos, -sin)
        Ja[0, 2 + k] = -coef[k] * np.cos(a[k])
        Ja[1, 2 + k] = -coef[k] * np.sin(a[k])
    J = np.empty((2, 8))
    for r in range(2):
        J[r] = _to_q(Ja[r])
    return J
