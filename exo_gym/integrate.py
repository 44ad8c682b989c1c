"""Pieces of the compiled Dormand-Prince 5(4) integrator used by :mod:`exo_gym.simulation`.

The Butcher tableau, the embedded error weights and the quartic dense-output matrix are read from
:class:`scipy.integrate.RK45` (the same method as ``solve_ivp(method="RK45")``), so the numbers are
scipy's; only the loop is compiled here, because a Python-level step costs tens of microseconds and a
walking step takes hundreds of them (see README, "Why a compiled integrator"). The step-size rule is
scipy's too: RMS error norm over ``atol + rtol * max(|y|, |y_new|)``, safety 0.9, factors in [0.2, 10].
"""

from __future__ import annotations

import numba as nb
import numpy as np
from scipy.integrate import RK45

from .dynamics import _JIT

# rows 1..5: the stages' A; row 6: the weights B (the first-same-as-last stage is y_new)
RK_AB = np.zeros((7, 6))
RK_AB[:6, :5] = RK45.A
RK_AB[6, :6] = RK45.B
RK_E = np.ascontiguousarray(RK45.E, dtype=np.float64)  # (7,)
RK_P = np.ascontiguousarray(RK45.P, dtype=np.float64)  # (7, 4)
N_STAGES = 6
ERROR_EXPONENT = -1.0 / 5.0
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0


@nb.njit(**_JIT)
def step_factor(err_norm, rejected_before):
    """Multiplier of the step size after a step with this error norm."""
    if err_norm == 0.0:
        f = MAX_FACTOR
    elif err_norm < 1.0:
        f = min(MAX_FACTOR, SAFETY * err_norm**ERROR_EXPONENT)
    else:
        f = max(MIN_FACTOR, SAFETY * err_norm**ERROR_EXPONENT)
    if rejected_before and err_norm < 1.0:
        f = min(1.0, f)
    return f


@nb.njit(**_JIT)
def dense_coefficients(K):
    """Q = K^T P (n, 4) of the quartic interpolant, from the 7 stage derivatives K (7, n)."""
    n = K.shape[1]
    Q = np.zeros((n, 4))
    for i in range(n):
        for s in range(7):
            for j in range(4):
                Q[i, j] += K[s, i] * RK_P[s, j]
    return Q


@nb.njit(**_JIT)
def dense_eval(y0, h, Q, theta):
    """y(t0 + theta h) from the interpolant of the step [t0, t0 + h], 0 <= theta <= 1."""
    p1 = theta
    p2 = p1 * theta
    p3 = p2 * theta
    p4 = p3 * theta
    out = np.empty_like(y0)
    for i in range(y0.shape[0]):
        out[i] = y0[i] + h * (Q[i, 0] * p1 + Q[i, 1] * p2 + Q[i, 2] * p3 + Q[i, 3] * p4)
    return out
