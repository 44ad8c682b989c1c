"""One walking trial with the exoskeleton on: the unit that optimisers evaluate (paper §III-C, §IV-C).

:func:`evaluate` runs a strategy's parameter vector through the shaping law (10): it checks that
the closed-loop inertia ``M~`` is positive definite at the start (and the simulator checks it at
every accepted step), walks from the nominal gait or a given state, scores the cost (11)
(:mod:`exo_gym.cost`) of the converged step and checks stability with the Poincaré map, as its
protocol says (``config``, a :class:`~exo_gym.trial_config.TrialConfig`; default the paper's). With
``method="newton"`` (the default) the walk stops once the step-to-step map is in its linear regime
and Newton's method finds the limit cycle, whose step is scored; stability comes from an Arnoldi
basis of the Jacobian there (:func:`exo_gym.limit_cycle.krylov_jacobian`). ``method="fixed"`` walks
``n_steps`` steps (10, as in the paper), scores the last and takes a one-sided finite-difference
Jacobian (12 extra steps). Either way a trial that would fall within ``n_steps`` falls. It never
raises for a bad outcome: a fall, an unstable gait, an indefinite ``M~`` or a saturated actuator
make an infeasible :class:`TrialResult` with a reason and a graded score.

Score (what an optimiser maximises): ``-J / J_passive`` when feasible (the passive gait scores -1,
a 30 % torque reduction -0.7). An infeasible trial scores ``-1 - P`` with a penalty graded by how
far it got, so it is always worse than the passive gait and never flat. The constants are one
scoring policy, :data:`SCORING` (a :class:`ScoringPolicy`; defaults shown):

* saturated more than allowed, otherwise fine:  ``P = 0.25 + 0.25 * share``            (0.25 .. 0.5)
* walked every step but unstable:               ``P = 1 + (rho - 1) / rho``, rho = max|eig|  (1 .. 2)
* fell (or M~ indefinite) during the walk:       ``P = 2 + (1 - progress)``               (2 .. 3)
  (progress = completed steps plus the fraction of the failing step, at most 0.999, over ``n_steps``;
  a perturbed step of the stability check that falls: ``P = 2 + 0.001``)
* M~ indefinite at the start:                    ``P = 3 + v / (1 + v)``, ``v = -lambda_min(M~) / lambda_min(M)``
                                                                                       (3 .. 4)
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .caching import Memo
from .cost import step_cost
from .dynamics import mass_matrix
from .errors import ArgumentError, ArgumentTypeError, SimulationError
from .gait import nominal_gait, step_length
from .kernels.outcomes import NOT_PD
from .limit_cycle import broyden_update, fixed_point, krylov_jacobian, poincare_jacobian
from .metabolic import MetabolicCost, metabolic_cost
from .model import BipedParams, HumanGains
from .shaping import ShapingParams
from .simulation import Exo, SimOptions, StepResult, reduced_to_state, simulate_step, state_to_reduced
from .strategies import Strategy, get_strategy
from .tasks import Task
from .trial_config import METHODS, SATURATION, TrialConfig
from .validation import one_of, real_array, show

__all__ = ["DEFAULT_CONFIG", "SCORING", "ScoringPolicy", "TrialResult", "evaluate", "passive_trial"]

@dataclass(frozen=True)
class ScoringPolicy:
    """The graded penalty ``P`` of an infeasible trial (its score is ``-1 - P``); see the module docstring.

    :param saturated, saturated_per_share: ``P = saturated + saturated_per_share * share``
    :param unstable: ``P = unstable + (rho - 1) / rho``
    :param fell: ``P = fell + (1 - progress)``; ``perturbed_fell`` is added at full progress
    :param step_fraction_max: the failing step's fraction counted toward progress, at most this
    :param not_positive_definite: ``P = not_positive_definite + v / (1 + v)``
    """

    saturated: float = 0.25
    saturated_per_share: float = 0.25
    unstable: float = 1.0
    fell: float = 2.0
    perturbed_fell: float = 1e-3
    step_fraction_max: float = 0.999
    not_positive_definite: float = 3.0

    def saturated_score(self, share: float) -> float:
        return -1.0 - (self.saturated + self.saturated_per_share * share)

    def unstable_score(self, rho: float) -> float:
        return -1.0 - (self.unstable + (rho - 1.0) / rho)

    def fell_score(self, completed: int, step_fraction: float, n_steps: int) -> float:
        progress = (completed + min(step_fraction, self.step_fraction_max)) / n_steps
        return -1.0 - (self.fell + (1.0 - progress))

    def perturbed_fell_score(self) -> float:
        return -1.0 - (self.fell + self.perturbed_fell)

    def not_positive_definite_score(self, ratio: float) -> float:
        """``ratio = lambda_min(M~) / lambda_min(M) <= 0``, so ``v = -ratio``."""
        v = -ratio
        return -1.0 - (self.not_positive_definite + v / (1.0 + v))


#: The scoring policy of every trial.
SCORING = ScoringPolicy()

#: ``"newton"``: the transient ends when ``max_i |P(x)_i - x_i| / max(1, |x_i|)`` (free coordinates) is below this.
SETTLE_TOL = 0.05
#: ``"newton"``: the scored step is the limit cycle's when its start returns to within this (same norm).
FIXED_POINT_TOL = 1e-6
#: ``"newton"``: the Arnoldi basis of the Jacobian stops when the part of ``J v`` outside it is below this.
KRYLOV_TOL = 1e-4
#: ``"newton"``: most Newton (chord) corrections; beyond them the trial is walked as ``"fixed"``.
MAX_NEWTON = 10
#: Finite-difference perturbation of the Poincaré Jacobian (relative to max(1, |x_i|)), at trial tolerance.
FD_EPS = 1e-6

@dataclass(frozen=True, eq=False)
class TrialResult:
    """The record of one trial. Costs are the paper's (11), dimensionless.

    :param score: what an optimiser maximises: -cost/passive_cost if feasible, else the graded penalty
    :param feasible: walked every step, stable, M~ positive definite, saturation within the allowance
    :param outcome: one of ``"ok", "saturated", "unstable", "fell", "not_positive_definite"``
    :param reason: a sentence (``"ok"`` when feasible)
    :param cost: J of the last step (NaN if it was not completed); ``cost_per_joint`` (5,)
    :param passive_cost: J of the passive gait (same task, options and steps); ``passive_cost_per_joint`` (5,)
    :param reduction: 1 - cost / passive_cost; ``reduction_per_joint`` (5,)
    :param period: last step's duration [s]; ``speed`` [m/s]; ``step_length`` [m]
    :param eigenvalues: of the Poincaré Jacobian (12,), complex, by decreasing modulus (NaN if not run).
        ``"fixed"``: all 12, one-sided differences at the start of the scored step. ``"newton"``: the
        Ritz values of an Arnoldi basis (:func:`~exo_gym.limit_cycle.krylov_jacobian`) at the start of the
        scored step, the limit cycle (or step ``n_steps``'s start when the trial was walked as
        "fixed"); entries the basis does not resolve are NaN
    :param max_abs_eigenvalue: max |eigenvalue| over the resolved ones (NaN if not run)
    :param max_abs_u: max |u_j| applied in the last step [N m] (5,); ``max_request_u`` before saturation
    :param saturation_share: share of the last step's time with a joint at the bound
    :param matching_residual: RMS over the last step of the law's matching residual [N m]
    :param metabolic: the last step's metabolic cost (:mod:`exo_gym.metabolic`), None if it was not
        completed; ``passive_metabolic`` the passive gait's
    :param steps_completed: steps that ended in heel strike (of ``n_steps``; all of them when the trial
        converged: the steps it did not walk would repeat the limit cycle)
    :param final_state: post-impact state after the last completed step (16,) (a warm start)
    :param shaping: the controller settings; ``params_by_name`` the strategy's parameters by name
    :param series: the last step's time series: ``t`` (n,), ``phase`` (n,), ``tau_h`` (n, 5),
        ``u`` (n, 5), ``q``, ``dq`` (n, 8) (empty arrays if it was not completed)
    :param wall_time: seconds this trial took
    :param method: how the scored step was found (:data:`~exo_gym.trial_config.METHODS`)
    :param steps_walked: every step simulated, perturbed ones included (the trial's cost)
    :param converged: the scored step starts on the limit cycle (``fixed_point_residual`` below
        :data:`FIXED_POINT_TOL`): the remaining steps of ``n_steps`` would repeat it
    :param fixed_point_residual: ``max_i |P(x)_i - x_i| / max(1, |x_i|)`` of the scored step's start x
        (free coordinates; NaN if it was not completed)
    """

    score: float
    feasible: bool
    outcome: str
    reason: str
    cost: float
    cost_per_joint: NDArray[np.float64]
    passive_cost: float
    passive_cost_per_joint: NDArray[np.float64]
    reduction: float
    reduction_per_joint: NDArray[np.float64]
    period: float
    speed: float
    step_length: float
    eigenvalues: NDArray[np.complex128]
    max_abs_eigenvalue: float
    max_abs_u: NDArray[np.float64]
    max_request_u: NDArray[np.float64]
    saturation_share: float
    matching_residual: float
    metabolic: MetabolicCost | None
    passive_metabolic: MetabolicCost
    steps_completed: int
    n_steps: int
    final_state: NDArray[np.float64]
    shaping: ShapingParams
    params_by_name: dict[str, float]
    series: dict[str, NDArray[np.float64]] = field(repr=False)
    wall_time: float = 0.0
    method: str = "fixed"
    steps_walked: int = 0
    converged: bool = False
    fixed_point_residual: float = math.nan

    def summary(self) -> str:
        head = f"score {self.score:.4f}, {'feasible' if self.feasible else 'infeasible'} ({self.reason})"
        if math.isfinite(self.cost):
            head += (
                f", J {self.cost:.5f} vs passive {self.passive_cost:.5f} (reduction {100 * self.reduction:.1f} %)"
                f", period {self.period:.4f} s, max |eig| {self.max_abs_eigenvalue:.3f}, max |u| {self.max_abs_u.max():.1f} N m"
            )
        return head

    def as_info(self) -> dict[str, Any]:
        """Scalars and names only (a Gymnasium info dict), with stable keys and Python types and no NaN
        (Gymnasium compares infos with ``==``): a cost that was not measured because the trial fell is
        ``inf`` (its reduction ``-inf``); other quantities that were not measured (the step was not
        completed, or the stability check was off) are ``-1.0``."""

        def measured(v: float, missing: float = -1.0) -> float:
            return float(v) if math.isfinite(v) else missing

        return {
            "cost": measured(self.cost, math.inf),
            "passive_cost": float(self.passive_cost),
            "reduction": measured(self.reduction, -math.inf),
            "feasible": bool(self.feasible),
            "outcome": self.outcome,
            "reason": self.reason,
            "max_abs_eigenvalue": measured(self.max_abs_eigenvalue),
            "period": measured(self.period),
            "speed": measured(self.speed),
            "step_length": measured(self.step_length),
            "max_abs_u": measured(float(np.max(self.max_abs_u))),
            "saturation_share": measured(self.saturation_share),
            "matching_residual": measured(self.matching_residual),
            "metabolic_cost": measured(self.metabolic.per_kg_m if self.metabolic else math.nan),
            "metabolic_energy": measured(self.metabolic.total if self.metabolic else math.nan),
            "passive_metabolic_cost": float(self.passive_metabolic.per_kg_m),
            "steps_completed": int(self.steps_completed),
            "params": dict(self.params_by_name),
        }


def _series(step: StepResult | None) -> dict[str, NDArray[np.float64]]:
    if step is None or step.record.shape[0] == 0:
        return {"t": np.zeros(0), "phase": np.zeros(0), "tau_h": np.zeros((0, 5)), "u": np.zeros((0, 5)),
                "q": np.zeros((0, 8)), "dq": np.zeros((0, 8))}
    s = step.states
    return {"t": step.times.copy(), "phase": step.field("phase").copy(), "tau_h": step.tau_h.copy(),
            "u": step.u.copy(), "q": s[:, :8].copy(), "dq": s[:, 8:].copy()}


def _min_eig_ratio(state: NDArray[np.float64], shaping: ShapingParams, params: BipedParams) -> float:
    """lambda_min(M~) / lambda_min(M) at the start state (heel phase settings)."""
    M = mass_matrix(state[:8], params.pack())
    S = np.ones((8, 8))
    S[3:, 3:] = shaping.scale(0)
    return float(np.linalg.eigvalsh(S * M)[0] / np.linalg.eigvalsh(M)[0])


def _residual(r: NDArray[np.float64], image: NDArray[np.float64]) -> float:
    """max_i |P(x)_i - x_i| / max(1, |x_i|) in free coordinates (the trial's convergence measure)."""
    return float(np.max(np.abs(image - r) / np.maximum(1.0, np.abs(r))))


@dataclass
class _Walk:
    """What :func:`_walk` found: the scored step (recorded) or the failed one, and the stability figures.

    ``fail``: (index, failed step, last completed step or None); ``eigenvalues`` None when not run."""

    last: StepResult | None = None
    fail: tuple[int, StepResult, StepResult | None] | None = None
    eigenvalues: NDArray[np.complex128] | None = None
    perturbed_fell: bool = False
    steps_walked: int = 0
    converged: bool = False
    residual: float = math.nan


class _Stepper:
    """simulate_step for one trial's task and controller, counting the steps."""

    def __init__(self, params: BipedParams, gains: HumanGains, exo: Exo, fast: SimOptions, recorded: SimOptions):
        self.params, self.gains, self.exo, self.fast, self.recorded = params, gains, exo, fast, recorded
        self.count = 0

    def __call__(self, x: NDArray[np.float64], record: bool = False) -> StepResult:
        self.count += 1
        return simulate_step(x, self.params, self.gains, self.exo, self.recorded if record else self.fast)


def _walk_on(step: _Stepper, w: _Walk, x: NDArray[np.float64], first: int, n_steps: int,
             prev: StepResult | None) -> tuple[NDArray[np.float64], StepResult | None]:
    """Walk steps ``first .. n_steps - 1`` from ``x``, the last one recorded (``w.fail`` set on a fall).
    Returns (start of the last step, last step)."""
    for i in range(first, n_steps):
        s = step(x, record=i == n_steps - 1)
        if not s.ok:
            w.fail = (i, s, prev)
            return x, None
        if i < n_steps - 1:
            x = s.state_post
        prev = s
    return x, prev


def _full_check(step: _Stepper, w: _Walk, x: NDArray[np.float64], last: StepResult, stability: bool) -> None:
    """The scored step is ``last`` (from ``x``); the one-sided 12-step Jacobian at ``x`` (method "fixed")."""
    r, image = state_to_reduced(x), state_to_reduced(last.state_post)
    w.last, w.residual = last, _residual(r, image)
    w.converged = w.residual < FIXED_POINT_TOL
    if stability:
        J = poincare_jacobian(x, step.params, step.gains, step.exo, step.fast, eps=FD_EPS, central=False, image=image)
        step.count += 12
        if np.all(np.isfinite(J)):
            eig = np.linalg.eigvals(J)
            w.eigenvalues = eig[np.argsort(-np.abs(eig))]
        else:
            w.perturbed_fell = True


def _walk(x0: NDArray[np.float64], params: BipedParams, gains: HumanGains, exo: Exo, fast: SimOptions,
          recorded: SimOptions, n_steps: int, stability: bool, method: str, jacobian0: NDArray[np.float64]
          ) -> _Walk:
    """Walk a trial from ``x0``: its scored step, or the step that failed, and the stability figures.

    ``"fixed"``: ``n_steps`` steps, the last scored, the 12-step Jacobian at its start. ``"newton"``:
    walk until the residual is below :data:`SETTLE_TOL` (within ``n_steps``; otherwise as "fixed"),
    then Newton (Broyden) steps ``x <- x + (I - J)^-1 (P(x) - x)``, each a recorded step, from
    ``J = jacobian0`` (the passive gait's, (12, 12)) updated with the transient's secants, until the
    residual is below :data:`FIXED_POINT_TOL`: that step is the limit cycle's and is scored, and the
    eigenvalues are an Arnoldi basis's at its start (:func:`~exo_gym.limit_cycle.krylov_jacobian`). An
    unstable limit cycle, or a Newton step that falls or does not converge, hands over to "fixed"
    walking of the remaining steps, so a trial that would fall within ``n_steps`` still falls."""
    step = _Stepper(params, gains, exo, fast, recorded)
    w = _Walk()

    def done() -> _Walk:
        w.steps_walked = step.count
        return w

    x, prev = x0, None
    history: list[NDArray[np.float64]] = []  # the transient's free coordinates x_0, x_1, ...
    for i in range(n_steps):
        s = step(x, record=i == n_steps - 1)  # the last step of n_steps may be the scored one
        if not s.ok:
            w.fail = (i, s, prev)
            return done()
        r, image = state_to_reduced(x), state_to_reduced(s.state_post)
        history.append(r)
        if method == "newton" and _residual(r, image) < SETTLE_TOL:
            break
        if i == n_steps - 1:  # "fixed", or "newton" that never settled: score step n
            _full_check(step, w, x, s, stability)
            return done()
        x, prev = s.state_post, s
    history.append(image)

    def krylov(x: NDArray[np.float64], image: NDArray[np.float64]) -> NDArray[np.complex128] | None:
        """The resolved eigenvalues at x (12,), NaN-padded; None when a perturbed step fell."""
        K = krylov_jacobian(x, image, history[-1] - history[-2], params, gains, exo, fast, eps=FD_EPS, tol=KRYLOV_TOL)
        step.count += K.steps
        if K.fell:
            return None
        return np.concatenate([K.ritz_values, np.full(12 - K.steps, np.nan + 0j)])

    def hand_over() -> _Walk:
        """Walk the steps after step i as "fixed" would (step n, recorded already, if i was the last)."""
        start, last = _walk_on(step, w, s.state_post, i + 1, n_steps, s) if i < n_steps - 1 else (x, s)
        if last is not None:
            r0, r1 = state_to_reduced(start), state_to_reduced(last.state_post)
            w.last, w.residual = last, _residual(r0, r1)
            if stability:
                w.eigenvalues = krylov(start, r1)
                w.perturbed_fell = w.eigenvalues is None
        return done()

    # the transient has settled at x (step i, image P(x)): Newton (Broyden) to the limit cycle, each
    # correction a recorded step, from the passive gait's Jacobian updated with the last secants
    scale = np.maximum(1.0, np.abs(r))
    J = jacobian0
    for k in range(max(0, len(history) - 4), len(history) - 2):  # the last secants, nearest the cycle
        J = broyden_update(J, history[k + 1] - history[k], history[k + 2] - history[k + 1], scale)

    def corrected(r: NDArray[np.float64]) -> tuple[NDArray[np.float64] | None, StepResult]:
        sc = step(reduced_to_state(r), record=True)
        return (state_to_reduced(sc.state_post) if sc.ok else None), sc

    found: list[NDArray[np.complex128] | None] = []

    def stable(r: NDArray[np.float64], F: NDArray[np.float64]) -> bool:
        """The limit cycle is scored unless it is unstable (then the walk itself decides: it may fall)."""
        eig = krylov(reduced_to_state(r), r + F) if stability else None
        found.append(eig)
        return eig is None or np.nanmax(np.abs(eig)) < 1.0

    # a correction that doubles the residual diverges: no limit cycle near (the walk may still
    # converge elsewhere, or fall)
    sol = fixed_point(r, image - r, corrected, update="broyden", jacobian=J, weights=scale, tol=FIXED_POINT_TOL,
                      max_iter=MAX_NEWTON, residual=lambda r, F: _residual(r, r + F), max_growth=2.0, accept=stable)
    if not sol.converged:
        return hand_over()
    w.last, w.residual, w.converged = sol.payload, sol.residual, True
    w.eigenvalues, w.perturbed_fell = found[-1], stability and found[-1] is None
    return done()


_PASSIVE: Memo[tuple[NDArray[np.float64], float, MetabolicCost]] = Memo("passive trial")


def passive_trial(
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    n_steps: int = 10,
    options: SimOptions | None = None,
    guess: ArrayLike | None = None,
    method: str = "newton",
) -> tuple[float, NDArray[np.float64], MetabolicCost]:
    """(J, J per joint (5,), metabolic cost) of the passive gait's scored step, walked like a trial
    (from the nominal gait, searched from ``guess``, same options and ``method``), cached per task."""
    params = BipedParams() if params is None else params
    gains = HumanGains() if gains is None else gains
    options = SimOptions(u_max=SATURATION) if options is None else options
    method = one_of("method", method, METHODS)
    start = None if guess is None else np.asarray(guess, dtype=np.float64).tobytes()
    key = (params, gains.key(), n_steps, options, method, start)  # the search's start changes the gait's last digits

    def walk_passive() -> tuple[NDArray[np.float64], float, MetabolicCost]:
        fast = dataclasses.replace(options, record=False)
        gait = nominal_gait(params, gains, guess=guess)
        w = _walk(gait.state, params, gains, None, fast, dataclasses.replace(options, record=True), n_steps, False,
                  method, gait.jacobian)
        if w.last is None:
            raise SimulationError(f"the passive gait fails as a trial: {w.fail[1].reason if w.fail else 'no step'}")
        per_joint = step_cost(w.last, params)
        return per_joint, float(per_joint.sum()), metabolic_cost(w.last, params)

    per_joint, total, metabolic = _PASSIVE.get(key, walk_passive)
    return total, per_joint.copy(), metabolic


#: The paper's trial protocol (the default of :func:`evaluate`).
DEFAULT_CONFIG = TrialConfig()


def _state(name: str, value: ArrayLike) -> NDArray[np.float64]:
    """A post-impact state (16,) = (q, dq): finite, the stance heel at rest at the origin."""
    state = real_array(name, value, (16,))
    if np.any(state[[0, 1, 8, 9]] != 0.0):
        raise ArgumentError(f"{name}[0, 1, 8, 9] (the stance heel's position and velocity) must be 0, "
                            f"got {state[[0, 1, 8, 9]].tolist()}")
    return state


def evaluate(
    strategy: Strategy | str | int,
    x: ArrayLike | None = None,
    *,
    task: Task | None = None,
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    start: ArrayLike | None = None,
    guess: ArrayLike | None = None,
    config: TrialConfig = DEFAULT_CONFIG,
) -> TrialResult:
    """Run one trial of ``strategy`` at parameters ``x`` (physical units, :attr:`Strategy.names <exo_gym.strategies.Strategy.names>`).

    :param strategy: a :class:`~exo_gym.strategies.Strategy`, or a registered name / Table II number
    :param x: the free parameters (default: the strategy's default, no shaping)
    :param task: the task (:class:`exo_gym.tasks.Task`: its bodies, gains and gait search start); or
        give ``params``, ``gains`` (default :class:`~exo_gym.model.BipedParams`, :class:`~exo_gym.model.HumanGains`) and ``guess``
    :param start: post-impact state (16,) to walk from (default: the task's nominal gait)
    :param guess: where the search for the nominal gait of ``params`` / ``gains`` starts (16,)
        (default the reference cycle's post-impact state)
    :param config: the trial's protocol (:class:`~exo_gym.trial_config.TrialConfig`: method, steps,
        saturation, stability check, integrator options), checked when it was made
    :raises ArgumentError: for invalid values (shape, NaN, out of bounds, unknown strategy, ``task``
        with ``params``, ``gains`` or ``guess``); :class:`~exo_gym.errors.ArgumentTypeError` for arguments of the wrong
        kind (a string or bool for a number, ...); never for a bad outcome
    """
    t_start = time.perf_counter()
    strategy = get_strategy(strategy)
    x = strategy.default if x is None else strategy.check(x)
    shaping = strategy.to_shaping(x)
    if not isinstance(config, TrialConfig):
        raise ArgumentTypeError(f"config must be an exo_gym.trial_config.TrialConfig, got {type(config).__name__} {show(config)}")
    if task is not None:
        if not isinstance(task, Task):
            raise ArgumentTypeError(f"task must be an exo_gym.tasks.Task, got {type(task).__name__} {show(task)}")
        given = [n for n, v in (("params", params), ("gains", gains), ("guess", guess)) if v is not None]
        if given:
            raise ArgumentError(f"give either task= or {'/'.join(given)}=, not both (the task has its own)")
        params, gains, guess = task.params, task.gains, task.guess
    else:
        for name, value, cls in (("params", params, BipedParams), ("gains", gains, HumanGains)):
            if value is not None and not isinstance(value, cls):
                raise ArgumentTypeError(f"{name} must be an exo_gym.{cls.__name__}, got {type(value).__name__} {show(value)}")
        if guess is not None:
            guess = _state("guess", guess)
    params = BipedParams() if params is None else params
    gains = HumanGains() if gains is None else gains
    n_steps, u_max, method = config.n_steps, config.u_max, config.method
    max_saturation_share, stability = config.max_saturation_share, config.stability
    fast = dataclasses.replace(config.options, u_max=u_max, record=False)
    recorded = dataclasses.replace(config.options, u_max=u_max, record=True)
    passive, passive_joint, passive_metabolic = passive_trial(params, gains, n_steps, fast, guess, method)
    x0 = nominal_gait(params, gains, guess=guess).state if start is None else _state("start", start)

    common = {
        "passive_cost": passive,
        "passive_cost_per_joint": passive_joint,
        "passive_metabolic": passive_metabolic,
        "n_steps": int(n_steps),
        "shaping": shaping,
        "params_by_name": strategy.named(x),
    }

    def result(score, outcome, reason, steps_completed, last, final_state, eig=None, **extra) -> TrialResult:
        """The record; the step figures are the last step's when it ended in heel strike, else NaN."""
        nan5 = np.full(5, np.nan)
        done = last is not None and last.ok
        cost_j = step_cost(last, params) if done else nan5
        length = step_length(last, params) if done else math.nan
        T = last.duration if done else math.nan
        return TrialResult(
            score=float(score),
            feasible=outcome == "ok",
            outcome=outcome,
            reason=reason,
            cost=float(cost_j.sum()),
            cost_per_joint=cost_j,
            reduction=float(1.0 - cost_j.sum() / passive),
            reduction_per_joint=1.0 - cost_j / passive_joint,
            period=float(T),
            speed=float(length / T),
            step_length=float(length),
            eigenvalues=np.full(12, np.nan, dtype=complex) if eig is None else eig,
            max_abs_eigenvalue=math.nan if eig is None else float(np.nanmax(np.abs(eig))),
            max_abs_u=last.u_abs_max if last is not None else nan5,
            max_request_u=last.u_request_max if last is not None else nan5,
            saturation_share=float(last.saturated_time / T) if done else math.nan,
            matching_residual=float(np.sqrt(last.residual_sq / T)) if done else math.nan,
            metabolic=metabolic_cost(last, params) if done else None,
            steps_completed=steps_completed,
            final_state=final_state,
            series=_series(last if done else None),
            wall_time=time.perf_counter() - t_start,
            method=method,
            **common,
            **extra,
        )

    ratio = _min_eig_ratio(x0, shaping, params)
    if ratio <= 0.0:
        return result(SCORING.not_positive_definite_score(ratio), "not_positive_definite",
                      "closed-loop inertia M~ not positive definite at the start", 0, None, np.full(16, np.nan))

    w = _walk(x0, params, gains, shaping, fast, recorded, n_steps, stability, method,
              nominal_gait(params, gains, guess=guess).jacobian)
    extra = {"steps_walked": w.steps_walked, "converged": w.converged, "fixed_point_residual": w.residual}
    if w.fail is not None:
        i, step, prev = w.fail
        T_ref = prev.duration if prev is not None else nominal_gait(params, gains, guess=guess).period
        outcome = "not_positive_definite" if step.code == NOT_PD else "fell"
        final = prev.state_post if prev is not None else np.full(16, np.nan)
        return result(SCORING.fell_score(i, step.duration / T_ref, n_steps), outcome, f"step {i + 1} of {n_steps}: {step.reason}", i, step, final,
                      **extra)
    last = w.last
    assert last is not None
    eig = w.eigenvalues
    if w.perturbed_fell:
        return result(SCORING.perturbed_fell_score(), "fell", "a perturbed step fell in the Poincaré stability check", n_steps,
                      last, last.state_post, **extra)
    if eig is not None:
        rho = float(np.nanmax(np.abs(eig)))
        if rho >= 1.0:
            return result(SCORING.unstable_score(rho), "unstable", f"unstable gait: max |eigenvalue| {rho:.3f} >= 1",
                          n_steps, last, last.state_post, eig, **extra)
    share = float(last.saturated_time / last.duration)
    if share > max_saturation_share:
        return result(SCORING.saturated_score(share), "saturated",
                      f"exoskeleton saturated {100 * share:.1f} % of the step (|u| > {u_max:g} N m)",
                      n_steps, last, last.state_post, eig, **extra)
    return result(-float(step_cost(last, params).sum()) / passive, "ok", "ok", n_steps, last, last.state_post, eig,
                  **extra)
