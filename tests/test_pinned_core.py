"""Bit-for-bit pins of the numbers the compiled core, the limit-cycle solver and the trial produce.

The values in ``pinned_core.json`` were recorded on the tree before the core's reorganisation (issue
21 items 4-5: kernels self-contained, one limit-cycle module); a refactoring of the core must leave
every one of them equal (``==`` on floats, NaN where NaN), not merely close.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from exo_gym import BipedParams, TrialConfig, clear_memos, evaluate, nominal_gait

PINS = json.loads((Path(__file__).with_name("pinned_core.json")).read_text())

#: name -> (strategy, parameters) of the pinned trials (each walked by both methods).
TRIALS = {
    "3-passive": (3, None),
    "3-shaped": (3, [1.1, 1.1, 1.1, 0.9]),
    "6-passive": (6, None),
    "6-shaped": (6, [0.95, 0.9, 0.85, 1.05, 1.1, 0.95, 1.0, 1.05,
                     0.9, 0.95, 0.9, 1.0, 1.05, 1.1, 0.95, 1.0,
                     1.05, 0.95, 0.9, 1.1, 0.95, 1.0, 1.05, 0.9]),
}


@pytest.fixture(autouse=True)
def _fresh_memos():
    """Each pin from a cold process state: the passive-trial memo's key omits the gait search's guess,
    so a trial of a task with a guess (test_tasks) leaves a passive trial that a later default trial
    would reuse (a pre-existing order dependence, the same on the tree these pins were recorded on)."""
    clear_memos()


def _floats(values: list[str]) -> np.ndarray:
    return np.array([float(v) for v in values])


@pytest.mark.parametrize("method", ["newton", "fixed"])
@pytest.mark.parametrize("name", list(TRIALS))
def test_trial_results_are_pinned(name: str, method: str) -> None:
    strategy, x = TRIALS[name]
    pin = PINS["trials"][f"{name}-{method}"]
    r = evaluate(strategy, x, config=TrialConfig(method=method))
    assert (r.outcome, r.steps_completed, r.steps_walked, r.converged) == (
        pin["outcome"], pin["steps_completed"], pin["steps_walked"], pin["converged"])
    assert r.score == float(pin["score"])
    assert r.cost == float(pin["cost"])
    np.testing.assert_array_equal(r.fixed_point_residual, float(pin["residual"]))
    np.testing.assert_array_equal(r.eigenvalues.real, _floats(pin["eig_re"]))
    np.testing.assert_array_equal(r.eigenvalues.imag, _floats(pin["eig_im"]))


#: One pinned solve in the not-slow set; the others solve the same way at another slope (seconds each).
FAST_GAIT = min(PINS["gaits"], key=float)


@pytest.mark.parametrize("slope", [s if s == FAST_GAIT else pytest.param(s, marks=pytest.mark.slow)
                                   for s in sorted(PINS["gaits"])])
def test_nominal_gait_fixed_point_is_pinned(slope: str) -> None:
    """The Newton solve itself (no cache): state, residual, period and the central-difference Jacobian."""
    pin = PINS["gaits"][slope]
    g = nominal_gait(BipedParams(slope=float(slope)), cache=False)
    np.testing.assert_array_equal(g.state, _floats(pin["state"]))
    assert g.residual == float(pin["residual"])
    assert g.period == float(pin["period"])
    np.testing.assert_array_equal(g.jacobian.ravel(), _floats(pin["jac"]))
