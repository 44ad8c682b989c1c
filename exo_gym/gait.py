"""The nominal gait: the passive limit cycle of a task (:mod:`exo_gym.limit_cycle`) and its figures.

:func:`nominal_gait` finds the fixed point ``x* = P(x*)`` of the step-to-step map by Newton's method
from a few converging steps (:func:`find_fixed_point`) and describes it (:class:`NominalGait`: period,
speed, cost, the eigenvalues of ``dP/dx`` at ``x*``; stable when all lie inside the unit circle).

Results are cached in memory and on disk (:mod:`exo_gym.caching`), keyed by the model, the gains, the
options and the package's model version, so a new process does not redo them. A disk entry is used
only when its checksum (over content and key) matches and one precise step returns its state; anything
else is recomputed and overwritten. An unusable folder means memory only.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .caching import ArrayStore, Memo
from .cost import step_cost
from .dynamics import points
from .errors import ExoGymError
from .limit_cycle import PRECISE, fixed_point, poincare_jacobian, reduced_map
from .model import BipedParams, HumanGains
from .simulation import Exo, SimOptions, StepResult, reduced_to_state, simulate_step, state_to_reduced

__all__ = [
    "MODEL_VERSION",
    "REFERENCE_POST_IMPACT",
    "STORE",
    "GaitNotFoundError",
    "NominalGait",
    "find_fixed_point",
    "nominal_gait",
    "step_length",
]

#: Bumped whenever a change alters simulated trajectories (invalidates the disk cache).
MODEL_VERSION = "1"

#: The reference limit cycle's post-impact state (MODEL.md), the Newton start for the default task.
REFERENCE_POST_IMPACT = np.array(
    [0, 0, -0.2377, 0.2496, -0.1616, 0.4708, -0.0321, -0.1897, 0, 0, -11.2512, 14.2761, -2.4606, 0.5191, -0.3481, -0.4007]
)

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
    the central-difference Jacobian (:func:`~exo_gym.limit_cycle.fixed_point`, ``update="newton"``,
    steps damped to 0.2 rad in the angles). Returns (x* (16,), dP/dx at x* (12, 12), ||P(x*) - x*||_inf).
    :raises GaitNotFoundError: when a step fails or Newton does not reach ``tol``.
    """
    x = np.asarray(guess, dtype=np.float64)
    for _ in range(settle_steps):
        res = simulate_step(x, params, gains, exo, options)
        if not res.ok:
            break
        x = res.state_post

    def step(r: NDArray[np.float64]) -> tuple[NDArray[np.float64] | None, None]:
        f = reduced_map(r, params, gains, exo, options)
        return (f if np.all(np.isfinite(f)) else None), None

    r = state_to_reduced(x)
    f, _ = step(r)
    fell = "the biped fell during the fixed-point search (no periodic gait near the guess)"
    if f is None:
        raise GaitNotFoundError(fell)
    sol = fixed_point(
        r, f - r, step, update="newton", tol=tol, max_iter=max_iter, damping=0.2,
        jacobian=lambda r: poincare_jacobian(reduced_to_state(r), params, gains, exo, options),
        residual=lambda r, F: float(np.max(np.abs(F))),
    )
    if sol.failure == "fell":
        raise GaitNotFoundError(fell)
    if sol.failure == "jacobian":
        raise GaitNotFoundError("a perturbed step fell while computing the Poincaré Jacobian")
    if not sol.converged:
        raise GaitNotFoundError(f"Newton did not converge: ||P(x) - x|| = {sol.residual:.3e} after {max_iter} iterations")
    return reduced_to_state(sol.r), sol.jacobian, sol.residual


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
#: The disk store of fixed points (:mod:`exo_gym.caching`), ``gait-<key>.npz``.
STORE = ArrayStore("gait", {"state": (16,), "jacobian": (12, 12), "residual": ()})

#: A cached fixed point is used only when one precise step returns it to within this (reduced coordinates).
CACHE_RETURN_TOL = 1e-6


def _returning_step(x: NDArray[np.float64], params: BipedParams, gains: HumanGains) -> StepResult | None:
    """The precise step from ``x`` if it returns to ``x`` (a stale or doctored entry does not), else None."""
    try:
        res = simulate_step(x, params, gains, None, PRECISE)
    except ValueError:  # not a valid post-impact state at all
        return None
    if not res.ok or np.max(np.abs(state_to_reduced(res.state_post) - state_to_reduced(x))) >= CACHE_RETURN_TOL:
        return None
    return res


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
    entry = STORE.load(key) if cache else None
    gait = None
    if entry is not None and np.all(np.isfinite(entry["state"])):
        x, J, resid = entry["state"], entry["jacobian"], float(entry["residual"])
        res = _returning_step(x, params, gains)
        if res is not None:
            gait = _describe(x, J, resid, res, params, gains)
    if gait is None:
        x, J, resid = find_fixed_point(guess, params, gains)
        gait = _describe(x, J, resid, simulate_step(x, params, gains, None, PRECISE), params, gains)
        if cache:
            STORE.save(key, {"state": x, "jacobian": J, "residual": resid})
    if cache:
        _MEMORY[key] = gait
    return gait
