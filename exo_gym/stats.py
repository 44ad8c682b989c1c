"""One convention for "mean ± sd" everywhere a result is summarised (Fig. 4's strides, the benchmark's seeds).

The standard deviation is the sample one, ``ddof = 1`` (:data:`SD_DDOF`): strides and seeds are samples of
a population, and with the few seeds of a benchmark the population formula (``ddof = 0``) would understate
the spread (by 29 % at n = 2). It is undefined, so NaN, for fewer than two values.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["SD_DDOF", "mean_sd", "nan_mean_sd"]

#: Delta degrees of freedom of every standard deviation exo_gym and its benchmark report.
SD_DDOF = 1


def mean_sd(values: ArrayLike) -> tuple[float, float]:
    """Mean and sample sd (ddof 1) of the finite entries of ``values``; (nan, nan) without any, sd nan with one."""
    a = np.asarray(values, dtype=float).ravel()
    a = a[np.isfinite(a)]
    if a.size == 0:
        return float("nan"), float("nan")
    return float(a.mean()), float(a.std(ddof=SD_DDOF)) if a.size > SD_DDOF else float("nan")


def nan_mean_sd(values: ArrayLike, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean and sample sd (ddof 1) along ``axis``, NaN entries left out; NaN where too few values (no warning)."""
    a = np.asarray(values, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(a, axis=axis), np.nanstd(a, axis=axis, ddof=SD_DDOF)
