"""One walking trial with the exoskeleton on: the unit that optimisers evaluate (paper §III-C, §IV-C).

:func:`evaluate` runs a strategy's parameter vector through the shaping law (10): it checks that
the closed-loop inertia ``M~`` is positive definite at the start (and the simulator checks it at
every accepted step), walks ``n_steps`` steps (10, as in the paper) from the nominal gait or a given
state, takes the cost (11) of the last, converged step, and checks stability with the Poincaré map
(a one-sided finite-difference Jacobian, 12 extra steps). It never raises for a bad outcome: a fall,
an unstable gait, an indefinite ``M~`` or a saturated actuator make an infeasible
:class:`TrialResult` with a reason and a graded score.

Score (what an optimiser maximises): ``-J / J_passive`` when feasible (the passive gait scores -1,
a 30 % torque reduction -0.7). An infeasible trial scores ``-1 - P`` with a penalty graded by how
far it got, so it is always worse than the passive gait and never flat:

* saturated more than allowed, otherwise fine:  ``P = 0.25 + 0.25 * share``            (0.25 .. 0.5)
* walked every step but unstable:               ``P = 1 + (rho - 1) / rho``, rho = max|eig|  (1 .. 2)
* fell (or M~ indefinite) during the walk:       ``P = 2 + (1 - progress)``               (2 .. 3)
  (progress = completed steps plus the fraction of the failing step, over ``n_steps``)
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

from ._validation import boolean, integer, real, real_array
from .dynamics import mass_matrix
from .gait import nominal_gait, poincare_jacobian, step_length
from .metabolic import MetabolicCost, metabolic_cost
from .model import BipedParams, HumanGains
from .shaping import ShapingParams
from .simulation import NOT_PD, SimOptions, StepResult, simulate_step, state_to_reduced
from .strategies import Strategy, get_strategy

__all__ = ["MAX_STEPS", "SATURATION", "TrialResult", "evaluate", "passive_trial"]

#: The paper's exoskeleton torque bound per joint [N m].
SATURATION = 50.0
#: The most steps one trial may walk (``n_steps``): ten times the paper's 10 (a trial's time grows with its steps).
MAX_STEPS = 100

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
    :param eigenvalues: of the Poincaré Jacobian at the converged state (12,), complex (NaN if not run)
    :param max_abs_eigenvalue: max |eigenvalue| (NaN if not run)
    :param max_abs_u: max |u_j| applied in the last step [N m] (5,); ``max_request_u`` before saturation
    :param saturation_share: share of the last step's time with a joint at the bound
    :param matching_residual: RMS over the last step of the law's matching residual [N m]
    :param metabolic: the last step's metabolic cost (:mod:`exo_gym.metabolic`), None if it was not
        completed; ``passive_metabolic`` the passive gait's
    :param steps_completed: steps that ended in heel strike (of ``n_steps``)
    :param final_state: post-impact state after the last completed step (16,) (a warm start)
    :param shaping: the controller settings; ``params_by_name`` the strategy's parameters by name
    :param series: the last step's time series: ``t`` (n,), ``phase`` (n,), ``tau_h`` (n, 5),
        ``u`` (n, 5), ``q``, ``dq`` (n, 8) (empty arrays if it was not completed)
    :param wall_time: seconds this evaluation took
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


def _step_cost(step: StepResult, params: BipedParams) -> NDArray[np.float64]:
    return step.tau_h_sq / (step.duration * params.mgl**2)


def _series(step: StepResult | None) -> dict[str, NDArray[np.float64]]:
    if step is None or step.record.shape[0] == 0:
        return {"t": np.zeros(0), "phase": np.zeros(0), "tau_h": np.zeros((0, 5)), "u": np.zeros((0, 5)),
                "q": np.zeros((0, 8)), "dq": np.zeros((0, 8))}
    s = step.states
    return {"t": step.times.copy(), "phase": step.record[:, 1].copy(), "tau_h": step.tau_h.copy(),
            "u": step.u.copy(), "q": s[:, :8].copy(), "dq": s[:, 8:].copy()}


def _min_eig_ratio(state: NDArray[np.float64], shaping: ShapingParams, params: BipedParams) -> float:
    """lambda_min(M~) / lambda_min(M) at the start state (heel phase settings)."""
    M = mass_matrix(state[:8], params.pack())
    S = np.ones((8, 8))
    S[3:, 3:] = shaping.scale(0)
    return float(np.linalg.eigvalsh(S * M)[0] / np.linalg.eigvalsh(M)[0])


_PASSIVE: dict[tuple, tuple[NDArray[np.float64], float, MetabolicCost]] = {}


def passive_trial(
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    n_steps: int = 10,
    options: SimOptions | None = None,
    guess: ArrayLike | None = None,
) -> tuple[float, NDArray[np.float64], MetabolicCost]:
    """(J, J per joint (5,), metabolic cost) of the passive gait's last step, walked like a trial
    (from the nominal gait, searched from ``guess``, same options), cached per task."""
    params = BipedParams() if params is None else params
    gains = HumanGains() if gains is None else gains
    options = SimOptions(u_max=SATURATION) if options is None else options
    key = (params, gains.key(), n_steps, options)
    if key not in _PASSIVE:
        x = nominal_gait(params, gains, guess=guess).state
        last = None
        for i in range(n_steps):
            opts = dataclasses.replace(options, record=True) if i == n_steps - 1 else options
            last = simulate_step(x, params, gains, None, opts)
            if not last.ok:
                raise RuntimeError(f"the passive gait fails as a trial: {last.reason}")
            x = last.state_post
        per_joint = _step_cost(last, params)
        _PASSIVE[key] = (per_joint, float(per_joint.sum()), metabolic_cost(last, params))
    per_joint, total, metabolic = _PASSIVE[key]
    return total, per_joint.copy(), metabolic


def evaluate(
    strategy: Strategy | str | int,
    x: ArrayLike | None = None,
    *,
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    start: ArrayLike | None = None,
    n_steps: int = 10,
    u_max: float = SATURATION,
    max_saturation_share: float = 0.0,
    stability: bool = True,
    options: SimOptions | None = None,
    guess: ArrayLike | None = None,
) -> TrialResult:
    """Run one trial of ``strategy`` at parameters ``x`` (physical units, :attr:`Strategy.names`).

    :param strategy: a :class:`Strategy`, or a registered name / Table II number
    :param x: the free parameters (default: the strategy's default, no shaping)
    :param params, gains: the task (default :class:`BipedParams`, :class:`HumanGains`)
    :param start: post-impact state (16,) to walk from (default: the task's nominal gait)
    :param n_steps: steps walked; the last one is the converged step that is scored
    :param u_max: actuator saturation per joint [N m] (the paper: 50)
    :param max_saturation_share: allowed share of the scored step spent saturated (the paper's
        |u| < sat: 0); more is infeasible
    :param stability: run the Poincaré stability check (12 extra steps)
    :param options: integrator options (``u_max`` and ``record`` are set here)
    :param guess: where the search for the task's nominal gait starts (16,) (a shipped task's state;
        default the reference cycle's post-impact state)
    :raises ValueError: for invalid values (shape, NaN, out of bounds, unknown strategy), TypeError for
        arguments of the wrong kind (a string or bool for a number, ...); never for a bad outcome
    """
    t_start = time.perf_counter()
    strategy = get_strategy(strategy)
    x = strategy.default if x is None else strategy.check(x)
    shaping = strategy.to_shaping(x)
    params = BipedParams() if params is None else params
    gains = HumanGains() if gains is None else gains
    n_steps = integer("n_steps", n_steps, low=1, high=MAX_STEPS)
    u_max = real("u_max", u_max, low=0.0, low_open=True)
    max_saturation_share = real("max_saturation_share", max_saturation_share, low=0.0, high=1.0)
    stability = boolean("stability", stability)
    base = SimOptions() if options is None else options
    fast = dataclasses.replace(base, u_max=float(u_max), record=False)
    recorded = dataclasses.replace(base, u_max=float(u_max), record=True)
    passive, passive_joint, passive_metabolic = passive_trial(params, gains, n_steps, fast, guess)
    x0 = nominal_gait(params, gains, guess=guess).state if start is None else real_array("start", start, finite=False)
    state_to_reduced(x0)  # validates the start state (shape, finite)

    common = {
        "passive_cost": passive,
        "passive_cost_per_joint": passive_joint,
        "passive_metabolic": passive_metabolic,
        "n_steps": int(n_steps),
        "shaping": shaping,
        "params_by_name": strategy.named(x),
    }

    def result(score, outcome, reason, steps_completed, last, final_state, eig=None) -> TrialResult:
        """The record; the step figures are the last step's when it ended in heel strike, else NaN."""
        nan5 = np.full(5, np.nan)
        done = last is not None and last.ok
        cost_j = _step_cost(last, params) if done else nan5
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
            max_abs_eigenvalue=math.nan if eig is None else float(np.max(np.abs(eig))),
            max_abs_u=last.u_abs_max if last is not None else nan5,
            max_request_u=last.u_request_max if last is not None else nan5,
            saturation_share=float(last.saturated_time / T) if done else math.nan,
            matching_residual=float(np.sqrt(last.residual_sq / T)) if done else math.nan,
            metabolic=metabolic_cost(last, params) if done else None,
            steps_completed=steps_completed,
            final_state=final_state,
            series=_series(last if done else None),
            wall_time=time.perf_counter() - t_start,
            **common,
        )

    ratio = _min_eig_ratio(x0, shaping, params)
    if ratio <= 0.0:
        return result(-4.0 + ratio / (1.0 - ratio), "not_positive_definite",
                      "closed-loop inertia M~ not positive definite at the start", 0, None, np.full(16, np.nan))

    x_prev = x0
    last = None
    for i in range(n_steps):
        opts = recorded if i == n_steps - 1 else fast
        step = simulate_step(x_prev, params, gains, shaping, opts)
        if not step.ok:
            T_ref = last.duration if last is not None else nominal_gait(params, gains, guess=guess).period
            progress = (i + min(step.duration / T_ref, 0.999)) / n_steps
            outcome = "not_positive_definite" if step.code == NOT_PD else "fell"
            final = last.state_post if last is not None else np.full(16, np.nan)
            return result(-3.0 - (1.0 - progress), outcome, f"step {i + 1} of {n_steps}: {step.reason}", i, step, final)
        if i < n_steps - 1:
            x_prev = step.state_post
        last = step
    assert last is not None
    eig = None
    if stability:
        image = state_to_reduced(last.state_post)
        J = poincare_jacobian(x_prev, params, gains, shaping, fast, eps=1e-6, central=False, image=image)
        if not np.all(np.isfinite(J)):
            return result(-3.0 - 1e-3, "fell", "a perturbed step fell in the Poincaré stability check", n_steps,
                          last, last.state_post)
        eig = np.linalg.eigvals(J)
        rho = float(np.max(np.abs(eig)))
        if rho >= 1.0:
            return result(-2.0 - (rho - 1.0) / rho, "unstable", f"unstable gait: max |eigenvalue| {rho:.3f} >= 1",
                          n_steps, last, last.state_post, eig)
    share = float(last.saturated_time / last.duration)
    if share > max_saturation_share:
        return result(-1.25 - 0.25 * share, "saturated",
                      f"exoskeleton saturated {100 * share:.1f} % of the step (|u| > {u_max:g} N m)",
                      n_steps, last, last.state_post, eig)
    return result(-float(_step_cost(last, params).sum()) / passive, "ok", "ok", n_steps, last, last.state_post, eig)
