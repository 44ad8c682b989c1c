"""The compiled energy-shaping law (10) (its derivation and the shaped terms: :mod:`exo_gym.shaping`).

Every kernel reads the settings ``ep`` (3, N_EXO_PAR) of :meth:`exo_gym.shaping.ShapingParams.pack`, one
:data:`~exo_gym.kernels.layout.EXO_PAR` row per contact phase.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT
from .layout import P_D, P_G, P_LF, X_BETA, X_DS, X_FIRST
from .linalg import cholesky_factor_from, cholesky_factor_into
from .phases import FLAT, TOE

__all__ = [
    "make_shaping_workspace",
    "shaped_inertia_is_pd",
    "shaped_terms_into",
    "shaping_law_into",
]

# the law's kernels may fuse multiply-adds (FMA): it halves the latency of the serial solves
_JIT_LAW = dict(JIT, fastmath={"contract"})


@nb.njit(**JIT)
def make_shaping_workspace():
    """Scratch of the law: (Mt (6, 6), vectors V (8, 6), 5 x 5 blocks B (4, 5, 5), M~ (8, 8))."""
    return np.empty((6, 6)), np.empty((8, 6)), np.empty((4, 5, 5)), np.empty((8, 8))


@nb.njit(**_JIT_LAW)
def shaped_terms_into(q, dq, p, trig, ep, ph, first, V, B):
    """V[0] (6,) = rows 2..7 of (C~ - C) q' + (N~ - N) with the settings ``ep[ph]``, from the trig
    values of :func:`~exo_gym.kernels.dynamics.dynamics_into` (``trig[0]`` cos alpha, ``trig[1]`` sin alpha, ``trig[2]`` alpha').
    The rows of px, py are 0. ``first`` (``ep[ph, X_FIRST]``): the joint rows above it have no
    inertia shaping. Scratch: V[7], the 5 x 5 blocks B (0 dM/dt of the joint block, segment indices
    1..5 -> 0..4; 1 G; 2 F; 3 D_kl sin(alpha_k - alpha_l))."""
    g = p[P_G]
    for a in range(first, 5):
        for b in range(first, 5):
            k = a + 1
            l = b + 1
            B[3, a, b] = p[P_D + 6 * k + l] * (trig[1, k] * trig[0, l] - trig[0, k] * trig[1, l])
    # dM/dt[a, b] = -sum_{k >= a, l >= b} D_kl sin(a_k - a_l)(w_k - w_l) (2-D suffix sums), and
    # G_kl = sum_{a <= k, b <= l} (S - 1)_ab dq_a dq_b (2-D prefix sums), both on [first:, first:]
    for a in range(4, first - 1, -1):
        for b in range(4, first - 1, -1):
            val = -B[3, a, b] * (trig[2, a + 1] - trig[2, b + 1])
            if a < 4:
                val += B[0, a + 1, b]
            if b < 4:
                val += B[0, a, b + 1]
            if a < 4 and b < 4:
                val -= B[0, a + 1, b + 1]
            B[0, a, b] = val
    for a in range(first, 5):
        for b in range(first, 5):
            val = ep[ph, X_DS + 5 * a + b] * dq[3 + a] * dq[3 + b]
            if a > first:
                val += B[1, a - 1, b]
            if b > first:
                val += B[1, a, b - 1]
            if a > first and b > first:
                val -= B[1, a - 1, b - 1]
            B[1, a, b] = val
            B[2, a, b] = B[3, a, b] * val
    # potential: V~ - V = g cos a0 sum_k beta_k cos(a_k - a0); gradient in absolute angles
    c0 = trig[0, 0]
    s0 = trig[1, 0]
    acc_c = 0.0
    acc_s = 0.0
    for k in range(6):
        bk = ep[ph, X_BETA + k]
        ck0 = trig[0, k] * c0 + trig[1, k] * s0
        sk0 = trig[1, k] * c0 - trig[0, k] * s0
        acc_c += bk * ck0
        if k > 0:
            acc_s += bk * sk0
            V[7, k] = -g * c0 * bk * sk0
    V[7, 0] = -g * s0 * acc_c + g * c0 * acc_s
    # rows: phi (index 0) and the joints (1..5), each a suffix sum over the segments it moves; the
    # Christoffel part is (dM~/dt - dM/dt) q' + sum_{k >= row} sum_l F_kl
    rsum = 0.0
    nsum = 0.0
    for a in range(5, -1, -1):
        nsum += V[7, a]
        j = a - 1
        if j >= first:
            r = 0.0
            md = 0.0
            for b in range(first, 5):
                r += B[2, j, b]
                md += ep[ph, X_DS + 5 * j + b] * B[0, j, b] * dq[3 + b]
            rsum += r
            V[0, a] = md + rsum + nsum
        else:
            V[0, a] = rsum + nsum


@nb.njit(**_JIT_LAW)
def _solve_rows(L, V, r0, nr, n, off):
    """Solve (L L^T) x = V[r, off:n] in place for the rows r0..r0+nr-1 of V (L from a Cholesky)."""
    for i in range(off, n):
        d = L[i, i]
        for r in range(r0, r0 + nr):
            s = V[r, i]
            for k in range(off, i):
                s -= L[i, k] * V[r, k]
            V[r, i] = s * d
    for i in range(n - 1, off - 1, -1):
        d = L[i, i]
        for r in range(r0, r0 + nr):
            s = V[r, i]
            for k in range(i + 1, n):
                s -= L[k, i] * V[r, k]
            V[r, i] = s * d


@nb.njit(**_JIT_LAW)
def shaping_law_into(phase, ep, q, dq, p, M, trig, Mr, rr, u, Mt, V, B):
    """Law (10) in ``phase``: fill u (5,); factor Mr (the reduced open-loop inertia, in place).

    ``rr`` (6,) holds ``-E^T (C q' + N + M E' z')``, the reduced forces before any torque, ``Mr`` the
    reduced inertia (both as built by :func:`~exo_gym.kernels.rhs.rhs_into`). Returns
    ``(status, residual^2)``: status 0 = ok, 1 = M~ (reduced) not positive definite, 2 = Mr not
    positive definite. ``ep`` (3, N_EXO_PAR) from :meth:`ShapingParams.pack <exo_gym.shaping.ShapingParams.pack>`; Mt,
    V, B scratch from :func:`make_shaping_workspace`."""
    # V rows: 0 dh, 1 x, 2 r_f, 3 and 4 the columns of L^T, 7 scratch of shaped_terms_into
    ph = phase
    off = 1 if phase == FLAT else 0
    first = int(ep[ph, X_FIRST])
    t0 = first + 1  # first reduced index whose inertia row is shaped
    shaped_terms_into(q, dq, p, trig, ep, ph, first, V, B)
    # M~r = Mr + dM on the trailing block [t0:, t0:], so both share the leading Cholesky columns
    for i in range(t0, 6):
        for j in range(t0, i + 1):
            Mt[i, j] = Mr[i, j] + ep[ph, X_DS + 5 * (i - 1) + j - 1] * M[2 + i, 2 + j]
    if not cholesky_factor_into(Mr, 6, off):
        return 2, 0.0
    for i in range(off, 6):
        for j in range(off, min(i + 1, t0)):
            Mt[i, j] = Mr[i, j]
    if not cholesky_factor_from(Mt, 6, off, max(t0, off)):
        for j in range(5):
            u[j] = 0.0
        return 1, 0.0
    # r_f = hr - Mr M~r^-1 h~r = -dh + dM x with x = M~r^-1 h~r; dM lives on the trailing block, so
    # only x[t0:] is needed (the full forward substitution, the back substitution of those rows)
    for i in range(off, 6):
        V[2, i] = -V[0, i]
    if t0 < 6:
        for i in range(off, 6):
            s = -rr[i] + V[0, i]
            for k in range(off, i):
                s -= Mt[i, k] * V[1, k]
            V[1, i] = s * Mt[i, i]
        for i in range(5, max(t0, off) - 1, -1):
            s = V[1, i]
            for k in range(i + 1, 6):
                s -= Mt[k, i] * V[1, k]
            V[1, i] = s * Mt[i, i]
        for i in range(max(t0, off), 6):
            acc = V[2, i]
            for j in range(max(t0, off), 6):
                acc += ep[ph, X_DS + 5 * (i - 1) + j - 1] * M[2 + i, 2 + j] * V[1, j]
            V[2, i] = acc
    if phase == FLAT:
        for j in range(5):
            u[j] = V[2, 1 + j]
        return 0, 0.0
    # heel / toe: L = M_cf Mr^-1 (2 x 6) in the constant-A frame (toe frame in the toe phase)
    for i in range(6):
        V[3, i] = M[0, 2 + i]
        V[4, i] = M[1, 2 + i]
    if phase == TOE:
        lf = p[P_LF]
        e0 = -lf * np.sin(q[2])
        e1 = lf * np.cos(q[2])
        V[3, 0] += M[0, 0] * e0 + M[0, 1] * e1
        V[4, 0] += M[1, 0] * e0 + M[1, 1] * e1
    _solve_rows(Mr, V, 3, 2, 6, 0)
    g00 = 1.0
    g01 = 0.0
    g11 = 1.0
    for j in range(1, 6):
        g00 += V[3, j] * V[3, j]
        g01 += V[3, j] * V[4, j]
        g11 += V[4, j] * V[4, j]
    rphi = V[2, 0]
    v0 = V[3, 0] * rphi
    v1 = V[4, 0] * rphi
    det = g00 * g11 - g01 * g01
    w0 = (g11 * v0 - g01 * v1) / det
    w1 = (g00 * v1 - g01 * v0) / det
    # e = B_lambda u - r on the free rows is (-r_phi, L_q^T w); its constrained rows are L e
    e2 = rphi * rphi
    l0 = -V[3, 0] * rphi
    l1 = -V[4, 0] * rphi
    for j in range(5):
        d = V[3, 1 + j] * w0 + V[4, 1 + j] * w1
        u[j] = V[2, 1 + j] + d
        e2 += d * d
        l0 += V[3, 1 + j] * d
        l1 += V[4, 1 + j] * d
    return 0, e2 + l0 * l0 + l1 * l1


@nb.njit(**JIT)
def shaped_inertia_is_pd(M, ep, ph, A):
    """True when the full closed-loop inertia M~ (8, 8) of the settings ``ep[ph]`` is positive
    definite (the paper's eig > 0); ``A`` (8, 8) scratch."""
    for i in range(8):
        for j in range(8):
            A[i, j] = M[i, j]
    for a in range(5):
        for b in range(5):
            A[3 + a, 3 + b] *= 1.0 + ep[ph, X_DS + 5 * a + b]
    return cholesky_factor_into(A, 8, 0)

