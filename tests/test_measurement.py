"""The human-in-the-loop measurement model: unbiased in the steady state, configured noise, the body's
first-order lag, adaptation, and clear errors (statistical checks with fixed seeds)."""

import math

import numpy as np
import pytest

from exo_gym.measurement import MeasurementModel, MeasurementState, measure, predicted_std

N = 4000  # draws per statistical check: the sample std is then within about 1.1 % (1 sd) of the truth


def draws(model, level, duration, seed=0, start=None, n=N):
    rng = np.random.default_rng(seed)
    state = MeasurementState(level=level if start is None else start)
    return np.array([measure(model, level, state, duration, rng).estimate for _ in range(n)])


@pytest.mark.parametrize(
    ("model", "duration", "expected_std"),
    [
        # respirometry, mean of the second half: breaths at 3, 6, ..., 120 s, the 20 after 60 s
        (MeasurementModel(estimator="last"), 120.0, 0.2 / math.sqrt(20)),
        # the same with the last minute of a 6-min evaluation (Selinger & Donelan's steady state): 20 breaths
        (MeasurementModel(estimator="last", window=60.0), 360.0, 0.2 / math.sqrt(20)),
        # torques: strides of 1.1 s after 5 s of settling in 20 s: 13 strides
        (MeasurementModel(kind="torque", stride_noise=0.05), 20.0, 0.05 / math.sqrt(13)),
        (MeasurementModel(kind="torque", stride_noise=0.1, stride_time=1.0, settle_time=0.0), 25.0, 0.1 / 5),
    ],
)
def test_steady_state_mean_is_unbiased_and_noise_is_the_configured_figure(model, duration, expected_std):
    level = 0.8
    x = draws(model, level, duration)
    assert predicted_std(model, duration) == pytest.approx(expected_std, rel=1e-12)
    assert abs(x.mean() - level) < 4 * expected_std / math.sqrt(N)
    assert x.std(ddof=1) == pytest.approx(expected_std, rel=0.05)


def test_first_order_fit_is_unbiased_with_the_least_squares_noise():
    model = MeasurementModel()  # first_order, tau 42 s, breath noise 0.2
    t = np.arange(3.0, 121.0, 3.0)
    e = np.exp(-t / 42.0)
    design = np.column_stack([1 - e, e])
    expected = 0.2 * math.sqrt(np.linalg.inv(design.T @ design)[0, 0])
    x = draws(model, 0.8, 120.0, seed=1)
    assert predicted_std(model, 120.0) == pytest.approx(expected, rel=1e-12)
    assert abs(x.mean() - 0.8) < 4 * expected / math.sqrt(N)
    assert x.std(ddof=1) == pytest.approx(expected, rel=0.05)
    # it pays for its unbiasedness in transients with more noise than averaging the second half
    assert expected > predicted_std(model.replace(estimator="last"), 120.0)


@pytest.mark.parametrize(
    "model", [MeasurementModel(), MeasurementModel(estimator="last"), MeasurementModel(kind="torque")],
    ids=["first_order", "last", "torque"],
)
def test_noise_falls_with_evaluation_time(model):
    """Each doubling of the time cuts the noise by ~1.4x or more; 500 draws measure a std within ~3 %."""
    stds = [draws(model, 0.9, t, seed=2, n=500).std(ddof=1) for t in (30.0, 60.0, 120.0, 240.0)]
    assert all(a > b for a, b in zip(stds, stds[1:])), stds


def test_short_evaluation_mixes_the_previous_condition():
    quiet = MeasurementModel(breath_noise=0.0)
    rng = np.random.default_rng(0)
    before = MeasurementState(level=1.0)  # the previous condition: the passive gait
    # averaging the second half of 20 s (breaths at 12, 15, 18 s) sees mostly the previous condition
    last = measure(quiet.replace(estimator="last"), 0.7, before, 20.0, rng)
    expected = np.mean(0.7 + 0.3 * np.exp(-np.array([12.0, 15.0, 18.0]) / 42.0))
    assert last.estimate == pytest.approx(expected, rel=1e-12) and last.estimate > 0.9
    # ... and converges to the new one over many time constants
    assert measure(quiet.replace(estimator="last"), 0.7, before, 600.0, rng).estimate == pytest.approx(0.7, abs=2e-3)
    # the first-order fit recovers the new steady state from the transient alone
    assert measure(quiet, 0.7, before, 20.0, rng).estimate == pytest.approx(0.7, abs=1e-9)
    # the body is one time constant along: 1 - 1/e of the way to the new level
    assert measure(quiet, 0.7, before, 42.0, rng).state.level == pytest.approx(0.7 + 0.3 / math.e, rel=1e-12)
    # torques have no lag: the previous condition does not show
    torque = MeasurementModel(kind="torque", stride_noise=0.0)
    assert measure(torque, 0.7, before, 20.0, rng).estimate == pytest.approx(0.7, abs=1e-12)


def test_adaptation_decays_with_the_time_walked_in_the_device():
    model = MeasurementModel(kind="torque", stride_noise=0.0, adaptation=0.2, adaptation_time=600.0)
    rng = np.random.default_rng(0)
    state, levels = MeasurementState(), []
    for _ in range(10):
        m = measure(model, 0.8, state, 120.0, rng)
        levels.append(m.estimate)
        state = m.state
    assert state.exposure == pytest.approx(1200.0)
    assert levels[0] == pytest.approx(0.8 * (1 + 0.2 * math.exp(-60.0 / 600.0)))
    assert all(a > b for a, b in zip(levels, levels[1:])) and levels[-1] < 0.8 * 1.03
    assert measure(model.replace(adaptation=0.0), 0.8, MeasurementState(), 120.0, rng).estimate == pytest.approx(0.8)


def test_seeded_and_pure():
    model, state = MeasurementModel(), MeasurementState(level=1.0)
    a = measure(model, 0.8, state, 90.0, np.random.default_rng(7))
    b = measure(model, 0.8, state, 90.0, np.random.default_rng(7))
    assert a == b and state == MeasurementState(level=1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "vo2"}, "kind"),
        ({"estimator": "median"}, "estimator"),
        ({"tau": 0.0}, "tau"),
        ({"breath_noise": -0.1}, "breath_noise"),
        ({"window": float("nan")}, "window"),
    ],
)
def test_bad_model_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MeasurementModel(**kwargs)


def test_bad_measure_arguments():
    model, state, rng = MeasurementModel(), MeasurementState(), np.random.default_rng(0)
    with pytest.raises(ValueError, match="duration must be at least 6"):
        measure(model, 0.8, state, 5.0, rng)
    with pytest.raises(ValueError, match="true_level"):
        measure(model, float("nan"), state, 60.0, rng)
    with pytest.raises(TypeError, match="rng"):
        measure(model, 0.8, state, 60.0, 0)
    with pytest.raises(TypeError, match="state"):
        measure(model, 0.8, 1.0, 60.0, rng)
