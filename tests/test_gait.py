"""The nominal gait: a stable fixed point of the Poincaré map, its figures and its cache."""

import numpy as np
import pytest

from exo_gym import gait as gait_mod
from exo_gym.gait import nominal_gait
from exo_gym.limit_cycle import poincare_jacobian, poincare_map
from exo_gym.model import BipedParams, HumanGains


def test_fixed_point(gait):
    x1 = poincare_map(gait.state)
    assert np.max(np.abs(x1 - gait.state)) < 1e-8
    assert gait.residual < 1e-8


def test_stable_with_model_card_figures(gait):
    assert gait.stable
    assert np.all(np.abs(gait.eigenvalues) < 1)
    # MODEL.md's check of this gait: period 0.55575 s, J = 0.02296, max |eig| ~ 0.56
    assert gait.period == pytest.approx(0.55575, abs=2e-4)
    assert gait.cost == pytest.approx(0.02296, abs=2e-5)
    assert gait.max_abs_eigenvalue == pytest.approx(0.56, abs=0.02)
    assert gait.phase_durations.sum() == pytest.approx(gait.period)


def test_one_sided_jacobian_agrees_with_central(gait):
    J1 = poincare_jacobian(gait.state, central=False, eps=1e-6)
    assert np.allclose(J1, gait.jacobian, atol=1e-3 * np.abs(gait.jacobian).max())
    eig1 = np.max(np.abs(np.linalg.eigvals(J1)))
    assert eig1 == pytest.approx(gait.max_abs_eigenvalue, abs=1e-3)


def test_jacobian_predicts_perturbed_step(gait):
    d = np.zeros(12)
    d[6:] = 1e-4
    x = gait.state.copy()
    x[2:8] += d[:6]
    x[10:16] += d[6:]
    x1 = poincare_map(x)
    predicted = gait.jacobian @ d
    actual = np.concatenate([x1[2:8], x1[10:16]]) - np.concatenate([gait.state[2:8], gait.state[10:16]])
    # linear to first order: the second-order remainder is < 1 % of the predicted change
    assert np.linalg.norm(actual - predicted) < 0.01 * np.linalg.norm(predicted)


@pytest.mark.slow
def test_cached_across_calls_and_on_disk(tmp_path, monkeypatch, gait, count_calls):
    """Solved once and written; read back from disk (no solve) in a fresh memory; a corrupt file is
    solved again, not trusted (counted solves, not timings: a loaded machine is slow, not wrong)."""
    monkeypatch.setenv("EXO_GYM_CACHE", str(tmp_path))
    monkeypatch.setattr(gait_mod, "_MEMORY", {})
    solves = count_calls(gait_mod, "find_fixed_point")
    g1 = nominal_gait()
    files = list(tmp_path.glob("gait-*.npz"))
    assert len(files) == 1 and solves == [1]
    assert nominal_gait() is g1  # from memory
    monkeypatch.setattr(gait_mod, "_MEMORY", {})
    g2 = nominal_gait()
    assert np.array_equal(g1.state, g2.state) and solves == [1]
    # a corrupt cache file is recomputed, not trusted

    def answered(*args, **kwargs):  # the solve, just run for real, answered with its result
        solves.append(1)
        return g1.state, g1.jacobian, g1.residual

    monkeypatch.setattr(gait_mod, "find_fixed_point", answered)
    files[0].write_bytes(b"not a numpy file")
    monkeypatch.setattr(gait_mod, "_MEMORY", {})
    g3 = nominal_gait()
    assert solves == [1, 1]
    assert np.array_equal(g3.state, g1.state)
    assert gait_mod.STORE.load(files[0].stem.removeprefix("gait-")) is not None  # overwritten with a good entry


def test_per_phase_gains_gait(gait):
    g = nominal_gait(gains=HumanGains.per_phase())
    assert g.stable
    # MODEL.md: the per-phase fit converged to a period ~ 0.526 s
    assert g.period == pytest.approx(0.526, abs=0.01)


def test_other_slope_is_a_different_stable_gait():
    g = nominal_gait(BipedParams(slope=0.08))
    assert g.stable
    assert g.period == pytest.approx(0.617, abs=0.01)  # MODEL.md's check
    assert g.residual < 1e-8


def test_no_gait_raises_clear_error():
    with pytest.raises(gait_mod.GaitNotFoundError):
        nominal_gait(BipedParams(slope=0.0), cache=False)
