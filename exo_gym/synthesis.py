"""Controller synthesis: human PD set-points (and gains) that give a stable periodic passive gait.

The unknowns are the 12 free post-impact coordinates ``r`` (:func:`exo_gym.simulation.state_to_reduced`)
and a chosen subset of the human controller's per-phase entries (``HumanGains.pack()``, (3, 15) rows of
Kp, Kd, theta_bar for heel, flat and toe; :class:`Free`). The equations are the periodicity
``P(r) - r = 0`` (12) and optionally a speed target ``speed - v* = 0`` (1). The system is
underdetermined, so each Newton step is the minimum-norm least-squares step: the smallest joint change
of the free coordinates and the controller (set-points in rad, gains relative to their current value)
that closes the linearised residual. Where the gait exists with the controller as it is, this mostly
moves the state; the controller moves where the orbit would otherwise be lost or a speed is asked for.
The result is path dependent (the solutions form a manifold): a task is defined by its path from today's.

Tasks far from today's are reached by numerical continuation (:func:`continuation`): a homotopy
``lam in [0, 1]`` moves the body, slope, fixed gains and speed target from a solved task to the new
one in small steps, each solved by chord Newton (the Jacobian is kept between steps and refreshed when
convergence slows) from a secant predictor. Where a fixed point exists but is unstable,
:func:`stabilise` lowers the spectral radius of dP/dx by gradient steps in free gains, re-solving the
fixed point after each change.

Every function returns a :class:`Solution` or raises :class:`SynthesisError` with the reason.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError, ExoGymError
from .gait import step_length
from .model import BipedParams, HumanGains
from .simulation import SimOptions, reduced_to_state, simulate_step, state_to_reduced
from .validation import positive

__all__ = [
    "CONTINUATION",
    "Free",
    "Homotopy",
    "Solution",
    "SynthesisError",
    "continuation",
    "evaluate",
    "per_phase_pack",
    "setpoint_indices",
    "start_solution",
    "gain_indices",
    "solve",
    "stabilise",
]

#: Integrator settings of the synthesis (map error ~1e-10; shipped states are polished at PRECISE).
CONTINUATION = SimOptions(rtol=1e-8, atol=1e-9, record=False)

N_R = 12
_KP, _KD, _SP = 0, 5, 10  # column offsets in HumanGains.pack()


class SynthesisError(ExoGymError, RuntimeError):
    """No stable periodic gait was found for the task (the message says why)."""


def setpoint_indices(phases: tuple[int, ...] = (0, 1, 2)) -> tuple[int, ...]:
    """Flat indices into the (3, 15) gain pack of the set-points theta_bar of ``phases`` (5 each)."""
    return tuple(p * 15 + _SP + j for p in phases for j in range(5))


def gain_indices(joints: tuple[int, ...], kind: str = "kp", phases: tuple[int, ...] = (0, 1, 2)) -> tuple[int, ...]:
    """Flat indices of Kp (``kind="kp"``) or Kd (``"kd"``) of ``joints`` (0..4) in ``phases``."""
    if kind not in ("kp", "kd"):
        raise ArgumentError(f"kind must be 'kp' or 'kd', got {kind!r}")
    off = _KP if kind == "kp" else _KD
    return tuple(p * 15 + off + j for p in phases for j in joints)


@dataclass(frozen=True)
class Free:
    """Which controller entries the synthesis may change: flat indices into the (3, 15) gain pack.

    Set-points are changed in rad, gains relative to their value (a unit step doubles a gain).
    """

    indices: tuple[int, ...] = setpoint_indices()

    def __post_init__(self) -> None:
        idx = np.asarray(self.indices)
        if idx.ndim != 1 or np.any(idx < 0) or np.any(idx >= 45) or len(set(self.indices)) != len(self.indices):
            raise ArgumentError(f"Free.indices must be distinct integers in [0, 45), got {self.indices!r}")

    def scales(self, pack: NDArray[np.float64]) -> NDArray[np.float64]:
        """Unit of each free entry: 1 rad for set-points, the entry's magnitude for gains."""
        flat = pack.ravel()
        return np.array([1.0 if i % 15 >= _SP else max(abs(flat[i]), 1e-3) for i in self.indices])


@dataclass(frozen=True)
class Solution:
    """A periodic passive gait and the controller that makes it.

    :param state: (16,) post-impact state x* = P(x*)
    :param params: body and slope
    :param gains: the human controller, per phase (3, 5) fields
    :param residual: ||P(x*) - x*||_inf at :data:`CONTINUATION` options
    :param period: step period [s]
    :param speed: step length / period [m/s]
    :param step_length: distance between heel contacts [m]
    :param max_abs_eig: spectral radius of dP/dx (forward differences)
    """

    state: NDArray[np.float64]
    params: BipedParams
    gains: HumanGains
    residual: float
    period: float
    speed: float
    step_length: float
    max_abs_eig: float

    @property
    def stable(self) -> bool:
        return self.max_abs_eig < 1.0


def _gains_from_pack(pack: NDArray[np.float64]) -> HumanGains:
    pack = pack.reshape(3, 15)
    return HumanGains(kp=pack[:, :5].copy(), kd=pack[:, 5:10].copy(), setpoint=pack[:, 10:].copy())


def per_phase_pack(gains: HumanGains) -> NDArray[np.float64]:
    """(3, 15) rows (Kp, Kd, theta_bar) of ``gains`` with single-set fields broadcast to 3 phases."""
    return np.hstack([np.broadcast_to(np.asarray(getattr(gains, n), float), (3, 5)) for n in ("kp", "kd", "setpoint")])


def evaluate(
    r: NDArray[np.float64], params: BipedParams, pack: NDArray[np.float64], options: SimOptions = CONTINUATION
) -> tuple[NDArray[np.float64], float, float, float]:
    """One step from reduced state ``r`` (12,) with gain pack (3, 15).

    :returns: (P(r) (12,), NaN when the step fails; period [s]; speed [m/s]; step length [m])
    """
    gains = _gains_from_pack(pack)
    res = simulate_step(reduced_to_state(r), params, gains, None, options)
    if not res.ok:
        return np.full(N_R, np.nan), np.nan, np.nan, np.nan
    L = step_length(res, params)
    return state_to_reduced(res.state_post), res.duration, L / res.duration, L


def _residual(w, params, pack0, free, scales, target_speed, options):
    pack = pack0.ravel().copy()
    pack[list(free.indices)] += scales * w[N_R:]
    if np.any(pack.reshape(3, 15)[:, :10] < 0):
        return np.full(N_R + (target_speed is not None), np.nan), pack
    f, T, v, _ = evaluate(w[:N_R], params, pack, options)
    F = f - w[:N_R]
    if target_speed is not None:
        F = np.append(F, v - target_speed)
    return F, pack


def _jacobian(w, F0, params, pack0, free, scales, target_speed, options, eps=1e-6):
    J = np.empty((F0.size, w.size))
    for i in range(w.size):
        h = eps * max(1.0, abs(w[i]))
        e = np.zeros(w.size)
        e[i] = h
        J[:, i] = (_residual(w + e, params, pack0, free, scales, target_speed, options)[0] - F0) / h
    return J


def solve(
    state: NDArray[np.float64],
    params: BipedParams,
    gains: HumanGains,
    free: Free = Free(),
    target_speed: float | None = None,
    tol: float = 1e-10,
    max_iter: int = 12,
    jacobian: NDArray[np.float64] | None = None,
    options: SimOptions = CONTINUATION,
) -> tuple[Solution, NDArray[np.float64]]:
    """Minimum-norm Newton for a fixed point and free controller entries.

    :param state: (16,) post-impact guess
    :param gains: the controller; its ``free`` entries are the start of the search
    :param target_speed: walking speed to meet [m/s], or None for no speed equation
    :param jacobian: a previous (12 [+1], 12 + k) Jacobian to start chord iterations with
    :returns: (the solution, the last Jacobian for the next solve)
    :raises SynthesisError: when a step falls or the residual does not reach ``tol``
    """
    if target_speed is not None:
        target_speed = positive("target_speed [m/s]", target_speed)
    pack0 = per_phase_pack(gains)
    scales = free.scales(pack0)
    k = len(free.indices)
    w = np.concatenate([state_to_reduced(state), np.zeros(k)])
    J = jacobian
    F, _ = _residual(w, params, pack0, free, scales, target_speed, options)
    if not np.all(np.isfinite(F)):
        raise SynthesisError("the biped falls from the start guess")
    norm = float(np.max(np.abs(F)))
    fresh, it = False, 0
    while norm >= tol and it < max_iter:
        if J is None or J.shape != (F.size, w.size):
            J, fresh = _jacobian(w, F, params, pack0, free, scales, target_speed, options), True
            if not np.all(np.isfinite(J)):
                raise SynthesisError("a perturbed step fell while computing the synthesis Jacobian")
        dw = np.linalg.lstsq(J, -F, rcond=None)[0]
        dw *= min(1.0, 0.1 / max(1e-300, float(np.max(np.abs(dw)))))  # stay inside the step's event sequence
        Fn, _ = _residual(w + dw, params, pack0, free, scales, target_speed, options)
        normn = float(np.max(np.abs(Fn))) if np.all(np.isfinite(Fn)) else np.inf
        if normn > 0.2 * norm and not fresh:  # chord iteration slows: refresh the Jacobian and retry
            J = None
            continue
        if not np.isfinite(normn):
            raise SynthesisError("the biped fell during the Newton iteration")
        w, F, norm, fresh, it = w + dw, Fn, normn, False, it + 1
    if norm >= tol:
        raise SynthesisError(f"Newton did not converge: residual {norm:.2e} after {max_iter} iterations")
    pack = pack0.ravel().copy()
    pack[list(free.indices)] += scales * w[N_R:]
    pack = pack.reshape(3, 15)
    f, T, v, L = evaluate(w[:N_R], params, pack, options)
    J = _jacobian(w, F, params, pack0, free, scales, target_speed, options)  # fresh, at the solution
    if not np.all(np.isfinite(J)):
        raise SynthesisError("a perturbed step fell at the solution (the gait is at the edge of falling)")
    eig = np.linalg.eigvals(J[:N_R, :N_R] + np.eye(N_R))
    sol = Solution(
        state=reduced_to_state(w[:N_R]),
        params=params,
        gains=_gains_from_pack(pack),
        residual=norm,
        period=T,
        speed=v,
        step_length=L,
        max_abs_eig=float(np.max(np.abs(eig))),
    )
    return sol, J


@dataclass(frozen=True)
class Homotopy:
    """A path from a solved task (``lam = 0``) to a new one (``lam = 1``).

    :param at: ``lam -> (params, gain pack (3, 15), target speed or None)``; the pack's free entries
        are ignored (they come from the previous continuation point)
    :param free: the controller entries the synthesis changes
    """

    at: Callable[[float], tuple[BipedParams, NDArray[np.float64], float | None]]
    free: Free = Free()


def _merge(pack: NDArray[np.float64], free_values: NDArray[np.float64], free: Free) -> HumanGains:
    flat = np.asarray(pack, float).ravel().copy()
    flat[list(free.indices)] = free_values
    return _gains_from_pack(flat)


def continuation(
    start: Solution,
    path: Homotopy,
    step: float = 0.1,
    min_step: float = 0.01,
    max_step: float | None = None,
    on_step: Callable[[float, Solution], None] | None = None,
) -> Solution:
    """Follow the gait from ``start`` along ``path`` to ``lam = 1`` (adaptive steps, secant predictor).

    :param step: first step in lam; halved on a failed solve down to ``min_step``, grown by 1.5 after
        a quick one up to ``max_step`` (default ``step``)
    :param on_step: called with (lam, solution) after every accepted point
    :raises SynthesisError: when the step would have to drop below ``min_step`` (the reason names lam)
    """
    max_step = step if max_step is None else max_step
    free = path.free
    idx = list(free.indices)
    lam, sol, prev, J = 0.0, start, None, None
    h = step
    while lam < 1.0 - 1e-12:
        h = min(h, 1.0 - lam)
        new = lam + h
        params, pack, target = path.at(new)
        x_guess, f_guess = sol.state, per_phase_pack(sol.gains).ravel()[idx]
        if prev is not None:  # secant predictor from the last two points
            (lam0, s0) = prev
            a = h / (lam - lam0)
            x_guess = sol.state + a * (sol.state - s0.state)
            f_guess = f_guess + a * (f_guess - per_phase_pack(s0.gains).ravel()[idx])
        try:
            new_sol, J = solve(x_guess, params, _merge(pack, f_guess, free), free, target, jacobian=J)
        except SynthesisError as err:
            J = None
            h /= 2
            if h < min_step:
                raise SynthesisError(f"continuation stopped at lam = {lam:.3f} of 1: {err}") from err
            continue
        prev, sol, lam = (lam, sol), new_sol, new
        h = min(max_step, 1.5 * h)
        if on_step is not None:
            on_step(lam, sol)
    return sol


def stabilise(
    sol: Solution,
    groups: list[tuple[int, ...]],
    free: Free = Free(),
    target: float = 0.9,
    max_iter: int = 8,
    rel_step: float = 0.15,
    target_speed: float | None = None,
) -> Solution:
    """Lower the spectral radius of dP/dx below ``target`` by scaling groups of gains.

    Each group (flat indices into the gain pack) is multiplied by one factor; after every change the
    fixed point is re-solved with the ``free`` entries (set-points), so each candidate is a periodic
    gait (at ``target_speed`` [m/s] when given). Steepest descent on max |eig| with finite-difference
    gradients and backtracking.
    :raises SynthesisError: when no stable gait is reached
    """
    if not groups:
        raise ArgumentError("groups must name at least one group of gain indices")

    def with_factors(base: Solution, factors: NDArray[np.float64]) -> Solution:
        pack = per_phase_pack(base.gains).ravel().copy()
        for g, f in zip(groups, factors):
            pack[list(g)] *= f
        return solve(base.state, base.params, _gains_from_pack(pack), free, target_speed)[0]

    best = sol
    for _ in range(max_iter):
        if best.max_abs_eig < target:
            return best
        d = 0.03
        grad = np.zeros(len(groups))
        for i in range(len(groups)):
            f = np.ones(len(groups))
            f[i] += d
            try:
                grad[i] = (with_factors(best, f).max_abs_eig - best.max_abs_eig) / d
            except SynthesisError:
                grad[i] = np.inf  # that direction falls: do not go there
        grad = np.where(np.isfinite(grad), grad, 0.0)
        if not np.any(grad):
            break
        direction = -grad / np.max(np.abs(grad))
        for alpha in (rel_step, rel_step / 3, rel_step / 9):
            try:
                cand = with_factors(best, np.clip(1.0 + alpha * direction, 0.2, 5.0))
            except SynthesisError:
                continue
            if cand.max_abs_eig < best.max_abs_eig:
                best = cand
                break
        else:
            break
    if best.max_abs_eig >= 1.0:
        raise SynthesisError(f"no stable gait: max |eig| {best.max_abs_eig:.3f} after stabilising the other gains")
    return best


def start_solution(params: BipedParams | None = None, gains: HumanGains | None = None) -> Solution:
    """Today's task (MODEL.md, slope 0.095, ``HumanGains()``) solved at :data:`CONTINUATION` options."""
    from .gait import nominal_gait

    params = params or BipedParams()
    gains = gains or HumanGains()
    g = nominal_gait(params, gains)
    return solve(g.state, params, _gains_from_pack(per_phase_pack(gains)), Free(()))[0]
