"""agents.benchmark.statistics on toy data with known answers: coverage, a known paired shift, degenerate cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.benchmark.statistics import bootstrap_ci, paired_comparison
from exo_gym.errors import ArgumentError, ArgumentTypeError


@pytest.mark.parametrize("statistic", ["mean", "median"])
def test_coverage_of_a_known_centre_on_normal_data(statistic):
    """Over 300 simulated samples (n = 25, N(3, 2^2)) the 90 % interval holds the true centre 3 about
    90 % of the time (binomial sd 1.7 points: the band is about 3 sd wide each side)."""
    gen = np.random.default_rng(2024)
    hits, widths = 0, []
    for rep in range(300):
        x = gen.normal(3.0, 2.0, size=25)
        ci = bootstrap_ci(x, statistic, confidence=0.9, n_resamples=1000, seed=rep)
        hits += ci.low <= 3.0 <= ci.high
        widths.append(ci.high - ci.low)
    assert 0.84 <= hits / 300 <= 0.96
    # the mean's interval is about 2 x 1.645 sigma / sqrt(n) = 1.32 wide (the median's is wider)
    expected = 2 * 1.645 * 2.0 / 5.0 * (1.0 if statistic == "mean" else math.sqrt(math.pi / 2))
    assert np.mean(widths) == pytest.approx(expected, rel=0.15)


def test_share_interval_of_a_known_proportion():
    flags = [True] * 30 + [False] * 70
    ci = bootstrap_ci(flags, "share", n_resamples=2000)
    assert ci.estimate == 0.3 and ci.method == "BCa"
    # the normal approximation: 0.3 -+ 1.96 sqrt(0.3 x 0.7 / 100) = [0.21, 0.39]
    assert ci.low == pytest.approx(0.21, abs=0.02) and ci.high == pytest.approx(0.39, abs=0.02)
    with pytest.raises(ArgumentError, match="0/1"):
        bootstrap_ci([0.0, 0.5, 1.0], "share")


def test_seeded_and_counts_seeds_and_tasks():
    gen = np.random.default_rng(1)
    values = {(t, s): gen.normal() for t in ("a", "b") for s in (0, 1, 2)}
    one, two = bootstrap_ci(values, seed=5), bootstrap_ci(values, seed=5)
    assert one == two and (one.n, one.n_seeds, one.n_tasks) == (6, 3, 2)
    assert bootstrap_ci(values, seed=6) != one
    assert "n = 6: 3 seeds x 2 tasks" in one.format(unit="%")
    assert one.method == "BCa" and bootstrap_ci(values, "median").method == "percentile"


def test_paired_difference_of_a_known_shift():
    gen = np.random.default_rng(7)
    keys = [(f"task{t}", s) for t in range(4) for s in range(5)]
    base = {k: gen.normal(0.0, 5.0) for k in keys}  # task and seed effects far larger than the shift
    noise = gen.normal(0.0, 0.2, size=len(keys))
    noise -= noise.mean()  # the mean difference is exactly the shift 0.8
    a = {k: v + 0.8 + e for (k, v), e in zip(base.items(), noise)}
    cmp = paired_comparison(a, base, n_resamples=2000)
    assert (cmp.n_pairs, cmp.n_seeds, cmp.n_tasks) == (20, 5, 4)
    assert cmp.difference.estimate == pytest.approx(0.8)
    # the interval: about 0.8 -+ 1.96 x 0.2 / sqrt(20) = 0.8 -+ 0.09
    assert cmp.difference.low < 0.8 < cmp.difference.high
    assert cmp.difference.high - cmp.difference.low == pytest.approx(2 * 1.96 * noise.std(ddof=1) / math.sqrt(20), rel=0.2)
    assert cmp.wins == 20 and cmp.p_value < 1e-5  # exact: 2 / 2^20
    # unpaired, the same numbers tell nothing: the interval of each method's mean is wider than the shift
    assert bootstrap_ci(base).high - bootstrap_ci(base).low > 2 * 0.8
    # order of the mapping does not matter; B - A is the mirror image
    back = paired_comparison(dict(reversed(list(base.items()))), a, n_resamples=2000)
    assert back.losses == 20 and back.difference.estimate == pytest.approx(-cmp.difference.estimate)


def test_paired_needs_the_same_pairs():
    with pytest.raises(ArgumentError, match="same \\(task, seed\\) pairs"):
        paired_comparison({("a", 0): 1.0, ("a", 1): 2.0}, {("a", 0): 1.0, ("b", 1): 2.0})
    with pytest.raises(ArgumentError, match="pair up"):
        paired_comparison([1.0, 2.0], [1.0])
    with pytest.raises(ArgumentTypeError, match="both"):
        paired_comparison({("a", 0): 1.0}, [1.0])


def test_degenerate_cases_are_stated():
    one = bootstrap_ci([4.2])
    assert one.estimate == 4.2 and math.isnan(one.low) and math.isnan(one.high) and one.method == "none"
    assert "no interval" in one.format()
    same = bootstrap_ci([1.5] * 6)
    assert (same.low, same.estimate, same.high, same.method) == (1.5, 1.5, 1.5, "point")
    ties = paired_comparison([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert math.isnan(ties.p_value) and ties.ties == 3 and ties.difference.method == "point"


@pytest.mark.parametrize("bad", [[1.0, math.nan], [1.0, math.inf], {("a", 0): math.nan}])
def test_nan_and_inf_raise_naming_the_value(bad):
    with pytest.raises(ArgumentError, match="must be finite.*decide what a missing"):
        bootstrap_ci(bad)


def test_bad_arguments():
    with pytest.raises(ArgumentError, match="no observations"):
        bootstrap_ci([])
    with pytest.raises(ArgumentError, match="statistic"):
        bootstrap_ci([1.0, 2.0], "mode")
    with pytest.raises(ArgumentError, match="confidence"):
        bootstrap_ci([1.0, 2.0], confidence=1.0)
    with pytest.raises(ArgumentError, match="n_resamples"):
        bootstrap_ci([1.0, 2.0], n_resamples=10)
    with pytest.raises(ArgumentTypeError, match="\\(task, seed\\) pairs"):
        bootstrap_ci({"a": 1.0})
    with pytest.raises(ArgumentTypeError, match="sequence of numbers"):
        bootstrap_ci(3.0)
    with pytest.raises(ArgumentTypeError, match="real number"):
        bootstrap_ci([1.0, None])


def test_accepts_arrays_and_pandas_series():
    pd = pytest.importorskip("pandas")
    x = np.array([0.1, 0.4, 0.2, 0.9, 0.5])
    assert bootstrap_ci(pd.Series(x)) == bootstrap_ci(x) == bootstrap_ci(list(x))


@pytest.mark.parametrize("statistic", ["mean", "median", "share"])
def test_the_interval_does_not_depend_on_the_order_of_the_observations(statistic):
    rng = np.random.default_rng(3)
    x = (rng.random(23) < 0.4).astype(float) if statistic == "share" else rng.lognormal(size=23)
    keyed = {(f"task{i % 5}", i // 5): v for i, v in enumerate(x)}
    shuffled = {k: keyed[k] for k in sorted(keyed, key=lambda k: rng.random())}
    a, b = bootstrap_ci(keyed, statistic), bootstrap_ci(shuffled, statistic)
    assert (a.low, a.high, a.estimate) == (b.low, b.high, b.estimate) and (a.n_seeds, a.n_tasks) == (5, 5)
    assert bootstrap_ci(x[::-1], statistic).high == bootstrap_ci(x, statistic).high
    base = {k: 0.5 * v for k, v in keyed.items()}
    d1, d2 = paired_comparison(keyed, base), paired_comparison(shuffled, base)
    assert (d1.difference.low, d1.difference.high, d1.p_value) == (d2.difference.low, d2.difference.high, d2.p_value)
