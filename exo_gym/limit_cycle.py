"""The limit cycle of a walk: the fixed point of the step-to-step (Poincaré) map and its Jacobian.

The Poincaré section is the state right after heel strike (and leg relabelling). Its free coordinates
are the 12 values ``(phi, theta_a..theta_sa, and their rates)`` (:func:`~exo_gym.simulation.state_to_reduced`);
the heel constraint fixes the others. ``P`` (:func:`poincare_map`) maps one post-impact state to the
next; a periodic gait is a fixed point ``x* = P(x*)``, locally exponentially stable when every eigenvalue
of ``dP/dx`` at ``x*`` lies inside the unit circle (paper §IV-A).

One solver, :func:`fixed_point`, with the two updates its callers use: ``"newton"`` (a fresh
finite-difference Jacobian at every iterate, :func:`poincare_jacobian`, least-squares steps, damped;
the nominal gait, :func:`exo_gym.gait.find_fixed_point`) and ``"broyden"`` (one Jacobian updated by the
secant of every step, :func:`broyden_update`; a trial's correction to its limit cycle,
:mod:`exo_gym.trial`). The Jacobian is taken by finite differences of whole steps (central: 24 steps;
one-sided: 12), or, cheaper, as an Arnoldi basis from directional differences (:func:`krylov_jacobian`,
what a trial's stability check uses).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError
from .model import BipedParams, HumanGains
from .simulation import Exo, SimOptions, reduced_to_state, simulate_step, state_to_reduced

__all__ = [
    "PRECISE",
    "FixedPoint",
    "KrylovJacobian",
    "broyden_update",
    "fixed_point",
    "krylov_jacobian",
    "poincare_jacobian",
    "poincare_map",
    "reduced_map",
]

#: Integrator settings of the fixed-point solve (tight, so that ||P(x*) - x*|| < 1e-8 is meaningful).
PRECISE = SimOptions(rtol=1e-10, atol=1e-11, record=False)


def poincare_map(
    state: NDArray[np.float64],
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    exo: Exo = None,
    options: SimOptions = PRECISE,
) -> NDArray[np.float64]:
    """P(x): the next post-impact state (16,), or NaNs when the step fails."""
    return simulate_step(state, params, gains, exo, options).state_post


def reduced_map(
    r: NDArray[np.float64],
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    exo: Exo = None,
    options: SimOptions = PRECISE,
) -> NDArray[np.float64]:
    """P in the free coordinates: (12,) -> (12,), NaNs when the step fails."""
    x = poincare_map(reduced_to_state(r), params, gains, exo, options)
    return np.concatenate([x[2:8], x[10:16]])  # NaNs pass through (state_to_reduced rejects them)


def poincare_jacobian(
    state: NDArray[np.float64],
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    exo: Exo = None,
    options: SimOptions = PRECISE,
    eps: float = 1e-5,
    central: bool = True,
    image: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """dP/dx (12, 12) in the free coordinates by finite differences (NaN where a perturbed step fell).

    :param eps: perturbation, relative to max(1, |x_i|)
    :param central: central differences (24 steps) or one-sided (12 steps, reusing ``image``)
    :param image: P(state) in reduced coordinates, if known (one-sided differences only)
    """
    r0 = state_to_reduced(state)
    J = np.empty((12, 12))
    if not central and image is None:
        image = reduced_map(r0, params, gains, exo, options)
    for i in range(12):
        h = eps * max(1.0, abs(r0[i]))
        e = np.zeros(12)
        e[i] = h
        fp = reduced_map(r0 + e, params, gains, exo, options)
        if central:
            fm = reduced_map(r0 - e, params, gains, exo, options)
            J[:, i] = (fp - fm) / (2 * h)
        else:
            J[:, i] = (fp - image) / h
    return J


def broyden_update(J: NDArray[np.float64], s: NDArray[np.float64], y: NDArray[np.float64], w: NDArray[np.float64]
                   ) -> NDArray[np.float64]:
    """Broyden's update of J (12, 12) so that J s = y, least change in the scaled coordinates r / w (w (12,))."""
    ws = s / w**2
    return J + np.outer(y - J @ s, ws) / float(s @ ws)


@dataclass(frozen=True)
class FixedPoint:
    """Where :func:`fixed_point` stopped.

    :param r: the last iterate (12,), free coordinates; ``F``: ``P(r) - r`` there, as the solver tracks it
    :param jacobian: dP/dr (12, 12) at ``r`` (``"newton"``: the finite-difference one, NaN before the
        first; ``"broyden"``: the updated approximation)
    :param residual: the caller's ``residual(r, F)``; ``converged``: below ``tol`` (and accepted)
    :param failure: why it stopped otherwise: ``"fell"`` (the map failed), ``"jacobian"`` (not finite),
        ``"singular"`` (no finite step), ``"diverged"``, ``"rejected"`` (``accept`` said no), ``"max_iter"``
    :param payload: what ``step`` returned with the last image (``"broyden"``: the converged step)
    :param iterations: corrections taken
    """

    r: NDArray[np.float64]
    F: NDArray[np.float64]
    jacobian: NDArray[np.float64]
    residual: float
    converged: bool
    failure: str | None
    payload: Any
    iterations: int


def fixed_point(
    r: NDArray[np.float64],
    F: NDArray[np.float64],
    step: Callable[[NDArray[np.float64]], tuple[NDArray[np.float64] | None, Any]],
    *,
    update: Literal["newton", "broyden"],
    jacobian: Callable[[NDArray[np.float64]], NDArray[np.float64]] | NDArray[np.float64],
    tol: float,
    max_iter: int,
    residual: Callable[[NDArray[np.float64], NDArray[np.float64]], float],
    damping: float | None = None,
    weights: NDArray[np.float64] | None = None,
    max_growth: float = math.inf,
    accept: Callable[[NDArray[np.float64], NDArray[np.float64]], bool] | None = None,
) -> FixedPoint:
    """Solve ``P(r) = r`` from ``r`` (12,) with ``F = P(r) - r`` (12,) known.

    :param step: ``r -> (P(r) (12,), payload)``, ``(None, payload)`` when the step fails
    :param update: ``"newton"``: ``jacobian`` is a callable ``r -> dP/dr`` evaluated at every iterate
        (the one at the solution is returned); the residual is tested before each correction
        ``(J - I) d = -F`` (least squares), scaled so that ``max |d[:6]| <= damping``.
        ``"broyden"``: ``jacobian`` is the starting matrix, updated (:func:`broyden_update`, ``weights``)
        with each correction ``(I - J) d = F``; the residual is tested after each, and a correction that
        grows it by more than ``max_growth`` stops the solve
    :param residual: ``(r, F) -> float``, the convergence measure; ``tol``: converged below it
    :param accept: ``(r, F) -> bool`` on a converged ``"broyden"`` iterate (False: ``failure="rejected"``)
    """
    if update == "newton":
        J = np.full((12, 12), np.nan)
        res = math.inf
        payload = None
        for k in range(max_iter):
            if k:
                image, payload = step(r)
                if image is None:
                    return FixedPoint(r, F, J, res, False, "fell", payload, k)
                F = image - r
            res = residual(r, F)
            J = jacobian(r)
            if res < tol:
                return FixedPoint(r, F, J, res, True, None, payload, k)
            if not np.all(np.isfinite(J)):
                return FixedPoint(r, F, J, res, False, "jacobian", payload, k)
            dr = np.linalg.lstsq(J - np.eye(12), -F, rcond=None)[0]
            if damping is not None:
                dr = min(1.0, damping / max(1e-300, float(np.max(np.abs(dr[:6]))))) * dr
            r = r + dr
        return FixedPoint(r, F, J, res, False, "max_iter", payload, max_iter)
    if update != "broyden":
        raise ArgumentError(f"update must be 'newton' or 'broyden', got {update!r}")
    J = np.asarray(jacobian)
    w = np.ones(12) if weights is None else weights
    res = math.nan
    for k in range(max_iter):
        try:
            d = np.linalg.solve(np.eye(12) - J, F)
        except np.linalg.LinAlgError:
            return FixedPoint(r, F, J, res, False, "singular", None, k)
        if not np.all(np.isfinite(d)):
            return FixedPoint(r, F, J, res, False, "singular", None, k)
        image, payload = step(r + d)
        if image is None:
            return FixedPoint(r, F, J, res, False, "fell", payload, k)
        F_new = image - r - d
        J = broyden_update(J, d, F_new - F + d, w)
        before, r, F = residual(r, F), r + d, F_new
        res = residual(r, F)
        if res > max_growth * before:
            return FixedPoint(r, F, J, res, False, "diverged", payload, k + 1)
        if res < tol:
            if accept is not None and not accept(r, F):
                return FixedPoint(r, F, J, res, False, "rejected", payload, k + 1)
            return FixedPoint(r, F, J, res, True, None, payload, k + 1)
    return FixedPoint(r, F, J, res, False, "max_iter", None, max_iter)


@dataclass(frozen=True)
class KrylovJacobian:
    """An Arnoldi approximation of dP/dx at ``state`` from directional finite differences.

    In the scaled free coordinates ``s = r / w`` (``w_i = max(1, |r_i|)``, the weights of
    :func:`poincare_jacobian`'s perturbations) ``J_s V = V H + h v e_m^T``, with ``V`` (12, m)
    orthonormal. ``matrix`` is the rank-m approximation ``W V H V^T W^-1`` (12, 12) of dP/dx.

    :param basis: V (12, m); ``hessenberg``: H (m, m); ``residual``: h, the norm of the part of
        ``J_s v_m`` outside the basis (0 when the basis is invariant or m = 12)
    :param weights: w (12,); ``steps``: perturbed steps taken (m); ``fell``: a perturbed step fell
    """

    basis: NDArray[np.float64]
    hessenberg: NDArray[np.float64]
    residual: float
    weights: NDArray[np.float64]
    steps: int
    fell: bool

    @property
    def ritz_values(self) -> NDArray[np.complex128]:
        """Eigenvalues of H (m,), sorted by decreasing modulus: the resolved eigenvalues of dP/dx."""
        e = np.linalg.eigvals(self.hessenberg) if self.steps else np.zeros(0, dtype=complex)
        return e[np.argsort(-np.abs(e))]

    @property
    def matrix(self) -> NDArray[np.float64]:
        V, w = self.basis, self.weights
        return (w[:, None] * (V @ self.hessenberg @ V.T)) / w[None, :]


def krylov_jacobian(
    state: NDArray[np.float64],
    image: NDArray[np.float64],
    start: NDArray[np.float64],
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    exo: Exo = None,
    options: SimOptions = PRECISE,
    eps: float = 1e-6,
    tol: float = 1e-3,
    max_dim: int = 12,
) -> KrylovJacobian:
    """Arnoldi on dP/dx at ``state`` from ``start`` with one perturbed step per dimension.

    :param state: (16,) post-impact state; ``image``: P(state) in free coordinates (12,)
    :param start: first direction (12,) in free coordinates (e.g. the residual P(x) - x)
    :param eps: perturbation size in the scaled coordinates (as :func:`poincare_jacobian`'s ``eps``)
    :param tol: stop when the part of ``J v_m`` outside the basis has norm <= ``tol``: the basis is
        then nearly invariant, and its Ritz values are eigenvalues of a matrix within ``tol`` of ``J_s``
        on it (eigenvalues whose modes ``start`` does not excite are not seen)
    :param max_dim: most perturbed steps (12 gives the full Jacobian in a rotated basis)
    """
    r0 = state_to_reduced(state)
    w = np.maximum(1.0, np.abs(r0))
    f0 = np.asarray(image, dtype=np.float64)
    V = np.zeros((12, max_dim + 1))
    H = np.zeros((max_dim + 1, max_dim))
    v = np.asarray(start, dtype=np.float64) / w
    nv = float(np.linalg.norm(v))
    if not np.isfinite(nv) or nv == 0.0:
        v = np.ones(12)
        nv = float(np.linalg.norm(v))
    V[:, 0] = v / nv
    m = 0
    h_last = 0.0
    while m < max_dim:
        f = reduced_map(r0 + eps * w * V[:, m], params, gains, exo, options)
        if not np.all(np.isfinite(f)):
            return KrylovJacobian(V[:, :m], H[:m, :m], math.inf, w, m + 1, True)
        u = (f - f0) / (eps * w)
        for _ in range(2):  # Gram-Schmidt, twice
            c = V[:, : m + 1].T @ u
            H[: m + 1, m] += c
            u = u - V[:, : m + 1] @ c
        h_last = float(np.linalg.norm(u))
        m += 1
        H[m, m - 1] = h_last
        if h_last <= tol or m == 12:
            break
        V[:, m] = u / h_last
    if m == 12:
        h_last = 0.0
    return KrylovJacobian(V[:, :m].copy(), H[:m, :m].copy(), h_last, w, m, False)
