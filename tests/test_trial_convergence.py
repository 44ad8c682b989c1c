"""The trial's limit cycle (method="newton") against the converged fixed point and the old 10-step trial.

Reference of each shaped point: the fixed point of the step map found here by Newton's method at
rtol 1e-10 (central-difference Jacobian, 24 steps per iteration), its step's cost and period, and the
eigenvalues of that Jacobian. Figures compared: cost, period and max |eig| relative, reduction
absolute (it is already a share of the passive cost).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from exo_gym.gait import find_fixed_point, nominal_gait
from exo_gym.limit_cycle import PRECISE, krylov_jacobian, poincare_jacobian
from exo_gym.simulation import SimOptions, simulate_step, state_to_reduced
from exo_gym.strategies import TABLE_III, get_strategy
from exo_gym.trial import evaluate
from exo_gym.trial_config import SATURATION, TrialConfig


def _unit_point(strategy: int, scale: float) -> np.ndarray:
    """A shaped point off identity: ``scale`` times an alternating +-1 pattern in unit coordinates."""
    s = get_strategy(strategy)
    u = s.to_unit(s.default) + scale * np.where(np.arange(s.dim) % 2 == 0, 1.0, -1.0)
    return s.from_unit(np.clip(u, -1.0, 1.0))


#: (strategy, parameters) of every strategy: Table III where it exists, identity, perturbed points.
POINTS = [
    (1, None),
    (2, _unit_point(2, 0.2)),
    (3, None),
    (3, np.array([1.1, 1.1, 1.1, 0.9])),
    (3, np.array([0.9, 0.95, 1.1, 1.05])),
    (4, _unit_point(4, 0.1)),
    (5, _unit_point(5, 0.1)),
    (6, np.asarray(TABLE_III["cmaes"])),
    (6, np.asarray(TABLE_III["bo"])),
    (7, _unit_point(7, 0.1)),
    (8, _unit_point(8, 0.1)),
]

#: What the trial's own integrator (rtol 1e-6) leaves: a figure this close to the reference counts as equal.
FLOOR = 2e-7


def _reference(strategy: int, x: np.ndarray | None) -> dict[str, float]:
    s = get_strategy(strategy)
    shaping = s.to_shaping(s.default if x is None else x)
    gait = nominal_gait()
    precise = dataclasses.replace(PRECISE, u_max=SATURATION)
    xs, J, _ = find_fixed_point(gait.state, exo=shaping, options=precise, settle_steps=30)
    step = simulate_step(xs, exo=shaping, options=precise)
    cost = float(step.tau_h_sq.sum() / (step.duration * gait.params.mgl**2))
    return {"cost": cost, "reduction": 1.0 - cost / gait.cost, "period": step.duration,
            "max_abs_eigenvalue": float(np.max(np.abs(np.linalg.eigvals(J))))}


@pytest.mark.slow
@pytest.mark.parametrize(("strategy", "x"), POINTS, ids=[f"s{s}-{i}" for i, (s, _) in enumerate(POINTS)])
def test_limit_cycle_figures_are_within_1e_4_and_no_farther_from_the_fixed_point(strategy, x):
    ref = _reference(strategy, x)
    new = evaluate(strategy, x)
    old = evaluate(strategy, x, config=TrialConfig(method="fixed"))
    assert new.feasible and old.feasible, (new.reason, old.reason)
    assert new.converged and new.fixed_point_residual < 1e-6
    assert new.steps_walked < old.steps_walked == 22
    for name, want in ref.items():
        got_new, got_old = getattr(new, name), getattr(old, name)
        scale = 1.0 if name == "reduction" else abs(want)
        err_new, err_old = abs(got_new - want) / scale, abs(got_old - want) / scale
        assert err_new <= err_old + FLOOR, (name, got_new, got_old, want)
        assert err_new <= 1e-4 or abs(got_new - got_old) / scale <= 1e-4, (name, got_new, got_old, want)


#: Strategy 3 along (1, 1, 1, 1) + t (0.1, 0.1, 0.1, -0.1): max |eig| from 0.86 through 1.08 and back
#: to 0.95 (found by walking t from 1 to 2.4 in steps of 0.1 with both methods).
BOUNDARY = [1.0, 1.1, 1.2, 1.3, 1.5, 1.7, 1.8]


@pytest.mark.slow
@pytest.mark.parametrize("t", BOUNDARY)
def test_arnoldi_certificate_agrees_with_the_full_jacobian_near_the_stability_boundary(t):
    x = 1.0 + t * np.array([0.1, 0.1, 0.1, -0.1])
    new = evaluate(3, x)
    old = evaluate(3, x, config=TrialConfig(method="fixed"))
    assert new.outcome == old.outcome and new.feasible == old.feasible
    if new.converged:  # eigenvalues at the limit cycle: the full central-difference Jacobian there
        options = SimOptions(u_max=SATURATION, record=False)
        J = poincare_jacobian(new.final_state, exo=get_strategy(3).to_shaping(x), options=options, eps=1e-6)
        rho = float(np.max(np.abs(np.linalg.eigvals(J))))
    else:  # walked as "fixed": both took the Jacobian at the start of step 10 (the same state)
        rho = old.max_abs_eigenvalue
    assert 0.85 < rho < 1.1
    assert new.max_abs_eigenvalue == pytest.approx(rho, rel=2e-3)
    assert (new.max_abs_eigenvalue < 1.0) == (rho < 1.0)


def test_krylov_jacobian_resolves_the_nominal_gaits_spectrum(gait):
    options = SimOptions(record=False)
    image = state_to_reduced(simulate_step(gait.state, options=options).state_post)
    J = poincare_jacobian(gait.state, options=options, eps=1e-6)
    rho = float(np.max(np.abs(np.linalg.eigvals(J))))
    start = np.linspace(1.0, 2.0, 12)
    K = krylov_jacobian(gait.state, image, start, options=options)
    assert not K.fell and 2 <= K.steps < 12 and K.residual <= 1e-3
    assert float(np.abs(K.ritz_values[0])) == pytest.approx(rho, rel=1e-4)
    full = krylov_jacobian(gait.state, image, start, options=options, tol=0.0)
    assert full.steps == 12 and full.residual == 0.0
    # a full basis is the one-sided Jacobian in a rotated basis: the same matrix
    one_sided = poincare_jacobian(gait.state, options=options, eps=1e-6, central=False, image=image)
    assert np.allclose(full.matrix, one_sided, rtol=0, atol=1e-3 * np.abs(one_sided).max())
