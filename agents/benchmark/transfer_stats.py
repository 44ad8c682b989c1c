"""The transfer report's statistics and its answer, from each method's zero-shot walks on the held-out tasks.

The observations are keyed by ``(held-out task, seed)``; every interval is a bootstrap over those pairs
(:func:`.statistics.bootstrap_ci`, 95 %) and says how many seeds and tasks it rests on.

- :func:`strategy_statistics`: per method, the effective reduction, the regret (mean with its interval, and
  the worst), the feasible share and the held-out tasks walked feasibly for every seed
  (:class:`Headline`); each method against the reference one set on the same pairs
  (:func:`.statistics.paired_comparison`: the mean difference of effective reduction in points with its
  interval, Wilcoxon's p) with its verdict (:class:`Comparison`); the method of lowest mean regret
  against the next. The p-values are Holm-adjusted in two families per strategy: one set against the
  per-task optimum and passive (is it task-invariant, is it worth wearing?), and every method against
  one set together with the best against the next (does anything beat it?).
- :func:`answer`: the report's closing paragraph, written from those verdicts.

A verdict says *better* (or *worse*) only when the interval of the paired difference excludes 0 **and** the
Holm-adjusted p is below :data:`ALPHA`; otherwise the two are *not distinguishable* on these data. With
fewer than :data:`MIN_PAIRS` pairs the two-sided signed-rank test cannot reach p < 0.05 at all, and the
answer says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .statistics import Interval, PairedComparison, bootstrap_ci, paired_comparison

__all__ = ["ALPHA", "MIN_PAIRS", "NEAREST", "ORACLE", "PASSIVE", "Comparison", "Headline", "StrategyStats",
           "answer", "holm", "strategy_statistics", "verdict"]

#: The pseudo-methods: the per-task optimum, the nearest training task's optimum, the exoskeleton off.
ORACLE, NEAREST, PASSIVE = "oracle", "nearest", "passive"
#: Significance level of a verdict (Holm-adjusted Wilcoxon p).
ALPHA = 0.05
#: The fewest pairs with which a two-sided Wilcoxon signed-rank test can reach p < 0.05 (exact: 2 / 2^6).
MIN_PAIRS = 6

Pair = tuple[str, int]  # (held-out task, seed)
Walks = Mapping[Pair, tuple[float, bool]]  # -> (effective reduction [fraction], feasible)


@dataclass(frozen=True)
class Headline:
    """One method's zero-shot numbers on the held-out tasks of one strategy.

    :param method: the method (or :data:`ORACLE`, :data:`NEAREST`, :data:`PASSIVE`)
    :param reduction: effective reduction [fraction] (infeasible: 0)
    :param regret: regret [points]: 100 (R* - effective reduction)
    :param worst: the largest regret [points] of any pair
    :param feasible: the share of feasible walks
    :param walked: held-out tasks walked feasibly for every seed
    :param n_tasks: held-out tasks with a walk
    :param trials: learning trials (mean over seeds; None: not stored)
    """

    method: str
    reduction: Interval
    regret: Interval
    worst: float
    feasible: Interval
    walked: int
    n_tasks: int
    trials: float | None


@dataclass(frozen=True)
class Comparison:
    """``method`` minus ``reference`` in effective reduction [points], on their common pairs.

    :param p_holm: Wilcoxon's p, Holm-adjusted over the strategy's comparisons (NaN p counts as 1)
    :param verdict: "better", "worse" or "indistinguishable" (``method`` against ``reference``)
    """

    method: str
    reference: str
    paired: PairedComparison
    p_holm: float
    verdict: str


@dataclass(frozen=True)
class StrategyStats:
    """A strategy's headline numbers and comparisons.

    :param reference: the one set every method is compared with
    :param headlines: method -> :class:`Headline` (the oracle and passive included)
    :param comparisons: each other method against ``reference`` (oracle, nearest and passive included)
    :param best: the method (not the oracle) of lowest mean regret
    :param runner_up: ``best`` against the method of next-lowest mean regret (None with one method)
    """

    strategy: str
    reference: str
    headlines: dict[str, Headline]
    comparisons: list[Comparison]
    best: str
    runner_up: Comparison | None

    def comparison(self, method: str) -> Comparison:
        """``method`` against the reference one set."""
        return next(c for c in self.comparisons if c.method == method)


def holm(p: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of the p-values ``p`` (a NaN counts as 1), in their order."""
    q = [1.0 if math.isnan(v) else float(v) for v in p]
    order = sorted(range(len(q)), key=q.__getitem__)
    out, running = [1.0] * len(q), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(q) - rank) * q[i]))
        out[i] = running
    return out


def _headline(method: str, walks: Walks, optimum: Mapping[Pair, float], trials: float | None) -> Headline:
    pairs = [k for k in walks if k in optimum]
    eff = {k: walks[k][0] for k in pairs}
    regret = {k: 100 * (optimum[k] - walks[k][0]) for k in pairs}
    feasible = {k: float(walks[k][1]) for k in pairs}
    tasks = sorted({t for t, _ in pairs})
    walked = sum(all(walks[k][1] for k in pairs if k[0] == t) for t in tasks)
    return Headline(method, bootstrap_ci(eff), bootstrap_ci(regret), max(regret.values()),
                    bootstrap_ci(feasible, "share"), walked, len(tasks), trials)


def verdict(paired: PairedComparison, p: float) -> str:
    """"better" ("worse") when the interval of A - B lies above (below) 0 and ``p`` (Holm-adjusted where several
    comparisons are made) is below :data:`ALPHA`; else "indistinguishable"."""
    d = paired.difference
    if p < ALPHA and d.low > 0:
        return "better"
    if p < ALPHA and d.high < 0:
        return "worse"
    return "indistinguishable"


def _paired(a: Walks, b: Walks, optimum: Mapping[Pair, float]) -> PairedComparison:
    common = [k for k in a if k in b and k in optimum]
    return paired_comparison({k: 100 * a[k][0] for k in common}, {k: 100 * b[k][0] for k in common})


def strategy_statistics(strategy: str, optimum: Mapping[Pair, float], walks: Mapping[str, Walks],
                        trials: Mapping[str, float | None], reference: str) -> StrategyStats:
    """The headline numbers and the comparisons of one strategy.

    :param optimum: (task, seed) -> R* [fraction], the per-task optimum floored at 0
    :param walks: method -> its walks (:data:`ORACLE` and :data:`PASSIVE` included); a method without a
        walk on any pair of ``optimum`` is left out
    :param trials: method -> its learning trials (a missing method: None)
    :param reference: the one set the others are compared with (a key of ``walks``)
    """
    methods = [m for m, w in walks.items() if any(k in optimum for k in w)]
    heads = {m: _headline(m, walks[m], optimum, trials.get(m)) for m in methods}
    ranked = sorted((m for m in methods if m != ORACLE), key=lambda m: (heads[m].regret.estimate, m))
    best, second = ranked[0], (ranked[1] if len(ranked) > 1 else None)
    tests = [(m, reference, _paired(walks[m], walks[reference], optimum)) for m in methods if m != reference]
    own = second is not None and reference not in (best, second)  # best vs next is not among those
    if own:
        tests.append((best, second, _paired(walks[best], walks[second], optimum)))
    adjusted = [1.0] * len(tests)
    for anchor in (True, False):  # two families: one set against the oracle and passive; the methods
        family = [i for i, (a, b, _) in enumerate(tests) if (b == reference and a in (ORACLE, PASSIVE)) == anchor]
        for i, q in zip(family, holm([tests[i][2].p_value for i in family])):
            adjusted[i] = q
    done = [Comparison(a, b, p, q, verdict(p, q)) for (a, b, p), q in zip(tests, adjusted)]
    comparisons = [c for c in done if c.reference == reference]
    runner_up = None
    if own:
        runner_up = done[-1]
    elif second is not None:  # one of the two is the reference: its comparison's p (the same |differences|)
        q = next(c.p_holm for c in comparisons if c.method in (best, second))
        p = _paired(walks[best], walks[second], optimum)
        runner_up = Comparison(best, second, p, q, verdict(p, q))
    return StrategyStats(strategy, reference, heads, comparisons, best, runner_up)


# -- the answer ---------------------------------------------------------------------------------------------


def _p(p: float) -> str:
    return "p = n/a (every pair ties)" if math.isnan(p) else ("p < 0.001" if p < 0.001 else f"p = {p:.3f}")


def _ci(iv: Interval, scale: float = 1.0, signed: bool = False, digits: int = 1) -> str:
    est = f"{iv.estimate * scale:{'+' if signed else ''}.{digits}f}"
    if math.isnan(iv.low):
        return f"{est} (no interval: one observation)"
    return f"{est} [{iv.low * scale:.{digits}f}, {iv.high * scale:.{digits}f}]"


def _diff(c: Comparison) -> str:
    if c.paired.ties == c.paired.n_pairs:
        return f"the same effective reduction on all {c.paired.n_pairs} pairs"
    return f"paired difference {_ci(c.paired.difference, signed=True)} points, Holm {_p(c.p_holm)}"


def _against(name: str, c: Comparison, other: str) -> str:
    """E.g. "ppo beats it (paired difference ...)"."""
    verb = {"better": "beats", "worse": "is beaten by", "indistinguishable": "is not distinguishable from"}[c.verdict]
    return f"{name} {verb} {other} ({_diff(c)})"


def _label(method: str) -> str:
    return {ORACLE: "the per-task optimum", NEAREST: "the nearest training task's optimum",
            PASSIVE: "passive walking"}.get(method, method)


def _strategy_answer(st: StrategyStats, contextual: Sequence[str]) -> tuple[str, bool]:
    """The sentences of one strategy, and whether a contextual method beats one set there."""
    ref, h = st.reference, st.headlines[st.reference]
    n = h.regret
    out = [(f"On strategy {st.strategy} ({n.n_tasks} held-out task{'s' * (n.n_tasks != 1)} x {n.n_seeds} "
           f"seed{'s' * (n.n_seeds != 1)}, n = {n.n}, 95 % bootstrap intervals), one set ({ref}) walks {h.walked} of "
           f"{h.n_tasks} held-out tasks feasibly for every seed (feasible share {_ci(h.feasible, digits=2)}) with a regret of "
           f"{_ci(h.regret)} points (worst {h.worst:.1f}) below the per-task optimum "
           f"({_ci(st.headlines[ORACLE].reduction, 100)} %).")]
    oracle = st.comparison(ORACLE)
    text = {"better": "the per-task optimum beats it ({}): one set is not task-invariant here",
            "indistinguishable": "it is not distinguishable from the per-task optimum ({})",
            "worse": "it beats the per-task optimum ({}): the oracles' budget is too short for a reference"}
    passive = st.comparison(PASSIVE)
    text_p = {"worse": "it beats passive walking ({})", "indistinguishable": "it is not distinguishable from "
              "passive walking ({})", "better": "passive walking beats it ({})"}
    first = text[oracle.verdict].format(_diff(oracle))
    out.append(f"{first[0].upper()}{first[1:]}; {text_p[passive.verdict].format(_diff(passive))}.")
    rest = [c for c in st.comparisons if c.method not in (ORACLE, PASSIVE)]
    if rest:
        out.append("Against one set: " + "; ".join(_against(_label(c.method), c, "it") for c in rest) + ".")
    if st.runner_up is not None:
        r = st.runner_up
        out.append(f"The lowest mean regret is that of {_label(st.best)} ({_ci(st.headlines[st.best].regret)} "
                   f"points); {_against('it', r, _label(r.reference))}.")
    if n.n < MIN_PAIRS:
        out.append(f"With {n.n} pairs the signed-rank test cannot reach p < 0.05 (it needs {MIN_PAIRS}), so these "
                   "data cannot separate any two methods: run more seeds or a suite with more held-out tasks.")
    wins = any(c.verdict == "better" for c in st.comparisons if c.method in contextual)
    return " ".join(out), wins


def answer(stats: Sequence[StrategyStats], contextual: Sequence[str]) -> str:
    """The closing paragraph: per strategy, how many held-out tasks one set walks and its regret, whether it
    is distinguishable from the per-task optimum and from passive, each method against it, the best method
    against the next; then on how many strategies learning across tasks (``contextual``) beats one set."""
    parts, wins = [], []
    for st in stats:
        text, won = _strategy_answer(st, contextual)
        parts.append(text)
        if won:
            wins.append(st.strategy)
    ran = [m for m in contextual if any(m in st.headlines for st in stats)]
    if ran:
        if len(stats) == 1:
            where = f"on strategy {stats[0].strategy}"
        else:
            where = (f"on strateg{'ies' if len(wins) > 1 else 'y'} {', '.join(wins)} of the {len(stats)} strategies"
                     if wins else f"on none of the {len(stats)} strategies")
        verb = "beats" if wins or len(stats) > 1 else "does not beat"
        parts.append(f"Learning across tasks ({', '.join(ran)}) {verb} one set beyond the intervals {where}.")
    else:
        parts.append("No contextual method was run, so this report cannot say whether learning across tasks beats "
                     "one set.")
    return " ".join(parts)

