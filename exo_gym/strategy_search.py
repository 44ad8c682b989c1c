"""A seeded (1+1)-ES with the 1/5 success rule (:func:`~exo_gym.strategy_search.one_plus_one`), the search of ``exo-gym strategies``.

The search is a model check, not one of the benchmark's optimisers (those are the agents of
``exo-gym bench``): it needs nothing beyond :func:`exo_gym.trial.evaluate`.
"""

from __future__ import annotations

import logging

import numpy as np

from .errors import ArgumentError
from .strategies import Strategy
from .trial import TrialResult, evaluate

__all__ = ["one_plus_one"]

_log = logging.getLogger(__name__)


def one_plus_one(
    strategy: Strategy, budget: int, seed: int = 0, sigma: float = 0.3, x0: np.ndarray | None = None
) -> tuple[TrialResult, list[float]]:
    """A (1+1)-ES with the 1/5 success rule in the strategy's [-1, 1] box, from ``x0`` (default: no
    shaping). Returns the best trial and the best score after each of the ``budget`` trials."""
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ArgumentError(f"budget must be an integer >= 1, got {budget!r}")
    rng = np.random.default_rng(seed)
    a = strategy.to_unit(strategy.default if x0 is None else x0)
    best = evaluate(strategy, strategy.from_unit(a))
    history = [best.score]
    for _ in range(budget - 1):
        cand = np.clip(a + sigma * rng.standard_normal(strategy.dim), -1.0, 1.0)
        r = evaluate(strategy, strategy.from_unit(cand))
        if r.score > best.score:
            best, a = r, cand
            _log.debug("strategy %s, trial %d: better score %.6f", strategy.name, len(history) + 1, r.score)
            sigma *= 1.5
        else:
            sigma *= 1.5 ** -0.25
        history.append(best.score)
    _log.info("strategy %s: best score %.6f after %d trials", strategy.name, best.score, budget)
    return best, history
