"""Shaping strategies (paper Table II) as data: which shaping parameters are free, their bounds and names.

A :class:`Strategy` maps a parameter vector ``x`` (its free parameters, in :attr:`Strategy.names`
order, physical units) to the controller's :class:`~exo_gym.shaping.ShapingParams` and back. The
eight strategies of the paper are registered under the names ``"1"`` .. ``"8"``; a new strategy is a
new :class:`Strategy` (optionally :func:`register_strategy`), the controller does not change.

========  =====================================  =====  ====================================
strategy  free parameters                        dim    names
========  =====================================  =====  ====================================
1         none: k3 = 0.9, k4 = 0.8, k5 = 0.5,    0
          mu_bar = 0.9 (hand-tuned, fixed)
2         k4 of K1, mu_s                         2      k4, mu_bar
3         K1, mu_s                               4      k3, k4, k5, mu_bar
4         mu_d                                   5      mu1 .. mu5
5         K1, mu_d                               8      k3, k4, k5, mu1 .. mu5
6         K1, mu_d per contact phase             24     k3_heel .. mu5_toe
7         K2, mu_s                               4      k_pi, k_theta, k_gamma, mu_bar
8         K2, mu_d                               8      k_pi, k_theta, k_gamma, mu1 .. mu5
========  =====================================  =====  ====================================

K1 (eq. 12) keeps k1 = k2 = 1 (the paper: needed for a positive-definite M~); K2 (eq. 13) scales
the diagonal entries of the hip, swing knee and swing ankle rows by k_pi, k_theta, k_gamma. Bounds
(§IV-C): k in [0.75, 1.25], mu in [0.4, 1.6]; every free parameter defaults to 1 (no shaping).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ArgumentError
from .model import PHASES
from .shaping import INERTIA_KINDS, ShapingParams
from .validation import real_array, show

__all__ = [
    "K_BOUNDS",
    "MU_BOUNDS",
    "STRATEGIES",
    "TABLE_III",
    "Strategy",
    "get_strategy",
    "register_strategy",
]

#: The paper's bounds on the inertia factors and on the potential factors.
K_BOUNDS = (0.75, 1.25)
MU_BOUNDS = (0.4, 1.6)

#: Parameter names of the joint rows of M4 (k_1 .. k_5 of K1; K2 names the last three k_pi..k_gamma).
_K1_NAMES = ("k1", "k2", "k3", "k4", "k5")
_K2_NAMES = ("k_a", "k_k", "k_pi", "k_theta", "k_gamma")
_MU_NAMES = ("mu1", "mu2", "mu3", "mu4", "mu5")

MuMode = Literal["none", "shared", "each"]


@dataclass(frozen=True)
class Strategy:
    """Which shaping parameters a strategy optimises.

    :param name: registry name (e.g. ``"6"``)
    :param description: one line (Table II)
    :param inertia: ``"K1"`` or ``"K2"`` (how k shapes M4)
    :param k_free: indices (0..4, joint rows of M4) of the free inertia factors
    :param mu_mode: ``"none"`` (mu fixed), ``"shared"`` (one mu_bar, the paper's mu_s) or ``"each"``
        (mu_1..mu_5, the paper's mu_d)
    :param per_phase: one set of free parameters per contact phase (heel, flat, toe) instead of one
    :param base: the values of the parameters that are not free (default: no shaping)
    :param k_bounds, mu_bounds: (lower, upper) of the free parameters
    """

    name: str
    description: str = ""
    inertia: str = "K1"
    k_free: tuple[int, ...] = ()
    mu_mode: MuMode = "none"
    per_phase: bool = False
    base: ShapingParams = field(default_factory=ShapingParams)
    k_bounds: tuple[float, float] = K_BOUNDS
    mu_bounds: tuple[float, float] = MU_BOUNDS

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ArgumentError(f"a strategy needs a non-empty name, got {self.name!r}")
        if self.inertia not in INERTIA_KINDS:
            raise ArgumentError(f"inertia must be one of {INERTIA_KINDS}, got {self.inertia!r}")
        k_free = tuple(int(i) for i in self.k_free)
        if len(set(k_free)) != len(k_free) or any(not 0 <= i < 5 for i in k_free):
            raise ArgumentError(f"k_free must be distinct joint indices in 0..4, got {self.k_free!r}")
        object.__setattr__(self, "k_free", k_free)
        if self.mu_mode not in ("none", "shared", "each"):
            raise ArgumentError(f"mu_mode must be 'none', 'shared' or 'each', got {self.mu_mode!r}")
        if self.base.inertia != self.inertia and not np.all(self.base.k == 1.0):
            raise ArgumentError("base has inertia factors of another kind than the strategy's")
        for label, (lo, hi) in (("k_bounds", self.k_bounds), ("mu_bounds", self.mu_bounds)):
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ArgumentError(f"{label} must be finite with 0 < lower < upper, got {(lo, hi)!r}")

    # -- layout ---------------------------------------------------------------------------------

    def _block(self) -> list[tuple[str, str, int]]:
        """One phase's free parameters: (name, kind "k"/"mu"/"mu_bar", joint index)."""
        k_names = _K1_NAMES if self.inertia == "K1" else _K2_NAMES
        out = [(k_names[i], "k", i) for i in self.k_free]
        if self.mu_mode == "shared":
            out.append(("mu_bar", "mu_bar", -1))
        elif self.mu_mode == "each":
            out += [(n, "mu", i) for i, n in enumerate(_MU_NAMES)]
        return out

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the entries of x, in order (per-phase names end in _heel, _flat, _toe)."""
        block = [n for n, _, _ in self._block()]
        if not self.per_phase:
            return tuple(block)
        return tuple(f"{n}_{ph}" for ph in PHASES for n in block)

    @property
    def dim(self) -> int:
        return len(self.names)

    @property
    def lower(self) -> NDArray[np.float64]:
        return self._bound(0)

    @property
    def upper(self) -> NDArray[np.float64]:
        return self._bound(1)

    def _bound(self, side: int) -> NDArray[np.float64]:
        block = [self.k_bounds[side] if kind == "k" else self.mu_bounds[side] for _, kind, _ in self._block()]
        return np.array(block * (3 if self.per_phase else 1), dtype=np.float64)

    @property
    def default(self) -> NDArray[np.float64]:
        """x of :attr:`base` (1 everywhere for the paper's strategies)."""
        return self.from_shaping(self.base)

    # -- conversions ----------------------------------------------------------------------------

    def check(self, x: ArrayLike) -> NDArray[np.float64]:
        """x as a float64 vector, or a ValueError naming what is wrong (shape, NaN, bounds); a TypeError
        for entries that are not real numbers (strings, bools, complex, ...)."""
        arr = real_array("x", x, finite=False)
        if arr.ndim != 1 or arr.shape[0] != self.dim:
            raise ArgumentError(f"strategy {self.name} takes {self.dim} parameters {list(self.names)}, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            bad = [n for n, v in zip(self.names, arr) if not math.isfinite(v)]
            raise ArgumentError(f"strategy {self.name}: parameters must be finite, got non-finite {bad}")
        lo, hi = self.lower, self.upper
        out = [f"{n}={v:g} not in [{a:g}, {b:g}]" for n, v, a, b in zip(self.names, arr, lo, hi) if not a <= v <= b]
        if out:
            raise ArgumentError(f"strategy {self.name}: parameters out of bounds: {', '.join(out)}")
        return arr

    def to_shaping(self, x: ArrayLike) -> ShapingParams:
        """The controller settings of x (validated by :meth:`check`)."""
        x = self.check(x)
        k = np.array(self.base.k, dtype=np.float64)
        mu = np.array(self.base.mu, dtype=np.float64)
        block = self._block()
        for ph in range(3):
            vals = x[ph * len(block) : (ph + 1) * len(block)] if self.per_phase else x
            for v, (_, kind, i) in zip(vals, block):
                if kind == "k":
                    k[ph, i] = v
                elif kind == "mu":
                    mu[ph, i] = v
                else:
                    mu[ph, :] = v
        return ShapingParams(k=k, mu=mu, inertia=self.inertia)

    def from_shaping(self, shaping: ShapingParams) -> NDArray[np.float64]:
        """x of controller settings (their free entries; a ValueError if the fixed ones differ)."""
        if shaping.inertia != self.inertia and not np.all(shaping.k == 1.0):
            raise ArgumentError(f"strategy {self.name} uses {self.inertia}, the settings use {shaping.inertia}")
        block = self._block()
        out = []
        for ph in range(3) if self.per_phase else (0,):
            for _, kind, i in block:
                if kind == "k":
                    out.append(shaping.k[ph, i])
                elif kind == "mu":
                    out.append(shaping.mu[ph, i])
                else:
                    out.append(shaping.mu[ph, 0])
        x = np.array(out, dtype=np.float64)
        if self.to_shaping_unchecked(x) != ShapingParams(k=shaping.k, mu=shaping.mu, inertia=self.inertia):
            raise ArgumentError(f"these settings are not reachable with strategy {self.name} (fixed entries differ)")
        return x

    def to_shaping_unchecked(self, x: NDArray[np.float64]) -> ShapingParams:
        """:meth:`to_shaping` without the bounds check (for settings outside the search box)."""
        lo, hi = self.k_bounds, self.mu_bounds
        wide = Strategy(
            self.name, self.description, self.inertia, self.k_free, self.mu_mode, self.per_phase, self.base,
            (min(lo[0], 1e-9), max(lo[1], 1e9)), (min(hi[0], 1e-9), max(hi[1], 1e9)),
        )
        return wide.to_shaping(x)

    def named(self, x: ArrayLike) -> dict[str, float]:
        """{name: value} of x."""
        x = self.check(x)
        return {n: float(v) for n, v in zip(self.names, x)}

    def from_named(self, values: dict[str, float]) -> NDArray[np.float64]:
        """x from {name: value}; every name of the strategy must be given, and no other."""
        missing = [n for n in self.names if n not in values]
        extra = [n for n in values if n not in self.names]
        if missing or extra:
            raise ArgumentError(f"strategy {self.name}: missing parameters {missing}, unknown parameters {extra}")
        return self.check([values[n] for n in self.names])

    def to_unit(self, x: ArrayLike) -> NDArray[np.float64]:
        """x mapped affinely from [lower, upper] to [-1, 1]."""
        x = self.check(x)
        return 2.0 * (x - self.lower) / (self.upper - self.lower) - 1.0

    def from_unit(self, a: ArrayLike) -> NDArray[np.float64]:
        """The inverse of :meth:`to_unit` (a in [-1, 1], clipped against round-off at the ends)."""
        a = real_array("a", a, finite=False)
        if a.shape != (self.dim,):
            raise ArgumentError(f"strategy {self.name} takes {self.dim} values in [-1, 1], got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ArgumentError(f"strategy {self.name}: values must be finite, got {a.tolist()}")
        if np.any(np.abs(a) > 1.0 + 1e-6):
            raise ArgumentError(f"strategy {self.name}: values must lie in [-1, 1], got {a.tolist()}")
        x = self.lower + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (self.upper - self.lower)
        return np.clip(x, self.lower, self.upper)


def _paper_strategies() -> dict[str, Strategy]:
    hand = ShapingParams(k=[1.0, 1.0, 0.9, 0.8, 0.5], mu=[0.9] * 5, inertia="K1")
    s = [
        Strategy("1", "hand-tuned: k3 = 0.9, k4 = 0.8, k5 = 0.5, mu_bar = 0.9 (fixed)", "K1", base=hand),
        Strategy("2", "only k4 of K1, mu_s", "K1", (3,), "shared"),
        Strategy("3", "K1, mu_s", "K1", (2, 3, 4), "shared"),
        Strategy("4", "mu_d", "K1", (), "each"),
        Strategy("5", "K1, mu_d", "K1", (2, 3, 4), "each"),
        Strategy("6", "K1, mu_d per contact phase", "K1", (2, 3, 4), "each", per_phase=True),
        Strategy("7", "K2, mu_s", "K2", (2, 3, 4), "shared"),
        Strategy("8", "K2, mu_d", "K2", (2, 3, 4), "each"),
    ]
    return {x.name: x for x in s}


#: The registered strategies by name ("1" .. "8" are the paper's Table II).
STRATEGIES: dict[str, Strategy] = _paper_strategies()


#: The paper's Table III: optimal strategy-6 parameters found by CMA-ES and by BO, in
#: ``get_strategy(6).names`` order (heel, flat, toe blocks of k3, k4, k5, mu1..mu5).
TABLE_III: dict[str, NDArray[np.float64]] = {
    "cmaes": np.array(
        [1.009, 1.096, 1.005, 0.936, 1.084, 1.078, 1.094, 1.029,
         0.931, 1.051, 0.924, 0.993, 1.056, 0.763, 0.729, 0.584,
         0.958, 1.075, 0.984, 0.994, 1.025, 0.993, 1.139, 1.101]
    ),
    "bo": np.array(
        [1.072, 1.098, 1.101, 1.022, 0.743, 1.108, 0.834, 0.743,
         0.862, 0.894, 0.918, 1.088, 1.146, 0.874, 0.570, 0.530,
         1.011, 0.981, 1.038, 1.090, 0.868, 1.011, 1.152, 1.140]
    ),
}


def register_strategy(strategy: Strategy, overwrite: bool = False) -> Strategy:
    """Add a strategy to :data:`STRATEGIES` (a ValueError if the name is taken, unless overwrite)."""
    if not isinstance(strategy, Strategy):
        raise ArgumentError(f"expected a Strategy, got {type(strategy).__name__}")
    if strategy.name in STRATEGIES and not overwrite:
        raise ArgumentError(f"a strategy named {strategy.name!r} is already registered")
    STRATEGIES[strategy.name] = strategy
    return strategy


def get_strategy(strategy: Strategy | str | int) -> Strategy:
    """A Strategy by itself, its name or its number in Table II."""
    if isinstance(strategy, Strategy):
        return strategy
    if isinstance(strategy, (int, np.integer)) and not isinstance(strategy, (bool, np.timedelta64)):
        key = str(int(strategy)) if abs(strategy) < 10**9 else None
        if key in STRATEGIES:
            return STRATEGIES[key]
    elif isinstance(strategy, str) and strategy in STRATEGIES:
        return STRATEGIES[strategy]
    raise ArgumentError(f"unknown strategy {show(strategy)}; known: {sorted(STRATEGIES)}")
