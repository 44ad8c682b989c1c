"""The exoskeleton's energy-shaping control law (paper eq. 10) and its shaping parameters.

This module holds the parameters (:class:`ShapingParams`, packed for the kernels by
:meth:`ShapingParams.pack`); the law itself is compiled in :mod:`exo_gym.kernels.shaping`.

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

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ArgumentError
from .kernels.layout import EXO_PAR, N_EXO_PAR
from .model import BipedParams, _gain_array

__all__ = ["INERTIA_KINDS", "ShapingParams", "scale_matrix"]

#: How the shaped inertia is built from the five factors k: "K1" (eq. 12) or "K2" (eq. 13).
INERTIA_KINDS = ("K1", "K2")

InertiaKind = Literal["K1", "K2"]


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
    """Each body's share m_i c_i (7, 6) of the chain constant b (order of
    :meth:`BipedParams.bodies <exo_gym.model.BipedParams.bodies>`)."""
    return np.array([m * c for _, m, _, _, c in params.bodies()])
