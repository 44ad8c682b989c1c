"""The first point a Bayesian optimiser evaluates (``x0`` of ``bo`` and ``bo-optuna``)."""

from __future__ import annotations

import numpy as np

from exo_gym.errors import ArgumentError
from exo_gym.validation import real_array

__all__ = ["initial_point", "x0_option"]


def x0_option(x0: np.ndarray | bool | None) -> np.ndarray | bool:
    """``x0`` as given: True for the box centre (None or True), False for none, else a finite float array.

    :raises TypeError, ValueError: ``x0`` is not an array of finite real numbers
    """
    if x0 is None or x0 is True:
        return True
    if x0 is False:
        return False
    return real_array("x0", x0)


def initial_point(x0: np.ndarray | bool, low: np.ndarray, high: np.ndarray) -> np.ndarray | None:
    """The first point to evaluate, (d,) inside the box ``[low, high]``, or None for ``x0=False``.

    :raises ValueError: ``x0`` is not a (d,) point inside the box
    """
    if x0 is False:
        return None
    if x0 is True:
        return (low + high) / 2
    if x0.shape != low.shape or np.any(x0 < low) or np.any(x0 > high):
        raise ArgumentError(f"x0 must be a {low.shape} point inside the action box, got {x0!r}")
    return x0.copy()
