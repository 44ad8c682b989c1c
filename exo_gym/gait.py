"""The nominal gait: the fixed point of the step-to-step (Poincaré) map and its stability.

The Poincaré section is the state right after heel strike (and leg relabelling). Its free coordinates
are the 12 values ``(phi, theta_a..theta_sa, and their rates)`` (:func:`state_to_reduced`); the heel
constraint fixes the others. ``P`` maps one post-impact state to the next; the gait is a fixed point
``x* = P(x*)`` found by Newton's method from a few converging steps, and it is locally exponentially
stable when every eigenvalue of ``dP/dx`` at ``x*`` lies inside the unit circle (paper §IV-A). The
Jacobian is taken by finite differences of whole steps (central by default: 24 steps), or, cheaper,
as an Arnoldi basis from directional differences (:func:`krylov_jacobian`, what a trial uses).

Results are cached in memory and on disk (:func:`~exo_gym.caching.user_cache_dir`), keyed by the
model, the gains, the options and the package's model version, so a new process does not redo them.
A disk entry is used only when its checksum (over content and key) matches and one precise step
returns its state; anything else is recomputed and overwritten. An unusable folder means memory only.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .caching import CacheWarning, user_cache_dir, writable_dir
from .cost import step_cost
from .dynamics import points
from .errors import ExoGymError
from .memo import Memo
from .model import BipedParams, HumanGains
from .simulation import (
    Exo,
    SimOptions,
    StepResult,
    reduced_to_state,
    simulate_step,
    state_to_reduced,
)

__all__ = [
    "MODEL_VERSION",
    "REFERENCE_POST_IMPACT",
    "GaitNotFoundError",
    "KrylovJacobian",
    "NominalGait",
    "find_fixed_point",
    "krylov_jacobian",
    "nominal_gait",
    "poincare_jacobian",
    "poincare_map",
    "step_length",
]

#: Bumped whenever a change alters simulated trajectories (invalidates the disk cache).
MODEL_VERSION = "1"

#: The reference limit cycle's post-impact state (MODEL.md), the Newton start for the default task.
REFERENCE_POST_IMPACT = np.array(
    [0, 0, -0.2377, 0.2496, -0.1616, 0.4708, -0.0321, -0.1897, 0, 0, -11.2512, 14.2761, -2.4606, 0.5191, -0.3481, -0.4007]
)

#: Integrator settings of the fixed-point solve (tight, so that ||P(x*) - x*|| < 1e-8 is meaningful).
PRECISE = SimOptions(rtol=1e-10, atol=1e-11, record=False)


class GaitNotFoundError(ExoGymError, RuntimeError):
    """No periodic gait was found for these parameters (the biped fell, or Newton did not converge)."""


def step_length(result: StepResult, params: BipedParams) -> float:
    """Distance along the ground between the step's two heel contacts [m]."""
    s = params.slope
    heel_strike = result.state_pre  # toe-phase coordinates: the origin is the stance toe
    sw = points(heel_strike[:8], params.pack())[6]
    # the toe sits at -lf (cos s, sin s) from the step's first heel contact
    d = sw - params.lf * np.array([np.cos(s), np.sin(s)])
    return float(np.hypot(d[0], d[1]))


def poincare_map(
    state: NDArray[np.float64],
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    exo: Exo = None,
    options: SimOptions = PRECISE,
) -> NDArray[np.float64]:
    """P(x): the next post-impact state (16,), or NaNs when the step fails."""
    return simulate_step(state, params, gains, exo, options).state_post


def _reduced_map(r, params, gains, exo, options):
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
        image = _reduced_map(r0, params, gains, exo, options)
    for i in range(12):
        h = eps * max(1.0, abs(r0[i]))
        e = np.zeros(12)
        e[i] = h
        fp = _reduced_map(r0 + e, params, gains, exo, options)
        if central:
            fm = _reduced_map(r0 - e, params, gains, exo, options)
            J[:, i] = (fp - fm) / (2 * h)
        else:
            J[:, i] = (fp - image) / h
    return J


def find_fixed_point(
    guess: NDArray[np.float64],
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    exo: Exo = None,
    options: SimOptions = PRECISE,
    tol: float = 1e-10,
    max_iter: int = 12,
    settle_steps: int = 12,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Newton's method on P(x) - x = 0 in the 12 free coordinates.

    Walks ``settle_steps`` steps first (a stable gait converges toward x*), then iterates Newton with
    the central-difference Jacobian. Returns (x* (16,), dP/dx at x* (12, 12), ||P(x*) - x*||_inf).
    :raises GaitNotFoundError: when a step fails or Newton does not reach ``tol``.
    """
    x = np.asarray(guess, dtype=np.float64)
    for _ in range(settle_steps):
        res = simulate_step(x, params, gains, exo, options)
        if not res.ok:
            break
        x = res.state_post
    r = state_to_reduced(x)
    J = np.full((12, 12), np.nan)
    resid = np.inf
    for _ in range(max_iter):
        f = _reduced_map(r, params, gains, exo, options)
        if not np.all(np.isfinite(f)):
            raise GaitNotFoundError("the biped fell during the fixed-point search (no periodic gait near the guess)")
        F = f - r
        resid = float(np.max(np.abs(F)))
        J = poincare_jacobian(reduced_to_state(r), params, gains, exo, options)
        if resid < tol:
            break
        if not np.all(np.isfinite(J)):
            raise GaitNotFoundError("a perturbed step fell while computing the Poincaré Jacobian")
        dr = np.linalg.lstsq(J - np.eye(12), -F, rcond=None)[0]
        # damp large steps (stay inside the basin of the heel-strike event sequence)
        scale = min(1.0, 0.2 / max(1e-300, float(np.max(np.abs(dr[:6])))))
        r = r + scale * dr
    else:
        raise GaitNotFoundError(f"Newton did not converge: ||P(x) - x|| = {resid:.3e} after {max_iter} iterations")
    return reduced_to_state(r), J, resid


@dataclass(frozen=True)
class NominalGait:
    """A periodic gait (the Poincaré fixed point) and its figures.

    :param state: (16,) post-impact state x* = P(x*), px = py = 0
    :param period: step period T [s]
    :param speed: mean walking speed along the ground, step_length / T [m/s]
    :param step_length: distance between successive heel contacts [m]
    :param eigenvalues: (12,) eigenvalues of dP/dx at x*, sorted by decreasing modulus
    :param jacobian: (12, 12) dP/dx at x*
    :param residual: ||P(x*) - x*||_inf
    :param cost: cost (11) of the step, sum_j integral tau_h_j^2 dt / (T (m g l)^2)
    :param cost_per_joint: (5,) the same per joint
    :param phase_durations: (3,) heel, flat and toe durations [s]
    """

    state: NDArray[np.float64]
    period: float
    speed: float
    step_length: float
    eigenvalues: NDArray[np.complex128]
    jacobian: NDArray[np.float64]
    residual: float
    cost: float
    cost_per_joint: NDArray[np.float64]
    phase_durations: NDArray[np.float64]
    params: BipedParams
    gains: HumanGains

    @property
    def max_abs_eigenvalue(self) -> float:
        return float(np.max(np.abs(self.eigenvalues)))

    @property
    def stable(self) -> bool:
        """Every |eigenvalue| < 1."""
        return self.max_abs_eigenvalue < 1.0

    def summary(self) -> str:
        return (
            f"period {self.period:.5f} s, speed {self.speed:.4f} m/s, step length {self.step_length:.4f} m, "
            f"cost J {self.cost:.5f}, max |eig| {self.max_abs_eigenvalue:.4f} "
            f"({'stable' if self.stable else 'UNSTABLE'}), residual {self.residual:.1e}"
        )


def _describe(x, J, resid, res: StepResult, params, gains) -> NominalGait:
    eig = np.linalg.eigvals(J)
    eig = eig[np.argsort(-np.abs(eig))]
    T = res.duration
    L = step_length(res, params)
    per_joint = step_cost(res, params)
    return NominalGait(
        state=x,
        period=T,
        speed=L / T,
        step_length=L,
        eigenvalues=eig,
        jacobian=J,
        residual=resid,
        cost=float(per_joint.sum()),
        cost_per_joint=per_joint,
        phase_durations=np.diff(res.phase_times),
        params=params,
        gains=gains,
    )


_MEMORY: Memo[NominalGait] = Memo("nominal gait")  # by _key(params, gains, guess)
_WARNED: set[str] = set()

#: A cached fixed point is used only when one precise step returns it to within this (reduced coordinates).
CACHE_RETURN_TOL = 1e-6


def _warn_once(folder: Path | None, why: str) -> None:
    if str(folder) not in _WARNED:
        _WARNED.add(str(folder))
        msg = f"exo_gym: gait cache {folder}: {why}; gaits are cached in memory only"
        warnings.warn(msg, CacheWarning, stacklevel=3)


def _checksum(key: str, state: NDArray[np.float64], jacobian: NDArray[np.float64], residual: float) -> str:
    h = hashlib.sha256(key.encode())
    for a in (state, jacobian, np.float64(residual)):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def _load_entry(path: Path, key: str) -> tuple[NDArray[np.float64], NDArray[np.float64], float] | None:
    """(state, jacobian, residual) of a cache entry, or None when it is missing, unreadable or not this key's."""
    try:
        with np.load(path, allow_pickle=False) as d:
            x, J, resid, digest = d["state"], d["jacobian"], d["residual"], str(d["checksum"])
    except Exception:  # truncated, empty or foreign files raise EOFError, BadZipFile, KeyError, ValueError...
        return None
    shapes_ok = x.shape == (16,) and J.shape == (12, 12) and resid.shape == ()
    if not shapes_ok or any(a.dtype != np.float64 for a in (x, J, resid)) or not np.all(np.isfinite(x)):
        return None
    if digest != _checksum(key, x, J, float(resid)):
        return None
    return x, J, float(resid)


def _returning_step(x: NDArray[np.float64], params: BipedParams, gains: HumanGains) -> StepResult | None:
    """The precise step from ``x`` if it returns to ``x`` (a stale or doctored entry does not), else None."""
    try:
        res = simulate_step(x, params, gains, None, PRECISE)
    except ValueError:  # not a valid post-impact state at all
        return None
    if not res.ok or np.max(np.abs(state_to_reduced(res.state_post) - state_to_reduced(x))) >= CACHE_RETURN_TOL:
        return None
    return res


def _save_entry(path: Path, key: str, x: NDArray[np.float64], J: NDArray[np.float64], resid: float) -> None:
    """Write atomically: a temporary file in the same folder, fsync, rename; no temporary left on failure."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, state=x, jacobian=J, residual=np.float64(resid), checksum=_checksum(key, x, J, resid))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _key(params: BipedParams, gains: HumanGains, guess: NDArray[np.float64]) -> str:
    blob = json.dumps(
        {
            "v": MODEL_VERSION,
            "params": [float(getattr(params, f)) for f in params.__dataclass_fields__],
            "gains": gains.key(),
            "guess": np.round(guess, 12).tolist(),
            "opts": [PRECISE.rtol, PRECISE.atol, PRECISE.h_max],
        }
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def nominal_gait(
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    guess: NDArray[np.float64] | None = None,
    cache: bool = True,
) -> NominalGait:
    """The passive gait (no exoskeleton torque) of the biped under the human PD, found and cached.

    :param guess: start of the search (16,), default the reference cycle's post-impact state
    :param cache: use the memory and disk caches
    :raises GaitNotFoundError: when there is no stable walking near the guess
    """
    params = params or BipedParams()
    gains = gains or HumanGains()
    guess = REFERENCE_POST_IMPACT if guess is None else np.asarray(guess, dtype=np.float64)
    key = _key(params, gains, guess)
    if cache and key in _MEMORY:
        return _MEMORY[key]
    folder = user_cache_dir() if cache else None
    if cache and not writable_dir(folder):
        _warn_once(folder, "not a writable folder")
        folder = None
    path = None if folder is None else folder / f"gait-{key}.npz"
    entry = None if path is None else _load_entry(path, key)
    gait = None
    if entry is not None:
        x, J, resid = entry
        res = _returning_step(x, params, gains)
        if res is not None:
            gait = _describe(x, J, resid, res, params, gains)
    if gait is None:
        x, J, resid = find_fixed_point(guess, params, gains)
        gait = _describe(x, J, resid, simulate_step(x, params, gains, None, PRECISE), params, gains)
        if path is not None:
            try:
                _save_entry(path, key, x, J, resid)
            except OSError as e:
                _warn_once(folder, f"cannot write ({e})")
    if cache:
        _MEMORY[key] = gait
    return gait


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
        f = _reduced_map(r0 + eps * w * V[:, m], params, gains, exo, options)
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
