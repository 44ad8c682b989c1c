"""One trial with the shaping law on: cost (11), feasibility, graded penalties, time series."""

import math

import numpy as np
import pytest

from exo_gym.strategies import get_strategy
from exo_gym.strategy_search import one_plus_one
from exo_gym.trial import evaluate, passive_trial
from exo_gym.trial_config import TrialConfig


def test_identity_parameters_give_zero_torque_and_the_passive_cost():
    for name in ("3", "6", "8"):
        s = get_strategy(name)
        r = evaluate(s, s.default)
        assert r.feasible and r.outcome == "ok"
        assert np.abs(r.series["u"]).max() < 1e-9
        assert r.cost == pytest.approx(r.passive_cost, rel=1e-9)
        assert r.score == pytest.approx(-1.0, abs=1e-9)
        assert abs(r.reduction) < 1e-9 and np.all(np.abs(r.reduction_per_joint) < 1e-8)
        assert r.max_abs_eigenvalue < 1.0


def test_passive_cost_is_the_nominal_gaits(gait):
    J, per_joint, metabolic = passive_trial()
    assert J == pytest.approx(gait.cost, rel=1e-4)  # rtol 1e-6 trial vs the precise fixed point
    assert per_joint.sum() == pytest.approx(J)
    # 0.53220 from passive_trial() at the default rtol 1e-6; at rtol 1e-10 it is 0.532206, so the
    # integrator's error is ~6e-6: abs=2e-5 is three times that (test_metabolic pins the same step)
    assert metabolic.cost_of_transport == pytest.approx(0.53220, abs=2e-5)


def test_hand_tuned_strategy_reduces_human_torque():
    r = evaluate(1)
    assert r.feasible, r.reason
    # our model: 9.858 % on the limit cycle (the paper's Fig. 2 has strategy 1 as its hand-tuned
    # baseline); evaluate(1) at the default rtol 1e-6 gives 0.098579544, at rtol 1e-8 and 1e-10
    # 0.098579547 (a difference of 3e-9); the tenth step of method="fixed" scored 0.0982631, 3e-4 short
    # of the cycle. rel=1e-6 leaves room for the integrator's error and still catches a change of the
    # law or the cost
    assert r.converged and r.method == "newton"
    assert r.reduction == pytest.approx(0.0985795, rel=1e-6)
    assert evaluate(1, config=TrialConfig(method="fixed")).reduction == pytest.approx(0.0982631, rel=1e-6)
    assert r.reduction == pytest.approx(1 - r.cost / r.passive_cost)
    per = r.reduction_per_joint
    assert np.sum((1 - per) * r.passive_cost_per_joint) == pytest.approx(r.cost)
    assert 0 < r.max_abs_u.max() <= 50.0 and r.saturation_share == 0.0
    assert r.matching_residual > 0  # the heel and toe phases are underactuated
    n = r.series["t"].shape[0]
    assert r.series["u"].shape == (n, 5) and r.series["tau_h"].shape == (n, 5) and r.series["q"].shape == (n, 8)
    assert np.all(np.diff(r.series["t"]) >= 0) and set(np.unique(r.series["phase"])) == {0.0, 1.0, 2.0}
    assert r.series["t"][-1] == pytest.approx(r.period)


def test_infeasible_trials_are_graded_results_not_exceptions():
    cases = {
        "fell": evaluate(4, [0.4] * 5),
        "not_positive_definite": evaluate(7, [0.75, 0.75, 0.75, 1.0]),
        "fell_early": evaluate(4, [1.6] * 5),
        "saturated": evaluate(1, config=TrialConfig(u_max=15.0)),
    }
    scores = []
    for key, r in cases.items():
        assert not r.feasible and r.reason and r.reason != "ok", key
        assert math.isfinite(r.score) and r.score < -1.0, key
        scores.append(r.score)
    assert len(set(scores)) == len(scores)  # not flat
    assert cases["fell"].outcome == "fell" and "step 5 of 10" in cases["fell"].reason
    assert cases["not_positive_definite"].outcome == "not_positive_definite"
    assert cases["saturated"].outcome == "saturated" and cases["saturated"].saturation_share > 0
    # further along = better: falling at step 5 beats falling at step 1, saturation beats falling
    assert cases["fell"].score > cases["fell_early"].score
    assert cases["saturated"].score > cases["fell"].score > cases["not_positive_definite"].score
    # more saturation is worse
    assert evaluate(1, config=TrialConfig(u_max=10.0)).score < cases["saturated"].score


def test_saturation_allowance():
    r = evaluate(1, config=TrialConfig(u_max=15.0, max_saturation_share=1.0))
    assert r.feasible and r.saturation_share > 0 and r.max_abs_u.max() <= 15.0 + 1e-9
    assert np.max(r.max_request_u) > 15.0


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match="non-finite"):
        evaluate(3, [1.0, np.nan, 1.0, 1.0])
    with pytest.raises(ValueError, match="out of bounds"):
        evaluate(3, [1.0, 1.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="n_steps"):
        TrialConfig(n_steps=0)
    with pytest.raises(ValueError, match="unknown strategy"):
        evaluate(42)
    with pytest.raises(ValueError, match="start must have shape"):
        evaluate(3, start=np.zeros(3))
    with pytest.raises(ValueError, match="method"):
        TrialConfig(method="Newton")


def test_newton_trial_is_the_limit_cycle_and_falls_like_the_fixed_one():
    """The scored step starts on the cycle (its residual below 1e-6, the fixed trial's tenth step is
    2e-3 away at this slowly converging point), in fewer steps; a short trial that cannot settle is
    walked as "fixed", step for step."""
    x = [1.1, 1.1, 1.1, 0.9]
    new, old = evaluate(3, x), evaluate(3, x, config=TrialConfig(method="fixed"))
    assert new.converged and new.fixed_point_residual < 1e-6 < old.fixed_point_residual
    assert not old.converged and new.steps_walked < old.steps_walked == 22
    # one step from the passive gait is far from settled (residual 0.22 > SETTLE_TOL): scored as is,
    # the same single recorded step as "fixed" walks
    short_new, short_old = evaluate(3, x, config=TrialConfig(n_steps=1, stability=False)), evaluate(3, x, config=TrialConfig(n_steps=1, stability=False, method="fixed"))
    assert not short_new.converged and short_new.steps_walked == short_old.steps_walked == 1
    assert short_new.cost == short_old.cost and short_new.period == short_old.period


def test_warm_start_from_a_converged_state():
    first = evaluate(1)
    again = evaluate(1, start=first.final_state, config=TrialConfig(n_steps=3))
    assert again.feasible
    assert again.cost == pytest.approx(first.cost, rel=2e-3)  # already converged


def test_info_has_stable_python_types():
    info = evaluate(3, [0.95, 0.9, 1.0, 0.95]).as_info()
    types = {"cost": float, "passive_cost": float, "reduction": float, "feasible": bool, "outcome": str,
             "reason": str, "max_abs_eigenvalue": float, "period": float, "speed": float, "step_length": float,
             "max_abs_u": float, "saturation_share": float, "matching_residual": float, "metabolic_cost": float,
             "metabolic_energy": float, "passive_metabolic_cost": float, "steps_completed": int,
             "params": dict}
    assert set(info) == set(types)
    for k, t in types.items():
        assert type(info[k]) is t, k
    assert list(info["params"]) == ["k3", "k4", "k5", "mu_bar"]


def test_simple_search_on_strategy_6_beats_passive():
    s6 = get_strategy(6)
    best, history = one_plus_one(s6, budget=6, seed=1)
    assert best.feasible and best.reduction > 0.0
    # one entry per trial, from the unshaped start (score -1) to the best trial's score
    assert len(history) == 6 and history[0] == pytest.approx(-1.0, abs=1e-9) and history[-1] == best.score
    # the best trial is reproducible from its parameters: a trial is deterministic
    assert evaluate(s6, s6.from_named(best.params_by_name)).score == pytest.approx(best.score, rel=1e-12)


def test_more_free_parameters_do_not_do_worse():
    """A point of strategy 2 is a point of strategy 3 (k3 = k5 = 1): same controller, same score; a
    search of strategy 3 from there uses k3 and k5 to improve on it."""
    x2 = {"k4": 0.92, "mu_bar": 1.0}  # a shaped (not identity) point of strategy 2
    r2 = evaluate(2, get_strategy(2).from_named(x2))
    assert r2.feasible and r2.max_abs_u.max() > 0.0
    x3 = np.array([1.0, x2["k4"], 1.0, x2["mu_bar"]])
    assert evaluate(3, x3).score == pytest.approx(r2.score, rel=1e-12)
    best3, history = one_plus_one(get_strategy(3), budget=6, seed=0, x0=x3)
    assert history[0] == pytest.approx(r2.score, rel=1e-12)  # the search starts at x0
    assert best3.score > r2.score and (best3.params_by_name["k3"], best3.params_by_name["k5"]) != (1.0, 1.0)


def test_scoring_policy_grades_in_the_documented_bands():
    import dataclasses

    from exo_gym.trial import SCORING, ScoringPolicy

    with pytest.raises(dataclasses.FrozenInstanceError):
        SCORING.fell = 5.0  # one policy for every trial
    assert SCORING == ScoringPolicy()
    assert SCORING.saturated_score(0.0) == pytest.approx(-1.25) and SCORING.saturated_score(1.0) == pytest.approx(-1.5)
    assert SCORING.unstable_score(1.0) == pytest.approx(-2.0) and -3.0 < SCORING.unstable_score(1e6) < -2.99
    assert SCORING.fell_score(10, 0.0, 10) == pytest.approx(-3.0) and SCORING.fell_score(0, 0.0, 10) == pytest.approx(-4.0)
    assert SCORING.fell_score(0, 5.0, 10) == pytest.approx(-4.0 + 0.0999)  # a step's fraction counts at most 0.999
    assert SCORING.perturbed_fell_score() == pytest.approx(-3.001)
    assert SCORING.not_positive_definite_score(0.0) == pytest.approx(-4.0)
    assert -5.0 < SCORING.not_positive_definite_score(-1e6) < -4.99


def test_step_cost_is_the_recorded_torque_integral(gait):
    from exo_gym.cost import step_cost
    from exo_gym.simulation import simulate_step

    step = simulate_step(gait.state)
    per_joint = step_cost(step, gait.params)
    # the integral of tau_h^2 by the trapezoid rule over the ~540 recorded samples, independently of
    # the integrator's own quadrature: they differ by 1e-4 to 6e-4 per joint (4e-3 at the swing ankle,
    # whose torque is 1e-4 of the rest), 4e-4 in total, the trapezoid rule's error at this spacing
    t, tau = step.times, step.tau_h
    trapezoid = np.sum(0.5 * (tau[1:] ** 2 + tau[:-1] ** 2) * np.diff(t)[:, None], axis=0)
    trapezoid /= step.duration * gait.params.mgl**2
    np.testing.assert_allclose(per_joint, trapezoid, rtol=5e-3)
    assert per_joint.sum() == pytest.approx(trapezoid.sum(), rel=1e-3)
    assert per_joint.sum() == pytest.approx(gait.cost, rel=1e-4)
