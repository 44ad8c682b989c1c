"""The :class:`~exo_gym.biped.Biped`: the model's dynamics terms, contact constraints and impacts as a Python API.

Every method validates its input (shapes, finite values) and raises :class:`ValueError` naming the
problem; the work is done by the compiled kernels of :mod:`exo_gym.dynamics` and :mod:`exo_gym.contact`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import contact, dynamics
from .errors import ArgumentError
from .model import PHASES, BipedParams

__all__ = ["Biped"]


def _vec(x: ArrayLike, n: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (n,):
        raise ArgumentError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} must be finite, got {arr.tolist()}")
    return np.ascontiguousarray(arr)


def _phase(phase: str | int) -> int:
    if isinstance(phase, str):
        if phase not in PHASES:
            raise ArgumentError(f"unknown contact phase {phase!r}; expected one of {PHASES}")
        return PHASES.index(phase)
    if isinstance(phase, (int, np.integer)) and 0 <= int(phase) < 3:
        return int(phase)
    raise ArgumentError(f"unknown contact phase {phase!r}; expected one of {PHASES} or 0, 1, 2")


class Biped:
    """The 8-DOF planar human biped of ``design/MODEL.md``.

    ``q = (px, py, phi, theta_a, theta_k, theta_h, theta_sk, theta_sa)`` (8,): stance heel position
    [m], heel-ankle segment angle from the vertical, then the five joint angles [rad]. The dynamics
    are ``M(q) q'' + C(q, q') q' + N(q) + A^T lambda = tau``.

    :param params: bodies and environment; default :class:`~exo_gym.model.BipedParams` (MODEL.md's numbers)
    """

    #: Names of :meth:`points`' keys.
    POINTS = dynamics.POINT_NAMES

    def __init__(self, params: BipedParams | None = None) -> None:
        if params is not None and not isinstance(params, BipedParams):
            raise ArgumentError(f"params must be a BipedParams, got {type(params).__name__}")
        self.params = params or BipedParams()
        self._p = self.params.pack()

    def __repr__(self) -> str:
        return f"Biped({self.params!r})"

    @property
    def packed(self) -> NDArray[np.float64]:
        """The packed parameter vector the kernels read (a copy)."""
        return self._p.copy()

    # -- dynamics -----------------------------------------------------------------------------------
    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """M(q) (8, 8), symmetric positive definite."""
        return dynamics.mass_matrix(_vec(q, 8, "q"), self._p)

    def mass_matrix_derivative(self, q: ArrayLike) -> NDArray[np.float64]:
        """dM/dq (8, 8, 8); entry [k] is dM/dq_k."""
        return dynamics.mass_matrix_derivative(_vec(q, 8, "q"), self._p)

    def coriolis(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """C(q, dq) (8, 8) from the Christoffel symbols of M (so dM/dt - 2C is skew-symmetric)."""
        return dynamics.coriolis_matrix(_vec(q, 8, "q"), _vec(dq, 8, "dq"), self._p)

    def coriolis_vector(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """C(q, dq) dq (8,), by the closed form the simulator uses."""
        return dynamics.coriolis_vector(_vec(q, 8, "q"), _vec(dq, 8, "dq"), self._p)

    def gravity(self, q: ArrayLike) -> NDArray[np.float64]:
        """N(q) = dV/dq (8,)."""
        return dynamics.gravity(_vec(q, 8, "q"), self._p)

    def potential_energy(self, q: ArrayLike) -> float:
        """V(q) [J]."""
        return float(dynamics.potential_energy(_vec(q, 8, "q"), self._p))

    def kinetic_energy(self, q: ArrayLike, dq: ArrayLike) -> float:
        """T = 1/2 dq^T M(q) dq [J]."""
        return float(dynamics.kinetic_energy(_vec(q, 8, "q"), _vec(dq, 8, "dq"), self._p))

    def energy(self, q: ArrayLike, dq: ArrayLike) -> float:
        """T + V [J]."""
        return self.kinetic_energy(q, dq) + self.potential_energy(q)

    def points(self, q: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Named points (2,) [m]: heel, ankle, knee, hip, swing_knee, swing_ankle, swing_heel, toe,
        swing_toe and com (the whole body's centre of mass)."""
        pts = dynamics.points(_vec(q, 8, "q"), self._p)
        return {name: pts[i].copy() for i, name in enumerate(self.POINTS)}

    def swing_heel_jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """d(swing heel)/dq (2, 8)."""
        return dynamics.swing_heel_jacobian(_vec(q, 8, "q"), self._p)

    # -- contact --------------------------------------------------------------------------------------
    def constraint(self, q: ArrayLike, phase: str | int) -> NDArray[np.float64]:
        """a(q) (c,) of the phase ('heel', 'flat' or 'toe'); zero when the contact holds."""
        return contact.constraint_value(_vec(q, 8, "q"), _phase(phase), self._p)

    def constraint_jacobian(self, q: ArrayLike, phase: str | int) -> NDArray[np.float64]:
        """A(q) = da/dq (c, 8)."""
        return contact.constraint_jacobian(_vec(q, 8, "q"), _phase(phase), self._p)

    def constraint_forces(
        self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, phase: str | int
    ) -> NDArray[np.float64]:
        """lambda (c,) of (2)-(3) for the generalised torque ``tau`` (8,)."""
        q_, dq_, tau_ = _vec(q, 8, "q"), _vec(dq, 8, "dq"), _vec(tau, 8, "tau")
        ph = _phase(phase)
        M = dynamics.mass_matrix(q_, self._p)
        h = dynamics.coriolis_vector(q_, dq_, self._p)
        N = dynamics.gravity(q_, self._p)
        A = contact.constraint_jacobian(q_, ph, self._p)
        bias = contact.constraint_bias(q_, dq_, ph, self._p)
        return contact.multipliers(M, h, N, tau_, A, bias)

    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike, phase: str | int) -> NDArray[np.float64]:
        """q'' (8,) of the constrained dynamics in ``phase`` (the KKT solution of (1) with A q'' + A' dq = 0)."""
        q_, dq_, tau_ = _vec(q, 8, "q"), _vec(dq, 8, "dq"), _vec(tau, 8, "tau")
        lam = self.constraint_forces(q_, dq_, tau_, phase)
        A = self.constraint_jacobian(q_, phase)
        rhs = tau_ - self.coriolis_vector(q_, dq_) - self.gravity(q_) - A.T @ lam
        return np.linalg.solve(self.mass_matrix(q_), rhs)

    def foot_flat_impact(self, q: ArrayLike, dq: ArrayLike) -> NDArray[np.float64]:
        """dq+ (8,) when the sole lands: (I - M^-1 A^T (A M^-1 A^T)^-1 A) dq- with the flat-foot A."""
        return contact.foot_flat_impact(_vec(q, 8, "q"), _vec(dq, 8, "dq"), self._p)

    def heel_strike_impact(self, q: ArrayLike, dq: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(dq+ (8,), impulse (2,) [N s]) of the plastic swing-heel impact, before relabelling."""
        return contact.heel_strike_impact(_vec(q, 8, "q"), _vec(dq, 8, "dq"), self._p)

    @staticmethod
    def relabel(q: ArrayLike, dq: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Swap stance and swing legs; (px, py) and their rates become 0."""
        return contact.relabel(_vec(q, 8, "q"), _vec(dq, 8, "dq"))
