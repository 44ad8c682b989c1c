"""Uncertainty of the benchmark's headline numbers: bootstrap intervals and paired comparisons.

Every result carries what it rests on: ``n`` observations, and when the observations are keyed by
``(task, seed)`` the number of distinct seeds and tasks.

- :func:`bootstrap_ci`: a confidence interval of the mean, the median or a share (e.g. the feasible
  share: the mean of 0/1 flags) by ``scipy.stats.bootstrap``, seeded. The unit resampled is one
  observation (one ``(task, seed)`` result): the interval is over the seeds and tasks that were run,
  treated as exchangeable draws. The method is BCa for the mean and the share (bias-corrected and
  accelerated: second-order accurate, and regret and reduction distributions are skewed), the
  percentile method for the median (BCa's acceleration comes from the jackknife, which is unreliable
  for a non-smooth statistic such as the median). The observations are sorted before resampling, so the
  interval is a function of the observations alone: the same results listed in another order (a report
  reading a store, a reference file sorted by task) give the same interval.
- :func:`paired_comparison`: method A minus method B on the same ``(task, seed)`` pairs: the bootstrap
  interval of the mean difference (BCa over the pairs, i.e. a paired bootstrap) and the two-sided
  Wilcoxon signed-rank p-value (``scipy.stats.wilcoxon``, zero differences dropped, exact for small n).

Degenerate data are stated, never guessed: one observation gives the estimate with a NaN interval;
observations that are all equal give the point interval ``[v, v]`` (every resample is that value);
NaN or infinite inputs raise :class:`~exo_gym.errors.ArgumentError` (a missing result must be decided
by the caller, e.g. counted as infeasible, not silently dropped).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from exo_gym.errors import ArgumentError, ArgumentTypeError
from exo_gym.validation import integer, one_of, real

__all__ = ["STATISTICS", "Interval", "PairedComparison", "bootstrap_ci", "paired_comparison"]

#: The statistics of :func:`bootstrap_ci` and the bootstrap method each uses.
STATISTICS: Mapping[str, str] = {"mean": "BCa", "share": "BCa", "median": "percentile"}

Values = Mapping[tuple[Hashable, Hashable], Any] | Sequence[Any] | np.ndarray


@dataclass(frozen=True)
class Interval:
    """An estimate with its bootstrap confidence interval.

    :param statistic: "mean", "median" or "share"
    :param estimate: the statistic of the observations
    :param low: lower end (NaN with one observation)
    :param high: upper end (NaN with one observation)
    :param confidence: the interval's confidence level, e.g. 0.95
    :param method: "BCa", "percentile", "point" (all observations equal) or "none" (one observation)
    :param n: observations
    :param n_seeds: distinct seeds among them (None when the observations were not keyed)
    :param n_tasks: distinct tasks among them (None when the observations were not keyed)
    :param n_resamples: bootstrap resamples (0 when none were drawn)
    """

    statistic: str
    estimate: float
    low: float
    high: float
    confidence: float
    method: str
    n: int
    n_seeds: int | None = None
    n_tasks: int | None = None
    n_resamples: int = 0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def format(self, scale: float = 1.0, unit: str = "", digits: int = 1) -> str:
        """E.g. ``"12.3 % [10.1, 14.2] (95 % CI; n = 6: 3 seeds x 2 tasks)"``; values times ``scale``."""
        est = f"{self.estimate * scale:.{digits}f}{' ' + unit if unit else ''}"
        if math.isnan(self.low):
            ci = "no interval"
        else:
            ci = f"[{self.low * scale:.{digits}f}, {self.high * scale:.{digits}f}]"
        return f"{est} {ci} ({100 * self.confidence:g} % CI; {_n_text(self.n, self.n_seeds, self.n_tasks)})"


@dataclass(frozen=True)
class PairedComparison:
    """Method A minus method B on the same ``(task, seed)`` pairs.

    :param difference: the interval of the mean of A - B over the pairs
    :param p_value: two-sided Wilcoxon signed-rank p-value (NaN when every pair ties)
    :param n_pairs: pairs compared
    :param n_seeds: distinct seeds among the pairs (None when not keyed)
    :param n_tasks: distinct tasks among the pairs (None when not keyed)
    :param wins: pairs with A > B
    :param losses: pairs with A < B
    :param ties: pairs with A == B (left out of the signed-rank test)
    """

    difference: Interval
    p_value: float
    n_pairs: int
    n_seeds: int | None
    n_tasks: int | None
    wins: int
    losses: int
    ties: int

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["difference"] = self.difference.as_dict()
        return out


def _n_text(n: int, n_seeds: int | None, n_tasks: int | None) -> str:
    if n_seeds is None or n_tasks is None:
        return f"n = {n}"
    return f"n = {n}: {n_seeds} seed{'s' * (n_seeds != 1)} x {n_tasks} task{'s' * (n_tasks != 1)}"


def _observations(name: str, values: Values) -> tuple[np.ndarray, int | None, int | None]:
    """The finite float observations (n,) and the distinct seeds and tasks (None when not keyed)."""
    if isinstance(values, Mapping):
        keys = list(values)
        for k in keys:
            if not (isinstance(k, tuple) and len(k) == 2):
                raise ArgumentTypeError(f"{name} must be keyed by (task, seed) pairs, got the key {k!r}")
        raw = [values[k] for k in keys]
        n_tasks, n_seeds = len({k[0] for k in keys}), len({k[1] for k in keys})
    elif (isinstance(values, Sequence) or hasattr(values, "__array__")) and not isinstance(values, (str, bytes)):
        raw = list(np.asarray(values).reshape(-1))  # a list, an array, a pandas Series
        keys = [None] * len(raw)
        n_tasks = n_seeds = None
    else:
        raise ArgumentTypeError(
            f"{name} must be a sequence of numbers or a mapping (task, seed) -> number, got {type(values).__name__}")
    x = np.empty(len(raw))
    for i, v in enumerate(raw):
        if isinstance(v, (bool, np.bool_)):
            x[i] = float(v)
            continue
        try:
            x[i] = real(f"{name}[{keys[i]!r}]" if keys[i] is not None else f"{name}[{i}]", v)
        except ArgumentError as exc:
            raise ArgumentError(f"{exc} (decide what a missing or infinite result means before the statistics)") from None
    if x.size == 0:
        raise ArgumentError(f"{name} holds no observations")
    return x, n_seeds, n_tasks


def _statistic(statistic: str):
    if statistic == "median":
        return lambda x, axis=-1: np.median(x, axis=axis)
    return lambda x, axis=-1: np.mean(x, axis=axis)


def _interval(x: np.ndarray, statistic: str, confidence: float, n_resamples: int, seed: int,
              n_seeds: int | None, n_tasks: int | None) -> Interval:
    from scipy.stats import bootstrap

    fn = _statistic(statistic)
    x = np.sort(x)  # the estimate, resamples and interval depend on the observations, not the order they came in
    estimate = float(fn(x))
    common = {"statistic": statistic, "estimate": estimate, "confidence": confidence, "n": int(x.size),
              "n_seeds": n_seeds, "n_tasks": n_tasks}
    if x.size == 1:
        return Interval(low=math.nan, high=math.nan, method="none", **common)
    if np.all(x == x[0]):
        return Interval(low=estimate, high=estimate, method="point", **common)
    method = STATISTICS[statistic]
    res = bootstrap((x,), fn, n_resamples=n_resamples, vectorized=True, confidence_level=confidence,
                    method=method, rng=np.random.default_rng(seed))
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return Interval(low=low, high=high, method=method, n_resamples=n_resamples, **common)


def _settings(statistic: str, confidence: Any, n_resamples: Any, seed: Any) -> tuple[str, float, int, int]:
    return (one_of("statistic", statistic, list(STATISTICS)),
            real("confidence", confidence, low=0.0, high=1.0, low_open=True, high_open=True),
            integer("n_resamples", n_resamples, low=100),
            integer("seed", seed, low=0))


def bootstrap_ci(values: Values, statistic: str = "mean", *, confidence: float = 0.95, n_resamples: int = 9999,
                 seed: int = 0) -> Interval:
    """A bootstrap confidence interval of ``statistic`` over the observations.

    :param values: (n,) numbers (or bools, for a share: a list, an array, a pandas Series), or a mapping
        ``(task, seed) -> number`` (the result then counts its seeds and tasks)
    :param statistic: "mean", "median" or "share" (the mean of 0/1 values)
    :param confidence: the confidence level in (0, 1)
    :param n_resamples: bootstrap resamples (>= 100)
    :param seed: seed of the resampling (the same inputs give the same interval)
    :raises ArgumentError: no observations, a NaN or infinite one, a share of values other than 0 and 1,
        or a bad setting
    :raises ArgumentTypeError: ``values`` of the wrong kind
    """
    statistic, confidence, n_resamples, seed = _settings(statistic, confidence, n_resamples, seed)
    x, n_seeds, n_tasks = _observations("values", values)
    if statistic == "share" and not np.all((x == 0.0) | (x == 1.0)):
        raise ArgumentError(f"a share needs 0/1 (or bool) values, got {sorted(set(x.tolist()))[:5]}")
    return _interval(x, statistic, confidence, n_resamples, seed, n_seeds, n_tasks)


def paired_comparison(a: Values, b: Values, *, confidence: float = 0.95, n_resamples: int = 9999,
                      seed: int = 0) -> PairedComparison:
    """A minus B on the same pairs: the bootstrap interval of the mean difference and Wilcoxon's p-value.

    :param a: method A's results: a mapping ``(task, seed) -> number``, or (n,) numbers in B's order
    :param b: method B's results, keyed (or ordered) as ``a``
    :raises ArgumentError: the two do not hold the same pairs (the message names the unmatched ones), a
        NaN or infinite result, or a bad setting
    """
    _, confidence, n_resamples, seed = _settings("mean", confidence, n_resamples, seed)
    if isinstance(a, Mapping) != isinstance(b, Mapping):
        raise ArgumentTypeError("a and b must both be mappings (task, seed) -> number, or both sequences")
    if isinstance(a, Mapping):
        only_a, only_b = set(a) - set(b), set(b) - set(a)
        if only_a or only_b:
            raise ArgumentError(f"a and b must hold the same (task, seed) pairs: only in a {sorted(only_a, key=repr)[:5]}, "
                                f"only in b {sorted(only_b, key=repr)[:5]}")
        b = {k: b[k] for k in a}
    xa, n_seeds, n_tasks = _observations("a", a)
    xb, _, _ = _observations("b", b)
    if xa.size != xb.size:
        raise ArgumentError(f"a and b must pair up: a holds {xa.size} results, b {xb.size}")
    d = xa - xb
    diff = _interval(d, "mean", confidence, n_resamples, seed, n_seeds, n_tasks)
    nonzero = d[d != 0.0]
    if nonzero.size == 0:
        p = math.nan
    else:
        from scipy.stats import wilcoxon

        p = float(wilcoxon(nonzero, zero_method="wilcox").pvalue)
    return PairedComparison(difference=diff, p_value=p, n_pairs=int(d.size), n_seeds=n_seeds, n_tasks=n_tasks,
                            wins=int(np.sum(d > 0)), losses=int(np.sum(d < 0)), ties=int(np.sum(d == 0)))
