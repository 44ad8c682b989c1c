"""The exoskeleton's energy-shaping control law (paper eq. 10) and its shaping parameters.

The desired closed loop keeps the unactuated blocks of the mass matrix and shapes the actuated one,
``M~ = [[M1, M2], [M2^T, M~4]]``, and replaces the gravity by the gradient of a shaped potential
``V~``. The law

    u = B_lambda^+ [C_lambda q' + N_lambda - M_lambda M~_lambda^-1 (C~_lambda q' + N~_lambda)]    (10)

makes the equivalent constrained dynamics (7) of the open loop follow those (9) of the desired closed
loop wherever the contact leaves enough actuation: exactly in the flat-foot phase (five free joints,
five actuators), in the least-squares sense of ``B_lambda^+`` in the heel and toe phases, where the
stance-foot angle is free but unactuated. The part it cannot reach is reported as the *matching
residual* ``||e||`` with ``e = B_lambda u - r`` (in the paper's metric: all eight rows of (7)).

Shaped inertia (``M~4``, the lower-right 5 x 5 block of ``M``, joints in :data:`~exo_gym.model.JOINTS`
order):

* ``"K1"`` (eq. 12): entry ``(i, j)`` is scaled by ``k[min(i, j)]``: the "layers" of the matrix;
* ``"K2"`` (eq. 13): only the diagonal entries are scaled, ``M~4[i, i] = k[i] M4[i, i]``.

``C~`` is the Coriolis matrix of ``M~`` in Christoffel form (the scale factors are constants, so
``dM~/dq`` is the scaled ``dM/dq``), computed in closed form from the chain's suffix sums.

Shaped potential (``design/MODEL.md``, "Open points"): only the component of each body's weight
perpendicular to the stance sole is scaled,

    V~ = sum_i m_i g [ mu_i cos(phi) (r_i . n) + sin(phi) (r_i . t) ] + m g y_heel,

``r_i`` the body's COM relative to the stance heel, ``n = u(phi)`` the sole's normal and
``t = (cos phi, sin phi)`` its direction; ``N~ = dV~/dq`` (all eight rows). ``V~`` is a function of
``q`` alone, so ``N~`` is the gradient of a valid potential in every contact phase, and ``mu = 1``
gives ``V~ = V``. Each body takes the ``mu`` of the joint just proximal to it: ``mu_1`` the stance
shank (ankle), ``mu_2`` the stance thigh and the hip mass (knee), ``mu_3`` the swing thigh (hip),
``mu_4`` the swing shank (swing knee), ``mu_5`` the swing foot (swing ankle); the stance foot keeps
``mu = 1``. In the chain's terms ``V~ - V = g cos(alpha_0) sum_k beta_k cos(alpha_k - alpha_0)`` with
``beta = b(mu) - b`` (:meth:`ShapingParams.pack`).

Coordinates: the paper writes (10) with a constant constraint matrix, the inertial frame at the
stance heel in the heel and flat phases and at the stance toe in the toe phase. The simulator's toe
phase uses heel coordinates with the toe pinned; the law is evaluated in the toe frame there (the
change of frame leaves ``M4``, ``M~4`` and ``V~`` unchanged, and the least-squares metric is that of
the toe frame), so it is the paper's law in every phase.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ArgumentError
from .kernels import JIT
from .kernels.layout import EXO_PAR, N_EXO_PAR, P_D, P_G, P_LF, X_BETA, X_DS, X_FIRST
from .kernels.linalg import cholesky_factor_from, cholesky_factor_into
from .model import FLAT, TOE, BipedParams, _gain_array

__all__ = ["INERTIA_KINDS", "ShapingParams", "scale_matrix"]

#: How the shaped inertia is built from the five factors k: "K1" (eq. 12) or "K2" (eq. 13).
INERTIA_KINDS = ("K1", "K2")

InertiaKind = Literal["K1", "K2"]

# the law's kernels may fuse multiply-adds (FMA): it halves the latency of the serial solves
_JIT_LAW = dict(JIT, fastmath={"contract"})


def scale_matrix(k: ArrayLike, kind: InertiaKind = "K1") -> NDArray[np.float64]:
    """The 5 x 5 factors that multiply M4 entry by entry: ``k[min(i, j)]`` (K1) or ``diag(k)``-only (K2)."""
    k = np.asarray(k, dtype=np.float64)
    if k.shape != (5,):
        raise ArgumentError(f"k must have shape (5,), got {k.shape}")
    if kind == "K1":
        i = np.arange(5)
        return k[np.minimum.outer(i, i)]
    if kind == "K2":
        S = np.ones((5, 5))
        S[np.diag_indices(5)] = k
        return S
    raise ArgumentError(f"inertia kind must be one of {INERTIA_KINDS}, got {kind!r}")


def _per_phase(name: str, value: ArrayLike) -> NDArray[np.float64]:
    arr = _gain_array(name, value).copy()  # (3, 5), finite; a copy, so the caller's array stays writable
    if np.any(arr <= 0):
        raise ArgumentError(f"{name} must be finite and > 0, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class ShapingParams:
    """The closed loop the exoskeleton shapes, per contact phase.

    :param k: inertia factors (5,) or (3, 5) per phase (heel, flat, toe), one per joint row of M4
        (:data:`~exo_gym.model.JOINTS` order); 1 = unshaped
    :param mu: potential factors mu_1..mu_5 (5,) or (3, 5); 1 = unshaped
    :param inertia: ``"K1"`` (eq. 12) or ``"K2"`` (eq. 13)
    """

    k: NDArray[np.float64] = field(default_factory=lambda: np.ones(5))
    mu: NDArray[np.float64] = field(default_factory=lambda: np.ones(5))
    inertia: InertiaKind = "K1"

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", _per_phase("k", self.k))
        object.__setattr__(self, "mu", _per_phase("mu", self.mu))
        if self.inertia not in INERTIA_KINDS:
            raise ArgumentError(f"inertia must be one of {INERTIA_KINDS}, got {self.inertia!r}")

    @classmethod
    def identity(cls) -> ShapingParams:
        """No shaping (u = 0)."""
        return cls()

    @property
    def is_identity(self) -> bool:
        return bool(np.all(self.k == 1.0) and np.all(self.mu == 1.0))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ShapingParams):
            return NotImplemented
        return self.inertia == other.inertia and np.array_equal(self.k, other.k) and np.array_equal(self.mu, other.mu)

    def __hash__(self) -> int:
        return hash((self.inertia, self.k.tobytes(), self.mu.tobytes()))

    def __repr__(self) -> str:
        return f"ShapingParams(inertia={self.inertia!r}, k={self.k.tolist()}, mu={self.mu.tolist()})"

    def scale(self, phase: int) -> NDArray[np.float64]:
        """(5, 5) factors of M4 in ``phase``."""
        return scale_matrix(self.k[phase], self.inertia)

    def pack(self, params: BipedParams) -> NDArray[np.float64]:
        """The (3, 32) settings the compiled law reads, one :data:`~exo_gym.kernels.layout.EXO_PAR` row
        per phase: the scale matrix minus 1, beta and the first scaled row."""
        contrib = _body_b(params)  # (7, 6)
        out = np.zeros((3, N_EXO_PAR))
        for ph in range(3):
            ds = self.scale(ph) - 1.0
            rows = np.flatnonzero(np.any(ds != 0.0, axis=1))
            mu_body = np.array([1.0, *self.mu[ph][:2], *self.mu[ph][1:]])  # foot, shank, thigh, hip, ...
            out[ph] = EXO_PAR.pack(ds=ds, beta=(mu_body - 1.0) @ contrib, first=rows[0] if rows.size else 5)
        return out


def _body_b(params: BipedParams) -> NDArray[np.float64]:
    """Each body's share m_i c_i (7, 6) of the chain constant b (order of :meth:`BipedParams.bodies`)."""
    return np.array([m * c for _, m, _, _, c in params.bodies()])


# ---------------------------------------------------------------------------------------------------
# compiled law


@nb.njit(**JIT)
def make_shaping_workspace():
    """Scratch of the law: (Mt (6, 6), vectors V (8, 6), 5 x 5 blocks B (4, 5, 5), M~ (8, 8))."""
    return np.empty((6, 6)), np.empty((8, 6)), np.empty((4, 5, 5)), np.empty((8, 8))


@nb.njit(**_JIT_LAW)
def shaped_terms_into(q, dq, p, trig, ep, ph, first, V, B):
    """V[0] (6,) = rows 2..7 of (C~ - C) q' + (N~ - N) with the settings ``ep[ph]``, from the trig
    values of :func:`dynamics_into` (``trig[0]`` cos alpha, ``trig[1]`` sin alpha, ``trig[2]`` alpha').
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
    reduced inertia (both as built by :func:`exo_gym.simulation.rhs_into`). Returns
    ``(status, residual^2)``: status 0 = ok, 1 = M~ (reduced) not positive definite, 2 = Mr not
    positive definite. ``ep`` (3, N_EXO_PAR) from :meth:`ShapingParams.pack`; Mt, V, B scratch from
    :func:`make_shaping_workspace`."""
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

