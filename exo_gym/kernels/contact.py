"""Contact phases, constraints, constraint forces and impact maps (compiled).

In every phase the constrained configuration is parametrised by ``z = (phi, theta_a..theta_sa)`` (6,),
``q = Phi(z)`` (the flat phase also fixes ``phi = slope``):

=======  ====================================  =============================================
phase    constraint a(q) = 0                   embedding q = Phi(z)
=======  ====================================  =============================================
heel     px = 0, py = 0                        (0, 0, z)
flat     px = 0, py = 0, phi = slope           (0, 0, slope, z[1:])
toe      px - lf cos phi = 0, py - lf sin phi  (lf cos phi, lf sin phi, z)    (IRF at the toe)
=======  ====================================  =============================================

``E = dPhi/dz`` spans the null space of ``A = da/dq``, so ``E^T (M q'' + C q' + N - tau) = 0``
with ``q'' = E z'' + E' z'`` is the constrained dynamics (1)-(3) without the multipliers, and
``A^T lambda = tau - M q'' - C q' - N`` recovers them (paper eq. 2-3).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT
from .dynamics import mass_matrix, swing_heel_jacobian
from .layout import P_LF, P_SLOPE
from .linalg import cholesky_solve_into
from .phases import FLAT, TOE

__all__ = [
    "constraint_bias",
    "constraint_jacobian",
    "constraint_value",
    "embed",
    "foot_flat_impact",
    "ground_height",
    "heel_strike_impact",
    "multipliers",
    "n_constraints",
    "relabel",
]


@nb.njit(**JIT)
def n_constraints(phase):
    """c: 2 for heel and toe contact, 3 for flat foot."""
    return 3 if phase == FLAT else 2


@nb.njit(**JIT)
def embed(z, dz, phase, p):
    """(q, dq) (8,), (8,) of the reduced state in ``phase``."""
    q = np.zeros(8)
    dq = np.zeros(8)
    q[2:] = z
    dq[2:] = dz
    if phase == FLAT:
        q[2] = p[P_SLOPE]
        dq[2] = 0.0
    elif phase == TOE:
        lf = p[P_LF]
        q[0] = lf * np.cos(z[0])
        q[1] = lf * np.sin(z[0])
        dq[0] = -lf * np.sin(z[0]) * dz[0]
        dq[1] = lf * np.cos(z[0]) * dz[0]
    return q, dq


@nb.njit(**JIT)
def constraint_jacobian(q, phase, p):
    """A = da/dq (c, 8)."""
    c = n_constraints(phase)
    A = np.zeros((c, 8))
    for i in range(c):
        A[i, i] = 1.0
    if phase == TOE:
        lf = p[P_LF]
        A[0, 2] = lf * np.sin(q[2])
        A[1, 2] = -lf * np.cos(q[2])
    return A


@nb.njit(**JIT)
def constraint_bias(q, dq, phase, p):
    """A' dq (c,): zero for heel and flat contact (A constant), nonzero for the toe."""
    c = n_constraints(phase)
    out = np.zeros(c)
    if phase == TOE:
        lf = p[P_LF]
        w2 = dq[2] * dq[2]
        out[0] = lf * np.cos(q[2]) * w2
        out[1] = lf * np.sin(q[2]) * w2
    return out


@nb.njit(**JIT)
def constraint_value(q, phase, p):
    """a(q) (c,)."""
    c = n_constraints(phase)
    out = np.zeros(c)
    if phase == TOE:
        lf = p[P_LF]
        out[0] = q[0] - lf * np.cos(q[2])
        out[1] = q[1] - lf * np.sin(q[2])
    else:
        out[0] = q[0]
        out[1] = q[1]
        if phase == FLAT:
            out[2] = q[2] - p[P_SLOPE]
    return out


@nb.njit(**JIT)
def multipliers(M, h, N, tau, A, bias):
    """lambda (c,) of (2)-(3): W [A' dq - A M^-1 (C dq + N - tau)] with W = (A M^-1 A^T)^-1.

    With tau = 0 this is the paper's lambda-hat; ``h`` is C dq. (The sign convention is that of (1):
    M q'' + C dq + N + A^T lambda = tau, so the ground pushes on the body with -A^T lambda.)"""
    MiAT = np.linalg.solve(M, A.T.copy())
    W = np.linalg.inv(A @ MiAT)
    return W @ (bias - A @ np.linalg.solve(M, h + N - tau))


@nb.njit(**JIT)
def foot_flat_impact(q, dq, p):
    """dq+ (8,) after the sole lands (heel -> flat), ``q`` with phi at the slope.

    The projection (I - M^-1 A^T (A M^-1 A^T)^-1 A) dq- with A = [I_3 0] in closed form: the constrained rates (px, py, phi) become 0
    and the joint rates keep the joint rows of the generalised momentum: dq+_j = dq-_j + M_jj^-1 M_jc dq-_c."""
    M = mass_matrix(q, p)
    b = np.zeros(8)
    for i in range(3, 8):
        s = 0.0
        for k in range(3):
            s += M[i, k] * dq[k]
        b[i] = s
    cholesky_solve_into(M, b, 8, 3)
    out = np.zeros(8)
    for i in range(3, 8):
        out[i] = dq[i] + b[i]
    return out


@nb.njit(**JIT)
def heel_strike_impact(q, dq, p):
    """(dq+ (8,), impulse (2,)): the swing heel sticks, the old stance toe leaves the ground.

    The solution of [M -J^T; J 0][dq+; Lambda] = [M dq-; 0] (J the swing heel's Jacobian) by the
    Schur complement: (J M^-1 J^T) Lambda = -J dq-, dq+ = dq- + M^-1 J^T Lambda. Lambda is the impulse
    the ground applies to the swing heel [N s]."""
    M = mass_matrix(q, p)
    J = swing_heel_jacobian(q, p)
    X = np.empty((2, 8))  # rows: M^-1 J^T columns
    for r in range(2):
        col = J[r].copy()
        cholesky_solve_into(M.copy(), col, 8, 0)
        X[r] = col
    S = np.zeros((2, 2))  # J M^-1 J^T, symmetric positive definite
    v = np.zeros(2)  # -J dq-
    for r in range(2):
        for k in range(8):
            v[r] -= J[r, k] * dq[k]
            for c in range(2):
                S[r, c] += J[r, k] * X[c, k]
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    imp = np.empty(2)
    imp[0] = (S[1, 1] * v[0] - S[0, 1] * v[1]) / det
    imp[1] = (S[0, 0] * v[1] - S[1, 0] * v[0]) / det
    dq_plus = dq + X[0] * imp[0] + X[1] * imp[1]
    return dq_plus, imp


@nb.njit(**JIT)
def relabel(q, dq):
    """Swap the legs after heel strike; (px, py) and their rates are set to 0. An involution on the
    angles: relabel(relabel(x)) == x for x with px = py = 0."""
    qn = np.zeros(8)
    dqn = np.zeros(8)
    for src, dst in ((q, qn), (dq, dqn)):
        dst[2] = src[2] + src[3] + src[4] + src[5] + src[6] + src[7]
        dst[3] = -src[7]
        dst[4] = -src[6]
        dst[5] = -src[5]
        dst[6] = -src[4]
        dst[7] = -src[3]
    return qn, dqn


@nb.njit(**JIT)
def ground_height(point, origin, slope):
    """Height of ``point`` above the ground line through ``origin`` at ``slope`` [m]."""
    dx = point[0] - origin[0]
    dy = point[1] - origin[1]
    return dy * np.cos(slope) - dx * np.sin(slope)
